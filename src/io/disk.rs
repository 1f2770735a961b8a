//! What is at a path, told without following a link or opening anything
//! (a folder, a regular file, a symbolic link, a FIFO, a device...), and
//! reading a file that comes from disk and is trusted for nothing: only a
//! regular file, never through a link, never blocking, and never more
//! bytes than a cap.

use std::fs;
use std::io::{self, Read};
use std::path::{Path, PathBuf};

#[cfg(unix)]
use libc::{ELOOP, ENOTDIR};
#[cfg(not(unix))]
const ENOTDIR: i32 = 20;
#[cfg(not(unix))]
const ELOOP: i32 = 40;

/// What a path names, as `lstat` sees it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Entry {
    Missing,
    Folder,
    File {
        len: u64,
    },
    /// A symbolic link, with what it points to; `looped` when following
    /// it never ends.
    Symlink {
        to: PathBuf,
        looped: bool,
    },
    Fifo,
    Socket,
    CharDevice,
    BlockDevice,
    /// The path cannot be looked at (a folder on the way denies access).
    Unreadable(io::ErrorKind),
}

impl Entry {
    pub(crate) fn at(path: &Path) -> Self {
        let meta = match fs::symlink_metadata(path) {
            Ok(m) => m,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Entry::Missing,
            // A path through a regular file ("notes.txt/out").
            Err(e) if e.raw_os_error() == Some(ENOTDIR) => return Entry::Missing,
            Err(e) => return Entry::Unreadable(e.kind()),
        };
        let t = meta.file_type();
        if t.is_symlink() {
            let to = fs::read_link(path).unwrap_or_default();
            let looped = fs::metadata(path).is_err_and(|e| e.raw_os_error() == Some(ELOOP));
            return Entry::Symlink { to, looped };
        }
        if t.is_dir() {
            return Entry::Folder;
        }
        if t.is_file() {
            return Entry::File { len: meta.len() };
        }
        #[cfg(unix)]
        {
            use std::os::unix::fs::FileTypeExt;
            if t.is_fifo() {
                return Entry::Fifo;
            }
            if t.is_socket() {
                return Entry::Socket;
            }
            if t.is_char_device() {
                return Entry::CharDevice;
            }
            if t.is_block_device() {
                return Entry::BlockDevice;
            }
        }
        Entry::Unreadable(io::ErrorKind::Unsupported)
    }

    /// What it is, as a phrase: "a regular file", "a symbolic link to x".
    pub(crate) fn describe(&self) -> String {
        match self {
            Entry::Missing => "missing".into(),
            Entry::Folder => "a folder".into(),
            Entry::File { .. } => "a regular file".into(),
            Entry::Symlink { looped: true, .. } => "a symbolic link loop".into(),
            Entry::Symlink { to, .. } => format!("a symbolic link to {}", to.display()),
            Entry::Fifo => "a FIFO (named pipe)".into(),
            Entry::Socket => "a socket".into(),
            Entry::CharDevice => "a character device".into(),
            Entry::BlockDevice => "a block device".into(),
            Entry::Unreadable(io::ErrorKind::PermissionDenied) => {
                "not readable (permission denied)".into()
            }
            Entry::Unreadable(k) => format!("not readable ({k})"),
        }
    }
}

/// Why a file from disk was not read.
#[derive(Debug, thiserror::Error)]
pub enum DiskError {
    #[error("{path} is missing")]
    Missing { path: String },
    /// Something other than a regular file is there.
    #[error("{path} is {what}, not a regular file")]
    NotAFile { path: String, what: String },
    #[error("{path}: permission denied")]
    Denied { path: String },
    /// Larger than such a file can honestly be.
    #[error("{path} is {size} bytes, more than the {cap} such a file can be")]
    TooLarge { path: String, size: u64, cap: u64 },
    #[error("cannot read {path}: {source}")]
    Io { path: String, source: io::Error },
}

impl DiskError {
    fn io(path: &Path, e: io::Error) -> Self {
        let path = path.display().to_string();
        match e.kind() {
            io::ErrorKind::NotFound => DiskError::Missing { path },
            io::ErrorKind::PermissionDenied => DiskError::Denied { path },
            _ => DiskError::Io { path, source: e },
        }
    }
}

/// Opens `rel` (plain names only) beneath the folder `dir` is open on,
/// one name at a time relative to the folder handle before it and none
/// of them a link (`openat` with `O_NOFOLLOW`), so that no swap of a
/// name for a link, however timed, leads outside. What was opened is the
/// caller's to check (`fstat`, through the file's metadata).
#[cfg(unix)]
pub(crate) fn open_beneath(dir: &fs::File, rel: &Path) -> io::Result<fs::File> {
    use std::os::fd::{AsRawFd, FromRawFd};
    use std::os::unix::ffi::OsStrExt;
    let names: Vec<&std::ffi::OsStr> = rel
        .components()
        .map(|c| match c {
            std::path::Component::Normal(n) => Ok(n),
            _ => Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                "not a plain relative path",
            )),
        })
        .collect::<io::Result<_>>()?;
    let mut at: Option<fs::File> = None;
    for (i, name) in names.iter().enumerate() {
        let name = std::ffi::CString::new(name.as_bytes())
            .map_err(|_| io::Error::new(io::ErrorKind::InvalidInput, "a NUL in the path"))?;
        let last = i + 1 == names.len();
        let flags = libc::O_RDONLY
            | libc::O_NOFOLLOW
            | libc::O_CLOEXEC
            | libc::O_NONBLOCK
            | if last { 0 } else { libc::O_DIRECTORY };
        let base = at.as_ref().unwrap_or(dir).as_raw_fd();
        // SAFETY: a NUL-terminated name and a descriptor that lives across the call.
        let fd = unsafe { libc::openat(base, name.as_ptr(), flags) };
        if fd < 0 {
            return Err(io::Error::last_os_error());
        }
        // SAFETY: a descriptor just opened, owned by nothing else.
        at = Some(unsafe { fs::File::from_raw_fd(fd) });
    }
    at.ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "an empty path"))
}

/// Opens `path` for reading if it is a regular file of at most `cap`
/// bytes: a link (even to a regular file), a folder, a FIFO, a socket or
/// a device is refused by name, and the open can neither follow a link
/// swapped in meanwhile nor block on a FIFO.
pub(crate) fn open_regular(path: &Path, cap: u64) -> Result<fs::File, DiskError> {
    let shown = || path.display().to_string();
    match Entry::at(path) {
        Entry::File { .. } => {}
        Entry::Missing => return Err(DiskError::Missing { path: shown() }),
        Entry::Unreadable(io::ErrorKind::PermissionDenied) => {
            return Err(DiskError::Denied { path: shown() })
        }
        other => {
            return Err(DiskError::NotAFile {
                path: shown(),
                what: other.describe(),
            })
        }
    }
    let mut options = fs::OpenOptions::new();
    options.read(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK);
    }
    let file = options.open(path).map_err(|e| DiskError::io(path, e))?;
    let meta = file.metadata().map_err(|e| DiskError::io(path, e))?;
    if !meta.is_file() {
        return Err(DiskError::NotAFile {
            path: shown(),
            what: "no longer a regular file".into(),
        });
    }
    if meta.len() > cap {
        return Err(DiskError::TooLarge {
            path: shown(),
            size: meta.len(),
            cap,
        });
    }
    Ok(file)
}

/// The bytes of a regular file of at most `cap` bytes (see [`open_regular`]).
pub(crate) fn read_capped(path: &Path, cap: u64) -> Result<Vec<u8>, DiskError> {
    let file = open_regular(path, cap)?;
    let mut bytes = Vec::new();
    file.take(cap.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(|e| DiskError::io(path, e))?;
    if bytes.len() as u64 > cap {
        return Err(DiskError::TooLarge {
            path: path.display().to_string(),
            size: bytes.len() as u64,
            cap,
        });
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entries_are_told_apart_without_following_links() {
        let dir = tempfile::tempdir().unwrap();
        let p = |n: &str| dir.path().join(n);
        fs::write(p("file"), b"abc").unwrap();
        fs::create_dir(p("folder")).unwrap();
        assert_eq!(Entry::at(&p("file")), Entry::File { len: 3 });
        assert_eq!(Entry::at(&p("folder")), Entry::Folder);
        assert_eq!(Entry::at(&p("none")), Entry::Missing);
        assert_eq!(Entry::at(&p("file").join("below")), Entry::Missing);
        #[cfg(unix)]
        {
            std::os::unix::fs::symlink(p("folder"), p("link")).unwrap();
            std::os::unix::fs::symlink(p("loop"), p("loop")).unwrap();
            assert!(matches!(
                Entry::at(&p("link")),
                Entry::Symlink { looped: false, .. }
            ));
            assert!(matches!(
                Entry::at(&p("loop")),
                Entry::Symlink { looped: true, .. }
            ));
            assert_eq!(Entry::at(Path::new("/dev/null")), Entry::CharDevice);
            let _socket = std::os::unix::net::UnixListener::bind(p("socket")).unwrap();
            assert_eq!(Entry::at(&p("socket")), Entry::Socket);
        }
    }

    #[test]
    fn only_regular_files_within_the_cap_are_read() {
        let dir = tempfile::tempdir().unwrap();
        let p = |n: &str| dir.path().join(n);
        fs::write(p("small"), b"abc").unwrap();
        assert_eq!(read_capped(&p("small"), 3).unwrap(), b"abc");
        assert!(matches!(
            read_capped(&p("small"), 2),
            Err(DiskError::TooLarge {
                size: 3,
                cap: 2,
                ..
            })
        ));
        assert!(matches!(
            read_capped(&p("none"), 9),
            Err(DiskError::Missing { .. })
        ));
        let zero = read_capped(Path::new("/dev/zero"), 1 << 30).unwrap_err();
        assert!(zero.to_string().contains("character device"), "{zero}");
        #[cfg(unix)]
        {
            std::os::unix::fs::symlink(p("small"), p("link")).unwrap();
            let e = read_capped(&p("link"), 9).unwrap_err();
            assert!(e.to_string().contains("symbolic link to"), "{e}");
            std::os::unix::fs::symlink(p("loop"), p("loop")).unwrap();
            let e = read_capped(&p("loop"), 9).unwrap_err();
            assert!(e.to_string().contains("symbolic link loop"), "{e}");
        }
    }
}
