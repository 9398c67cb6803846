//! Zenoh access control for a multi-host array (deploy/zenoh/multihost/router.json5): which
//! certificate (by common name) may publish on which keys. Default deny: a certificate of the
//! array's CA with an unknown name may subscribe, never publish, declare a token or forge a
//! presence.

use serde_json::{Value, json};

/// Common name of module `id`'s certificate.
pub fn module_cn(id: u16) -> String {
    format!("module-{id}")
}

/// Common names of the routers a deployment uses (one per host).
pub fn router_cns(hosts: usize) -> Vec<String> {
    (1..=hosts).map(|h| format!("router-{h}")).collect()
}

/// What anyone known may send the router: interest in keys (subscriptions, liveliness).
const READ: [&str; 4] = ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query", "query"];
/// What the router may send anyone known: data, tokens, and the declarations a publisher needs
/// to know where to send (Zenoh routes by interest: without them nothing flows).
const DELIVER: [&str; 9] = [
    "put",
    "delete",
    "liveliness_token",
    "reply",
    "declare_subscriber",
    "declare_liveliness_subscriber",
    "declare_queryable",
    "liveliness_query",
    "query",
];
/// What only named certificates may send, on their own keys.
const WRITE: [&str; 3] = ["put", "delete", "liveliness_token"];

fn rule(id: &str, messages: &[&str], flows: &[&str], keys: &[String]) -> Value {
    json!({ "id": id, "messages": messages, "flows": flows, "permission": "allow", "key_exprs": keys })
}

fn subject(id: &str, cns: &[String]) -> Value {
    json!({ "id": id, "cert_common_names": cns })
}

fn keys(segments: &[String]) -> Vec<String> {
    segments.iter().map(|s| format!("mrfa/*/{s}")).collect()
}

/// The `access_control` section for modules `ids` and `hosts` routers.
pub fn access_control(ids: &[u16], hosts: usize) -> Value {
    let everyone: Vec<String> =
        ["plant", "launcher", "ground-station"].iter().map(|s| s.to_string()).chain(ids.iter().map(|&i| module_cn(i))).collect();
    let mut rules = vec![
        rule("read", &READ, &["ingress"], &["mrfa/**".into()]),
        rule("deliver", &DELIVER, &["egress"], &["mrfa/**".into()]),
        rule("router", &[DELIVER.as_slice(), &["declare_queryable"]].concat(), &["ingress", "egress"], &["**".into()]),
        rule("plant", &WRITE, &["ingress"], &keys(&["sensors".into(), "world/response".into(), "events".into(), "alive/plant".into()])),
        rule(
            "launcher",
            &WRITE,
            &["ingress"],
            &keys(&["world/request".into(), "admin/request".into(), "supervisor/**".into(), "events".into(), "alive/launcher".into()]),
        ),
    ];
    let mut subjects = vec![
        subject("everyone", &everyone),
        subject("routers", &router_cns(hosts)),
        subject("plant", &["plant".into()]),
        subject("launcher", &["launcher".into()]),
    ];
    let mut policies = vec![
        json!({ "rules": ["read", "deliver"], "subjects": ["everyone"] }),
        json!({ "rules": ["router"], "subjects": ["routers"] }),
        json!({ "rules": ["plant"], "subjects": ["plant"] }),
        json!({ "rules": ["launcher"], "subjects": ["launcher"] }),
    ];
    for &id in ids {
        let name = module_cn(id);
        let own = [
            format!("presence/{id}"),
            format!("motor/{id}"),
            format!("alive/agent-{id}"),
            "command".into(),
            "events".into(),
            "admin/response".into(),
        ];
        rules.push(rule(&name, &WRITE, &["ingress"], &keys(&own)));
        subjects.push(subject(&name, std::slice::from_ref(&name)));
        policies.push(json!({ "rules": [name.clone()], "subjects": [name] }));
    }
    json!({ "enabled": true, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies })
}
