//! Criterion benchmark of the in-process flyable run of MRFA-1: 10 s of flight at 1 kHz control
//! and 2 kHz physics. Real-time factor = 10 s / the reported time. `cargo bench -p mrfa`

use criterion::{Criterion, criterion_group, criterion_main};
use mrfa::{files, sim};

fn flyable(c: &mut Criterion) {
    let mut sc = files::load_scenario("flyable").unwrap();
    sc.duration_s = 10.0;
    let setup = sim::SimSetup::new(files::load_array("mrfa-1").unwrap(), sc, files::load_gains("fly").unwrap());
    let mut g = c.benchmark_group("sim");
    g.sample_size(20);
    g.bench_function("flyable_mrfa1_10s", |b| b.iter(|| sim::run(&setup, &mut |_| {}).unwrap()));
    g.finish();
}

criterion_group!(benches, flyable);
criterion_main!(benches);
