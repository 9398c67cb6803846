//! The arguments of the commands that take many: one struct each, flattened into its
//! [`super::Command`] variant.

use super::{ControllerArg, ModelArg, ObserveArgs, OnOff, PlantArg, RealtimeArg};
use mrfa_shared::{ModuleId, transport::any::TransportArgs};
use std::path::PathBuf;

// The arguments of `mrfa check` (the variant's doc comment is its help).
#[derive(clap::Args)]
pub struct CheckArgs {
    /// Array file or shipped name.
    pub array: String,
    /// Origin module to write the model about (default: the file's origin or the most central module).
    #[arg(long)]
    pub origin: Option<ModuleId>,
    /// Model reference point: origin (the paper) or com (geometric centre of mass).
    #[arg(long, value_enum, default_value = "origin")]
    pub model: ModelArg,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

// The arguments of `mrfa alloc` (the variant's doc comment is its help).
#[derive(clap::Args)]
pub struct AllocArgs {
    /// Array file or shipped name.
    pub array: String,
    /// Virtual input TZ,TX,TY,TZ (e.g. 13.8321,0,0,0 hovers MRFA-1).
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true, required = true)]
    pub wrench: Vec<f64>,
    /// Origin module.
    #[arg(long)]
    pub origin: Option<ModuleId>,
    /// Dead motors: ID,ID,..
    #[arg(long, value_delimiter = ',')]
    pub failed: Vec<ModuleId>,
    /// Stuck motors: ID=U,..
    #[arg(long, value_delimiter = ',')]
    pub stuck: Vec<String>,
    /// Bounded allocation u ∈ [0,1] (default: the paper's unbounded pseudo-inverse (12)).
    #[arg(long)]
    pub bounded: bool,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

// The arguments of `mrfa reaching-law` (the variant's doc comment is its help).
#[derive(clap::Args)]
pub struct ReachingLawArgs {
    #[arg(long, default_value_t = 2.0)]
    pub k1: f64,
    #[arg(long, default_value_t = 6.0)]
    pub k2: f64,
    #[arg(long, default_value_t = 2.0)]
    pub k3: f64,
    #[arg(long, default_value_t = 1.2)]
    pub p: f64,
    #[arg(long, default_value_t = 0.2)]
    pub lambda: f64,
    #[arg(long, default_value_t = 0.1)]
    pub mu: f64,
    /// Disturbance bound d̄ (the simulation uses d = sin(10t)).
    #[arg(long, default_value_t = 1.0)]
    pub dbar: f64,
    /// Practical-lemma factor Δ of the bound (0.99 gives the paper's 1.489 s).
    #[arg(long, default_value_t = 0.99)]
    pub delta: f64,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

// The arguments of `mrfa sim` (the variant's doc comment is its help).
#[derive(clap::Args)]
pub struct SimArgs {
    /// Array file or shipped name (default: the scenario's).
    #[arg(long)]
    pub array: Option<String>,
    /// Scenario file or shipped name (default: flyable; swarm with --swarm).
    #[arg(long)]
    pub scenario: Option<String>,
    /// Control law (default: the scenario's).
    #[arg(long, value_enum)]
    pub controller: Option<ControllerArg>,
    /// Seed (default: the scenario's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Plant (default: the scenario's).
    #[arg(long, value_enum)]
    pub plant: Option<PlantArg>,
    /// Coordinator model reference point (default: the scenario's).
    #[arg(long, value_enum)]
    pub model: Option<ModelArg>,
    /// Online payload estimator (default: the scenario's `[control.estimator] enabled`).
    #[arg(long, value_enum)]
    pub estimator: Option<OnOff>,
    /// Output folder.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print JSON (and no progress bar).
    #[arg(long)]
    pub json: bool,
    /// Deterministic swarm: every agent core, the network and the plant in one thread on
    /// the mission clock, under the seed's schedule of kills, restarts, hangs, partitions,
    /// drops and delays; judged on S1/S3/S4, crashes and the final leader.
    #[arg(long)]
    pub swarm: bool,
    /// With --swarm: fly this many seeds from --seed (on every core) and list the failures.
    #[arg(long, default_value_t = 1, requires = "swarm")]
    pub count: u64,
    /// With --swarm and one seed: print every event of the agents and the harness.
    #[arg(long, requires = "swarm")]
    pub trace: bool,
}

// The arguments of `mrfa plant` (the variant's doc comment is its help).
#[derive(clap::Args)]
pub struct PlantArgs {
    /// Array file or shipped name.
    pub array: String,
    /// Command CSV.
    #[arg(long)]
    pub commands: PathBuf,
    /// Duration [s].
    #[arg(long)]
    pub duration: f64,
    /// Initial CoM height [m].
    #[arg(long, default_value_t = 10.0)]
    pub height: f64,
    /// Motor time constant [s] (0 = ideal).
    #[arg(long, default_value_t = 0.02)]
    pub motor_tau: f64,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

// The arguments of `mrfa fly` (the variant's doc comment is its help).
#[derive(clap::Args)]
pub struct FlyArgs {
    /// Scenario file or shipped name.
    #[arg(default_value = "flyable")]
    pub scenario: String,
    /// Array file or shipped name (default: the scenario's).
    #[arg(long)]
    pub array: Option<String>,
    /// Instance name: the channel namespace (default: the array's name). Two arrays with different names fly side by side.
    #[arg(long)]
    pub name: Option<String>,
    #[command(flatten)]
    pub transport: TransportArgs,
    /// Step the plant as soon as every setpoint is in (deterministic, faster than real time).
    #[arg(long)]
    pub lockstep: bool,
    /// Seed (default: the scenario's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run folder (default: runs/NAME-SCENARIO).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print summary.json on stdout.
    #[arg(long)]
    pub json: bool,
    /// Do not tap the wire into flight.mcap (it then holds the plant's truth channels only):
    /// the tap is one more process on the machine.
    #[arg(long)]
    pub no_record: bool,
    /// Keep no coordinator journals (logs/*.journal, for `mrfa replay`): each leading agent
    /// then writes nothing per tick.
    #[arg(long)]
    pub no_journal: bool,
    /// Hosts file: where the plant and each module's agent run (multi-host layouts); or
    /// `netns:K` (root): K computers simulated in network namespaces, removed afterwards.
    #[arg(long)]
    pub hosts: Option<PathBuf>,
    #[command(flatten)]
    pub realtime: RealtimeArg,
    #[command(flatten)]
    pub observe: ObserveArgs,
}

// The arguments of `mrfa up` (the variant's doc comment is its help).
#[derive(clap::Args)]
pub struct UpArgs {
    /// Array file or shipped name.
    pub array: String,
    /// Scenario whose profile to fly (default: hover).
    #[arg(long, default_value = "hover")]
    pub scenario: String,
    /// Instance name (default: the array's name).
    #[arg(long)]
    pub name: Option<String>,
    #[command(flatten)]
    pub transport: TransportArgs,
    /// Run folder.
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub realtime: RealtimeArg,
    #[command(flatten)]
    pub observe: ObserveArgs,
}

// The arguments of `mrfa replay` (the variant's doc comment is its help).
#[derive(clap::Args)]
pub struct ReplayArgs {
    /// Run folder of `mrfa fly` (its logs/*.journal and commands.csv).
    pub run_dir: PathBuf,
    /// Gains file or shipped name in place of the recorded gains.
    #[arg(long)]
    pub gains: Option<String>,
    /// Control law in place of the scenario's.
    #[arg(long, value_enum)]
    pub controller: Option<ControllerArg>,
    /// Print the comparison as JSON.
    #[arg(long)]
    pub json: bool,
}

// The arguments of `mrfa certs` (the variant's doc comment is its help).
#[derive(clap::Args)]
pub struct CertsArgs {
    /// Output folder (ca.pem, NAME.pem, NAME.key).
    #[arg(long)]
    pub out: PathBuf,
    /// A router: NAME=ADDRESS,ADDRESS (repeatable), e.g. router-2=10.0.0.12,127.0.0.1.
    #[arg(long)]
    pub router: Vec<String>,
    /// Module ids to make module-N certificates for, e.g. 1-6.
    #[arg(long, default_value = "1-6")]
    pub modules: String,
    /// More client names (repeatable; default: plant, launcher, ground-station).
    #[arg(long)]
    pub client: Vec<String>,
}

// The arguments of `mrfa attach` (the variant's doc comment is its help).
#[derive(clap::Args)]
pub struct AttachArgs {
    /// Array instance name.
    pub array: String,
    /// New module id.
    #[arg(long)]
    pub id: ModuleId,
    /// Cell Q,R (axial lattice coordinates, e.g. -1,1).
    #[arg(long, allow_hyphen_values = true)]
    pub cell: String,
    /// Propeller handedness: cw or ccw.
    #[arg(long)]
    pub hand: String,
    #[command(flatten)]
    pub transport: TransportArgs,
}
