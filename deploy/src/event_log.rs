//! events.jsonl: every event a flight's launcher received, one JSON object a line.

use anyhow::Result;
use mrfa_shared::wire::agent_to_all::{Event, event_kind};
use std::{io::Write, path::Path};

/// The name events.jsonl and recordings give an event kind.
pub fn event_kind_name(kind: u16) -> &'static str {
    match kind {
        event_kind::ELECTED => "elected",
        event_kind::STOOD_DOWN => "stood_down",
        event_kind::REALLOCATED => "reallocated",
        event_kind::REJECTED => "rejected",
        event_kind::READY => "ready",
        event_kind::HOLDING => "holding",
        event_kind::MEMBER_LOST => "member_lost",
        event_kind::MEMBER_JOINED => "member_joined",
        event_kind::HEALTH => "motor_health",
        event_kind::CONTROL => "control",
        event_kind::EVENT_DUE => "event_due",
        event_kind::ACTION => "action",
        event_kind::REFUSED => "refused",
        event_kind::ESTIMATE => "estimate",
        _ => "other",
    }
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
