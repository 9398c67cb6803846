//! The `module-agent` process.

/// Counts heap allocations (`mrfa bench loop` reports them per tick).
#[global_allocator]
static ALLOC: mrfa_shared::alloc_count::CountingAlloc = mrfa_shared::alloc_count::CountingAlloc;

fn main() {
    module_agent::cli::main();
}
