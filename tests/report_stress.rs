//! `sph-cosim report --quick` and `sph-cosim stress --quick`, as CI runs them: the report writes its
//! three files with every validation case and both integrators; every stress case ends as the
//! envelope table expects (stable, or a clean DISCARD with the last good state kept); `bench --json`
//! reports its figures.

use std::process::Command;

use sph_cosim::report::validation::CASES;

fn sph(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sph-cosim"))
        .args(args)
        .env("RUST_BACKTRACE", "0")
        .output()
        .expect("run sph-cosim")
}

fn out_dir(name: &str) -> std::path::PathBuf {
    let d = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn report_quick_writes_every_case_and_integrator() {
    let dir = out_dir("report-quick");
    let d = dir.to_string_lossy().to_string();
    let o = sph(&["report", "--quick", "--out", &d]);
    assert!(
        o.status.success(),
        "report --quick failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let md = std::fs::read_to_string(dir.join("REPORT.md")).expect("REPORT.md");
    let png = std::fs::read(dir.join("error_vs_runtime.png")).expect("PNG");
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).expect("json"))
            .expect("results.json parses");
    let runs = json["runs"].as_array().expect("runs");
    for (case, _) in CASES {
        assert!(md.contains(&format!("## {case}")), "REPORT.md lacks {case}");
        for integrator in ["rk4", "leapfrog"] {
            let ok: Vec<&serde_json::Value> = runs
                .iter()
                .filter(|r| r["case"] == *case && r["integrator"] == integrator)
                .filter(|r| r["status"] == "ok")
                .collect();
            assert!(
                ok.len() >= 3,
                "{case} with {integrator}: {} successful runs",
                ok.len()
            );
            assert!(ok
                .iter()
                .all(|r| r["wall_seconds"].as_f64().unwrap_or(0.0) > 0.0));
        }
    }
    assert!(md.contains("Observed order, rk4"));

    // A second run resumes from the cache: nothing is run again.
    let o = sph(&["report", "--quick", "--out", &d, "--cases", "dam_break"]);
    assert!(o.status.success());
    let log = String::from_utf8_lossy(&o.stderr);
    assert!(
        log.contains("cached") && !log.contains(" ..."),
        "not resumed:\n{log}"
    );
    let bad = sph(&["report", "--quick", "--out", &d, "--cases", "no_such_case"]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("unknown case"));
}

#[test]
fn stress_quick_ends_every_case_as_the_envelope_expects() {
    let dir = out_dir("stress-quick");
    std::fs::create_dir_all(&dir).expect("dir");
    let file = dir.join("stress.json");
    let f = file.to_string_lossy().to_string();
    let o = sph(&["stress", "--quick", "--json", &f]);
    let table = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "stress --quick:\n{table}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let outcomes: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&file).expect("json")).expect("parses");
    let outcomes = outcomes.as_array().expect("array");
    assert!(outcomes.len() >= 18);
    let mut stops = 0;
    for c in outcomes {
        let outcome = c["outcome"].as_str().unwrap_or("");
        assert!(
            outcome == "stable" || outcome == "clean stop",
            "{}: {outcome}",
            c["name"]
        );
        assert_eq!(c["pass"], true, "{}", c["name"]);
        assert!(c["time"].as_f64().is_some_and(f64::is_finite));
        if outcome == "clean stop" {
            stops += 1;
            assert!(
                c["message"].as_str().unwrap_or("").contains("discarded"),
                "{}: a clean stop names its guard",
                c["name"]
            );
        }
    }
    assert!(stops >= 1, "the compressible case must stop cleanly");
}

#[test]
fn bench_reports_throughput_memory_and_speedup() {
    let o = sph(&[
        "bench",
        "--seconds",
        "0.05",
        "--repeats",
        "1",
        "--scenes",
        "dam_break",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_str(&String::from_utf8_lossy(&o.stdout)).expect("one JSON array");
    let r = &v[0];
    assert_eq!(r["scene"], "dam_break");
    assert!(r["particles"].as_u64().unwrap_or(0) > 1000);
    assert!(r["ghosts"].as_u64().unwrap_or(0) > 0);
    // The heap a solver holds: at least its particle arrays, far below 100 kB per particle.
    let bytes = r["bytes_per_particle"].as_f64().unwrap_or(0.0);
    assert!(bytes > 50.0 && bytes < 1.0e5, "{bytes}");
    let runs = r["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 2);
    for (run, threads) in runs.iter().zip([1, 2]) {
        assert_eq!(run["threads"], threads);
        assert!(
            run["main_pass_pairs_per_second_per_core"]
                .as_f64()
                .unwrap_or(0.0)
                > 0.0
        );
    }
    assert!(r["speedup"].as_f64().is_some_and(|s| s > 0.0));
    let bad = sph(&["bench", "--scenes", "nope"]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("unknown bench scene"));
}
