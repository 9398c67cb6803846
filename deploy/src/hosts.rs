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
