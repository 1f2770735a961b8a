//! The Python package: builds it into `.venv` with maturin (as the
//! README's set-up does) and runs its pytest suite, which checks it against
//! this build's command line (python/tests).

use crate::common;
use std::path::Path;
use std::process::Command;

#[test]
fn the_python_package_passes_its_tests() {
    let Some(python) = common::python(
        "maturin, pytest, numpy, pandas, pyarrow, xarray, dask, tqdm, nbclient, matplotlib, ruff",
        "the Python package's tests",
    ) else {
        return;
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let venv = root.join(".venv");
    let build = Command::new(&python)
        .args(["-m", "maturin", "develop", "--release", "--quiet"])
        .args(["-m", "python/Cargo.toml"])
        .env("VIRTUAL_ENV", &venv)
        .current_dir(root)
        .output()
        .unwrap();
    assert!(
        build.status.success(),
        "maturin develop failed:\n{}",
        String::from_utf8_lossy(&build.stderr)
    );
    let o = Command::new(&python)
        .args([
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            "python/tests",
        ])
        .env("SLIDEMAP_BIN", env!("CARGO_BIN_EXE_slidemap"))
        .current_dir(root)
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    eprintln!("{out}");
    assert!(
        o.status.success(),
        "pytest failed:\n{out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // The package's code as ruff has it (python/pyproject.toml's rules).
    for check in [&["check", "python"][..], &["format", "--check", "python"]] {
        let o = Command::new(&python)
            .args(["-m", "ruff"])
            .args(check)
            .current_dir(root)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "ruff {check:?}:\n{}",
            String::from_utf8_lossy(&o.stdout)
        );
    }
}
