//! `mrfa fly` and `mrfa up`: the array as real processes.

use crate::args::{FlyArgs, UpArgs};
use anyhow::Result;
use mrfa::launcher::FlyOptions;
use std::io::IsTerminal;

/// `mrfa fly`: a scenario, to its end.
pub fn fly(a: FlyArgs) -> Result<()> {
    let progress = !a.json && std::io::stderr().is_terminal();
    let opts = FlyOptions {
        scenario: a.scenario,
        array: a.array,
        instance: a.name,
        lockstep: a.lockstep,
        out: a.out,
        seed: a.seed,
        duration_s: None,
        progress,
        transport: a.transport,
        hosts: a.hosts,
        realtime: a.realtime.mode,
        record: !a.no_record,
        journal: !a.no_journal,
        ground: true,
        ground_listen: a.observe.ground_listen,
        view: a.observe.view,
    };
    let lab = opts.hosts.as_deref().and_then(|p| p.to_str()).and_then(|s| s.strip_prefix("netns:")).map(str::to_string);
    match lab {
        Some(k) => {
            let k: usize = k.parse().map_err(|_| anyhow::anyhow!("--hosts netns:{k}: expected a number of hosts, e.g. netns:3"))?;
            mrfa::netns::fly(&opts, k, a.json)
        }
        None => mrfa::commands::fly(&opts, a.json),
    }
}

/// `mrfa up`: hover until stopped.
pub fn up(a: UpArgs) -> Result<()> {
    let opts = FlyOptions {
        scenario: a.scenario,
        array: Some(a.array),
        instance: a.name,
        lockstep: false,
        out: a.out,
        seed: None,
        duration_s: Some(f64::INFINITY),
        progress: std::io::stderr().is_terminal(),
        transport: a.transport,
        hosts: None,
        realtime: a.realtime.mode,
        record: false,
        journal: false,
        ground: true,
        ground_listen: a.observe.ground_listen,
        view: a.observe.view,
    };
    mrfa::commands::fly(&opts, false)
}
