//! Output folders that know their owner, as a property: every command is
//! run against every kind of thing that can be at its `--out` (nothing, an
//! empty folder, the user's files, decoys that look like slidemap's, a
//! file, links, a FIFO, a socket, other commands' outputs, its own earlier
//! output, with and without the user's files in it), with generated
//! contents and decoys beside it. Nothing the command did not write may
//! change, byte for byte (the tree is hashed before and after); its own
//! earlier output is replaced only as the rule says.

use crate::common;

use common::{hash_tree, slidemap};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Output;
use std::sync::OnceLock;
use std::time::Duration;

/// A horizon of a few periods: every command runs in well under a second.
const SHORT: [&str; 4] = ["--transient", "3", "--window", "1.3"];

/// Every command that writes a folder, with a small run of it.
fn commands() -> Vec<(&'static str, Vec<&'static str>)> {
    let grid = ["--x", "fs=1:2:2", "--y", "f0=2:3:2"];
    let model_grid = ["--x", "F=0:1:2", "--y", "omega=0.5:1:2"];
    let with = |first: &[&'static str], more: &[&'static str]| -> Vec<&'static str> {
        let mut v = first.to_vec();
        v.extend(more);
        v.extend(SHORT);
        v
    };
    vec![
        ("sweep", with(&["sweep", "--backend", "cpu"], &grid)),
        ("trace", with(&["trace", "--dt-out", "0.1"], &[])),
        (
            "bifurcation",
            with(
                &["bifurcation", "--param", "fs=1:2:3", "--backend", "cpu"],
                &[],
            ),
        ),
        (
            "boundary",
            with(
                &[
                    "boundary",
                    "--param",
                    "fs=1:2",
                    "--points",
                    "4",
                    "--backend",
                    "cpu",
                ],
                &[],
            ),
        ),
        (
            "validate",
            with(&["validate", "--no-paper-points", "--cpu-only"], &grid),
        ),
        ("bench", with(&["bench", "--cpu-only", "--no-simt"], &grid)),
        (
            "reproduce",
            vec!["reproduce", "--quick", "--backend", "cpu"],
        ),
        ("merge", vec!["merge"]),
        // A model file's folders (each command's own kind of folder).
        (
            "model-sweep",
            with(&["sweep", "--model", "coulomb_oscillator"], &model_grid),
        ),
        (
            "model-trace",
            with(
                &["trace", "--model", "coulomb_oscillator", "--dt-out", "0.1"],
                &[],
            ),
        ),
        (
            "model-validate",
            with(&["validate", "--model", "coulomb_oscillator"], &model_grid),
        ),
        (
            "model-bench",
            with(
                &["bench", "--model", "coulomb_oscillator", "--cpu-only"],
                &model_grid,
            ),
        ),
        (
            "model-bifurcation",
            with(
                &[
                    "bifurcation",
                    "--model",
                    "coulomb_oscillator",
                    "--param",
                    "F=0:1:3",
                ],
                &[],
            ),
        ),
        (
            "model-boundary",
            with(
                &[
                    "boundary",
                    "--model",
                    "coulomb_oscillator",
                    "--param",
                    "F=0.8:1.2:3",
                ],
                &[],
            ),
        ),
    ]
}

/// Runs `name` with `--out` (merge: its folder) at `out`.
fn run(name: &str, args: &[&str], out: &Path, extra: &[&str]) -> Output {
    let mut c = slidemap();
    c.args(args).args(extra);
    if name == "merge" {
        c.arg(out);
    } else {
        c.arg("--out").arg(out);
    }
    c.timeout(Duration::from_secs(120)).output().unwrap()
}

/// Each command's real output, made once: copied in as "its own earlier
/// output" and as "another command's".
fn fixtures() -> &'static BTreeMap<&'static str, PathBuf> {
    static F: OnceLock<(tempfile::TempDir, BTreeMap<&'static str, PathBuf>)> = OnceLock::new();
    &F.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let mut map = BTreeMap::new();
        for (name, args) in commands() {
            if name == "merge" {
                continue;
            }
            let out = dir.path().join(name);
            let o = run(name, &args, &out, &[]);
            assert!(
                o.status.success(),
                "{name}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            map.insert(name, out);
        }
        // A merge writes a sweep's folder.
        map.insert("merge", map["sweep"].clone());
        (dir, map)
    })
    .1
}

/// A small deterministic generator (xorshift), so that every case can be
/// replayed from its seed.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
    fn bytes(&mut self) -> Vec<u8> {
        let n = self.below(64);
        (0..n).map(|_| self.next() as u8).collect()
    }
    fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

/// Names a user's folder may hold, decoys of slidemap's own among them.
const USER_NAMES: [&str; 12] = [
    "notes.txt",
    "thesis.tex",
    "données.csv",
    "run.json",
    "manifest.json",
    "parts/tile-000000.parquet",
    ".map.csv.partial-1.partial",
    "regime.png",
    "figures/fig 1.png",
    "map.parquet",
    "trace.csv",
    ".slidemap-staging",
];

/// Texts of decoy records: none of them is slidemap's.
const DECOY_RECORDS: [&str; 6] = [
    "{}",
    r#"{"name": "my web app", "start_url": "/", "display": "standalone"}"#,
    r#"{"format": "slidemap-run/1", "command": "paint", "version": "1", "files": []}"#,
    r#"{"format": "slidemap-run/1", "command": "trace", "version": "1", "files": ["../../etc/passwd"]}"#,
    r#"{"command": "trace", "version": "0.1.0", "config": {}, "summary": {}}"#,
    "not json at all",
];

/// What can be at `--out` before a run.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Nothing,
    EmptyFolder,
    UserFolder,
    DecoyRecord,
    DecoyManifest,
    PartsOnly,
    File,
    LinkToFile,
    LinkToOwnOutput,
    DanglingLink,
    LinkLoop,
    Fifo,
    Socket,
    OtherCommandsOutput,
    OwnOutput,
    OwnOutputWithUserFiles,
}

const KINDS: [Kind; 16] = [
    Kind::Nothing,
    Kind::EmptyFolder,
    Kind::UserFolder,
    Kind::DecoyRecord,
    Kind::DecoyManifest,
    Kind::PartsOnly,
    Kind::File,
    Kind::LinkToFile,
    Kind::LinkToOwnOutput,
    Kind::DanglingLink,
    Kind::LinkLoop,
    Kind::Fifo,
    Kind::Socket,
    Kind::OtherCommandsOutput,
    Kind::OwnOutput,
    Kind::OwnOutputWithUserFiles,
];

fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_tree(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).unwrap();
        }
    }
}

fn write(path: &Path, bytes: &[u8]) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, bytes).unwrap();
}

/// Puts some of the user's files into `dir`; gives back their paths.
fn user_files(dir: &Path, rng: &mut Rng, decoys: bool) -> Vec<PathBuf> {
    let mut made = Vec::new();
    for _ in 0..1 + rng.below(4) {
        let name = *rng.pick(&USER_NAMES);
        let decoy = ["run.json", "manifest.json", ".slidemap-staging"].contains(&name);
        if decoy && !decoys {
            continue;
        }
        let path = dir.join(name);
        let bytes = if decoy {
            rng.pick(&DECOY_RECORDS).as_bytes().to_vec()
        } else {
            rng.bytes()
        };
        write(&path, &bytes);
        made.push(path);
    }
    made
}

/// Builds `kind` at `out` for command `name`; what must keep listening
/// while the command runs (a socket) is given back.
fn build(
    kind: Kind,
    out: &Path,
    name: &str,
    rng: &mut Rng,
) -> (Option<std::os::unix::net::UnixListener>, Vec<PathBuf>) {
    let own = &fixtures()[name];
    let mut extras = Vec::new();
    match kind {
        Kind::Nothing => {}
        Kind::EmptyFolder => std::fs::create_dir(out).unwrap(),
        Kind::UserFolder => {
            user_files(out, rng, false);
            if !out.exists() {
                write(&out.join("notes.txt"), b"x");
            }
        }
        Kind::DecoyRecord => {
            write(&out.join("run.json"), rng.pick(&DECOY_RECORDS).as_bytes());
            user_files(out, rng, false);
        }
        Kind::DecoyManifest => {
            write(
                &out.join("manifest.json"),
                rng.pick(&DECOY_RECORDS).as_bytes(),
            );
        }
        Kind::PartsOnly => {
            write(&out.join("parts/tile-000000.parquet"), &rng.bytes());
            write(
                &out.join(format!(".x.partial-{}.partial", rng.below(99))),
                b"y",
            );
        }
        Kind::File => write(out, &rng.bytes()),
        Kind::LinkToFile => {
            let target = out.with_extension("target");
            write(&target, &rng.bytes());
            std::os::unix::fs::symlink(&target, out).unwrap();
        }
        Kind::LinkToOwnOutput => {
            let target = out.with_extension("real");
            copy_tree(own, &target);
            std::os::unix::fs::symlink(&target, out).unwrap();
        }
        Kind::DanglingLink => std::os::unix::fs::symlink("/nonexistent/slidemap", out).unwrap(),
        Kind::LinkLoop => std::os::unix::fs::symlink(out, out).unwrap(),
        Kind::Fifo => {
            let made = std::process::Command::new("mkfifo")
                .arg(out)
                .status()
                .unwrap();
            assert!(made.success());
        }
        Kind::Socket => {
            return (
                Some(std::os::unix::net::UnixListener::bind(out).unwrap()),
                extras,
            );
        }
        Kind::OtherCommandsOutput => {
            // A merge finishes a model file's tiled map too (its own test
            // in models.rs), so that is not another command's output to it.
            let others: Vec<&&str> = fixtures()
                .keys()
                .filter(|k| kind_of(k) != kind_of(name))
                .filter(|k| !(name == "merge" && **k == "model-sweep"))
                .collect();
            copy_tree(&fixtures()[*rng.pick(&others)], out);
        }
        Kind::OwnOutput => copy_tree(own, out),
        Kind::OwnOutputWithUserFiles => {
            copy_tree(own, out);
            for _ in 0..1 + rng.below(2) {
                let p = out.join(*rng.pick(&["notes.txt", "analysis/fit.py", "mine.png"]));
                write(&p, &rng.bytes());
                extras.push(p);
            }
        }
    }
    (None, extras)
}

/// The kind of folder a command writes (merge finishes a sweep's).
fn kind_of(name: &str) -> &str {
    if name == "merge" {
        "sweep"
    } else {
        name
    }
}

/// Decoys beside `--out`: names like slidemap's leftovers and lock that
/// carry no marker of slidemap's, which must stay as they are.
fn decoys_beside(root: &Path, rng: &mut Rng) {
    let names = [
        ".out.staging-7",
        ".out.old-1",
        ".out.lock",
        ".out.slidemap-staging-1",
        ".out.slidemap-old-2",
        "out.bak",
    ];
    for _ in 0..rng.below(3) {
        let name = *rng.pick(&names);
        if root.join(name).exists() {
            continue;
        }
        if rng.below(2) == 0 {
            write(&root.join(name).join("keep.txt"), &rng.bytes());
        } else {
            write(&root.join(name), &rng.bytes());
        }
    }
}

/// Whether `name` may write where `kind` is.
fn written(name: &str, kind: Kind) -> bool {
    match kind {
        Kind::Nothing | Kind::EmptyFolder => name != "merge",
        Kind::OwnOutput => true,
        // A tiled sweep (the paper's or a model file's) writes into its
        // folder, and leaves the rest.
        Kind::OwnOutputWithUserFiles => ["sweep", "model-sweep"].contains(&kind_of(name)),
        _ => false,
    }
}

/// One case: `name` against `kind` at root/out, contents from `seed`.
fn case(name: &str, args: &[&str], kind: Kind, seed: u64) {
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("out");
    let mut rng = Rng(seed | 1);
    let (_socket, extras) = build(kind, &out, name, &mut rng);
    decoys_beside(root.path(), &mut rng);
    let before = hash_tree(root.path());
    let o = run(name, args, &out, &[]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    let after = hash_tree(root.path());
    let what = format!("{name} on {kind:?} (seed {seed}): {stderr}");
    assert_ne!(o.status.code(), Some(101), "panic: {what}");
    if !written(name, kind) {
        assert!(!o.status.success(), "not refused: {what}");
        common::one_error(&stderr, &[]);
        assert_eq!(after, before, "changed what it did not write: {what}");
        return;
    }
    assert!(o.status.success(), "refused: {what}");
    // Outside --out, nothing changed: no lock, staging folder or old
    // result is left, and every decoy is as it was.
    let outside = |t: &BTreeMap<PathBuf, String>| -> BTreeMap<PathBuf, String> {
        t.iter()
            .filter(|(p, _)| !p.starts_with("out"))
            .map(|(p, v)| (p.clone(), v.clone()))
            .collect()
    };
    assert_eq!(outside(&after), outside(&before), "{what}");
    // The user's files inside a sweep's folder are as they were.
    for p in extras {
        let rel = p.strip_prefix(root.path()).unwrap();
        assert_eq!(after.get(rel), before.get(rel), "{what}: {}", rel.display());
    }
    let record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(record["command"], name, "{what}");
    assert_eq!(record["format"], "slidemap-run/1");
    for f in record["files"].as_array().unwrap() {
        assert!(
            out.join(f.as_str().unwrap()).is_file(),
            "{what}: {f} listed, not there"
        );
    }
}

#[test]
fn no_command_changes_what_it_did_not_write() {
    let seeds: u64 = std::env::var("SLIDEMAP_PROPERTY_SEEDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(4);
    let mut cases = 0;
    for (name, args) in commands() {
        for kind in KINDS {
            // Replacing its own output is the slow case (a whole run):
            // one seed; refusals, which are quick, get every seed.
            let n = if written(name, kind) { 1 } else { seeds };
            for s in 0..n {
                let seed = 0x9e37_79b9_7f4a_7c15u64.wrapping_mul(cases as u64 + 1) ^ s;
                case(name, &args, kind, seed);
                cases += 1;
            }
        }
    }
    eprintln!("output ownership: {cases} cases, every command against every kind");
    assert!(cases >= 8 * 16);
}

/// The rule for `--overwrite`: it reaches a sweep of another
/// configuration only, removes only the files that sweep's manifest says
/// it wrote, and leaves the user's own (a PNG among them).
#[test]
fn overwrite_removes_only_what_the_sweep_wrote() {
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("out");
    let (_, sweep) = commands().into_iter().next().unwrap();
    assert!(run("sweep", &sweep, &out, &[]).status.success());
    write(&out.join("my-figure.png"), b"mine");
    write(&out.join("parts/my-notes.txt"), b"mine too");
    let o = run(
        "sweep",
        &sweep,
        &out,
        &["--steps-per-period", "32", "--overwrite"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read(out.join("my-figure.png")).unwrap(), b"mine");
    assert_eq!(
        std::fs::read(out.join("parts/my-notes.txt")).unwrap(),
        b"mine too"
    );
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["config"]["steps_per_period"], 32);
    // --overwrite never reaches another command's output.
    for other in ["trace", "bifurcation"] {
        let dir = root.path().join(other);
        copy_tree(&fixtures()[other], &dir);
        let before = hash_tree(&dir);
        let o = run("sweep", &sweep, &dir, &["--overwrite"]);
        assert!(!o.status.success());
        assert!(String::from_utf8_lossy(&o.stderr).contains("which sweep does not replace"));
        assert_eq!(hash_tree(&dir), before);
    }
}

/// A device (as root, the old rule renamed `/dev/null` aside and put a
/// folder in its place, which broke the machine): a null device made in a
/// temporary folder, so that a regression harms nothing; and the root
/// folder, which no command may take.
#[test]
fn devices_and_the_root_folder_are_refused_and_left_alone() {
    use std::os::unix::fs::FileTypeExt;
    let root = tempfile::tempdir().unwrap();
    let null = root.path().join("null");
    let made = std::process::Command::new("mknod")
        .arg(&null)
        .args(["c", "1", "3"])
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !made {
        eprintln!("SKIPPED: a device at --out: mknod needs root here (sockets, FIFOs and links are tested)");
    }
    for (name, args) in commands() {
        let mut paths = vec![PathBuf::from("/")];
        if made {
            paths.push(null.clone());
        }
        for path in paths {
            let o = run(name, &args, &path, &[]);
            let text = String::from_utf8_lossy(&o.stderr);
            assert!(
                !o.status.success(),
                "{name} --out {}: {text}",
                path.display()
            );
            assert_ne!(o.status.code(), Some(101), "{text}");
        }
        if made {
            let meta = std::fs::symlink_metadata(&null).unwrap();
            assert!(
                meta.file_type().is_char_device(),
                "{name} replaced the device"
            );
            let names: Vec<_> = std::fs::read_dir(root.path()).unwrap().collect();
            assert_eq!(names.len(), 1, "{name} left {names:?}");
        }
    }
}

/// A file in the way of the lock that is not slidemap's is named and
/// left as it is; so is a lock held by a live slidemap.
#[test]
fn a_foreign_file_where_the_lock_goes_is_left_alone() {
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("out");
    let lock = root.path().join(".out.slidemap-lock");
    write(&lock, b"{\"owner\": \"another tool\"}");
    let (_, trace) = commands().into_iter().nth(1).unwrap();
    let o = run("trace", &trace, &out, &[]);
    let text = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        text.contains(".out.slidemap-lock") && text.contains("not a slidemap lock"),
        "{text}"
    );
    assert_eq!(
        std::fs::read(&lock).unwrap(),
        b"{\"owner\": \"another tool\"}"
    );
    assert!(!out.exists());
}

/// The result is exchanged with the old one in one rename: a reader that
/// looks while run after run replaces a folder always finds a whole
/// result there, never none.
#[test]
fn there_is_never_a_moment_without_a_result() {
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("out");
    let (_, trace) = commands().into_iter().nth(1).unwrap();
    assert!(run("trace", &trace, &out, &[]).status.success());
    let (stop, looks, gaps) = (
        AtomicBool::new(false),
        AtomicUsize::new(0),
        AtomicUsize::new(0),
    );
    std::thread::scope(|s| {
        s.spawn(|| {
            while !stop.load(Ordering::Relaxed) {
                looks.fetch_add(1, Ordering::Relaxed);
                if !out.join("run.json").is_file() || !out.join("trace.csv").is_file() {
                    gaps.fetch_add(1, Ordering::Relaxed);
                }
            }
        });
        for _ in 0..8 {
            assert!(run("trace", &trace, &out, &[]).status.success());
        }
        stop.store(true, Ordering::Relaxed);
    });
    assert!(looks.load(Ordering::Relaxed) > 1000);
    assert_eq!(gaps.load(Ordering::Relaxed), 0, "a reader found no result");
}
