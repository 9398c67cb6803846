//! Every file shipped in deploy/ loads, and every scenario's array and gain set resolve.

use mrfa::files;
use std::path::PathBuf;

fn shipped(dir: &str) -> Vec<PathBuf> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../deploy").join(dir);
    let mut v: Vec<PathBuf> =
        std::fs::read_dir(&root).unwrap().map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|e| e == "toml")).collect();
    v.sort();
    assert!(!v.is_empty(), "no files in {}", root.display());
    v
}

#[test]
fn every_shipped_array_file_loads() {
    for p in shipped("arrays") {
        let a = mrfa_shared::array::ArrayConfig::from_file(&p).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(Some(a.name.as_str()), p.file_stem().and_then(|s| s.to_str()), "file name = array name");
    }
}

#[test]
fn every_shipped_gain_set_loads() {
    for p in shipped("params") {
        array_coordinator::control::gains::GainSet::from_file(&p).unwrap_or_else(|e| panic!("{e}"));
    }
}

#[test]
fn every_shipped_scenario_loads_with_its_array_and_gains() {
    for p in shipped("scenarios") {
        let s = mrfa_shared::scenario::Scenario::from_file(&p).unwrap_or_else(|e| panic!("{e}"));
        files::load_array(&s.array).unwrap_or_else(|e| panic!("{}: array {}: {e}", p.display(), s.array));
        files::load_gains(&s.control.gains).unwrap_or_else(|e| panic!("{}: gains {}: {e}", p.display(), s.control.gains));
    }
}

#[test]
fn the_embedded_copies_are_the_shipped_files() {
    for (dir, table) in [("arrays", files::ARRAYS), ("scenarios", files::SCENARIOS), ("params", files::GAINS)] {
        let on_disk = shipped(dir);
        assert_eq!(on_disk.len(), table.len(), "{dir}: every shipped file is embedded");
        for (name, text) in table {
            let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../deploy").join(dir).join(format!("{name}.toml"));
            assert_eq!(std::fs::read_to_string(&path).unwrap(), *text);
        }
    }
}

#[test]
fn the_most_central_module_of_mrfa1_is_module_4() {
    // The election rule (ARCHITECTURE.md §3) picks the paper's origin.
    let a = files::load_array("mrfa-1").unwrap();
    let cells: Vec<_> = a.modules.iter().map(|m| m.cell).collect();
    let ids: Vec<_> = a.modules.iter().map(|m| m.id).collect();
    assert_eq!(ids[mrfa_shared::lattice::most_central(&cells, &ids).unwrap()], 4);
    let hex = files::load_array("hex-19").unwrap();
    assert_eq!(hex.module(hex.origin).unwrap().cell, mrfa_shared::Cell::new(0, 0));
    // hex-61: every cell of the radius-4 hexagon once, 31 cw and 30 ccw, origin the centre.
    let big = files::load_array("hex-61").unwrap();
    assert_eq!(big.modules.len(), 61);
    assert!(big.modules.iter().all(|m| m.cell.q.abs().max(m.cell.r.abs()).max((m.cell.q + m.cell.r).abs()) <= 4));
    let cells: std::collections::BTreeSet<(i32, i32)> = big.modules.iter().map(|m| (m.cell.q, m.cell.r)).collect();
    assert_eq!(cells.len(), 61, "no cell twice");
    let cw = big.modules.iter().filter(|m| m.hand == mrfa_shared::Hand::Cw).count();
    assert_eq!((cw, 61 - cw), (31, 30));
    assert_eq!(big.module(big.origin).unwrap().cell, mrfa_shared::Cell::new(0, 0));
}
