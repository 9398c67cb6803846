//! The run folder's CSV logs, one schema for writers and readers: `truth.csv`, `applied.csv`,
//! `commands.csv` (plant-sim) and `trajectory.csv` (`mrfa sim`). Each line is one typed row
//! written and read through serde and the `csv` crate: no hand-split fields anywhere.
//!
//! * A reader checks the header against the schema first: a file of another layout is an
//!   error naming the file and both headers, not numbers read from the wrong columns.
//! * Files of fixed columns (applied.csv, commands.csv) are read by column name; the two with
//!   one column per module (truth.csv `w_<id>`, trajectory.csv `u_<id>`) by position after the
//!   header check, the per-module columns last.
//! * A malformed or truncated row is an error naming file, line and field.
//! * Times are written rounded to the microsecond (a tick's time is k × dt: `0.301`, not
//!   `0.30100000000000027`); every other number in its shortest exact form.
//!
//! pandas users: `pd.read_csv("truth.csv")`; docs/recording.md lists the columns.

use crate::ModuleId;
use serde::{Deserialize, Serialize, de::DeserializeOwned};
use std::{fs::File, io::Write, path::Path};

/// A log that could not be written or read: which file, which line, what.
#[derive(Debug, thiserror::Error)]
#[error("{file}{}: {what}", line.map(|l| format!(":{l}")).unwrap_or_default())]
pub struct LogError {
    /// The file.
    pub file: String,
    /// The line (1-based; the header is line 1), if the problem is in one.
    pub line: Option<u64>,
    /// What is wrong.
    pub what: String,
}

impl LogError {
    fn new(file: &str, line: Option<u64>, what: impl Into<String>) -> Self {
        Self { file: file.to_string(), line, what: what.into() }
    }
}

/// Rounds a time to the microsecond (see the module docs).
pub fn round_us(t_s: f64) -> f64 {
    (t_s * 1e6).round() / 1e6
}

/// `true`/`false` as `1`/`0` (what pandas and a plot tool expect of a flag column).
mod flag {
    use serde::{Deserialize, Deserializer, Serializer, de::Error};
    pub fn serialize<S: Serializer>(v: &bool, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u8(*v as u8)
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<bool, D::Error> {
        match u8::deserialize(d)? {
            0 => Ok(false),
            1 => Ok(true),
            v => Err(D::Error::custom(format!("{v} is not a flag (0 or 1)"))),
        }
    }
}

/// Module ids joined by `;` (one CSV field): `1;2;4`, empty for none.
mod id_list {
    use crate::ModuleId;
    use serde::{Deserialize, Deserializer, Serializer, de::Error};
    /// Written on the stack (a row per command per tick must not allocate): 64 ids of at most
    /// five digits and their separators fit; a longer list falls back to a String.
    pub fn serialize<S: Serializer>(ids: &[ModuleId], s: S) -> Result<S::Ok, S::Error> {
        use std::io::Write;
        let mut buf = [0u8; 6 * crate::wire::MAX_MODULES];
        let cap = buf.len();
        let mut rest = &mut buf[..];
        for (i, id) in ids.iter().enumerate() {
            if write!(rest, "{}{id}", if i > 0 { ";" } else { "" }).is_err() {
                let text: Vec<String> = ids.iter().map(ToString::to_string).collect();
                return s.serialize_str(&text.join(";"));
            }
        }
        let n = cap - rest.len();
        s.serialize_str(std::str::from_utf8(&buf[..n]).expect("ASCII digits"))
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<ModuleId>, D::Error> {
        let text = String::deserialize(d)?;
        text.split(';')
            .filter(|s| !s.is_empty())
            .map(|s| s.parse::<ModuleId>().map_err(|e| D::Error::custom(format!("field members = {text:?}: module id {s:?}: {e}"))))
            .collect()
    }
}

/// The true state after one plant tick (truth.csv).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TruthRecord {
    /// Tick reached.
    pub tick: u64,
    /// Mission time [s].
    pub t_s: f64,
    /// CoM position, world frame [m].
    pub x_m: f64,
    /// See `x_m`.
    pub y_m: f64,
    /// See `x_m`.
    pub z_m: f64,
    /// world_from_body quaternion (w, x, y, z).
    pub qw: f64,
    /// See `qw`.
    pub qx: f64,
    /// See `qw`.
    pub qy: f64,
    /// See `qw`.
    pub qz: f64,
    /// Body rates, body frame [rad/s].
    pub p_rad_s: f64,
    /// See `p_rad_s`.
    pub q_rad_s: f64,
    /// See `p_rad_s`.
    pub r_rad_s: f64,
    /// CoM in the lattice frame [m].
    pub com_lx_m: f64,
    /// See `com_lx_m`.
    pub com_ly_m: f64,
    /// On the ground.
    #[serde(with = "flag")]
    pub grounded: bool,
    /// Motor output per module docked at start (`w_<id>` columns; empty once it is released).
    pub motor_output: Vec<Option<f64>>,
}

/// truth.csv's fixed columns.
pub const TRUTH_COLUMNS: [&str; 15] =
    ["tick", "t_s", "x_m", "y_m", "z_m", "qw", "qx", "qy", "qz", "p_rad_s", "q_rad_s", "r_rad_s", "com_lx_m", "com_ly_m", "grounded"];

/// truth.csv's header for the modules `ids` docked at start.
pub fn truth_header(ids: &[ModuleId]) -> Vec<String> {
    TRUTH_COLUMNS.iter().map(|c| c.to_string()).chain(ids.iter().map(|id| format!("w_{id}"))).collect()
}

/// One setpoint the plant applied (applied.csv).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct AppliedRecord {
    /// Line in the file (set by the reader; not a column).
    #[serde(skip)]
    pub line: usize,
    /// Mission time of the tick it was applied in [s].
    pub t_s: f64,
    /// Plant tick it was applied in.
    pub tick: u64,
    /// Module.
    pub id: ModuleId,
    /// PWM.
    pub u: f64,
    /// Epoch it carries.
    pub epoch: u64,
    /// Leader it names.
    pub leader: ModuleId,
    /// Frame it was computed from.
    pub setpoint_tick: u64,
    /// Tick of the command it applies (a hold: of the last command applied).
    pub command_tick: u64,
    /// 0 command, 1 hold, 2 fail-safe (`wire::agent_to_plant::hold`).
    pub hold: u8,
    /// Membership version of the command it applies.
    pub membership_version: u64,
}

impl AppliedRecord {
    /// The row of setpoint `sp` applied in tick `tick` at `t_s` (line 0: not read from a file).
    pub fn of(sp: &crate::wire::agent_to_plant::MotorSetpoint, tick: u64, t_s: f64) -> Self {
        Self {
            line: 0,
            t_s: round_us(t_s),
            tick,
            id: sp.id,
            u: sp.u,
            epoch: sp.epoch,
            leader: sp.leader_id,
            setpoint_tick: sp.tick,
            command_tick: sp.command_tick,
            hold: sp.hold,
            membership_version: sp.membership_version,
        }
    }

    /// A fresh setpoint: from a command, not a hold or fail-safe.
    pub fn fresh(&self) -> bool {
        self.hold == 0
    }
}

/// applied.csv's header.
pub const APPLIED_COLUMNS: [&str; 10] =
    ["t_s", "tick", "id", "u", "epoch", "leader", "setpoint_tick", "command_tick", "hold", "membership_version"];

/// One command the plant saw published (commands.csv).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CommandRecord {
    /// Line in the file (set by the reader; not a column).
    #[serde(skip)]
    pub line: usize,
    /// Control tick.
    pub tick: u64,
    /// Epoch.
    pub epoch: u64,
    /// Leader.
    pub leader: ModuleId,
    /// Membership version.
    #[serde(rename = "membership_version")]
    pub version: u64,
    /// Modules the command names.
    #[serde(with = "id_list")]
    pub members: Vec<ModuleId>,
}

/// commands.csv's header.
pub const COMMAND_COLUMNS: [&str; 5] = ["tick", "epoch", "leader", "membership_version", "members"];

/// One control tick of an in-process flight (trajectory.csv of `mrfa sim`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryRecord {
    /// Mission time [s].
    pub t_s: f64,
    /// Reference and actual height [m], roll, pitch, yaw [rad].
    pub z_d_m: f64,
    /// See `z_d_m`.
    pub z_m: f64,
    /// See `z_d_m`.
    pub phi_d_rad: f64,
    /// See `z_d_m`.
    pub phi_rad: f64,
    /// See `z_d_m`.
    pub theta_d_rad: f64,
    /// See `z_d_m`.
    pub theta_rad: f64,
    /// See `z_d_m`.
    pub psi_d_rad: f64,
    /// See `z_d_m`.
    pub psi_rad: f64,
    /// Virtual inputs [N, N m].
    pub tz_n: f64,
    /// See `tz_n`.
    pub tau_x_nm: f64,
    /// See `tz_n`.
    pub tau_y_nm: f64,
    /// See `tz_n`.
    pub tau_z_nm: f64,
    /// Sum of the motors' thrust [N].
    pub thrust_sum_n: f64,
    /// Motors armed.
    #[serde(with = "flag")]
    pub armed: bool,
    /// A motor input saturated.
    #[serde(with = "flag")]
    pub saturated: bool,
    /// On the ground.
    #[serde(with = "flag")]
    pub grounded: bool,
    /// PWM per module (`u_<id>` columns).
    pub u: Vec<f64>,
}

/// trajectory.csv's fixed columns.
pub const TRAJECTORY_COLUMNS: [&str; 17] = [
    "t_s",
    "z_d_m",
    "z_m",
    "phi_d_rad",
    "phi_rad",
    "theta_d_rad",
    "theta_rad",
    "psi_d_rad",
    "psi_rad",
    "tz_n",
    "tau_x_nm",
    "tau_y_nm",
    "tau_z_nm",
    "thrust_sum_n",
    "armed",
    "saturated",
    "grounded",
];

/// trajectory.csv's header for modules `ids`.
pub fn trajectory_header(ids: &[ModuleId]) -> Vec<String> {
    TRAJECTORY_COLUMNS.iter().map(|c| c.to_string()).chain(ids.iter().map(|id| format!("u_{id}"))).collect()
}

/// The payload estimate against the truth, one row per control tick (estimate.csv of
/// `mrfa sim` with `[control.estimator]` on).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct EstimateRecord {
    /// Mission time [s].
    pub t_s: f64,
    /// True mass, payload included [kg].
    pub true_mass_kg: f64,
    /// True CoM, lattice frame [m].
    pub true_com_x_m: f64,
    /// See `true_com_x_m`.
    pub true_com_y_m: f64,
    /// The coordinator's estimated mass [kg].
    pub mass_kg: f64,
    /// Its estimated CoM, lattice frame [m].
    pub com_x_m: f64,
    /// See `com_x_m`.
    pub com_y_m: f64,
}

/// estimate.csv's header.
pub const ESTIMATE_COLUMNS: [&str; 7] = ["t_s", "true_mass_kg", "true_com_x_m", "true_com_y_m", "mass_kg", "com_x_m", "com_y_m"];

/// A CSV log being written: the header first, then one row per [`CsvLog::write`].
pub struct CsvLog<W: Write> {
    w: csv::Writer<W>,
    file: String,
}

impl CsvLog<File> {
    /// Creates `path` and writes `header` (the csv writer buffers: no BufWriter needed).
    pub fn create(path: &Path, header: &[impl AsRef<str>]) -> Result<Self, LogError> {
        let f = File::create(path).map_err(|e| LogError::new(&path.display().to_string(), None, format!("failed to create: {e}")))?;
        Self::new(f, &path.display().to_string(), header)
    }
}

impl<W: Write> CsvLog<W> {
    /// A log on `w` (named `file` in errors) with `header`.
    pub fn new(w: W, file: &str, header: &[impl AsRef<str>]) -> Result<Self, LogError> {
        // Headers are the schema's, written here: csv's own header writer cannot name the
        // per-module columns of a trailing Vec.
        let mut w = csv::WriterBuilder::new().has_headers(false).from_writer(w);
        w.write_record(header.iter().map(AsRef::as_ref)).map_err(|e| LogError::new(file, Some(1), e.to_string()))?;
        Ok(Self { w, file: file.to_string() })
    }

    /// Appends one row.
    pub fn write<R: Serialize>(&mut self, row: &R) -> Result<(), LogError> {
        self.w.serialize(row).map_err(|e| LogError::new(&self.file, None, format!("failed to write a row: {e}")))
    }

    /// Writes out what is buffered.
    pub fn flush(&mut self) -> Result<(), LogError> {
        self.w.flush().map_err(|e| LogError::new(&self.file, None, format!("failed to write: {e}")))
    }

    /// Flushes and returns the underlying writer.
    pub fn into_inner(self) -> Result<W, LogError> {
        let file = self.file;
        self.w.into_inner().map_err(|e| LogError::new(&file, None, format!("failed to write: {}", e.error())))
    }
}

/// What a file's header must be.
#[derive(Debug, Clone, Copy)]
pub enum Header<'a> {
    /// Exactly these columns; rows are read by column name.
    Named(&'a [&'a str]),
    /// These columns, then any number named `<prefix><module id>`; rows are read by position.
    PerModule(&'a [&'a str], &'a str),
}

impl Header<'_> {
    fn check(&self, file: &str, got: &csv::StringRecord) -> Result<(), LogError> {
        let (ok, want) = match *self {
            // By name: any order (pandas may have rewritten it), but every column and no other.
            Header::Named(c) => (got.len() == c.len() && c.iter().all(|n| got.iter().any(|g| g == *n)), c.join(",")),
            Header::PerModule(c, p) => {
                let per_module = |col: &str| col.strip_prefix(p).is_some_and(|id| id.parse::<ModuleId>().is_ok());
                let ok = got.len() >= c.len() && got.iter().zip(c).all(|(g, n)| g == *n) && got.iter().skip(c.len()).all(per_module);
                (ok, format!("{},{p}<id>…", c.join(",")))
            }
        };
        if !ok {
            let got: Vec<&str> = got.iter().collect();
            return Err(LogError::new(file, Some(1), format!("header {:?} is not {want:?}", got.join(","))));
        }
        Ok(())
    }
}

/// Parses a whole log from `bytes` (`file` names it in errors): rows with their line numbers.
pub fn parse<R: DeserializeOwned>(bytes: &[u8], file: &str, header: Header) -> Result<Vec<(usize, R)>, LogError> {
    let mut r = csv::ReaderBuilder::new().has_headers(true).from_reader(bytes);
    let names = r.headers().map_err(|e| LogError::new(file, Some(1), e.to_string()))?.clone();
    if names.is_empty() {
        return Err(LogError::new(file, Some(1), "empty: no header"));
    }
    header.check(file, &names)?;
    let by_name = matches!(header, Header::Named(_)).then_some(&names);
    let mut rows = Vec::new();
    let mut record = csv::StringRecord::new();
    loop {
        match r.read_record(&mut record) {
            Ok(false) => break,
            Ok(true) => {}
            Err(e) => {
                let line = e.position().map(|p| p.line());
                let what = match e.kind() {
                    csv::ErrorKind::UnequalLengths { expected_len, len, .. } => {
                        format!("{len} fields, expected {expected_len}: truncated or malformed")
                    }
                    _ => e.to_string(),
                };
                return Err(LogError::new(file, line, what));
            }
        }
        let line = record.position().map_or(0, |p| p.line()) as usize;
        let row = record.deserialize::<R>(by_name).map_err(|e| {
            let what = match e.kind() {
                csv::ErrorKind::Deserialize { err, .. } => match err.field() {
                    Some(i) => {
                        let name = names.get(i as usize).map_or(format!("column {}", i + 1), |n| format!("field {n}"));
                        let value = record.get(i as usize).unwrap_or("");
                        format!("{name} = {value:?}: {}", err.kind())
                    }
                    None => err.kind().to_string(),
                },
                _ => e.to_string(),
            };
            LogError::new(file, Some(line as u64), what)
        })?;
        rows.push((line, row));
    }
    Ok(rows)
}

/// Reads the log at `path`.
pub fn read<R: DeserializeOwned>(path: &Path, header: Header) -> Result<Vec<(usize, R)>, LogError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| LogError::new(&file, None, format!("failed to read: {e}")))?;
    parse(&bytes, &file, header)
}

/// Reads truth.csv.
pub fn read_truth(path: &Path) -> Result<Vec<TruthRecord>, LogError> {
    Ok(read(path, Header::PerModule(&TRUTH_COLUMNS, "w_"))?.into_iter().map(|(_, r)| r).collect())
}

/// Parses applied.csv text.
pub fn parse_applied(bytes: &[u8], file: &str) -> Result<Vec<AppliedRecord>, LogError> {
    Ok(parse(bytes, file, Header::Named(&APPLIED_COLUMNS))?.into_iter().map(|(line, r)| AppliedRecord { line, ..r }).collect())
}

/// Parses commands.csv text.
pub fn parse_commands(bytes: &[u8], file: &str) -> Result<Vec<CommandRecord>, LogError> {
    Ok(parse(bytes, file, Header::Named(&COMMAND_COLUMNS))?.into_iter().map(|(line, r)| CommandRecord { line, ..r }).collect())
}

/// Reads trajectory.csv.
pub fn read_trajectory(path: &Path) -> Result<Vec<TrajectoryRecord>, LogError> {
    Ok(read(path, Header::PerModule(&TRAJECTORY_COLUMNS, "u_"))?.into_iter().map(|(_, r)| r).collect())
}

#[cfg(test)]
mod tests;
