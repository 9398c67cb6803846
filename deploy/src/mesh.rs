//! A flight's transport as every process gets it: the same arguments for all (iceoryx2, or
//! Zenoh with the user's config), or a loopback mesh of Zenoh peers with one port per process.

use anyhow::{Result, anyhow, bail};
use mrfa_shared::transport::any::{TransportArgs, TransportKind};

/// A process's place in a flight's Zenoh mesh.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Slot {
    /// The launcher (port `base`: where `mrfa echo | status | kill …` connect as clients).
    Launcher,
    /// plant-sim (`base + 1`).
    Plant,
    /// The agent of a module (`base + 1 + id`).
    Agent(u16),
}

/// Module ids whose mesh ports are checked free at launch (attached modules beyond it still
/// get `base + 1 + id`, unchecked).
const MESH_IDS: u16 = mrfa_shared::transport::ports::MESH_PORTS - 2;

/// The transport of a flight. iceoryx2, or Zenoh with the user's config (routed layouts): every
/// process gets the same arguments. Zenoh on this host without a config: a mesh of peers on
/// loopback, each listening on its slot's port and connecting to the others' — no hop, no router.
#[derive(Debug, Clone)]
pub enum FlightTransport {
    /// The same arguments for every process.
    Same(TransportArgs),
    /// A loopback peer mesh from port `base`.
    Mesh {
        /// The user's arguments (transport zenoh).
        args: TransportArgs,
        /// Port of the launcher's slot.
        base: u16,
        /// The range's reservation while the flight lives (none when the user chose the port).
        _reserved: Option<std::sync::Arc<mrfa_shared::transport::ports::ReservedPorts>>,
    },
}

impl FlightTransport {
    /// For `fly` (`fixed_port` false: a free range) or `up` (the launcher on 7447, or on the port of
    /// `--zenoh-listen tcp/127.0.0.1:PORT`).
    pub fn new(args: &TransportArgs, fixed_port: bool) -> Result<Self> {
        if args.transport != TransportKind::Zenoh || args.zenoh_config.is_some() || !args.zenoh_connect.is_empty() {
            return Ok(Self::Same(args.clone()));
        }
        let asked = args.zenoh_listen.first().map(|e| {
            e.strip_prefix("tcp/127.0.0.1:")
                .and_then(|p| p.parse::<u16>().ok())
                .ok_or_else(|| anyhow!("--zenoh-listen {e}: the mesh needs tcp/127.0.0.1:PORT"))
        });
        let width = MESH_IDS + 2;
        let (base, reserved) = match asked {
            Some(p) => (p?, None),
            None if fixed_port => (7447, None),
            None => {
                let r = mrfa_shared::transport::ports::reserve_loopback_range(width)?;
                (r.base, Some(std::sync::Arc::new(r)))
            }
        };
        let free = (0..width).all(|i| base.checked_add(i).is_some_and(|p| std::net::TcpListener::bind(("127.0.0.1", p)).is_ok()));
        if !free {
            bail!(
                "loopback ports {base}..{} are not all free (the Zenoh mesh of this array needs them); pick another --zenoh-listen",
                base + MESH_IDS + 1
            );
        }
        Ok(Self::Mesh { args: TransportArgs { zenoh_listen: Vec::new(), ..args.clone() }, base, _reserved: reserved })
    }

    fn port(base: u16, slot: Slot) -> u16 {
        match slot {
            Slot::Launcher => base,
            Slot::Plant => base + 1,
            Slot::Agent(id) => base + 1 + id,
        }
    }

    /// The arguments of the process in `me`, whose peers are `others`.
    pub fn args_for(&self, me: Slot, others: &[Slot]) -> TransportArgs {
        match self {
            Self::Same(a) => a.clone(),
            Self::Mesh { args, base, .. } => {
                let ep = |s: Slot| format!("tcp/127.0.0.1:{}", Self::port(*base, s));
                let mut a = args.clone();
                a.zenoh_config = None;
                a.zenoh_listen = vec![ep(me)];
                a.zenoh_connect = others.iter().filter(|s| **s != me).map(|s| ep(*s)).collect();
                if a.zenoh_connect.is_empty() {
                    // No peers to dial (the launcher, first up): an empty --zenoh-connect keeps the
                    // config's endpoint, tcp/127.0.0.1:7447 — for `mrfa up` its own port, dialled
                    // every 200 ms for the whole flight (CONNECTION_TO_SELF, 5 errors a second),
                    // for `mrfa fly` whatever other array listens there.
                    a.zenoh_set.push("connect/endpoints=[]".into());
                }
                a
            }
        }
    }

    /// Where tools reach the flight (the launcher's endpoint), if Zenoh.
    pub fn tool_endpoint(&self) -> Option<String> {
        match self {
            Self::Mesh { base, .. } => Some(format!("tcp/127.0.0.1:{base}")),
            Self::Same(_) => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{FlightTransport, Slot};
    use mrfa_shared::transport::{
        any::{TransportArgs, TransportKind},
        zenoh::load_config,
    };

    #[test]
    fn a_mesh_process_dials_exactly_its_peers() {
        let args = TransportArgs { transport: TransportKind::Zenoh, ..Default::default() };
        let mesh = FlightTransport::Mesh { args, base: 7447, _reserved: None };
        let connect = |me: Slot, others: &[Slot]| {
            let c = load_config(&mesh.args_for(me, others).zenoh(), mrfa_shared::transport::zenoh::PEER_CONFIG).unwrap();
            serde_json::from_str::<Vec<String>>(&c.get_json("connect/endpoints").unwrap()).unwrap()
        };
        assert!(connect(Slot::Launcher, &[]).is_empty(), "the launcher dialled the config's 7447: its own port");
        assert_eq!(connect(Slot::Plant, &[Slot::Launcher]), ["tcp/127.0.0.1:7447"]);
        assert_eq!(connect(Slot::Agent(2), &[Slot::Launcher, Slot::Plant, Slot::Agent(1)]).len(), 3);
    }
}
