//! The build ids the launcher expects of its sibling `module-agent` and `plant-sim` binaries
//! (build-support/build_id.rs): a stale sibling is never spawned.
include!("../build-support/build_id.rs");

fn main() {
    println!("cargo:rustc-env=MRFA_AGENT_BUILD_ID={}", build_id(AGENT_CRATES));
    println!("cargo:rustc-env=MRFA_PLANT_BUILD_ID={}", build_id(PLANT_CRATES));
}
