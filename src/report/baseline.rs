//! The regression net: validated figures committed as baselines (`tests/baselines.toml`), checked
//! by the test command and rewritten by `sph-cosim validate --update-baselines`.
//!
//! An entry is one validation run (case, resolution, integrator, further overrides) and every
//! metric that run prints, each with the value measured when the entry was written and what change
//! it may take:
//! - `error` (smaller is better): the new value fails when it exceeds `value · (1 + tolerance) + floor`;
//! - `score` (larger is better): fails below `value · (1 − tolerance) − floor`;
//! - `band` (a figure without a reference, e.g. `cruise_speed`, `ct_mean`, `cd_mean`): fails when
//!   `|new − value| > tolerance · |value| + floor`, either way.
//!
//! The runs are deterministic (bit-identical across runs and thread counts), so a tolerance only
//! has to cover intended changes; the `floor` (absolute) keeps values at round-off level from
//! failing on a reordered sum.

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

use serde::Deserialize;

use super::validation::{run_case, ValidationError, ValidationOptions, ValidationReport};
use crate::math::Real;
use crate::solver::Integrator;

/// Default relative tolerance of `error` and `score` metrics (5 % worse fails).
pub const ERROR_TOLERANCE: Real = 0.05;
/// Default relative half-width of a `band` (3 % either way fails).
pub const BAND_TOLERANCE: Real = 0.03;
/// Smallest absolute slack of any metric: values at round-off level.
pub const ROUND_OFF_FLOOR: Real = 1e-12;

/// How a metric may move.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MetricKind {
    /// Smaller is better; a rise beyond the tolerance fails.
    Error,
    /// Larger is better; a fall beyond the tolerance fails.
    Score,
    /// No better direction; a change either way beyond the band fails.
    Band,
}

impl MetricKind {
    /// The kind a metric gets when it first enters a baseline, from its name: errors, differences
    /// from a reference, deviations, noise and self-convergence changes are `error`; detected fractions
    /// are `score`; everything else (forces, speeds, counts, reference values) is a `band`.
    pub fn of(name: &str) -> Self {
        const ERROR: &[&str] = &[
            "error",
            "_rel_diff",
            "deviation",
            "_change",
            "over_sqrt_gh",
            "flags_inside",
            "_noise",
        ];
        if name.contains("detected_fraction") {
            MetricKind::Score
        } else if ERROR.iter().any(|e| name.contains(e)) {
            MetricKind::Error
        } else {
            MetricKind::Band
        }
    }

    fn default_tolerance(self) -> Real {
        match self {
            MetricKind::Error | MetricKind::Score => ERROR_TOLERANCE,
            MetricKind::Band => BAND_TOLERANCE,
        }
    }
}

impl fmt::Display for MetricKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            MetricKind::Error => "error",
            MetricKind::Score => "score",
            MetricKind::Band => "band",
        })
    }
}

/// One guarded metric.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Guard {
    /// The value measured when the baseline was written.
    pub value: Real,
    /// How it may move.
    pub kind: MetricKind,
    /// Relative tolerance (a fraction of |value|).
    pub tolerance: Real,
    /// Absolute slack added to the tolerance.
    #[serde(default)]
    pub floor: Real,
}

impl Guard {
    /// A new guard with the kind's default tolerance.
    pub fn new(name: &str, value: Real) -> Self {
        let kind = MetricKind::of(name);
        Self {
            value,
            kind,
            tolerance: kind.default_tolerance(),
            floor: ROUND_OFF_FLOOR,
        }
    }

    /// The allowed range `[lo, hi]` of a new value.
    pub fn allowed(&self) -> (Real, Real) {
        let slack = self.tolerance * self.value.abs() + self.floor;
        match self.kind {
            MetricKind::Error => (Real::NEG_INFINITY, self.value + slack),
            MetricKind::Score => (self.value - slack, Real::INFINITY),
            MetricKind::Band => (self.value - slack, self.value + slack),
        }
    }

    /// Whether `new` is within the guard (a non-finite value never is).
    pub fn admits(&self, new: Real) -> bool {
        let (lo, hi) = self.allowed();
        new.is_finite() && new >= lo && new <= hi
    }
}

/// One baseline entry: a validation run and its guarded metrics.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Entry {
    /// Validation case.
    pub case: String,
    /// `--resolution`.
    pub resolution: u32,
    /// `--integrator`.
    pub integrator: String,
    /// Further `--set key=value` overrides (a shorter run, for example).
    #[serde(default)]
    pub overrides: Vec<String>,
    /// Guarded metrics by name.
    #[serde(default)]
    pub metrics: BTreeMap<String, Guard>,
}

impl Entry {
    /// The entry's name in messages: `case resolution integrator [overrides]`.
    pub fn label(&self) -> String {
        let mut s = format!(
            "{} --resolution {} --integrator {}",
            self.case, self.resolution, self.integrator
        );
        for o in &self.overrides {
            s.push_str(&format!(" --set {o}"));
        }
        s
    }

    /// Whether `other` is the same run (case, resolution, integrator and overrides).
    pub fn same_run(&self, other: &Entry) -> bool {
        self.case == other.case
            && self.resolution == other.resolution
            && self.integrator == other.integrator
            && self.overrides == other.overrides
    }

    /// The `validate` options of the entry.
    pub fn options(&self) -> Result<ValidationOptions, BaselineError> {
        let integrator = Integrator::from_name(&self.integrator).ok_or_else(|| {
            BaselineError::Invalid(format!(
                "{}: unknown integrator `{}`",
                self.case, self.integrator
            ))
        })?;
        Ok(ValidationOptions {
            resolution: Some(self.resolution),
            integrator: Some(integrator),
            overrides: self.overrides.clone(),
        })
    }

    /// Runs the entry through `validate`'s code path ([`run_case`]).
    pub fn run(&self) -> Result<ValidationReport, BaselineError> {
        let options = self.options()?;
        run_case(&self.case, &options, |_, _| {}).map_err(|e| BaselineError::Run {
            entry: self.label(),
            cause: Box::new(e),
        })
    }

    /// Compares a fresh run with the entry: one [`Violation`] per metric outside its guard, per
    /// guarded metric the run no longer prints, and per printed metric the entry does not guard
    /// (every metric a case prints is guarded).
    pub fn check(&self, report: &ValidationReport) -> Vec<Violation> {
        let mut out = Vec::new();
        for (name, guard) in &self.metrics {
            match report.metrics.get(name) {
                Some(&new) if guard.admits(new) => {}
                new => out.push(Violation {
                    entry: self.label(),
                    metric: name.clone(),
                    guard: Some(guard.clone()),
                    new: new.copied(),
                }),
            }
        }
        for (name, &new) in &report.metrics {
            if !self.metrics.contains_key(name) {
                out.push(Violation {
                    entry: self.label(),
                    metric: name.clone(),
                    guard: None,
                    new: Some(new),
                });
            }
        }
        out
    }

    /// The entry rewritten from a fresh run: every printed metric with its new value; kinds,
    /// tolerances and floors kept where the metric was guarded before.
    pub fn updated(&self, report: &ValidationReport) -> Entry {
        let metrics = report
            .metrics
            .iter()
            .map(|(name, &value)| {
                let guard = match self.metrics.get(name) {
                    Some(old) => Guard {
                        value,
                        ..old.clone()
                    },
                    None => Guard::new(name, value),
                };
                (name.clone(), guard)
            })
            .collect();
        Entry {
            metrics,
            ..self.clone()
        }
    }
}

/// A metric outside its guard.
#[derive(Debug, Clone, PartialEq)]
pub struct Violation {
    /// The entry's label.
    pub entry: String,
    /// Metric name.
    pub metric: String,
    /// The guard (None: the metric is printed but not guarded).
    pub guard: Option<Guard>,
    /// The new value (None: the run no longer prints it).
    pub new: Option<Real>,
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (&self.guard, self.new) {
            (Some(g), Some(new)) => {
                let (lo, hi) = g.allowed();
                let change = if g.value != 0.0 {
                    format!(" ({:+.2} %)", 100.0 * (new - g.value) / g.value.abs())
                } else {
                    String::new()
                };
                let range = match g.kind {
                    MetricKind::Error => format!("at most {hi:.6e}"),
                    MetricKind::Score => format!("at least {lo:.6e}"),
                    MetricKind::Band => format!("within [{lo:.6e}, {hi:.6e}]"),
                };
                write!(
                    f,
                    "{}: {} = {new:.6e}{change}, baseline {:.6e} ({}, tolerance {} relative + {:e}: {range})",
                    self.entry, self.metric, g.value, g.kind, g.tolerance, g.floor
                )
            }
            (Some(g), None) => write!(
                f,
                "{}: {} is no longer printed (baseline {:.6e})",
                self.entry, self.metric, g.value
            ),
            (None, Some(new)) => write!(
                f,
                "{}: {} = {new:.6e} is printed but has no baseline (run `sph-cosim validate --update-baselines`)",
                self.entry, self.metric
            ),
            (None, None) => write!(f, "{}: {}", self.entry, self.metric),
        }
    }
}

/// The committed baseline file.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Baselines {
    /// Entries, in the file's order.
    #[serde(default, rename = "entry")]
    pub entries: Vec<Entry>,
}

/// Errors of reading, running or writing baselines.
#[derive(Debug, thiserror::Error)]
pub enum BaselineError {
    /// The file could not be read or written.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: String,
        /// The cause (in the message, so not also a source).
        cause: std::io::Error,
    },
    /// The file is not a valid baseline file.
    #[error("{0}")]
    Invalid(String),
    /// An entry's run failed.
    #[error("{entry}: the run failed: {cause}")]
    Run {
        /// The entry's label.
        entry: String,
        /// The cause (in the message, so not also a source).
        cause: Box<ValidationError>,
    },
}

/// What the file says of itself, written at its top.
const HEADER: &str = "\
# Validated figures guarded by the test command (tests/baselines.rs runs every entry through the
# code path of `sph-cosim validate --json` and fails naming the case, the metric, the baseline, the
# new value and the tolerance).
#
# Written by `sph-cosim validate --update-baselines [CASE]`: it reruns the entries (of CASE) and
# rewrites their values, keeping each metric's kind, tolerance and floor. Update only when a change
# is meant to move a figure, and say why in the commit; the diff of this file is the review.
# A new entry: add its case, resolution and integrator (and overrides) with no metrics, then update.
#
# kind = \"error\": smaller is better, fails above value * (1 + tolerance) + floor;
# kind = \"score\": larger is better, fails below value * (1 - tolerance) - floor;
# kind = \"band\":  a figure without a reference, fails outside value +- (tolerance * |value| + floor).
";

impl Baselines {
    /// Parses a baseline file; each entry's integrator must be known.
    pub fn parse(text: &str) -> Result<Self, BaselineError> {
        let b: Baselines =
            toml::from_str(text).map_err(|e| BaselineError::Invalid(e.to_string()))?;
        for e in &b.entries {
            e.options()?;
            for (name, g) in &e.metrics {
                let admissible = |x: Real| x.is_finite() && x >= 0.0;
                if !admissible(g.tolerance) || !admissible(g.floor) {
                    return Err(BaselineError::Invalid(format!(
                        "{}: {name}: tolerance and floor must be finite and >= 0",
                        e.label()
                    )));
                }
            }
        }
        Ok(b)
    }

    /// Reads a baseline file.
    pub fn read(path: &Path) -> Result<Self, BaselineError> {
        let text = std::fs::read_to_string(path).map_err(|cause| BaselineError::Io {
            path: path.display().to_string(),
            cause,
        })?;
        Self::parse(&text).map_err(|e| match e {
            BaselineError::Invalid(m) => BaselineError::Invalid(format!("{}: {m}", path.display())),
            e => e,
        })
    }

    /// The file's text: the header, then the entries, one line per metric (an inline table), so
    /// that an update reads as a diff of figures. Values are written in Rust's shortest form that
    /// parses back to the same bits.
    pub fn to_toml(&self) -> Result<String, BaselineError> {
        use std::fmt::Write;
        let string =
            |s: &str| serde_json::to_string(s).map_err(|e| BaselineError::Invalid(e.to_string()));
        for e in &self.entries {
            if let Some((name, _)) = e.metrics.iter().find(|(_, g)| !g.value.is_finite()) {
                return Err(BaselineError::Invalid(format!(
                    "{}: {name} is not finite; a baseline needs a finite value",
                    e.label()
                )));
            }
        }
        let mut out = String::from(HEADER);
        for e in &self.entries {
            let _ = write!(
                out,
                "\n[[entry]]\ncase = {}\nresolution = {}\nintegrator = {}\n",
                string(&e.case)?,
                e.resolution,
                string(&e.integrator)?
            );
            if !e.overrides.is_empty() {
                let o: Result<Vec<String>, _> = e.overrides.iter().map(|o| string(o)).collect();
                let _ = writeln!(out, "overrides = [{}]", o?.join(", "));
            }
            if !e.metrics.is_empty() {
                out.push_str("[entry.metrics]\n");
            }
            for (name, g) in &e.metrics {
                let _ = writeln!(
                    out,
                    "{name} = {{ value = {:?}, kind = \"{}\", tolerance = {:?}, floor = {:?} }}",
                    g.value, g.kind, g.tolerance, g.floor
                );
            }
        }
        // What is written must read back as it was (a non-finite tolerance or floor would not
        // parse).
        if Self::parse(&out)? != *self {
            return Err(BaselineError::Invalid(
                "the baseline file does not read back as written".into(),
            ));
        }
        Ok(out)
    }

    /// Writes the file.
    pub fn write(&self, path: &Path) -> Result<(), BaselineError> {
        std::fs::write(path, self.to_toml()?).map_err(|cause| BaselineError::Io {
            path: path.display().to_string(),
            cause,
        })
    }

    /// The entries of `case` (all of them for None).
    pub fn of_case<'a>(&'a self, case: Option<&'a str>) -> impl Iterator<Item = &'a Entry> + 'a {
        self.entries
            .iter()
            .filter(move |e| case.is_none_or(|c| e.case == c))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(metrics: &[(&str, Real)]) -> ValidationReport {
        ValidationReport {
            case: "taylor_green".into(),
            resolution: 16,
            integrator: "rk4".into(),
            particles: 0,
            steps: 0,
            wall_seconds: 0.0,
            passes: vec![],
            metrics: metrics.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
            probes: Default::default(),
            plot: None,
            reference: String::new(),
            end_time: 0.0,
            threads: 1,
            pair_interactions_per_second_per_core: 0.0,
            particle_steps_per_second: 0.0,
            rhs_evaluations: 0,
            shift_limit_hit_fraction: 0.0,
            crowded_steps: 0,
            pass_seconds: BTreeMap::new(),
            solid_pass_fraction: 0.0,
            ghost_pair_fraction: 0.0,
            solid_cost_fraction: 0.0,
        }
    }

    #[test]
    fn kinds_follow_the_metric_names() {
        assert_eq!(MetricKind::of("max_speed_rel_error"), MetricKind::Error);
        assert_eq!(MetricKind::of("cd_mean_rel_diff"), MetricKind::Error);
        assert_eq!(
            MetricKind::of("speed_change_per_resolution"),
            MetricKind::Error
        );
        assert_eq!(MetricKind::of("max_density_deviation"), MetricKind::Error);
        assert_eq!(
            MetricKind::of("interface_pressure_noise"),
            MetricKind::Error
        );
        assert_eq!(
            MetricKind::of("interface_pressure_noise_ratio"),
            MetricKind::Error
        );
        assert_eq!(MetricKind::of("surface_flags_inside_t0"), MetricKind::Error);
        assert_eq!(
            MetricKind::of("surface_ring_detected_fraction_t0"),
            MetricKind::Score
        );
        for band in [
            "cruise_speed",
            "ct_mean",
            "cd_mean",
            "strouhal",
            "draft_exact",
        ] {
            assert_eq!(MetricKind::of(band), MetricKind::Band, "{band}");
        }
    }

    #[test]
    fn guards_fail_beyond_their_tolerance_only() {
        let e = Guard {
            value: 0.01,
            kind: MetricKind::Error,
            tolerance: 0.05,
            floor: 0.0,
        };
        assert!(e.admits(0.0) && e.admits(0.0105) && !e.admits(0.0106));
        assert!(!e.admits(Real::NAN));
        let b = Guard {
            kind: MetricKind::Band,
            tolerance: 0.03,
            ..e.clone()
        };
        assert!(b.admits(0.0097) && b.admits(0.0103));
        assert!(!b.admits(0.0096) && !b.admits(0.0104));
        let s = Guard {
            kind: MetricKind::Score,
            value: 1.0,
            ..e
        };
        assert!(s.admits(0.96) && s.admits(2.0) && !s.admits(0.94));
    }

    #[test]
    fn a_check_names_the_entry_metric_baseline_new_value_and_tolerance() {
        let entry = Entry {
            case: "taylor_green".into(),
            resolution: 16,
            integrator: "rk4".into(),
            overrides: vec!["time.end=0.1".into()],
            metrics: [
                (
                    "max_speed_rel_error".to_string(),
                    Guard::new("max_speed_rel_error", 0.01),
                ),
                ("gone".to_string(), Guard::new("gone", 1.0)),
            ]
            .into_iter()
            .collect(),
        };
        let r = report(&[("max_speed_rel_error", 0.02), ("new_metric", 3.0)]);
        let v = entry.check(&r);
        assert_eq!(v.len(), 3, "{v:?}");
        let first = v[1].to_string();
        assert!(
            first.contains("taylor_green --resolution 16 --integrator rk4 --set time.end=0.1")
                && first.contains("max_speed_rel_error = 2.000000e-2")
                && first.contains("baseline 1.000000e-2")
                && first.contains("tolerance 0.05"),
            "{first}"
        );
        assert!(v[0].to_string().contains("no longer printed"));
        assert!(v[2].to_string().contains("has no baseline"));
        // The update keeps the tolerances and takes every printed metric.
        let u = entry.updated(&r);
        assert!(u.check(&r).is_empty());
        assert_eq!(u.metrics["max_speed_rel_error"].tolerance, 0.05);
    }

    #[test]
    fn the_file_round_trips_bit_for_bit() {
        let mut b = Baselines::default();
        b.entries.push(Entry {
            case: "dam_break".into(),
            resolution: 8,
            integrator: "leapfrog".into(),
            overrides: vec![],
            metrics: [(
                "front_max_rel_error".to_string(),
                Guard::new("front_max_rel_error", 0.1 + 0.2),
            )]
            .into_iter()
            .collect(),
        });
        let text = b.to_toml().unwrap();
        let back = Baselines::parse(&text).unwrap();
        assert_eq!(back, b);
        assert_eq!(
            back.entries[0].metrics["front_max_rel_error"]
                .value
                .to_bits(),
            (0.1f64 + 0.2).to_bits()
        );
        assert!(Baselines::parse(
            "[[entry]]\ncase = \"x\"\nresolution = 8\nintegrator = \"euler\"\n"
        )
        .is_err());
    }
}
