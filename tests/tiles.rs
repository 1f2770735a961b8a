//! Tiled sweeps as a task of a cluster: resume after SIGKILL, shards from a
//! Slurm job array's and a Kubernetes Indexed Job's environment merged into
//! the single-process map, merge's refusals (a missing tile, two
//! configurations, a corrupt part) that leave the folder untouched, Parquet
//! read back equal to the in-memory results, and bad input and full or
//! read-only disks that lose no finished tile.

use crate::common;

use common::slidemap;
use slidemap::core::observe::{Cell, Kind, Observables};
use slidemap::ensemble::{cpu::CpuBackend, Backend, Job, Precision};
use slidemap::io::dataset;
use slidemap::io::table::{map_columns, write_map_table, TableFormat};
use slidemap::io::tiles::TileStore;
use std::path::Path;
use std::process::Output;
use std::time::Duration;

/// A 22 x 20 map in 6 x 6 tiles (16 tiles, those of the last column and
/// row narrower).
const SMALL: [&str; 7] = [
    "sweep",
    "--x",
    "fs=0.5:3:22",
    "--y",
    "f0=2:5:20",
    "--backend",
    "cpu",
];
/// The short horizon and the tiles, unless a test gives its own.
const DEFAULTS: [(&str, &str); 3] = [("--transient", "20"), ("--window", "10"), ("--tile", "6")];

fn sweep_args(extra: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = SMALL.iter().map(|s| s.to_string()).collect();
    for (flag, value) in DEFAULTS {
        if !extra.contains(&flag) {
            v.extend([flag.to_string(), value.to_string()]);
        }
    }
    v.extend(extra.iter().map(|s| s.to_string()));
    v
}

fn sweep(out: &Path, extra: &[&str]) -> Output {
    slidemap()
        .args(sweep_args(extra))
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

/// Runs slidemap with `args`, then `extra` and `--out out`, which must
/// succeed.
fn run_ok<S: AsRef<std::ffi::OsStr>>(args: &[S], extra: &[&str], out: &Path) {
    let o = slidemap()
        .args(args)
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Every cell of a Parquet table's rows, NaN compared by its bits.
fn table_cells(path: &Path) -> Vec<Vec<String>> {
    let table = dataset::read(path).unwrap();
    let columns = map_columns(table.has("lyap1"), table.has("attractor"));
    let mut rows = Vec::new();
    table
        .for_each_row(&columns, |r| {
            rows.push(r.iter().map(|c| format!("{c:?}")).collect());
            Ok(())
        })
        .unwrap();
    rows
}

fn json(o: &Output) -> serde_json::Value {
    serde_json::from_slice(&o.stdout).unwrap_or_else(|_| panic!("{}", stderr(o)))
}

#[test]
fn a_killed_sweep_resumes_and_equals_an_uninterrupted_run() {
    let root = tempfile::tempdir().unwrap();
    let (whole, killed) = (root.path().join("whole"), root.path().join("killed"));
    let long = ["--lyapunov", "--transient", "600"];
    let done = sweep(&whole, &long);
    assert!(done.status.success(), "{}", stderr(&done));

    let bin = env!("CARGO_BIN_EXE_slidemap");
    let mut run = std::process::Command::new(bin)
        .args(sweep_args(&long))
        .arg("--out")
        .arg(&killed)
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .stderr(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let parts = killed.join("parts");
    // Finished parts only, not a temporary file being written.
    let count = || {
        std::fs::read_dir(&parts).map_or(0, |d| {
            d.filter(|e| {
                let name = e.as_ref().unwrap().file_name();
                let name = name.to_string_lossy();
                name.starts_with("tile-") && name.ends_with(".parquet")
            })
            .count()
        })
    };
    let started = std::time::Instant::now();
    while count() == 0 && started.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(2));
    }
    run.kill().unwrap();
    std::thread::sleep(Duration::from_millis(100));
    let finished = count();
    eprintln!("killed with {finished} of 16 tiles finished");
    assert!(
        (1..16).contains(&finished),
        "killed part-way: {finished} of 16 tiles"
    );
    assert!(!killed.join("map.parquet").exists());
    // Rerun before the killed process is reaped (a zombie holds no lock).
    let next = sweep(&killed, &[&long[..], &["--json"]].concat());
    let _ = run.wait();
    let v = json(&next);
    assert_eq!(v["skipped"], finished as u64, "{v}");
    assert_eq!(v["computed"], 16 - finished as u64, "{v}");

    // Tile by tile and value by value, then the map.
    let (a, b) = (
        TileStore::load(&whole).unwrap(),
        TileStore::load(&killed).unwrap(),
    );
    assert_eq!(a.manifest.hash, b.manifest.hash);
    for t in 0..16 {
        let (x, y) = (a.read(t).unwrap(), b.read(t).unwrap());
        for (k, (p, q)) in x.iter().zip(&y).enumerate() {
            let cells = |o: &Observables| o.cells().map(|c| format!("{c:?}")).collect::<Vec<_>>();
            assert_eq!(cells(p), cells(q), "tile {t}, cell {k}");
        }
    }
    assert_eq!(
        table_cells(&whole.join("map.parquet")),
        table_cells(&killed.join("map.parquet"))
    );
    // The tiled map equals one run of the whole grid as a single tile.
    let one = root.path().join("one");
    assert!(sweep(&one, &[&long[..], &["--tile", "64"]].concat())
        .status
        .success());
    assert_eq!(
        table_cells(&whole.join("map.parquet")),
        table_cells(&one.join("map.parquet"))
    );
}

#[test]
fn shards_from_slurm_and_kubernetes_merge_into_the_single_process_map() {
    let root = tempfile::tempdir().unwrap();
    let single = root.path().join("single");
    assert!(sweep(&single, &[]).status.success());
    let out = root.path().join("sharded");
    // A Slurm array --array=1-4, run as four processes at once.
    let bin = env!("CARGO_BIN_EXE_slidemap");
    let mut children: Vec<_> = Vec::new();
    for id in 1..=4 {
        children.push(
            std::process::Command::new(bin)
                .args(sweep_args(&["--json"]))
                .arg("--out")
                .arg(&out)
                .env("XDG_RUNTIME_DIR", std::env::temp_dir())
                .env("SLURM_ARRAY_TASK_ID", id.to_string())
                .env("SLURM_ARRAY_TASK_MIN", "1")
                .env("SLURM_ARRAY_TASK_MAX", "4")
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap(),
        );
    }
    for (k, child) in children.into_iter().enumerate() {
        let o = child.wait_with_output().unwrap();
        let v = json(&o);
        assert_eq!(v["shard"]["index"], k as u64, "{v}");
        assert_eq!(v["computed"], 4, "shard {k}: {v}");
    }
    assert!(!out.join("map.parquet").exists(), "a shard wrote the map");
    // A requeued shard (Kubernetes Indexed Job, index 2 of 4) redoes only
    // its own missing tile: tiles 2, 6, 10, 14 are its.
    std::fs::remove_file(out.join("parts/tile-000010.parquet")).unwrap();
    let kept = std::fs::read(out.join("parts/tile-000006.parquet")).unwrap();
    let requeued = slidemap()
        .args(sweep_args(&["--json"]))
        .arg("--out")
        .arg(&out)
        .env("JOB_COMPLETION_INDEX", "2")
        .env("SLIDEMAP_SHARDS", "4")
        .output()
        .unwrap();
    let v = json(&requeued);
    assert_eq!(
        (v["computed"].as_u64(), v["skipped"].as_u64()),
        (Some(1), Some(3)),
        "{v}"
    );
    assert_eq!(
        std::fs::read(out.join("parts/tile-000006.parquet")).unwrap(),
        kept
    );

    let merged = slidemap()
        .args(["merge", "--json"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(merged.status.success(), "{}", stderr(&merged));
    assert_eq!(json(&merged)["instances"], 22 * 20);
    assert_eq!(
        table_cells(&single.join("map.parquet")),
        table_cells(&out.join("map.parquet"))
    );
    assert!(out.join("regime.png").is_file() && out.join("run.json").is_file());
}

#[test]
fn merge_refuses_missing_foreign_and_corrupt_tiles_and_touches_nothing() {
    let root = tempfile::tempdir().unwrap();
    let other = root.path().join("other");
    assert!(sweep(&other, &["--steps-per-period", "32"])
        .status
        .success());
    let out = root.path().join("map");
    // Shards 0 and 1 of 2 done but for one tile: tile 5 (shard 1's) is lost.
    for k in ["0/2", "1/2"] {
        assert!(sweep(&out, &["--shard", k]).status.success());
    }
    std::fs::remove_file(out.join("parts/tile-000005.parquet")).unwrap();
    std::fs::remove_file(out.join("parts/tile-000009.parquet")).unwrap();
    let refused = |code: i32, needles: &[&str]| {
        let before = common::hash_tree(&out);
        let o = slidemap()
            .args(["merge", "--json"])
            .arg(&out)
            .output()
            .unwrap();
        let text = stderr(&o);
        assert_eq!(o.status.code(), Some(code), "{text}");
        assert_eq!(text.trim().lines().count(), 1, "{text}");
        for n in needles {
            assert!(text.contains(n), "{n:?} not in {text}");
        }
        assert!(json(&o)["error"].is_string());
        assert_eq!(common::hash_tree(&out), before, "merge touched the folder");
    };
    refused(3, &["2 of 16 tiles are missing", "tiles 5, 9"]);
    // Two configurations: a part of another run put in place of a lost one.
    for t in ["5", "9"] {
        std::fs::copy(
            other.join(format!("parts/tile-00000{t}.parquet")),
            out.join(format!("parts/tile-00000{t}.parquet")),
        )
        .unwrap();
    }
    refused(4, &["tile-000005.parquet", "another configuration"]);
    // A truncated part (the foreign ones removed and redone first).
    for t in ["5", "9"] {
        std::fs::remove_file(out.join(format!("parts/tile-00000{t}.parquet"))).unwrap();
    }
    assert!(sweep(&out, &["--shard", "1/2"]).status.success());
    let part = out.join("parts/tile-000003.parquet");
    let bytes = std::fs::read(&part).unwrap();
    std::fs::write(&part, &bytes[..bytes.len() / 2]).unwrap();
    refused(4, &["tile-000003.parquet", "corrupt or truncated"]);
    // Mended, it merges.
    std::fs::write(&part, &bytes).unwrap();
    let o = slidemap().arg("merge").arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    // A folder that is not a tiled sweep's.
    let o = slidemap().arg("merge").arg(root.path()).output().unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("no manifest.json"), "{}", stderr(&o));
}

#[test]
fn another_configuration_is_refused_unless_overwrite() {
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("map");
    assert!(sweep(&out, &[]).status.success());
    let before = common::hash_tree(&out);
    let o = sweep(&out, &["--steps-per-period", "32"]);
    let text = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{text}");
    assert_eq!(
        text.lines().filter(|l| l.starts_with("error")).count(),
        1,
        "{text}"
    );
    assert!(
        text.contains("another configuration")
            && text.contains("--steps-per-period 64 (the default) there, 32 here"),
        "{text}"
    );
    assert!(text.contains("--overwrite"), "{text}");
    assert_eq!(common::hash_tree(&out), before);
    // The same command again finds every tile done.
    let again = json(&sweep(&out, &["--json"]));
    assert_eq!(
        (again["computed"].as_u64(), again["skipped"].as_u64()),
        (Some(0), Some(16))
    );
    let o = sweep(&out, &["--steps-per-period", "32", "--overwrite", "--json"]);
    assert_eq!(json(&o)["computed"], 16);
    let store = TileStore::load(&out).unwrap();
    assert_eq!(store.config().steps_per_period, 32);
}

#[test]
fn parquet_reads_back_the_in_memory_results() {
    let backend = CpuBackend {
        precision: Precision::F64,
    };
    let points = common::grid(5);
    let mut job: Job = common::job(&points, 20.0, 20.0);
    job.lyapunov = true;
    // One instance diverges (NaN exponents, -inf lambda3 for the stuck ones).
    job.instances[3].mu2 = -1000.0;
    let obs = backend.run(&job, &|_| {}).unwrap();
    let grid = slidemap::core::grid::Grid::new(
        slidemap::core::grid::Axis::parse("fs=0:3:5").unwrap(),
        slidemap::core::grid::Axis::parse("f0=2:5:5").unwrap(),
        job.instances[0],
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let meta = [("slidemap.hash".to_string(), "abc".to_string())];
    write_map_table(
        dir.path(),
        TableFormat::Parquet,
        &grid,
        [0.0; 3],
        &obs,
        None,
        &meta,
    )
    .unwrap();
    let table = dataset::read(&dir.path().join("map.parquet")).unwrap();
    assert_eq!(table.metadata["slidemap.hash"], "abc");
    assert_eq!(table.rows(), obs.len());
    let columns = map_columns(true, false);
    let mut k = 0;
    table
        .for_each_row(&columns, |row| {
            let o = &obs[k];
            let want: Vec<Cell> = o.cells().collect();
            for ((name, _), (got, want)) in columns[20..].iter().zip(row[20..].iter().zip(&want)) {
                let same = match (got, want) {
                    (Cell::Real(a), Cell::Real(b)) => a.to_bits() == b.to_bits(),
                    (a, b) => a == b,
                };
                assert!(same, "instance {k}, {name}: {got:?} read, {want:?} held");
            }
            assert_eq!(row[0], Cell::Count((k % 5) as u32));
            k += 1;
            Ok(())
        })
        .unwrap();
    assert_eq!(k, obs.len());
    assert!(obs.iter().any(|o| o.flags.diverged), "no diverged instance");
    assert!(obs.iter().any(|o| o.exponent(2) == f64::NEG_INFINITY));
}

#[test]
fn bad_shards_tiles_and_folders_are_one_line_and_lose_no_tile() {
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("map");
    assert!(sweep(&out, &["--shard", "0/4"]).status.success());
    let before = common::hash_tree(&out);
    let expect = |o: Output, needles: &[&str]| {
        assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
        common::one_error(&stderr(&o), needles);
    };
    expect(sweep(&out, &["--shard", "5/4"]), &["shard 5 of 4"]);
    expect(sweep(&out, &["--shard", "0/0"]), &["shard 0 of 0"]);
    expect(sweep(&out, &["--shard", "one/4"]), &["--shard 'one/4'"]);
    expect(sweep(&out, &["--shard", "1/x"]), &["--shard '1/x'"]);
    expect(sweep(&out, &["--tile", "0"]), &["--tile '0'"]);
    expect(sweep(&out, &["--tile", "8x"]), &["--tile '8x'"]);
    let k8s = slidemap()
        .args(sweep_args(&[]))
        .arg("--out")
        .arg(&out)
        .env("JOB_COMPLETION_INDEX", "1")
        .output()
        .unwrap();
    expect(k8s, &["JOB_COMPLETION_INDEX=1", "SLIDEMAP_SHARDS"]);
    let slurm = slidemap()
        .args(sweep_args(&[]))
        .arg("--out")
        .arg(&out)
        .env("SLURM_ARRAY_TASK_ID", "x")
        .output()
        .unwrap();
    expect(slurm, &["SLURM_ARRAY_TASK_ID", "'x'"]);
    expect(sweep(&out, &["--adapter", "no-such-gpu"]), &["--adapter"]);
    assert_eq!(
        common::hash_tree(&out),
        before,
        "a refused run changed the folder"
    );
}

/// A full disk part-way through the tiles, then the same folder read-only:
/// one line each, the finished tiles kept; with room again the run resumes
/// to the map of a clean run. Needs a small tmpfs (root on Linux), else the
/// test says it skipped.
#[test]
fn a_full_or_read_only_disk_is_one_line_and_loses_no_finished_tile() {
    let root = tempfile::tempdir().unwrap();
    let tiny = root.path().join("tiny");
    std::fs::create_dir(&tiny).unwrap();
    let mount = |opts: &str| {
        let mut c = std::process::Command::new("mount");
        if opts.starts_with("remount") {
            c.args(["-o", opts]).arg(&tiny);
        } else {
            c.args(["-t", "tmpfs", "-o", opts, "tmpfs"]).arg(&tiny);
        }
        c.output().is_ok_and(|o| o.status.success())
    };
    if !mount("size=96k") {
        common::skipped("full-disk test: cannot mount a small tmpfs here");
        return;
    }
    let out = tiny.join("map");
    let full = sweep(&out, &[]);
    let parts = || -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(out.join("parts"))
            .map(|d| {
                d.map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                    .collect()
            })
            .unwrap_or_default();
        v.sort();
        v
    };
    let kept = parts();
    eprintln!("the full disk kept {} of 16 tiles", kept.len());
    let ro = mount("remount,ro").then(|| sweep(&out, &[]));
    let after_ro = parts();
    let resumed = mount("remount,rw,size=64m").then(|| sweep(&out, &["--json"]));
    let result = resumed
        .as_ref()
        .map(|_| table_cells(&out.join("map.parquet")));
    let _ = std::process::Command::new("umount").arg(&tiny).status();

    let text = stderr(&full);
    assert_eq!(full.status.code(), Some(1), "{text}");
    let last = text.trim().lines().last().unwrap();
    assert!(last.contains("no space left on the device"), "{text}");
    assert!(
        last.contains("the tiles finished before it are kept"),
        "{text}"
    );
    assert!(!kept.is_empty() && kept.len() < 16, "{kept:?}");
    assert!(
        kept.iter()
            .all(|p| p.ends_with(".parquet") && p.starts_with("tile-")),
        "{kept:?}"
    );
    let ro = ro.expect("remount read-only");
    let text = stderr(&ro);
    assert_eq!(ro.status.code(), Some(1), "{text}");
    assert!(
        text.trim()
            .lines()
            .last()
            .unwrap()
            .contains("Read-only file system"),
        "{text}"
    );
    assert_eq!(after_ro, kept);
    let v = json(&resumed.expect("remount with room"));
    assert_eq!(v["skipped"], kept.len() as u64, "{v}");
    let clean = root.path().join("clean");
    assert!(sweep(&clean, &[]).status.success());
    assert_eq!(result.unwrap(), table_cells(&clean.join("map.parquet")));
}

/// examples/slurm/sweep.sbatch as it runs: on the login node it submits the
/// array and a merge that depends on it (a stand-in `sbatch` records the
/// calls); as the array's tasks (the environment Slurm gives them, for the
/// script's own `--array`) it makes every tile; the merge it submitted
/// then writes the map.
#[test]
fn the_slurm_example_submits_an_array_and_a_merge_that_make_the_map() {
    use std::os::unix::fs::PermissionsExt;
    let root = tempfile::tempdir().unwrap();
    let bin = root.path().join("bin");
    std::fs::create_dir(&bin).unwrap();
    std::os::unix::fs::symlink(env!("CARGO_BIN_EXE_slidemap"), bin.join("slidemap")).unwrap();
    let log = root.path().join("sbatch.log");
    std::fs::write(
        bin.join("sbatch"),
        "#!/bin/sh\nfor a in \"$@\"; do printf '%s\\n' \"$a\"; done >> \"$SBATCH_LOG\"\necho '4242;cluster'\n",
    )
    .unwrap();
    std::fs::set_permissions(bin.join("sbatch"), std::fs::Permissions::from_mode(0o755)).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/slurm/sweep.sbatch");
    let out = root.path().join("map");
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let small = "--x fs=1:2:10 --y f0=2:3:8 --tile 3 --transient 6 --window 3 --backend cpu";
    let run = |env: &[(&str, String)]| {
        let mut c = std::process::Command::new("bash");
        c.arg(&script)
            .env("PATH", &path)
            .env("OUT", &out)
            .env("SLIDEMAP_ARGS", small)
            .env("SBATCH_LOG", &log)
            .env("XDG_RUNTIME_DIR", std::env::temp_dir())
            .env_remove("SLURM_JOB_ID");
        for (k, v) in env {
            c.env(k, v);
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{env:?}: {}", stderr(&o));
    };
    run(&[]);
    let calls = std::fs::read_to_string(&log).unwrap();
    let args: Vec<&str> = calls.lines().collect();
    assert!(args.contains(&"--dependency=afterok:4242"), "{calls}");
    let merge = args[args.iter().position(|a| *a == "--wrap").unwrap() + 1];
    assert!(merge.starts_with("slidemap merge"), "{merge}");

    let text = std::fs::read_to_string(&script).unwrap();
    let range = text
        .lines()
        .find_map(|l| l.strip_prefix("#SBATCH --array="))
        .unwrap();
    let (min, max) = range.split_once('-').unwrap();
    let (min, max): (usize, usize) = (min.parse().unwrap(), max.parse().unwrap());
    for id in min..=max {
        run(&[
            ("SLURM_JOB_ID", "1".into()),
            ("SLURM_ARRAY_TASK_ID", id.to_string()),
            ("SLURM_ARRAY_TASK_MIN", min.to_string()),
            ("SLURM_ARRAY_TASK_MAX", max.to_string()),
        ]);
    }
    assert!(!out.join("map.parquet").exists(), "a task wrote the map");
    let o = std::process::Command::new("sh")
        .args(["-c", merge])
        .env("PATH", &path)
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(dataset::read(&out.join("map.parquet")).unwrap().rows(), 80);
}

/// On wgpu too, tiles do not change the numbers: a map in 4 x 4 tiles
/// equals the one-tile map, cell for cell.
#[test]
fn tiles_do_not_change_the_gpu_map() {
    if common::gpu().is_none() {
        common::skipped("tiles on wgpu: no adapter");
        return;
    }
    let root = tempfile::tempdir().unwrap();
    let maps: Vec<_> = ["4", "64"]
        .iter()
        .map(|tile| {
            let out = root.path().join(tile);
            let o = slidemap()
                .args([
                    "sweep",
                    "--x",
                    "fs=0.5:3:12",
                    "--y",
                    "f0=2:5:10",
                    "--backend",
                    "gpu",
                ])
                .args([
                    "--transient",
                    "20",
                    "--window",
                    "10",
                    "--tile",
                    tile,
                    "--out",
                ])
                .arg(&out)
                .output()
                .unwrap();
            assert!(o.status.success(), "{}", stderr(&o));
            table_cells(&out.join("map.parquet"))
        })
        .collect();
    assert_eq!(maps[0], maps[1]);
}

/// examples/kubernetes: the pods' commands are slidemap command lines that
/// parse (each is run with a bad --transient, or a folder that is not
/// there, so that it stops at validation instead of computing a map: exit
/// 1 with that message, where an unknown flag would be a usage error, exit
/// 2), and the shard count the pods are given is the Job's completions.
#[test]
fn the_kubernetes_example_runs_commands_that_parse_with_its_shard_count() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/kubernetes");
    let job = std::fs::read_to_string(dir.join("indexed-job.yaml")).unwrap();
    let merge = std::fs::read_to_string(dir.join("merge-job.yaml")).unwrap();
    let field = |text: &str, key: &str| -> String {
        text.lines()
            .find_map(|l| l.trim().strip_prefix(key))
            .unwrap_or_else(|| panic!("no {key}"))
            .trim()
            .trim_matches('"')
            .to_string()
    };
    let completions = field(&job, "completions:");
    assert_eq!(field(&job, "parallelism:"), completions);
    assert_eq!(field(&job, "completionMode:"), "Indexed");
    let shards_at = job.find("name: SLIDEMAP_SHARDS").expect("SLIDEMAP_SHARDS");
    assert_eq!(field(&job[shards_at..], "value:"), completions);
    // The sweep's command: the list items after `command:`.
    let command: Vec<String> = job
        .lines()
        .skip_while(|l| l.trim() != "command:")
        .skip(1)
        .take_while(|l| l.trim().starts_with("- "))
        .map(|l| l.trim()[2..].to_string())
        .collect();
    assert_eq!(command[..2], ["slidemap", "sweep"]);
    let o = slidemap()
        .args(&command[1..])
        .arg("--transient=-1")
        .env("JOB_COMPLETION_INDEX", "0")
        .env("SLIDEMAP_SHARDS", &completions)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("--transient -1"), "{}", stderr(&o));
    let inline = field(&merge, "command:");
    let words: Vec<&str> = inline
        .trim_matches(|c| c == '[' || c == ']')
        .split(',')
        .map(str::trim)
        .collect();
    assert_eq!(words[..2], ["slidemap", "merge"]);
    let o = slidemap()
        .arg(words[1])
        .arg(std::env::temp_dir().join("slidemap-no-such-map"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("no manifest.json"), "{}", stderr(&o));
}

/// `cols` with column `name` multiplied by 10.
fn times_ten(cols: Vec<Forged>, name: &str) -> Vec<Forged> {
    use parquet::record::Field;
    cols.into_iter()
        .map(|(n, v)| {
            let v = match n == name {
                true => v
                    .into_iter()
                    .map(|f| match f {
                        Some(Field::Double(x)) => Some(Field::Double(10.0 * x)),
                        other => other,
                    })
                    .collect(),
                false => v,
            };
            (n, v)
        })
        .collect()
}

/// `cols` with their rows in the order `order` gives (row k is row
/// `order[k]` of before).
fn reordered(cols: Vec<Forged>, order: &[usize]) -> Vec<Forged> {
    cols.into_iter()
        .map(|(n, v)| (n, order.iter().map(|&r| v[r].clone()).collect()))
        .collect()
}

/// A map read back (`open_map`, which explore and Python's open_map use)
/// places every row by its own cell (ix, iy), whatever order another tool
/// rewrote the rows in, and refuses a file with a cell twice (so one
/// missing), a cell outside its grid, or a row whose parameters are not
/// its cell's, each saying which.
#[test]
fn a_map_read_back_places_its_rows_by_their_cells() {
    use parquet::record::Field;
    let root = tempfile::tempdir().unwrap();
    let good = root.path().join("good");
    let o = slidemap()
        .args([
            "sweep",
            "--x",
            "fs=0:3:8",
            "--y",
            "f0=2:5:8",
            "--backend",
            "cpu",
        ])
        .args(["--transient", "20", "--window", "10", "--out"])
        .arg(&good)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let (_, original) = slidemap::open_map(&good).unwrap();
    let duty: Vec<f64> = match &original.columns.iter().find(|c| c.0 == "duty").unwrap().1 {
        slidemap::Values::Real(v) => v.clone(),
        other => panic!("{other:?}"),
    };
    let mut by_duty: Vec<usize> = (0..64).collect();
    by_duty.sort_by(|&a, &b| duty[a].total_cmp(&duty[b]).then(b.cmp(&a)));
    let shuffled: Vec<usize> = (0..64).map(|k| (k * 37 + 11) % 64).collect();
    let reversed: Vec<usize> = (0..64).rev().collect();
    let file = |dir: &Path| dir.join("map.parquet");
    for (what, order) in [
        ("sorted by duty", by_duty),
        ("shuffled", shuffled),
        ("reversed", reversed),
    ] {
        let dir = root.path().join("reordered");
        let _ = std::fs::remove_dir_all(&dir);
        copy_dir(&good, &dir);
        forge(&file(&dir), |cols| reordered(cols, &order));
        let (_, read) = slidemap::open_map(&dir).unwrap();
        assert_eq!(read.columns, original.columns, "{what}: cells moved");
    }
    let twice: Vec<usize> = (0..64).map(|k| if k == 9 { 5 } else { k }).collect();
    let outside = |cols: Vec<Forged>| -> Vec<Forged> {
        cols.into_iter()
            .map(|(n, mut v)| {
                if n == "ix" {
                    v[3] = Some(Field::UInt(99));
                }
                (n, v)
            })
            .collect()
    };
    type Edit = Box<dyn Fn(Vec<Forged>) -> Vec<Forged>>;
    let bad: [(&str, Edit, &[&str]); 3] = [
        (
            "a cell twice",
            Box::new(move |c| reordered(c, &twice)),
            &["rows 5 and 9 are both cell (5, 0)", "missing"],
        ),
        (
            "a cell outside",
            Box::new(outside),
            &["row 3 is cell (99, 0), outside its 8 by 8 grid"],
        ),
        (
            "fs ten times larger",
            Box::new(|c| times_ten(c, "fs")),
            &["its fs is", "where cell", "has"],
        ),
    ];
    for (what, edit, needles) in bad {
        let dir = root.path().join("bad");
        let _ = std::fs::remove_dir_all(&dir);
        copy_dir(&good, &dir);
        forge(&file(&dir), edit);
        let message = slidemap::open_map(&dir).unwrap_err().to_string();
        for n in needles {
            assert!(message.contains(n), "{what}: '{n}' not in {message}");
        }
        // explore refuses it in one line, the same way.
        let o = slidemap()
            .arg("explore")
            .arg(&dir)
            .args(["--no-open", "--port", "0"])
            .output()
            .unwrap();
        assert!(!o.status.success(), "{what}");
        assert!(stderr(&o).contains(needles[0]), "{what}: {}", stderr(&o));
    }
}

/// A part's column as a forger edits it: its name, and its values (`None`
/// a null).
type Forged = (String, Vec<Option<parquet::record::Field>>);

/// Rewrites tile `t`'s part with `edit` applied to its columns, keeping its
/// metadata: a part as a forger would make it, with the parquet crate's own
/// row reader and column writers, every column nullable.
fn forge_part(out: &Path, t: usize, edit: impl Fn(Vec<Forged>) -> Vec<Forged>) {
    forge(&out.join(format!("parts/tile-{t:06}.parquet")), edit)
}

/// Rewrites the Parquet table at `path` with `edit` applied to its
/// columns, keeping its metadata (see [`forge_part`]).
fn forge(path: &Path, edit: impl Fn(Vec<Forged>) -> Vec<Forged>) {
    use parquet::basic::{LogicalType, Repetition, Type as Physical};
    use parquet::column::writer::ColumnWriter;
    use parquet::data_type::ByteArray;
    use parquet::file::reader::{FileReader, SerializedFileReader};
    use parquet::record::Field;
    use parquet::schema::types::Type;
    use std::sync::Arc;
    let reader = SerializedFileReader::new(std::fs::File::open(path).unwrap()).unwrap();
    let meta = reader.metadata().file_metadata();
    let kv = meta.key_value_metadata().cloned();
    let mut columns: Vec<Forged> = meta
        .schema_descr()
        .columns()
        .iter()
        .map(|c| (c.name().to_string(), Vec::new()))
        .collect();
    for row in reader.get_row_iter(None).unwrap() {
        for (c, (_, value)) in columns.iter_mut().zip(row.unwrap().get_column_iter()) {
            c.1.push(Some(value.clone()));
        }
    }
    let columns = edit(columns);
    let fields = columns
        .iter()
        .map(|(name, values)| {
            let (physical, logical) = match values.iter().flatten().next().unwrap() {
                Field::Double(_) => (Physical::DOUBLE, None),
                Field::UInt(_) => (Physical::INT32, Some(LogicalType::integer(32, false))),
                Field::Bool(_) => (Physical::BOOLEAN, None),
                Field::Str(_) => (Physical::BYTE_ARRAY, Some(LogicalType::String)),
                other => panic!("a part holds {other:?}"),
            };
            let t = Type::primitive_type_builder(name, physical)
                .with_logical_type(logical)
                .with_repetition(Repetition::OPTIONAL)
                .build();
            Arc::new(t.unwrap())
        })
        .collect();
    let root = Type::group_type_builder("forged")
        .with_fields(fields)
        .build()
        .unwrap();
    let props = parquet::file::properties::WriterProperties::builder()
        .set_key_value_metadata(kv)
        .build();
    let file = std::fs::File::create(path).unwrap();
    let mut w =
        parquet::file::writer::SerializedFileWriter::new(file, Arc::new(root), Arc::new(props))
            .unwrap();
    let mut group = w.next_row_group().unwrap();
    for (_, values) in &columns {
        let mut column = group.next_column().unwrap().unwrap();
        let def: Vec<i16> = values.iter().map(|v| v.is_some() as i16).collect();
        let present = values.iter().flatten();
        let written = match column.untyped() {
            ColumnWriter::DoubleColumnWriter(c) => {
                let v: Vec<f64> = present
                    .map(|f| match f {
                        Field::Double(x) => *x,
                        other => panic!("{other:?}"),
                    })
                    .collect();
                c.write_batch(&v, Some(&def), None)
            }
            ColumnWriter::Int32ColumnWriter(c) => {
                let v: Vec<i32> = present
                    .map(|f| match f {
                        Field::UInt(x) => *x as i32,
                        other => panic!("{other:?}"),
                    })
                    .collect();
                c.write_batch(&v, Some(&def), None)
            }
            ColumnWriter::BoolColumnWriter(c) => {
                let v: Vec<bool> = present.map(|f| matches!(f, Field::Bool(true))).collect();
                c.write_batch(&v, Some(&def), None)
            }
            ColumnWriter::ByteArrayColumnWriter(c) => {
                let v: Vec<ByteArray> = present
                    .map(|f| match f {
                        Field::Str(s) => ByteArray::from(s.as_str()),
                        other => panic!("{other:?}"),
                    })
                    .collect();
                c.write_batch(&v, Some(&def), None)
            }
            _ => unreachable!(),
        };
        written.unwrap();
        column.close().unwrap();
    }
    group.close().unwrap();
    w.close().unwrap();
}

/// Merge reads the manifest and every part as data from disk that may be
/// forged or damaged: sizes through the same checks as a command line's
/// (a hash recomputed after the edit proves nothing), a size cap, regular
/// files only (a FIFO does not hang it, /dev/zero is not read), every
/// part's schema exactly, no nulls; each refusal says what is wrong, and
/// nothing is written before every check has passed.
#[test]
fn merge_trusts_nothing_it_reads() {
    let root = tempfile::tempdir().unwrap();
    let good = root.path().join("good");
    assert!(sweep(&good, &[]).status.success());
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(good.join("manifest.json")).unwrap()).unwrap();
    // A manifest edited and its hash recomputed, as a forger would.
    let forged = |edit: &dyn Fn(&mut serde_json::Value)| -> Vec<u8> {
        let mut m = manifest.clone();
        edit(&mut m);
        if let Ok(config) =
            serde_json::from_value::<slidemap::io::tiles::MapConfig>(m["config"].clone())
        {
            m["hash"] = config.hash().into();
        }
        serde_json::to_vec(&m).unwrap()
    };
    type Damage = Box<dyn Fn(&Path)>;
    let manifest_is = |bytes: Vec<u8>| -> Damage {
        Box::new(move |d: &Path| std::fs::write(d.join("manifest.json"), &bytes).unwrap())
    };
    let replace = |name: &'static str, with: fn(&Path)| -> Damage {
        Box::new(move |d: &Path| {
            let p = d.join(name);
            if p.is_dir() {
                std::fs::remove_dir_all(&p).unwrap();
            } else {
                std::fs::remove_file(&p).unwrap();
            }
            with(&p);
        })
    };
    let huge = usize::MAX;
    let cases: Vec<(&str, Damage, &[&str])> = vec![
        (
            "a grid count of 2^64-1",
            manifest_is(forged(&|m| m["config"]["grid"]["x"]["count"] = huge.into())),
            &["not a slidemap manifest", "18446744073709551615"],
        ),
        (
            "a tile count that contradicts the grid",
            manifest_is(forged(&|m| m["tiles"] = 0.into())),
            &["counts 0 tiles", "makes 16"],
        ),
        (
            "tiles of 0 cells",
            manifest_is(forged(&|m| m["config"]["tile"] = serde_json::json!([0, 0]))),
            &["a tile side of 0"],
        ),
        (
            "no steps",
            manifest_is(forged(&|m| m["config"]["steps_per_period"] = 0.into())),
            &["fewer than 4"],
        ),
        (
            "a field no manifest has",
            manifest_is(forged(&|m| m["colour"] = "red".into())),
            &["unknown field `colour`"],
        ),
        (
            "a hash left as it was",
            manifest_is({
                let mut m = manifest.clone();
                m["config"]["event_cap"] = 9.into();
                serde_json::to_vec(&m).unwrap()
            }),
            &["its hash"],
        ),
        (
            "a manifest larger than one can be",
            manifest_is(vec![b' '; 2 << 20]),
            &["bytes, more than"],
        ),
        (
            "a FIFO as manifest.json",
            replace("manifest.json", |p| {
                assert!(std::process::Command::new("mkfifo")
                    .arg(p)
                    .status()
                    .unwrap()
                    .success())
            }),
            &["manifest.json is a FIFO"],
        ),
        (
            "manifest.json a link to /dev/zero",
            replace("manifest.json", |p| {
                std::os::unix::fs::symlink("/dev/zero", p).unwrap()
            }),
            &["manifest.json is a symbolic link to /dev/zero"],
        ),
        (
            "manifest.json a link loop",
            replace("manifest.json", |p| {
                std::os::unix::fs::symlink(p, p).unwrap()
            }),
            &["manifest.json is a symbolic link loop"],
        ),
        (
            "parts a file",
            replace("parts", |p| std::fs::write(p, b"x").unwrap()),
            &["parts is a regular file, not a folder"],
        ),
        (
            "tile 3 a folder",
            replace("parts/tile-000003.parquet", |p| {
                std::fs::create_dir(p).unwrap()
            }),
            &["tile 3", "is a folder"],
        ),
        (
            "tile 3 a link to /dev/zero",
            replace("parts/tile-000003.parquet", |p| {
                std::os::unix::fs::symlink("/dev/zero", p).unwrap()
            }),
            &["tile 3", "symbolic link to /dev/zero"],
        ),
        (
            "a null duty",
            Box::new(|d: &Path| {
                forge_part(d, 2, |cols| {
                    cols.into_iter()
                        .map(|(n, mut v)| {
                            if n == "duty" {
                                v[0] = None;
                            }
                            (n, v)
                        })
                        .collect()
                })
            }),
            &["tile-000002.parquet", "column duty has nulls"],
        ),
        (
            "duty as text",
            Box::new(|d: &Path| {
                forge_part(d, 3, |cols| {
                    cols.into_iter()
                        .map(|(n, v)| {
                            if n != "duty" {
                                return (n, v);
                            }
                            let text = |f: Option<parquet::record::Field>| {
                                f.map(|f| parquet::record::Field::Str(f.to_string()))
                            };
                            (n, v.into_iter().map(text).collect())
                        })
                        .collect()
                })
            }),
            &["tile-000003.parquet", "column duty is Utf8, not Float64"],
        ),
        (
            "fs ten times larger",
            Box::new(|d: &Path| forge_part(d, 2, |cols| times_ten(cols, "fs"))),
            &["tile-000002.parquet", "its fs is", "where cell"],
        ),
        (
            "alpha dropped",
            Box::new(|d: &Path| {
                forge_part(d, 1, |cols| {
                    cols.into_iter().filter(|c| c.0 != "alpha").collect()
                })
            }),
            &["tile-000001.parquet", "no column alpha"],
        ),
        (
            "x1_0 dropped",
            Box::new(|d: &Path| {
                forge_part(d, 1, |cols| {
                    cols.into_iter().filter(|c| c.0 != "x1_0").collect()
                })
            }),
            &["no column x1_0"],
        ),
        (
            "a column no part has",
            Box::new(|d: &Path| {
                forge_part(d, 4, |mut cols| {
                    let extra = cols[3].1.clone();
                    cols.push(("colour".into(), extra));
                    cols
                })
            }),
            &["column colour that no part has"],
        ),
    ];
    for (what, damage, needles) in cases {
        let dir = root.path().join("case");
        let _ = std::fs::remove_dir_all(&dir);
        copy_dir(&good, &dir);
        damage(&dir);
        let before = common::hash_tree(&dir);
        let started = std::time::Instant::now();
        let o = slidemap()
            .args(["merge"])
            .arg(&dir)
            .timeout(Duration::from_secs(30))
            .output()
            .unwrap();
        let text = stderr(&o);
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "{what}: took long"
        );
        assert!(
            matches!(o.status.code(), Some(1) | Some(4)),
            "{what}: {text}"
        );
        assert_eq!(text.trim().lines().count(), 1, "{what}: {text}");
        for n in needles {
            assert!(text.contains(n), "{what}: {n:?} not in {text}");
        }
        assert_eq!(common::hash_tree(&dir), before, "{what}: merge wrote");
        eprintln!("merge of a folder with {what}: {}", text.trim());
    }
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &to.join(e.file_name()));
        } else {
            std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    }
}

/// A part the merging user may not read is named as such ("permission
/// denied"), not as missing. Root reads everything, so as root the merge
/// runs as nobody (setpriv); where neither works, the test says it skipped.
#[test]
fn an_unreadable_part_is_named_as_one() {
    use std::os::unix::fs::PermissionsExt;
    let root = tempfile::tempdir().unwrap();
    let open =
        |p: &Path| std::fs::set_permissions(p, std::fs::Permissions::from_mode(0o777)).unwrap();
    open(root.path());
    let out = root.path().join("map");
    assert!(sweep(&out, &[]).status.success());
    let mut stack = vec![out.clone()];
    while let Some(d) = stack.pop() {
        open(&d);
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o666)).unwrap();
            }
        }
    }
    let part = out.join("parts/tile-000003.parquet");
    std::fs::set_permissions(&part, std::fs::Permissions::from_mode(0o000)).unwrap();
    let bin = env!("CARGO_BIN_EXE_slidemap");
    let is_root = std::fs::read_to_string("/proc/self/status").is_ok_and(|s| {
        s.lines()
            .any(|l| l.starts_with("Uid:") && l.split_whitespace().nth(1) == Some("0"))
    });
    let mut c = if is_root {
        let mut c = std::process::Command::new("setpriv");
        c.args(["--reuid=65534", "--regid=65534", "--clear-groups"])
            .arg(bin);
        c
    } else {
        std::process::Command::new(bin)
    };
    c.arg("merge").arg(&out).env("XDG_RUNTIME_DIR", root.path());
    let o = c.output().unwrap();
    let text = String::from_utf8_lossy(&o.stderr);
    if is_root && text.contains("setpriv") {
        eprintln!("SKIPPED: a part nobody may read: setpriv cannot drop to nobody here ({text})");
        return;
    }
    assert_eq!(o.status.code(), Some(4), "{text}");
    common::one_error(&text, &["tile 3", "permission denied"]);
    assert!(!out.join("map.parquet").exists() || std::fs::read(out.join("map.parquet")).is_ok());
}

/// A shard of a map whose results far exceed this machine's memory (1e10
/// cells, over a terabyte) runs, the paper's system's and a model file's:
/// it checks and holds only its own tiles, and its part holds exactly its
/// tile's cells. A shard too large itself is refused with its own need and
/// the whole map's; the whole map unsharded still is, with its need.
#[test]
fn a_shard_of_a_map_larger_than_memory_holds_only_its_own_tiles() {
    a_huge_maps_shard(&["--x", "fs=0:3:100000", "--y", "f0=2:5:100000"]);
    a_huge_maps_shard(&[
        "--model",
        "coulomb_oscillator",
        "--x",
        "omega=0.2:2:100000",
        "--y",
        "F=0:1:100000",
    ]);
}

fn a_huge_maps_shard(huge: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("map");
    let run = |extra: &[&str], out: &Path| {
        slidemap()
            .arg("sweep")
            .args(huge)
            .args(["--transient", "1", "--window", "1", "--backend", "cpu"])
            .args(extra)
            .arg("--out")
            .arg(out)
            .output()
            .unwrap()
    };
    // Tile 7 of 1000 x 1000 tiles of 100 x 100: x cells 700 to 799 of row 0.
    let shard = run(&["--tile", "100x100", "--shard", "7/1000000"], &out);
    assert!(shard.status.success(), "{}", stderr(&shard));
    let parts: Vec<_> = std::fs::read_dir(out.join("parts"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert_eq!(parts, ["tile-000007.parquet"]);
    let table = dataset::read(&out.join("parts").join(&parts[0])).unwrap();
    let mut cells = Vec::new();
    let index = [("ix", Kind::Count), ("iy", Kind::Count)];
    table
        .for_each_row(&index, |r| {
            if let [Cell::Count(x), Cell::Count(y)] = r {
                cells.push((*x, *y));
            }
            Ok(())
        })
        .unwrap();
    let tile: Vec<(u32, u32)> = (0..100)
        .flat_map(|y| (700..800).map(move |x| (x, y)))
        .collect();
    assert_eq!(cells, tile);
    // A shard of half of it needs more than any machine has.
    let half = run(
        &["--tile", "1000x1000", "--shard", "0/2"],
        &dir.path().join("half"),
    );
    assert!(!half.status.success());
    common::one_error(
        &stderr(&half),
        &[
            "shard 0/2",
            "5000000000 instances",
            "the whole map's 10000000000",
            "GiB",
        ],
    );
    assert!(!dir.path().join("half").exists());
    let whole = run(&[], &dir.path().join("whole"));
    assert!(!whole.status.success());
    common::one_error(&stderr(&whole), &["10000000000 instances", "GiB"]);
}

/// A merge holds one row of tiles and the cells its figures are drawn
/// from, not the map: under an address-space limit below what the whole
/// map's results take in memory, the merge of a 12288 x 256 map's shards
/// writes the table of the map run whole, byte for byte, and its figures
/// (drawn from 1024 of the 12288 columns) are there.
#[test]
fn a_merge_holds_a_row_of_tiles_not_the_map() {
    let dir = tempfile::tempdir().unwrap();
    let map = [
        "--x",
        "fs=0:3:12288",
        "--y",
        "f0=2:5:256",
        "--transient",
        "1",
        "--window",
        "1",
        "--steps-per-period",
        "16",
        "--tile",
        "512x32",
        "--backend",
        "cpu",
    ];
    let map: Vec<&str> = ["sweep"].iter().chain(&map).copied().collect();
    let run = |extra: &[&str], out: &Path| run_ok(&map, extra, out);
    let (whole, sharded) = (dir.path().join("whole"), dir.path().join("sharded"));
    run(&[], &whole);
    for k in ["0/2", "1/2"] {
        run(&["--shard", k], &sharded);
    }
    let cells = 12288 * 256;
    let results = cells * std::mem::size_of::<Observables>();
    let limit_kib = results / 1024;
    // glibc's one arena per thread would reserve address space the merge
    // never uses.
    let merged = common::Command::new("sh")
        .arg("-c")
        .arg(format!("ulimit -v {limit_kib} && exec \"$0\" merge \"$1\""))
        .arg(env!("CARGO_BIN_EXE_slidemap"))
        .arg(&sharded)
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .env("MALLOC_ARENA_MAX", "1")
        .output()
        .unwrap();
    assert!(
        merged.status.success(),
        "the merge under {} MiB of address space (the whole map's results take {} MiB): {}",
        limit_kib / 1024,
        results >> 20,
        stderr(&merged)
    );
    let table = |d: &Path| std::fs::read(d.join("map.parquet")).unwrap();
    assert!(table(&sharded) == table(&whole), "the merged table differs");
    for figure in ["regime.png", "duty.png", "period.png"] {
        assert!(sharded.join(figure).is_file(), "{figure} not drawn");
    }
}

/// A map with more rows than `merge --file-rows` is written as a Parquet
/// dataset, a folder map.parquet/ of part files, whose rows are the
/// one-file table's in order; the eager reader sends the user to a lazy
/// one; a merge with room for the rows puts one file back in its place,
/// and `--overwrite` removes the dataset with the rest of the map.
#[test]
fn a_map_longer_than_a_file_is_written_as_a_parquet_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let model: Vec<String> = [
        "sweep",
        "--model",
        "coulomb_oscillator",
        "--x",
        "omega=0.2:2:22",
        "--y",
        "F=0:1:20",
        "--backend",
        "cpu",
        "--tile",
        "6",
    ]
    .map(String::from)
    .to_vec();
    for (m, map) in [sweep_args(&[]), model].iter().enumerate() {
        let run = |out: &Path, extra: &[&str]| run_ok(map, extra, out);
        let merge = |out: &Path, extra: &[&str]| {
            let o = slidemap()
                .arg("merge")
                .arg(out)
                .args(extra)
                .output()
                .unwrap();
            assert!(o.status.success(), "{}", stderr(&o));
            String::from_utf8_lossy(&o.stdout).into_owned()
        };
        let (parted, whole) = (
            dir.path().join(format!("p{m}")),
            dir.path().join(format!("w{m}")),
        );
        for k in ["0/2", "1/2"] {
            for out in [&parted, &whole] {
                run(out, &["--shard", k]);
            }
        }
        let said = merge(&parted, &["--file-rows", "100"]);
        assert!(
            said.contains("a folder of 5 part files of at most 100 rows each"),
            "{said}"
        );
        merge(&whole, &[]);
        let table = parted.join("map.parquet");
        assert!(table.is_dir());
        let mut names: Vec<String> = std::fs::read_dir(&table)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        names.sort();
        let expected: Vec<String> = (0..5).map(|k| format!("part-{k:05}.parquet")).collect();
        assert_eq!(names, expected);
        let rows = |path: &Path| {
            let t = dataset::read(path).unwrap();
            let mut rows = Vec::new();
            t.for_each_row(&t.kinds(), |r| {
                rows.push(format!("{r:?}"));
                Ok(())
            })
            .unwrap();
            (t.metadata.clone(), rows)
        };
        let (meta, all) = rows(&whole.join("map.parquet"));
        let mut joined = Vec::new();
        for name in &names {
            let (m, part) = rows(&table.join(name));
            assert_eq!(m, meta, "{name}'s metadata");
            assert!(part.len() <= 100);
            joined.extend(part);
        }
        assert_eq!(joined, all);
        let eager = if m == 0 {
            slidemap::study::sweep::open(&parted)
                .map(|_| ())
                .unwrap_err()
        } else {
            slidemap::study::model_map::open(&parted)
                .map(|_| ())
                .unwrap_err()
        };
        let eager = eager.to_string();
        assert!(
            eager.contains("it is a Parquet dataset") && eager.contains("chunks="),
            "{eager}"
        );
        merge(&parted, &[]);
        let bytes = |d: &Path| std::fs::read(d.join("map.parquet")).unwrap();
        assert!(
            bytes(&parted) == bytes(&whole),
            "the one-file table differs"
        );
        merge(&parted, &["--file-rows", "300"]);
        // Another map in its place: the dataset goes with the rest.
        run(&parted, &["--overwrite", "--steps-per-period", "48"]);
        assert!(parted.join("map.parquet").is_file());
    }
}

/// A model map of more than 2^20 cells runs: its planning once checked
/// the count of cells against the steps a period may have, and refused
/// every such map with "steps per period = 1100000".
#[test]
fn a_model_map_of_more_than_a_million_cells_runs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("map");
    let args = [
        "sweep",
        "--model",
        "coulomb_oscillator",
        "--x",
        "omega=0.2:2:1100",
        "--y",
        "F=0:1:1000",
        "--transient",
        "0",
        "--window",
        "1",
        "--steps-per-period",
        "8",
        "--backend",
        "cpu",
        "--json",
    ];
    let o = slidemap()
        .args(args)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(json(&o)["instances"], 1_100_000);
    let (_, rows) = dataset::footer(&out.join("map.parquet")).unwrap();
    assert_eq!(rows, 1_100_000);
}

/// Where map.parquet is something merge did not write, a merge that
/// would put a table in its place leaves it as it is: a folder with a
/// file that is not a part, one whose part is not a slidemap table's, or a
/// symbolic link to a folder; the merge says so in one line.
#[test]
fn a_merge_replaces_no_map_parquet_it_did_not_write() {
    let dir = tempfile::tempdir().unwrap();
    let mine = dir.path().join("mine");
    std::fs::create_dir(&mine).unwrap();
    std::fs::write(mine.join("part-00000.parquet"), b"my own bytes").unwrap();
    type Plant = fn(&Path, &Path);
    let cases: [(&str, Plant, &str); 3] = [
        (
            "notes",
            |table, _| {
                std::fs::create_dir(table).unwrap();
                std::fs::write(table.join("notes.txt"), b"keep me").unwrap();
            },
            "it holds notes.txt",
        ),
        (
            "foreign part",
            |table, _| {
                std::fs::create_dir(table).unwrap();
                std::fs::write(table.join("part-00000.parquet"), b"not parquet").unwrap();
            },
            "part-00000.parquet",
        ),
        (
            "link",
            |table, mine| std::os::unix::fs::symlink(mine, table).unwrap(),
            "map.parquet",
        ),
    ];
    for (k, (what, plant, needle)) in cases.into_iter().enumerate() {
        let out = dir.path().join(format!("map{k}"));
        for s in ["0/2", "1/2"] {
            let o = sweep(&out, &["--shard", s]);
            assert!(o.status.success(), "{}", stderr(&o));
        }
        let table = out.join("map.parquet");
        plant(&table, &mine);
        let before = (common::hash_tree(&table), common::hash_tree(&mine));
        let o = slidemap()
            .arg("merge")
            .arg(&out)
            .args(["--file-rows", "100"])
            .output()
            .unwrap();
        assert!(!o.status.success(), "{what}: the merge went ahead");
        common::one_error(&stderr(&o), &[needle]);
        let after = (common::hash_tree(&table), common::hash_tree(&mine));
        assert_eq!(before, after, "{what}: changed");
        assert!(std::fs::symlink_metadata(&table).is_ok(), "{what}: removed");
    }
}
