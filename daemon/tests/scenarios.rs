//! The built-in scenarios (docs/model.md#paper-scenarios), run through `pneumad simulate`,
//! checked on the summary.json they write (the bounds each scenario promises).

use std::path::Path;
use std::process::Command;

use serde_json::Value;

fn run_scenario(name: &str, out: &Path) -> Value {
    let status = Command::new(env!("CARGO_BIN_EXE_pneumad"))
        .args(["simulate", "--scenario", name, "--out"])
        .arg(out)
        .env("RUST_LOG", "warn")
        .stdout(std::process::Stdio::null())
        .status()
        .expect("pneumad runs");
    assert!(status.success(), "{name}: {status}");
    for file in [
        "trace.csv",
        "summary.json",
        "tracking_error.png",
        "valve_command.png",
        "q_hat.png",
    ] {
        assert!(out.join(file).is_file(), "{name}: {file} missing");
    }
    let text = std::fs::read_to_string(out.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).expect("summary.json is JSON")
}

/// Runs every built-in scenario (two at a time: the machine has 2 cores).
fn all_summaries() -> Vec<(String, Value)> {
    let dir = tempfile::tempdir().expect("tempdir");
    let names: Vec<String> = pneuma_daemon::sim::SCENARIOS
        .iter()
        .map(|s| s.to_string())
        .collect();
    let mut out = Vec::new();
    for pair in names.chunks(2) {
        let handles: Vec<_> = pair
            .iter()
            .map(|name| {
                let name = name.clone();
                let path = dir.path().join(&name);
                std::thread::spawn(move || {
                    let summary = run_scenario(&name, &path);
                    (name, summary)
                })
            })
            .collect();
        for h in handles {
            out.push(h.join().expect("scenario thread"));
        }
    }
    out
}

fn num(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} missing or not a number in {v}"))
}

#[test]
fn scenarios_meet_the_papers_figures() {
    let summaries = all_summaries();
    let get = |name: &str| -> &Value {
        &summaries
            .iter()
            .find(|(n, _)| n == name)
            .unwrap_or_else(|| panic!("{name} not run"))
            .1
    };
    for (name, s) in &summaries {
        assert_eq!(s["cycles"].as_u64(), Some(10_001), "{name}");
        assert_eq!(s["period_us"].as_u64(), Some(1000), "{name}");
        assert_eq!(s["final_state"], "running", "{name}");
        assert_eq!(
            s["q_hat_rel_err_final"].as_array().map(Vec::len),
            Some(4),
            "{name}"
        );
        for key in [
            "rms_err_mm_after_2s",
            "u_total_variation",
            "saturated_fraction",
        ] {
            assert!(num(s, key).is_finite(), "{name}: {key}");
        }
    }
    // exact mode with adaptation: ~8 mm (<= 8) and each estimate converged within 5 ms
    for name in [
        "paper-prop-under50",
        "paper-prop-over50",
        "paper-vsc-under50",
        "paper-vsc-over50",
    ] {
        let s = get(name);
        let err = num(s, "max_abs_err_mm_after_2s");
        assert!(err <= 8.0, "{name}: max error {err} mm");
        let conv = num(s, "q_converge_ms");
        assert!(conv <= 5.0, "{name}: q_converge_ms {conv}");
        for e in s["q_hat_rel_err_final"].as_array().unwrap() {
            assert!(e.as_f64().unwrap() <= 0.01, "{name}: {e}");
        }
    }
    // without adaptation nothing converges (the estimates stay 50 % off)
    for name in ["paper-prop-under50-noadapt", "paper-vsc-over50-noadapt"] {
        let s = get(name);
        assert!(s["q_converge_ms"].is_null(), "{name}");
        for e in s["q_hat_rel_err_final"].as_array().unwrap() {
            assert!((e.as_f64().unwrap() - 0.5).abs() < 1e-12, "{name}: {e}");
        }
    }
    // adaptation reduces the valve activity where Q is underestimated
    for law in ["prop", "vsc"] {
        let adapted = num(get(&format!("paper-{law}-under50")), "u_total_variation");
        let fixed = num(
            get(&format!("paper-{law}-under50-noadapt")),
            "u_total_variation",
        );
        assert!(
            adapted < fixed,
            "{law}: adapted {adapted} vs noadapt {fixed}"
        );
    }
    // estimated mode: <= 12 mm and every estimate within 5 % by 1 s
    for name in [
        "paper-prop-under50-estimated",
        "paper-prop-over50-estimated",
        "paper-vsc-under50-estimated",
        "paper-vsc-over50-estimated",
    ] {
        let s = get(name);
        let err = num(s, "max_abs_err_mm_after_2s");
        assert!(err <= 12.0, "{name}: max error {err} mm");
        let within = num(s, "q_all_within_5pct_ms");
        assert!(
            within <= 1000.0,
            "{name}: all Q_hat within 5 % only after {within} ms"
        );
        assert_eq!(s["measurement"], "estimated");
    }
    beyond_the_paper(&summaries);
    paper_figures_unchanged(&summaries);
}

/// The figures of the paper's scenarios as they were before the parts beyond the paper
/// existed (main 2b1f5bc): with those parts off the runs must not move.
fn paper_figures_unchanged(summaries: &[(String, Value)]) {
    let get = |name: &str| find(summaries, name);
    for (name, before) in [
        ("paper-prop-under50", 7.028965172097279),
        ("paper-vsc-under50", 7.020568029154739),
        ("paper-vsc-under50-estimated", 7.062837852178316),
    ] {
        let now = num(get(name), "max_abs_err_mm_after_2s");
        assert!(
            (now - before).abs() <= 1e-9 * before,
            "{name}: max error {now} mm, was {before} mm with the new parts off"
        );
    }
}

/// Issue 19's goals on the scenarios beyond the paper (docs/model.md#beyond-the-paper).
fn beyond_the_paper(summaries: &[(String, Value)]) {
    let get = |name: &str| find(summaries, name);
    for law in ["prop", "vsc"] {
        let exact = get(&format!("paper-{law}-under50"));
        let exact_tv = num(exact, "u_total_variation");
        // the problem: twice the sensor noise makes the valve chatter
        let noisy = get(&format!("paper-{law}-under50-noise2x"));
        let noisy_tv = num(noisy, "u_total_variation");
        assert!(
            noisy_tv > 5.0 * exact_tv,
            "{law}: noise2x u TV {noisy_tv} vs exact {exact_tv}"
        );
        // the quiet valve: within 2x the exact case, tracking <= 8 mm, Q_hat within 5 % by 1 s
        let name = format!("paper-{law}-under50-noise2x-quiet");
        let quiet = get(&name);
        let quiet_tv = num(quiet, "u_total_variation");
        assert!(
            quiet_tv <= 2.0 * exact_tv,
            "{name}: u TV {quiet_tv} vs 2 x exact {exact_tv}"
        );
        let err = num(quiet, "max_abs_err_mm_after_2s");
        assert!(err <= 8.0, "{name}: max error {err} mm");
        let within = num(quiet, "q_all_within_5pct_ms");
        assert!(
            within <= 1000.0,
            "{name}: Q_hat within 5 % after {within} ms"
        );
        // friction doubled: the paper's controller error doubles, friction adaptation
        // brings it under 8 mm; the nominal case with it under 5 mm
        let paper_err = num(exact, "max_abs_err_mm_after_2s");
        let doubled = num(
            get(&format!("paper-{law}-under50-friction2x")),
            "max_abs_err_mm_after_2s",
        );
        assert!(
            doubled > 1.8 * paper_err,
            "{law}: friction2x {doubled} mm vs nominal {paper_err} mm"
        );
        let name = format!("paper-{law}-under50-friction2x-adaptive");
        let adapted = num(get(&name), "max_abs_err_mm_after_2s");
        assert!(adapted <= 8.0, "{name}: max error {adapted} mm");
        let name = format!("paper-{law}-under50-friction");
        let nominal = num(get(&name), "max_abs_err_mm_after_2s");
        assert!(nominal <= 5.0, "{name}: max error {nominal} mm");
        // mass doubled and unknown: robust (within 10 % of the nominal error)
        let name = format!("paper-{law}-under50-mass2x");
        let heavy = num(get(&name), "max_abs_err_mm_after_2s");
        assert!(
            heavy <= 1.1 * paper_err,
            "{name}: max error {heavy} mm vs nominal {paper_err} mm"
        );
        // mass 6x and unknown: the error grows; friction and mass adaptation take it under
        // 5 mm (the nominal goal)
        let name = format!("paper-{law}-under50-mass6x");
        let heavy = num(get(&name), "max_abs_err_mm_after_2s");
        assert!(
            heavy > 1.05 * paper_err,
            "{name}: max error {heavy} mm vs nominal {paper_err} mm"
        );
        let name = format!("paper-{law}-under50-mass6x-adaptive");
        let adapted = num(get(&name), "max_abs_err_mm_after_2s");
        assert!(adapted <= 5.0, "{name}: max error {adapted} mm");
        for name in [
            format!("paper-{law}-under50-mass6x-adaptive"),
            format!("paper-{law}-under50-friction"),
            format!("paper-{law}-under50-friction2x-adaptive"),
        ] {
            let within = num(get(&name), "q_all_within_5pct_ms");
            assert!(
                within <= 1000.0,
                "{name}: Q_hat within 5 % after {within} ms"
            );
        }
    }
}

fn find<'a>(summaries: &'a [(String, Value)], name: &str) -> &'a Value {
    &summaries
        .iter()
        .find(|(n, _)| n == name)
        .unwrap_or_else(|| panic!("{name} not run"))
        .1
}
