//! `mrfa certs` and `mrfa zenoh-acl`: what a multi-host array's routers and clients need.

use crate::args::CertsArgs;
use anyhow::{Context, Result};

/// `mrfa certs`: a CA, one certificate per router and per client name.
pub fn certs(a: CertsArgs) -> Result<()> {
    let mut routers = Vec::new();
    for r in &a.router {
        let (name, addrs) = r.split_once('=').with_context(|| format!("--router {r:?}: expected NAME=ADDRESS,ADDRESS"))?;
        routers.push((name, addrs.split(',').map(str::to_string).collect::<Vec<_>>()));
    }
    let mut clients: Vec<String> =
        mrfa::router::parse_ids(&a.modules)?.iter().map(|&i| mrfa_shared::transport::acl::module_cn(i)).collect();
    clients.extend(if a.client.is_empty() { vec!["plant".into(), "launcher".into(), "ground-station".into()] } else { a.client });
    let names: Vec<&str> = clients.iter().map(String::as_str).collect();
    mrfa::certs::Pki::new(&a.out, &routers, &names)?;
    println!("wrote ca.pem and {} certificates to {}", routers.len() + names.len(), a.out.display());
    Ok(())
}

/// `mrfa zenoh-acl`: the access-control section of router.json5.
pub fn zenoh_acl(modules: &str, hosts: usize) -> Result<()> {
    let ids = mrfa::router::parse_ids(modules)?;
    println!("{}", serde_json::to_string_pretty(&mrfa_shared::transport::acl::access_control(&ids, hosts))?);
    Ok(())
}
