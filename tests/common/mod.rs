//! Shared test helpers: the GPU context (or a skip notice) and small jobs.

#![allow(dead_code)]

use slidemap::core::model::{Backlash, Params};
use slidemap::core::observe::Horizon;
use slidemap::ensemble::gpu::{GpuBackend, GpuContext};
use slidemap::ensemble::{cpu::CpuBackend, Backend, Job, Precision};
use std::sync::{Arc, OnceLock};

/// The GPU context, or `None` with a notice when no adapter exists. With
/// SLIDEMAP_REQUIRE_GPU set (CI sets it), a missing adapter fails instead.
pub fn gpu() -> Option<Arc<GpuContext>> {
    static CTX: OnceLock<Option<Arc<GpuContext>>> = OnceLock::new();
    CTX.get_or_init(|| {
        let ctx = GpuContext::new().expect("opening the GPU failed");
        match &ctx {
            Some(c) => eprintln!("GPU tests run on {}", c.describe()),
            None if std::env::var_os("SLIDEMAP_REQUIRE_GPU").is_some() => {
                panic!("SLIDEMAP_REQUIRE_GPU is set but no GPU adapter exists")
            }
            None => skipped("GPU tests: no adapter (set SLIDEMAP_REQUIRE_GPU=1 to fail instead)"),
        }
        ctx
    })
    .clone()
}

/// A job over `points` (fs, f0) with the paper's other parameters.
pub fn job(points: &[(f64, f64)], transient: f64, window: f64) -> Job {
    let base = Params::default();
    let instances = points
        .iter()
        .map(|&(fs, f0)| Params { fs, f0, ..base })
        .collect();
    Job::new(
        instances,
        Backlash::Cubic,
        Horizon::from_times(transient, window, base.period()),
        64,
    )
    .unwrap()
}

/// An n x n grid over fs in [0, 3] and f0 in [2, 5].
pub fn grid(n: usize) -> Vec<(f64, f64)> {
    let mut v = Vec::new();
    for j in 0..n {
        for i in 0..n {
            v.push((
                3.0 * i as f64 / (n - 1) as f64,
                2.0 + 3.0 * j as f64 / (n - 1) as f64,
            ));
        }
    }
    v
}

/// Says on the terminal that a test part was skipped and why. It writes to
/// the process's stderr directly, which the test harness does not capture,
/// so a skip is seen even when the test passes.
/// The Python of the virtual environment that `scripts/setup.sh --tests`
/// makes, if it imports `modules`. Without it the test `what` says it
/// skipped, unless SLIDEMAP_REQUIRE_PYTHON is set (CI sets it).
pub fn python(modules: &str, what: &str) -> Option<std::path::PathBuf> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let venv = root.join(".venv/bin/python");
    let ok = venv.exists()
        && std::process::Command::new(&venv)
            .args(["-c", &format!("import {modules}")])
            .status()
            .is_ok_and(|s| s.success());
    if ok {
        return Some(venv);
    }
    if std::env::var_os("SLIDEMAP_REQUIRE_PYTHON").is_some() {
        panic!("SLIDEMAP_REQUIRE_PYTHON is set but .venv cannot import {modules}: run scripts/setup.sh --tests");
    }
    skipped(&format!(
        "{what}: no .venv that imports {modules} (scripts/setup.sh --tests makes it)"
    ));
    None
}

pub fn skipped(what: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "SKIPPED: {what}");
}

/// The native backend in both precisions and wgpu in each precision the
/// adapter offers; what cannot run is reported as SKIPPED for `what`.
pub fn backends(what: &str) -> Vec<Box<dyn Backend>> {
    let mut v: Vec<Box<dyn Backend>> = vec![
        Box::new(CpuBackend {
            precision: Precision::F32,
        }),
        Box::new(CpuBackend {
            precision: Precision::F64,
        }),
    ];
    match gpu() {
        None => skipped(&format!("wgpu-f32 and wgpu-f64 in {what}: no adapter")),
        Some(ctx) => {
            v.push(Box::new(GpuBackend::new(ctx.clone(), Precision::F32)));
            if ctx.supports_f64 {
                v.push(Box::new(GpuBackend::new(ctx, Precision::F64)));
            } else {
                skipped(&format!(
                    "wgpu-f64 in {what}: the adapter has no SHADER_F64"
                ));
            }
        }
    }
    v
}

/// Everything under `root`, without following links or opening anything
/// but regular files: each path with its kind, mode and bytes (or link
/// target), to compare a tree before and after a run byte for byte.
pub fn hash_tree(root: &std::path::Path) -> std::collections::BTreeMap<std::path::PathBuf, String> {
    use std::os::unix::fs::PermissionsExt;
    let mut out = std::collections::BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            let meta = std::fs::symlink_metadata(&p).unwrap();
            let mode = meta.permissions().mode();
            let t = meta.file_type();
            let what = if t.is_symlink() {
                format!(
                    "link {mode:o} -> {}",
                    std::fs::read_link(&p).unwrap().display()
                )
            } else if t.is_dir() {
                stack.push(p.clone());
                format!("folder {mode:o}")
            } else if t.is_file() {
                format!("file {mode:o} {:?}", std::fs::read(&p).unwrap())
            } else {
                format!("special {mode:o} {t:?}")
            };
            out.insert(p.strip_prefix(root).unwrap().to_path_buf(), what);
        }
    }
    out
}

/// The binary, with a temporary XDG_RUNTIME_DIR and none of the job
/// arrays' variables (which would make a sweep a shard), under a time limit.
pub fn slidemap() -> assert_cmd::Command {
    let mut c = assert_cmd::Command::cargo_bin("slidemap").unwrap();
    c.env("XDG_RUNTIME_DIR", std::env::temp_dir());
    for var in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_MIN",
        "SLURM_ARRAY_TASK_MAX",
        "SLURM_ARRAY_TASK_COUNT",
        "SLURM_ARRAY_TASK_STEP",
        "JOB_COMPLETION_INDEX",
        "SLIDEMAP_SHARDS",
    ] {
        c.env_remove(var);
    }
    c.timeout(std::time::Duration::from_secs(300));
    c
}

/// Asserts that `text` (a run's stderr) holds exactly one error line, and
/// that it names every needle.
pub fn one_error(text: &str, needles: &[&str]) {
    let errors: Vec<&str> = text.lines().filter(|l| l.starts_with("error")).collect();
    assert_eq!(errors.len(), 1, "{text}");
    for n in needles {
        assert!(errors[0].contains(n), "{n:?} not in {text}");
    }
}

/// Every file under `dir` whose name ends in `.ext`, sorted.
pub fn files_under(dir: &std::path::Path, ext: &str) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == ext) {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}
