//! The module-agent binary refuses bad start-up input with a clear error.

use std::process::Command;

fn agent(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_module-agent")).args(args).output().unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stderr).into())
}

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

#[test]
fn an_id_that_is_not_in_the_array_file_is_refused() {
    let a = format!("{ROOT}/deploy/arrays/mrfa-1.toml");
    let s = format!("{ROOT}/deploy/scenarios/flyable.toml");
    let g = format!("{ROOT}/deploy/params/fly.toml");
    let (ok, err) = agent(&["--array", &a, "--id", "9", "--scenario", &s, "--gains", &g]);
    assert!(!ok && err.contains("module 9") && err.contains("mrfa-1.toml"), "{err}");
}

#[test]
fn a_bad_instance_name_is_refused() {
    let a = format!("{ROOT}/deploy/arrays/mrfa-1.toml");
    let s = format!("{ROOT}/deploy/scenarios/flyable.toml");
    let g = format!("{ROOT}/deploy/params/fly.toml");
    let (ok, err) = agent(&["--array", &a, "--id", "1", "--scenario", &s, "--gains", &g, "--instance", "Bad Name"]);
    assert!(!ok && err.contains("--instance"), "{err}");
}

#[test]
fn the_build_id_is_printed_for_the_launcher() {
    let out = Command::new(env!("CARGO_BIN_EXE_module-agent")).arg("--build-id").output().unwrap();
    assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), module_agent::cli::BUILD_ID);
}
