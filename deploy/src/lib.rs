//! The `mrfa` tool as a library: shipped files, the in-process simulator, the paper's
//! analyses and the plots. The binary in `main.rs` only parses arguments and prints.
#![warn(missing_docs)]

pub mod analysis;
pub mod attribution;
pub mod bench;
pub mod bench_failover;
pub mod bench_payload;
pub mod bench_reconfig;
pub mod bench_scenarios;
pub mod certs;
pub mod commands;
pub mod crash;
pub mod drops;
pub mod echo;
pub mod event_log;
pub mod event_metrics;
pub mod files;
pub mod flight;
pub mod floor;
pub mod hosts;
pub mod launcher;
pub mod live;
pub mod mesh;
pub mod netns;
pub mod plant_logs;
pub mod plots;
pub mod process;
pub mod recording;
pub mod replay;
pub mod report;
pub mod requests;
pub mod router;
pub mod sim;
pub mod supervisor;
pub mod swarm;
pub mod verify;
