//! `pneumad simulate --sweep`: the table's rows and order, outputs independent of --jobs, the
//! heat maps as PNGs, bad files named by field, a point the daemon refuses, the physics
//! (more friction, more error), and the command line (exit codes, --help).

use std::path::Path;
use std::process::{Command, Output};

use pneuma_daemon::sweep::{self, Spec, SweepResult};

/// A 2 x 2 grid, two variants, 2.5 s runs of the exact-measurement paper scenario.
const SMALL: &str = r#"
base = "paper-vsc-under50"
duration_s = 2.5

[works]
max_error_mm = 10.0

[[variant]]
name = "vsc"

[[variant]]
name = "prop"
set = { "controller.law" = "proportional" }

[grid]
mass_kg = [1.5, 3.0]
friction_scale = [1.0, 2.0]

[[heatmap]]
x = "friction_scale"
y = "mass_kg"
"#;

fn spec(text: &str) -> Spec {
    sweep::parse(text, Path::new("."), None).expect("the spec parses")
}

fn run(text: &str, jobs: usize) -> (Spec, SweepResult) {
    let spec = spec(text);
    let result = sweep::run(&spec, jobs);
    (spec, result)
}

fn csv_rows(text: &str) -> Vec<Vec<String>> {
    text.lines()
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

#[test]
fn the_csv_has_one_row_per_grid_point_per_variant_in_grid_order() {
    let (spec, result) = run(SMALL, 2);
    let dir = tempfile::tempdir().unwrap();
    sweep::write_outputs(&spec, &result, dir.path()).unwrap();
    let rows = csv_rows(&std::fs::read_to_string(dir.path().join("sweep.csv")).unwrap());
    let header = &rows[0];
    assert_eq!(rows.len(), 1 + 4 * 2, "{rows:?}");
    let col = |name: &str| header.iter().position(|h| h == name).expect(name);
    let (mass, friction, variant, status) = (
        col("mass_kg"),
        col("friction_scale"),
        col("variant"),
        col("status"),
    );
    let expected = [
        ("1.5", "1", "vsc"),
        ("1.5", "1", "prop"),
        ("1.5", "2", "vsc"),
        ("1.5", "2", "prop"),
        ("3", "1", "vsc"),
        ("3", "1", "prop"),
        ("3", "2", "vsc"),
        ("3", "2", "prop"),
    ];
    for (row, (m, f, v)) in rows[1..].iter().zip(expected) {
        assert_eq!(
            (&row[mass][..], &row[friction][..], &row[variant][..]),
            (m, f, v)
        );
        assert!(!row[status].is_empty());
    }
    // the axes not swept carry the base's values
    assert_eq!(rows[1][col("supply_pressure_pa")], "700000");
    assert_eq!(rows[1][col("period_us")], "1000");
    assert_eq!(rows[1][col("valve_flow_scale")], "1");
    let md = std::fs::read_to_string(dir.path().join("sweep.md")).unwrap();
    assert!(md.contains("Where it stops working"), "{md}");
    assert!(
        md.contains("heatmap-max_error_mm-friction_scale-mass_kg-vsc.png"),
        "{md}"
    );
}

#[test]
fn outputs_are_identical_for_one_and_two_jobs_and_the_heat_maps_are_pngs() {
    let one = tempfile::tempdir().unwrap();
    let two = tempfile::tempdir().unwrap();
    let (spec, result) = run(SMALL, 1);
    let files_one = sweep::write_outputs(&spec, &result, one.path()).unwrap();
    let (spec, result) = run(SMALL, 2);
    let files_two = sweep::write_outputs(&spec, &result, two.path()).unwrap();
    let names = |files: &[std::path::PathBuf]| -> Vec<String> {
        files
            .iter()
            .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
            .collect()
    };
    assert_eq!(names(&files_one), names(&files_two));
    // 3 metrics x 2 variants for the one heat map, plus csv, md, toml
    let pngs: Vec<String> = names(&files_one)
        .into_iter()
        .filter(|n| n.ends_with(".png"))
        .collect();
    assert_eq!(pngs.len(), 6, "{pngs:?}");
    for name in names(&files_one) {
        let a = std::fs::read(one.path().join(&name)).unwrap();
        let b = std::fs::read(two.path().join(&name)).unwrap();
        assert!(a == b, "{name} differs between --jobs 1 and --jobs 2");
    }
    for name in &pngs {
        let file = std::fs::File::open(one.path().join(name)).unwrap();
        let mut reader = png::Decoder::new(file).read_info().expect("a PNG header");
        let mut pixels = vec![0; reader.output_buffer_size()];
        let frame = reader.next_frame(&mut pixels).expect("PNG pixels");
        assert_eq!((frame.width, frame.height), (800, 600), "{name}");
        // not blank: the cells are coloured
        assert!(
            pixels.chunks(3).any(|p| p != [255, 255, 255]),
            "{name} is blank"
        );
    }
    assert!(pngs.contains(&"heatmap-u_total_variation-friction_scale-mass_kg-prop.png".into()));
    // sweep.toml is the resolved spec: it runs again to the same table
    let again = sweep::load(&one.path().join("sweep.toml"), None).expect("sweep.toml parses");
    let again_result = sweep::run(&again, 2);
    let third = tempfile::tempdir().unwrap();
    sweep::write_outputs(&again, &again_result, third.path()).unwrap();
    assert_eq!(
        std::fs::read(one.path().join("sweep.csv")).unwrap(),
        std::fs::read(third.path().join("sweep.csv")).unwrap()
    );
}

fn error_of(text: &str) -> (Option<String>, String) {
    let e = sweep::parse(text, Path::new("."), None).expect_err("the file is refused");
    (e.field().map(str::to_string), e.to_string())
}

#[test]
fn a_bad_file_is_refused_naming_the_field() {
    let base = "base = \"paper-vsc-under50\"\n";
    let cases: [(&str, &str, &str); 9] = [
        ("[grid]\nmass = [1.0]\n", "grid.mass", "unknown axis"),
        ("[grid]\nmass_kg = []\n", "grid.mass_kg", "empty"),
        (
            "[grid]\nfriction_scale = [1.0, 0.0, 2.0]\n",
            "grid.friction_scale[1]",
            "> 0",
        ),
        ("[grid]\nmass_kg = [1.5, -3]\n", "grid.mass_kg[1]", "> 0"),
        ("[grid]\nperiod_us = [250.5]\n", "grid.period_us[0]", "whole"),
        (
            "[[variant]]\nname = \"a\"\nset = { \"adaptation.nope\" = true }\n[grid]\nmass_kg = [1.5]\n",
            "variant[0].set.\"adaptation.nope\"",
            "unknown key",
        ),
        (
            "[grid]\nmass_kg = [1.5]\n[[heatmap]]\nx = \"mass_kg\"\ny = \"noise\"\n",
            "heatmap[0].y",
            "unknown axis",
        ),
        ("[grid]\nmass_kg = [1.5]\n[works]\nmax_error_mm = 0\n", "works.max_error_mm", "> 0"),
        // the exact-measurement base has no sensor noise to scale
        (
            "[grid]\nsensor_noise_scale = [1.0, 2.0]\n",
            "grid.sensor_noise_scale",
            "estimated",
        ),
    ];
    for (body, field, reason) in cases {
        let (got, message) = error_of(&format!("{base}{body}"));
        assert_eq!(got.as_deref(), Some(field), "{message}");
        assert!(message.contains(reason), "{message}");
    }
    let (got, message) = error_of("base = \"paper-nope\"\n[grid]\nmass_kg = [1.5]\n");
    assert_eq!(got.as_deref(), Some("base"), "{message}");
    let (got, message) = error_of("[grid]\nmass_kg = [1.5]\n");
    assert_eq!(got.as_deref(), Some("base"), "{message}");
    let (got, message) = error_of(&format!("{base}grids = 1\n"));
    assert_eq!(got.as_deref(), Some("grids"), "{message}");
}

#[test]
fn a_variant_runs_only_on_its_grids() {
    let text = r#"
base = "paper-vsc-under50"
[[variant]]
name = "a"
[[variant]]
name = "b"
set = { "limits.min_supply_pa" = 1.5e5 }
grids = ["supply"]
[[grid]]
name = "mass"
mass_kg = [1.5, 3.0]
[[grid]]
name = "supply"
supply_pressure_pa = [3.0e5, 7.0e5]
[[heatmap]]
x = "supply_pressure_pa"
y = "mass_kg"
grid = "nope"
"#;
    let (field, message) = error_of(text);
    assert_eq!(field.as_deref(), Some("heatmap[0].grid"), "{message}");
    let text = text.replace(
        "[[heatmap]]\nx = \"supply_pressure_pa\"\ny = \"mass_kg\"\ngrid = \"nope\"\n",
        "",
    );
    let spec = spec(&text);
    assert_eq!(spec.run_count(), 2 + 2 * 2);
    let points = spec.points();
    let on_mass: Vec<usize> = points
        .iter()
        .filter(|p| p.grid == 0)
        .map(|p| p.variant)
        .collect();
    assert_eq!(on_mass, [0, 0]);
    let (field, message) = error_of(&text.replace("grids = [\"supply\"]", "grids = [\"supply2\"]"));
    assert_eq!(field.as_deref(), Some("variant[1].grids[0]"), "{message}");
}

#[test]
fn a_point_the_daemon_refuses_is_marked_invalid_and_not_run() {
    // at 20 ms the estimators' bandwidths (250-300 rad/s) are above pi/T = 157 rad/s
    let (_, result) = run(
        "base = \"paper-vsc-under50\"\nduration_s = 2.5\n[grid]\nperiod_us = [1000, 20000]\n",
        2,
    );
    assert!(
        result.outcomes[0].status.is_ok(),
        "{:?}",
        result.outcomes[0]
    );
    let status = result.outcomes[1].status.name();
    assert!(
        status.starts_with("invalid:estimator.") && status.ends_with("bandwidth_rad_s"),
        "{status}"
    );
    assert!(result.outcomes[1].metrics.is_none());
}

#[test]
fn doubling_the_friction_raises_the_max_error() {
    let (_, result) = run(
        "base = \"paper-vsc-under50\"\nduration_s = 3.0\n[grid]\nfriction_scale = [1.0, 2.0]\n",
        2,
    );
    let err = |i: usize| result.outcomes[i].metrics.as_ref().unwrap().max_error_mm;
    assert!(
        err(1) > 1.2 * err(0),
        "friction x1: {} mm, x2: {} mm",
        err(0),
        err(1)
    );
}

fn pneumad(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pneumad"))
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .expect("pneumad runs")
}

#[test]
fn the_command_line_runs_a_sweep_and_refuses_bad_input_with_exit_2() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("small.toml");
    std::fs::write(&file, SMALL).unwrap();
    let out_dir = tmp.path().join("out");
    let (file_s, out_s) = (file.to_str().unwrap(), out_dir.to_str().unwrap());
    let out = pneumad(&[
        "simulate",
        "--sweep",
        file_s,
        "--out",
        out_s,
        "--jobs",
        "2",
        "--duration",
        "2",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for name in ["sweep.csv", "sweep.md", "sweep.toml"] {
        assert!(out_dir.join(name).is_file(), "{name}");
    }
    let listed = String::from_utf8_lossy(&out.stdout);
    assert!(
        listed.contains("heatmap-max_error_mm-friction_scale-mass_kg-vsc.png"),
        "{listed}"
    );
    // --duration overrode the file's
    let resolved = std::fs::read_to_string(out_dir.join("sweep.toml")).unwrap();
    assert!(resolved.contains("duration_s = 2.0"), "{resolved}");

    let bad = tmp.path().join("bad.toml");
    std::fs::write(
        &bad,
        "base = \"paper-vsc-under50\"\n[grid]\nvalve_flow_scale = [1.0, -0.5]\n",
    )
    .unwrap();
    let out = pneumad(&["simulate", "--sweep", bad.to_str().unwrap(), "--out", out_s]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("grid.valve_flow_scale[1]"), "{err}");

    let out = pneumad(&[
        "simulate",
        "--sweep",
        file_s,
        "--scenario",
        "paper-vsc-under50",
        "--out",
        out_s,
    ]);
    assert_eq!(out.status.code(), Some(2));
    let out = pneumad(&["simulate", "--sweep", file_s, "--out", out_s, "--jobs", "0"]);
    assert_eq!(out.status.code(), Some(2));

    let help = pneumad(&["simulate", "--help"]);
    let help = String::from_utf8_lossy(&help.stdout);
    assert!(
        help.contains("--sweep <FILE>") && help.contains("--jobs <N>"),
        "{help}"
    );
}
