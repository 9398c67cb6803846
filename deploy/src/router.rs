//! `mrfa router`: a Zenoh router for one host of a multi-host array (what the systemd unit
//! `mrfa-router.service` runs). Prints `ready` once it listens; stops on SIGINT/SIGTERM.

use anyhow::{Context, Result, bail};
use mrfa_shared::transport::zenoh::{Router, router_config};
use std::{io::Write, path::Path, sync::atomic::Ordering, time::Duration};

/// Runs the router until a signal.
pub fn run(config: Option<&Path>, listen: &[String], connect: &[String], set: &[String]) -> Result<()> {
    let shutdown = mrfa_shared::shutdown_on_signals().context("failed to install signal handlers")?;
    let router = Router::open(router_config(config, listen, connect, set)?)?;
    println!("ready");
    std::io::stdout().flush().ok();
    eprintln!("mrfa router: listening on {}", router.listen.join(", "));
    while !shutdown.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(())
}

/// Module ids from `1-6` or `1,2,7` (or a mix: `1-3,9`).
pub fn parse_ids(text: &str) -> Result<Vec<u16>> {
    let mut ids = Vec::new();
    for part in text.split(',').map(str::trim) {
        let bad = || format!("--modules {text:?}: {part:?} is not an id or a range A-B");
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b): (u16, u16) = (a.parse().with_context(bad)?, b.parse().with_context(bad)?);
                if a == 0 || a > b {
                    bail!("{}", bad());
                }
                ids.extend(a..=b);
            }
            None => ids.push(part.parse().with_context(bad)?),
        }
    }
    ids.sort_unstable();
    ids.dedup();
    Ok(ids)
}
