//! `mrfa certs`: TLS material for the multi-host layout (deploy/README.md) and its tests: one
//! CA, router certificates for the addresses they listen on, client certificates by common name
//! (module-N, plant, launcher, ground-station) — the names the access control binds.

use anyhow::{Context, Result};
use rcgen::{BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair, KeyUsagePurpose};
use std::path::{Path, PathBuf};

/// A folder of PEM files: `ca.pem`, and `{name}.pem` / `{name}.key` per certificate.
pub struct Pki {
    /// The folder.
    pub dir: PathBuf,
}

fn leaf(issuer: &Issuer<'static, KeyPair>, cn: &str, sans: &[String], dir: &Path) -> Result<()> {
    let mut p = CertificateParams::new(sans.to_vec()).with_context(|| format!("{cn}: subject names {sans:?}"))?;
    p.distinguished_name.push(DnType::CommonName, cn);
    p.use_authority_key_identifier_extension = true;
    p.key_usages.push(KeyUsagePurpose::DigitalSignature);
    p.extended_key_usages = vec![ExtendedKeyUsagePurpose::ClientAuth, ExtendedKeyUsagePurpose::ServerAuth];
    let key = KeyPair::generate()?;
    let cert = p.signed_by(&key, issuer)?;
    std::fs::write(dir.join(format!("{cn}.pem")), cert.pem())?;
    std::fs::write(dir.join(format!("{cn}.key")), key.serialize_pem())?;
    Ok(())
}

impl Pki {
    /// A CA in `dir`, `routers` (name, addresses) and `clients` (common names).
    pub fn new(dir: &Path, routers: &[(&str, Vec<String>)], clients: &[&str]) -> Result<Self> {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let mut ca = CertificateParams::new(Vec::<String>::new())?;
        ca.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
        ca.distinguished_name.push(DnType::CommonName, "mrfa test CA");
        ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::DigitalSignature, KeyUsagePurpose::CrlSign];
        let ca_key = KeyPair::generate()?;
        std::fs::write(dir.join("ca.pem"), ca.self_signed(&ca_key)?.pem())?;
        // The CA key is not kept: certificates for more modules come from a new run.
        let issuer = Issuer::new(ca, ca_key);
        for (name, sans) in routers {
            leaf(&issuer, name, sans, dir)?;
        }
        for cn in clients {
            leaf(&issuer, cn, &[], dir)?;
        }
        Ok(Self { dir: dir.to_path_buf() })
    }

    fn path(&self, file: &str) -> String {
        self.dir.join(file).display().to_string()
    }

    /// `--zenoh-set` values for a client with certificate `cn` (None: no client certificate).
    pub fn client_sets(&self, cn: Option<&str>) -> Vec<String> {
        let mut v = vec![format!("transport/link/tls/root_ca_certificate=\"{}\"", self.path("ca.pem"))];
        match cn {
            Some(cn) => {
                v.push(format!("transport/link/tls/connect_certificate=\"{}\"", self.path(&format!("{cn}.pem"))));
                v.push(format!("transport/link/tls/connect_private_key=\"{}\"", self.path(&format!("{cn}.key"))));
            }
            None => {
                v.push("transport/link/tls/connect_certificate=null".into());
                v.push("transport/link/tls/connect_private_key=null".into());
            }
        }
        v
    }

    /// `--set` values for router `name`.
    pub fn router_sets(&self, name: &str) -> Vec<String> {
        let (pem, key) = (self.path(&format!("{name}.pem")), self.path(&format!("{name}.key")));
        vec![
            format!("transport/link/tls/root_ca_certificate=\"{}\"", self.path("ca.pem")),
            format!("transport/link/tls/listen_certificate=\"{pem}\""),
            format!("transport/link/tls/listen_private_key=\"{key}\""),
            format!("transport/link/tls/connect_certificate=\"{pem}\""),
            format!("transport/link/tls/connect_private_key=\"{key}\""),
        ]
    }
}

/// A shipped multi-host config (in the source tree).
pub fn multihost(file: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("zenoh/multihost").join(file).display().to_string()
}

/// Transport arguments of a client of `router` with certificate `cn` (`{id}` allowed).
pub fn client_args(pki: &Pki, router: &str, cn: Option<&str>) -> Vec<String> {
    let mut a = vec![
        "--transport".into(),
        "zenoh".into(),
        "--zenoh-config".into(),
        multihost("client.json5"),
        "--zenoh-connect".into(),
        router.into(),
    ];
    for s in pki.client_sets(cn) {
        a.extend(["--zenoh-set".into(), s]);
    }
    a
}

/// A TOML string array.
pub fn toml_list(items: &[String]) -> String {
    format!("[{}]", items.iter().map(|s| format!("{s:?}")).collect::<Vec<_>>().join(", "))
}
