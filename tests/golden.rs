//! The paper's system as a model file keeps its outputs byte for byte: for
//! each case (the default map on cpu and wgpu in f32 and f64, a Parquet
//! map, `--lyapunov` maps, a basin map, the dead zone, a trace and a
//! bifurcation diagram), every file a run writes but run.json (which holds
//! timings) has the SHA-256 that 719475d's binary wrote, recorded in
//! `tests/golden/719475d.sha256`. Each case runs twice: with `--model` naming
//! the paper's file, and with no model at all.
//!
//! To record the sums again from another binary (for instance 719475d's,
//! built in a worktree): `SLIDEMAP_GOLDEN_BIN=path/to/slidemap cargo test
//! --release --test main golden -- --ignored`.
//!
//! A figure redrawn on purpose since 719475d (CHANGELOG.md says which and
//! why) is listed in `tests/golden/redrawn.sha256` with the sum this
//! build writes; every table, part and manifest still has 719475d's bytes.
//! `SLIDEMAP_GOLDEN_REDRAWN=lyapunov.png,... cargo test --release --test
//! main golden -- --ignored` records those figures' sums from this build.

use crate::common::{skipped, slidemap};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The recorded sums, relative to the repository root.
const SUMS: &str = "tests/golden/719475d.sha256";

/// The sums of the figures redrawn since 719475d, from this build.
const REDRAWN: &str = "tests/golden/redrawn.sha256";

/// Twenty periods of transient and ten of window, at the default omega = 10.
const HORIZON: [&str; 4] = [
    "--transient",
    "12.566370614359172",
    "--window",
    "6.283185307179586",
];

/// A case: its name, whether it runs the exact dead zone (the second
/// paper file) instead of the cubic fit, and its command line.
type Case = (&'static str, bool, &'static str);

const CASES: &[Case] = &[
    ("sweep-cpu-f32", false, "sweep --x fs=0:3:24 --y f0=2:5:16 --format csv --backend cpu --precision f32"),
    ("sweep-cpu-f64", false, "sweep --x fs=0:3:24 --y f0=2:5:16 --format csv --backend cpu --precision f64"),
    ("sweep-gpu-f32", false, "sweep --x fs=0:3:24 --y f0=2:5:16 --format csv --backend gpu --precision f32"),
    ("sweep-gpu-f64", false, "sweep --x fs=0:3:24 --y f0=2:5:16 --format csv --backend gpu --precision f64"),
    ("parquet-cpu-f32", false, "sweep --x fs=0:3:12 --y f0=2:5:12 --backend cpu --precision f32"),
    ("lyapunov-cpu-f64", false, "sweep --x fs=0:3:12 --y f0=2:5:8 --format csv --backend cpu --precision f64 --lyapunov"),
    ("lyapunov-gpu-f32", false, "sweep --x fs=0:3:12 --y f0=2:5:8 --format csv --backend gpu --precision f32 --lyapunov"),
    ("basin-cpu-f64", false, "sweep --x x1_0=-2:2:12 --y x3_0=8:12:8 --set fs=2.55 --set f0=2 --format csv --backend cpu --precision f64"),
    ("deadzone-cpu-f64", true, "sweep --x fs=0:3:12 --y f0=2:5:8 --format csv --backend cpu --precision f64"),
    ("trace", false, "trace --t-end 6.283185307179586 --transient 3.141592653589793 --window 3.141592653589793"),
    ("bifurcation", false, "bifurcation --param fs=0:3:16 --backend cpu"),
];

/// How a case names its model: `--model FILE`, no model (the default), or
/// as 719475d did, which had no model files.
#[derive(Clone, Copy, Debug)]
enum Named {
    ModelFile,
    Default,
    Before,
}

/// Runs `case` with `program` into `out`, and returns the sum of every
/// file it wrote but run.json, by path.
fn run(program: &Path, case: &Case, named: Named, out: &Path) -> BTreeMap<String, String> {
    let mut c = if program == Path::new(env!("CARGO_BIN_EXE_slidemap")) {
        slidemap()
    } else {
        let mut c = crate::common::Command::new(program);
        c.env("XDG_RUNTIME_DIR", std::env::temp_dir());
        c
    };
    let &(name, deadzone, line) = case;
    c.args(line.split(' '));
    if !line.starts_with("trace") {
        c.args(HORIZON);
    }
    match (named, deadzone) {
        (Named::ModelFile, false) => c.args(["--model", "relative_rotation"]),
        (Named::ModelFile, true) => c.args(["--model", "relative_rotation_deadzone"]),
        (_, true) => c.args(["--backlash", "deadzone"]),
        (_, false) => &mut c,
    };
    c.arg("--out").arg(out).assert().success();
    let mut sums = BTreeMap::new();
    let mut stack = vec![out.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.file_name().unwrap() != "run.json" {
                let rel = p.strip_prefix(out).unwrap().to_string_lossy().into_owned();
                let sum = Sha256::digest(std::fs::read(&p).unwrap());
                let hex: String = sum.iter().map(|b| format!("{b:02x}")).collect();
                sums.insert(format!("{name}/{rel}"), hex);
            }
        }
    }
    sums
}

/// The recorded sums, by `case/path`: 719475d's, where a redrawn figure
/// has its own.
fn recorded() -> BTreeMap<String, String> {
    let mut sums = read_sums(SUMS);
    for (path, sum) in read_sums(REDRAWN) {
        assert!(
            path.ends_with(".png") || path.ends_with(".svg"),
            "{REDRAWN} lists {path}, which is not a figure: only figures are redrawn"
        );
        assert!(
            sums.insert(path.clone(), sum).is_some(),
            "{REDRAWN} lists {path}, which 719475d did not write"
        );
    }
    sums
}

/// The sums of a file of `SUM  PATH` lines, by path.
fn read_sums(file: &str) -> BTreeMap<String, String> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(file);
    let text = std::fs::read_to_string(&path).unwrap();
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let (sum, path) = l.split_once("  ").expect("a line is SUM  PATH");
            (path.to_string(), sum.to_string())
        })
        .collect()
}

/// Every case, with `--model` and without, writes 719475d's bytes.
#[test]
fn the_paper_model_file_keeps_719475d_outputs_byte_for_byte() {
    let want = recorded();
    let gpu = crate::common::gpu().is_some();
    let dir = tempfile::tempdir().unwrap();
    let program = PathBuf::from(env!("CARGO_BIN_EXE_slidemap"));
    let mut checked = 0;
    for case in CASES {
        let name = case.0;
        if case.2.contains("--backend gpu") && !gpu {
            skipped(&format!("golden case {name}: no GPU adapter"));
            continue;
        }
        let expected: BTreeMap<&String, &String> = want
            .iter()
            .filter(|(k, _)| k.starts_with(&format!("{name}/")))
            .collect();
        assert!(!expected.is_empty(), "{SUMS} has no sums for {name}");
        for named in [Named::ModelFile, Named::Default] {
            let out = dir.path().join(format!("{name}-{named:?}"));
            let got = run(&program, case, named, &out);
            let got: BTreeMap<&String, &String> = got.iter().collect();
            let differ: std::collections::BTreeSet<&&String> = expected
                .keys()
                .chain(got.keys())
                .filter(|k| expected.get(**k) != got.get(**k))
                .collect();
            assert!(
                differ.is_empty(),
                "{name} ({named:?}): these files differ from 719475d's (or, for a figure listed in {REDRAWN}, from its redrawn sum), or are missing on one side: {differ:?}"
            );
            checked += got.len();
        }
    }
    eprintln!("golden: {checked} files equal 719475d's byte for byte");
}

/// Records the sums from `SLIDEMAP_GOLDEN_BIN`, or with
/// `SLIDEMAP_GOLDEN_REDRAWN` the redrawn figures' from this build (run on
/// purpose, see the module's docs).
#[test]
#[ignore = "records tests/golden/719475d.sha256 from SLIDEMAP_GOLDEN_BIN"]
fn record_golden_sums() {
    if let Some(names) = std::env::var_os("SLIDEMAP_GOLDEN_REDRAWN") {
        let names: Vec<String> = names
            .to_string_lossy()
            .split(',')
            .map(String::from)
            .collect();
        let program = PathBuf::from(env!("CARGO_BIN_EXE_slidemap"));
        let dir = tempfile::tempdir().unwrap();
        let before = read_sums(SUMS);
        let mut lines = String::new();
        for case in CASES {
            let out = dir.path().join(case.0);
            for (path, sum) in run(&program, case, Named::Default, &out) {
                let figure = path.rsplit('/').next().unwrap_or_default().to_string();
                if names.contains(&figure) && before.get(&path) != Some(&sum) {
                    lines.push_str(&format!("{sum}  {path}\n"));
                }
            }
        }
        std::fs::write(
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(REDRAWN),
            lines,
        )
        .unwrap();
        return;
    }
    let Some(program) = std::env::var_os("SLIDEMAP_GOLDEN_BIN") else {
        panic!("set SLIDEMAP_GOLDEN_BIN to the binary whose outputs to record");
    };
    let program = PathBuf::from(program);
    let dir = tempfile::tempdir().unwrap();
    let mut lines = String::new();
    for case in CASES {
        let out = dir.path().join(case.0);
        for (path, sum) in run(&program, case, Named::Before, &out) {
            lines.push_str(&format!("{sum}  {path}\n"));
        }
    }
    std::fs::write(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(SUMS), lines).unwrap();
}
