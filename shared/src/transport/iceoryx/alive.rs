//! Which agents of a namespace are alive, on one host: a token file per agent, read-locked (an
//! open-file-description lock) for the life of its process.
//!
//! Why not iceoryx2's node list: `Node::list` opens every node's monitor, reads its details file,
//! formats the whole `Config` with `{:?}` and parses TOML, per node and per call (iceoryx2 0.10
//! `get_node_details`) — at 64 modules thousands of allocations and over a hundred file reads a
//! question, asked by every agent whose leader is late, so the further the machine falls behind
//! the more it asks. The kernel drops an OFD lock when the last descriptor of its open file
//! closes, on SIGKILL too: the signal iceoryx2's own node monitor rests on (a file lock), read
//! here with one `F_OFD_GETLK`, which takes nothing, so a question never blocks an agent that
//! is starting. A question is `openat` + `fcntl` + `close` with nothing allocated.
//!
//! Token files are never removed while in use: a restarted agent (or a stopped one's successor)
//! shares its predecessor's file. [`remove_unheld`] clears a finished namespace's tokens.

use super::TransportError;
use nix::{
    errno::Errno,
    fcntl::{FcntlArg, OFlag, fcntl, openat},
    sys::stat::Mode,
};
use std::{
    io::Write,
    os::fd::{AsFd, OwnedFd},
    path::{Path, PathBuf},
};

/// The folder of the token files, beside iceoryx2's own under its root path.
pub(crate) fn dir(root: &Path) -> PathBuf {
    root.join("mrfa-alive")
}

/// An agent's token, held until dropped (or the process ends).
pub(crate) struct Token {
    _file: OwnedFd,
}

/// Answers which agents hold their token.
pub(crate) struct Alive {
    /// The folder, open: every question is relative to it (`openat`, no path built).
    dir: OwnedFd,
    /// Its path, for listing it ([`Alive::holders`]).
    dir_path: PathBuf,
    prefix: String,
}

/// A whole-file lock request of `kind` (F_RDLCK, F_WRLCK) for the OFD commands (l_pid must be 0).
fn whole_file(kind: libc::c_int) -> libc::flock {
    // SAFETY: flock is plain data; all-zero is a valid value (whence SEEK_SET, the whole file).
    let mut l: libc::flock = unsafe { std::mem::zeroed() };
    l.l_type = kind as libc::c_short;
    l
}

/// The token's file name, `{prefix}agent-{id}.alive`, in `buf` (no allocation).
fn name_of<'b>(prefix: &str, id: u16, buf: &'b mut [u8; 64]) -> &'b [u8] {
    let mut w = &mut buf[..];
    // 8 + 1 hex digits of prefix, "agent-", 5 digits, ".alive": under 64 bytes.
    write!(w, "{prefix}agent-{id}.alive").expect("token name fits its buffer");
    let left = w.len();
    &buf[..64 - left]
}

fn open_dir(dir: &Path) -> Result<OwnedFd, TransportError> {
    let err =
        |e: &dyn std::fmt::Display| TransportError::Open { what: format!("liveness folder {}", dir.display()), reason: e.to_string() };
    std::fs::create_dir_all(dir).map_err(|e| err(&e))?;
    nix::fcntl::open(dir, OFlag::O_RDONLY | OFlag::O_DIRECTORY | OFlag::O_CLOEXEC, Mode::empty()).map_err(|e| err(&e))
}

impl Alive {
    /// The tokens of the namespace whose file prefix is `prefix`, in `dir`.
    pub(crate) fn new(dir: &Path, prefix: &str) -> Result<Self, TransportError> {
        Ok(Self { dir: open_dir(dir)?, dir_path: dir.to_path_buf(), prefix: prefix.to_string() })
    }

    /// Takes agent `id`'s token: creates its file if need be and read-locks it. Several holders
    /// may share it (a restarted agent beside its stopped predecessor).
    pub(crate) fn take(&self, id: u16) -> Result<Token, TransportError> {
        let mut buf = [0u8; 64];
        let name = name_of(&self.prefix, id, &mut buf);
        let err =
            |e: Errno| TransportError::Open { what: format!("liveness token {}", String::from_utf8_lossy(name)), reason: e.to_string() };
        let file = openat(self.dir.as_fd(), name, OFlag::O_RDWR | OFlag::O_CREAT | OFlag::O_CLOEXEC, Mode::from_bits_truncate(0o644))
            .map_err(err)?;
        fcntl(&file, FcntlArg::F_OFD_SETLK(&whole_file(libc::F_RDLCK))).map_err(err)?;
        Ok(Token { _file: file })
    }

    /// Whether agent `id` holds its token (None: the question failed).
    pub(crate) fn holds(&self, id: u16) -> Option<bool> {
        let mut buf = [0u8; 64];
        let name = name_of(&self.prefix, id, &mut buf);
        let file = match openat(self.dir.as_fd(), name, OFlag::O_RDONLY | OFlag::O_CLOEXEC, Mode::empty()) {
            Ok(f) => f,
            Err(Errno::ENOENT) => return Some(false),
            Err(_) => return None,
        };
        held(&file)
    }

    /// Agents that hold their token, ascending.
    pub(crate) fn holders(&self) -> Option<Vec<u16>> {
        let prefix = format!("{}agent-", self.prefix);
        let mut ids: Vec<u16> = std::fs::read_dir(&self.dir_path)
            .ok()?
            .flatten()
            .filter_map(|e| e.file_name().to_str()?.strip_prefix(&prefix)?.strip_suffix(".alive")?.parse().ok())
            .collect();
        ids.retain(|id| self.holds(*id) == Some(true));
        ids.sort_unstable();
        Some(ids)
    }
}

/// Whether some open file holds a lock on `file` that a write lock would conflict with.
fn held(file: &OwnedFd) -> Option<bool> {
    let mut probe = whole_file(libc::F_WRLCK);
    fcntl(file, FcntlArg::F_OFD_GETLK(&mut probe)).ok()?;
    Some(probe.l_type != libc::F_UNLCK as libc::c_short)
}

/// Removes the namespace's token files that nobody holds; returns how many.
pub(crate) fn remove_unheld(dir: &Path, prefix: &str) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else { return 0 };
    let mut removed = 0;
    for e in entries.flatten() {
        if !e.file_name().to_string_lossy().starts_with(prefix) {
            continue;
        }
        let unheld = std::fs::File::open(e.path()).ok().and_then(|f| held(&OwnedFd::from(f))) == Some(false);
        if unheld && std::fs::remove_file(e.path()).is_ok() {
            removed += 1;
        }
    }
    // The folder stays, as iceoryx2's own do: removed when empty, it could vanish between a
    // starting agent's opening it and its creating its token there (parallel runs of other
    // namespaces clean up at any time).
    removed
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Serialises these tests: a child spawned by one inherits the others' token descriptors
    /// between its fork and its exec (O_CLOEXEC closes them only at the exec), and holds their
    /// locks for as long (1 failure in 4 runs before).
    static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

    fn scratch(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("mrfa-alive-test-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn a_token_reads_alive_while_held_and_dead_once_dropped() {
        let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
        let d = scratch("held");
        let alive = Alive::new(&d, "mrfa00000001_").unwrap();
        assert_eq!(alive.holds(3), Some(false), "never taken");
        let token = alive.take(3).unwrap();
        // A second open file of the same process is another holder for the kernel.
        assert_eq!(Alive::new(&d, "mrfa00000001_").unwrap().holds(3), Some(true));
        assert_eq!(alive.holders(), Some(vec![3]));
        assert_eq!(alive.holds(4), Some(false), "another agent");
        assert_eq!(Alive::new(&d, "mrfa00000002_").unwrap().holds(3), Some(false), "another namespace");
        drop(token);
        assert_eq!(alive.holds(3), Some(false), "released with its file");
        assert_eq!(alive.holders(), Some(vec![]));
        assert_eq!(remove_unheld(&d, "mrfa00000001_"), 1);
        assert!(d.exists(), "the folder stays for the namespaces that may still use it");
        std::fs::remove_dir(&d).unwrap();
    }

    #[test]
    fn holders_share_a_token_and_an_unheld_sweep_spares_it() {
        let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
        let d = scratch("shared");
        let alive = Alive::new(&d, "mrfa00000003_").unwrap();
        let (a, b) = (alive.take(7).unwrap(), alive.take(7).unwrap());
        drop(a);
        assert_eq!(alive.holds(7), Some(true), "the second holder keeps it alive");
        assert_eq!(remove_unheld(&d, "mrfa00000003_"), 0, "a held token is not removed");
        assert_eq!(alive.holds(7), Some(true));
        drop(b);
        assert_eq!(remove_unheld(&d, "mrfa00000003_"), 1);
        std::fs::remove_dir(&d).unwrap();
    }

    /// Kills the child when dropped, also when the test fails.
    struct Child(std::process::Child);
    impl Drop for Child {
        fn drop(&mut self) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }

    #[test]
    fn a_killed_holder_reads_dead() {
        const CHILD: &str = "MRFA_ALIVE_TEST_CHILD";
        if let Some(d) = std::env::var_os(CHILD) {
            // The child: this test binary run again for this test alone. It takes the token,
            // says so, and waits to be killed.
            let _token = Alive::new(Path::new(&d), "mrfa00000004_").unwrap().take(9).unwrap();
            println!("MRFA-TOKEN-HELD");
            std::thread::sleep(std::time::Duration::from_secs(60));
            return;
        }
        let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
        let d = scratch("killed");
        let alive = Alive::new(&d, "mrfa00000004_").unwrap();
        let mut child = Child(
            std::process::Command::new(std::env::current_exe().unwrap())
                .args(["--exact", "transport::iceoryx::alive::tests::a_killed_holder_reads_dead", "--nocapture", "--test-threads=1"])
                .env(CHILD, &d)
                .stdout(std::process::Stdio::piped())
                .spawn()
                .unwrap(),
        );
        let mut line = String::new();
        let out = child.0.stdout.take().unwrap();
        let mut out = std::io::BufReader::new(out);
        while !line.contains("MRFA-TOKEN-HELD") {
            line.clear();
            assert!(std::io::BufRead::read_line(&mut out, &mut line).unwrap() > 0, "the child ended before taking its token");
        }
        assert_eq!(alive.holds(9), Some(true), "the child holds its token");
        child.0.kill().unwrap();
        child.0.wait().unwrap();
        assert_eq!(alive.holds(9), Some(false), "the kernel released the killed child's lock");
        assert_eq!(remove_unheld(&d, "mrfa00000004_"), 1);
        std::fs::remove_dir(&d).unwrap();
    }
}
