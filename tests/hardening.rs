//! Hostile input and faults, class by class: sizes that wrap or cannot be
//! allocated, loops that must end, a diverging instance on every backend,
//! flags that must do something, errors that say what is wrong, and an
//! output folder that always holds one run's whole result.

use crate::common;

use crate::common::Command;
use std::path::Path;
use std::time::Duration;

/// The tests' binary, with a shorter time limit: nothing here runs long.
fn slidemap() -> Command {
    let mut c = common::slidemap();
    c.timeout(Duration::from_secs(120));
    c
}

/// Runs `args` (into a fresh --out) and expects failure with one line on
/// stderr that contains every needle, within a few seconds and with no
/// output folder left behind.
fn refused(args: &[&str], needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let started = std::time::Instant::now();
    let run = slidemap()
        .args(args)
        .arg("--out")
        .arg(&out)
        .timeout(Duration::from_secs(30))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr).into_owned();
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(run.status.code(), Some(1), "{args:?}: {stderr}");
    assert!(
        started.elapsed() < Duration::from_secs(20),
        "{args:?} took long"
    );
    // Some commands say on stderr which backend they chose first.
    let last = lines.last().copied().unwrap_or("");
    assert!(
        lines
            .iter()
            .filter(|l| !l.starts_with("slidemap: "))
            .count()
            == 1,
        "{args:?}: {stderr}"
    );
    for n in needles {
        assert!(last.contains(n), "{args:?}: '{n}' not in {last}");
    }
    assert!(!out.exists(), "{args:?} left {}", out.display());
}

#[test]
fn counts_that_would_wrap_are_refused_with_the_size_and_the_limit() {
    let one = ["--x", "fs=1:1:1", "--y", "f0=3:3:1", "--backend", "cpu"];
    let mut args = vec!["sweep"];
    args.extend(one);
    args.extend(["--transient", "1e300", "--window", "3"]);
    refused(&args, &["1e300", "4294967295"]);
    refused(&["trace", "--window", "1e300"], &["--window", "4294967295"]);
    let mut args = vec!["sweep"];
    args.extend(one);
    args.extend(["--window", "2000000000", "--transient", "2000000000"]);
    refused(&args, &["--transient and --window"]);
}

#[test]
fn sizes_that_cannot_be_allocated_are_refused_not_aborted() {
    refused(
        &["sweep", "--x", "fs=0:3:100000", "--y", "f0=2:5:100000"],
        &["10000000000 instances", "GiB"],
    );
    refused(
        &["sweep", "--x", "fs=0:3:18446744073709551615"],
        &["18446744073709551615"],
    );
    refused(
        &["sweep", "--steps-per-period", "2147483648"],
        &["2147483648", "1048576"],
    );
    refused(
        &["bifurcation", "--ics", "18446744073709551615"],
        &["--ics"],
    );
    refused(
        &[
            "boundary",
            "--param",
            "fs=0:3",
            "--points",
            "18446744073709551615",
        ],
        &["--param", "GiB"],
    );
    refused(&["trace", "--dt-out", "1e-300"], &["--dt-out", "samples"]);
}

#[test]
fn a_bracket_that_cannot_shrink_ends() {
    let dir = tempfile::tempdir().unwrap();
    slidemap()
        .args([
            "boundary", "--param", "fs=0:3", "--points", "6", "--tol", "1e-16",
        ])
        .args([
            "--transient",
            "60",
            "--window",
            "30",
            "--backend",
            "cpu",
            "--out",
        ])
        .arg(dir.path().join("b"))
        .timeout(Duration::from_secs(100))
        .assert()
        .success();
}

#[test]
fn a_diverging_instance_is_flagged_on_every_backend() {
    let mut backends = vec![("cpu", "f32"), ("cpu", "f64")];
    match common::gpu() {
        Some(ctx) => {
            backends.push(("gpu", "f32"));
            if ctx.supports_f64 {
                backends.push(("gpu", "f64"));
            }
        }
        None => common::skipped("wgpu in the hardening tests: no adapter"),
    }
    for (backend, precision) in backends {
        let dir = tempfile::tempdir().unwrap();
        slidemap()
            .args([
                "sweep",
                "--format",
                "csv",
                "--x",
                "fs=1.5:1.5:1",
                "--y",
                "f0=3:3:1",
            ])
            .args(["--transient", "6", "--window", "3", "--set", "mu2=-1000"])
            .args(["--backend", backend, "--precision", precision, "--out"])
            .arg(dir.path().join("m"))
            .assert()
            .success();
        let csv = std::fs::read_to_string(dir.path().join("m/map.csv")).unwrap();
        let row = csv.lines().nth(1).unwrap();
        assert!(row.contains(",diverged,"), "{backend}-{precision}: {row}");
    }
    // The reference flags it too, so trace and validate go on.
    let dir = tempfile::tempdir().unwrap();
    let out = slidemap()
        .args([
            "trace",
            "--set",
            "mu2=-1000",
            "--transient",
            "6",
            "--window",
            "3",
        ])
        .args(["--json", "--out"])
        .arg(dir.path().join("t"))
        .assert()
        .success();
    let v: serde_json::Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    assert_eq!(v["regime"], "diverged");
    assert_eq!(v["diverged"], true);
}

#[test]
fn flags_do_something_or_are_refused() {
    let run = slidemap()
        .args(["bench", "--cpu-only", "--gpu-only"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("cannot be used with"), "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    refused(
        &[
            "sweep", "--x", "fs=0:3:4", "--y", "f0=2:5:4", "--set", "fs=2",
        ],
        &["--set fs=2", "swept"],
    );
    refused(&["bifurcation", "--set", "fs=2"], &["--set fs=2", "swept"]);
    // reproduce --json prints its report as JSON: tests/figures.rs reads it.
}

#[test]
fn errors_say_what_is_wrong_in_full() {
    // Negative numbers in a state.
    let dir = tempfile::tempdir().unwrap();
    slidemap()
        .args([
            "trace",
            "--x0",
            "-1,0,0",
            "--transient",
            "6",
            "--window",
            "3",
            "--out",
        ])
        .arg(dir.path().join("t"))
        .assert()
        .success();
    // A missing argument is named.
    let run = slidemap().args(["sweep", "--precision"]).output().unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("--precision"), "{stderr}");
    assert!(stderr.contains("value is required") || stderr.contains("possible values"));
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    // slidemap alone gives the help, with every command.
    let run = slidemap().output().unwrap();
    let text =
        String::from_utf8_lossy(&run.stderr).into_owned() + &String::from_utf8_lossy(&run.stdout);
    assert_ne!(run.status.code(), Some(0));
    for c in [
        "sweep",
        "trace",
        "boundary",
        "validate",
        "bench",
        "reproduce",
    ] {
        assert!(text.contains(c), "{c} not in: {text}");
    }
    refused(&["sweep", "--window", "inf"], &["--window inf", "finite"]);
    // With --json an error is a JSON object with its kind.
    let run = slidemap()
        .args([
            "sweep",
            "--x",
            "fs=0:3:100000",
            "--y",
            "f0=2:5:100000",
            "--json",
        ])
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(v["kind"], "size");
    assert!(v["error"].as_str().unwrap().contains("GiB"), "{v}");
    let run = slidemap()
        .args(["trace", "--rtol", "x", "--json"])
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(v["kind"], "usage");
}

fn sweep_into(dir: &Path, extra: &[&str]) -> std::process::Output {
    slidemap()
        .args([
            "sweep",
            "--x",
            "fs=1:2:4",
            "--y",
            "f0=2:3:3",
            "--backend",
            "cpu",
        ])
        .args(["--transient", "6", "--window", "3"])
        .args(extra)
        .arg("--out")
        .arg(dir)
        .output()
        .unwrap()
}

#[test]
fn an_output_folder_holds_one_runs_whole_result() {
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("map");
    assert!(sweep_into(&out, &[]).status.success());
    let old = std::fs::read(out.join("run.json")).unwrap();
    // A run that fails after it started writing leaves the old result
    // whole, and nothing of its own.
    let failed = slidemap()
        .args([
            "sweep",
            "--x",
            "fs=1:2:4",
            "--y",
            "f0=2:3:3",
            "--backend",
            "gpu",
        ])
        .args(["--transient", "6", "--window", "3", "--out"])
        .arg(&out)
        .env("WGPU_BACKEND", "vulkan")
        .env("VK_ICD_FILENAMES", "/nonexistent")
        .env("VK_DRIVER_FILES", "/nonexistent")
        .output()
        .unwrap();
    assert!(!failed.status.success());
    assert_eq!(std::fs::read(out.join("run.json")).unwrap(), old);
    let leftovers: Vec<String> = std::fs::read_dir(root.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(leftovers, ["map"], "{leftovers:?}");
    // What a killed run leaves (a marked staging folder of a dead
    // process, a lock no process holds) is cleaned up by the next run;
    // what merely looks like it (no marker) stays.
    let dead = "4194303";
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default();
    let staging = root.path().join(format!(".map.slidemap-staging-{dead}"));
    std::fs::create_dir(&staging).unwrap();
    std::fs::write(staging.join("map.csv"), "x").unwrap();
    std::fs::write(
        staging.join(".slidemap-staging"),
        format!("slidemap pid={dead} host={}", host.trim()),
    )
    .unwrap();
    let lookalike = root
        .path()
        .join(format!(".map.slidemap-staging-{}", dead.len()));
    std::fs::create_dir(&lookalike).unwrap();
    std::fs::write(lookalike.join("thesis.tex"), "x").unwrap();
    std::fs::write(root.path().join(".map.slidemap-lock"), dead).unwrap();
    assert!(sweep_into(&out, &[]).status.success());
    let mut names: Vec<String> = std::fs::read_dir(root.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, [".map.slidemap-staging-7", "map"]);
    std::fs::remove_dir_all(&lookalike).unwrap();
    // A lock held by a live process refuses a concurrent run, naming the
    // process and the lock file.
    let lock_path = root.path().join(".map.slidemap-lock");
    let lock = std::fs::File::create(&lock_path).unwrap();
    lock.lock().unwrap();
    std::fs::write(&lock_path, format!("slidemap pid={}", std::process::id())).unwrap();
    let busy = sweep_into(&out, &[]);
    let stderr = String::from_utf8_lossy(&busy.stderr);
    assert!(!busy.status.success());
    assert!(
        stderr.contains("being written by another slidemap")
            && stderr.contains(&format!("pid {}", std::process::id()))
            && stderr.contains(".map.slidemap-lock"),
        "{stderr}"
    );
    drop(lock);
    // A lock file naming a live process that holds no lock (PID 1 is not
    // a slidemap) does not refuse anything.
    std::fs::write(&lock_path, "slidemap pid=1").unwrap();
    let free = sweep_into(&out, &[]);
    assert!(
        free.status.success(),
        "{}",
        String::from_utf8_lossy(&free.stderr)
    );
    assert!(!lock_path.exists());
    // A folder with other files in it is not taken over.
    let foreign = root.path().join("notes");
    std::fs::create_dir(&foreign).unwrap();
    std::fs::write(foreign.join("thesis.tex"), "x").unwrap();
    let refused = sweep_into(&foreign, &[]);
    assert!(!refused.status.success());
    assert!(foreign.join("thesis.tex").is_file());
    assert!(
        String::from_utf8_lossy(&refused.stderr).contains("a folder that slidemap did not write")
    );
}

// A full or read-only disk under a tiled sweep: tests/tiles.rs.

#[test]
fn adapters_are_listed_and_chosen_by_index_name_or_slurm() {
    let run = slidemap().args(["devices", "--json"]).output().unwrap();
    assert!(run.status.success());
    let list: Vec<serde_json::Value> = serde_json::from_slice(&run.stdout).unwrap();
    let small = [
        "--x",
        "fs=1:2:4",
        "--y",
        "f0=2:3:3",
        "--transient",
        "6",
        "--window",
        "3",
    ];
    refused(
        &[&["sweep", "--adapter", "99"][..], &small].concat(),
        &["--adapter", "'99'"],
    );
    refused(
        &[&["sweep", "--adapter", "no-such-gpu"][..], &small].concat(),
        &["no-such-gpu", "slidemap devices"],
    );
    refused(
        &[&["sweep", "--adapter", "0", "--backend", "cpu"][..], &small].concat(),
        &["--backend cpu"],
    );
    let local = slidemap()
        .args(["sweep", "--adapter", "local"])
        .args(small)
        .env_remove("SLURM_LOCALID")
        .arg("--out")
        .arg(tempfile::tempdir().unwrap().path().join("l"))
        .output()
        .unwrap();
    if list.is_empty() {
        common::skipped("choosing an adapter: this machine has none");
        return;
    }
    assert!(String::from_utf8_lossy(&local.stderr).contains("SLURM_LOCALID"));
    assert!(list[0]["name"].is_string() && list[0]["f64"].is_boolean());
    let name = list[0]["name"].as_str().unwrap().to_string();
    for (adapter, env) in [("0", None), (&name[..4], None), ("local", Some("0"))] {
        let dir = tempfile::tempdir().unwrap();
        let mut c = slidemap();
        c.args(["sweep", "--adapter", adapter]).args(small);
        if let Some(id) = env {
            c.env("SLURM_LOCALID", id);
        }
        let run = c.arg("--out").arg(dir.path().join("m")).output().unwrap();
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(run.status.success(), "--adapter {adapter}: {stderr}");
        assert!(stderr.contains(&name), "--adapter {adapter}: {stderr}");
    }
}

/// A run of a command that writes through a staging folder (here
/// `bifurcation`; a tiled sweep resumes instead, tests/tiles.rs), killed
/// with SIGKILL part-way and not yet reaped (a zombie still has its /proc
/// entry), leaves the old result, and the next run takes over.
#[test]
fn a_killed_run_leaves_the_old_result_and_the_next_run_takes_over() {
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("map");
    let diagram = |extra: &[&str]| {
        slidemap()
            .args(["bifurcation", "--param", "fs=1:2:4", "--backend", "cpu"])
            .args(["--transient", "6", "--window", "3"])
            .args(extra)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap()
    };
    assert!(diagram(&[]).status.success());
    let old = std::fs::read(out.join("bifurcation.csv")).unwrap();
    let bin = env!("CARGO_BIN_EXE_slidemap");
    let mut long = std::process::Command::new(bin)
        .args(["bifurcation", "--param", "fs=0:3:20000", "--backend", "cpu"])
        .args(["--lyapunov", "--transient", "2000", "--out"])
        .arg(&out)
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let staging = root
        .path()
        .join(format!(".map.slidemap-staging-{}", long.id()));
    let started = std::time::Instant::now();
    while !staging.exists() && started.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(staging.exists(), "the run never started writing");
    long.kill().unwrap();
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(std::fs::read(out.join("bifurcation.csv")).unwrap(), old);
    let next = diagram(&["--steps-per-period", "32"]);
    assert!(
        next.status.success(),
        "{}",
        String::from_utf8_lossy(&next.stderr)
    );
    let _ = long.wait();
    let names: Vec<String> = std::fs::read_dir(root.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["map"]);
    assert_ne!(std::fs::read(out.join("bifurcation.csv")).unwrap(), old);
}

/// Runs `args` and gives back (exit code, stderr).
fn status_of(args: &[std::ffi::OsString], env: &[(&str, &str)]) -> (Option<i32>, String) {
    let mut c = slidemap();
    c.args(args).timeout(Duration::from_secs(60));
    for (k, v) in env {
        c.env(k, v);
    }
    let o = c.output().unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn os(args: &[&str]) -> Vec<std::ffi::OsString> {
    args.iter().map(Into::into).collect()
}

/// Every argument and flag: text that is not UTF-8 (a panic before), a
/// warp of 0, an adapter that names nothing, a shard that clap took for a
/// flag, --shards where it cannot apply; each one line naming the flag.
#[test]
fn every_argument_is_checked_and_named() {
    use std::os::unix::ffi::OsStringExt;
    let bytes = |b: &[u8]| std::ffi::OsString::from_vec(b.to_vec());
    let one_line = |(code, text): (Option<i32>, String), needles: &[&str]| {
        assert!(matches!(code, Some(1) | Some(2)), "{text}");
        common::one_error(&text, needles);
    };
    let mut set = os(&["trace", "--set"]);
    set.push(bytes(b"fs\xff=1"));
    one_line(status_of(&set, &[]), &["--set", "not valid UTF-8"]);
    let mut x = os(&["sweep"]);
    x.push(bytes(b"--x=fs\xfe=0:1:2"));
    one_line(status_of(&x, &[]), &["--x", "not valid UTF-8"]);
    // A path need not be text: a folder of that name is written.
    let dir = tempfile::tempdir().unwrap();
    let mut name = dir.path().as_os_str().to_owned();
    name.push("/");
    name.push(bytes(b"map\xff"));
    let mut trace = os(&["trace", "--transient", "3", "--window", "1.3", "--out"]);
    trace.push(name.clone());
    let (code, text) = status_of(&trace, &[]);
    assert_eq!(code, Some(0), "{text}");
    assert!(std::path::Path::new(&name).join("run.json").is_file());
    one_line(
        status_of(&os(&["bench", "--warp", "0"]), &[]),
        &["--warp 0"],
    );
    for blank in ["", " "] {
        one_line(
            status_of(&os(&["sweep", "--adapter", blank]), &[]),
            &["--adapter", "names no adapter"],
        );
    }
    one_line(
        status_of(&os(&["sweep", "--shard", "-1/4"]), &[]),
        &["--shard '-1/4'"],
    );
    one_line(
        status_of(&os(&["sweep", "--shards", "4", "--shard", "1/4"]), &[]),
        &["--shards", "--shard"],
    );
    one_line(
        status_of(&os(&["sweep", "--shards", "4"]), &[]),
        &["--shards 4", "JOB_COMPLETION_INDEX is not set"],
    );
    one_line(
        status_of(
            &os(&["trace", "--t-end", "1e300", "--dt-out", "1e299"]),
            &[],
        ),
        &["--t-end", "4294967295"],
    );
}

/// The first line of a sweep says what it will do: both axes (the one
/// the user did not give too), counts, ranges, backend and tiles; run.json
/// holds the same line. A shard that owns no tile says so and exits 0.
#[test]
fn a_sweep_says_what_it_will_do() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m");
    let o = slidemap()
        .args([
            "sweep",
            "--x",
            "mu1=0:0.2:4",
            "--backend",
            "cpu",
            "--transient",
            "3",
            "--window",
            "1.3",
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{text}");
    let first = text.lines().next().unwrap();
    for n in [
        "mu1 from 0 to 0.2 (4 values)",
        "f0 from 2 to 5 (256 values)",
        "1024 instances",
        "tile",
        "cpu-f32",
    ] {
        assert!(first.contains(n), "{n:?} not in {first}");
    }
    let record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(
        record["summary"]["plan"],
        first.trim_start_matches("slidemap: ")
    );
    // Four shards of a one-tile map: three own nothing, and say so.
    for k in 0..4 {
        let o = slidemap()
            .args([
                "sweep",
                "--x",
                "fs=1:2:2",
                "--y",
                "f0=2:3:2",
                "--backend",
                "cpu",
            ])
            .args([
                "--transient",
                "3",
                "--window",
                "1.3",
                "--shard",
                &format!("{k}/4"),
                "--out",
            ])
            .arg(dir.path().join("shards"))
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{text}");
        assert_eq!(text.contains("owns no tile"), k > 0, "shard {k}: {text}");
    }
}

/// Figures never hang and never hold the data hostage: axes whose width
/// overflows, ranges near the largest double and subnormal widths are
/// drawn in bounded time; and a figure over its time budget is skipped
/// with a line, the data written and run.json listing only what exists.
#[test]
fn figures_never_hold_the_data_hostage() {
    let dir = tempfile::tempdir().unwrap();
    let short = ["--transient", "3", "--window", "1.3", "--backend", "cpu"];
    for (k, (x, y)) in [
        ("fs=0:3:4", "f0=1.7e308:-1.7e308:3"),
        ("fs=1:1.0000000000000002:3", "f0=2:5:3"),
        ("fs=0:5e-324:3", "f0=1.7e308:1.79e308:3"),
    ]
    .into_iter()
    .enumerate()
    {
        let started = std::time::Instant::now();
        let out = dir.path().join(format!("m{k}"));
        let o = slidemap()
            .args(["sweep", "--x", x, "--y", y])
            .args(short)
            .arg("--out")
            .arg(&out)
            .timeout(Duration::from_secs(60))
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{x} {y}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(started.elapsed() < Duration::from_secs(30), "{x} {y}");
        assert!(out.join("regime.png").is_file() && out.join("map.parquet").is_file());
    }
    let o = slidemap()
        .args(["bifurcation", "--param", "f0=1.7e308:-1.7e308:3"])
        .args(short)
        .arg("--out")
        .arg(dir.path().join("b"))
        .timeout(Duration::from_secs(60))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // No time at all for figures: the data and the record, no figure.
    let out = dir.path().join("budget");
    let o = slidemap()
        .args(["sweep", "--x", "fs=1:2:2", "--y", "f0=2:3:2"])
        .args(short)
        .arg("--out")
        .arg(&out)
        .env("SLIDEMAP_FIGURE_SECONDS", "0")
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{text}");
    assert!(
        text.contains("skipped") && text.contains("regime.png"),
        "{text}"
    );
    assert!(out.join("map.parquet").is_file());
    let record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap();
    let files: Vec<&str> = record["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap())
        .collect();
    assert_eq!(files, ["map.parquet"], "{record}");
    let left: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert!(
        !left.iter().any(|n| n.to_string_lossy().ends_with(".png")),
        "{left:?}"
    );
}

/// trace pays for the spectrum only when asked, and a long trace costs
/// what it computes: past the window the tangent basis no longer grows
/// or shrinks (before, a chaotic orbit overflowed it and the step size
/// underflowed at t = 3239), and the spectrum of the window is the same
/// to the bit whatever the run's end.
#[test]
fn a_long_trace_costs_what_it_computes() {
    let dir = tempfile::tempdir().unwrap();
    let trace = |extra: &[&str], name: &str| -> serde_json::Value {
        let o = slidemap()
            .args([
                "trace", "--json", "--dt-out", "100", "--set", "fs=2.55", "--set", "f0=2",
            ])
            .args(extra)
            .arg("--out")
            .arg(dir.path().join(name))
            .timeout(Duration::from_secs(120))
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{extra:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let window = trace(&["--lyapunov"], "window");
    let long = trace(&["--lyapunov", "--t-end", "4000"], "long");
    for k in ["lyap1", "lyap2", "lyap3", "duty", "period"] {
        assert_eq!(window[k], long[k], "{k}");
    }
    assert!(
        window["lyap1"].as_f64().unwrap() > 0.01,
        "not chaotic: {window}"
    );
    let plain = trace(&["--t-end", "4000"], "plain");
    assert!(plain.get("lyap1").is_none());
}

/// A replay of every bad-input class found so far, one command line
/// each (sizes that wrap or cannot be allocated, values the model
/// rejects, flags that contradict, output paths of every kind, shard
/// environments, tiles, basin axes, adapters, locks, ranges that figures
/// cannot mark): none panics, aborts, hangs or exits 0 where it should
/// refuse; each refusal is one line that names the bad value.
#[test]
fn a_replay_of_every_bad_input_class_is_clean() {
    let root = tempfile::tempdir().unwrap();
    let r = root.path();
    std::fs::write(r.join("notes.txt"), "mine").unwrap();
    std::os::unix::fs::symlink(r.join("notes.txt"), r.join("link")).unwrap();
    assert!(std::process::Command::new("mkfifo")
        .arg(r.join("fifo"))
        .status()
        .unwrap()
        .success());
    std::fs::write(r.join(".locked.slidemap-lock"), "slidemap pid=1").unwrap();
    let grid = "--x fs=1:2:2 --y f0=2:3:2 --backend cpu";
    let small = format!("{grid} --transient 3 --window 1.3");
    // (class, command line, environment, what a refusal names, or "" for success)
    type Case<'a> = (&'a str, String, &'a [(&'a str, &'a str)], &'a str);
    let cases: Vec<Case> = vec![
        (
            "wrap",
            format!("sweep {grid} --transient 1e300 --window 3"),
            &[],
            "1e300",
        ),
        ("wrap", "trace --window 1e300".into(), &[], "--window"),
        (
            "wrap",
            format!("sweep {grid} --window 2000000000 --transient 2000000000"),
            &[],
            "--transient and --window",
        ),
        (
            "wrap",
            "trace --t-end 1e300 --dt-out 1e299".into(),
            &[],
            "--t-end",
        ),
        (
            "size",
            "sweep --x fs=0:3:100000 --y f0=2:5:100000".into(),
            &[],
            "GiB",
        ),
        (
            "size",
            "sweep --x fs=0:3:18446744073709551615".into(),
            &[],
            "18446744073709551615",
        ),
        (
            "size",
            "sweep --steps-per-period 2147483648".into(),
            &[],
            "2147483648",
        ),
        (
            "size",
            "bifurcation --ics 18446744073709551615".into(),
            &[],
            "--ics",
        ),
        (
            "size",
            "boundary --param fs=0:3 --points 18446744073709551615".into(),
            &[],
            "--param",
        ),
        ("size", "trace --dt-out 1e-300".into(), &[], "--dt-out"),
        ("value", "trace --set fs=nan".into(), &[], "fs"),
        ("value", "trace --set zeta=1".into(), &[], "zeta"),
        ("value", "trace --set =3".into(), &[], "--set"),
        ("value", "trace --x0 1,2".into(), &[], "--x0"),
        ("value", "trace --x0 nan,0,0".into(), &[], "--x0"),
        (
            "value",
            "sweep --steps-per-period 3".into(),
            &[],
            "--steps-per-period 3",
        ),
        ("value", "sweep --event-cap 0".into(), &[], "--event-cap 0"),
        ("value", "sweep --window 0.1".into(), &[], "--window 0.1"),
        ("value", "sweep --window inf".into(), &[], "--window inf"),
        (
            "value",
            "trace --transient -1".into(),
            &[],
            "--transient -1",
        ),
        ("axis", "sweep --x fs=-1:3:4".into(), &[], "fs"),
        ("axis", "sweep --x omega=0:1:3".into(), &[], "omega"),
        ("axis", "sweep --x fs=0:3:0".into(), &[], "count"),
        ("axis", "sweep --x fs=0:3 --y f0=2:5:4".into(), &[], "--x"),
        (
            "axis",
            "sweep --x fs=0:3:4 --y fs=0:1:4".into(),
            &[],
            "both sweep 'fs'",
        ),
        (
            "axis",
            "sweep --x fs=3:0:2 --y f0=2:3:2 --transient 3 --window 1.3 --backend cpu".into(),
            &[],
            "",
        ),
        (
            "axis",
            "sweep --x fs=1:1:1 --y f0=2:3:2 --transient 3 --window 1.3 --backend cpu".into(),
            &[],
            "",
        ),
        (
            "figure",
            "sweep --x fs=1:2:2 --y f0=1.7e308:-1.7e308:3 --transient 3 --window 1.3 --backend cpu"
                .into(),
            &[],
            "",
        ),
        (
            "figure",
            "sweep --x fs=0:5e-324:3 --y f0=2:3:2 --transient 3 --window 1.3 --backend cpu".into(),
            &[],
            "",
        ),
        (
            "flags",
            "bench --cpu-only --gpu-only".into(),
            &[],
            "cannot be used with",
        ),
        (
            "flags",
            "sweep --x fs=0:3:4 --y f0=2:5:4 --set fs=2".into(),
            &[],
            "--set fs=2",
        ),
        (
            "flags",
            "sweep --shards 4 --shard 1/4".into(),
            &[],
            "--shards",
        ),
        (
            "flags",
            "sweep --shards 4".into(),
            &[],
            "JOB_COMPLETION_INDEX",
        ),
        ("flags", "bench --warp 0".into(), &[], "--warp 0"),
        ("flags", "sweep --precision".into(), &[], "--precision"),
        (
            "basin",
            format!("sweep {small} --attractors 3"),
            &[],
            "--attractor-tol and --attractors",
        ),
        (
            "basin",
            "sweep --x x1_0=-1:1:3 --y x2_0=0:1:3 --attractors 0".into(),
            &[],
            "--attractors 0",
        ),
        (
            "basin",
            "sweep --x x1_0=-1:1:3 --y x2_0=0:1:3 --attractor-tol nan".into(),
            &[],
            "--attractor-tol",
        ),
        (
            "tiles",
            format!("sweep {small} --tile 0"),
            &[],
            "--tile '0'",
        ),
        (
            "tiles",
            format!("sweep {small} --tile 8x"),
            &[],
            "--tile '8x'",
        ),
        (
            "tiles",
            format!("sweep {small} --tile 99999999999999999999"),
            &[],
            "--tile",
        ),
        (
            "shard",
            format!("sweep {small} --shard -1/4"),
            &[],
            "--shard '-1/4'",
        ),
        (
            "shard",
            format!("sweep {small} --shard 4/4"),
            &[],
            "shard 4 of 4",
        ),
        (
            "shard",
            format!("sweep {small}"),
            &[
                ("SLURM_ARRAY_TASK_ID", "1"),
                ("SLURM_ARRAY_TASK_MIN", "2"),
                ("SLURM_ARRAY_TASK_MAX", "5"),
            ],
            "below",
        ),
        (
            "shard",
            format!("sweep {small}"),
            &[
                ("SLURM_ARRAY_TASK_ID", "2"),
                ("SLURM_ARRAY_TASK_MIN", "2"),
                ("SLURM_ARRAY_TASK_MAX", "5"),
                ("SLURM_ARRAY_TASK_STEP", "0"),
            ],
            "STEP is 0",
        ),
        (
            "shard",
            format!("sweep {small}"),
            &[
                ("SLURM_ARRAY_TASK_ID", "2"),
                ("SLURM_ARRAY_TASK_MIN", "0"),
                ("SLURM_ARRAY_TASK_COUNT", "9"),
                ("SLURM_ARRAY_TASK_MAX", "3"),
            ],
            "COUNT=9",
        ),
        (
            "shard",
            format!("sweep {small}"),
            &[("JOB_COMPLETION_INDEX", "x"), ("SLIDEMAP_SHARDS", "2")],
            "JOB_COMPLETION_INDEX",
        ),
        (
            "adapter",
            format!("sweep {small} --adapter 99"),
            &[],
            "--adapter",
        ),
        ("adapter", "sweep --adapter ''".into(), &[], "--adapter"),
        (
            "output",
            format!("trace --out {}", r.join("notes.txt").display()),
            &[],
            "a regular file",
        ),
        (
            "output",
            format!("sweep {small} --out {}", r.join("link").display()),
            &[],
            "a symbolic link",
        ),
        (
            "output",
            format!("bifurcation --out {}", r.join("fifo").display()),
            &[],
            "a FIFO",
        ),
        (
            "output",
            format!("trace --out {}", r.display()),
            &[],
            "did not write",
        ),
        (
            "output",
            format!("merge {}", r.join("notes.txt").display()),
            &[],
            "a regular file",
        ),
        (
            "output",
            format!("merge {}", r.join("nothing").display()),
            &[],
            "no manifest.json",
        ),
        (
            "lock",
            format!(
                "trace --transient 3 --window 1.3 --out {}",
                r.join("locked").display()
            ),
            &[],
            "",
        ),
    ];
    let mut refused = 0;
    for (k, (class, line, env, needle)) in cases.iter().enumerate() {
        let mut args: Vec<String> = line.split(' ').map(str::to_string).collect();
        // `--adapter ''` is the empty argument.
        for a in args.iter_mut().filter(|a| *a == "''") {
            a.clear();
        }
        if args[0] != "merge" && !line.contains("--out") {
            args.extend([
                "--out".into(),
                r.join(format!("out-{k}")).display().to_string(),
            ]);
        }
        let mut c = slidemap();
        c.args(&args).timeout(Duration::from_secs(60));
        for (k, v) in env.iter() {
            c.env(k, v);
        }
        let started = std::time::Instant::now();
        let o = c.output().unwrap();
        let text = String::from_utf8_lossy(&o.stderr);
        let what = format!("[{class}] slidemap {line}: {text}");
        assert!(started.elapsed() < Duration::from_secs(30), "slow: {what}");
        assert!(o.status.code().is_some(), "killed by a signal: {what}");
        assert_ne!(o.status.code(), Some(101), "panic: {what}");
        if needle.is_empty() {
            assert_eq!(o.status.code(), Some(0), "{what}");
            continue;
        }
        refused += 1;
        assert_ne!(o.status.code(), Some(0), "exit 0: {what}");
        common::one_error(&text, &[needle]);
    }
    assert_eq!(std::fs::read(r.join("notes.txt")).unwrap(), b"mine");
    let classes: std::collections::BTreeSet<&str> = cases.iter().map(|c| c.0).collect();
    eprintln!(
        "replay: {} command lines in {} classes, {refused} refused",
        cases.len(),
        classes.len()
    );
}

/// A full disk stops a writer at its first failed write, saying so and
/// what was kept. The disk is a 2 MB tmpfs in a mount namespace of the
/// test's own (`unshare`, which needs no root where user namespaces are
/// allowed); where it cannot be made, the test says it skipped.
#[test]
fn a_full_disk_stops_the_run_at_once_and_keeps_nothing_half_written() {
    let dir = tempfile::tempdir().unwrap();
    let disk = dir.path().join("disk");
    std::fs::create_dir(&disk).unwrap();
    let can = std::process::Command::new("unshare")
        .args(["-Urm", "sh", "-c"])
        .arg(format!("mount -t tmpfs -o size=2m none {}", disk.display()))
        .output()
        .is_ok_and(|o| o.status.success());
    if !can {
        common::skipped("a full disk (no unshare -Urm with a tmpfs here)");
        return;
    }
    let started = std::time::Instant::now();
    let script = format!(
        "mount -t tmpfs -o size=2m none {d} && {bin} trace --transient 20 --window 10 --dt-out 1e-6 --out {d}/trace; echo status=$?; ls -A {d}",
        d = disk.display(),
        bin = env!("CARGO_BIN_EXE_slidemap"),
    );
    let o = std::process::Command::new("unshare")
        .args(["-Urm", "sh", "-c", &script])
        .output()
        .unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    assert!(
        started.elapsed() < Duration::from_secs(20),
        "{:?}",
        started.elapsed()
    );
    assert!(stdout.contains("status=1"), "{stdout} {stderr}");
    assert!(stderr.contains("no space left on the device"), "{stderr}");
    assert!(stderr.contains("nothing of it was kept"), "{stderr}");
    // Nothing is left on the disk: no result, no staging folder.
    assert_eq!(
        stdout.lines().filter(|l| !l.starts_with("status=")).count(),
        0,
        "{stdout}"
    );
}

/// `--out .` (and `''`, which Python makes `.`) in the current folder:
/// refused in one line that says why and what to give instead, and the
/// folder left as it was.
#[test]
fn the_current_folder_is_refused_as_an_output_folder_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [&[&str]; 3] = [
        &["trace", "--transient", "20", "--window", "10"],
        &[
            "bifurcation",
            "--param",
            "fs=0:3:3",
            "--transient",
            "20",
            "--window",
            "10",
        ],
        &["reproduce", "--quick"],
    ];
    for args in cases {
        for out in [".", "..", ""] {
            let o = slidemap()
                .args(args)
                .args(["--out", out])
                .current_dir(dir.path())
                .output()
                .unwrap();
            let stderr = String::from_utf8_lossy(&o.stderr);
            assert!(!o.status.success(), "{args:?} --out '{out}'");
            if !out.is_empty() {
                assert!(
                    stderr.contains("is the current folder (or holds it)"),
                    "{stderr}"
                );
                assert!(stderr.contains("such as ./out"), "{stderr}");
            }
            assert_eq!(
                std::fs::read_dir(dir.path()).unwrap().count(),
                0,
                "{args:?}"
            );
        }
    }
}

/// Figure widths too narrow to lay out are refused with the narrowest
/// that can be, a width without its unit with a word on the unit; and the
/// trace's --periods is checked, its title saying the periods it shows.
#[test]
fn figure_widths_and_trace_periods_are_what_can_be_drawn() {
    for (width, needle) in [
        ("2in", "the narrowest whose map and colour bar fit"),
        ("300px", "(808px)"),
        ("3.5", "with its unit"),
    ] {
        let o = slidemap()
            .args([
                "sweep",
                "--x",
                "fs=1:2:2",
                "--y",
                "f0=2:3:2",
                "--figure-width",
                width,
            ])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        // A flag's value refused as the command line is read (exit 2).
        assert_eq!(o.status.code(), Some(2), "{width}: {stderr}");
        common::one_error(&stderr, &[width, needle]);
    }
    refused(&["trace", "--periods", "0"], &["--periods 0", "at least 1"]);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t");
    slidemap()
        .args([
            "trace",
            "--transient",
            "6",
            "--window",
            "3",
            "--periods",
            "1000000",
        ])
        .args(["--figure-format", "svg", "--out"])
        .arg(&out)
        .assert()
        .success();
    let svg = std::fs::read_to_string(out.join("trace.svg")).unwrap();
    // 6 + 3 time units of a 2π/10 period: 15 periods (the last partial).
    assert!(
        svg.contains("the last 15 periods"),
        "{}",
        &svg[..svg.len().min(4000)]
    );
    assert!(!svg.contains("1000000"));
}

/// Ctrl-C (SIGINT) on a sweep stops it at its next check: it says it was
/// interrupted, how many finished tiles it kept and that the same command
/// resumes, and exits 130; the same command then resumes from them. A
/// command that writes its output whole says that nothing half-written
/// was left.
#[test]
fn ctrl_c_says_what_was_kept_and_exits_130() {
    use std::time::{Duration, Instant};
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("map");
    let sweep = |out: &std::path::Path| {
        let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_slidemap"));
        c.args([
            "sweep",
            "--x",
            "fs=0:3:128",
            "--y",
            "f0=2:5:128",
            "--tile",
            "8",
        ])
        .args(["--backend", "cpu", "--window", "200", "--out"])
        .arg(out)
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped());
        c
    };
    let interrupt = |mut child: std::process::Child, ready: &dyn Fn() -> bool| {
        let started = Instant::now();
        while !ready() {
            assert!(
                started.elapsed() < Duration::from_secs(120),
                "it never got going"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) };
        let mut stderr = String::new();
        std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut stderr).unwrap();
        (child.wait().unwrap(), stderr)
    };
    let parts =
        |out: &std::path::Path| std::fs::read_dir(out.join("parts")).map_or(0, |d| d.count());
    let (status, stderr) = interrupt(sweep(&out).spawn().unwrap(), &|| parts(&out) >= 2);
    assert_eq!(status.code(), Some(130), "{stderr}");
    let line = stderr.lines().last().unwrap();
    assert!(
        line.starts_with("slidemap: interrupted (Ctrl-C): ")
            && line.contains("finished tiles are kept in")
            && line.contains("the same command resumes"),
        "{stderr}"
    );
    let kept: usize = line["slidemap: interrupted (Ctrl-C): ".len()..]
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!((2..256).contains(&kept), "{line}");
    let resumed = sweep(&out).output().unwrap();
    let said = String::from_utf8_lossy(&resumed.stderr);
    assert!(resumed.status.success(), "{said}");
    // A validation writes its folder whole: nothing of it is left.
    let checked = dir.path().join("validate");
    let mut validate = std::process::Command::new(env!("CARGO_BIN_EXE_slidemap"));
    validate
        .args(["validate", "--x", "fs=0:3:48", "--y", "f0=2:5:48", "--out"])
        .arg(&checked)
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped());
    let started = Instant::now();
    let (status, stderr) = interrupt(validate.spawn().unwrap(), &|| {
        started.elapsed() > Duration::from_millis(800)
    });
    assert_eq!(status.code(), Some(130), "{stderr}");
    assert!(
        stderr.trim_end().ends_with("nothing half-written was left"),
        "{stderr}"
    );
    assert!(!checked.exists());
}
