//! Every Zenoh config we ship (shared/zenoh, deploy/zenoh) obeys the network rules (TRANSPORT.md pitfalls 1 and 2):
//! multicast and gossip scouting off, explicit endpoints and no wildcard listener, the same
//! lease everywhere; the multi-host router's access control is the generated one.

use mrfa_shared::transport::{
    acl,
    zenoh::{ZenohOptions, check_config, json, lease_ms, load_config},
};
use std::path::{Path, PathBuf};

fn shipped() -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "json5") {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    // The transport's built-in defaults (shared/zenoh) and the multi-host deployment's configs.
    for dir in ["../shared/zenoh", "../deploy/zenoh"] {
        walk(&Path::new(env!("CARGO_MANIFEST_DIR")).join(dir), &mut out);
    }
    out.sort();
    out
}

fn load(p: &Path) -> zenoh::Config {
    load_config(&ZenohOptions { config: Some(p.to_path_buf()), ..Default::default() }, "{}")
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn every_shipped_config_turns_scouting_off_uses_explicit_endpoints_and_one_lease() {
    let files = shipped();
    assert!(files.len() >= 5, "configs found: {files:?}");
    let mut leases = Vec::new();
    for p in &files {
        let c = load(p);
        check_config(&c).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        assert_eq!(json(&c, "scouting/multicast/enabled"), serde_json::Value::Bool(false), "{}", p.display());
        assert_eq!(json(&c, "scouting/gossip/enabled"), serde_json::Value::Bool(false), "{}", p.display());
        let text = std::fs::read_to_string(p).unwrap();
        assert!(!text.contains("0.0.0.0") && !text.contains("[::]"), "{}: a wildcard address", p.display());
        if p.parent().unwrap().ends_with("ground") {
            // A ground station's session keeps Zenoh's default transport (it is what a third
            // party runs): universal with QoS, the default lease. The relay's side may only
            // shorten how long its own full queues wait before they drop.
            assert_eq!(json(&c, "transport/unicast/qos/enabled"), serde_json::Value::Bool(true), "{}", p.display());
            assert_eq!(json(&c, "transport/unicast/lowlatency"), serde_json::Value::Bool(false), "{}", p.display());
            let settings: String = text.lines().filter(|l| !l.trim_start().starts_with("//")).collect::<Vec<_>>().join("\n");
            for negotiated in ["lowlatency", "qos", "lease", "keep_alive", "batch_size"] {
                assert!(
                    !settings.contains(negotiated),
                    "{}: the ground configs keep Zenoh's default transport ({negotiated})",
                    p.display()
                );
            }
            if p.file_name().unwrap() == "client.json5" {
                assert!(!settings.contains("transport:"), "{}: a third party's config sets no transport", p.display());
            }
            continue;
        }
        leases.push((p.file_name().unwrap().to_string_lossy().to_string(), lease_ms(&c), json(&c, "transport/link/tx/keep_alive")));
    }
    let first = (leases[0].1, leases[0].2.clone());
    assert!(first.0.is_some(), "lease set explicitly: {leases:?}");
    assert!(leases.iter().all(|l| (l.1, l.2.clone()) == first), "one lease and keep-alive everywhere: {leases:?}");
}

#[test]
fn the_configs_of_one_deployment_speak_one_transport() {
    // Lowlatency is negotiated per link: a QoS client of a lowlatency peer got a mixed link that
    // stopped delivering after seconds (issue 15). Loopback configs are all lowlatency without
    // QoS; the multi-host ones all keep the default (QoS priorities across the network), and so
    // do the ground endpoint's (shared/zenoh/ground: sessions with Zenoh's default settings).
    let mut flavours: std::collections::BTreeMap<PathBuf, Vec<(String, serde_json::Value, serde_json::Value)>> = Default::default();
    for p in shipped() {
        let c = load(&p);
        let f = (
            p.file_name().unwrap().to_string_lossy().to_string(),
            json(&c, "transport/unicast/lowlatency"),
            json(&c, "transport/unicast/qos/enabled"),
        );
        flavours.entry(p.parent().unwrap().to_path_buf()).or_default().push(f);
    }
    for (dir, fs) in &flavours {
        assert!(fs.iter().all(|f| (&f.1, &f.2) == (&fs[0].1, &fs[0].2)), "{}: {fs:?}", dir.display());
        let lowlatency = fs[0].1 == serde_json::Value::Bool(true);
        assert_eq!(lowlatency, !dir.ends_with("multihost") && !dir.ends_with("ground"), "{}: {fs:?}", dir.display());
    }
}

#[test]
fn a_config_that_scouts_or_names_no_endpoint_is_refused_with_the_field() {
    let dir = std::env::temp_dir().join(format!("mrfa-zcfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (text, needle) in [
        (r#"{ mode: "peer", listen: { endpoints: ["tcp/127.0.0.1:7447"] } }"#, "scouting/multicast/enabled must be false"),
        (
            r#"{ mode: "peer", scouting: { multicast: { enabled: false } }, listen: { endpoints: ["tcp/127.0.0.1:7447"] } }"#,
            "scouting/gossip/enabled",
        ),
        (
            r#"{ mode: "peer", scouting: { multicast: { enabled: false }, gossip: { enabled: false } }, listen: { endpoints: [] } }"#,
            "no explicit endpoint",
        ),
        (
            r#"{ mode: "peer", scouting: { multicast: { enabled: false }, gossip: { enabled: false } }, listen: { endpoints: ["tcp/0.0.0.0:7447"] } }"#,
            "wildcard",
        ),
    ] {
        let p = dir.join("bad.json5");
        std::fs::write(&p, text).unwrap();
        let e = load_config(&ZenohOptions { config: Some(p.clone()), ..Default::default() }, "{}").unwrap_err().to_string();
        assert!(e.contains(needle) && e.contains("bad.json5"), "{e:?} should name {needle:?} and the file");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_multihost_router_access_control_is_the_generated_one() {
    let c = load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/zenoh/multihost/router.json5"));
    let shipped = json(&c, "access_control");
    let generated = acl::access_control(&[1, 2, 3, 4, 5, 6], 4);
    // Zenoh's parsed form adds defaults; compare the parts we generate.
    for key in ["enabled", "default_permission"] {
        assert_eq!(shipped[key], generated[key], "{key}");
    }
    for list in ["rules", "subjects", "policies"] {
        let (s, g) = (shipped[list].as_array().unwrap(), generated[list].as_array().unwrap());
        assert_eq!(s.len(), g.len(), "{list}: regenerate with `mrfa zenoh-acl --modules 1-6 --hosts 4`");
        for (a, b) in s.iter().zip(g) {
            for (k, v) in b.as_object().unwrap() {
                assert_eq!(&a[k], v, "{list}: {k}");
            }
        }
    }
}
