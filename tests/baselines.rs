//! The regression net: every entry of `tests/baselines.toml` is run through `validate`'s code path
//! and each metric it prints is checked against its committed baseline and tolerance. A failure
//! names the entry (case, resolution, integrator, overrides), the metric, the baseline value, the
//! new value and the tolerance. `sph-cosim validate --update-baselines` rewrites the file.

use std::path::Path;

use sph_cosim::report::baseline::Baselines;
use sph_cosim::report::validation::CASES;

fn baselines() -> Baselines {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/baselines.toml");
    Baselines::read(&path).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn every_validation_case_has_a_baseline_entry() {
    let b = baselines();
    for (case, _) in CASES {
        assert!(
            b.entries.iter().any(|e| e.case == *case),
            "no baseline entry for {case}"
        );
    }
    for e in &b.entries {
        assert!(
            CASES.iter().any(|(c, _)| *c == e.case),
            "{}: not a validation case",
            e.label()
        );
        assert!(!e.metrics.is_empty(), "{}: no metrics", e.label());
    }
}

#[test]
fn every_validated_figure_holds_its_baseline() {
    let b = baselines();
    let mut failures = Vec::new();
    let mut total = 0.0;
    for entry in &b.entries {
        let report = match entry.run() {
            Ok(r) => r,
            Err(e) => {
                failures.push(format!("{e}"));
                continue;
            }
        };
        total += report.wall_seconds;
        let violations = entry.check(&report);
        println!(
            "{}: {} metrics, {} outside tolerance, {} particles, {} steps, {:.2} s",
            entry.label(),
            report.metrics.len(),
            violations.len(),
            report.particles,
            report.steps,
            report.wall_seconds
        );
        failures.extend(violations.iter().map(ToString::to_string));
    }
    println!("{} baseline entries in {total:.1} s", b.entries.len());
    assert!(
        failures.is_empty(),
        "{} baseline failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
}
