//! Height and attitude control (MATH.md §7–§10).

pub mod bounds;
pub mod ftsmc;
pub mod gains;
pub mod laws;
