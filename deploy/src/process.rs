//! The child processes of a flight: how a role is started (its sibling binary when built from
//! the same sources, else this `mrfa` binary's hidden role subcommand), readiness as the child
//! prints it, and stopping them all.

use anyhow::{Context, Result};
use serde::Serialize;
use std::{
    io::{BufRead, BufReader},
    os::unix::process::CommandExt,
    path::{Path, PathBuf},
    process::{Child, Command, Stdio},
    sync::mpsc,
    time::{Duration, Instant},
};

/// One child process.
#[derive(Debug, Clone, Serialize)]
pub struct ProcessInfo {
    /// "plant-sim" or "module-agent".
    pub role: String,
    /// Module id (agents).
    pub module_id: Option<u16>,
    /// OS process id.
    pub pid: u32,
    /// What real-time scheduling it was granted (`--realtime`), as it reported it.
    pub realtime: Option<String>,
}

/// A started child.
pub struct Running {
    /// What it is.
    pub info: ProcessInfo,
    /// The process.
    pub child: Child,
    /// Reaped.
    pub exited: bool,
}

/// The directory of this executable: where `plant-sim` and `module-agent` are built.
fn exe_dir() -> Result<PathBuf> {
    Ok(std::env::current_exe()?.parent().context("executable has no folder")?.to_path_buf())
}

/// True when the `role` binary at `path` was built from the same sources as this launcher's
/// copy of that role (build-support/build_id.rs: the ids are computed over the same crates).
fn same_build(path: &Path, role: &str) -> bool {
    let expected = if role == "plant-sim" { env!("MRFA_PLANT_BUILD_ID") } else { env!("MRFA_AGENT_BUILD_ID") };
    Command::new(path).arg("--build-id").output().is_ok_and(|o| o.status.success() && String::from_utf8_lossy(&o.stdout).trim() == expected)
}

/// How a role's process is started.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub enum Launch {
    /// The sibling `plant-sim` / `module-agent` binary (built from the same sources).
    Binary(PathBuf),
    /// This `mrfa` binary's hidden role subcommand: the same library code in its own process,
    /// used when the sibling binaries are missing or stale (e.g. after `cargo run --release`,
    /// which builds only `mrfa`).
    SelfExec(PathBuf),
}

/// How `role` (`plant-sim` or `module-agent`) will be started.
pub fn launch_of(role: &str) -> Result<Launch> {
    let sibling = exe_dir()?.join(role);
    if sibling.is_file() && same_build(&sibling, role) {
        return Ok(Launch::Binary(sibling));
    }
    Ok(Launch::SelfExec(std::env::current_exe()?))
}

/// The command for `role` under `launch`.
pub fn role_command(launch: &Launch, role: &str) -> Command {
    match launch {
        Launch::Binary(p) => Command::new(p),
        Launch::SelfExec(me) => {
            let mut c = Command::new(me);
            c.arg(if role == "plant-sim" { "plant-sim" } else { "agent" });
            c
        }
    }
}

/// A child is ready: its pid and the real-time grant it printed (`realtime: …`) before `ready`.
pub type Ready = (u32, Option<String>);

/// Spawns one child with its stderr to `log`; `ready` receives its pid (and its real-time
/// grant) when it prints `ready`.
pub fn spawn(mut cmd: Command, info_role: &str, module_id: Option<u16>, log: &Path, ready: mpsc::Sender<Ready>) -> Result<Running> {
    let stderr = std::fs::File::create(log).with_context(|| format!("failed to create {}", log.display()))?;
    cmd.stdin(Stdio::null()).stdout(Stdio::piped()).stderr(stderr);
    // If the launcher dies (even by SIGKILL), the kernel stops its children.
    unsafe {
        cmd.pre_exec(|| nix::sys::prctl::set_pdeathsig(nix::sys::signal::Signal::SIGTERM).map_err(std::io::Error::other));
    }
    let mut child = cmd.spawn().with_context(|| format!("failed to start {info_role}"))?;
    let pid = child.id();
    let stdout = child.stdout.take().expect("piped");
    std::thread::spawn(move || {
        let mut realtime = None;
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if let Some(grant) = line.strip_prefix("realtime: ") {
                realtime = Some(grant.trim().to_string());
            }
            if line.trim() == "ready" {
                let _ = ready.send((pid, realtime.take()));
            }
        }
    });
    Ok(Running { info: ProcessInfo { role: info_role.into(), module_id, pid, realtime: None }, child, exited: false })
}

/// Sends `sig` to `pid` (gone already: nothing).
pub fn signal(pid: u32, sig: nix::sys::signal::Signal) {
    let _ = nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid as i32), sig);
}

/// SIGTERM, then SIGKILL after 3 s, for every child.
pub fn stop_all(children: &mut [Running]) {
    use nix::sys::signal::Signal;
    for c in children.iter().filter(|c| !c.exited) {
        signal(c.info.pid, Signal::SIGTERM);
    }
    let deadline = Instant::now() + Duration::from_secs(3);
    for c in children.iter_mut().filter(|c| !c.exited) {
        loop {
            match c.child.try_wait() {
                Ok(Some(_)) => break,
                _ if Instant::now() >= deadline => {
                    let _ = c.child.kill();
                    let _ = c.child.wait();
                    break;
                }
                _ => std::thread::sleep(Duration::from_millis(5)),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_launcher_expects_the_build_ids_the_roles_print() {
        assert_eq!(env!("MRFA_AGENT_BUILD_ID"), module_agent::cli::BUILD_ID);
        assert_eq!(env!("MRFA_PLANT_BUILD_ID"), plant_sim::cli::BUILD_ID);
    }
}
