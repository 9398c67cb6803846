//! `mrfa fly SCENARIO --hosts netns:K` (root): several computers simulated on one Linux box.
//! K + 1 network namespaces on a bridge (their own, nothing in the host's namespace changes):
//! `…-0` carries plant-sim and the launcher (the physical world, never cut), `…-1` … `…-K` the
//! module computers h1 … hK (modules round-robin by id). Each runs a Zenoh router with the
//! shipped multi-host configs (QUIC, client certificates made for this run, access control for
//! the array's modules). The flight itself is an ordinary `mrfa fly --hosts FILE` run inside
//! `…-0` with a generated hosts file whose hosts can be cut and healed (scenario events `cut`,
//! `heal`: the host's switch port goes down, then up). Every namespace, link and process goes
//! on any exit: the end of the flight, Ctrl-C, an error or a panic (a guard's `Drop`); a lab
//! left by a SIGKILLed run is removed by the next one.

use crate::{
    certs::{Pki, toml_list},
    files,
    launcher::FlyOptions,
};
use anyhow::{Context, Result, bail};
use std::{
    path::{Path, PathBuf},
    process::{Child, Command, Stdio},
    sync::atomic::{AtomicBool, Ordering},
    time::{Duration, Instant},
};

/// The shipped multi-host configs, written into the run folder for the lab's processes.
const ROUTER_JSON5: &str = include_str!("../zenoh/multihost/router.json5");
const CLIENT_JSON5: &str = include_str!("../zenoh/multihost/client.json5");
/// Prefix of every namespace a lab creates (`{PREFIX}{pid}-{i}`, `{PREFIX}{pid}-sw`).
const PREFIX: &str = "mrfa-lab";
/// Where each host's router listens for the processes of its host.
const LOCAL: &str = "quic/127.0.0.1:7447";

/// How long a router may take to print `ready`.
const ROUTER_READY: Duration = Duration::from_secs(20);

/// Most module hosts a lab makes (one router each).
pub const MAX_HOSTS: usize = 16;

fn ip(args: &[&str]) -> Result<()> {
    let o = Command::new("ip").args(args).output().context("cannot run `ip` (iproute2)")?;
    if !o.status.success() {
        bail!("ip {}: {}", args.join(" "), String::from_utf8_lossy(&o.stderr).trim());
    }
    Ok(())
}

/// Why this process cannot make namespaces (None: it can).
pub fn missing_privileges() -> Option<String> {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let uid = status.lines().find(|l| l.starts_with("Uid:")).and_then(|l| l.split_whitespace().nth(1)?.parse().ok());
    let ip = Command::new("ip")
        .args(["netns", "list"])
        .output()
        .map_err(|e| e.to_string())
        .and_then(|o| if o.status.success() { Ok(()) } else { Err(String::from_utf8_lossy(&o.stderr).trim().to_string()) });
    privileges_problem(uid, ip)
}

/// What is missing, given the effective user id and whether `ip netns list` ran.
fn privileges_problem(uid: Option<u32>, ip: Result<(), String>) -> Option<String> {
    if uid != Some(0) {
        return Some(format!(
            "--hosts netns:K creates network namespaces: run as root (e.g. `sudo -E mrfa fly …`); this process runs as uid {}",
            uid.map_or("unknown".to_string(), |u| u.to_string())
        ));
    }
    ip.err().map(|e| format!("--hosts netns:K needs iproute2 with `ip netns`: {e}"))
}

/// Namespaces of labs whose process is gone (a SIGKILLed run).
fn stale_namespaces() -> Vec<String> {
    let Ok(o) = Command::new("ip").args(["netns", "list"]).output() else { return Vec::new() };
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .filter(|ns| {
            let pid = ns.strip_prefix(PREFIX).and_then(|r| r.split('-').next()).and_then(|p| p.parse::<u32>().ok());
            pid.is_some_and(|p| p != std::process::id() && !Path::new(&format!("/proc/{p}")).exists())
        })
        .map(str::to_string)
        .collect()
}

fn remove_namespace(ns: &str) {
    if let Ok(o) = Command::new("ip").args(["netns", "pids", ns]).output() {
        for pid in String::from_utf8_lossy(&o.stdout).split_whitespace().filter_map(|p| p.parse::<i32>().ok()) {
            let _ = nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid), nix::sys::signal::Signal::SIGKILL);
        }
    }
    let _ = Command::new("ip").args(["netns", "del", ns]).stderr(Stdio::null()).status();
}

/// K module hosts and the plant's host on a bridge; removed on drop.
pub struct Lab {
    tag: String,
    /// Module hosts (h1 … hK).
    pub hosts: usize,
    routers: Vec<Child>,
}

impl Lab {
    /// Creates the namespaces, the bridge and the links (nothing runs yet).
    pub fn create(hosts: usize) -> Result<Self> {
        if !(1..=MAX_HOSTS).contains(&hosts) {
            bail!("--hosts netns:{hosts}: the number of module hosts must be 1 … {MAX_HOSTS}");
        }
        for ns in stale_namespaces() {
            remove_namespace(&ns);
        }
        let lab = Lab { tag: format!("{PREFIX}{}", std::process::id()), hosts, routers: Vec::new() };
        let sw = lab.switch();
        ip(&["netns", "add", &sw])?;
        ip(&["-n", &sw, "link", "add", "br0", "type", "bridge"])?;
        ip(&["-n", &sw, "link", "set", "br0", "up"])?;
        for i in 0..=hosts {
            let ns = lab.ns(i);
            ip(&["netns", "add", &ns])?;
            ip(&["-n", &ns, "link", "set", "lo", "up"])?;
            ip(&["-n", &ns, "link", "add", "eth0", "type", "veth", "peer", "name", &lab.port(i), "netns", &sw])?;
            ip(&["-n", &sw, "link", "set", &lab.port(i), "master", "br0", "up"])?;
            ip(&["-n", &ns, "addr", "add", &format!("{}/24", lab.addr(i)), "dev", "eth0"])?;
            ip(&["-n", &ns, "link", "set", "eth0", "up"])?;
        }
        Ok(lab)
    }

    fn switch(&self) -> String {
        format!("{}-sw", self.tag)
    }
    /// Namespace of host `i` (0: the plant's).
    pub fn ns(&self, i: usize) -> String {
        format!("{}-{i}", self.tag)
    }
    fn port(&self, i: usize) -> String {
        format!("p{i}")
    }
    /// Address of host `i` (the namespaces are isolated: one subnet serves every lab).
    pub fn addr(&self, i: usize) -> String {
        format!("10.77.0.{}", i + 1)
    }
    /// `ip netns exec` prefix of host `i`.
    pub fn exec(&self, i: usize) -> Vec<String> {
        vec!["ip".into(), "netns".into(), "exec".into(), self.ns(i)]
    }
    /// The command that takes host `i`'s switch port down (`up = false`) or up.
    pub fn link_command(&self, i: usize, up: bool) -> Vec<String> {
        ["ip", "-n", &self.switch(), "link", "set", &self.port(i), if up { "up" } else { "down" }].iter().map(|s| s.to_string()).collect()
    }

    /// Starts a router in every namespace (each dials the lower ones), with the certificates of
    /// `pki` and access control for modules `ids`; waits until each prints `ready`.
    pub fn start_routers(&mut self, mrfa: &Path, config: &Path, pki: &Pki, ids: &[u16], logs: &Path) -> Result<()> {
        let acl = serde_json::to_string(&mrfa_shared::transport::acl::access_control(ids, self.hosts + 1))?;
        for i in 0..=self.hosts {
            let mut c = Command::new("ip");
            c.args(["netns", "exec", &self.ns(i)]).arg(mrfa).arg("router").arg("--config").arg(config);
            c.args(["--listen", &format!("quic/{}:7447", self.addr(i)), "--listen", LOCAL]);
            if i == 0 {
                c.args(["--set", "connect/endpoints=[]"]);
            }
            for j in 0..i {
                c.args(["--connect", &format!("quic/{}:7447", self.addr(j))]);
            }
            for s in pki.router_sets(&router_name(i)) {
                c.args(["--set", &s]);
            }
            c.args(["--set", &format!("access_control={acl}")]);
            let log = logs.join(format!("{}.log", router_name(i)));
            let err = std::fs::File::create(&log).with_context(|| format!("cannot create {}", log.display()))?;
            let mut child = c.stdin(Stdio::null()).stdout(Stdio::piped()).stderr(err).spawn().context("cannot start a router")?;
            let out = child.stdout.take().expect("piped");
            self.routers.push(child);
            // Its first line, within ROUTER_READY (a router that hangs must not hang the flight).
            let (tx, rx) = std::sync::mpsc::channel();
            std::thread::spawn(move || {
                let mut line = String::new();
                let _ = std::io::BufRead::read_line(&mut std::io::BufReader::new(out), &mut line);
                let _ = tx.send(line);
            });
            if rx.recv_timeout(ROUTER_READY).map(|l| l.trim() == "ready") != Ok(true) {
                bail!("{} did not start within {ROUTER_READY:?} (see {})", router_name(i), log.display());
            }
        }
        Ok(())
    }
}

impl Drop for Lab {
    fn drop(&mut self) {
        for r in &mut self.routers {
            let _ = r.kill();
            let _ = r.wait();
        }
        // Whatever still runs inside goes first, then the namespaces (and with them the links).
        for ns in (0..=self.hosts).map(|i| self.ns(i)).chain([self.switch()]) {
            remove_namespace(&ns);
        }
    }
}

/// Router certificate name of host `i` (router-1 is the plant's).
fn router_name(i: usize) -> String {
    format!("router-{}", i + 1)
}

/// Transport arguments of a client of its host's router with certificate `cn`.
fn client_args(config: &Path, pki: &Pki, cn: &str) -> Vec<String> {
    let mut a = vec!["--transport".into(), "zenoh".into(), "--zenoh-config".into(), config.display().to_string()];
    a.extend(["--zenoh-connect".into(), LOCAL.into()]);
    for s in pki.client_sets(Some(cn)) {
        a.extend(["--zenoh-set".into(), s]);
    }
    a
}

/// Modules of h1 … hK: round-robin over the ids in ascending order.
pub fn round_robin(ids: &[u16], hosts: usize) -> Vec<Vec<u16>> {
    let mut sorted = ids.to_vec();
    sorted.sort_unstable();
    (0..hosts).map(|h| sorted.iter().copied().skip(h).step_by(hosts).collect()).collect()
}

/// The hosts file of a lab.
fn hosts_file(lab: &Lab, client: &Path, pki: &Pki, layout: &[Vec<u16>]) -> String {
    let mut s = format!("[plant]\nexec = {}\ntransport = {}\n", toml_list(&lab.exec(0)), toml_list(&client_args(client, pki, "plant")));
    for (h, ids) in layout.iter().enumerate() {
        let list: Vec<String> = ids.iter().map(|i| i.to_string()).collect();
        s += &format!(
            "\n# h{}\n[[hosts]]\nmodules = [{}]\nexec = {}\ntransport = {}\ncut = {}\nheal = {}\n",
            h + 1,
            list.join(", "),
            toml_list(&lab.exec(h + 1)),
            toml_list(&client_args(client, pki, "module-{id}")),
            toml_list(&lab.link_command(h + 1, false)),
            toml_list(&lab.link_command(h + 1, true)),
        );
    }
    s
}

/// Runs `mrfa fly` inside h0 with the lab's hosts file and the launcher's certificate; returns
/// its exit status.
#[allow(clippy::too_many_arguments)] // the lab's parts, each needed once by the command line
fn fly_inside(
    lab: &Lab,
    mrfa: &Path,
    opts: &FlyOptions,
    instance: &str,
    out: &Path,
    hosts_path: &Path,
    client_cfg: &Path,
    pki: &Pki,
    json: bool,
    shutdown: &AtomicBool,
) -> Result<std::process::ExitStatus> {
    // The flight runs inside h0; Ctrl-C reaches it directly (same process group), a SIGTERM
    // of this process is passed on. The lab goes when it has finished.
    let mut fly = Command::new("ip");
    fly.args(["netns", "exec", &lab.ns(0)]).arg(mrfa).arg("fly").arg(&opts.scenario);
    fly.arg("--hosts").arg(hosts_path).arg("--out").arg(out).args(["--name", instance]);
    fly.args(["--realtime", &opts.realtime.to_string()]);
    if let Some(a) = &opts.array {
        fly.args(["--array", a]);
    }
    if opts.lockstep {
        fly.arg("--lockstep");
    }
    if let Some(s) = opts.seed {
        fly.args(["--seed", &s.to_string()]);
    }
    if json {
        fly.arg("--json");
    }
    if !opts.record {
        fly.arg("--no-record");
    }
    fly.args(client_args(client_cfg, pki, "launcher"));
    let mut child = fly.spawn().context("cannot start the flight inside the lab")?;
    let mut forwarded: Option<Instant> = None;
    Ok(loop {
        if let Some(s) = child.try_wait()? {
            break s;
        }
        if shutdown.load(Ordering::Relaxed) {
            let pid = nix::unistd::Pid::from_raw(child.id() as i32);
            match forwarded {
                None => {
                    let _ = nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGINT);
                    forwarded = Some(Instant::now());
                }
                Some(t) if t.elapsed() > Duration::from_secs(20) => {
                    let _ = child.kill();
                }
                Some(_) => {}
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    })
}

/// Flies `opts` across a lab of `hosts` module computers; returns the flight's exit status.
pub fn fly(opts: &FlyOptions, hosts: usize, json: bool) -> Result<()> {
    if let Some(why) = missing_privileges() {
        bail!("{why}");
    }
    let shutdown = mrfa_shared::shutdown_on_signals()?;
    let sc = files::load_scenario(&opts.scenario)?;
    let array = files::load_array(opts.array.as_deref().unwrap_or(&sc.array))?;
    let instance = opts.instance.clone().unwrap_or(array.name.clone());
    let out = opts.out.clone().unwrap_or_else(|| PathBuf::from(format!("runs/{instance}-{}", sc.name)));
    std::fs::create_dir_all(out.join("logs")).with_context(|| format!("failed to create {}", out.display()))?;
    let out = out.canonicalize()?;
    let mut ids: Vec<u16> = array.modules.iter().map(|m| m.id).collect();
    let layout = round_robin(&ids, hosts);
    if layout.iter().any(Vec::is_empty) {
        bail!("--hosts netns:{hosts}: {} has only {} modules, so some host would carry none", array.name, ids.len());
    }
    // Modules the scenario attaches get certificates too (they start on h1).
    for ev in sc.schedule(opts.seed.unwrap_or(sc.seed), &ids) {
        if let mrfa_shared::events::Action::Attach { spec } = ev.action
            && !ids.contains(&spec.id)
        {
            ids.push(spec.id);
        }
    }
    let mut lab = Lab::create(hosts)?;
    let zenoh = out.join("zenoh");
    std::fs::create_dir_all(&zenoh)?;
    let (router_cfg, client_cfg) = (zenoh.join("router.json5"), zenoh.join("client.json5"));
    std::fs::write(&router_cfg, ROUTER_JSON5)?;
    std::fs::write(&client_cfg, CLIENT_JSON5)?;
    let routers: Vec<(String, Vec<String>)> = (0..=hosts).map(|i| (router_name(i), vec![lab.addr(i), "127.0.0.1".into()])).collect();
    let router_refs: Vec<(&str, Vec<String>)> = routers.iter().map(|(n, s)| (n.as_str(), s.clone())).collect();
    let mut clients: Vec<String> = ids.iter().map(|&i| mrfa_shared::transport::acl::module_cn(i)).collect();
    clients.extend(["plant", "launcher", "ground-station"].map(String::from));
    let client_refs: Vec<&str> = clients.iter().map(String::as_str).collect();
    let pki = Pki::new(&out.join("tls"), &router_refs, &client_refs)?;
    let mrfa = std::env::current_exe().context("cannot find the mrfa executable")?;
    lab.start_routers(&mrfa, &router_cfg, &pki, &ids, &out.join("logs"))?;
    let hosts_path = out.join("hosts.toml");
    let mut layout_with_attached = layout.clone();
    layout_with_attached[0].extend(ids.iter().filter(|i| !array.modules.iter().any(|m| m.id == **i)));
    std::fs::write(&hosts_path, hosts_file(&lab, &client_cfg, &pki, &layout_with_attached))?;
    if !json {
        let placed: Vec<String> = layout_with_attached.iter().enumerate().map(|(h, m)| format!("h{} {m:?}", h + 1)).collect();
        eprintln!("network lab: plant-sim and the launcher on h0, modules on {} (hosts file {})", placed.join(", "), hosts_path.display());
    }
    let status = fly_inside(&lab, &mrfa, opts, &instance, &out, &hosts_path, &client_cfg, &pki, json, &shutdown)?;
    drop(lab);
    if !status.success() {
        bail!("the flight across the lab failed ({status}); logs in {}", out.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn without_root_or_iproute2_it_says_what_is_needed() {
        assert!(privileges_problem(Some(1000), Ok(())).unwrap().contains("run as root"));
        assert!(privileges_problem(None, Ok(())).unwrap().contains("uid unknown"));
        assert!(privileges_problem(Some(0), Err("No such file".into())).unwrap().contains("iproute2"));
        assert_eq!(privileges_problem(Some(0), Ok(())), None);
    }

    #[test]
    fn modules_go_round_robin() {
        assert_eq!(round_robin(&[4, 1, 2, 3, 5, 6], 3), vec![vec![1, 4], vec![2, 5], vec![3, 6]]);
        assert_eq!(round_robin(&[1, 2, 3], 2), vec![vec![1, 3], vec![2]]);
    }
}
