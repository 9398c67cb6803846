//! The README's two commands share one build (issue 13 item 6): every crate the run command
//! (`cargo run --release`, the `mrfa` package) builds is built by the test command
//! (`cargo test --workspace --release`) with the same features, so cargo reuses it instead of
//! building it a second time. Dev-dependencies are where that breaks: their features are
//! unified into the test build only (deploy/Cargo.toml turns them on for both).

use std::{collections::BTreeSet, path::Path, process::Command};

/// One unit cargo builds: a package at a version with one set of features. A package built for
/// the host (build scripts, proc macros) and for the target with different features is two.
type Unit = (String, String);

/// `cargo tree`'s units for one selection of packages and edges.
fn units(selection: &[&str], edges: &str) -> BTreeSet<Unit> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .current_dir(root)
        .args(["tree", "--offline", "--locked", "--prefix", "none", "-f", "{p}|{f}", "-e", edges])
        .args(selection)
        .output()
        .expect("cargo tree runs");
    assert!(out.status.success(), "cargo tree failed: {}", String::from_utf8_lossy(&out.stderr));
    parse(&String::from_utf8(out.stdout).unwrap())
}

/// Lines `name v1.2.3 (path)|f1,f2` (a repeated one ends in ` (*)`) into (name version, features).
fn parse(text: &str) -> BTreeSet<Unit> {
    text.lines()
        .filter_map(|l| l.split_once('|'))
        .map(|(package, features)| {
            let mut words = package.split_whitespace();
            let name = format!("{} {}", words.next().unwrap_or_default(), words.next().unwrap_or_default());
            (name, features.trim_end_matches(" (*)").to_owned())
        })
        .collect()
}

/// Units of the run build that the test build builds with other features.
fn differences(run: &BTreeSet<Unit>, test: &BTreeSet<Unit>) -> Vec<String> {
    run.difference(test)
        .map(|(package, features)| {
            let in_test: Vec<&str> = test.iter().filter(|(p, _)| p == package).map(|(_, f)| f.as_str()).collect();
            format!("{package} [{features}]: the test build has {in_test:?}")
        })
        .collect()
}

#[test]
fn the_test_build_reuses_every_crate_of_the_run_build() {
    let run = units(&["-p", "mrfa"], "normal,build");
    let test = units(&["--workspace"], "normal,build,dev");
    // The listing is the real dependency graph, not an empty one compared with itself.
    for heavy in ["zenoh", "nalgebra", "iceoryx2"] {
        assert!(run.iter().any(|(p, _)| p.starts_with(&format!("{heavy} "))), "{heavy} missing from the run build's tree");
    }
    assert!(test.iter().any(|(p, _)| p.starts_with("criterion ")), "the test build's tree lacks the dev-dependencies");
    let diff = differences(&run, &test);
    assert!(
        diff.is_empty(),
        "the test command would rebuild these crates of the run build (turn the features on in deploy/Cargo.toml):\n{}",
        diff.join("\n")
    );
}

#[test]
fn a_feature_that_only_the_tests_turn_on_is_reported() {
    let run = parse("zerocopy v0.8.66|simd\nmrfa v0.1.0 (/w/deploy)|\nregex-syntax v0.8.12|std\n");
    // regex-syntax is built twice in the test build (host and target); the run's unit is one of them.
    let test = parse(
        "zerocopy v0.8.66|derive,simd,zerocopy-derive\nmrfa v0.1.0 (/w/deploy)| (*)\ncriterion v0.8.2|\nregex-syntax v0.8.12|std\nregex-syntax v0.8.12|default,std\n",
    );
    assert_eq!(differences(&run, &test), ["zerocopy v0.8.66 [simd]: the test build has [\"derive,simd,zerocopy-derive\"]"]);
}
