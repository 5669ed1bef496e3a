//! The RT thread's steady-state work with a CiA 401 module allocates nothing: a counting
//! global allocator (counting on the loop's thread only) sees zero allocations in 10 000
//! Running cycles of `ControlLoop<Cia401Daq, RtClock>` over cannelloni UDP on loopback, the
//! module a peer thread answering each SYNC with the TPDO of a simulated plant (stepped one
//! period per SYNC with the valve value of the last RPDO) and sending its heartbeat.

mod common;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::scenario_config;
use io_drivers::cannelloni_udp::CannelloniUdpBus;
use io_drivers::canopen::PdoField;
use io_drivers::scaling::LinearScale;
use io_drivers::{Bus, CanFrame};
use plant_emulator::{Plant, PlantConfig};
use pneuma_daemon::cia401::{Cia401Daq, Cia401Layout};
use pneuma_daemon::clock::RtClock;
use pneuma_daemon::config::BusProfile;
use pneuma_daemon::control_loop::ControlLoop;
use pneuma_daemon::service::RingSample;
use pneuma_daemon::stats::RunAccumulator;
use pneuma_daemon::DaqPort;
use shm_schema::MachineState;

#[global_allocator]
static GLOBAL: testkit::alloc::CountingAllocator = testkit::alloc::CountingAllocator;

use testkit::alloc::allocations_during;

const NODE: u32 = 0x10;
const TPDO: u32 = 0x180 + NODE;
const RPDO: u32 = 0x200 + NODE;

/// What the module thread saw.
#[derive(Debug, Default, Clone, Copy)]
struct ModuleReport {
    syncs: u64,
    rpdos: u64,
}

/// The module: a plant behind the CiA 401 PDOs of [`layout`] (the start-up is tested on its
/// own; it allocates and runs before the loop).
fn spawn_module(
    mut bus: CannelloniUdpBus,
    plant: PlantConfig,
    period_s: f64,
    stop: Arc<AtomicBool>,
) -> std::thread::JoinHandle<ModuleReport> {
    std::thread::spawn(move || {
        let stroke = plant.cylinder.stroke_m;
        let supply = plant.cylinder.supply_pressure_pa;
        let plant = Plant::new(plant).unwrap();
        let mut state = plant.initial_state();
        let mut command = 0.0;
        let mut report = ModuleReport::default();
        let mut last_heartbeat = Instant::now() - Duration::from_secs(1);
        let raw = |v: f64, full: f64| ((v / full) * 32767.0).round().clamp(0.0, 32767.0) as i16;
        while !stop.load(Ordering::Relaxed) {
            if last_heartbeat.elapsed() >= Duration::from_millis(50) {
                let hb = CanFrame::new_standard(0x700 + NODE, &[0x05]).unwrap();
                let _ = bus.send(&hb);
                last_heartbeat = Instant::now();
            }
            let Ok(Some(frame)) = bus.recv_timeout(Duration::from_millis(5)) else {
                continue;
            };
            if frame.id() == 0x080 {
                report.syncs += 1;
                plant.advance(&mut state, command, period_s);
                let values = [
                    raw(state.position_m, stroke),
                    raw(state.p1_pa, 1.0e6),
                    raw(state.p2_pa, 1.0e6),
                    raw(supply, 1.0e6),
                ];
                let mut data = [0u8; 8];
                for (i, v) in values.iter().enumerate() {
                    data[2 * i..2 * i + 2].copy_from_slice(&v.to_le_bytes());
                }
                let _ = bus.send(&CanFrame::new_standard(TPDO, &data).unwrap());
            } else if frame.id() == RPDO && frame.len() == 2 {
                report.rpdos += 1;
                let raw = i16::from_le_bytes([frame.data()[0], frame.data()[1]]);
                command = (f64::from(raw) - 16384.0) / 16383.0;
            }
        }
        report
    })
}

fn layout() -> Cia401Layout {
    let field = |byte_offset| PdoField {
        byte_offset,
        bits: 16,
    };
    Cia401Layout {
        tpdo_cob_id: TPDO,
        tpdo_len: 8,
        inputs: [field(0), field(2), field(4), field(6)],
        rpdo_cob_id: RPDO,
        rpdo_len: 2,
        valve: field(0),
    }
}

#[test]
fn ten_thousand_running_cycles_with_a_cia401_module_allocate_nothing() {
    let (mut config, plant) = scenario_config("paper-vsc-under50-estimated");
    config.loop_.period_us = 500;
    // a loaded machine must not fault the loop out of Running (the fault paths are tested
    // elsewhere): the most the bounds allow
    config.bus.daq_rpdo_deadline_periods = 1000;
    config.loop_.max_missed_samples = 500;
    config.loop_.max_consecutive_overruns = 1000;
    config.cia401.heartbeat_timeout_ms = Some(10_000);
    config.limits.allow_disabled = pneuma_daemon::config::Protections::default()
        .with(pneuma_daemon::config::Protection::FollowingError);
    config.bus.profile = BusProfile::Cia401;
    config.scaling.position = LinearScale::new([0, 32767], [0.0, plant.cylinder.stroke_m]);
    let pressure = LinearScale::new([0, 32767], [0.0, 1.0e6]);
    config.scaling.p1 = pressure;
    config.scaling.p2 = pressure;
    config.scaling.supply = pressure;

    let module_socket = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let daemon_socket = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let (module_addr, daemon_addr) = (
        module_socket.local_addr().unwrap(),
        daemon_socket.local_addr().unwrap(),
    );
    drop((module_socket, daemon_socket));
    let module_bus = CannelloniUdpBus::open(module_addr, daemon_addr).unwrap();
    config.bus.address = format!("cannelloni:{daemon_addr}:{module_addr}")
        .parse()
        .unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let module = spawn_module(
        module_bus,
        plant,
        config.loop_.period_s(),
        Arc::clone(&stop),
    );

    let bus = io_drivers::open_bus(&config.bus.address).unwrap();
    let daq = Cia401Daq::new(bus, &config, layout()).unwrap();
    let mut control =
        ControlLoop::new(&config, daq, RtClock::starting_in(Duration::from_millis(1))).unwrap();
    control.arm_when_ready(true);
    let mut stats = RunAccumulator::new();
    let (mut producer, mut consumer) = rtrb::RingBuffer::<RingSample>::new(64);
    for _ in 0..1000 {
        control.run_cycle();
    }
    assert_eq!(control.state(), MachineState::Running);

    let mut running_cycles = 0u64;
    let counted = allocations_during(|| {
        for sequence in 0..10_000u64 {
            let sample = control.run_cycle();
            stats.record(&sample);
            let _ = producer.push(RingSample::of(sequence, sample));
            let _ = consumer.pop();
            running_cycles += u64::from(sample.state == MachineState::Running);
        }
    });
    control.make_safe();
    stop.store(true, Ordering::Relaxed);
    let report = module.join().unwrap();
    eprintln!(
        "{counted} allocations in 10 000 cycles with a CiA 401 module ({running_cycles} \
         running, {report:?}, counters {:?})",
        control.daq().counters()
    );
    assert_eq!(running_cycles, 10_000);
    assert!(report.rpdos >= 10_000, "{report:?}");
    assert_eq!(counted, 0, "allocations in the steady-state cycle");
}
