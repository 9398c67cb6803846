//! Computes BUILD_ID: a hash of every source file of the workspace's process crates, so the
//! launcher can tell whether a sibling `plant-sim` / `module-agent` binary was built from the
//! same sources as itself (a stale one is never spawned).

use std::{
    fs,
    path::{Path, PathBuf},
};

fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            walk(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs" || x == "toml") {
            out.push(p);
        }
    }
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut files = Vec::new();
    for krate in ["shared", "array-coordinator", "plant-sim", "module-agent", "deploy"] {
        let src = root.join(krate).join("src");
        println!("cargo:rerun-if-changed={}", src.display());
        walk(&src, &mut files);
        files.push(root.join(krate).join("Cargo.toml"));
    }
    files.sort();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for f in &files {
        for b in f.strip_prefix(&root).unwrap_or(f).to_string_lossy().bytes().chain(fs::read(f).unwrap_or_default()) {
            h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
        }
    }
    println!("cargo:rustc-env=MRFA_BUILD_ID={h:016x}");
}
