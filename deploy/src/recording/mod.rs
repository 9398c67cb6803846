//! Flight recordings as MCAP (`flight.mcap` in every `mrfa fly` run folder, `mrfa record`):
//! log time = mission time. The wire channels come from a tap on the array's public channels
//! ([`tap`], what a ground station sees); the true pose and the tracking from the plant's logs
//! ([`truth`]). docs/recording.md lists the channels; [`TOPICS`] is the one list of them.

pub mod foxglove;
pub mod record;
pub mod tap;
pub mod truth;
pub mod view;

use anyhow::{Context, Result};
use serde_json::Value;
use std::{
    collections::BTreeMap,
    fs::File,
    io::BufWriter,
    path::{Path, PathBuf},
};

/// One channel of a recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Topic {
    /// Topic name.
    pub name: &'static str,
    /// Schema name (Foxglove's well-known ones start with `foxglove.`).
    pub schema: &'static str,
    /// Its JSON Schema.
    pub schema_json: &'static str,
    /// Rate, for docs/recording.md.
    pub rate: &'static str,
}

const OBJECT: &str = r#"{"type":"object"}"#;

/// World → array body (true pose, from truth.csv).
pub const TF: Topic = Topic { name: "/tf", schema: "foxglove.FrameTransform", schema_json: foxglove::FRAME_TRANSFORM, rate: "100 Hz" };
/// World → the leader's module as its own sensors see it.
pub const ESTIMATE: Topic =
    Topic { name: "/estimate", schema: "foxglove.FrameTransform", schema_json: foxglove::FRAME_TRANSFORM, rate: "100 Hz" };
/// Modules as hexagonal prisms coloured by health, the leader marked, thrust arrows.
pub const SCENE: Topic = Topic { name: "/scene", schema: "foxglove.SceneUpdate", schema_json: foxglove::SCENE_UPDATE, rate: "20 Hz" };
/// Every event as a log line.
pub const LOG: Topic = Topic { name: "/log", schema: "foxglove.Log", schema_json: foxglove::LOG, rate: "per event" };
/// Sensor frames.
pub const SENSORS: Topic = Topic { name: "/sensors", schema: "mrfa.SensorFrame", schema_json: OBJECT, rate: "per tick" };
/// The leader's commands.
pub const COMMANDS: Topic = Topic { name: "/commands", schema: "mrfa.ArrayCommand", schema_json: OBJECT, rate: "per tick" };
/// Every module's setpoints.
pub const SETPOINTS: Topic = Topic { name: "/setpoints", schema: "mrfa.MotorSetpoint", schema_json: OBJECT, rate: "per tick and module" };
/// Presences.
pub const PRESENCE: Topic = Topic { name: "/presence", schema: "mrfa.Presence", schema_json: OBJECT, rate: "500 Hz per module" };
/// Events, as on the wire.
pub const EVENTS: Topic = Topic { name: "/events", schema: "mrfa.Event", schema_json: OBJECT, rate: "per event" };
/// ESC inputs and outputs of every motor (from the sensor frames).
pub const MOTORS: Topic = Topic { name: "/motors", schema: "mrfa.MotorInputs", schema_json: OBJECT, rate: "per tick" };
/// Reference, flown and tracking error [z m, φ θ ψ rad] (from truth.csv and the profile).
pub const TRACKING: Topic = Topic { name: "/tracking", schema: "mrfa.Tracking", schema_json: OBJECT, rate: "per tick" };

/// Every channel a recording may hold.
pub const TOPICS: &[Topic] = &[TF, ESTIMATE, SCENE, LOG, SENSORS, COMMANDS, SETPOINTS, PRESENCE, EVENTS, MOTORS, TRACKING];

/// Mission seconds as nanoseconds (negative or non-finite: 0).
pub fn nanos(t_s: f64) -> u64 {
    if t_s.is_finite() && t_s > 0.0 { (t_s * 1e9).round() as u64 } else { 0 }
}

/// Where the tap's messages go: an MCAP file ([`Recorder`]) or the live view ([`view`]).
pub trait Sink {
    /// Takes `msg` on `topic` at mission time `t_s`.
    fn log(&mut self, topic: &Topic, t_s: f64, msg: &Value) -> Result<()>;
}

impl Sink for Recorder {
    fn log(&mut self, topic: &Topic, t_s: f64, msg: &Value) -> Result<()> {
        Recorder::log(self, topic, t_s, msg)
    }
}

/// An MCAP file being written.
pub struct Recorder {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    channels: BTreeMap<&'static str, u16>,
    counts: BTreeMap<String, u64>,
    seq: u32,
}

impl Recorder {
    /// Creates `path` (zstd-compressed chunks).
    pub fn create(path: &Path) -> Result<Self> {
        let file = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .library("mrfa")
            .create(BufWriter::new(file))
            .with_context(|| format!("cannot start the MCAP file {}", path.display()))?;
        Ok(Self { path: path.to_path_buf(), writer, channels: BTreeMap::new(), counts: BTreeMap::new(), seq: 0 })
    }

    fn channel(&mut self, topic: &Topic) -> Result<u16> {
        if let Some(&id) = self.channels.get(topic.name) {
            return Ok(id);
        }
        let schema = self.writer.add_schema(topic.schema, "jsonschema", topic.schema_json.as_bytes())?;
        let id = self.writer.add_channel(schema, topic.name, "json", &BTreeMap::new())?;
        self.channels.insert(topic.name, id);
        Ok(id)
    }

    /// Writes `msg` on `topic` at mission time `t_s`.
    pub fn log(&mut self, topic: &Topic, t_s: f64, msg: &Value) -> Result<()> {
        self.log_bytes(topic, nanos(t_s), &serde_json::to_vec(msg)?)
    }

    /// Writes an encoded message at `log_time_ns`.
    pub fn log_bytes(&mut self, topic: &Topic, log_time_ns: u64, data: &[u8]) -> Result<()> {
        let channel_id = self.channel(topic)?;
        self.seq = self.seq.wrapping_add(1);
        let header = mcap::records::MessageHeader { channel_id, sequence: self.seq, log_time: log_time_ns, publish_time: log_time_ns };
        self.writer.write_to_known_channel(&header, data).with_context(|| format!("cannot write to {}", self.path.display()))?;
        *self.counts.entry(topic.name.to_string()).or_default() += 1;
        Ok(())
    }

    /// Finishes the file; returns the message count per topic.
    pub fn finish(mut self) -> Result<BTreeMap<String, u64>> {
        self.writer.finish().with_context(|| format!("cannot finish {}", self.path.display()))?;
        Ok(self.counts)
    }
}

/// One message read back: (topic, log time [ns], JSON bytes).
pub type Message = (String, u64, Vec<u8>);

/// Every message of an MCAP file, in file order; the error names the file.
pub fn read(path: &Path) -> Result<Vec<Message>> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut out = Vec::new();
    for m in mcap::MessageStream::new(&bytes).with_context(|| format!("{}: not an MCAP file", path.display()))? {
        let m = m.with_context(|| format!("{}: damaged MCAP record", path.display()))?;
        out.push((m.channel.topic.clone(), m.log_time, m.data.into_owned()));
    }
    Ok(out)
}

/// The topic named `name`.
pub fn topic(name: &str) -> Option<&'static Topic> {
    TOPICS.iter().find(|t| t.name == name)
}

/// Writes `out` from the wire recording `wire` and `extra` messages, every message in log-time
/// order; returns the count per topic.
pub fn merge(wire: &Path, extra: Vec<(&'static Topic, f64, Value)>, out: &Path) -> Result<BTreeMap<String, u64>> {
    let mut all: Vec<(u64, &'static Topic, Vec<u8>)> = Vec::new();
    for (name, t, data) in read(wire)? {
        let topic = topic(&name).with_context(|| format!("{}: unknown topic {name}", wire.display()))?;
        all.push((t, topic, data));
    }
    for (topic, t_s, v) in extra {
        all.push((nanos(t_s), topic, serde_json::to_vec(&v)?));
    }
    all.sort_by_key(|(t, _, _)| *t);
    let mut rec = Recorder::create(out)?;
    for (t, topic, data) in all {
        rec.log_bytes(topic, t, &data)?;
    }
    rec.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recording_reads_back_in_order_with_its_schemas() {
        let dir = std::env::temp_dir().join(format!("mrfa-rec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let wire = dir.join("wire.mcap");
        let mut r = Recorder::create(&wire).unwrap();
        r.log(&SENSORS, 0.002, &serde_json::json!({ "tick": 2 })).unwrap();
        r.log(&LOG, 0.001, &foxglove::log(0.001, foxglove::level::INFO, "agent-4", "elected")).unwrap();
        assert_eq!(r.finish().unwrap()["/sensors"], 1);
        let out = dir.join("flight.mcap");
        let counts =
            merge(&wire, vec![(&TF, 0.0, foxglove::frame_transform(0.0, "world", "array", [0.0; 3], [1.0, 0.0, 0.0, 0.0]))], &out).unwrap();
        assert_eq!(counts.values().sum::<u64>(), 3);
        let back = read(&out).unwrap();
        let order: Vec<(&str, u64)> = back.iter().map(|(t, ns, _)| (t.as_str(), *ns)).collect();
        assert_eq!(order, vec![("/tf", 0), ("/log", 1_000_000), ("/sensors", 2_000_000)]);
        let bytes = std::fs::read(&out).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().expect("indexed");
        let schemas: Vec<String> = summary.channels.values().map(|c| c.schema.as_ref().unwrap().name.clone()).collect();
        assert!(schemas.contains(&"foxglove.FrameTransform".to_string()) && schemas.contains(&"foxglove.Log".to_string()));
        assert!(read(&dir.join("missing.mcap")).unwrap_err().to_string().contains("missing.mcap"));
        std::fs::write(dir.join("bad.mcap"), b"not mcap").unwrap();
        assert!(read(&dir.join("bad.mcap")).unwrap_err().to_string().contains("bad.mcap"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
