//! What every process of a flight dropped, by reason (summary.json `drops`): the plant's
//! plant.json and each agent's report (`module-agent --report`, logs/agent-N[.K].json). An
//! agent that was SIGKILLed writes none; a report that is not valid JSON is an error naming it.

use anyhow::{Context, Result};
use mrfa_shared::transport::DropReport;
use std::path::Path;

/// The plant's drops (from plant.json) and every agent report in `out/logs`, in file order.
pub fn gather(out: &Path, plant: &serde_json::Value) -> Result<Vec<DropReport>> {
    let plant_report = DropReport {
        process: "plant-sim".into(),
        rejects: serde_json::from_value(plant["rejects"].clone()).context("plant.json: field rejects")?,
        stale_commands: 0,
        transport: serde_json::from_value(plant["transport_drops"].clone()).context("plant.json: field transport_drops")?,
        allocations: match plant.get("allocations") {
            Some(a) => [("plant".to_string(), serde_json::from_value(a.clone()).context("plant.json: field allocations")?)].into(),
            None => Default::default(),
        },
        cpu: plant.get("cpu").and_then(|c| serde_json::from_value(c.clone()).ok()),
    };
    let mut files: Vec<_> = std::fs::read_dir(out.join("logs"))
        .with_context(|| format!("failed to read {}", out.join("logs").display()))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "json") && p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("agent-")))
        .collect();
    files.sort();
    let mut reports = vec![plant_report];
    for f in files {
        let text = std::fs::read_to_string(&f).with_context(|| format!("failed to read {}", f.display()))?;
        reports.push(serde_json::from_str(&text).with_context(|| format!("{}: not a drop report", f.display()))?);
    }
    Ok(reports)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reports_are_gathered_and_a_bad_one_is_named() {
        let dir = std::env::temp_dir().join(format!("mrfa-drops-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("logs")).unwrap();
        let agent = DropReport { process: "agent-4".into(), stale_commands: 3, ..Default::default() };
        std::fs::write(dir.join("logs/agent-4.json"), serde_json::to_string(&agent).unwrap()).unwrap();
        std::fs::write(dir.join("logs/agent-4.log"), "not a report").unwrap();
        let plant = serde_json::json!({
            "rejects": {"foreign_array": 1, "wire_version": 0, "non_finite": 2, "unknown_module": 0},
            "transport_drops": {"decode_failures": 5, "key_mismatches": 0, "queue_overflows": 7},
        });
        let r = gather(&dir, &plant).unwrap();
        assert_eq!(r.len(), 2);
        assert_eq!((r[0].process.as_str(), r[0].rejects.non_finite, r[0].transport.decode_failures), ("plant-sim", 2, 5));
        assert_eq!(r[1], agent);
        std::fs::write(dir.join("logs/agent-5.1.json"), "{").unwrap();
        let e = format!("{:#}", gather(&dir, &plant).unwrap_err());
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(e.contains("agent-5.1.json: not a drop report"), "{e}");
    }
}
