//! Wall time of a whole 10 s scenario (10 000 cycles at 1 ms, plant included; goal < 1 s in a
//! release build): `cargo bench -p pneuma-daemon --bench scenario`.

use criterion::{criterion_group, criterion_main, Criterion};
use pneuma_daemon::sim;

fn scenario_10s(c: &mut Criterion) {
    let mut group = c.benchmark_group("scenario_10s");
    group.sample_size(10);
    for name in ["paper-prop-under50", "paper-vsc-under50-estimated"] {
        let file = sim::scenario(name).expect("built-in scenario");
        group.bench_function(name, |b| {
            b.iter(|| {
                let result = sim::run(&file, name).expect("valid scenario");
                std::hint::black_box(result.summary.max_abs_err_mm_after_2s)
            })
        });
    }
    group.finish();
}

criterion_group!(benches, scenario_10s);
criterion_main!(benches);
