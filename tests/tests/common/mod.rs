//! Helpers shared by the multi-process tests: real binaries, unique names, watchdogs, and
//! the check that nothing is left behind.
#![allow(dead_code)]

use mrfa_shared::transport::iceoryx;
use serde_json::Value;
use std::{
    os::unix::process::CommandExt,
    path::PathBuf,
    process::{Child, Command, Stdio},
    sync::{Mutex, atomic::AtomicUsize},
    time::{Duration, Instant},
};

/// Real-time runs share two cores: one distributed test at a time keeps them honest.
static SERIAL: Mutex<()> = Mutex::new(());
static COUNTER: AtomicUsize = AtomicUsize::new(0);

/// Defines a test per transport: `name::iceoryx2` and `name::zenoh`, the body getting the
/// transport's name as `t` (`--transport t`).
#[macro_export]
macro_rules! on_each_transport {
    ($(#[$m:meta])* fn $name:ident($t:ident) $body:block) => {
        mod $name {
            #[allow(unused_imports)]
            use super::*;
            $(#[$m])*
            fn run($t: &str) $body
            #[test]
            fn iceoryx2() {
                run("iceoryx2")
            }
            #[test]
            fn zenoh() {
                run("zenoh")
            }
        }
    };
    // The Zenoh variant exists but is ignored, with the reason (run with --ignored).
    (ignore_zenoh = $why:literal, fn $name:ident($t:ident) $body:block) => {
        mod $name {
            #[allow(unused_imports)]
            use super::*;
            fn run($t: &str) $body
            #[test]
            fn iceoryx2() {
                run("iceoryx2")
            }
            #[test]
            #[ignore = $why]
            fn zenoh() {
                run("zenoh")
            }
        }
    };
}

pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    exe.parent().unwrap().parent().unwrap().join(name)
}

pub fn unique(tag: &str) -> String {
    format!("t-{tag}-{}-{}", std::process::id(), COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed))
}

/// A run folder removed on drop (unless the test failed, to keep the logs).
pub struct RunDir(pub PathBuf);
impl RunDir {
    /// A fresh folder for `name`.
    pub fn new(name: &str) -> Self {
        let p = std::env::temp_dir().join(format!("mrfa-dist-{name}"));
        let _ = std::fs::remove_dir_all(&p);
        Self(p)
    }
}
impl Drop for RunDir {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// The process group a test started (a launcher or router and everything it spawned: they
/// inherit its group). When the test fails, dropping it kills exactly that group and removes
/// the instance's shared memory; a test that passes has asserted that nothing is left.
pub struct Group {
    pgid: i32,
    instance: String,
}

impl Drop for Group {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            return;
        }
        let group = nix::unistd::Pid::from_raw(self.pgid);
        let _ = nix::sys::signal::killpg(group, nix::sys::signal::Signal::SIGKILL);
        // Reap the leader (our child) so that the group empties, then wait for the rest.
        let deadline = Instant::now() + Duration::from_secs(5);
        while Instant::now() < deadline {
            let _ = nix::sys::wait::waitpid(group, Some(nix::sys::wait::WaitPidFlag::WNOHANG));
            if nix::sys::signal::killpg(group, None).is_err() {
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = iceoryx::remove_namespace(&self.instance);
    }
}

/// Spawns `cmd` as the leader of a new process group; the [`Group`] cleans it up if the test
/// fails (`instance`: the array whose shared memory goes with it).
pub fn spawn_group(cmd: &mut Command, instance: &str) -> (Child, Group) {
    let child = cmd.process_group(0).spawn().unwrap();
    let group = Group { pgid: child.id() as i32, instance: instance.to_string() };
    (child, group)
}

/// Processes whose command line names this instance (roles: `--instance NAME`; the flight
/// recorder: `record NAME`; the live view: `view NAME`).
pub fn processes_of(instance: &str) -> Vec<u32> {
    let needles = [format!("--instance\0{instance}\0"), format!("\0record\0{instance}\0"), format!("\0view\0{instance}\0")];
    let mut pids = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
        if let Ok(cmd) = std::fs::read(e.path().join("cmdline"))
            && needles.iter().any(|n| String::from_utf8_lossy(&cmd).contains(n.as_str()))
        {
            pids.push(pid);
        }
    }
    pids
}

pub fn send(pid: u32, sig: nix::sys::signal::Signal) {
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid as i32), sig).unwrap_or_else(|e| panic!("signal {sig} to {pid}: {e}"));
}

pub fn assert_nothing_left(instance: &str) {
    assert!(processes_of(instance).is_empty(), "processes of {instance} still running: {:?}", processes_of(instance));
    assert!(iceoryx::live_nodes(instance).unwrap().is_empty(), "live iceoryx2 nodes in {instance}");
    assert!(iceoryx::namespace_files(instance).is_empty(), "shared memory left: {:?}", iceoryx::namespace_files(instance));
}

/// Waits for a child with a watchdog; on timeout kills it and fails the test (the test's
/// [`Group`] then kills the rest of its process group).
pub fn wait_with_watchdog(mut child: Child, instance: &str, limit: Duration) -> std::process::Output {
    let deadline = Instant::now() + limit;
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if Instant::now() > deadline {
            // First as a user stops it (SIGTERM: a launcher ends the flight and writes its
            // events.jsonl and summary, left in the run folder for the post-mortem), then for
            // good. Its process group (children spawned by [`spawn_group`] lead one): the
            // [`Group`] guard of the test kills it and removes the shared memory as the panic
            // unwinds.
            let pid = nix::unistd::Pid::from_raw(child.id() as i32);
            let _ = nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM);
            let stop_by = Instant::now() + Duration::from_secs(15);
            while Instant::now() < stop_by && child.try_wait().unwrap().is_none() {
                std::thread::sleep(Duration::from_millis(50));
            }
            let _ = child.kill();
            panic!("watchdog: {instance} still running after {limit:?} (SIGTERM, then SIGKILL); its stderr ended:\n{}", stderr_tail(child));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The last lines a killed child wrote to its piped stderr, waited for at most 5 s (a process
/// it started may still hold the pipe open until the test's [`Group`] guard kills it).
fn stderr_tail(child: Child) -> String {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(child.wait_with_output().map(|o| String::from_utf8_lossy(&o.stderr).into_owned()));
    });
    match rx.recv_timeout(Duration::from_secs(5)) {
        Ok(Ok(text)) => {
            let lines: Vec<&str> = text.lines().collect();
            lines[lines.len().saturating_sub(40)..].join("\n")
        }
        Ok(Err(e)) => format!("(not read: {e})"),
        Err(_) => "(not read within 5 s: the pipe is still held open)".into(),
    }
}

/// `mrfa fly ARGS --transport t`.
pub fn fly_on(t: &str, args: &[&str], instance: &str, out: &RunDir) -> Value {
    let mut all = args.to_vec();
    all.extend(["--transport", t]);
    fly(&all, instance, out)
}

pub fn fly(args: &[&str], instance: &str, out: &RunDir) -> Value {
    let mut cmd = Command::new(bin("mrfa"));
    cmd.arg("fly").args(args).args(["--name", instance, "--json", "--out"]).arg(&out.0).stdout(Stdio::piped()).stderr(Stdio::piped());
    let (child, _group) = spawn_group(&mut cmd, instance);
    let o = wait_with_watchdog(child, instance, Duration::from_secs(180));
    assert!(o.status.success(), "mrfa fly {args:?} failed: {}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("summary is not JSON ({e}): {}", String::from_utf8_lossy(&o.stdout)))
}

pub fn f(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

pub fn assert_flew(s: &Value, leader: u64, what: &str) {
    assert_eq!(s["crashed"], false, "{what}: crashed: {}", s["crash_reason"]);
    for k in ["S1", "S2", "S3", "S4"] {
        assert_eq!(s["invariants"][k], true, "{what}: {k} broken: {}", s["invariants"]["violations"]);
    }
    assert_eq!(s["elections"][0]["leader"].as_u64(), Some(leader), "{what}: first leader");
    let e = &s["tracking"]["max_abs_error"];
    assert!(f(&e["z"]) <= 0.01, "{what}: altitude error {} m", e["z"]);
    assert!(f(&e["psi"]).to_degrees() <= 1.0, "{what}: yaw error {} rad", e["psi"]);
    assert!(f(&e["phi"]).to_degrees() <= 1.0 && f(&e["theta"]).to_degrees() <= 1.0, "{what}: attitude {e}");
    let agents = s["processes"].as_array().unwrap().iter().filter(|p| p["role"] == "module-agent").count();
    assert!(agents >= 6, "{what}: {agents} agent processes");
    assert!(s["processes"].as_array().unwrap().iter().all(|p| p["pid"].as_u64().unwrap() > 0));
    for p in s["processes"].as_array().unwrap() {
        let rt = p["realtime"].as_str().unwrap_or_else(|| panic!("{what}: no realtime grant recorded for {p}"));
        assert!(rt.starts_with("SCHED_FIFO ") || rt.starts_with("normal scheduling ("), "{what}: realtime {rt:?}");
    }
}

/// The arguments tools (`mrfa status | echo | kill …`) need to reach an array started by
/// [`start_up`] on transport `t`.
pub struct Up {
    pub child: Child,
    pub tool_args: Vec<String>,
    /// The Zenoh mesh's port range, reserved while the test runs.
    pub ports: Option<mrfa_shared::transport::ports::ReservedPorts>,
    /// The launcher's process group, killed if the test fails.
    pub group: Group,
}

/// Starts `mrfa up mrfa-1` as `instance` over transport `t` (Zenoh: a loopback mesh on a free
/// port range); returns once `mrfa status` answers that a leader is commanding.
pub fn start_up(t: &str, instance: &str, out: &RunDir) -> Up {
    let mut up_args = vec!["--transport".to_string(), t.to_string()];
    let mut tool_args = up_args.clone();
    let mut ports = None;
    if t == "zenoh" {
        let reserved = mrfa_shared::transport::ports::reserve_loopback_range(mrfa_shared::transport::ports::MESH_PORTS).unwrap();
        let port = reserved.base;
        ports = Some(reserved);
        up_args.extend(["--zenoh-listen".into(), format!("tcp/127.0.0.1:{port}")]);
        tool_args.extend(["--zenoh-connect".into(), format!("tcp/127.0.0.1:{port}")]);
    }
    let mut cmd = Command::new(bin("mrfa"));
    cmd.args(["up", "mrfa-1", "--name", instance, "--out"]).arg(&out.0).args(&up_args).stdout(Stdio::piped()).stderr(Stdio::piped());
    let (child, group) = spawn_group(&mut cmd, instance);
    let up = Up { child, tool_args, ports, group };
    wait_until_commanding(instance, &up.tool_args, Duration::from_secs(30));
    up
}

/// Polls `mrfa status INSTANCE --json` until it answers that a leader is commanding (a command
/// of a tick has been seen), at most `limit`; returns that answer.
pub fn wait_until_commanding(instance: &str, tool_args: &[String], limit: Duration) -> serde_json::Value {
    wait_for_status(instance, tool_args, limit, "a leader commanding", |_, _, _| true)
}

/// Polls `mrfa status INSTANCE --json` until a leader commands and `until(leader, tick, status)` holds,
/// at most `limit` (`what` names the condition in the failure); returns that answer.
pub fn wait_for_status(
    instance: &str,
    tool_args: &[String],
    limit: Duration,
    what: &str,
    until: impl Fn(u64, u64, &serde_json::Value) -> bool,
) -> serde_json::Value {
    let deadline = Instant::now() + limit;
    loop {
        let o = Command::new(bin("mrfa")).args(["status", instance, "--json"]).args(tool_args).output().unwrap();
        if o.status.success()
            && let Ok(st) = serde_json::from_slice::<serde_json::Value>(&o.stdout)
            && let (Some(leader), Some(tick)) = (st["leader"].as_u64(), st["tick"].as_u64())
            && leader > 0
            && until(leader, tick, &st)
        {
            return st;
        }
        let last = format!("{} {}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
        assert!(Instant::now() < deadline, "mrfa up {instance}: not {what} within {limit:?}; last status: {last}");
        std::thread::sleep(Duration::from_millis(100));
    }
}
