//! Agent → plant.

pub use super::codes::Hold;
use super::*;

/// One motor's setpoint.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[type_name("mrfa::MotorSetpoint")]
pub struct MotorSetpoint {
    /// Header (sender = module id).
    pub header: Header,
    /// Epoch of the command this came from (0: a hold or failsafe value).
    pub epoch: u64,
    /// Tick it is for.
    pub tick: u64,
    /// Tick of the command it derives from (a hold derives from the last accepted command).
    pub command_tick: u64,
    /// Membership version of that command: with (epoch, leader) it names the membership
    /// the module acted under, even when that one command is missing from a log (a killed
    /// leader's last commands can be lost with its sockets).
    pub membership_version: u64,
    /// PWM.
    pub u: f64,
    /// Module id.
    pub id: u16,
    /// Leader of that epoch.
    pub leader_id: u16,
    /// What this is ([`Hold`]).
    pub hold: u8,
    /// Padding.
    #[serde(skip)]
    pub _pad: [u8; 3],
}

impl Frame for MotorSetpoint {
    fn header(&self) -> &Header {
        &self.header
    }
    fn content_valid(&self) -> bool {
        self.u.is_finite() && self.id != 0
    }
    fn codes_valid(&self) -> bool {
        Hold::try_from(self.hold).is_ok()
    }
}
