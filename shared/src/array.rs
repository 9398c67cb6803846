//! Array files (TOML): name, module parameters, modules with id, lattice cell and handedness.
//!
//! Loading validates everything a flight needs and names the file, module and field of the
//! first problem: duplicate ids, two modules on one cell, a disconnected layout, fewer than
//! four modules, unknown handedness, non-finite or non-positive parameters, unknown keys, and a
//! layout whose effectiveness matrix has rank < 4.

use crate::{
    Cell, Hand, ModuleId, ModuleSpec,
    lattice::{disconnected_cells, most_central},
    model::{ArrayModel, ModelError, ModelKind},
    params::ModuleParams,
};
use serde::Deserialize;
use std::{collections::HashMap, path::Path};

/// A problem with an array file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ArrayError {
    /// The file could not be read.
    #[error("{file}: cannot read: {reason}")]
    Io {
        /// File.
        file: String,
        /// OS error.
        reason: String,
    },
    /// The TOML does not parse or has unknown keys / wrong types.
    #[error("{file}: {reason}")]
    Syntax {
        /// File.
        file: String,
        /// Parser message (names the key and line).
        reason: String,
    },
    /// A value is invalid.
    #[error("{file}: {}field `{field}`: {problem}", module.map(|m| format!("module {m}: ")).unwrap_or_default())]
    Invalid {
        /// File.
        file: String,
        /// Module the problem is in, if any.
        module: Option<ModuleId>,
        /// Offending field.
        field: &'static str,
        /// What is wrong, with the value.
        problem: String,
    },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawArray {
    name: String,
    origin: Option<i64>,
    #[serde(default)]
    module: ModuleParams,
    modules: Vec<RawModule>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawModule {
    id: i64,
    cell: [i64; 2],
    hand: String,
}

/// A validated array.
#[derive(Debug, Clone)]
pub struct ArrayConfig {
    /// Array name (also the namespace of its channels).
    pub name: String,
    /// Origin module: from the file, or the most central module when the file names none.
    pub origin: ModuleId,
    /// Module parameters.
    pub params: ModuleParams,
    /// Modules in ascending id order.
    pub modules: Vec<ModuleSpec>,
    /// Where it was loaded from (for messages).
    pub source: String,
}

/// Checks an array name: 1–48 characters of `a-z 0-9 - _`, so it can name channels and files.
pub fn validate_name(name: &str) -> Result<(), String> {
    let ok = !name.is_empty()
        && name.len() <= 48
        && name.bytes().all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-' || b == b'_');
    if ok { Ok(()) } else { Err(format!("{name:?} must be 1-48 characters of a-z, 0-9, '-' or '_'")) }
}

impl ArrayConfig {
    /// The same array with `modules` instead (after attaches and detaches), as TOML that
    /// [`ArrayConfig::from_str`] reads back; the origin is kept when still docked.
    pub fn with_modules_toml(&self, modules: &[ModuleSpec]) -> String {
        let p = &self.params;
        let mut t = format!("# {} as docked now (written by the launcher)\nname = \"{}\"\n", self.name, self.name);
        if modules.iter().any(|m| m.id == self.origin) {
            t += &format!("origin = {}\n", self.origin);
        }
        t += &format!(
            "\n[module]\nmass_kg = {}\nside_m = {}\nthickness_m = {}\nkf_n = {}\nktau_nm = {}\ngravity_m_s2 = {}\n",
            p.mass_kg, p.side_m, p.thickness_m, p.kf_n, p.ktau_nm, p.gravity_m_s2
        );
        for m in modules {
            t += &format!("\n[[modules]]\nid = {}\ncell = [{}, {}]\nhand = \"{}\"\n", m.id, m.cell.q, m.cell.r, m.hand);
        }
        t
    }

    /// Loads and validates an array file.
    pub fn from_file(path: &Path) -> Result<Self, ArrayError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ArrayError::Io { file: file.clone(), reason: e.to_string() })?;
        Self::from_str(&text, &file)
    }

    /// Parses and validates array TOML; `file` names the source in errors.
    #[allow(clippy::should_implement_trait)]
    pub fn from_str(text: &str, file: &str) -> Result<Self, ArrayError> {
        let raw: RawArray = toml::from_str(text)
            .map_err(|e| ArrayError::Syntax { file: file.to_string(), reason: e.to_string().trim_end().to_string() })?;
        let invalid = |module: Option<ModuleId>, field: &'static str, problem: String| ArrayError::Invalid {
            file: file.to_string(),
            module,
            field,
            problem,
        };
        validate_name(&raw.name).map_err(|p| invalid(None, "name", p))?;
        if let Some((field, value)) = raw.module.first_invalid() {
            return Err(invalid(None, field, format!("[module] {field} = {value} must be finite and > 0")));
        }
        let mut modules = Vec::with_capacity(raw.modules.len());
        let mut ids: HashMap<ModuleId, usize> = HashMap::new();
        let mut cells: HashMap<Cell, ModuleId> = HashMap::new();
        for m in &raw.modules {
            let id = ModuleId::try_from(m.id)
                .ok()
                .filter(|&id| id > 0)
                .ok_or_else(|| invalid(None, "id", format!("module id {} must be in 1..=65535", m.id)))?;
            if ids.insert(id, modules.len()).is_some() {
                return Err(invalid(Some(id), "id", format!("duplicate module id {id}")));
            }
            let coord = |v: i64| i32::try_from(v).ok().filter(|v| v.abs() <= 1 << 20);
            let (Some(q), Some(r)) = (coord(m.cell[0]), coord(m.cell[1])) else {
                return Err(invalid(Some(id), "cell", format!("cell {:?} is out of range", m.cell)));
            };
            let cell = Cell::new(q, r);
            if let Some(other) = cells.insert(cell, id) {
                return Err(invalid(Some(id), "cell", format!("cell {cell} is already taken by module {other}")));
            }
            let hand = Hand::parse(&m.hand)
                .ok_or_else(|| invalid(Some(id), "hand", format!("unknown handedness {:?}: expected \"cw\" or \"ccw\"", m.hand)))?;
            modules.push(ModuleSpec { id, cell, hand });
        }
        modules.sort_by_key(|m| m.id);
        if modules.len() < 4 {
            return Err(invalid(
                None,
                "modules",
                format!("{} modules: at least 4 are needed to control thrust, roll, pitch and yaw", modules.len()),
            ));
        }
        let all_cells: Vec<Cell> = modules.iter().map(|m| m.cell).collect();
        if let Some(&lost) = disconnected_cells(&all_cells).first() {
            let id = cells[&lost];
            return Err(invalid(Some(id), "cell", format!("cell {lost} is not edge-adjacent to the rest of the array (disconnected)")));
        }
        let origin = match raw.origin {
            Some(o) => ModuleId::try_from(o)
                .ok()
                .filter(|o| ids.contains_key(o))
                .ok_or_else(|| invalid(None, "origin", format!("origin {o} is not a module of this array")))?,
            None => {
                let id_list: Vec<ModuleId> = modules.iter().map(|m| m.id).collect();
                modules[most_central(&all_cells, &id_list).expect("non-empty")].id
            }
        };
        ArrayModel::new(&modules, &raw.module, origin, ModelKind::Origin).map_err(|e| match e {
            ModelError::RankDeficient { .. } => invalid(None, "modules", format!("layout rejected: {e}")),
            other => invalid(None, "modules", other.to_string()),
        })?;
        Ok(Self { name: raw.name, origin, params: raw.module, modules, source: file.to_string() })
    }

    /// The module with `id`.
    pub fn module(&self, id: ModuleId) -> Option<&ModuleSpec> {
        self.modules.iter().find(|m| m.id == id)
    }

    /// The model about the origin module (or the CoM).
    pub fn model(&self, kind: ModelKind) -> ArrayModel {
        ArrayModel::new(&self.modules, &self.params, self.origin, kind).expect("validated at load")
    }

    /// The model about another origin module.
    pub fn model_about(&self, origin: ModuleId, kind: ModelKind) -> Result<ArrayModel, ModelError> {
        ArrayModel::new(&self.modules, &self.params, origin, kind)
    }
}
