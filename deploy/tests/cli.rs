//! The `mrfa` binary end to end: every command's JSON, and clear errors on bad input.

use serde_json::Value;
use std::{path::PathBuf, process::Command};

fn mrfa(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_mrfa")).args(args).output().expect("spawn mrfa");
    (out.status.success(), String::from_utf8_lossy(&out.stdout).into(), String::from_utf8_lossy(&out.stderr).into())
}

fn json(args: &[&str]) -> Value {
    let (ok, out, err) = mrfa(args);
    assert!(ok, "mrfa {args:?} failed: {err}");
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("mrfa {args:?}: not one JSON document ({e}): {out}"))
}

/// A scratch folder removed on drop.
struct Scratch(PathBuf);
impl Scratch {
    fn new(tag: &str) -> Self {
        let p = std::env::temp_dir().join(format!("mrfa-cli-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).unwrap();
        Self(p)
    }
    fn path(&self, f: &str) -> String {
        self.0.join(f).display().to_string()
    }
}
impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

#[test]
fn check_prints_the_model_of_mrfa1() {
    let v = json(&["check", "mrfa-1", "--json"]);
    assert_eq!(v["array"], "mrfa-1");
    assert_eq!(v["origin"], 4);
    assert_eq!(v["modules"].as_array().unwrap().len(), 6);
    approx::assert_abs_diff_eq!(f(&v["mass_kg"]), 1.41, epsilon = 1e-12);
    let j = &v["inertia_about_origin"];
    assert!(
        approx::abs_diff_eq!(f(&j[0][0]), 0.09635, epsilon = 5e-6)
            && approx::abs_diff_eq!(f(&j[1][1]), 0.18095, epsilon = 5e-6)
            && approx::abs_diff_eq!(f(&j[2][2]), 0.27730, epsilon = 5e-6)
    );
    assert_eq!(v["b_e1"].as_array().unwrap().len(), 4);
    assert_eq!(v["b_e1"][0].as_array().unwrap().len(), 6);
    assert_eq!(v["b_e2"][3], serde_json::json!([0.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    for u in v["hover_u"].as_array().unwrap() {
        approx::assert_abs_diff_eq!(f(u), 0.2882, epsilon = 1e-4);
    }
    assert_eq!(v["rank"], 4);
    assert!(f(&v["acai"]) > 0.0);
}

#[test]
fn check_about_another_origin_moves_the_inertia() {
    let a = json(&["check", "mrfa-1", "--origin", "1", "--json"]);
    assert_eq!(a["origin"], 1);
    assert!(f(&a["inertia_about_origin"][0][0]) > 0.09635 + 0.01);
}

#[test]
fn check_rejects_a_bad_file_naming_file_module_and_field() {
    let s = Scratch::new("bad");
    let path = s.path("bad.toml");
    std::fs::write(
        &path,
        "name = \"b\"\n[[modules]]\nid = 1\ncell = [0,0]\nhand = \"cw\"\n[[modules]]\nid = 1\ncell = [1,0]\nhand = \"ccw\"\n",
    )
    .unwrap();
    let (ok, _, err) = mrfa(&["check", &path]);
    assert!(!ok);
    assert!(err.contains("bad.toml") && err.contains("module 1") && err.contains("`id`"), "{err}");
    let (ok, _, err) = mrfa(&["check", "no-such-array"]);
    assert!(!ok && err.contains("no-such-array") && err.contains("mrfa-1"), "{err}");
}

#[test]
fn alloc_hovers_and_finds_the_corner_without_2_and_6() {
    let v = json(&["alloc", "mrfa-1", "--wrench", "13.8321,0,0,0", "--json"]);
    for u in v["u"].as_array().unwrap() {
        approx::assert_abs_diff_eq!(f(u), 0.2882, epsilon = 1e-4);
    }
    let v = json(&["alloc", "mrfa-1", "--wrench", "13.8321,0,0,0", "--failed", "2,6", "--bounded", "--json"]);
    let u: Vec<f64> = v["u"].as_array().unwrap().iter().map(f).collect();
    assert!(u.iter().all(|x| (0.0..=1.0).contains(x)), "{u:?}");
    assert_eq!((u[1], u[5]), (0.0, 0.0));
    let un: Vec<f64> = v["unattained"].as_array().unwrap().iter().map(f).collect();
    assert!(
        approx::abs_diff_eq!(un[0], 0.0, epsilon = 1e-9)
            && approx::abs_diff_eq!(un[1], 0.0, epsilon = 1e-9)
            && approx::abs_diff_eq!(un[2], 0.0, epsilon = 1e-9)
            && un[3].abs() > 1e-3,
        "{un:?}"
    );
    let v = json(&["alloc", "mrfa-1", "--wrench", "13.8321,0,0,0", "--stuck", "1=0.5", "--bounded", "--json"]);
    assert_eq!(f(&v["u"][0]), 0.5);
    let (ok, _, err) = mrfa(&["alloc", "mrfa-1", "--wrench", "1,0,0,0", "--failed", "9"]);
    assert!(!ok && err.contains("module 9"), "{err}");
}

#[test]
fn reaching_law_reports_the_bound_and_six_reach_times() {
    let v = json(&["reaching-law", "--json"]);
    approx::assert_abs_diff_eq!(f(&v["tmax_s"]), 1.48906, epsilon = 5e-6);
    let runs = v["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 6);
    for r in runs {
        assert!(f(&r["t_reach_s"]) < 1.489, "{r}");
    }
    let (ok, _, err) = mrfa(&["reaching-law", "--k3", "0.5"]);
    assert!(!ok && err.contains("k3"), "{err}");
}

#[test]
fn plant_runs_open_loop_from_a_command_csv() {
    let s = Scratch::new("plant");
    let csv = s.path("cmd.csv");
    std::fs::write(&csv, "t,u_1,u_2,u_3,u_4,u_5,u_6\n0,0.28816875,0.28816875,0.28816875,0.28816875,0.28816875,0.28816875\n").unwrap();
    let v = json(&["plant", "mrfa-1", "--commands", &csv, "--duration", "0.5", "--motor-tau", "0", "--json"]);
    let com = &v["com_in_array_m"];
    assert!(approx::abs_diff_eq!(f(&com[0]), 0.17321, epsilon = 1e-4) && approx::abs_diff_eq!(f(&com[1]), 0.0, epsilon = 1e-12), "{com}");
    let first = &v["samples"][0];
    assert_eq!(first["com_pos_m"], serde_json::json!([0.0, 0.0, 10.0]), "starts with its CoM at (0, 0, height)");
    let samples = v["samples"].as_array().unwrap();
    assert_eq!(samples.len(), 51, "every 10 ms");
    let last = samples.last().unwrap();
    assert!(approx::abs_diff_eq!(f(&last["com_pos_m"][2]), 10.0, epsilon = 1e-6), "uniform hover holds height: {last}");
    approx::assert_abs_diff_eq!(f(&last["t"]), 0.5, epsilon = 1e-9);
    assert_eq!(last["quat_wxyz"].as_array().unwrap().len(), 4);
    std::fs::write(&csv, "t,u_1,u_2\n0,0.1,0.1\n").unwrap();
    let (ok, _, err) = mrfa(&["plant", "mrfa-1", "--commands", &csv, "--duration", "0.1"]);
    assert!(!ok && err.contains("cmd.csv") && err.contains("columns"), "{err}");
}

#[test]
fn sim_writes_a_run_folder_and_prints_the_summary() {
    let s = Scratch::new("sim");
    let out = s.path("run");
    let v = json(&["sim", "--array", "mrfa-1", "--scenario", "flyable", "--out", &out, "--json"]);
    for key in
        ["accumulated_error", "max_abs_error", "final_state", "u_min", "u_max", "saturated_fraction", "unattained_fraction", "crashed"]
    {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    for k in ["z", "phi", "theta", "psi"] {
        assert!(v["accumulated_error"][k].is_f64() && v["max_abs_error"][k].is_f64());
    }
    assert_eq!(v["crashed"], false);
    for file in ["trajectory.csv", "summary.json", "tracking.png", "virtual_inputs.png", "motor_inputs.png"] {
        let p = PathBuf::from(&out).join(file);
        assert!(p.metadata().map(|m| m.len() > 200).unwrap_or(false), "{file} missing or empty");
    }
    let rows = mrfa_shared::logs::read_trajectory(&PathBuf::from(&out).join("trajectory.csv")).unwrap();
    assert_eq!(rows.len(), 20_500, "one row per 1 ms tick");
    assert!(rows.iter().all(|r| r.u.len() == 6), "u_1 … u_6 per row");
    assert!(approx::abs_diff_eq!(rows[1000].t_s, 1.001, epsilon = 1e-9) && rows[1000].armed, "{:?}", rows[1000]);
    let (ok, _, err) = mrfa(&["sim", "--scenario", "paper-a1", "--controller", "ref29", "--plant", "paper", "--model", "com"]);
    assert!(ok, "{err}");
}

#[test]
fn sim_swarm_flies_a_seed_and_a_broken_property_fails_with_its_replay() {
    let v = json(&["sim", "--swarm", "--seed", "483", "--json"]);
    assert_eq!(v["verdict"]["ok"], true, "{v}");
    assert_eq!(v["replay"], "mrfa sim --swarm --array mrfa-1 --seed 483");
    assert!(!v["schedule"]["steps"].as_array().unwrap().is_empty());
    assert!(v["elections"].as_u64().unwrap() >= 2, "the schedule forces a takeover: {v}");
    // Two sides of four may both lead under live4: the harness says so and exits non-zero.
    let s = Scratch::new("swarm");
    let scenario = s.path("swarm-live4.toml");
    std::fs::write(&scenario, format!("{}\n[election]\nrule = \"live4\"\n", include_str!("../scenarios/swarm.toml"))).unwrap();
    let (ok, out, err) = mrfa(&["sim", "--swarm", "--array", "hex-19", "--scenario", &scenario, "--seed", "1"]);
    assert!(!ok, "{out}");
    assert!(out.contains("FAILED") && out.contains("S4 at tick"), "{out}");
    assert!(err.contains("replay command"), "{err}");
    let (ok, out, _) = mrfa(&["sim", "--swarm", "--array", "hex-19", "--scenario", &scenario, "--seed", "0", "--count", "6"]);
    assert!(!ok);
    assert!(out.contains(&format!("replay: mrfa sim --swarm --array hex-19 --scenario {scenario} --seed 1")), "{out}");
}

#[test]
fn report_writes_the_paper_figures() {
    let s = Scratch::new("report");
    let out = s.path("paper");
    let v = json(&["report", "--out", &out, "--json"]);
    assert_eq!(v["figures"].as_array().unwrap().len(), 8);
    assert_eq!(v["table"].as_array().unwrap().len(), 6);
    let flyable = v["flyable"].as_array().unwrap();
    assert_eq!(flyable.len(), 8, "four arrays × origin and com models");
    assert!(flyable.iter().all(|r| r["crashed"] == false));
    for fig in v["figures"].as_array().unwrap() {
        assert!(PathBuf::from(&out).join(fig.as_str().unwrap()).exists());
    }
}

#[test]
fn help_explains_every_command() {
    let (ok, out, _) = mrfa(&["--help"]);
    assert!(ok);
    // Every command clap lists answers --help with its own usage; the list is read from the
    // top-level help, so a new command is covered without editing this test.
    let listed: Vec<&str> = out
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .collect();
    for cmd in [
        "check",
        "alloc",
        "reaching-law",
        "sim",
        "plant",
        "report",
        "verify",
        "fly",
        "up",
        "bench",
        "kill",
        "status",
        "replay",
        "record",
        "view",
    ] {
        assert!(listed.contains(&cmd), "--help lacks {cmd}: {listed:?}");
    }
    let bench = ["bench loop", "bench reconfig", "bench failover"];
    for cmd in listed.iter().map(|c| c.to_string()).chain(bench.iter().map(|c| c.to_string())) {
        let mut args: Vec<&str> = cmd.split(' ').collect();
        args.push("--help");
        let (ok, text, err) = mrfa(&args);
        assert!(ok && text.contains("Usage: mrfa"), "mrfa {cmd} --help: {text}{err}");
    }
    let (_, bench_help, _) = mrfa(&["bench", "--help"]);
    for sub in ["loop", "reconfig", "failover"] {
        assert!(bench_help.contains(sub), "bench --help lacks {sub}");
    }
}

#[test]
fn replay_of_a_folder_without_journals_names_what_is_missing() {
    let d = Scratch::new("replay");
    let (ok, _, err) = mrfa(&["replay", &d.path("nowhere")]);
    assert!(!ok && err.contains("nowhere/logs") && err.contains("cannot list"), "{err}");
    std::fs::create_dir_all(d.0.join("logs")).unwrap();
    std::fs::write(d.0.join("logs/plant-sim.log"), "").unwrap();
    let (ok, _, err) = mrfa(&["replay", &d.path("")]);
    assert!(!ok && err.contains("no coordinator journal"), "{err}");
    std::fs::write(d.0.join("logs/agent-4.journal"), [1, 0, 0, 0, 0x7f]).unwrap();
    let (ok, _, err) = mrfa(&["replay", &d.path("")]);
    assert!(!ok && err.contains("logs/agent-4.journal: byte 0:"), "{err}");
    let (ok, _, err) = mrfa(&["replay", &d.path(""), "--gains", "no-such-gains"]);
    assert!(!ok && err.contains("no-such-gains"), "{err}");
}
