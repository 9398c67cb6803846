//! `mrfa fly --hosts FILE`: where each process of a flight runs and how it reaches Zenoh, for
//! multi-host layouts (network namespaces in the tests, `ssh host` on real computers).
//!
//! ```toml
//! [plant]
//! exec = ["ip", "netns", "exec", "plant-host"]          # command prefix (optional)
//! transport = ["--transport", "zenoh", "--zenoh-config", "client.json5"]
//! [[hosts]]
//! modules = [4, 1]
//! exec = ["ip", "netns", "exec", "host-1"]
//! transport = ["--transport", "zenoh", "--zenoh-set", "transport/link/tls/connect_certificate=\"/tls/module-{id}.pem\""]
//! ```
//! `transport` replaces the flight's transport arguments for that process; `{id}` is the module.
//! A host may name the commands that cut it off the network and bring it back (`cut`, `heal`:
//! e.g. `["ssh", "h2", "sudo", "nft", …]`); scenario events `cut` / `heal` run them, naming the
//! host as `h1` … `hK` (the `[[hosts]]` in order) or `leader`. `--hosts netns:K` writes such a
//! file for the namespaces it creates ([`crate::netns`]).

use anyhow::{Context, Result, bail};
use serde::Deserialize;
use std::{path::Path, process::Command};

/// Where one process (or the modules of one host) runs.
#[derive(Debug, Clone, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Place {
    /// Module ids of this host (agents only).
    #[serde(default)]
    pub modules: Vec<u16>,
    /// Command prefix.
    #[serde(default)]
    pub exec: Vec<String>,
    /// Transport arguments (replacing the flight's); `{id}` is replaced by the module id.
    #[serde(default)]
    pub transport: Vec<String>,
    /// Command that cuts this host off the network (scenario event `cut`).
    #[serde(default)]
    pub cut: Vec<String>,
    /// Command that brings it back (`heal`).
    #[serde(default)]
    pub heal: Vec<String>,
}

/// A hosts file.
#[derive(Debug, Clone, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Hosts {
    /// The plant's place.
    #[serde(default)]
    pub plant: Place,
    /// The module computers.
    #[serde(default)]
    pub hosts: Vec<Place>,
}

impl Hosts {
    /// Reads and checks a hosts file (every module on at most one host).
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read hosts file {}", path.display()))?;
        let hosts: Hosts = toml::from_str(&text).with_context(|| format!("hosts file {}", path.display()))?;
        let mut seen = std::collections::BTreeSet::new();
        for (i, h) in hosts.hosts.iter().enumerate() {
            for id in &h.modules {
                if !seen.insert(*id) {
                    bail!("hosts file {}: hosts[{i}].modules: module {id} is on two hosts", path.display());
                }
            }
        }
        Ok(hosts)
    }

    /// The place of module `id`, if the file names it.
    pub fn of_module(&self, id: u16) -> Option<&Place> {
        self.hosts.iter().find(|h| h.modules.contains(&id))
    }

    /// `h{n}` of module `id` (1-based position in `[[hosts]]`).
    pub fn index_of_module(&self, id: u16) -> Option<u8> {
        self.hosts.iter().position(|h| h.modules.contains(&id)).and_then(|i| u8::try_from(i + 1).ok())
    }

    /// Why the cut and heal events of a schedule cannot run on these hosts (None: they can).
    pub fn check_partitions(&self, schedule: &[mrfa_shared::events::TimedEvent]) -> Option<String> {
        use mrfa_shared::events::{Action, HostRef};
        for ev in schedule {
            let (Action::Cut { host } | Action::Heal { host }) = ev.action else { continue };
            let usable = |p: &Place| !p.cut.is_empty() && !p.heal.is_empty();
            let ok = match host {
                HostRef::Leader => !self.hosts.is_empty() && self.hosts.iter().all(usable),
                HostRef::Index(n) => self.hosts.get(n as usize - 1).is_some_and(usable),
            };
            if !ok {
                return Some(format!(
                    "the scenario's {} of host {host} at t = {} s needs a multi-host flight whose hosts have cut and heal \
                     commands: --hosts netns:K (root) or a hosts file with `cut` and `heal` for {} ({} host(s) here)",
                    ev.action.kind(),
                    ev.t_s,
                    if host == HostRef::Leader { "every host".to_string() } else { host.to_string() },
                    self.hosts.len()
                ));
            }
        }
        None
    }
}

/// Runs a cut or heal command; the error names it and what it printed.
pub fn run_command(what: &str, cmd: &[String]) -> Result<()> {
    let (program, args) = cmd.split_first().with_context(|| format!("{what}: empty command"))?;
    let o = Command::new(program).args(args).output().with_context(|| format!("{what}: cannot run {program}"))?;
    if !o.status.success() {
        bail!("{what}: `{}` failed ({}): {}", cmd.join(" "), o.status, String::from_utf8_lossy(&o.stderr).trim());
    }
    Ok(())
}

impl Place {
    /// `cmd` run at this place: behind the prefix, with this place's transport arguments (if
    /// any) instead of `default_transport`.
    pub fn command(&self, cmd: &Command, default_transport: &[std::ffi::OsString], id: Option<u16>) -> Command {
        let mut out = match self.exec.split_first() {
            Some((program, args)) => {
                let mut c = Command::new(program);
                c.args(args).arg(cmd.get_program());
                c
            }
            None => Command::new(cmd.get_program()),
        };
        out.args(cmd.get_args());
        if self.transport.is_empty() {
            out.args(default_transport);
        } else {
            let id = id.map(|i| i.to_string()).unwrap_or_default();
            out.args(self.transport.iter().map(|a| a.replace("{id}", &id)));
        }
        out
    }
}
