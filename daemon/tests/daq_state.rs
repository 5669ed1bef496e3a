//! The DAQ's own state is part of the safety case (docs/design.md#safety-state-machine): the
//! loop over `CanDaq` against the reference DAQ firmware in process (`common::node_bus`, the
//! SYNC-counted clock: timing-free). Each test injects one thing on the wire and checks the
//! fault, the cycle it latches in and the valve command:
//! - the DAQ holding its safe state after its EMCY 0x8250 was lost: `daq_not_following`;
//! - a DAQ that never applies the enable: `daq_not_following`;
//! - an EMCY latches the DAQ error until EMCY 0x0000, in every state, and keeps Ready out;
//! - NMT start only in Boot and PreOperational, never over the DAQ's own error reaction;
//! - an RPDO1 the daemon did not send: `second_master`;
//! - RPDOs the DAQ rejects come back as EMCY 0x8210 and are counted, not a fault;
//! - bus-off latches, `reset` fails while the adapter is bus-off and succeeds once it
//!   reports error-active again (error frames through the SocketCAN decoder);
//! - the supply pressure outside its window while Running: `supply_pressure`.

mod common;

use std::sync::{Arc, Mutex};

use common::node_bus::{lock, node_bus, Wire};
use common::scenario_config;
use io_drivers::error_frame::{controller, CAN_ERR_BUSOFF, CAN_ERR_CRTL, CAN_ERR_RESTARTED};
use io_drivers::protocol::{MessageKind, Nmt, NmtCommand, NmtState, Rpdo1};
use io_drivers::CanFrame;
use plant_emulator::{FaultKind, SensorChannel};
use pneuma_daemon::can_daq::CanDaq;
use pneuma_daemon::control_loop::{ControlLoop, CycleSample, SimulatedClock};
use pneuma_daemon::DaemonConfig;
use shm_schema::{Command, FaultFlags, MachineState};

type Loop = ControlLoop<CanDaq, SimulatedClock>;

fn config() -> (DaemonConfig, plant_emulator::PlantConfig) {
    let (mut config, plant) = scenario_config("paper-vsc-under50-estimated");
    config.trajectory.kind = pneumatics::TrajectoryKind::Hold;
    // The in-cycle TPDO wait is wall-clock (CanDaq checks it before every frame); the in-process
    // DAQ answers a SYNC while it is sent, integrating the plant over one period. A 10 ms period
    // with the widest wait leaves 9 ms for that on a loaded machine (it takes tens of
    // microseconds), so every answer is read in its own cycle and the cycle counts stay exact.
    config.loop_.period_us = 10_000;
    config.bus.tpdo_deadline_fraction = 0.9;
    (config, plant)
}

/// A loop in Boot over a fresh node.
fn boot() -> (Loop, Arc<Mutex<Wire>>) {
    let (config, plant) = config();
    let (bus, wire) = node_bus(plant, config.loop_.period_s());
    let daq = CanDaq::new(Box::new(bus), &config).unwrap();
    let control = ControlLoop::new(&config, daq, SimulatedClock::default()).unwrap();
    (control, wire)
}

/// Cycles until `state` (at most `limit`); the last sample.
fn until(control: &mut Loop, state: MachineState, limit: u32) -> CycleSample {
    for _ in 0..limit {
        let sample = control.run_cycle();
        if sample.state == state {
            return sample;
        }
    }
    panic!(
        "not in {state:?} after {limit} cycles: {:?}",
        control.state()
    );
}

/// A loop armed and 200 cycles into Running.
fn running() -> (Loop, Arc<Mutex<Wire>>) {
    let (mut control, wire) = boot();
    control.arm_when_ready(true);
    until(&mut control, MachineState::Running, 1000);
    for _ in 0..200 {
        let sample = control.run_cycle();
        assert_eq!(sample.state, MachineState::Running, "{:?}", sample.faults);
    }
    (control, wire)
}

/// Cycles until a fault latches (at most `limit`); the fault's sample.
fn until_fault(control: &mut Loop, limit: u32) -> CycleSample {
    until(control, MachineState::Fault, limit)
}

#[test]
fn a_daq_holding_its_safe_state_after_a_lost_emcy_faults_daq_not_following() {
    let (mut control, wire) = running();
    {
        let mut w = lock(&wire);
        // four RPDOs lost (the DAQ's deadline is three) and its EMCY 0x8250 lost too
        w.drop_rpdos = 4;
        w.drop_emcy = true;
    }
    let mut safe_at = None;
    let mut fault = None;
    for _ in 0..50 {
        let sample = control.run_cycle();
        if safe_at.is_none() && lock(&wire).node.safe_latched() {
            safe_at = Some(sample.cycle);
        }
        if !sample.new_faults.is_empty() {
            fault = Some(sample);
            break;
        }
    }
    let safe_at = safe_at.expect("the DAQ went safe");
    let fault = fault.expect("the loop noticed the DAQ's safe state");
    assert_eq!(fault.new_faults, FaultFlags::DAQ_NOT_FOLLOWING);
    // the TPDO2 of the cycle the DAQ went safe says so, and one more cycle is tolerated
    assert_eq!(fault.cycle, safe_at + 1);
    assert!(!fault.command.enable && fault.command.command == 0.0);
}

#[test]
fn a_daq_that_never_applies_the_enable_faults_two_cycles_after_the_arm() {
    let (mut control, wire) = boot();
    let ready = until(&mut control, MachineState::Ready, 1000);
    // every RPDO lost from now on: the DAQ stays disabled (its deadline runs only enabled)
    lock(&wire).drop_rpdos = u32::MAX;
    assert_eq!(control.apply_command(Command::Arm), Ok(()));
    let armed = control.run_cycle();
    assert_eq!(armed.state, MachineState::Running);
    assert!(armed.cycle > ready.cycle);
    assert_eq!(control.run_cycle().state, MachineState::Running);
    let fault = control.run_cycle();
    assert_eq!(fault.new_faults, FaultFlags::DAQ_NOT_FOLLOWING);
    assert_eq!(fault.cycle, armed.cycle + 2);
}

#[test]
fn an_emcy_latches_the_daq_error_until_emcy_0000_and_keeps_ready_out() {
    let (mut control, wire) = boot();
    control.run_cycle();
    // an EMCY in Boot: not dropped, latched
    lock(&wire).fault(FaultKind::Emcy { code: 0x7300 });
    for _ in 0..400 {
        let sample = control.run_cycle();
        assert!(
            matches!(
                sample.state,
                MachineState::Boot | MachineState::PreOperational
            ),
            "{:?} with the DAQ error active",
            sample.state
        );
    }
    assert_eq!(control.state(), MachineState::PreOperational);
    // the DAQ clears its error: Ready in that cycle
    lock(&wire).fault(FaultKind::Emcy { code: 0x0000 });
    assert_eq!(control.run_cycle().state, MachineState::Ready);

    // in Running: the fault; a reset while the error is active goes to PreOperational only
    assert_eq!(control.apply_command(Command::Arm), Ok(()));
    control.run_cycle();
    lock(&wire).fault(FaultKind::Emcy { code: 0x7300 });
    let fault = control.run_cycle();
    assert_eq!(fault.new_faults, FaultFlags::DAQ_EMERGENCY);
    assert_eq!(control.apply_command(Command::Reset), Ok(()));
    assert_eq!(control.state(), MachineState::PreOperational);
    for _ in 0..20 {
        assert_eq!(control.run_cycle().state, MachineState::PreOperational);
    }
    lock(&wire).fault(FaultKind::Emcy { code: 0x0000 });
    assert_eq!(control.run_cycle().state, MachineState::Ready);
}

#[test]
fn nmt_start_goes_out_only_in_boot_and_pre_operational() {
    let (mut control, wire) = running();
    let node_id = lock(&wire).node.settings().node_id;
    // NMT starts are at most one per 100 ms of wall time: let the boot's be that old, so
    // only the daemon's state can hold the next one back
    std::thread::sleep(std::time::Duration::from_millis(110));
    // the DAQ drops to pre-operational on its own (its error reaction): PDOs stop
    {
        let mut w = lock(&wire);
        let now = w.now_ns;
        let nmt = Nmt {
            command: NmtCommand::EnterPreOperational,
            target_node: node_id.get(),
        }
        .encode();
        let _ = w.node.on_frame(&nmt, now);
        assert_eq!(w.node.nmt_state(), NmtState::PreOperational);
    }
    let starts_before = lock(&wire).sent_of(MessageKind::Nmt);
    let fault = until_fault(&mut control, 20);
    assert_eq!(fault.new_faults, FaultFlags::SENSOR_TIMEOUT);
    // half a second in Fault with the DAQ's heartbeat saying pre-operational: no NMT start
    for _ in 0..500 {
        control.run_cycle();
    }
    assert_eq!(lock(&wire).sent_of(MessageKind::Nmt), starts_before);
    assert_eq!(lock(&wire).node.nmt_state(), NmtState::PreOperational);
    // the operator's reset: PreOperational, where the daemon starts the DAQ again (NMT
    // starts are at most one per 100 ms of wall time: the one of the boot must be that old)
    std::thread::sleep(std::time::Duration::from_millis(110));
    assert_eq!(control.apply_command(Command::Reset), Ok(()));
    until(&mut control, MachineState::Ready, 1000);
    assert!(lock(&wire).sent_of(MessageKind::Nmt) > starts_before);
    assert_eq!(lock(&wire).node.nmt_state(), NmtState::Operational);
}

#[test]
fn an_rpdo_the_daemon_did_not_send_is_a_second_master() {
    let (mut control, wire) = running();
    {
        let mut w = lock(&wire);
        let node_id = w.node.settings().node_id;
        let foreign = Rpdo1 {
            valve_raw: 10_000,
            enable: true,
            counter: 7,
        }
        .encode(node_id);
        w.inbox.push_back(foreign);
    }
    let fault = control.run_cycle();
    assert_eq!(fault.new_faults, FaultFlags::SECOND_MASTER);
    assert_eq!(fault.daq.foreign_rpdos, 1);
    assert!(!fault.command.enable);
}

#[test]
fn rejected_rpdos_come_back_as_emcy_0x8210_and_are_counted_not_faulted() {
    let (mut control, wire) = running();
    lock(&wire).corrupt_rpdos = 2; // a run of two: reported once
    for _ in 0..10 {
        control.run_cycle();
    }
    lock(&wire).corrupt_rpdos = 1;
    let mut last = control.run_cycle();
    for _ in 0..10 {
        last = control.run_cycle();
    }
    assert_eq!(last.state, MachineState::Running, "{:?}", last.faults);
    assert_eq!(last.daq.rpdo_rejected_reports, 2);
    assert_eq!(lock(&wire).node.summary().rpdo_rejected.wrong_crc, 3);
}

#[test]
fn bus_off_latches_and_reset_succeeds_once_the_adapter_is_error_active_again() {
    let (mut control, wire) = running();
    let busoff = CanFrame::new_error(CAN_ERR_BUSOFF, [0; 8]).unwrap();
    lock(&wire).error_frame(busoff);
    let fault = control.run_cycle();
    assert_eq!(fault.new_faults, FaultFlags::BUS_OFF);
    assert!(!fault.command.enable);
    // still bus-off: a reset goes straight back to Fault
    for _ in 0..5 {
        assert_eq!(control.apply_command(Command::Reset), Ok(()));
        let sample = control.run_cycle();
        assert_eq!(sample.state, MachineState::Fault);
        assert!(sample.faults.contains(FaultFlags::BUS_OFF));
    }
    // the adapter restarts (restart-ms) and reports error-active
    lock(&wire).error_frame(CanFrame::new_error(CAN_ERR_RESTARTED, [0; 8]).unwrap());
    lock(&wire).error_frame(
        CanFrame::new_error(CAN_ERR_CRTL, [0, controller::ACTIVE, 0, 0, 0, 0, 0, 0]).unwrap(),
    );
    let sample = control.run_cycle();
    assert_eq!(sample.state, MachineState::Fault);
    assert_eq!(control.apply_command(Command::Reset), Ok(()));
    let sample = control.run_cycle();
    assert_eq!(sample.state, MachineState::Ready, "{:?}", sample.faults);
    assert!(sample.daq.bus_state_changes >= 2);
}

#[test]
fn a_supply_pressure_outside_its_window_while_running_faults() {
    let (mut control, wire) = running();
    // the supply drops to about 3 bar abs (limits.min_supply_pa = 5 bar)
    lock(&wire).fault(FaultKind::OffsetSensor {
        channel: SensorChannel::Supply,
        offset: -4e5,
    });
    let fault = control.run_cycle();
    assert_eq!(fault.new_faults, FaultFlags::SUPPLY_PRESSURE);
    assert!(fault.measurement.supply_pressure_pa < 5e5);
    assert!(!fault.command.enable);
}
