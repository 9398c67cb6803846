//! events.jsonl: every event a flight's launcher received, one JSON object a line.

use anyhow::Result;
use mrfa_shared::wire::agent_to_all::{Event, EventKind};
use std::{io::Write, path::Path};

/// The name events.jsonl and recordings give an event kind ("other" for none of
/// [`EventKind`]: a frame that passed no check).
pub fn event_kind_name(kind: u16) -> &'static str {
    EventKind::try_from(kind).map_or("other", EventKind::name)
}

/// Writes `events` to `path` as JSON lines.
pub fn write_events(path: &Path, events: &[Event]) -> Result<()> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    for e in events {
        let kind = event_kind_name(e.kind);
        let line = serde_json::json!({ "t_s": e.t_s, "kind": kind, "id": e.id, "leader": e.leader, "epoch": e.epoch, "value": e.value, "text": e.text() });
        writeln!(f, "{line}")?;
    }
    f.flush()?;
    Ok(())
}
