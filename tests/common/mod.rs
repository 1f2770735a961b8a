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
pub fn slidemap() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_slidemap"));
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

/// A command to run with its output captured, under a time limit (past
/// it the run is killed and `output` is an error), and with assertions on
/// how it exited. Its stdin is empty.
pub struct Command {
    inner: std::process::Command,
    limit: Option<std::time::Duration>,
}

impl Command {
    pub fn new(program: impl AsRef<std::ffi::OsStr>) -> Self {
        Self {
            inner: std::process::Command::new(program),
            limit: None,
        }
    }

    pub fn arg(&mut self, arg: impl AsRef<std::ffi::OsStr>) -> &mut Self {
        self.inner.arg(arg);
        self
    }

    pub fn args<S: AsRef<std::ffi::OsStr>>(
        &mut self,
        args: impl IntoIterator<Item = S>,
    ) -> &mut Self {
        self.inner.args(args);
        self
    }

    pub fn env(
        &mut self,
        key: impl AsRef<std::ffi::OsStr>,
        value: impl AsRef<std::ffi::OsStr>,
    ) -> &mut Self {
        self.inner.env(key, value);
        self
    }

    pub fn env_remove(&mut self, key: impl AsRef<std::ffi::OsStr>) -> &mut Self {
        self.inner.env_remove(key);
        self
    }

    pub fn current_dir(&mut self, dir: impl AsRef<std::path::Path>) -> &mut Self {
        self.inner.current_dir(dir);
        self
    }

    pub fn timeout(&mut self, limit: std::time::Duration) -> &mut Self {
        self.limit = Some(limit);
        self
    }

    /// Runs it to the end, or kills it at the time limit (an error).
    pub fn output(&mut self) -> std::io::Result<std::process::Output> {
        use std::io::Read;
        use std::process::Stdio;
        let mut child = self
            .inner
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()?;
        let drain = |mut pipe: Box<dyn Read + Send>| {
            std::thread::spawn(move || {
                let mut bytes = Vec::new();
                let _ = pipe.read_to_end(&mut bytes);
                bytes
            })
        };
        let stdout = drain(Box::new(child.stdout.take().unwrap()));
        let stderr = drain(Box::new(child.stderr.take().unwrap()));
        let started = std::time::Instant::now();
        let status = loop {
            if let Some(status) = child.try_wait()? {
                break status;
            }
            if self.limit.is_some_and(|l| started.elapsed() > l) {
                let _ = child.kill();
                let _ = child.wait();
                return Err(std::io::Error::new(
                    std::io::ErrorKind::TimedOut,
                    format!("{:?} ran past {:?}", self.inner, self.limit.unwrap()),
                ));
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        };
        Ok(std::process::Output {
            status,
            stdout: stdout.join().unwrap(),
            stderr: stderr.join().unwrap(),
        })
    }

    /// Runs it, for assertions on how it exited.
    pub fn assert(&mut self) -> Assert {
        Assert(self.output().expect("the command could not run"))
    }
}

/// How a command exited, asserted.
pub struct Assert(std::process::Output);

impl Assert {
    pub fn success(self) -> Self {
        assert!(
            self.0.status.success(),
            "expected success:\n{}",
            self.describe()
        );
        self
    }

    pub fn failure(self) -> Self {
        assert!(
            !self.0.status.success(),
            "expected failure:\n{}",
            self.describe()
        );
        self
    }

    pub fn get_output(&self) -> &std::process::Output {
        &self.0
    }

    fn describe(&self) -> String {
        format!(
            "{}\nstdout: {}\nstderr: {}",
            self.0.status,
            String::from_utf8_lossy(&self.0.stdout),
            String::from_utf8_lossy(&self.0.stderr)
        )
    }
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
