//! The module agent: one process per flight module.
//!
//! It announces its lattice cell and handedness ([`agent::AgentCore::presence`]), keeps a
//! membership view on the mission clock ([`membership`]), elects the most central live module
//! with epochs and fences stale commands ([`election`]), drives its own motor through the
//! [`io::Motor`] seam, and — when elected — runs the coordinator role from the
//! `array-coordinator` library. [`agent::AgentCore`] holds every decision as a pure function of
//! frames and mission time; [`run::run`] only moves frames.
#![warn(missing_docs)]

pub mod agent;
pub mod barrier;
pub mod cli;
pub mod docking;
pub mod election;
pub mod fault_detect;
pub mod hold;
pub mod hold_log;
pub mod io;
pub mod journal;
pub mod leader_role;
pub mod membership;
pub mod replay;
pub mod run;
pub mod settle;
pub mod suspicion;
pub mod wake;
