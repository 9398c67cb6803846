//! `mrfa record NAME --out FILE.mcap [--duration S]`: taps a running array over either
//! transport through its public channels only, until the duration ends, the array stops, or
//! Ctrl-C; and the recording step of `mrfa fly` (the tap runs as this command, the plant's
//! truth is merged in after the flight).

use super::{Recorder, TOPICS, merge, tap::Tap, tap::TapStats, truth};
use crate::flight::TruthRow;
use anyhow::{Context, Result};
use mrfa_shared::{params::ModuleParams, scenario::Scenario, transport::any::TransportArgs};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::{
    collections::BTreeMap,
    io::Write,
    path::Path,
    sync::atomic::Ordering,
    time::{Duration, Instant},
};

/// What a recording holds.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct RecordingSummary {
    /// The file.
    pub file: String,
    /// Messages per topic.
    pub messages: BTreeMap<String, u64>,
    /// Sensor frames the tap never saw between its first and last (an observer is not waited
    /// for: a transport drops for it when it falls behind).
    pub sensor_frames_missed: u64,
    /// Whether the wire channels are in (false: the tap did not run; truth and tracking only).
    pub wire_channels: bool,
}

/// Records `array` to `out` (`report`: where to write the summary as JSON, else stdout).
pub fn record(array: &str, out: &Path, duration_s: Option<f64>, targs: &TransportArgs, report: Option<&Path>) -> Result<RecordingSummary> {
    let shutdown = mrfa_shared::shutdown_on_signals()?;
    let (t, _) = crate::live::open_running(array, "record", targs)?;
    let mut tap = Tap::open(&t, array, ModuleParams::default().side_m)?;
    let mut rec = Recorder::create(out)?;
    // An observer: never raised (the launcher records every process's grant).
    println!("realtime: normal scheduling (an observer, never raised)");
    println!("ready");
    std::io::stdout().flush()?;
    let until = duration_s.map(|d| Instant::now() + Duration::from_secs_f64(d.max(0.0)));
    tap.follow(&t, array, "record", &mut rec, || !shutdown.load(Ordering::Relaxed) && until.is_none_or(|u| Instant::now() < u))?;
    let stats: TapStats = tap.stats.clone();
    let messages = rec.finish()?;
    let s = RecordingSummary {
        file: out.display().to_string(),
        messages,
        sensor_frames_missed: stats.sensor_frames_missed,
        wire_channels: true,
    };
    match report {
        Some(p) => std::fs::write(p, serde_json::to_string_pretty(&s)?).with_context(|| format!("cannot write {}", p.display()))?,
        None => println!("{}", serde_json::to_string_pretty(&s)?),
    }
    Ok(s)
}

/// Where `mrfa fly`'s tap writes, and its report (in the run folder).
pub const WIRE_FILE: &str = "logs/wire.mcap";
/// The tap's report.
pub const WIRE_REPORT: &str = "logs/recorder.json";

/// After a flight: `run/flight.mcap` from the tap's recording and the plant's truth, every
/// message in mission-time order; the tap's file is removed once merged.
pub fn finish_flight(run: &Path, truth_rows: &[TruthRow], scenario: &Scenario, centre: Vector3<f64>) -> Result<RecordingSummary> {
    let out = run.join("flight.mcap");
    let extra = truth::messages(truth_rows, scenario, centre);
    let wire = run.join(WIRE_FILE);
    let report: Option<RecordingSummary> = std::fs::read_to_string(run.join(WIRE_REPORT)).ok().and_then(|t| serde_json::from_str(&t).ok());
    let (messages, wire_channels) = if wire.is_file() {
        (merge(&wire, extra, &out)?, true)
    } else {
        let mut rec = Recorder::create(&out)?;
        for (topic, t_s, v) in extra {
            rec.log(topic, t_s, &v)?;
        }
        (rec.finish()?, false)
    };
    if wire_channels {
        std::fs::remove_file(&wire).ok();
    }
    debug_assert!(messages.keys().all(|k| TOPICS.iter().any(|t| t.name == k)));
    Ok(RecordingSummary {
        file: out.display().to_string(),
        messages,
        sensor_frames_missed: report.map_or(0, |r| r.sensor_frames_missed),
        wire_channels,
    })
}
