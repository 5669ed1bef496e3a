//! Encode + decode of one control cycle's frames: SYNC, TPDO1 and TPDO2 (DAQ side encodes,
//! daemon side E2E-checks), RPDO1 (daemon encodes, DAQ decodes).
//! Run: `cargo bench -p io-drivers --bench codec`.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use io_drivers::protocol::{next_counter, DaqMessage, Rpdo1, Sync, Tpdo1, Tpdo2};
use io_drivers::{E2eChecker, NodeId};

fn one_cycle(c: &mut Criterion) {
    let node = NodeId::default();
    let mut daemon_checker = E2eChecker::new(node);
    let mut daq_checker = E2eChecker::new(node);
    let mut counter = 1u8;
    c.bench_function(
        "codec: one cycle (SYNC, TPDO1, TPDO2, RPDO1 encoded, decoded and E2E-checked)",
        |b| {
            b.iter(|| {
                counter = next_counter(counter);
                let sync = Sync { counter }.encode();
                daemon_checker.expect_counter(counter);
                assert!(daq_checker.check(black_box(&sync)).is_ok());
                let tpdo1 = Tpdo1 {
                    position_raw: 32768,
                    p1_raw: 26214,
                    p2_raw: 19661,
                    counter,
                }
                .encode(node);
                let tpdo2 = Tpdo2 {
                    supply_raw: 45875,
                    temperature_raw: 2000,
                    status: 1,
                    counter,
                }
                .encode(node);
                let a = daemon_checker.check(black_box(&tpdo1));
                let b2 = daemon_checker.check(black_box(&tpdo2));
                let rpdo1 = Rpdo1 {
                    valve_raw: Rpdo1::valve_raw_from_command(0.25),
                    enable: true,
                    counter,
                }
                .encode(node);
                let c2 = daq_checker.check(black_box(&rpdo1));
                black_box((a, b2, c2))
            })
        },
    );
    let frame = Tpdo1 {
        position_raw: 1,
        p1_raw: 2,
        p2_raw: 3,
        counter: 4,
    }
    .encode(node);
    c.bench_function("codec: decode one TPDO1 (with CRC)", |b| {
        b.iter(|| DaqMessage::decode(black_box(&frame), node))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(2));
    targets = one_cycle
}
criterion_main!(benches);
