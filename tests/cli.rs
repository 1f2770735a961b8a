//! The command line as users and scripts drive it: outputs, JSON summaries,
//! and bad input (a one-line error naming the value, a non-zero exit, and
//! no output files).

use crate::common::slidemap;
use std::path::Path;

fn files_in(dir: &Path) -> Vec<String> {
    match std::fs::read_dir(dir) {
        Ok(rd) => rd
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect(),
        Err(_) => Vec::new(),
    }
}

fn assert_png(path: &Path) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
        "{} is not a PNG",
        path.display()
    );
    assert!(
        bytes.len() > 10_000,
        "{} looks blank ({} bytes)",
        path.display(),
        bytes.len()
    );
}

/// Runs and expects failure with a one-line message containing `needle`,
/// and no files in `out`.
fn rejects(args: &[&str], needle: &str) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let assert = slidemap()
        .args(args)
        .arg("--out")
        .arg(&out)
        .assert()
        .failure();
    let stderr = String::from_utf8_lossy(&assert.get_output().stderr).into_owned();
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(
        lines.len(),
        1,
        "expected one line for {args:?}, got: {stderr}"
    );
    assert!(lines[0].contains(needle), "'{needle}' not in: {}", lines[0]);
    assert!(
        files_in(&out).is_empty(),
        "files left behind for {args:?}: {:?}",
        files_in(&out)
    );
}

#[test]
fn trace_defaults_to_the_paper_point_and_prints_json() {
    let dir = tempfile::tempdir().unwrap();
    let out = slidemap()
        .args(["trace", "--json", "--out"])
        .arg(dir.path())
        .assert()
        .success();
    let v: serde_json::Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    for key in [
        "duty",
        "stick_per_period",
        "cross_per_period",
        "period",
        "regime",
    ] {
        assert!(v.get(key).is_some(), "missing {key} in {v}");
    }
    assert_eq!(v["regime"], "stick_slip");
    let duty = v["duty"].as_f64().unwrap();
    assert!((duty - 0.15533).abs() < 1e-4, "duty {duty}");
    for f in ["trace.csv", "events.csv", "run.json"] {
        assert!(dir.path().join(f).is_file(), "{f} missing");
    }
    assert_png(&dir.path().join("trace.png"));
    let csv = std::fs::read_to_string(dir.path().join("trace.csv")).unwrap();
    assert!(csv.starts_with("t,x1,x2,x3,mode,K1,K2\n"));
    let run: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("run.json")).unwrap()).unwrap();
    assert_eq!(run["command"], "trace");
    assert_eq!(run["config"]["params"]["fs"], 1.5);
}

#[test]
fn trace_rejects_bad_input() {
    rejects(&["trace", "--set", "zeta=1"], "zeta");
    rejects(&["trace", "--set", "fs=abc"], "abc");
    rejects(&["trace", "--set", "fs=NaN"], "NaN");
    rejects(&["trace", "--set", "fs=-0.5"], "-0.5");
    rejects(&["trace", "--rtol", "0"], "rtol");
    rejects(&["trace", "--rtol=-1e-3"], "-0.001");
    rejects(&["trace", "--atol", "-0.5"], "-0.5");
    rejects(&["trace", "--t-end", "100"], "--t-end 100");
    rejects(&["trace", "--x0", "1,2"], "1,2");
}

#[test]
fn unwritable_out_is_rejected_before_work() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("plain-file");
    std::fs::write(&file, b"x").unwrap();
    let target = file.join("sub");
    let assert = slidemap()
        .args(["trace", "--out"])
        .arg(&target)
        .assert()
        .failure();
    let stderr = String::from_utf8_lossy(&assert.get_output().stderr).into_owned();
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(stderr.contains("plain-file"), "{stderr}");
}

#[test]
fn sweep_writes_a_map_csv_heatmaps_and_run_json() {
    let dir = tempfile::tempdir().unwrap();
    let out = slidemap()
        .args([
            "sweep",
            "--format",
            "csv",
            "--x",
            "fs=0:3:8",
            "--y",
            "f0=2:5:6",
            "--backend",
            "cpu",
        ])
        .args(["--transient", "30", "--window", "10", "--json", "--out"])
        .arg(dir.path())
        .assert()
        .success();
    let v: serde_json::Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    assert_eq!(v["instances"], 48);
    assert_eq!(v["backend"], "cpu-f32");
    let csv = std::fs::read_to_string(dir.path().join("map.csv")).unwrap();
    let mut lines = csv.lines();
    let header = lines.next().unwrap();
    assert!(header.starts_with("ix,iy,alpha,k1"));
    assert!(header.contains("duty,stick_per_period,cross_per_period,period,regime"));
    assert_eq!(lines.count(), 48);
    for png in [
        "duty",
        "stick_per_period",
        "cross_per_period",
        "period",
        "regime",
    ] {
        assert_png(&dir.path().join(format!("{png}.png")));
    }
    let run: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("run.json")).unwrap()).unwrap();
    assert_eq!(run["command"], "sweep");
    assert!(run["adapter"].as_str().unwrap().contains("CPU"));
}

#[test]
fn sweep_rejects_bad_axes_and_settings() {
    let small = ["--transient", "1", "--window", "1"];
    let sweep = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = vec!["sweep".into()];
        v.extend(small.iter().map(|s| s.to_string()));
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let check = |extra: &[&str], needle: &str| {
        let args = sweep(extra);
        let refs: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
        rejects(&refs, needle);
    };
    check(&["--x", "fs=0:3:0"], "count");
    check(&["--x", "fs=0:NaN:4"], "NaN");
    check(&["--x", "zeta=0:3:4"], "zeta");
    check(&["--x", "fs=0:3:4", "--y", "fs=1:2:4"], "fs");
    check(&["--x", "fs=-1:3:4"], "-1");
    check(&["--steps-per-period", "3"], "--steps-per-period 3");
    rejects(&["sweep", "--window", "0.1"], "--window 0.1");
    check(&["--x", "fs=0:3"], "fs=0:3");
}

#[test]
fn gpu_backend_without_an_adapter_is_a_clear_error() {
    // No DX12 on this platform, so wgpu finds no adapter at all.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let assert = slidemap()
        .env("WGPU_BACKEND", "dx12")
        .args([
            "sweep",
            "--x",
            "fs=1:2:2",
            "--y",
            "f0=3:4:2",
            "--backend",
            "gpu",
            "--out",
        ])
        .arg(&out)
        .assert()
        .failure();
    let stderr = String::from_utf8_lossy(&assert.get_output().stderr).into_owned();
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(stderr.contains("no GPU adapter"), "{stderr}");
    assert!(files_in(&out).is_empty());
    // auto falls back to the CPU and says so.
    let assert = slidemap()
        .env("WGPU_BACKEND", "dx12")
        .args([
            "sweep",
            "--x",
            "fs=1:2:2",
            "--y",
            "f0=3:4:2",
            "--transient",
            "5",
            "--window",
            "2",
            "--out",
        ])
        .arg(&out)
        .assert()
        .success();
    let stderr = String::from_utf8_lossy(&assert.get_output().stderr).into_owned();
    assert!(stderr.contains("native CPU backend"), "{stderr}");
}

#[test]
fn validate_passes_on_a_small_grid_and_fails_when_too_coarse() {
    let dir = tempfile::tempdir().unwrap();
    let ok = slidemap()
        .args([
            "validate",
            "--x",
            "fs=1:2.5:4",
            "--y",
            "f0=2.5:4:4",
            "--cpu-only",
            "--out",
        ])
        .arg(dir.path())
        .assert()
        .success();
    let stdout = String::from_utf8_lossy(&ok.get_output().stdout).into_owned();
    assert!(
        stdout.contains("cpu-f32") && stdout.contains("cpu-f64"),
        "{stdout}"
    );
    assert!(dir.path().join("validate.csv").is_file());
    // Four steps per period are far too coarse for the stated tolerances.
    let bad = slidemap()
        .args([
            "validate",
            "--x",
            "fs=1:2.5:4",
            "--y",
            "f0=2.5:4:4",
            "--cpu-only",
            "--steps-per-period",
            "4",
            "--out",
        ])
        .arg(dir.path())
        .assert()
        .failure();
    let stderr = String::from_utf8_lossy(&bad.get_output().stderr).into_owned();
    assert!(stderr.contains("validation failed"), "{stderr}");
}

/// A small bench workload on the CPU backend only.
const BENCH_SMALL: [&str; 10] = [
    "bench",
    "--x",
    "fs=1:2:8",
    "--y",
    "f0=3:4:8",
    "--transient",
    "5",
    "--window",
    "5",
    "--cpu-only",
];

#[test]
fn bench_reports_throughput_per_backend() {
    let dir = tempfile::tempdir().unwrap();
    let v = json_of(&BENCH_SMALL, dir.path());
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get()) as f64;
    for r in rows {
        assert!(r["instance_steps_per_second"].as_f64().unwrap() > 0.0);
        // The CPU time is the rate's divisor, and no more than every core
        // busy for the wall time (with the clock's tick to spare).
        let (cpu, wall) = (
            r["cpu_seconds"].as_f64().unwrap(),
            r["seconds"].as_f64().unwrap(),
        );
        let steps = r["instance_steps"].as_f64().unwrap();
        assert!(cpu > 0.0 && cpu <= cores * wall + 0.02, "{r}");
        let rate = r["instance_steps_per_cpu_second"].as_f64().unwrap();
        assert!((rate * cpu / steps - 1.0).abs() < 1e-9, "{r}");
        // The share of the FMA peak is the rate times the step's flops over
        // the peak, which is its pipes' flops a cycle at a measured clock.
        let flops = r["flops_per_instance_step"].as_f64().unwrap();
        let peak = &r["fma_peak"];
        let (per_cycle, mhz) = (
            peak["flops_per_cycle"].as_f64().unwrap(),
            peak["mhz"].as_f64().unwrap(),
        );
        assert!((200.0..10_000.0).contains(&mhz), "{r}");
        let share = r["fma_peak_share"].as_f64().unwrap();
        assert!(
            (share * per_cycle * mhz * 1e6 / (rate * flops) - 1.0).abs() < 1e-9,
            "{r}"
        );
        assert!(share > 0.0 && share < 1.0, "{r}");
    }
}

#[test]
fn bifurcation_and_boundary_reject_bad_input() {
    rejects(&["bifurcation", "--ics", "0"], "--ics 0");
    rejects(&["bifurcation", "--section", "x3"], "x3");
    rejects(&["bifurcation", "--param", "zeta=0:1:5"], "zeta");
    rejects(&["bifurcation", "--param", "fs=-1:1:5"], "-1");
    rejects(&["bifurcation", "--param", "fs=0:1:0"], "count");
    rejects(&["boundary"], "--param");
    rejects(&["boundary", "--param", "fs=1:2", "--tol", "0"], "--tol 0");
    rejects(&["boundary", "--param", "fs=1:2:1"], "at least 2");
    rejects(
        &["boundary", "--param", "fs=1:2", "--points", "1"],
        "--points 1",
    );
}

#[test]
fn bifurcation_with_several_initial_states_writes_long_csv() {
    let dir = tempfile::tempdir().unwrap();
    slidemap()
        .args([
            "bifurcation",
            "--param",
            "f0=4:4.2:3",
            "--set",
            "fs=1.5",
            "--ics",
            "3",
            "--backend",
            "cpu",
        ])
        .args(["--transient", "50", "--window", "20", "--out"])
        .arg(dir.path())
        .assert()
        .success();
    let csv = std::fs::read_to_string(dir.path().join("bifurcation.csv")).unwrap();
    assert!(
        csv.starts_with("f0,ic,kind,a,b,c,regime\n"),
        "{}",
        &csv[..60]
    );
    for ic in 0..3 {
        assert_eq!(
            csv.lines()
                .filter(|l| l.contains(&format!(",{ic},duty,")))
                .count(),
            3
        );
    }
    for kind in ["stick_phase", "strobe", "sigma_hit"] {
        assert!(csv.contains(&format!(",{kind},")), "no {kind} rows");
    }
    assert_png(&dir.path().join("bifurcation.png"));
}

/// A grid larger than one backend chunk (2^18 instances) is run in pieces,
/// not refused, and the pieces line up in the CSV.
#[test]
fn a_huge_grid_is_chunked_not_refused() {
    let dir = tempfile::tempdir().unwrap();
    slidemap()
        .args([
            "sweep",
            "--format",
            "csv",
            "--x",
            "fs=0:3:640",
            "--y",
            "f0=2:5:420",
            "--backend",
            "cpu",
        ])
        .args(["--transient", "0", "--window", "0.63", "--out"])
        .arg(dir.path())
        .assert()
        .success();
    let mut r = csv::Reader::from_path(dir.path().join("map.csv")).unwrap();
    let mut n = 0usize;
    for (k, row) in r.records().enumerate() {
        let row = row.unwrap();
        assert_eq!(row[0].parse::<usize>().unwrap(), k % 640);
        assert_eq!(row[1].parse::<usize>().unwrap(), k / 640);
        n += 1;
    }
    assert_eq!(n, 640 * 420);
    assert!(n > 1 << 18);
}

#[test]
fn every_simd_copy_this_cpu_has_gives_the_same_map() {
    // Each copy of the block loop is forced in turn; Rust never fuses or
    // reorders float operations on its own, and the multiply-adds the
    // scheme asks to fuse round once in every copy (one FMA instruction in
    // AVX2 and AVX-512, libm's fma in the baseline copy), so the maps must
    // agree to the bit.
    let levels = slidemap::ensemble::cpu::simd_levels();
    assert!(levels.contains(&"baseline"));
    let mut maps = Vec::new();
    for level in &levels {
        let dir = tempfile::tempdir().unwrap();
        slidemap()
            .env("SLIDEMAP_SIMD", level)
            .args([
                "sweep",
                "--format",
                "csv",
                "--x",
                "fs=0:3:12",
                "--y",
                "f0=2:5:12",
                "--transient",
                "30",
                "--window",
                "10",
                "--backend",
                "cpu",
                "--backlash",
                "deadzone",
                "--out",
            ])
            .arg(dir.path())
            .assert()
            .success();
        let info = std::fs::read_to_string(dir.path().join("run.json")).unwrap();
        assert!(
            info.contains(&format!("threads, {level}")),
            "{level}: {info}"
        );
        maps.push(std::fs::read_to_string(dir.path().join("map.csv")).unwrap());
    }
    eprintln!("SIMD copies run here: {levels:?}");
    for (level, map) in levels.iter().zip(&maps) {
        assert_eq!(map, &maps[0], "{level} differs from {}", levels[0]);
    }
}

/// Runs `args` with `--json --out dir`, expects success, and parses what
/// it prints.
fn json_of(args: &[&str], dir: &Path) -> serde_json::Value {
    let out = slidemap()
        .args(args)
        .args(["--json", "--out"])
        .arg(dir)
        .assert()
        .success();
    serde_json::from_slice(&out.get_output().stdout).unwrap()
}

#[test]
fn lyapunov_adds_the_spectrum_to_every_output() {
    let dir = tempfile::tempdir().unwrap();
    let small = ["--transient", "30", "--window", "20", "--backend", "cpu"];
    let out = slidemap()
        .args([
            "sweep", "--format", "csv", "--x", "fs=1:3:6", "--y", "f0=2:3:4",
        ])
        .arg("--lyapunov")
        .args(small)
        .args(["--json", "--out"])
        .arg(dir.path())
        .assert()
        .success();
    let v: serde_json::Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    let classes = v["lyapunov"]["dynamics"].as_object().unwrap();
    let total: u64 = classes.values().map(|c| c.as_u64().unwrap()).sum();
    assert_eq!(total, 24, "{v}");
    let csv = std::fs::read_to_string(dir.path().join("map.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(
        header.ends_with("event_cap,lyap1,lyap2,lyap3,dynamics,stuck_direction,grazings"),
        "{header}"
    );
    // Every instance that sticks has lambda3 = -inf, written as such.
    let names: Vec<&str> = header.split(',').collect();
    let col = |n: &str| names.iter().position(|h| *h == n).unwrap();
    for line in csv.lines().skip(1) {
        let cells: Vec<&str> = line.split(',').collect();
        let sticks = cells[col("duty")].parse::<f64>().unwrap() > 0.0;
        assert_eq!(cells[col("lyap3")] == "-inf", sticks, "{line}");
    }
    for png in ["lyapunov", "dynamics"] {
        assert_png(&dir.path().join(format!("{png}.png")));
    }
    let run: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("run.json")).unwrap()).unwrap();
    assert_eq!(run["config"]["lyapunov"], true);
    assert_eq!(run["summary"]["lyapunov"], v["lyapunov"]);

    // Without the flag, none of it.
    let plain = tempfile::tempdir().unwrap();
    slidemap()
        .args([
            "sweep", "--format", "csv", "--x", "fs=1:3:6", "--y", "f0=2:3:4",
        ])
        .args(small)
        .arg("--out")
        .arg(plain.path())
        .assert()
        .success();
    let csv = std::fs::read_to_string(plain.path().join("map.csv")).unwrap();
    assert!(csv.lines().next().unwrap().ends_with("event_cap"));
    assert!(!plain.path().join("lyapunov.png").exists());

    // trace reports the reference's spectrum with --lyapunov, and says
    // it is absent without.
    let trace = tempfile::tempdir().unwrap();
    let out = slidemap()
        .args(["trace", "--lyapunov", "--json", "--out"])
        .arg(trace.path().join("with"))
        .assert()
        .success();
    let t: serde_json::Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    assert!(t["lyap1"].as_f64().unwrap() < 0.0, "{t}");
    assert_eq!(t["lyap3"], "-inf");
    assert_eq!(t["dynamics"], "periodic");
    assert_eq!(t["spectrum"], "computed");
    let out = slidemap()
        .args(["trace", "--json", "--out"])
        .arg(trace.path().join("without"))
        .assert()
        .success();
    let t: serde_json::Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    assert!(t.get("lyap1").is_none(), "{t}");
    assert_eq!(t["spectrum"], "not computed", "{t}");

    // The diagram gets its lambda1 rows and panel.
    let bif = tempfile::tempdir().unwrap();
    slidemap()
        .args(["bifurcation", "--param", "fs=1:3:5", "--lyapunov"])
        .args(small)
        .arg("--out")
        .arg(bif.path())
        .assert()
        .success();
    let csv = std::fs::read_to_string(bif.path().join("bifurcation.csv")).unwrap();
    assert_eq!(csv.lines().filter(|l| l.contains(",lyapunov,")).count(), 5);
    assert_png(&bif.path().join("bifurcation.png"));
}

#[test]
fn bench_with_lyapunov_times_each_backend_both_ways() {
    let dir = tempfile::tempdir().unwrap();
    let v = json_of(
        &[&BENCH_SMALL[..], &["--no-simt", "--lyapunov"]].concat(),
        dir.path(),
    );
    let rows = v["rows"].as_array().unwrap();
    let with: Vec<bool> = rows
        .iter()
        .map(|r| r["lyapunov"].as_bool().unwrap())
        .collect();
    assert_eq!(with, [false, true, false, true]);
}

/// A basin map over the initial state at a checkerboard point of the
/// default map: the ensemble labels two attractors, and the reference,
/// started from one instance of each, lands on two different ones.
#[test]
fn a_basin_map_labels_the_attractors_the_reference_confirms() {
    let dir = tempfile::tempdir().unwrap();
    let point = ["--set", "fs=2.55", "--set", "f0=2"];
    let sweep = [
        "sweep",
        "--format",
        "csv",
        "--x",
        "x1_0=-2:2:12",
        "--y",
        "x2_0=0:6:8",
        "--backend",
        "cpu",
    ];
    let v = json_of(&[&sweep[..], &point].concat(), dir.path());
    assert!(v["attractors"].as_u64().unwrap() >= 2, "{v}");
    assert_png(&dir.path().join("attractor.png"));
    let csv = std::fs::read_to_string(dir.path().join("map.csv")).unwrap();
    let mut lines = csv.lines();
    let names: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(*names.last().unwrap(), "attractor");
    let col = |n: &str| names.iter().position(|h| *h == n).unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let first = |label: &str| rows.iter().find(|r| r[col("attractor")] == label).unwrap();
    let mut regimes = Vec::new();
    for label in ["0", "1"] {
        let r = first(label);
        let x0 = format!("{},{},{}", r[col("x1_0")], r[col("x2_0")], r[col("x3_0")]);
        let t = tempfile::tempdir().unwrap();
        let tv = json_of(&[&["trace", "--x0", &x0][..], &point].concat(), t.path());
        assert_eq!(tv["regime"], r[col("regime")], "label {label} from {x0}");
        regimes.push(tv["regime"].as_str().unwrap().to_string());
    }
    assert_ne!(regimes[0], regimes[1], "{regimes:?}");

    // Basin flags without an initial-state axis do nothing, so are refused;
    // an initial-state axis must have finite ends.
    rejects(&["sweep", "--attractors", "3"], "x1_0");
    rejects(&["sweep", "--x", "x1_0=NaN:1:4"], "NaN");
    rejects(&["sweep", "--x", "x4_0=0:1:4"], "x4_0");
}

/// The library example (`examples/zoom.rs`, which `cargo test` builds)
/// runs a zoomed sweep through the public API and finds the chaotic
/// corner chaotic.
#[test]
fn the_library_example_sweeps_the_chaotic_corner() {
    let deps = std::env::current_exe().unwrap();
    let example = deps
        .parent()
        .unwrap()
        .parent()
        .unwrap()
        .join("examples/zoom");
    assert!(example.exists(), "cargo test builds {}", example.display());
    let dir = tempfile::tempdir().unwrap();
    let o = std::process::Command::new(&example)
        .arg(dir.path().join("zoom"))
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("fs from 2.4 to 3 (32 values)"), "{stdout}");
    assert!(stdout.contains("\"chaotic\""), "{stdout}");
    assert!(dir.path().join("zoom/lyapunov.png").is_file());
}

/// `--lyapunov`, which validate and boundary take with the other ensemble
/// flags but do not use, is refused by name rather than ignored.
#[test]
fn validate_and_boundary_refuse_a_spectrum_they_would_not_compute() {
    rejects(&["validate", "--lyapunov"], "--lyapunov: validate compares");
    rejects(
        &["boundary", "--param", "fs=0:3", "--lyapunov"],
        "--lyapunov: a boundary search",
    );
}

/// The README's paragraph on the common flags says which commands take
/// `--set`, `--out` and `--json`; every command's `--help` agrees with it.
#[test]
fn the_readmes_common_flags_are_every_commands() {
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    let paragraph = readme
        .split("\n\n")
        .find(|p| p.contains("take `--set NAME=VALUE`"))
        .expect("the README's paragraph on the common flags")
        .replace('\n', " ");
    let commands = [
        "sweep",
        "bifurcation",
        "trace",
        "boundary",
        "validate",
        "bench",
        "reproduce",
        "devices",
        "merge",
        "explore",
        "model",
    ];
    let set = [
        "sweep",
        "bifurcation",
        "trace",
        "boundary",
        "validate",
        "bench",
        "explore",
    ];
    let out = [
        "sweep",
        "bifurcation",
        "trace",
        "boundary",
        "validate",
        "bench",
        "reproduce",
    ];
    for c in set {
        assert!(paragraph.contains(&format!("`{c}`")), "{c} in: {paragraph}");
    }
    assert!(
        paragraph.contains("every command but `explore` prints"),
        "{paragraph}"
    );
    for c in commands {
        let help = crate::common::slidemap()
            .args([c, "--help"])
            .output()
            .unwrap();
        let help = String::from_utf8_lossy(&help.stdout).to_string();
        let has = |flag: &str| help.contains(&format!("{flag} "));
        assert_eq!(has("--set"), set.contains(&c), "{c} --set");
        assert_eq!(has("--out"), out.contains(&c), "{c} --out");
        assert_eq!(help.contains("--json"), c != "explore", "{c} --json");
    }
}
