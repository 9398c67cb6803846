// The build id of a process binary: a hash of the sources of the crates it is built from.
// `include!`d by the build scripts of module-agent, plant-sim and mrfa (deploy), so that each
// crate hashes only itself and the crates below it: editing one crate rebuilds only the crates
// above it. The launcher (mrfa) computes the ids its sibling binaries must print
// (`--build-id`) with this same function, and never spawns a stale one.

/// FNV-1a over the relative path and contents of every `.rs` / `.toml` file under each
/// crate's `src/` plus its `Cargo.toml`; tells Cargo to rerun when any of them changes.
fn build_id(crates: &[&str]) -> String {
    use std::path::{Path, PathBuf};
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else { return };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs" || x == "toml") {
                out.push(p);
            }
        }
    }
    let root = Path::new(&std::env::var("CARGO_MANIFEST_DIR").expect("set by cargo")).join("..");
    let mut files = Vec::new();
    for krate in crates {
        let src = root.join(krate).join("src");
        println!("cargo:rerun-if-changed={}", src.display());
        println!("cargo:rerun-if-changed={}", root.join(krate).join("Cargo.toml").display());
        walk(&src, &mut files);
        files.push(root.join(krate).join("Cargo.toml"));
    }
    files.sort();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for f in &files {
        for b in f.strip_prefix(&root).unwrap_or(f).to_string_lossy().bytes().chain(std::fs::read(f).unwrap_or_default()) {
            h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
        }
    }
    format!("{h:016x}")
}

/// The crates each process binary is built from (each list ends with the binary's own crate).
#[allow(dead_code)]
const AGENT_CRATES: &[&str] = &["shared", "array-coordinator", "module-agent"];
#[allow(dead_code)]
const PLANT_CRATES: &[&str] = &["shared", "plant-sim"];
