//! The `plant-sim` process.

fn main() {
    plant_sim::cli::main();
}
