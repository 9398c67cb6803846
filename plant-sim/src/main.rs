//! The `plant-sim` process.

/// Counts heap allocations (`mrfa bench loop` reports them per tick).
#[global_allocator]
static ALLOC: mrfa_shared::alloc_count::CountingAlloc = mrfa_shared::alloc_count::CountingAlloc;

fn main() {
    plant_sim::cli::main();
}
