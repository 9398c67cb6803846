//! Plant → agents.

use super::*;

/// What one module's IMU, altimeter and ESC report.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[type_name("mrfa::ModuleReading")]
pub struct ModuleReading {
    /// Module id.
    pub id: u16,
    /// 1 when the ESC timed out and commands 0.
    pub esc_failsafe: u8,
    /// Padding.
    #[serde(skip)]
    pub _pad: [u8; 5],
    /// Height of the module's centre [m].
    pub z_m: f64,
    /// Its vertical speed [m/s].
    pub vz_m_s: f64,
    /// ZYX Euler angles [rad].
    pub euler_rad: [f64; 3],
    /// Body rates [rad/s].
    pub body_rate_rad_s: [f64; 3],
    /// ESC telemetry: actual output w ∈ [0, 1].
    pub esc_output: f64,
    /// The setpoint the ESC followed over the last step, 0 in fail-safe (the agent's own
    /// wire to its ESC: what reached the motor, late setpoints included).
    pub esc_input: f64,
}

/// One control tick of the world: every docked module's sensors.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("mrfa::SensorFrame")]
pub struct SensorFrame {
    /// Header.
    pub header: Header,
    /// Control tick k.
    pub tick: u64,
    /// Mission time t_k [s].
    pub t_s: f64,
    /// Number of valid entries in `modules`.
    pub count: u32,
    /// Flags ([`frame_flags`]).
    pub flags: u32,
    /// Readings, ascending id.
    pub modules: [ModuleReading; MAX_MODULES],
}

impl Default for SensorFrame {
    fn default() -> Self {
        Self { header: Header::default(), tick: 0, t_s: 0.0, count: 0, flags: 0, modules: [ModuleReading::default(); MAX_MODULES] }
    }
}

/// Sensor-frame flags.
pub mod frame_flags {
    /// The plant runs in lockstep: every agent acknowledges each frame (a setpoint with
    /// `hold` = `Hold::Ack`) after it has published what the frame caused.
    pub const LOCKSTEP: u32 = 1;
}

impl SensorFrame {
    /// The valid readings.
    pub fn readings(&self) -> &[ModuleReading] {
        &self.modules[..(self.count as usize).min(MAX_MODULES)]
    }
    /// The reading of module `id`.
    pub fn reading(&self, id: u16) -> Option<&ModuleReading> {
        self.readings().iter().find(|m| m.id == id)
    }
}

impl Frame for SensorFrame {
    fn header(&self) -> &Header {
        &self.header
    }
    fn content_valid(&self) -> bool {
        self.count as usize <= MAX_MODULES
            && self.t_s.is_finite()
            && self
                .readings()
                .iter()
                .all(|m| finite(&[m.z_m, m.vz_m_s, m.esc_output, m.esc_input]) && finite(&m.euler_rad) && finite(&m.body_rate_rad_s))
    }
}
