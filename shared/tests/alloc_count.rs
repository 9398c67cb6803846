//! The counting allocator counts what this process allocates, and a tick that allocates
//! nothing counts 0 (the figure `mrfa bench loop` reports as allocations_per_tick).

use mrfa_shared::alloc_count::{CountingAlloc, TickAllocations, allocations};

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

#[test]
fn allocations_are_counted_per_tick() {
    let mut t = TickAllocations::default();
    let before = allocations();
    let v: Vec<u64> = std::hint::black_box((0..100).collect());
    t.add(before);
    assert!(t.allocations >= 1, "a Vec was allocated: {t:?}");
    let mut buf = Vec::with_capacity(16);
    let before = allocations();
    buf.extend_from_slice(&v[..8]); // within capacity: no allocation
    std::hint::black_box(&buf);
    let mut quiet = TickAllocations::default();
    quiet.add(before);
    // Other test threads may allocate meanwhile; this test is the only one in its binary.
    assert_eq!(quiet.allocations, 0, "reusing a buffer allocates nothing");
    assert_eq!(quiet.per_tick(), Some(0.0));
}
