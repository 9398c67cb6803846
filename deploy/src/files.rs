//! Where arrays, scenarios and gain sets come from: a path, or a name of a file shipped in
//! `deploy/` (embedded in the binary, so `mrfa` works from any directory).

use anyhow::{Context, Result, bail};
use array_coordinator::control::gains::GainSet;
use mrfa_shared::{array::ArrayConfig, scenario::Scenario};
use std::path::Path;

macro_rules! shipped {
    ($dir:literal: $($name:literal),* $(,)?) => {
        &[$(($name, include_str!(concat!("../", $dir, "/", $name, ".toml")))),*]
    };
}

/// Array files shipped in `deploy/arrays/`.
pub const ARRAYS: &[(&str, &str)] = shipped!("arrays": "mrfa-1", "mrfa-2", "mrfa-3", "hex-19");
/// Scenario files shipped in `deploy/scenarios/`.
pub const SCENARIOS: &[(&str, &str)] = shipped!("scenarios": "paper-a1", "paper-a2", "paper-a3", "flyable", "hover", "flagship", "kill-follower", "kill-leader", "hang-leader", "motor-off", "motor-stuck", "attach-detach", "cascade", "soak", "partition-leader", "partition-flap", "partition-split", "swarm");
/// Gain sets shipped in `deploy/params/`.
pub const GAINS: &[(&str, &str)] = shipped!("params": "table-iii", "table-v", "fly");

fn resolve<'a>(what: &str, arg: &str, shipped: &'a [(&'a str, &'a str)]) -> Result<(String, String)> {
    let path = Path::new(arg);
    if path.exists() {
        let text = std::fs::read_to_string(path).with_context(|| format!("failed to read {what} file {arg}"))?;
        return Ok((text, arg.to_string()));
    }
    if let Some((name, text)) = shipped.iter().find(|(n, _)| *n == arg) {
        return Ok((text.to_string(), format!("deploy/{what}s/{name}.toml")));
    }
    let names: Vec<&str> = shipped.iter().map(|(n, _)| *n).collect();
    bail!("no {what} file {arg:?}: not a path, and not a shipped name ({})", names.join(", "))
}

/// Loads an array by path or shipped name.
pub fn load_array(arg: &str) -> Result<ArrayConfig> {
    let (text, file) = resolve("array", arg, ARRAYS)?;
    Ok(ArrayConfig::from_str(&text, &file)?)
}

/// Loads a scenario by path or shipped name.
pub fn load_scenario(arg: &str) -> Result<Scenario> {
    let (text, file) = resolve("scenario", arg, SCENARIOS)?;
    Ok(Scenario::from_str(&text, &file)?)
}

/// Loads a gain set by path or shipped name (`deploy/params/`).
pub fn load_gains(arg: &str) -> Result<GainSet> {
    let (text, file) = resolve("param", arg, GAINS)?;
    Ok(GainSet::from_str(&text, &file)?)
}
