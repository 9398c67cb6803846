//! `mrfa kill | restart | fault | attach | detach`: an action on a running array, served by its
//! launcher.

use crate::args::AttachArgs;
use anyhow::{Context, Result, bail};
use mrfa_shared::{events::Action, transport::any::TransportArgs};

/// Sends `action` to the launcher of `array` and prints its answer.
pub fn request(array: &str, action: Action, transport: &TransportArgs) -> Result<()> {
    let answer = mrfa::live::request(array, &action, transport)?;
    println!("{answer}");
    Ok(())
}

/// `mrfa kill`.
pub fn kill(array: &str, id: u16, signal: &str, transport: &TransportArgs) -> Result<()> {
    let signal = mrfa_shared::events::Signal::parse(signal).map_err(anyhow::Error::msg)?;
    request(array, Action::Kill { id, signal }, transport)
}

/// `mrfa fault`.
pub fn fault(array: &str, id: u16, fault: &str, transport: &TransportArgs) -> Result<()> {
    let fault = mrfa_shared::events::FaultSpec::parse(fault).map_err(|e| anyhow::anyhow!("{e}"))?;
    request(array, Action::Fault { id, fault }, transport)
}

/// `mrfa attach`.
pub fn attach(a: AttachArgs) -> Result<()> {
    let cell = &a.cell;
    let parsed: Vec<i32> = cell.split(',').map(|x| x.trim().parse()).collect::<Result<_, _>>().unwrap_or_default();
    let [q, r] = parsed[..] else { bail!("--cell {cell:?}: expected Q,R (two integers, e.g. -1,1)") };
    let hand = mrfa_shared::Hand::parse(&a.hand).with_context(|| format!("--hand {:?}: expected cw or ccw", a.hand))?;
    let spec = mrfa_shared::ModuleSpec { id: a.id, cell: mrfa_shared::Cell::new(q, r), hand };
    request(&a.array, Action::Attach { spec }, &a.transport)
}
