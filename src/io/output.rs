//! Output folders that know their owner. Each command writes one folder
//! and records in it which command wrote it, with which configuration and
//! which files: `run.json` (and, from a tiled sweep's first moment, its
//! `manifest.json`). A command replaces only its own command's earlier
//! output; anything else at the path (another command's output, a folder
//! without such a record, a file, a link, a FIFO, a socket, a device) is
//! refused with one line, and nothing of it is renamed, moved or deleted.
//!
//! A new result is staged in a folder beside the target and exchanged
//! with the old one in one rename (`renameat2(RENAME_EXCHANGE)` on Linux),
//! so there is never a moment without a result in place; a lock beside the
//! target refuses a concurrent run. What dead runs left (staging folders,
//! results moved aside) is removed only when it carries this module's
//! marker and its process is gone.

use crate::io::disk::{self, Entry};
use crate::io::export::{write_bytes, WriteError, VERSION};
use crate::io::process::{alive, started};
use crate::io::tiles::AnyManifest;
use serde::Serialize;
use std::collections::BTreeSet;
use std::ffi::OsString;
use std::fs;
use std::io::{self, Read, Write};
use std::path::{Component, Path, PathBuf};

/// The commands that write an output folder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub(crate) enum Command {
    Sweep,
    Merge,
    Trace,
    Bifurcation,
    Boundary,
    Validate,
    Reproduce,
    Bench,
    /// A map of a model file.
    ModelSweep,
    /// A model file's sharded map finished from its tiles.
    ModelMerge,
    /// A reference run of a model file.
    ModelTrace,
    /// A model file's ensemble against its reference.
    ModelValidate,
    /// A model file's bifurcation diagram.
    ModelBifurcation,
    /// A model file's bench.
    ModelBench,
    /// A model file's boundary search.
    ModelBoundary,
}

impl Command {
    pub(crate) const ALL: [Command; 15] = [
        Command::Sweep,
        Command::Merge,
        Command::Trace,
        Command::Bifurcation,
        Command::Boundary,
        Command::Validate,
        Command::Reproduce,
        Command::Bench,
        Command::ModelSweep,
        Command::ModelMerge,
        Command::ModelTrace,
        Command::ModelValidate,
        Command::ModelBifurcation,
        Command::ModelBench,
        Command::ModelBoundary,
    ];

    pub(crate) fn name(self) -> &'static str {
        match self {
            Command::Sweep => "sweep",
            Command::Merge => "merge",
            Command::Trace => "trace",
            Command::Bifurcation => "bifurcation",
            Command::Boundary => "boundary",
            Command::Validate => "validate",
            Command::Reproduce => "reproduce",
            Command::Bench => "bench",
            Command::ModelSweep => "model-sweep",
            Command::ModelMerge => "model-merge",
            Command::ModelTrace => "model-trace",
            Command::ModelValidate => "model-validate",
            Command::ModelBifurcation => "model-bifurcation",
            Command::ModelBench => "model-bench",
            Command::ModelBoundary => "model-boundary",
        }
    }

    pub(crate) fn named(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }

    /// The kind of folder the command writes: merge finishes a sweep's.
    pub(crate) fn kind(self) -> Self {
        match self {
            Command::Merge => Command::Sweep,
            Command::ModelMerge => Command::ModelSweep,
            c => c,
        }
    }

    /// Whether the command writes its files into the folder itself (a
    /// tiled sweep keeps its finished tiles across runs) rather than
    /// replacing the folder whole.
    pub(crate) fn in_place(self) -> bool {
        matches!(self.kind(), Command::Sweep | Command::ModelSweep)
    }
}

/// The record's file name, and a tiled sweep's manifest's.
pub(crate) const RECORD: &str = "run.json";
pub(crate) const MANIFEST: &str = "manifest.json";
/// The format a record declares: a run.json without it is not ours.
pub(crate) const RECORD_FORMAT: &str = "slidemap-run/1";
/// The largest run.json read back (the longest ones, bench and validate
/// summaries, are a few kilobytes).
const RECORD_CAP: u64 = 16 << 20;
/// The marker file inside a staging folder.
const STAGING_MARKER: &str = ".slidemap-staging";

/// Why an output folder cannot be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The path cannot name a folder (empty, or the root).
    #[error("'{path}' cannot be an output folder: {why}")]
    Unusable { path: String, why: &'static str },
    /// Something that is not a folder is there.
    #[error("{path} is {what}, not a folder; slidemap writes only into a folder of its own, and left it as it is: choose another output folder")]
    NotAFolder { path: String, what: String },
    /// A folder without a record of slidemap's.
    #[error("{dir} is a folder that slidemap did not write ({why}); nothing in it was changed: choose another output folder, or an empty one")]
    NotOurs { dir: String, why: String },
    /// Another command's output, which this command does not replace.
    #[error("{dir} holds {found}, which {wanted} does not replace; nothing in it was changed: choose another output folder")]
    OtherCommand {
        dir: String,
        found: String,
        wanted: &'static str,
    },
    /// The command's own earlier output, with files it did not write.
    #[error("{dir} holds an earlier {command} output and also files {command} did not write ({files}); nothing was changed: move them out, or choose another output folder")]
    Extra {
        dir: String,
        command: &'static str,
        files: String,
    },
    /// A sweep's result whose manifest is gone.
    #[error("{dir} holds a sweep's result without its manifest.json, so its tiles cannot be told apart; nothing was changed: remove the folder yourself, or choose another output folder")]
    NoManifest { dir: String },
    /// Another live process holds the folder's lock.
    #[error("{dir} is being written by another slidemap (pid {pid}{host}; lock file {lock}); wait for it to finish, or choose another output folder")]
    Busy {
        dir: String,
        pid: String,
        host: String,
        lock: String,
    },
    /// Something that is not slidemap's lock sits where the lock goes.
    #[error("{lock} is in the way of the lock for {dir}: it is {what}, not a slidemap lock; nothing was changed: remove it if no program uses it, or choose another output folder")]
    LockInTheWay {
        dir: String,
        lock: String,
        what: String,
    },
    /// A file of the result that could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
    #[error("cannot {doing} {path}: {source}")]
    Io {
        doing: &'static str,
        path: String,
        source: io::Error,
    },
}

fn io_error(doing: &'static str, path: &Path) -> impl FnOnce(io::Error) -> OutputError {
    let path = path.display().to_string();
    move |source| OutputError::Io {
        doing,
        path,
        source,
    }
}

/// A run.json read back: which command wrote it, and the files it lists
/// (relative to its folder; run.json itself aside).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct RunRecord {
    pub command: Command,
    pub version: String,
    pub files: Vec<PathBuf>,
}

/// A relative path that stays inside its folder.
fn inside(text: &str) -> Option<PathBuf> {
    let path = PathBuf::from(text);
    let normal = path.components().all(|c| matches!(c, Component::Normal(_)));
    (normal && !text.is_empty()).then_some(path)
}

impl RunRecord {
    /// The record in `dir`: `None` without a run.json, an error that says
    /// why when the run.json there is not slidemap's.
    pub fn read(dir: &Path) -> Result<Option<Self>, String> {
        let path = dir.join(RECORD);
        if Entry::at(&path) == Entry::Missing {
            return Ok(None);
        }
        let bytes = disk::read_capped(&path, RECORD_CAP).map_err(|e| e.to_string())?;
        #[derive(serde::Deserialize)]
        struct Head {
            format: String,
            command: String,
            version: String,
            files: Vec<String>,
        }
        let not = |why: String| format!("its run.json is not a slidemap record: {why}");
        let head: Head = serde_json::from_slice(&bytes).map_err(|e| {
            // slidemap 0.1's records named no files.
            let old: Option<serde_json::Value> = serde_json::from_slice(&bytes).ok();
            match old.as_ref().and_then(|v| Some((v.get("command")?.as_str()?, v.get("format")))) {
                Some((command, None)) => format!(
                    "its run.json, a {command}'s, is from a slidemap that did not yet record which files it wrote, so they cannot be told from yours: remove the folder yourself"
                ),
                _ => not(e.to_string()),
            }
        })?;
        if head.format != RECORD_FORMAT {
            return Err(not(format!("its format is '{}'", head.format)));
        }
        let command = Command::named(&head.command)
            .ok_or_else(|| not(format!("no command is named '{}'", head.command)))?;
        let files = head
            .files
            .iter()
            .map(|f| inside(f).ok_or_else(|| not(format!("it lists '{f}', outside its folder"))))
            .collect::<Result<_, _>>()?;
        Ok(Some(Self {
            command,
            version: head.version,
            files,
        }))
    }
}

/// What is at an output path, for the command that would write there.
#[derive(Debug)]
pub(crate) enum Found {
    /// Nothing, or an empty folder.
    Free,
    /// A folder of the command's own kind: its record, a tiled sweep's
    /// manifest, and what it holds besides the files they list.
    Own {
        record: Option<RunRecord>,
        manifest: Option<Box<AnyManifest>>,
        extras: Vec<String>,
    },
}

/// The kind of folder a tiled map's manifest claims.
fn manifest_kind(m: &AnyManifest) -> Command {
    match m {
        AnyManifest::Paper(_) => Command::Sweep,
        AnyManifest::Model(_) => Command::ModelSweep,
    }
}

/// How other commands' output is named in errors.
fn output_of(kind: Command, by: &str) -> String {
    format!("a {}'s output ({by})", kind.name())
}

/// Looks at what is at `target` for `command`, changing nothing: free, the
/// command's own kind of output, or an error that says what is there.
pub(crate) fn survey(target: &Path, command: Command) -> Result<Found, OutputError> {
    let dir = target.display().to_string();
    match Entry::at(target) {
        Entry::Missing => return Ok(Found::Free),
        Entry::Folder => {}
        other => {
            return Err(OutputError::NotAFolder {
                path: dir,
                what: other.describe(),
            })
        }
    }
    let mut names = fs::read_dir(target)
        .map_err(io_error("read", target))?
        .map(|e| e.map(|e| e.file_name()))
        .collect::<Result<Vec<_>, _>>()
        .map_err(io_error("read", target))?;
    if names.is_empty() {
        return Ok(Found::Free);
    }
    names.sort();
    let manifest = (Entry::at(&target.join(MANIFEST)) != Entry::Missing)
        .then(|| AnyManifest::read(target).map_err(|e| e.to_string()));
    let record = RunRecord::read(target);
    let not_ours = |why: String| OutputError::NotOurs {
        dir: dir.clone(),
        why,
    };
    let (kind, by) = match (&manifest, &record) {
        (Some(Err(why)), _) => {
            return Err(not_ours(format!(
                "its manifest.json is not a slidemap manifest: {why}"
            )))
        }
        // A tiled sweep's manifest claims the folder from its first moment.
        (Some(Ok(m)), Ok(Some(r))) if r.command.kind() != manifest_kind(m) => {
            return Err(not_ours(format!(
                "its manifest.json is a {}'s, its run.json {}'s",
                manifest_kind(m).name(),
                r.command.name()
            )))
        }
        (Some(Ok(m)), _) => (manifest_kind(m), MANIFEST),
        (None, Err(why)) => return Err(not_ours(why.clone())),
        (None, Ok(Some(r))) => (r.command.kind(), RECORD),
        (None, Ok(None)) => return Err(not_ours("it holds no run.json".into())),
    };
    if kind != command.kind() {
        return Err(OutputError::OtherCommand {
            dir,
            found: output_of(kind, by),
            wanted: command.name(),
        });
    }
    let record = record.unwrap_or(None);
    let manifest = manifest.and_then(Result::ok).map(Box::new);
    let extras = match (&record, command.in_place()) {
        (Some(r), false) => unlisted(target, &r.files).map_err(io_error("read", target))?,
        _ => Vec::new(),
    };
    Ok(Found::Own {
        record,
        manifest,
        extras,
    })
}

/// What `dir` holds besides run.json and `files` (and the folders on the
/// way to them), as relative paths.
fn unlisted(dir: &Path, files: &[PathBuf]) -> io::Result<Vec<String>> {
    let listed: BTreeSet<PathBuf> = files
        .iter()
        .cloned()
        .chain([PathBuf::from(RECORD)])
        .collect();
    let folders: BTreeSet<PathBuf> = listed
        .iter()
        .flat_map(|f| f.ancestors().skip(1).map(Path::to_path_buf))
        .filter(|a| !a.as_os_str().is_empty())
        .collect();
    let mut extras = Vec::new();
    let mut stack = vec![PathBuf::new()];
    while let Some(rel) = stack.pop() {
        for entry in fs::read_dir(dir.join(&rel))? {
            let rel = rel.join(entry?.file_name());
            match Entry::at(&dir.join(&rel)) {
                Entry::File { .. } if listed.contains(&rel) => {}
                Entry::Folder if folders.contains(&rel) => stack.push(rel),
                _ => extras.push(rel.display().to_string()),
            }
        }
    }
    extras.sort();
    Ok(extras)
}

/// A few names, for an error message.
fn some_of(names: &[String]) -> String {
    let mut shown: Vec<String> = names.iter().take(4).cloned().collect();
    if names.len() > 4 {
        shown.push(format!("{} more", names.len() - 4));
    }
    shown.join(", ")
}

/// Where an output folder sits: its parent and its own name, with `.` and
/// `..` resolved (they name no entry of a parent that a lock or a staging
/// folder could sit beside).
fn place(target: &Path) -> Result<(PathBuf, OsString), OutputError> {
    let unusable = |why| OutputError::Unusable {
        path: target.display().to_string(),
        why,
    };
    if target.as_os_str().is_empty() {
        return Err(unusable("the path is empty"));
    }
    let resolved;
    let target = match target.file_name() {
        Some(_) => target,
        None => {
            resolved = fs::canonicalize(target).map_err(io_error("find", target))?;
            &resolved
        }
    };
    let name = target
        .file_name()
        .ok_or_else(|| unusable("it is the root folder"))?;
    let parent = match target.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    Ok((parent, name.to_os_string()))
}

/// Whether `target` is the current folder or a folder above it.
fn holds_current_folder(target: &Path) -> bool {
    let (Ok(target), Ok(here)) = (fs::canonicalize(target), std::env::current_dir()) else {
        return false;
    };
    here.canonicalize().unwrap_or(here).starts_with(target)
}

/// A name beside the target: `.NAME.<what>`.
fn beside(parent: &Path, name: &OsString, what: &str) -> PathBuf {
    let mut n = OsString::from(".");
    n.push(name);
    n.push(".");
    n.push(what);
    parent.join(n)
}

/// This machine's name, as Linux keeps it ("" where unknown).
fn host() -> String {
    fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .unwrap_or_default()
}

/// Who holds (or held) a lock or a staging folder, as its file says:
/// `slidemap pid=P host=H start=S`.
#[derive(Debug, Clone, PartialEq)]
struct Holder {
    pid: u32,
    host: Option<String>,
    start: Option<u64>,
}

impl Holder {
    fn me() -> Self {
        let pid = std::process::id();
        Self {
            pid,
            host: Some(host()),
            start: started(pid),
        }
    }

    fn text(&self) -> String {
        let mut t = format!("slidemap pid={}", self.pid);
        if let Some(h) = &self.host {
            t += &format!(" host={h}");
        }
        if let Some(s) = self.start {
            t += &format!(" start={s}");
        }
        t + "\n"
    }

    /// Parses a holder's text: `Some(None)` for an empty file (a process
    /// that died before it wrote), `None` for text that is not ours. A
    /// bare PID is the lock of slidemap 0.1.
    fn parse(text: &str) -> Option<Option<Self>> {
        let text = text.trim();
        if text.is_empty() {
            return Some(None);
        }
        if let Ok(pid) = text.parse() {
            return Some(Some(Self {
                pid,
                host: None,
                start: None,
            }));
        }
        let mut fields = text.strip_prefix("slidemap ")?.split_whitespace();
        let mut holder = Self {
            pid: fields.next()?.strip_prefix("pid=")?.parse().ok()?,
            host: None,
            start: None,
        };
        for f in fields {
            match f.split_once('=')? {
                ("host", h) => holder.host = Some(h.to_string()),
                ("start", s) => holder.start = Some(s.parse().ok()?),
                _ => return None,
            }
        }
        Some(Some(holder))
    }

    /// Whether the holder may still be running: a process of another
    /// machine cannot be checked, so it counts as alive; here, the PID must
    /// be alive and, where the start time was written, be the same process.
    fn may_run(&self) -> bool {
        if self.host.as_ref().is_some_and(|h| *h != host()) {
            return true;
        }
        alive(self.pid) && self.start.is_none_or(|s| started(self.pid) == Some(s))
    }

    fn shown_host(&self) -> String {
        match &self.host {
            Some(h) if *h != host() => format!(" on {h}"),
            _ => String::new(),
        }
    }
}

/// Whether `file` is still what `path` names (another process may have
/// removed the path and made a new file there).
fn still_at(file: &fs::File, path: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        match (file.metadata(), fs::symlink_metadata(path)) {
            (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
            _ => false,
        }
    }
    #[cfg(not(unix))]
    {
        let _ = (file, path);
        true
    }
}

/// The lock of an output folder: `.NAME.slidemap-lock` beside it, held
/// with an OS file lock (released by the OS when its process dies, however
/// it dies) and naming its process. Where the file system has no file
/// locks, the process it names decides.
#[derive(Debug)]
struct Lock {
    path: PathBuf,
    file: fs::File,
}

impl Lock {
    fn take(path: PathBuf, dir: &str) -> Result<Self, OutputError> {
        let lock = path.display().to_string();
        let in_the_way = |what: String| OutputError::LockInTheWay {
            dir: dir.to_string(),
            lock: lock.clone(),
            what,
        };
        for _ in 0..4 {
            match Entry::at(&path) {
                Entry::Missing | Entry::File { .. } => {}
                other => return Err(in_the_way(other.describe())),
            }
            let mut options = fs::OpenOptions::new();
            options.read(true).write(true).create(true).truncate(false);
            #[cfg(unix)]
            {
                use std::os::unix::fs::OpenOptionsExt;
                options.custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK);
            }
            let mut file = options.open(&path).map_err(io_error("create", &path))?;
            let mut text = String::new();
            let readable = (&file).take(4096).read_to_string(&mut text).is_ok();
            let holder = match Holder::parse(&text).filter(|_| readable) {
                Some(h) => h,
                None => return Err(in_the_way("a file of something else".into())),
            };
            let busy = |h: Option<Holder>| OutputError::Busy {
                dir: dir.to_string(),
                pid: h.as_ref().map_or("unknown".into(), |h| h.pid.to_string()),
                host: h.as_ref().map(Holder::shown_host).unwrap_or_default(),
                lock: lock.clone(),
            };
            match file.try_lock() {
                Ok(()) => {}
                Err(fs::TryLockError::WouldBlock) => return Err(busy(holder)),
                // No file locks on this file system: the holder decides.
                Err(fs::TryLockError::Error(_)) => {
                    if let Some(h) = holder.filter(Holder::may_run) {
                        if h.pid != std::process::id() {
                            return Err(busy(Some(h)));
                        }
                    }
                }
            }
            if !still_at(&file, &path) {
                continue;
            }
            file.set_len(0).map_err(io_error("write", &path))?;
            file.write_all(Holder::me().text().as_bytes())
                .map_err(io_error("write", &path))?;
            return Ok(Self { path, file });
        }
        Err(busy_retry(dir, &lock))
    }
}

fn busy_retry(dir: &str, lock: &str) -> OutputError {
    OutputError::Busy {
        dir: dir.to_string(),
        pid: "unknown".into(),
        host: String::new(),
        lock: lock.to_string(),
    }
}

impl Drop for Lock {
    fn drop(&mut self) {
        // Removed while still held, so nobody takes a file about to vanish.
        if still_at(&self.file, &self.path) {
            let _ = fs::remove_file(&self.path);
        }
    }
}

/// Removes what a command wrote into `dir` (run.json and the files its
/// record lists, regular files only), the folders they emptied and `dir`
/// itself if nothing else is left. What is left is named on stderr.
fn remove_own(dir: &Path, record: Option<&RunRecord>) {
    let files: Vec<PathBuf> = record
        .map(|r| r.files.clone())
        .unwrap_or_default()
        .into_iter()
        .chain([PathBuf::from(RECORD)])
        .collect();
    let mut folders = BTreeSet::new();
    for f in &files {
        if matches!(Entry::at(&dir.join(f)), Entry::File { .. }) {
            let _ = fs::remove_file(dir.join(f));
        }
        folders.extend(f.ancestors().skip(1).map(Path::to_path_buf));
    }
    // Deepest first.
    for f in folders.iter().rev().filter(|f| !f.as_os_str().is_empty()) {
        let _ = fs::remove_dir(dir.join(f));
    }
    if fs::remove_dir(dir).is_err() && Entry::at(dir) == Entry::Folder {
        eprintln!(
            "slidemap: kept {}: it holds files slidemap did not write",
            dir.display()
        );
    }
}

/// `renameat2(from, to, flags)`: `Ok(false)` where the platform or the
/// file system has no such rename.
fn rename_with(from: &Path, to: &Path, flags: u32) -> io::Result<bool> {
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::ffi::OsStrExt;
        let a = std::ffi::CString::new(from.as_os_str().as_bytes())?;
        let b = std::ffi::CString::new(to.as_os_str().as_bytes())?;
        // SAFETY: both are valid NUL-terminated paths, relative to the
        // current folder like every other path of this process.
        let r = unsafe {
            libc::renameat2(
                libc::AT_FDCWD,
                a.as_ptr(),
                libc::AT_FDCWD,
                b.as_ptr(),
                flags,
            )
        };
        if r == 0 {
            return Ok(true);
        }
        let e = io::Error::last_os_error();
        match e.raw_os_error() {
            Some(libc::EINVAL) | Some(libc::ENOSYS) | Some(libc::EOPNOTSUPP) => Ok(false),
            _ => Err(e),
        }
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = (from, to, flags);
        Ok(false)
    }
}

#[cfg(target_os = "linux")]
const EXCHANGE: u32 = libc::RENAME_EXCHANGE;
#[cfg(target_os = "linux")]
const NOREPLACE: u32 = libc::RENAME_NOREPLACE;
#[cfg(not(target_os = "linux"))]
const EXCHANGE: u32 = 2;
#[cfg(not(target_os = "linux"))]
const NOREPLACE: u32 = 1;

/// Exchanges two paths in one step, or says the platform cannot.
fn exchange(a: &Path, b: &Path) -> io::Result<bool> {
    rename_with(a, b, EXCHANGE)
}

/// Moves `from` to `to` where nothing is: never replaces what is there.
fn rename_new(from: &Path, to: &Path) -> io::Result<()> {
    if rename_with(from, to, NOREPLACE)? {
        return Ok(());
    }
    if Entry::at(to) != Entry::Missing {
        return Err(io::ErrorKind::AlreadyExists.into());
    }
    fs::rename(from, to)
}

/// An output folder being written, under its lock. A command that
/// replaces its output whole ([`OutDir::create`]) writes into a staging
/// folder that [`OutDir::commit`] exchanges with the old result; a tiled
/// sweep ([`OutDir::in_place`]) writes into the folder itself, each file
/// atomically. Dropped uncommitted (an error), it removes its staging
/// folder and leaves the old result as it was.
#[derive(Debug)]
pub(crate) struct OutDir {
    command: Command,
    target: PathBuf,
    /// Where the files go: the staging folder, or the target in place.
    work: PathBuf,
    parent: PathBuf,
    name: OsString,
    lock: Option<Lock>,
    /// The files written in place, for the record.
    written: Vec<String>,
    done: bool,
}

impl OutDir {
    /// The folder of a command that replaces its output whole: refuses
    /// anything at `target` but nothing, an empty folder or the command's
    /// own earlier output (with no other files in it).
    pub(crate) fn create(target: &Path, command: Command) -> Result<Self, OutputError> {
        assert!(!command.in_place(), "{} writes in place", command.name());
        let mut out = Self::open(target, command, true)?;
        let staging = beside(
            &out.parent,
            &out.name,
            &format!("slidemap-staging-{}", std::process::id()),
        );
        // Left by a dead process that had this PID.
        if Entry::at(&staging.join(STAGING_MARKER)) != Entry::Missing {
            let _ = fs::remove_dir_all(&staging);
        }
        fs::create_dir(&staging).map_err(io_error("create", &staging))?;
        out.work = staging;
        let marker = out.work.join(STAGING_MARKER);
        fs::write(&marker, Holder::me().text()).map_err(io_error("write", &marker))?;
        Ok(out)
    }

    /// The folder of a tiled sweep, written in place: refuses anything at
    /// `target` but nothing, an empty folder or a sweep's folder, and
    /// gives back what it found. With `lock`, under the lock against
    /// concurrent runs (shards write one folder together, each file
    /// appearing atomically, so they run without it).
    pub(crate) fn in_place(
        target: &Path,
        command: Command,
        lock: bool,
    ) -> Result<(Self, Found), OutputError> {
        assert!(command.in_place(), "{} replaces its output", command.name());
        let out = Self::open(target, command, lock)?;
        let found = Self::check(target, command)?;
        if let Found::Own { manifest: None, .. } = found {
            return Err(OutputError::NoManifest {
                dir: target.display().to_string(),
            });
        }
        fs::create_dir_all(target).map_err(io_error("create", target))?;
        Ok((out, found))
    }

    /// Whether `command` may write at `target`, changing nothing: what
    /// [`OutDir::create`] and [`OutDir::in_place`] refuse, refused before
    /// any long work starts.
    pub(crate) fn check(target: &Path, command: Command) -> Result<Found, OutputError> {
        place(target)?;
        if !command.in_place() && holds_current_folder(target) {
            return Err(OutputError::Unusable {
                path: target.display().to_string(),
                why: "it is the current folder (or holds it), which a result cannot replace: a result takes its folder's place whole; give a new folder inside it instead, such as ./out",
            });
        }
        match survey(target, command)? {
            Found::Own { extras, .. } if !extras.is_empty() => Err(OutputError::Extra {
                dir: target.display().to_string(),
                command: command.name(),
                files: some_of(&extras),
            }),
            found => Ok(found),
        }
    }

    /// Checks the target, takes the lock, checks it again under the lock
    /// and clears what dead processes left beside it.
    fn open(target: &Path, command: Command, lock: bool) -> Result<Self, OutputError> {
        let shown = target.display().to_string();
        let (parent, name) = place(target)?;
        // Refused before anything is made, the lock included.
        Self::check(target, command)?;
        fs::create_dir_all(&parent).map_err(io_error("create", &parent))?;
        let lock = match lock {
            true => Some(Lock::take(beside(&parent, &name, "slidemap-lock"), &shown)?),
            false => None,
        };
        Self::check(target, command)?;
        let out = Self {
            command,
            target: target.to_path_buf(),
            work: parent.join(&name),
            parent,
            name,
            lock,
            written: Vec::new(),
            done: false,
        };
        if out.lock.is_some() {
            out.clear_leftovers();
        }
        Ok(out)
    }

    /// Removes the staging folders and moved-aside results of dead
    /// processes beside the target: only those that carry this module's
    /// marker (a staging folder's marker file, an old result's record).
    fn clear_leftovers(&self) {
        let Ok(entries) = fs::read_dir(&self.parent) else {
            return;
        };
        let prefix = beside(Path::new(""), &self.name, "slidemap-");
        let prefix = prefix.as_os_str().to_string_lossy().into_owned();
        for entry in entries.flatten() {
            let file = entry.file_name().to_string_lossy().into_owned();
            let Some(rest) = file.strip_prefix(&prefix) else {
                continue;
            };
            let path = entry.path();
            let dead = |pid: &str| {
                pid.parse()
                    .is_ok_and(|p| p != std::process::id() && !alive(p))
            };
            if let Some(pid) = rest.strip_prefix("staging-") {
                let marker = disk::read_capped(&path.join(STAGING_MARKER), 4096).ok();
                let holder = marker
                    .and_then(|m| String::from_utf8(m).ok())
                    .and_then(|t| Holder::parse(&t).flatten());
                if dead(pid) && holder.is_some_and(|h| !h.may_run()) {
                    let _ = fs::remove_dir_all(&path);
                }
            } else if let Some(pid) = rest.strip_prefix("old-") {
                if let (true, Ok(Some(record))) = (dead(pid), RunRecord::read(&path)) {
                    if record.command.kind() == self.command.kind() {
                        remove_own(&path, Some(&record));
                    }
                }
            }
        }
    }

    /// Where the files go until [`OutDir::commit`].
    pub(crate) fn path(&self) -> &Path {
        &self.work
    }

    /// The command writing the folder.
    pub(crate) fn command(&self) -> Command {
        self.command
    }

    /// Notes files written in place (relative to the folder), for the record.
    pub(crate) fn wrote(&mut self, files: impl IntoIterator<Item = String>) {
        self.written.extend(files);
    }

    /// The files of the result, for its record: everything in the staging
    /// folder, or what [`OutDir::wrote`] noted.
    pub(crate) fn files(&self) -> io::Result<Vec<String>> {
        if self.command.in_place() {
            let mut files = self.written.clone();
            files.sort();
            files.dedup();
            return Ok(files);
        }
        let mut files = Vec::new();
        let mut stack = vec![PathBuf::new()];
        while let Some(rel) = stack.pop() {
            for entry in fs::read_dir(self.work.join(&rel))? {
                let rel = rel.join(entry?.file_name());
                match Entry::at(&self.work.join(&rel)) {
                    Entry::Folder => stack.push(rel),
                    _ if rel == Path::new(STAGING_MARKER) || rel == Path::new(RECORD) => {}
                    _ => files.push(rel.to_string_lossy().into_owned()),
                }
            }
        }
        files.sort();
        Ok(files)
    }

    /// Puts the result in place: the staging folder is exchanged with
    /// what is at the target (nothing, an empty folder or the command's own
    /// earlier output, as checked under the lock), whose files are then
    /// removed.
    pub(crate) fn commit(mut self) -> Result<(), OutputError> {
        if self.command.in_place() {
            self.done = true;
            return Ok(());
        }
        let _ = fs::remove_file(self.work.join(STAGING_MARKER));
        let old = match survey(&self.target, self.command)? {
            Found::Own { record, .. } => record,
            Found::Free => None,
        };
        let target = self.target.clone();
        let replace = |e: io::Error| OutputError::Io {
            doing: "put the new result in",
            path: target.display().to_string(),
            source: e,
        };
        if Entry::at(&self.target) == Entry::Missing {
            match rename_new(&self.work, &self.target) {
                Ok(()) => {
                    self.done = true;
                    return Ok(());
                }
                // Something appeared meanwhile: it is checked below.
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => {}
                Err(e) => return Err(replace(e)),
            }
        }
        Self::check(&self.target, self.command)?;
        if exchange(&self.work, &self.target).map_err(replace)? {
            // The staging path now holds the old result.
            remove_own(&self.work, old.as_ref());
        } else {
            let aside = beside(
                &self.parent,
                &self.name,
                &format!("slidemap-old-{}", std::process::id()),
            );
            fs::rename(&self.target, &aside).map_err(replace)?;
            fs::rename(&self.work, &self.target).map_err(replace)?;
            remove_own(&aside, old.as_ref());
        }
        self.done = true;
        Ok(())
    }
}

impl Drop for OutDir {
    fn drop(&mut self) {
        if !self.done && !self.command.in_place() {
            let _ = fs::remove_dir_all(&self.work);
        }
    }
}

/// The `run.json` record: what ran, with which configuration, where and
/// how long; [`RunInfo::save`] adds the format, the command, the files
/// and the summary.
#[derive(Debug, Serialize)]
pub(crate) struct RunInfo<C: Serialize> {
    pub version: &'static str,
    pub config: C,
    pub backend: String,
    pub adapter: Option<String>,
    pub seconds: f64,
}

impl<C: Serialize> RunInfo<C> {
    /// The record of a command that ran on an ensemble backend.
    pub(crate) fn on_backend(
        config: C,
        backend: &dyn crate::ensemble::Backend,
        seconds: f64,
    ) -> Self {
        Self {
            version: VERSION,
            config,
            backend: backend.label(),
            adapter: Some(backend.device()),
            seconds,
        }
    }

    /// The record of a command that ran the reference integrator alone.
    pub(crate) fn of_reference(config: C, seconds: f64) -> Self {
        Self {
            version: VERSION,
            config,
            backend: "reference".into(),
            adapter: None,
            seconds,
        }
    }

    /// Saves run.json into `out`, with `summary` as its `summary`, and
    /// puts the folder in place.
    pub(crate) fn save<S: Serialize>(&self, out: OutDir, summary: &S) -> Result<(), OutputError> {
        let record_path = out.path().join(RECORD);
        let to_json = |e: serde_json::Error| WriteError::writing(&record_path, e);
        let mut record = serde_json::to_value(self).map_err(to_json)?;
        record["format"] = RECORD_FORMAT.into();
        record["command"] = out.command().name().into();
        record["files"] = out
            .files()
            .map_err(WriteError::at("list the files of", out.path()))?
            .into();
        record["summary"] = serde_json::to_value(summary).map_err(to_json)?;
        let bytes = serde_json::to_vec_pretty(&record).map_err(to_json)?;
        write_bytes(&record_path, &bytes)?;
        out.commit()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holders_parse_as_written_and_nothing_else_does() {
        let me = Holder::me();
        assert_eq!(Holder::parse(&me.text()), Some(Some(me.clone())));
        assert!(me.may_run());
        assert_eq!(
            Holder::parse("4242\n"),
            Some(Some(Holder {
                pid: 4242,
                host: None,
                start: None
            }))
        );
        assert_eq!(Holder::parse(""), Some(None));
        for foreign in [
            "{\"pid\": 3}",
            "slidemap",
            "slidemap pid=x",
            "pid=3",
            "slidemap pid=3 colour=red",
        ] {
            assert_eq!(Holder::parse(foreign), None, "{foreign}");
        }
        // PID 1 runs, but it is not the process that wrote this lock.
        let init = Holder {
            pid: 1,
            host: Some(host()),
            start: started(1).map(|s| s + 1),
        };
        assert!(cfg!(not(target_os = "linux")) || !init.may_run());
    }

    #[test]
    fn records_must_be_slidemaps_own() {
        let dir = tempfile::tempdir().unwrap();
        let write = |text: &str| fs::write(dir.path().join(RECORD), text).unwrap();
        assert_eq!(RunRecord::read(dir.path()), Ok(None));
        for bad in [
            "{}",
            "[]",
            "not json",
            r#"{"format":"slidemap-run/1","command":"paint","version":"1","files":[]}"#,
            r#"{"format":"other/1","command":"trace","version":"1","files":[]}"#,
            r#"{"format":"slidemap-run/1","command":"trace","version":"1","files":["../x"]}"#,
            r#"{"format":"slidemap-run/1","command":"trace","version":"1","files":["/etc/passwd"]}"#,
        ] {
            write(bad);
            assert!(RunRecord::read(dir.path()).is_err(), "{bad}");
        }
        write(
            r#"{"format":"slidemap-run/1","command":"trace","version":"1","files":["a/b.png"],"config":{}}"#,
        );
        let r = RunRecord::read(dir.path()).unwrap().unwrap();
        assert_eq!(r.command, Command::Trace);
        assert_eq!(r.files, [PathBuf::from("a/b.png")]);
    }

    #[test]
    fn what_a_folder_holds_beyond_its_record() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        fs::create_dir_all(d.join("map/deep")).unwrap();
        for f in [
            "run.json",
            "a.csv",
            "map/regime.png",
            "map/deep/x",
            "notes.txt",
        ] {
            fs::write(d.join(f), "x").unwrap();
        }
        fs::create_dir(d.join("empty")).unwrap();
        let listed = [PathBuf::from("a.csv"), PathBuf::from("map/regime.png")];
        assert_eq!(
            unlisted(d, &listed).unwrap(),
            ["empty", "map/deep", "notes.txt"]
        );
    }
}
