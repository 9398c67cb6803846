//! The one place channel names are made (ARCHITECTURE.md §2), from typed parts.
//!
//! iceoryx2 carries several publishers per service, so per-module streams (presence, motor
//! setpoints) share one service each with explicitly raised port limits
//! ([`crate::transport::iceoryx`]); the module id travels in the frame. Key expressions for
//! per-module routing (Zenoh) use [`Channel::key_for`].

/// A logical channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    /// Plant → agents: `SensorFrame` per control tick.
    Sensors,
    /// Agent → all: `Presence` at ≥ 100 Hz.
    Presence,
    /// Coordinator → agents: `ArrayCommand` per tick.
    Command,
    /// Agent → plant: `MotorSetpoint` per tick.
    Motor,
    /// CLI → plant: `WorldRequest`.
    WorldRequest,
    /// Plant → CLI: `WorldResponse`.
    WorldResponse,
    /// Anyone → log: `Event`.
    Events,
    /// Launcher → agents: `WorldRequest` with an `admin` kind (the leader answers).
    Admin,
    /// Leader → launcher: `WorldResponse`.
    AdminReply,
    /// CLI (`mrfa kill | fault | attach | detach`) → launcher: `WorldRequest`.
    Supervisor,
    /// Launcher → CLI: `WorldResponse`.
    SupervisorReply,
}

/// Who is woken by an inbox event service.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Inbox {
    /// Sensor frames: the leader waits on it every tick, followers only while idle.
    Sensors,
    /// Every agent (commands).
    Agents,
    /// The plant (setpoints, world requests).
    Plant,
    /// Monitors: launcher, `mrfa status` (world responses, events).
    Monitor,
}

impl Channel {
    /// Every channel.
    pub const ALL: [Channel; 11] = [
        Channel::Sensors,
        Channel::Presence,
        Channel::Command,
        Channel::Motor,
        Channel::WorldRequest,
        Channel::WorldResponse,
        Channel::Events,
        Channel::Admin,
        Channel::AdminReply,
        Channel::Supervisor,
        Channel::SupervisorReply,
    ];

    /// Last path segment.
    pub fn segment(self) -> &'static str {
        match self {
            Channel::Sensors => "sensors",
            Channel::Presence => "presence",
            Channel::Command => "command",
            Channel::Motor => "motor",
            Channel::WorldRequest => "world/request",
            Channel::WorldResponse => "world/response",
            Channel::Events => "events",
            Channel::Admin => "admin/request",
            Channel::AdminReply => "admin/response",
            Channel::Supervisor => "supervisor/request",
            Channel::SupervisorReply => "supervisor/response",
        }
    }

    /// `mrfa/{array}/{segment}`.
    pub fn name(self, array: &str) -> String {
        format!("mrfa/{array}/{}", self.segment())
    }

    /// `mrfa/{array}/{segment}/{id}` for per-module streams.
    pub fn key_for(self, array: &str, id: u16) -> String {
        format!("mrfa/{array}/{}/{id}", self.segment())
    }

    /// Parses a segment as written on the command line (`sensors`, `presence`, …).
    pub fn parse(s: &str) -> Option<Channel> {
        Channel::ALL.into_iter().find(|c| c.segment() == s)
    }
}

impl Inbox {
    /// `mrfa/{array}/wake/{who}`.
    pub fn name(self, array: &str) -> String {
        let who = match self {
            Inbox::Sensors => "sensors",
            Inbox::Agents => "agents",
            Inbox::Plant => "plant",
            Inbox::Monitor => "monitor",
        };
        format!("mrfa/{array}/wake/{who}")
    }
}

/// Node name of a process, so liveness can be read back from the node list.
pub fn node_name(role: &str, id: u16) -> String {
    if id == 0 { role.to_string() } else { format!("{role}-{id}") }
}

/// The module id in an agent node name (`agent-7` → 7).
pub fn agent_id_of(node_name: &str) -> Option<u16> {
    node_name.strip_prefix("agent-")?.parse().ok()
}
