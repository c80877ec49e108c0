//! Who may open the stack's shared memory: its owner only.
//!
//! iceoryx2 0.10 (built without its `dev_permissions` feature) creates its shared-memory segments
//! and files owner-only (0600, static configs 0400) and its directories 0750 or 0755, with one
//! exception: the global management segment (`<prefix><hash>_node.<version>.global_mgmt` in
//! `/dev/shm`, a node counter meant to be shared by every iceoryx2 process of the machine),
//! which it makes 0666 on purpose (`enable_global_access(true)`, not configurable), after it is
//! initialised and with `fchmod`, so no umask narrows it. Any local user could then write
//! into it (a bad version number there stops every node from starting). So the stack:
//!
//! 1. keeps every file under a directory of its own, [`ipc_root_dir`]
//!    (`/dev/shm/bdg-iceoryx2-<euid>/`), created 0700 and refused when it is a symbolic link or
//!    belongs to another user (a group or world bit on it is taken off). On tmpfs, not in /tmp
//!    (iceoryx2's default, often on disk): iceoryx2 fsyncs every record it writes (node
//!    details, service configs, tags), and on tmpfs an fsync never waits for a busy disk;
//! 2. names every segment with a prefix of its own, [`shared_memory_prefix`] (`bdg<euid>_`), so
//!    its management segment is not the one that other iceoryx2 programs and other users share;
//! 3. after creating a node, takes group and world access off every `/dev/shm` entry with that
//!    prefix ([`restrict_shared_memory`], `fchmod` through an `O_NOFOLLOW` descriptor) and
//!    refuses an entry that another user owns (someone squatting a name the stack will use).
//!
//! What stays open: between iceoryx2 making a *new* management segment 0666 and step 3, a few
//! microseconds once per boot (the segment outlives the processes), another user could open it
//! and keep the descriptor. An operator closes that with a private `/dev/shm` for the stack's
//! user (a mount namespace, e.g. systemd's `PrivateIPC=`/`PrivateTmp=`, or
//! `unshare --mount` with a tmpfs on /dev/shm). A umask does not help: iceoryx2 sets the final
//! mode with fchmod. Group access (a stack split over several users of one group) cannot be
//! offered: iceoryx2 makes every other file owner-only, and its only switch,
//! `dev_permissions`, makes them all world-writable.

use std::ffi::CString;
use std::os::unix::ffi::OsStrExt;
use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use iceoryx2::prelude::{Config, FileName, SemanticString};

use crate::ports::Label;

/// Where POSIX shared memory lives on Linux (what `shm_open` names map to).
pub const SHM_DIR: &str = "/dev/shm";

/// Mode bits the stack allows on what it creates beyond the owner's: none.
const FOREIGN_BITS: u32 = 0o077;

/// Why the stack refused to use a file or directory for its shared memory. `Copy`, like
/// [`crate::ports::PortError`] that carries it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum AccessError {
    /// The path belongs to another user: they could read or replace the stack's memory.
    #[error("{path} belongs to uid {owner_uid}, not to this process's uid {own_uid}: refusing to share memory with another user (remove it, or give the stack a private /dev/shm)")]
    ForeignOwner {
        /// The path.
        path: Label,
        /// Its owner.
        owner_uid: u32,
        /// This process's effective uid.
        own_uid: u32,
    },
    /// The path is a symbolic link (or not the kind of file expected there).
    #[error("{path} is a symbolic link or not a {expected}: refusing to use it")]
    WrongKind {
        /// The path.
        path: Label,
        /// What was expected there.
        expected: &'static str,
    },
    /// A system call on the path failed.
    #[error("{path}: {call} failed with errno {errno}")]
    Os {
        /// The path.
        path: Label,
        /// The call.
        call: &'static str,
        /// errno.
        errno: i32,
    },
}

/// The effective uid of this process.
fn own_uid() -> u32 {
    // SAFETY: geteuid has no preconditions and cannot fail.
    unsafe { libc::geteuid() }
}

fn label(path: &Path) -> Label {
    Label::new(&path.to_string_lossy())
}

fn os_error(path: &Path, call: &'static str, error: &std::io::Error) -> AccessError {
    AccessError::Os {
        path: label(path),
        call,
        errno: error.raw_os_error().unwrap_or(0),
    }
}

/// The directory holding every iceoryx2 file of the stack (node and service records, locks).
pub fn ipc_root_dir() -> &'static Path {
    static ROOT: OnceLock<PathBuf> = OnceLock::new();
    ROOT.get_or_init(|| PathBuf::from(format!("{SHM_DIR}/bdg-iceoryx2-{}/", own_uid())))
}

/// The prefix of every shared-memory segment name of the stack (`/dev/shm/<prefix>...`).
pub fn shared_memory_prefix() -> &'static str {
    static PREFIX: OnceLock<String> = OnceLock::new();
    PREFIX.get_or_init(|| format!("bdg{}_", own_uid()))
}

/// The iceoryx2 configuration every node of the stack is created with: iceoryx2's defaults
/// (not a config file found on the machine, so every process agrees) with the stack's own
/// root directory and segment prefix.
pub fn ipc_config() -> &'static Config {
    static CONFIG: OnceLock<Config> = OnceLock::new();
    CONFIG.get_or_init(|| {
        let mut config = Config::default();
        // Both are ASCII without separators, well inside iceoryx2's length limits.
        let root = iceoryx2::prelude::Path::new(ipc_root_dir().as_os_str().as_bytes())
            .expect("the stack's iceoryx2 root is a valid path");
        config.global.set_root_path(&root);
        config.global.prefix = FileName::new(shared_memory_prefix().as_bytes())
            .expect("the stack's segment prefix is a valid file name");
        config
    })
}

/// Create `dir` with mode 0700, or check the existing one: a real directory of this user, with
/// any group or world bit taken off.
pub fn prepare_private_dir(dir: &Path) -> Result<(), AccessError> {
    match std::fs::DirBuilder::new().mode(0o700).create(dir) {
        Ok(()) => {}
        Err(error) if error.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(error) => return Err(os_error(dir, "mkdir", &error)),
    }
    let meta = std::fs::symlink_metadata(dir).map_err(|error| os_error(dir, "lstat", &error))?;
    if !meta.file_type().is_dir() {
        return Err(AccessError::WrongKind {
            path: label(dir),
            expected: "directory",
        });
    }
    let own = own_uid();
    if meta.uid() != own {
        return Err(AccessError::ForeignOwner {
            path: label(dir),
            owner_uid: meta.uid(),
            own_uid: own,
        });
    }
    // Ours, and its parent (/dev/shm) is sticky: nobody else can swap it between lstat and
    // chmod.
    if meta.mode() & FOREIGN_BITS != 0 {
        std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700))
            .map_err(|error| os_error(dir, "chmod", &error))?;
    }
    Ok(())
}

/// Take group and world access off every entry of `shm_dir` whose name starts with `prefix`,
/// refusing one that another user owns or that is not a regular file. Returns how many entries
/// it narrowed. Entries that vanish meanwhile, or that another process of this user is still
/// initialising (write-only, so not yet readable), are left to that process.
pub fn restrict_shared_memory(shm_dir: &Path, prefix: &str) -> Result<usize, AccessError> {
    let entries =
        std::fs::read_dir(shm_dir).map_err(|error| os_error(shm_dir, "opendir", &error))?;
    let mut narrowed = 0;
    for entry in entries.flatten() {
        if !entry.file_name().as_bytes().starts_with(prefix.as_bytes()) {
            continue;
        }
        if restrict_one(&entry.path())? {
            narrowed += 1;
        }
    }
    Ok(narrowed)
}

/// Narrow one shared-memory file to its owner; true when its mode changed.
fn restrict_one(path: &Path) -> Result<bool, AccessError> {
    let Ok(c_path) = CString::new(path.as_os_str().as_bytes()) else {
        return Ok(false);
    };
    // SAFETY: a valid NUL-terminated path; O_NOFOLLOW refuses a symbolic link, O_NONBLOCK keeps
    // a FIFO planted there from blocking us.
    let fd = unsafe {
        libc::open(
            c_path.as_ptr(),
            libc::O_RDONLY | libc::O_NOFOLLOW | libc::O_NONBLOCK | libc::O_CLOEXEC,
        )
    };
    if fd < 0 {
        let error = std::io::Error::last_os_error();
        return match error.raw_os_error() {
            Some(libc::ENOENT) | Some(libc::EACCES) => Ok(false),
            Some(libc::ELOOP) => Err(AccessError::WrongKind {
                path: label(path),
                expected: "regular file",
            }),
            _ => Err(os_error(path, "open", &error)),
        };
    }
    let result = restrict_fd(fd, path);
    // SAFETY: fd is ours and closed once.
    unsafe { libc::close(fd) };
    result
}

fn restrict_fd(fd: libc::c_int, path: &Path) -> Result<bool, AccessError> {
    // SAFETY: fd is an open descriptor; stat is plain old data filled by the kernel.
    let mut stat: libc::stat = unsafe { core::mem::zeroed() };
    // SAFETY: as above.
    if unsafe { libc::fstat(fd, &mut stat) } != 0 {
        return Err(os_error(path, "fstat", &std::io::Error::last_os_error()));
    }
    if stat.st_mode & libc::S_IFMT != libc::S_IFREG {
        return Err(AccessError::WrongKind {
            path: label(path),
            expected: "regular file",
        });
    }
    let own = own_uid();
    if stat.st_uid != own {
        return Err(AccessError::ForeignOwner {
            path: label(path),
            owner_uid: stat.st_uid,
            own_uid: own,
        });
    }
    let mode = stat.st_mode & 0o7777;
    if mode & FOREIGN_BITS == 0 {
        return Ok(false);
    }
    // SAFETY: fd is open; the mode keeps only the owner's bits.
    if unsafe { libc::fchmod(fd, mode & !FOREIGN_BITS) } != 0 {
        return Err(os_error(path, "fchmod", &std::io::Error::last_os_error()));
    }
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("bdg-access-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    fn mode(path: &Path) -> u32 {
        std::fs::symlink_metadata(path).expect("stat").mode() & 0o7777
    }

    #[test]
    fn a_private_dir_is_created_0700_and_an_open_one_is_narrowed() {
        let dir = scratch("dir");
        prepare_private_dir(&dir).expect("created");
        assert_eq!(mode(&dir), 0o700);
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o777)).expect("chmod");
        prepare_private_dir(&dir).expect("narrowed");
        assert_eq!(mode(&dir), 0o700);
        std::fs::remove_dir_all(&dir).expect("clean up");
    }

    #[test]
    fn a_symlink_or_a_file_is_refused_as_the_private_dir() {
        let dir = scratch("link");
        std::fs::create_dir_all(&dir).expect("dir");
        let target = dir.join("target");
        std::fs::create_dir(&target).expect("target");
        let link = dir.join("link");
        std::os::unix::fs::symlink(&target, &link).expect("symlink");
        assert!(matches!(
            prepare_private_dir(&link),
            Err(AccessError::WrongKind { .. })
        ));
        let file = dir.join("file");
        std::fs::write(&file, b"x").expect("file");
        assert!(matches!(
            prepare_private_dir(&file),
            Err(AccessError::WrongKind { .. })
        ));
        std::fs::remove_dir_all(&dir).expect("clean up");
    }

    #[test]
    fn only_entries_with_the_prefix_are_narrowed_and_symlinks_are_refused() {
        let dir = scratch("shm");
        std::fs::create_dir_all(&dir).expect("dir");
        let ours = dir.join("pfx_segment");
        let theirs = dir.join("other_segment");
        for path in [&ours, &theirs] {
            std::fs::write(path, b"x").expect("file");
            std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o666)).expect("chmod");
        }
        assert_eq!(restrict_shared_memory(&dir, "pfx_"), Ok(1));
        assert_eq!(mode(&ours), 0o600);
        assert_eq!(
            mode(&theirs),
            0o666,
            "a name without the prefix is not ours"
        );
        assert_eq!(restrict_shared_memory(&dir, "pfx_"), Ok(0), "nothing left");

        std::os::unix::fs::symlink(&theirs, dir.join("pfx_link")).expect("symlink");
        assert!(matches!(
            restrict_shared_memory(&dir, "pfx_"),
            Err(AccessError::WrongKind { .. })
        ));
        assert_eq!(mode(&theirs), 0o666, "the link's target is not touched");
        std::fs::remove_dir_all(&dir).expect("clean up");
    }

    #[test]
    fn an_entry_of_another_user_is_refused_when_root_can_make_one() {
        if own_uid() != 0 {
            eprintln!(
                "NOTICE: not root: cannot make a file of another user; the foreign-owner \
                 refusal is not exercised here"
            );
            return;
        }
        let dir = scratch("foreign");
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("pfx_squatted");
        std::fs::write(&path, b"x").expect("file");
        std::os::unix::fs::chown(&path, Some(65534), None).expect("chown to nobody");
        let error = restrict_shared_memory(&dir, "pfx_").expect_err("refused");
        assert!(
            matches!(
                error,
                AccessError::ForeignOwner {
                    owner_uid: 65534,
                    ..
                }
            ),
            "{error}"
        );
        std::os::unix::fs::chown(&dir, Some(65534), None).expect("chown dir");
        assert!(matches!(
            prepare_private_dir(&dir),
            Err(AccessError::ForeignOwner { .. })
        ));
        std::fs::remove_dir_all(&dir).expect("clean up");
    }
}
