//! The `mrfa` binary's command line: every command and its arguments (clap). The dispatch is
//! `main.rs` and `cmd/`; the work is in the `mrfa` library.

use clap::{Parser, Subcommand};
use mrfa_shared::transport::any::TransportArgs;
use mrfa_shared::{
    ModuleId,
    model::ModelKind,
    scenario::{ControllerKind, PlantKind},
};
use std::path::PathBuf;

mod command_args;
pub use command_args::*;

#[derive(Parser)]
#[command(
    name = "mrfa",
    version,
    about = "Modular reconfigurable flight arrays: model, allocation, fixed-time SMC, simulation",
    long_about = "\
Modular reconfigurable flight arrays (MRFA): hexagonal one-rotor modules docked into a planar array.

ARRAY and SCENARIO are a path or the name of a shipped file: arrays mrfa-1, mrfa-2, mrfa-3, hex-19;
scenarios paper-a1, paper-a2, paper-a3, flyable. Every command takes --json for one JSON document on stdout.

Start with:
  mrfa check mrfa-1                     the model of an array
  mrfa sim --array mrfa-1 --scenario flyable --out runs/fly
  mrfa report --out runs/paper          the paper's figures"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Subcommand)]
pub enum Command {
    /// Validate an array file and print its model: mass, inertia, B_e1, B_e2, hover inputs, rank, ACAI.
    Check(CheckArgs),
    /// Allocate a virtual input [Tz, τx, τy, τz] (total thrust N, moments N m) to the motors.
    Alloc(AllocArgs),
    /// Reach times of the reaching law (21) from the six initial states of Fig. 5, and the bound (22).
    ReachingLaw(ReachingLawArgs),
    /// Simulate a scenario in one process (no transport) and write trajectory.csv and plots.
    Sim(SimArgs),
    /// Open-loop run of the rigid plant with motor commands from a CSV (t,u_1..u_n, ascending id).
    Plant(PlantArgs),
    /// Fly a scenario as real processes: plant-sim and one module-agent per module over iceoryx2 or Zenoh.
    Fly(FlyArgs),
    /// Bring an array up and hover until Ctrl-C (same processes as `fly`, no scenario end).
    Up(UpArgs),
    /// Signal a module's agent process of a running array (KILL: it dies; STOP: it hangs; CONT: it resumes).
    Kill {
        /// Array instance name.
        array: String,
        /// Module id.
        #[arg(long)]
        id: ModuleId,
        /// KILL, STOP or CONT.
        #[arg(long, default_value = "KILL")]
        signal: String,
        #[command(flatten)]
        transport: TransportArgs,
    },
    /// Start a killed module's agent again (same id and cell).
    Restart {
        /// Array instance name.
        array: String,
        /// Module id.
        #[arg(long)]
        id: ModuleId,
        #[command(flatten)]
        transport: TransportArgs,
    },
    /// Inject a motor fault in the plant: off, stuck=U, degrade=ETA or clear.
    Fault {
        /// Array instance name.
        array: String,
        /// Module id.
        #[arg(long)]
        id: ModuleId,
        /// off | stuck=U | degrade=ETA | clear.
        fault: String,
        #[command(flatten)]
        transport: TransportArgs,
    },
    /// Dock a new module at a free adjacent cell and start its agent (the leader validates cell and id).
    Attach(AttachArgs),
    /// Graceful leave: the leader checks ACAI without the module, reallocates, the plant releases it, its agent exits.
    Detach {
        /// Array instance name.
        array: String,
        /// Module id.
        #[arg(long)]
        id: ModuleId,
        #[command(flatten)]
        transport: TransportArgs,
    },
    /// Print the decoded frames of one channel of a running array as JSON lines.
    Echo {
        /// Array instance name.
        array: String,
        /// Channel: sensors, presence, command, motor, events, world/request, world/response, admin/request, …
        channel: String,
        /// Stop after this many frames.
        #[arg(long)]
        count: Option<usize>,
        /// Stop after this many seconds.
        #[arg(long, default_value_t = 3600.0)]
        duration: f64,
        #[command(flatten)]
        ground: GroundArg,
        #[command(flatten)]
        transport: TransportArgs,
    },
    /// Run every leader's coordinator of a flight again from its agents' journals (the recorded
    /// sensor readings, membership and health) and compare its commands with the recorded ones.
    /// Unchanged, a run replays bit-identical (exit status 2 if it does not); with --gains or
    /// --controller it says from which tick and by how much the commands differ.
    Replay(ReplayArgs),
    /// Record a running array's public channels to an MCAP file (Foxglove, Lichtblick, PlotJuggler).
    Record {
        /// Array instance name.
        array: String,
        /// MCAP file to write.
        #[arg(long)]
        out: PathBuf,
        /// Stop after this many seconds (default: until the array stops or Ctrl-C).
        #[arg(long)]
        duration: Option<f64>,
        /// Write the summary as JSON to this file instead of stdout.
        #[arg(long)]
        report: Option<PathBuf>,
        #[command(flatten)]
        ground: GroundArg,
        #[command(flatten)]
        transport: TransportArgs,
    },
    /// Serve a running array's public channels live as a Foxglove WebSocket server
    /// (foxglove.websocket.v1): Foxglove or Lichtblick, Open connection → ws://ADDR.
    View {
        /// Array instance name.
        array: String,
        /// Address to listen on (port 0: a free one, printed).
        #[arg(long, default_value = "127.0.0.1:8765")]
        listen: String,
        /// Also write the bound ws:// address to this file.
        #[arg(long)]
        endpoint_file: Option<PathBuf>,
        #[command(flatten)]
        ground: GroundArg,
        #[command(flatten)]
        transport: TransportArgs,
    },
    /// Live membership, leader, epoch and motor commands of a running array.
    Status {
        /// Array instance name.
        array: String,
        /// Print JSON.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        transport: TransportArgs,
    },
    /// Run a Zenoh router (one per host of a multi-host array) until SIGINT/SIGTERM.
    Router {
        /// json5 config (e.g. deploy/zenoh/multihost/router.json5; default: a loopback router).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Endpoint to listen on, replacing the config's (repeatable).
        #[arg(long)]
        listen: Vec<String>,
        /// Endpoint of another router, replacing the config's (repeatable).
        #[arg(long)]
        connect: Vec<String>,
        /// Set a config key (repeatable), e.g. 'transport/link/tls/listen_certificate="/etc/mrfa/tls/router-1.pem"'.
        #[arg(long, value_name = "KEY=JSON5")]
        set: Vec<String>,
    },
    /// Generate the TLS certificates of a multi-host array: a CA, one per router (for its
    /// addresses), one per client name (module-N, plant, launcher, ground-station).
    Certs(CertsArgs),
    /// Print the Zenoh access-control section for a multi-host array (router.json5).
    ZenohAcl {
        /// Module ids, e.g. 1-6 or 1,2,7.
        #[arg(long, default_value = "1-6")]
        modules: String,
        /// Number of hosts (routers router-1 … router-N).
        #[arg(long, default_value_t = 4)]
        hosts: usize,
    },
    /// Benchmarks of the distributed runtime.
    Bench {
        #[command(subcommand)]
        what: BenchCommand,
    },
    /// Run the module-agent process (what the `module-agent` binary runs).
    #[command(hide = true)]
    Agent(module_agent::cli::Args),
    /// Run the plant-sim process (what the `plant-sim` binary runs).
    #[command(hide = true, name = "plant-sim")]
    PlantSim(plant_sim::cli::Args),
    /// The plant side of `mrfa bench loop`'s bare-transport floor.
    #[command(hide = true, name = "floor-plant")]
    FloorPlant(mrfa::floor::PlantArgs),
    /// The agent side of `mrfa bench loop`'s bare-transport floor.
    #[command(hide = true, name = "floor-agent")]
    FloorAgent(mrfa::floor::AgentArgs),
    /// Re-check a run folder's safety invariants (S1–S4) from its logs alone; exits non-zero
    /// when one is broken.
    Verify {
        /// Run folder (holds applied.csv and commands.csv).
        run: PathBuf,
        /// Print JSON: {"ok", "invariants", "violations", "stale_epoch_commands"}.
        #[arg(long)]
        json: bool,
    },
    /// Reproduce the paper: Figs. 5–12 as PNG and the accumulated-error table.
    Report {
        /// Output folder.
        #[arg(long, default_value = "runs/paper")]
        out: PathBuf,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
pub enum BenchCommand {
    /// Reconfiguration targets on real processes in lockstep: detection, failover, excursions
    /// against the no-fault run, and the 15 double losses of MRFA-1.
    Reconfig {
        /// Seeds per case.
        #[arg(long, default_value_t = 3)]
        seeds: u64,
        /// Only the flight-quality table: every shipped reconfiguration scenario × model
        /// (origin, com) × seed, worst 2 s excursion after an event and whole-flight max.
        #[arg(long)]
        table: bool,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Unknown payloads, in process (mission time): the payload scenarios × model (origin, com)
    /// × estimator (off, on) × seed; transient and settled errors, the estimate against the truth.
    Payload {
        /// Seeds per case.
        #[arg(long, default_value_t = 3)]
        seeds: u64,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Failover on the wall clock: MRFA-1 hovers in real time, K times the current leader gets
    /// the signal; times from the request to the new leader's claim, its first command and the
    /// new epoch's setpoints from every live module, and the excursions after each.
    Failover {
        /// KILL (the agent dies; it is restarted after) or STOP (it hangs for 300 ms).
        #[arg(long, default_value = "KILL")]
        signal: String,
        /// Signals sent.
        #[arg(long, default_value_t = 20)]
        kills: usize,
        #[command(flatten)]
        run: BenchRun,
    },
    /// Tick latency of the real runtime against the bare-iceoryx2 floor of the same hops.
    Loop {
        /// Number of modules (6 = MRFA-1, 19 = hex-19, otherwise a compact hexagonal blob).
        #[arg(long, default_value_t = 6)]
        modules: usize,
        /// Control rate [Hz].
        #[arg(long, default_value_t = 1000.0)]
        rate: f64,
        /// Ticks to measure.
        #[arg(long, default_value_t = 10_000)]
        ticks: u64,
        #[command(flatten)]
        run: BenchRun,
    },
}

#[derive(Clone, Copy, PartialEq, clap::ValueEnum)]
pub enum OnOff {
    On,
    Off,
}
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum ModelArg {
    Origin,
    Com,
}
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum ControllerArg {
    Ftsmc,
    Ref29,
}
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum PlantArg {
    Paper,
    Rigid,
}

impl From<ModelArg> for ModelKind {
    fn from(m: ModelArg) -> Self {
        match m {
            ModelArg::Origin => ModelKind::Origin,
            ModelArg::Com => ModelKind::Com,
        }
    }
}
impl From<ControllerArg> for ControllerKind {
    fn from(c: ControllerArg) -> Self {
        match c {
            ControllerArg::Ftsmc => ControllerKind::Ftsmc,
            ControllerArg::Ref29 => ControllerKind::Ref29,
        }
    }
}
impl From<PlantArg> for PlantKind {
    fn from(p: PlantArg) -> Self {
        match p {
            PlantArg::Paper => PlantKind::Paper,
            PlantArg::Rigid => PlantKind::Rigid,
        }
    }
}

/// What the real-time benchmarks share: the array's transport, JSON output, scheduling.
#[derive(Debug, Clone, clap::Args)]
pub struct BenchRun {
    #[command(flatten)]
    pub transport: TransportArgs,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub realtime: RealtimeArg,
}

/// How a running array is watched from the ground (`fly`, `up`).
#[derive(Debug, Clone, clap::Args)]
pub struct ObserveArgs {
    /// Zenoh mesh only: where the read-only ground endpoint for sessions with Zenoh's default
    /// settings listens (default: a free loopback port; written to ground-endpoint.txt).
    #[arg(long, value_name = "ENDPOINT")]
    pub ground_listen: Option<String>,
    /// Serve the live view, a Foxglove WebSocket server (ws://ADDR; port 0: a free one,
    /// written to view-endpoint.txt in the run folder).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
    pub view: Option<String>,
}

/// `--ground` of the read-only tools (`echo`, `record`, `view`).
#[derive(Debug, Clone, clap::Args)]
pub struct GroundArg {
    /// Read the array's ground endpoint (Zenoh's default transport, read only; the run
    /// folder's ground-endpoint.txt, tcp/127.0.0.1:7446 for `mrfa up`) as a third-party
    /// ground station would, instead of --transport/--zenoh-connect. A tool that may fall
    /// behind (a recorder, the live view) should: there it loses frames, never slows the array.
    #[arg(long = "ground", value_name = "ENDPOINT", conflicts_with_all = ["transport", "zenoh_connect", "zenoh_config"])]
    pub endpoint: Option<String>,
}

impl GroundArg {
    /// The tool's transport: the ground endpoint's when given, else `transport`.
    pub fn or(&self, transport: TransportArgs) -> TransportArgs {
        self.endpoint.as_deref().map_or(transport, TransportArgs::ground)
    }
}

/// `--realtime` of the commands that start the role processes.
#[derive(Debug, Clone, Copy, clap::Args)]
pub struct RealtimeArg {
    /// Real-time scheduling of plant-sim and the agents: auto (SCHED_FIFO and locked memory
    /// where permitted, else normal scheduling, saying why), on (required) or off.
    #[arg(long = "realtime", default_value = "auto")]
    pub mode: mrfa_shared::realtime::RealtimeMode,
}
