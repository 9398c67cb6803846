//! `mrfa replay` and `mrfa verify`: a finished run folder, checked again.

use super::emit;
use crate::args::ReplayArgs;
use anyhow::Result;
use mrfa::files;
use std::path::Path;

/// `mrfa replay`: exits 2 when an unchanged run does not replay bit-identical.
pub fn replay(a: ReplayArgs) -> Result<()> {
    let overrides = module_agent::replay::Overrides {
        gains: a.gains.as_deref().map(files::load_gains).transpose()?,
        controller: a.controller.map(Into::into),
    };
    let unchanged = overrides.gains.is_none() && overrides.controller.is_none();
    let summary = mrfa::replay::replay(&a.run_dir, &overrides)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        mrfa::replay::print(&summary);
    }
    if unchanged && !summary.identical {
        std::process::exit(2);
    }
    Ok(())
}

/// `mrfa verify`: an error when an invariant is broken.
pub fn verify(run: &Path, json: bool) -> Result<()> {
    let v = mrfa::verify::verify(run)?;
    emit(json, &v, |v| mrfa::verify::describe(v, 20))?;
    if !v.ok {
        anyhow::bail!("{}: {} invariant violation(s)", run.display(), v.violations.len());
    }
    Ok(())
}
