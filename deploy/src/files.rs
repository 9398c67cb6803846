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
pub const ARRAYS: &[(&str, &str)] = shipped!("arrays": "mrfa-1", "mrfa-2", "mrfa-3", "hex-19", "hex-61");
/// Scenario files shipped in `deploy/scenarios/`.
pub const SCENARIOS: &[(&str, &str)] = shipped!("scenarios": "paper-a1", "paper-a2", "paper-a3", "flyable", "hover", "flagship", "kill-follower", "kill-leader", "hang-leader", "motor-off", "motor-stuck", "attach-detach", "cascade", "soak", "partition-leader", "partition-flap", "partition-split", "swarm", "payload", "payload-hex19", "land-failover", "flyable-large");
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

/// A shipped scenario's TOML text with values set by key path (`["control", "rate_hz"]`), as
/// data: parsed, edited and written back (no string replacement that silently misses when a
/// shipped file is reformatted). A path whose table is missing is an error naming it.
pub fn edit_scenario(text: &str, edits: &[(&[&str], toml::Value)]) -> Result<String> {
    let mut doc: toml::Table = toml::from_str(text).context("a shipped scenario does not parse")?;
    for (path, value) in edits {
        let (last, tables) = path.split_last().context("an empty key path")?;
        let mut t = &mut doc;
        for key in tables {
            t = t.get_mut(*key).and_then(toml::Value::as_table_mut).with_context(|| format!("scenario has no table [{key}]"))?;
        }
        t.insert(last.to_string(), value.clone());
    }
    Ok(toml::to_string(&doc)?)
}

#[cfg(test)]
mod edit_tests {
    use super::*;

    #[test]
    fn edits_land_where_their_paths_say_and_a_missing_table_is_an_error() {
        let hover = SCENARIOS.iter().find(|s| s.0 == "hover").unwrap().1;
        let text = edit_scenario(hover, &[(&["duration_s"], 2.5.into()), (&["control", "rate_hz"], 500.0.into())]).unwrap();
        let sc = Scenario::from_str(&text, "hover.toml").unwrap();
        assert_eq!((sc.duration_s, sc.control.rate_hz), (2.5, 500.0));
        let e = edit_scenario(hover, &[(&["nope", "x"], 1.into())]).unwrap_err().to_string();
        assert!(e.contains("[nope]"), "{e}");
    }
}
