//! The `module-agent` process.

fn main() {
    module_agent::cli::main();
}
