//! `sph-cosim report`: every validation case at three or more resolutions with each integrator
//! (and, in the full plan, δ-SPH without the density-gradient correction), written as
//! `REPORT.md` (tables, observed orders of convergence), `error_vs_runtime.png` (error against
//! wall time, log–log, one panel per case) and `results.json` (every run; also the cache that
//! lets an interrupted report resume).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::peers::{ratio_table, read_peers, run_peers, write_into_page, PeerRecord};
use super::plots::{grid_png, Panel, Series};
use super::validation::{run_case, ValidationOptions, CASES};
use crate::math::Real;
use crate::solver::Integrator;

/// A way of running every case: a name, its integrator and the further scene overrides it applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Mode {
    /// Name in the tables and the legend.
    pub name: &'static str,
    /// The integrator.
    pub integrator: Integrator,
    /// Further scene overrides (`key=value`).
    pub overrides: &'static [&'static str],
}

impl Mode {
    /// Every override of the mode, the integrator's first.
    fn all_overrides(&self) -> Vec<String> {
        std::iter::once(format!(
            "numerics.integrator=\"{}\"",
            self.integrator.name()
        ))
        .chain(self.overrides.iter().map(|s| s.to_string()))
        .collect()
    }
}

/// RK4 (spec §5, CFL 1).
pub const RK4: Mode = Mode {
    name: "rk4",
    integrator: Integrator::Rk4,
    overrides: &[],
};
/// The cheaper symplectic leapfrog (CFL 0.35, one right-hand side per step).
pub const LEAPFROG: Mode = Mode {
    name: "leapfrog",
    integrator: Integrator::Leapfrog,
    overrides: &[],
};
/// RK4 with plain δ-SPH diffusion (no renormalised density gradient in ψ_ij, spec §4).
pub const RK4_PLAIN_DELTA: Mode = Mode {
    name: "rk4_plain_delta",
    integrator: Integrator::Rk4,
    overrides: &["numerics.density_gradient_correction=false"],
};

/// One case of the plan: its resolutions, extra overrides (a shorter run in the quick plan) and
/// the error metrics it is judged by (the first is plotted).
#[derive(Debug, Clone, PartialEq)]
pub struct CasePlan {
    /// Validation case name.
    pub case: &'static str,
    /// `--resolution` values, coarse to fine.
    pub resolutions: Vec<u32>,
    /// Overrides on top of the mode's.
    pub overrides: Vec<String>,
    /// Error metrics from `validate` (smaller is better), the plotted one first.
    pub errors: &'static [&'static str],
    /// Values without a reference whose error is their relative change from the finest run of
    /// the same mode (`<name>_change_from_finest`).
    pub self_converged: &'static [&'static str],
}

/// The cases, resolutions and modes of a report. `quick`: coarse resolutions and short runs
/// (a few minutes in all on 2 cores, what CI runs); otherwise the resolutions of the table in
/// `docs/validation-studies.md` (hours on 2 cores).
pub fn plan(quick: bool) -> (Vec<CasePlan>, Vec<Mode>) {
    let c = |case, res: &[u32], end: Option<&str>, errors, self_converged| CasePlan {
        case,
        resolutions: res.to_vec(),
        overrides: end
            .map(|e| vec![format!("time.end={e}")])
            .unwrap_or_default(),
        errors,
        self_converged,
    };
    const TG: &[&str] = &["l1_velocity_rel_error", "kinetic_energy_rel_error"];
    const VORTEX: &[&str] = &["core_circulation_rel_error", "l1_velocity_rel_error"];
    const DROP: &[&str] = &["semi_major_rel_error"];
    const HYDRO: &[&str] = &["bottom_pressure_rel_error", "max_speed_over_sqrt_gh"];
    const DAM: &[&str] = &["front_max_rel_error"];
    const CAVITY: &[&str] = &["u_centerline_max_abs_error", "v_centerline_max_abs_error"];
    const FLOAT: &[&str] = &["draft_rel_error"];
    const CYL: &[&str] = &[
        "cd_mean_rel_diff",
        "cl_amplitude_rel_diff",
        "strouhal_rel_diff",
    ];
    const FISH: &[&str] = &["speed_change_per_resolution"];
    const NONE: &[&str] = &[];
    if quick {
        let cases = vec![
            c("taylor_green", &[12, 16, 24], Some("0.1"), TG, NONE),
            c("vortex_advection", &[16, 24, 32], Some("0.1"), VORTEX, NONE),
            c("elliptical_drop", &[12, 16, 24], Some("0.0025"), DROP, NONE),
            c("hydrostatic", &[8, 12, 16], Some("0.5"), HYDRO, NONE),
            c("dam_break", &[8, 12, 16], None, DAM, NONE),
            c(
                "dam_break_cl",
                &[10, 14, 20],
                Some("0.9"),
                &["impact_time_error", "first_peak_rel_error"],
                NONE,
            ),
            c("cavity", &[10, 14, 20], Some("0.5"), CAVITY, NONE),
            c("floating_body", &[6, 8, 12], Some("0.2"), FLOAT, NONE),
            c("cylinder_re100", &[4, 6, 8], Some("1.0"), CYL, &["cd_mean"]),
            c(
                "cylinder_re100_unbounded",
                &[8, 10, 12],
                Some("1.0"),
                CYL,
                &["cd_mean"],
            ),
            c(
                "fish_free",
                &[6, 8, 10],
                Some("0.6"),
                FISH,
                &["cruise_speed"],
            ),
            c(
                "fish_tethered",
                &[6, 8, 10],
                Some("0.6"),
                NONE,
                &["ct_mean"],
            ),
            c(
                "fish_control",
                &[8, 10, 12],
                Some("2.0"),
                &["slip_ratio_rel_diff"],
                &["cruise_speed"],
            ),
            c(
                "fish_surface",
                &[8, 10, 12],
                Some("2.0"),
                NONE,
                &["cruise_speed"],
            ),
            c(
                "school_pair",
                &[8, 10, 12],
                Some("2.0"),
                NONE,
                &["follower_mean_power"],
            ),
        ];
        (cases, vec![RK4, LEAPFROG])
    } else {
        let cases = vec![
            c("taylor_green", &[25, 50, 100], None, TG, NONE),
            c("vortex_advection", &[20, 40, 80], None, VORTEX, NONE),
            c("elliptical_drop", &[20, 40, 80], None, DROP, NONE),
            c("hydrostatic", &[10, 20, 40], Some("5.0"), HYDRO, NONE),
            c("dam_break", &[10, 20, 40], None, DAM, NONE),
            c(
                "dam_break_cl",
                &[20, 30, 50],
                None,
                &[
                    "impact_time_error",
                    "first_peak_rel_error",
                    "plateau_rel_error",
                ],
                NONE,
            ),
            c("cavity", &[20, 30, 40], Some("10.0"), CAVITY, NONE),
            c("floating_body", &[10, 14, 20], Some("2.0"), FLOAT, NONE),
            c(
                "cylinder_re100",
                &[6, 8, 10],
                Some("40.0"),
                CYL,
                &["cd_mean"],
            ),
            c(
                "cylinder_re100_unbounded",
                &[10, 14, 20],
                None,
                CYL,
                &["cd_mean"],
            ),
            c(
                "fish_free",
                &[10, 14, 20],
                Some("2.78"),
                FISH,
                &["cruise_speed"],
            ),
            c(
                "fish_tethered",
                &[10, 14, 20],
                Some("1.39"),
                NONE,
                &["ct_mean"],
            ),
            c(
                "fish_control",
                &[10, 14, 20],
                Some("10.0"),
                &["slip_ratio_rel_diff"],
                &["cruise_speed"],
            ),
            c("fish_surface", &[10, 14, 20], None, NONE, &["cruise_speed"]),
            c(
                "school_pair",
                &[12, 16, 20],
                None,
                NONE,
                &["follower_mean_power"],
            ),
        ];
        (cases, vec![RK4, LEAPFROG, RK4_PLAIN_DELTA])
    }
}

/// One run of the report (an entry of `results.json`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RunRecord {
    /// Cache key: case, mode, resolution and every override.
    pub key: String,
    /// Validation case.
    pub case: String,
    /// Mode name.
    pub mode: String,
    /// Integrator of the run.
    pub integrator: String,
    /// Particles per reference length.
    pub resolution: u32,
    /// Fluid particles.
    pub particles: usize,
    /// Time steps.
    pub steps: u64,
    /// Wall seconds of the run.
    pub wall_seconds: Real,
    /// Simulated end time.
    pub end_time: Real,
    /// `validate`'s metrics (non-finite values left out).
    pub metrics: BTreeMap<String, Real>,
    /// `ok`, or `failed` when a guard stopped the run.
    pub status: String,
    /// The failure's diagnostic (empty when ok).
    pub message: String,
    /// [`scene_fingerprint`] of the case file the run used (empty in caches written before it was
    /// recorded, which therefore run again).
    #[serde(default)]
    pub scene: String,
    /// The git commit of the binary that made the run (empty in older caches and outside a git
    /// checkout): a cached run is reused while its case file is unchanged, so this says which
    /// code its figures come from.
    #[serde(default)]
    pub commit: String,
}

/// The git commit this binary was built from (empty outside a git checkout).
pub const COMMIT: &str = env!("SPH_COSIM_COMMIT");

/// `results.json`: the machine and every run.
#[derive(Debug, Clone, Serialize, Deserialize, Default)]
pub struct Results {
    /// `quick` or `full`.
    pub plan: String,
    /// CPU model and core count of the last machine that added runs.
    pub machine: String,
    /// Rayon threads of the runs.
    pub threads: usize,
    /// The runs, in plan order.
    pub runs: Vec<RunRecord>,
}

/// Options of [`run_report`].
#[derive(Debug, Clone)]
pub struct ReportOptions {
    /// Only these cases (all when empty).
    pub cases: Vec<String>,
    /// The quick plan.
    pub quick: bool,
    /// Output folder (created).
    pub out: PathBuf,
    /// Also write the validation page ([`validation_page`]) to this file.
    pub validation: Option<PathBuf>,
    /// Run PySPH's examples beside ours ([`super::peers`]) with this Python.
    pub peers: Option<PathBuf>,
    /// Write the peers' ratio table into this page's `<!-- peers -->` block.
    pub performance: Option<PathBuf>,
}

/// Errors of a report.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A case name not in the plan.
    #[error("unknown case `{0}` for the report (cases: {1})")]
    UnknownCase(String, String),
    /// Files could not be written or read.
    #[error("{0}: {1}")]
    Io(String, std::io::Error),
    /// The cache could not be encoded.
    #[error("results.json: {0}")]
    Json(#[from] serde_json::Error),
    /// A peer comparison (`--peers`) could not be run.
    #[error("--peers: {0}")]
    Peer(String),
}

/// The machine: CPU model (from /proc/cpuinfo where there is one) and logical cores.
pub fn machine() -> String {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, m)| m.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    format!("{model}, {cores} logical cores, {}", std::env::consts::OS)
}

fn key(plan: &CasePlan, mode: &Mode, res: u32) -> String {
    let mut parts = vec![
        plan.case.to_string(),
        mode.name.to_string(),
        res.to_string(),
    ];
    parts.extend(mode.all_overrides());
    parts.extend(plan.overrides.iter().cloned());
    parts.join("|")
}

/// Fingerprint of a built-in case's scene: FNV-1a (64 bit) of its TOML table written back out, so
/// comments and layout do not count but every value does. A cached run whose fingerprint differs
/// from the case file's now ran an older version of the case and is run again. Empty for a case
/// that is not built in or does not parse (then nothing matches it either).
pub fn scene_fingerprint(case: &str) -> String {
    crate::scene::builtin_source(case)
        .map(source_fingerprint)
        .unwrap_or_default()
}

/// [`scene_fingerprint`] of a TOML text.
fn source_fingerprint(src: &str) -> String {
    let Some(text) = src
        .parse::<toml::Table>()
        .ok()
        .and_then(|t| toml::to_string(&t).ok())
    else {
        return String::new();
    };
    let hash = text.bytes().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    });
    format!("{hash:016x}")
}

fn read_cache(path: &Path) -> Results {
    std::fs::read_to_string(path)
        .ok()
        .and_then(|s| serde_json::from_str(&s).ok())
        .unwrap_or_default()
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).map_err(|e| ReportError::Io(tmp.display().to_string(), e))?;
    std::fs::rename(&tmp, path).map_err(|e| ReportError::Io(path.display().to_string(), e))
}

/// Runs the plan (skipping runs `results.json` in `out` already holds), writes the three files and
/// returns the results. `log` receives one line per run.
pub fn run_report(
    options: &ReportOptions,
    mut log: impl FnMut(&str),
) -> Result<Results, ReportError> {
    let (mut cases, modes) = plan(options.quick);
    if !options.cases.is_empty() {
        let names: Vec<&str> = cases.iter().map(|c| c.case).collect();
        for c in &options.cases {
            if !names.contains(&c.as_str()) {
                return Err(ReportError::UnknownCase(c.clone(), names.join(", ")));
            }
        }
        cases.retain(|c| options.cases.iter().any(|n| n == c.case));
    }
    std::fs::create_dir_all(&options.out)
        .map_err(|e| ReportError::Io(options.out.display().to_string(), e))?;
    if let Some(dir) = options.validation.as_ref().and_then(|p| p.parent()) {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir)
                .map_err(|e| ReportError::Io(dir.display().to_string(), e))?;
        }
    }
    let cache_path = options.out.join("results.json");
    let cached = read_cache(&cache_path);
    let mut results = Results {
        plan: if options.quick { "quick" } else { "full" }.to_string(),
        machine: machine(),
        threads: rayon::current_num_threads(),
        runs: Vec::new(),
    };
    let total: usize = cases.iter().map(|c| c.resolutions.len()).sum::<usize>() * modes.len();
    let mut k = 0;
    for plan in &cases {
        let scene = scene_fingerprint(plan.case);
        for mode in &modes {
            for &res in &plan.resolutions {
                k += 1;
                let key = key(plan, mode, res);
                let hit = cached.runs.iter().find(|r| r.key == key);
                match hit {
                    Some(r) if !scene.is_empty() && r.scene == scene => {
                        log(&format!(
                            "[{k}/{total}] {} {} resolution {res}: cached ({:.1} s)",
                            plan.case, mode.name, r.wall_seconds
                        ));
                        results.runs.push(r.clone());
                        continue;
                    }
                    Some(_) => log(&format!(
                        "[{k}/{total}] {} {} resolution {res}: the case file changed since the \
                         cached run; running it again ...",
                        plan.case, mode.name
                    )),
                    None => log(&format!(
                        "[{k}/{total}] {} {} resolution {res} ...",
                        plan.case, mode.name
                    )),
                }
                let mut record = run_one(plan, mode, res, key);
                record.scene = scene.clone();
                let first = plan
                    .errors
                    .first()
                    .or(plan.self_converged.first())
                    .copied()
                    .unwrap_or("");
                log(&format!(
                    "[{k}/{total}] {} {} resolution {res}: {} in {:.1} s, {} particles, {} steps{}",
                    plan.case,
                    mode.name,
                    record.status,
                    record.wall_seconds,
                    record.particles,
                    record.steps,
                    match record.metrics.get(first) {
                        Some(v) => format!(", {first} {v:.3e}"),
                        None if !record.message.is_empty() => format!(": {}", record.message),
                        None => String::new(),
                    }
                ));
                results.runs.push(record);
                write_cache(&cache_path, &results, &cached)?;
            }
        }
    }
    write_cache(&cache_path, &results, &cached)?;
    if let Some(python) = &options.peers {
        run_peers(&options.out, python, &mut log)?;
    }
    let peers = read_peers(&options.out);
    if let Some(page) = &options.performance {
        write_into_page(page, &ratio_table(&peers))?;
    }
    let table = derived(&cases, &results.runs);
    write_atomic(
        &options.out.join("REPORT.md"),
        markdown(&cases, &modes, &results, &table, &peers).as_bytes(),
    )?;
    let panels = panels(&cases, &modes, &table, &peers);
    write_atomic(
        &options.out.join("error_vs_runtime.png"),
        &grid_png(&panels, 3, 360, 260),
    )?;
    for (plan, panel) in cases.iter().zip(&panels) {
        write_atomic(
            &options.out.join(format!("{}.png", plan.case)),
            &grid_png(std::slice::from_ref(panel), 1, 520, 340),
        )?;
    }
    if let Some(page) = &options.validation {
        let images = relative_dir(page, &options.out);
        write_atomic(
            page,
            validation_page(&cases, &modes, &results, &table, &peers, &images).as_bytes(),
        )?;
    }
    Ok(results)
}

/// Writes `results.json`: this plan's runs, then the cached runs of other cases or plans (a
/// `--cases` subset must not drop them; the tables and the plot show this plan's runs only).
fn write_cache(path: &Path, results: &Results, cached: &Results) -> Result<(), ReportError> {
    let mut all = results.clone();
    all.runs.extend(
        cached
            .runs
            .iter()
            .filter(|r| !results.runs.iter().any(|p| p.key == r.key))
            .cloned(),
    );
    write_atomic(path, serde_json::to_string_pretty(&all)?.as_bytes())
}

fn run_one(plan: &CasePlan, mode: &Mode, res: u32, key: String) -> RunRecord {
    let mut overrides = mode.all_overrides();
    overrides.extend(plan.overrides.iter().cloned());
    let options = ValidationOptions {
        resolution: Some(res),
        integrator: None,
        overrides,
    };
    let start = std::time::Instant::now();
    match run_case(plan.case, &options, |_, _| {}) {
        Ok(r) => RunRecord {
            key,
            case: r.case,
            mode: mode.name.to_string(),
            integrator: r.integrator,
            resolution: r.resolution,
            particles: r.particles,
            steps: r.steps,
            wall_seconds: r.wall_seconds,
            end_time: r.end_time,
            metrics: r
                .metrics
                .into_iter()
                .filter(|(_, v)| v.is_finite())
                .collect(),
            status: "ok".into(),
            message: String::new(),
            scene: String::new(),
            commit: COMMIT.to_string(),
        },
        Err(e) => RunRecord {
            key,
            case: plan.case.to_string(),
            mode: mode.name.to_string(),
            integrator: mode.integrator.name().to_string(),
            resolution: res,
            particles: 0,
            steps: 0,
            wall_seconds: start.elapsed().as_secs_f64(),
            end_time: 0.0,
            metrics: BTreeMap::new(),
            status: "failed".into(),
            message: e.to_string(),
            scene: String::new(),
            commit: COMMIT.to_string(),
        },
    }
}

/// The error metrics of every run, with the self-convergence errors added: for each value in
/// [`CasePlan::self_converged`], `<name>_change_from_finest` = |v − v_finest| / |v_finest| over
/// the same mode's runs (absent at the finest).
pub fn derived(cases: &[CasePlan], runs: &[RunRecord]) -> Vec<(RunRecord, BTreeMap<String, Real>)> {
    runs.iter()
        .map(|r| {
            let mut errors = BTreeMap::new();
            let Some(plan) = cases.iter().find(|c| c.case == r.case) else {
                return (r.clone(), errors);
            };
            for &e in plan.errors {
                if let Some(&v) = r.metrics.get(e) {
                    errors.insert(e.to_string(), v);
                }
            }
            for &name in plan.self_converged {
                let finest = runs
                    .iter()
                    .filter(|o| o.case == r.case && o.mode == r.mode && o.status == "ok")
                    .max_by_key(|o| o.resolution);
                if let (Some(f), Some(&v)) = (finest, r.metrics.get(name)) {
                    if let Some(&vf) = f.metrics.get(name) {
                        if f.resolution != r.resolution && vf != 0.0 {
                            errors.insert(
                                format!("{name}_change_from_finest"),
                                ((v - vf) / vf).abs(),
                            );
                        }
                    }
                }
            }
            (r.clone(), errors)
        })
        .collect()
}

/// Whether a figure is a self-convergence figure: a relative change between two runs of the same
/// case (`speed_change_per_resolution`, `<name>_change_from_finest`), not an error against a
/// reference. It is labelled as such and gets no observed order.
pub fn is_self_convergence(name: &str) -> bool {
    name == "speed_change_per_resolution" || name.ends_with("_change_from_finest")
}

/// A figure's name as the report's tables show it.
fn label(name: &str) -> String {
    if is_self_convergence(name) {
        format!("{name} (self-convergence)")
    } else {
        name.to_string()
    }
}

/// The error names of a case, in order: the plan's metrics, then the self-convergence ones.
fn error_names(plan: &CasePlan) -> Vec<String> {
    plan.errors
        .iter()
        .map(|s| s.to_string())
        .chain(
            plan.self_converged
                .iter()
                .map(|s| format!("{s}_change_from_finest")),
        )
        .collect()
}

/// The observed order p of e ~ N^(−p) (N = resolution): minus the least-squares slope of ln e
/// against ln N over the runs with a positive error; None with fewer than two.
pub fn observed_order(points: &[(u32, Real)]) -> Option<Real> {
    let pts: Vec<(Real, Real)> = points
        .iter()
        .filter(|(n, e)| *n > 0 && e.is_finite() && *e > 0.0)
        .map(|&(n, e)| ((n as Real).ln(), e.ln()))
        .collect();
    if pts.len() < 2 {
        return None;
    }
    let m = pts.len() as Real;
    let (sx, sy) = pts
        .iter()
        .fold((0.0, 0.0), |(a, b), &(x, y)| (a + x, b + y));
    let (mx, my) = (sx / m, sy / m);
    let sxx: Real = pts.iter().map(|&(x, _)| (x - mx) * (x - mx)).sum();
    let sxy: Real = pts.iter().map(|&(x, y)| (x - mx) * (y - my)).sum();
    (sxx > 0.0).then(|| -sxy / sxx)
}

fn markdown(
    cases: &[CasePlan],
    modes: &[Mode],
    results: &Results,
    table: &[(RunRecord, BTreeMap<String, Real>)],
    peers: &[PeerRecord],
) -> String {
    let mut s = String::new();
    s.push_str("# Error against run time\n\n");
    s.push_str(&format!(
        "Plan `{}`, {} threads on {}. Written by `sph-cosim report{}` (release build). Wall \
         seconds include the set-up. `observed order` p fits e ~ N^-p over the resolutions N, for \
         errors against a reference only. Figures marked (self-convergence) are the relative \
         change between two runs of the same case (`speed_change_per_resolution`: against the \
         run at 2/3 of the resolution; `*_change_from_finest`: against the finest run of the \
         plan); they are not errors and have no order.\n\n",
        results.plan,
        results.threads,
        results.machine,
        if results.plan == "quick" {
            " --quick"
        } else {
            ""
        }
    ));
    s.push_str("![error against wall time](error_vs_runtime.png)\n\n");
    s.push_str(&summary(cases, modes, table));
    for plan in cases {
        s.push_str(&format!("## {}\n\n", plan.case));
        s.push_str(&case_section(plan, modes, table));
    }
    s.push_str(&peers_section(peers));
    s
}

/// The path of `dir` as seen from the folder of `page` (both as given, relative to the same
/// working directory or absolute), with a trailing `/` unless empty.
fn relative_dir(page: &Path, dir: &Path) -> String {
    let base: Vec<_> = page
        .parent()
        .map(|p| p.components().collect())
        .unwrap_or_default();
    let target: Vec<_> = dir.components().collect();
    let common = base.iter().zip(&target).take_while(|(a, b)| a == b).count();
    let mut parts: Vec<String> = vec!["..".to_string(); base.len() - common];
    parts.extend(
        target[common..]
            .iter()
            .map(|c| c.as_os_str().to_string_lossy().into_owned()),
    );
    if parts.is_empty() {
        String::new()
    } else {
        format!("{}/", parts.join("/"))
    }
}

/// The validation page (`report --validation FILE`, the project's `docs/validation.md`): every case
/// of the plan with its reference, its plot (its first error against wall time, `images` +
/// `CASE.png`) and its table, after the summary; generated from the runs, so a second report on
/// an unchanged tree (every run cached) writes it again byte for byte.
pub fn validation_page(
    cases: &[CasePlan],
    modes: &[Mode],
    results: &Results,
    table: &[(RunRecord, BTreeMap<String, Real>)],
    peers: &[PeerRecord],
    images: &str,
) -> String {
    let mut s = String::from(
        "# Validation

",
    );
    s.push_str(&format!(
        "Written by `sph-cosim report{}` from its runs (plan `{}`, {} threads on {}; release \
         build); do not edit by hand, run the report again. Each case is run at three \
         resolutions with each mode (`rk4`; `leapfrog`; `rk4_plain_delta`, RK4 with plain δ-SPH \
         diffusion); a run is reused from `results.json` while its case file is unchanged, and \
         the `commit` column says which build made it. Wall seconds include the set-up. \
         `observed order` p fits e ~ N^-p over the resolutions N, for errors against a reference \
         only; figures marked (self-convergence) compare runs of the same case and have no \
         order. Studies beyond this plan (registration on the lattice, bodies at an angle, \
         longer and finer runs) are in `validation-studies.md`; the swimming fish in \
         `swimming.md`.\n\n",
        if results.plan == "quick" {
            " --quick"
        } else {
            ""
        },
        results.plan,
        results.threads,
        results.machine,
    ));
    s.push_str(&format!(
        "![error against wall time]({images}error_vs_runtime.png)

"
    ));
    s.push_str(&summary(cases, modes, table));
    for plan in cases {
        s.push_str(&format!(
            "## {}

",
            plan.case
        ));
        if let Some((_, reference)) = CASES.iter().find(|(name, _)| *name == plan.case) {
            s.push_str(&format!(
                "Reference: {reference}.

"
            ));
        }
        s.push_str(&format!(
            "![{} error against wall time]({images}{}.png)

",
            plan.case, plan.case
        ));
        s.push_str(&case_section(plan, modes, table));
    }
    s.push_str(&peers_section(peers));
    s
}

/// The peers' ratio table as a section (empty without peers).
fn peers_section(peers: &[PeerRecord]) -> String {
    if peers.is_empty() {
        return String::new();
    }
    format!(
        "## Peers\n\nPySPH's own examples beside sph-cosim's RK4 at the same resolution, scored \
         by the same metric (`scripts/peers/pysph_peer.py`); their points are on the panels \
         above.\n\n{}\n",
        ratio_table(peers)
    )
}

/// One case's table (every run of the plan with its metrics, wall time, status and the commit of
/// the binary that made it) and its observed orders.
fn case_section(
    plan: &CasePlan,
    modes: &[Mode],
    table: &[(RunRecord, BTreeMap<String, Real>)],
) -> String {
    let mut s = String::new();
    let names = error_names(plan);
    if !plan.overrides.is_empty() {
        s.push_str(&format!("Overrides: `{}`.\n\n", plan.overrides.join(" ")));
    }
    s.push_str("| resolution | mode | integrator | particles | steps | wall s |");
    for n in &names {
        s.push_str(&format!(" {} |", label(n)));
    }
    s.push_str(" status | commit |\n|---|---|---|---|---|---|");
    for _ in &names {
        s.push_str("---|");
    }
    s.push_str("---|---|\n");
    for mode in modes {
        for (r, e) in table
            .iter()
            .filter(|(r, _)| r.case == plan.case && r.mode == mode.name)
        {
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {:.2} |",
                r.resolution, r.mode, r.integrator, r.particles, r.steps, r.wall_seconds
            ));
            for n in &names {
                match e.get(n) {
                    Some(v) => s.push_str(&format!(" {v:.3e} |")),
                    None => s.push_str(" – |"),
                }
            }
            if r.status == "ok" {
                s.push_str(" ok |");
            } else {
                s.push_str(&format!(" {}: {} |", r.status, r.message.replace('|', "/")));
            }
            let commit = if r.commit.is_empty() {
                "–"
            } else {
                &r.commit
            };
            s.push_str(&format!(" {commit} |\n"));
        }
    }
    s.push('\n');
    for mode in modes {
        let orders: Vec<String> = names
            .iter()
            .filter(|n| !is_self_convergence(n))
            .map(|n| {
                let pts: Vec<(u32, Real)> = table
                    .iter()
                    .filter(|(r, _)| r.case == plan.case && r.mode == mode.name)
                    .filter_map(|(r, e)| e.get(n).map(|&v| (r.resolution, v)))
                    .collect();
                match observed_order(&pts) {
                    Some(p) => format!("{n} {p:.2}"),
                    None => format!("{n} –"),
                }
            })
            .collect();
        if !orders.is_empty() {
            s.push_str(&format!(
                "Observed order, {}: {}.\n\n",
                mode.name,
                orders.join(", ")
            ));
        }
    }
    s
}

/// The summary table: per case and mode, the plotted error and the wall time at each resolution
/// (coarse to fine) and the observed order.
pub fn summary(
    cases: &[CasePlan],
    modes: &[Mode],
    table: &[(RunRecord, BTreeMap<String, Real>)],
) -> String {
    let mut s = String::from(
        "## Summary\n\n| case | figure | mode | resolutions | value at each | wall s at each | observed order |\n|---|---|---|---|---|---|---|\n",
    );
    for plan in cases {
        let Some(metric) = error_names(plan).into_iter().next() else {
            continue;
        };
        for mode in modes {
            let rows: Vec<&(RunRecord, BTreeMap<String, Real>)> = table
                .iter()
                .filter(|(r, _)| r.case == plan.case && r.mode == mode.name)
                .collect();
            if rows.is_empty() {
                continue;
            }
            let res: Vec<String> = rows.iter().map(|(r, _)| r.resolution.to_string()).collect();
            let errs: Vec<String> = rows
                .iter()
                .map(|(r, e)| match e.get(&metric) {
                    Some(v) => format!("{v:.2e}"),
                    None if r.status != "ok" => "failed".into(),
                    None => "–".into(),
                })
                .collect();
            let walls: Vec<String> = rows
                .iter()
                .map(|(r, _)| format!("{:.1}", r.wall_seconds))
                .collect();
            let pts: Vec<(u32, Real)> = rows
                .iter()
                .filter_map(|(r, e)| e.get(&metric).map(|&v| (r.resolution, v)))
                .collect();
            let order = if is_self_convergence(&metric) {
                "– (self-convergence)".to_string()
            } else {
                observed_order(&pts).map_or("–".into(), |p| format!("{p:.2}"))
            };
            s.push_str(&format!(
                "| {} | `{metric}`{} | {} | {} | {} | {} | {order} |\n",
                plan.case,
                if is_self_convergence(&metric) {
                    " (self-convergence)"
                } else {
                    ""
                },
                mode.name,
                res.join(", "),
                errs.join(", "),
                walls.join(", "),
            ));
        }
    }
    s.push('\n');
    s
}

/// Each case's panel: its first error against wall time, a line per mode.
fn panels(
    cases: &[CasePlan],
    modes: &[Mode],
    table: &[(RunRecord, BTreeMap<String, Real>)],
    peers: &[PeerRecord],
) -> Vec<Panel> {
    cases
        .iter()
        .map(|plan| {
            let metric = error_names(plan).into_iter().next().unwrap_or_default();
            let mut series: Vec<Series> = modes
                .iter()
                .map(|m| Series {
                    label: m.name.to_string(),
                    points: table
                        .iter()
                        .filter(|(r, _)| r.case == plan.case && r.mode == m.name)
                        .filter_map(|(r, e)| e.get(&metric).map(|&v| (r.wall_seconds, v)))
                        .collect(),
                })
                .collect();
            // The peers of this case on the same axes: theirs and ours, one thread each.
            let pairs: Vec<&PeerRecord> = peers
                .iter()
                .filter(|p| p.case == plan.case && p.metric == metric)
                .collect();
            if let Some(first) = pairs.first() {
                series.push(Series {
                    label: format!("{} (1 thread)", first.peer),
                    points: pairs
                        .iter()
                        .map(|p| (p.peer_wall_seconds, p.peer_value))
                        .collect(),
                });
                series.push(Series {
                    label: "rk4 (1 thread)".into(),
                    points: pairs
                        .iter()
                        .map(|p| (p.ours_wall_seconds, p.ours_value))
                        .collect(),
                });
            }
            Panel {
                title: plan.case.to_string(),
                x_label: "wall time (s)".into(),
                y_label: label(&metric),
                series,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::validation::CASES;

    /// Every case `validate` knows is in the plan.
    fn plan_covers_every_case(quick: bool) -> bool {
        let (cases, _) = plan(quick);
        CASES
            .iter()
            .all(|(name, _)| cases.iter().any(|c| c.case == *name))
    }

    #[test]
    fn both_plans_cover_every_case_with_three_resolutions() {
        for quick in [true, false] {
            assert!(plan_covers_every_case(quick));
            let (cases, modes) = plan(quick);
            assert!(cases.iter().all(|c| c.resolutions.len() >= 3));
            assert!(modes.contains(&RK4) && modes.contains(&LEAPFROG));
        }
    }

    #[test]
    fn the_observed_order_of_a_power_law_is_its_exponent() {
        let pts: Vec<(u32, Real)> = [10u32, 20, 40]
            .iter()
            .map(|&n| (n, 3.0 * (n as Real).powf(-1.5)))
            .collect();
        let p = observed_order(&pts).unwrap_or(Real::NAN);
        assert!((p - 1.5).abs() < 1e-12, "{p}");
        assert_eq!(observed_order(&[(10, 0.1)]), None);
        assert_eq!(observed_order(&[(10, 0.0), (20, 0.1)]), None);
    }

    #[test]
    fn the_cache_fingerprint_follows_the_values_not_the_comments() {
        let a = source_fingerprint("# a comment\n[fluid]\nviscosity = 1e-3   # nu\n");
        assert_eq!(a, source_fingerprint("[fluid]\nviscosity=0.001\n"));
        assert_ne!(a, source_fingerprint("[fluid]\nviscosity = 2e-3\n"));
        assert_eq!(source_fingerprint("not toml ["), "");
        let all: Vec<String> = CASES.iter().map(|c| scene_fingerprint(c.0)).collect();
        assert!(all.iter().all(|f| f.len() == 16));
        let mut distinct = all.clone();
        distinct.sort();
        distinct.dedup();
        assert_eq!(distinct.len(), all.len());
    }

    #[test]
    fn self_convergence_errors_are_relative_to_the_finest_run() {
        let run = |res, v| RunRecord {
            key: format!("k{res}"),
            case: "fish_tethered".into(),
            mode: "rk4".into(),
            integrator: "rk4".into(),
            resolution: res,
            particles: 1,
            steps: 1,
            wall_seconds: 1.0,
            end_time: 1.0,
            metrics: [("ct_mean".to_string(), v)].into_iter().collect(),
            status: "ok".into(),
            message: String::new(),
            scene: String::new(),
            commit: String::new(),
        };
        let (cases, _) = plan(true);
        let runs = vec![run(8, 0.5), run(10, 0.45), run(14, 0.4)];
        let d = derived(&cases, &runs);
        let e = |k: usize| d[k].1.get("ct_mean_change_from_finest").copied();
        assert!((e(0).unwrap_or(0.0) - 0.25).abs() < 1e-12);
        assert!((e(1).unwrap_or(0.0) - 0.125).abs() < 1e-12);
        assert_eq!(e(2), None);
    }
}
