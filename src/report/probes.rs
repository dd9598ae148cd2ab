//! The probes' time series: sampled every `time.probe_interval` while a case or a run advances
//! (`validate --json`'s `probes`, `run --probes FILE.csv`).

use std::collections::BTreeMap;
use std::io::Write;

use serde::Serialize;

use crate::math::{Real, Vector};
use crate::scene::Scene;
use crate::solver::probes::Probe;
use crate::solver::Solver;

/// One probe's record.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ProbeSeries {
    /// Sample times, s.
    pub time: Vec<Real>,
    /// The point read (it moves with a body it is carried by), m.
    pub x: Vec<Real>,
    /// See `x`.
    pub y: Vec<Real>,
    /// Gauge pressure, Pa (probes that read it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pressure: Option<Vec<Real>>,
    /// u_x, m/s (probes that read the velocity).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub velocity_x: Option<Vec<Real>>,
    /// u_y, m/s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub velocity_y: Option<Vec<Real>>,
    /// Σ_j W V_j over the fluid at the point (0: dry).
    pub kernel_sum: Vec<Real>,
}

/// Samples a scene's probes as its solver advances.
#[derive(Debug)]
pub struct ProbeRecorder {
    probes: Vec<Probe>,
    series: Vec<ProbeSeries>,
    interval: Real,
    next: Real,
}

impl ProbeRecorder {
    /// The recorder for `scene`'s probes on `solver` (at t = 0); it takes the first sample now.
    pub fn new(scene: &Scene, solver: &Solver) -> Self {
        let probes = scene.probes(solver);
        let series = probes
            .iter()
            .map(|p| ProbeSeries {
                pressure: p.pressure.then(Vec::new),
                velocity_x: p.velocity.then(Vec::new),
                velocity_y: p.velocity.then(Vec::new),
                ..ProbeSeries::default()
            })
            .collect();
        let mut r = Self {
            probes,
            series,
            interval: scene.time.probe_interval(),
            next: solver.time(),
        };
        r.sample(solver);
        r
    }

    /// Samples taken so far.
    pub fn samples(&self) -> usize {
        self.series.first().map_or(0, |s| s.time.len())
    }

    /// The number of probes.
    pub fn probes(&self) -> usize {
        self.probes.len()
    }

    /// Whether the scene has probes.
    pub fn is_empty(&self) -> bool {
        self.probes.is_empty()
    }

    /// Records every probe if the solver has reached the next sample time. A solver whose time
    /// is behind the last sample (another run of the same case) is not recorded.
    pub fn sample(&mut self, solver: &Solver) {
        self.sample_levels(solver, &|_| solver);
    }

    /// [`Self::sample`] of a refined scene: each probe placed by the finest level's solver
    /// `finest` (a carried probe follows its body there) and read on the solver `at` gives for
    /// its point (the finest level wanted there).
    pub fn sample_levels<'a>(&mut self, finest: &'a Solver, at: &dyn Fn(Vector) -> &'a Solver) {
        let solver = finest;
        let t = solver.time();
        if self.probes.is_empty() || t < self.next * (1.0 - 1e-12) {
            return;
        }
        if let Some(last) = self.series.first().and_then(|s| s.time.last()) {
            if t <= *last {
                return;
            }
        }
        for (probe, s) in self.probes.iter().zip(&mut self.series) {
            let r = probe.read(at(probe.point(solver)));
            s.time.push(t);
            s.x.push(r.point.x);
            s.y.push(r.point.y);
            s.kernel_sum.push(r.kernel_sum);
            if let Some(v) = &mut s.pressure {
                v.push(r.pressure);
            }
            if let (Some(u), Some(v)) = (&mut s.velocity_x, &mut s.velocity_y) {
                u.push(r.velocity.x);
                v.push(r.velocity.y);
            }
        }
        // The next multiple of the interval past t (a step that lands on a multiple, up to
        // rounding, counts as that multiple's sample).
        self.next = ((t / self.interval + 1e-9).floor() + 1.0) * self.interval;
    }

    /// The series by probe name.
    pub fn series(&self) -> BTreeMap<String, ProbeSeries> {
        self.probes
            .iter()
            .zip(&self.series)
            .map(|(p, s)| (p.name.clone(), s.clone()))
            .collect()
    }

    /// Writes the series as CSV: a `time` column, then per probe `NAME.x`, `NAME.y`, its readings
    /// (`NAME.pressure`, `NAME.velocity_x`, `NAME.velocity_y`) and `NAME.kernel_sum`; one row per
    /// sample. Probe names are letters, digits and `_` (the scene checks), so nothing needs
    /// quoting.
    pub fn write_csv(&self, out: &mut impl Write) -> std::io::Result<()> {
        let mut header = vec!["time".to_string()];
        for (p, s) in self.probes.iter().zip(&self.series) {
            header.push(format!("{}.x", p.name));
            header.push(format!("{}.y", p.name));
            if s.pressure.is_some() {
                header.push(format!("{}.pressure", p.name));
            }
            if s.velocity_x.is_some() {
                header.push(format!("{}.velocity_x", p.name));
                header.push(format!("{}.velocity_y", p.name));
            }
            header.push(format!("{}.kernel_sum", p.name));
        }
        writeln!(out, "{}", header.join(","))?;
        let rows = self.series.first().map_or(0, |s| s.time.len());
        for k in 0..rows {
            let mut row = vec![format!("{:e}", self.series[0].time[k])];
            for s in &self.series {
                row.push(format!("{:e}", s.x[k]));
                row.push(format!("{:e}", s.y[k]));
                for v in [&s.pressure, &s.velocity_x, &s.velocity_y]
                    .into_iter()
                    .flatten()
                {
                    row.push(format!("{:e}", v[k]));
                }
                row.push(format!("{:e}", s.kernel_sum[k]));
            }
            writeln!(out, "{}", row.join(","))?;
        }
        Ok(())
    }
}

/// The probe CSV of a resumed run (`run --resume --probes FILE`): the rows of the earlier file
/// `before` whose time is below `time`, then the rows of `resumed` (what the resumed run recorded,
/// header first). When the headers differ (other probes) the earlier rows are not kept.
pub fn continue_csv(before: &str, resumed: &str, time: Real) -> String {
    let mut lines = resumed.lines();
    let Some(header) = lines.next() else {
        return before.to_string();
    };
    let mut out = String::with_capacity(before.len() + resumed.len());
    out.push_str(header);
    out.push('\n');
    let mut earlier = before.lines();
    if earlier.next() == Some(header) {
        for row in earlier {
            let t = row.split(',').next().and_then(|t| t.parse::<Real>().ok());
            if t.is_some_and(|t| t < time) {
                out.push_str(row);
                out.push('\n');
            }
        }
    }
    for row in lines {
        out.push_str(row);
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_resumed_run_continues_the_csv() {
        let before = "time,a.x\n0e0,1e0\n1e-1,1e0\n2e-1,1e0\n";
        let resumed = "time,a.x\n1e-1,2e0\n3e-1,2e0\n";
        assert_eq!(
            super::continue_csv(before, resumed, 0.1),
            "time,a.x\n0e0,1e0\n1e-1,2e0\n3e-1,2e0\n"
        );
        let other = "time,b.x\n1e-1,2e0\n";
        assert_eq!(
            super::continue_csv(before, other, 0.1),
            "time,b.x\n1e-1,2e0\n"
        );
    }
}
