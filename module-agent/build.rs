//! MRFA_BUILD_ID: the hash of the sources this binary is built from (build-support/build_id.rs).
include!("../build-support/build_id.rs");

fn main() {
    println!("cargo:rustc-env=MRFA_BUILD_ID={}", build_id(AGENT_CRATES));
}
