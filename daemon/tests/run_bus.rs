//! `pneumad run`'s loop in real time over cannelloni UDP on loopback, against the in-test DAQ
//! ([`common::Responder`], sync-stepped plant): the closed loop matches `pneumad simulate`,
//! faults are detected with the right flag and the valve gets the safe command within
//! `max_missed_samples + 1` cycles, and commands over shm change the published state.

mod common;

use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::{scenario_config, Behaviour, Responder};
use pneuma_daemon::run::{run, RunOptions};
use pneuma_daemon::service::SharedStatus;
use shm_schema::{
    AxisName, ClientNode, Command, ControlLaw, GainKey, MachineState, RejectReason, StateSample,
};

fn run_against(
    config: &pneuma_daemon::DaemonConfig,
    duration_s: f64,
) -> pneuma_daemon::run::RunOutcome {
    let options = RunOptions {
        duration: Some(Duration::from_secs_f64(duration_s)),
        arm: true,
        stall_after: None,
    };
    run(config, &options, Arc::new(SharedStatus::default())).expect("run")
}

#[test]
fn closed_loop_over_udp_tracks_like_simulate() {
    let _serial = common::exclusive();
    let scenario = "paper-vsc-under50-estimated";
    let (mut config, plant) = scenario_config(scenario);
    // co-simulation: every deadline runs (a skipped one would put the loop's time a period
    // ahead of the sync-stepped plant), and a VM's multi-millisecond wake-up stalls are held
    // through rather than faulted
    config.loop_.overrun_policy = pneuma_rt::OverrunPolicy::CatchUp;
    config.loop_.max_missed_samples = 20;
    // max_missed_samples x T must fit the DAQ's RPDO deadline: the responder's (sync-stepped,
    // 3 SYNCs) is kept by the held command, so the bound is stated as 20 periods here
    config.bus.daq_rpdo_deadline_periods = 20;
    config.loop_.max_consecutive_overruns = 50;
    // 4 s of trajectory after the arm (about 0.1 s of boot before it). A run whose only
    // problems a host stall can cause (stall-class faults, too few RPDOs, tracking off
    // simulate) runs again (at most 3 runs, each noted) when the stall watcher saw a stall
    // long enough to lose max_missed_samples samples, or a host starved throughout; otherwise
    // the problems stand, as a regression would show them.
    const TEST: &str = "run_bus::closed_loop_over_udp_tracks_like_simulate";
    let stall_us = config.loop_.max_missed_samples as f64 * config.loop_.period_s() * 1e6;
    let mut file = pneuma_daemon::sim::scenario(scenario).unwrap();
    file.simulation.duration_s = 4.0;
    let sim = pneuma_daemon::sim::run(&file, scenario).unwrap().summary;
    for attempt in 1..=3u32 {
        let responder = Responder::start(plant, config.loop_.period_s(), 7, Behaviour::default());
        let mut config = config.clone();
        config.bus.address = responder.daemon_address().parse().unwrap();
        let watcher = testkit::stall::Watcher::start();
        let outcome = run_against(&config, 4.2);
        let host = watcher.stop_load();
        let report = responder.stop();
        let bus = &outcome.stats;
        eprintln!(
            "bus: max after 2 s {:.3} mm rms {:.3} mm (cycles {}, missed {}, e2e {}, faults \
             {:?}); simulate: {:.3} mm rms {:.3} mm; SYNC->RPDO p50 {} us p99 {} us; {host}",
            bus.tracking_error_mm.max_after_2s,
            bus.tracking_error_mm.rms,
            bus.cycles,
            bus.missed_samples,
            bus.e2e_errors,
            bus.faults,
            sim.max_abs_err_mm_after_2s,
            sim.rms_err_mm_after_2s,
            outcome.timing.sync_to_command_us.p50_us,
            outcome.timing.sync_to_command_us.p99_us,
        );
        // what no host stall explains: a rejected RPDO, the valve not made safe at the end
        assert_eq!(report.rpdo_rejected, 0);
        // at the end of the run the valve got the safe command before the bus was let go
        assert_eq!(report.safe_after_enabled, 1, "{report:?}");
        assert_eq!(report.applied_command, 0.0);
        let stall_class = ["sensor_timeout", "e2e_error", "overruns"];
        if let Some(fault) = bus.faults.iter().find(|f| !stall_class.contains(&f.fault)) {
            panic!("{fault:?} latched ({:?})", bus.faults);
        }
        let tracking_gap_mm =
            (bus.tracking_error_mm.max_after_2s - sim.max_abs_err_mm_after_2s).abs();
        let problem = if !bus.faults.is_empty() {
            format!("faults {:?}", bus.faults)
        } else if report.rpdo_applied <= 3500 {
            format!("{} RPDOs applied of 4200 cycles", report.rpdo_applied)
        } else if tracking_gap_mm > 1.0 {
            format!(
                "bus {} mm vs simulate {} mm",
                bus.tracking_error_mm.max_after_2s, sim.max_abs_err_mm_after_2s
            )
        } else {
            return;
        };
        if !host.explains(stall_us) {
            panic!("{problem} ({host})");
        }
        if attempt == 3 {
            return testkit::stall::last_attempt_failed(TEST, &problem, &host);
        }
        testkit::report::rerun(TEST, attempt + 1, 3, &format!("{problem}; {host}"));
    }
}

/// Runs armed against a responder with `behaviour`; returns the outcome, its report and what
/// a stall watcher thread saw of the host meanwhile. `max_missed_samples` is the default
/// 3 where the test is about sample loss, else 20 (so that this VM's multi-millisecond stalls
/// do not fault first).
fn fault_run(
    behaviour: Behaviour,
    duration_s: f64,
) -> (
    pneuma_daemon::run::RunOutcome,
    common::Report,
    testkit::stall::HostLoad,
) {
    let _serial = common::exclusive();
    let (mut config, plant) = scenario_config("paper-vsc-under50-estimated");
    config.trajectory.kind = pneumatics::TrajectoryKind::Hold;
    if behaviour.silent_after.is_none() && behaviour.corrupt_tpdo_from.is_none() {
        config.loop_.max_missed_samples = 20;
        // max_missed_samples x T must fit the DAQ's RPDO deadline: the responder's (sync-stepped,
        // 3 SYNCs) is kept by the held command, so the bound is stated as 20 periods here
        config.bus.daq_rpdo_deadline_periods = 20;
    }
    let responder = Responder::start(plant, config.loop_.period_s(), 3, behaviour);
    config.bus.address = responder.daemon_address().parse().unwrap();
    let watcher = testkit::stall::Watcher::start();
    let outcome = run_against(&config, duration_s);
    let host = watcher.stop_load();
    (outcome, responder.stop(), host)
}

/// [`fault_run`] with `check` over its outcome, up to 3 runs: a run that fails the check runs
/// again (noted in the test report) only when the watcher saw a host stall of at least
/// `stall_ms`, enough to lose the samples that fault the loop early, or a host starved
/// throughout (then a failed last attempt is noted as no verdict); without either the failure
/// stands at once, since it is what a regression would look like.
fn fault_case(
    test: &str,
    behaviour: Behaviour,
    duration_s: f64,
    stall_ms: f64,
    check: impl Fn(&pneuma_daemon::run::RunOutcome, &common::Report) -> Result<(), String>,
) {
    for attempt in 1..=3 {
        let (outcome, report, host) = fault_run(behaviour, duration_s);
        let Err(problem) = check(&outcome, &report) else {
            return;
        };
        let problem = format!("{problem} (run {attempt})");
        if !host.explains(stall_ms * 1e3) {
            panic!("{problem} ({host})");
        }
        if attempt == 3 {
            return testkit::stall::last_attempt_failed(test, &problem, &host);
        }
        testkit::report::rerun(test, attempt + 1, 3, &format!("{problem}; {host}"));
    }
}

fn fault_names(outcome: &pneuma_daemon::run::RunOutcome) -> Vec<&'static str> {
    outcome.stats.faults.iter().map(|f| f.fault).collect()
}

#[test]
fn a_silent_daq_faults_and_gets_the_safe_command_within_max_missed_plus_one() {
    let silent_after = 400;
    let behaviour = Behaviour {
        silent_after: Some(silent_after),
        ..Default::default()
    };
    fault_case(
        "a_silent_daq_faults_and_gets_the_safe_command_within_max_missed_plus_one",
        behaviour,
        1.0,
        3.0,
        |outcome, report| {
            let faults = fault_names(outcome);
            if faults.first() != Some(&"sensor_timeout") {
                return Err(format!("faults {faults:?}, expected sensor_timeout first"));
            }
            let disabled_at = report.first_disable_at_sync.ok_or("no safe RPDO")?;
            eprintln!("silent after SYNC {silent_after}, safe RPDO after SYNC {disabled_at}");
            if !(disabled_at > silent_after && disabled_at <= silent_after + 3 + 1) {
                return Err(format!(
                    "safe command after SYNC {disabled_at}, DAQ silent after {silent_after}"
                ));
            }
            if outcome.timing.final_state != "Fault" {
                return Err(format!("final state {}", outcome.timing.final_state));
            }
            Ok(())
        },
    );
}

#[test]
fn corrupted_tpdos_fault_as_e2e_errors() {
    let behaviour = Behaviour {
        corrupt_tpdo_from: Some(300),
        ..Default::default()
    };
    fault_case(
        "corrupted_tpdos_fault_as_e2e_errors",
        behaviour,
        0.8,
        3.0,
        |outcome, report| {
            let faults = fault_names(outcome);
            if faults.first() != Some(&"e2e_error") {
                return Err(format!("faults {faults:?}, expected e2e_error first"));
            }
            if outcome.stats.e2e_errors < 4 {
                return Err(format!("{} E2E errors", outcome.stats.e2e_errors));
            }
            let disabled_at = report.first_disable_at_sync.ok_or("no safe RPDO")?;
            if disabled_at > 300 + 3 {
                return Err(format!("safe command after SYNC {disabled_at}"));
            }
            Ok(())
        },
    );
}

#[test]
fn an_emcy_and_a_lost_heartbeat_are_faults() {
    let emergency = Behaviour {
        emergency_at: Some(300),
        ..Default::default()
    };
    fault_case(
        "an_emcy_and_a_lost_heartbeat_are_faults",
        emergency,
        0.6,
        20.0,
        |outcome, _| match fault_names(outcome).as_slice() {
            ["daq_emergency"] => Ok(()),
            other => Err(format!("faults {other:?}, expected [daq_emergency]")),
        },
    );
    let heartbeat = Behaviour {
        heartbeat_stop_after: Some(200),
        ..Default::default()
    };
    fault_case(
        "an_emcy_and_a_lost_heartbeat_are_faults",
        heartbeat,
        1.0,
        20.0,
        |outcome, report| {
            if fault_names(outcome) != ["heartbeat_lost"] {
                return Err(format!(
                    "faults {:?}, expected [heartbeat_lost]",
                    fault_names(outcome)
                ));
            }
            // the heartbeat timeout is 350 ms: the fault comes 250..=450 ms after the last
            // heartbeat
            let at = outcome.stats.faults[0].cycle;
            if !(300..=800).contains(&at) {
                return Err(format!("heartbeat fault at cycle {at}"));
            }
            report
                .first_disable_at_sync
                .map(|_| ())
                .ok_or_else(|| "no safe RPDO".to_owned())
        },
    );
}

fn wait_for_state(
    subscriber: &shm_schema::StateSubscriber,
    timeout: Duration,
    mut predicate: impl FnMut(&StateSample) -> bool,
) -> Option<StateSample> {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        while let Some(sample) = subscriber.receive().unwrap() {
            if predicate(&sample) {
                return Some(sample);
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    None
}

#[test]
fn commands_over_shm_change_the_published_state_and_invalid_ones_change_nothing() {
    let _serial = common::exclusive();
    let (mut config, plant) = scenario_config("paper-prop-under50-estimated");
    // the EMCY comes when the test asks for it (`send_emergency` below), not at a fixed SYNC:
    // a CI run once spent so long in the steps before that a fixed SYNC 4000 faulted the loop
    // during the trajectory move
    let responder = Responder::start(plant, config.loop_.period_s(), 5, Behaviour::default());
    config.bus.address = responder.daemon_address().parse().unwrap();
    config.shm.enabled = true;
    config.shm.axis = format!("cmdtest{}", std::process::id());
    // this test is about commands: hold through this VM's multi-millisecond stalls
    config.loop_.max_missed_samples = 20;
    // max_missed_samples x T must fit the DAQ's RPDO deadline: the responder's (sync-stepped,
    // 3 SYNCs) is kept by the held command, so the bound is stated as 20 periods here
    config.bus.daq_rpdo_deadline_periods = 20;
    config.loop_.max_consecutive_overruns = 50;
    let axis = AxisName::new(&config.shm.axis).unwrap();
    let status = Arc::new(SharedStatus::default());
    let daemon_status = Arc::clone(&status);
    let daemon = std::thread::spawn(move || {
        run(
            &config,
            &RunOptions {
                duration: Some(Duration::from_secs(10)),
                arm: false,
                stall_after: None,
            },
            daemon_status,
        )
    });

    let client = {
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            if let Ok(client) = ClientNode::new(&axis, "cmdtest") {
                if let (Ok(state), Ok(commands)) = (client.open_state(4096), client.open_commands())
                {
                    if commands.server_connected() {
                        break (client, state, commands);
                    }
                }
            }
            assert!(
                Instant::now() < deadline,
                "daemon's services did not appear"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    let (_node, state, mut commands) = client;
    let timeout = Duration::from_secs(2);
    let ready = wait_for_state(&state, Duration::from_secs(3), |s| {
        s.machine_state() == Some(MachineState::Ready)
    })
    .expect("Ready");
    assert_eq!(ready.u, 0.0);

    // invalid commands are rejected with a reason and change nothing
    let reject = |commands: &mut shm_schema::CommandClient, command: Command| {
        let answer = commands.send(&command, timeout).unwrap();
        assert!(!answer.is_accepted(), "{command:?} accepted");
        answer.reject_reason().unwrap()
    };
    assert_eq!(
        reject(&mut commands, Command::Reset),
        RejectReason::NotFaulted
    );
    assert_eq!(
        reject(
            &mut commands,
            Command::SetGain {
                key: GainKey::Kp,
                value: -1.0
            }
        ),
        RejectReason::NonPositiveGain
    );
    assert_eq!(
        reject(
            &mut commands,
            Command::TrajectorySine {
                amplitude_m: 0.6,
                omega_rad_s: 2.0,
                offset_m: 0.5
            }
        ),
        RejectReason::TrajectoryOutsideStroke
    );
    let mut unknown_law = Command::SetLaw(ControlLaw::Proportional).to_request(0);
    unknown_law.arg_code = 77;
    let answer = commands.send_request(unknown_law, timeout).unwrap();
    assert_eq!(answer.reject_reason(), Some(RejectReason::UnknownLaw));
    let still = wait_for_state(&state, timeout, |_| true).unwrap();
    assert_eq!(still.machine_state(), Some(MachineState::Ready));
    assert_eq!(still.law(), Some(ControlLaw::Proportional));

    // arm: Running, the valve moves
    let answer = commands.send(&Command::Arm, timeout).unwrap();
    assert!(answer.is_accepted(), "{answer:?}");
    assert_eq!(answer.machine_state, MachineState::Running as u32);
    let running = wait_for_state(&state, timeout, |s| {
        s.machine_state() == Some(MachineState::Running) && s.u != 0.0
    });
    assert!(running.is_some());

    // law switch while running: bumpless (no jump in u beyond the normal cycle-to-cycle
    // change). Only steps between consecutive cycles count, and none within
    // `SETTLE_AFTER_MISS` cycles of a missed sample or an overrun: a missed sample holds the
    // command and the estimators take a few cycles to absorb the two-period step in the
    // readings (a CI run saw du 0.075 two cycles after 3 missed samples, vs 0.015 normally);
    // an overrun skips a deadline, so the trajectory moves two periods while this
    // sync-stepped plant moves one (du 0.33-0.55 seen here after a skipped deadline).
    const SETTLE_AFTER_MISS: u64 = 10;
    // A bump shows in the step across the switch and the transient right after it: the
    // switch cycle and this many after it are judged. (Judging all 300 new-law cycles against
    // the old law's normal steps judged the host: a CI run with 43 missed samples and overruns
    // in them saw 0.032 against 0.014 somewhere in the 300.)
    const TRANSFER_CYCLES: usize = 30;
    let watcher = testkit::stall::Watcher::start();
    let mut before: Vec<(u64, f64, u64)> = Vec::new();
    wait_for_state(&state, Duration::from_secs(3), |s| {
        before.push((s.cycle, s.u, s.missed_samples + s.overruns));
        before.len() >= 1500
    });
    let answer = commands
        .send(&Command::SetLaw(ControlLaw::VariableStructure), timeout)
        .unwrap();
    assert!(answer.is_accepted());
    // every sample after the command: the last ones of the old law, then 300 of the new one
    // (as many as the 300 normal ones compared); the window starts at the last old-law cycle,
    // so the step across the switch counts
    let mut around: Vec<(u64, f64, u64, bool)> = Vec::new();
    let mut switched_samples = 0;
    wait_for_state(&state, timeout, |s| {
        let new_law = s.law() == Some(ControlLaw::VariableStructure);
        switched_samples += usize::from(new_law);
        around.push((s.cycle, s.u, s.missed_samples + s.overruns, new_law));
        switched_samples >= 300
    });
    let host = watcher.stop_load();
    let first_new = around
        .iter()
        .position(|s| s.3)
        .expect("the new law in the state stream");
    assert!(first_new > 0, "no old-law sample after the command");
    let after: Vec<(u64, f64, u64)> = around[first_new - 1..]
        .iter()
        .map(|&(cycle, u, count, _)| (cycle, u, count))
        .collect();
    let max_step = |samples: &[(u64, f64, u64)]| {
        let mut last_miss_cycle: Option<u64> = None;
        let mut max = 0.0f64;
        let mut counted = 0;
        for w in samples.windows(2) {
            let ((c0, u0, m0), (c1, u1, m1)) = (w[0], w[1]);
            if m1 != m0 {
                last_miss_cycle = Some(c1);
            }
            let settled = last_miss_cycle.is_none_or(|m| c1 >= m + SETTLE_AFTER_MISS);
            if c1 == c0 + 1 && settled {
                max = max.max((u1 - u0).abs());
                counted += 1;
            }
        }
        (max, counted)
    };
    let transfer = &after[..after.len().min(TRANSFER_CYCLES + 1)];
    let ((normal, normal_n), (switched, switched_n), (settled_new, _)) = (
        max_step(&before[before.len() - 300..]),
        max_step(transfer),
        max_step(&after[transfer.len() - 1..]),
    );
    let disturbances = transfer.last().unwrap().2 - transfer[0].2;
    eprintln!(
        "max |du| per cycle: normal {normal:.4} ({normal_n} steps), across the law switch \
         {switched:.4} ({switched_n} steps of {TRANSFER_CYCLES}; missed samples + overruns \
         meanwhile: {disturbances}), the new law afterwards {settled_new:.4}; {host}"
    );
    // a bump is a step beyond both laws' own: bounded by twice the larger normal step
    let bound = 2.0 * normal.max(settled_new).max(0.01);
    let problem = if switched_n < 10 {
        Some(format!(
            "too few clean steps across the switch: {switched_n}"
        ))
    } else if switched > bound {
        Some(format!(
            "a bump at the law switch: |du| {switched} > {bound}"
        ))
    } else {
        None
    };
    if let Some(problem) = problem {
        // on a starved host the steps say more about the host than about the switch (a
        // SKIP line says so); elsewhere it is a bump
        testkit::stall::last_attempt_failed(
            "commands_over_shm_change_the_published_state_and_invalid_ones_change_nothing",
            &format!("law switch: {problem} with {disturbances} disturbances"),
            &host,
        );
    }

    // a gain change is applied and a trajectory command accepted
    assert!(commands
        .send(
            &Command::SetGain {
                key: GainKey::Lambda,
                value: 40.0
            },
            timeout
        )
        .unwrap()
        .is_accepted());
    assert!(commands
        .send(
            &Command::TrajectoryMove {
                to_m: 0.4,
                time_s: 0.5
            },
            timeout
        )
        .unwrap()
        .is_accepted());
    let moved = wait_for_state(&state, Duration::from_secs(2), |s| {
        (s.y_d - 0.4).abs() < 1e-9
    });
    assert!(moved.is_some(), "y_d did not reach the move's target");

    // the responder's EMCY faults the loop: arm refused until reset
    responder.send_emergency();
    let faulted = wait_for_state(&state, Duration::from_secs(6), |s| {
        s.machine_state() == Some(MachineState::Fault)
    })
    .expect("Fault");
    assert_eq!(faulted.u, 0.0);
    assert_eq!(faulted.faults(), shm_schema::FaultFlags::DAQ_EMERGENCY);
    assert_eq!(
        reject(&mut commands, Command::Arm),
        RejectReason::ArmWhileFaulted
    );
    // the DAQ's error is still active (no EMCY 0x0000 yet): the reset waits in PreOperational
    let answer = commands.send(&Command::Reset, timeout).unwrap();
    assert!(answer.is_accepted(), "{answer:?}");
    assert_eq!(answer.machine_state, MachineState::PreOperational as u32);
    // the DAQ clears its error: Ready
    responder.clear_emergency();
    let ready = wait_for_state(&state, Duration::from_secs(6), |s| {
        s.machine_state() == Some(MachineState::Ready)
    });
    assert!(ready.is_some(), "Ready after the DAQ's EMCY 0x0000");

    status.stop.store(true, Ordering::Relaxed);
    let outcome = daemon.join().unwrap().unwrap();
    assert_eq!(outcome.stats.faults.len(), 1);
    drop(responder);
}

/// The vcan interface of the vcan suite, or `None` (printing and noting the skip).
fn vcan_iface_or_skip(name: &str) -> Option<String> {
    testkit::vcan::iface_or_skip(name)
}

/// The control period of the `vcan_` tests: the vcan suite may run in a software-emulated VM
/// (wake-up latency p50 about 250 us, p99 beyond 4 ms) where every 1 ms cycle overran; at
/// 5 ms the paper's setting tracks as at 1 ms (`pneumad simulate`: 7.07 vs 7.06 mm).
const VCAN_PERIOD_US: u32 = 5000;

/// The plant's integrator step in the `vcan_` tests (DAQ and simulate alike): in the emulated
/// guest the DAQ's answer to a SYNC is mostly the plant's integration over the period (500 RK4
/// steps of 10 us per 5 ms, 3-5 ms there, near the 0.9 T deadline); at 100 us (sub-stepped where
/// stiff, as the plant does) it fits.
const VCAN_PLANT_STEP_S: f64 = 1e-4;

/// The closed loop on SocketCAN (vcan), the in-test DAQ on its own socket of the same bus, at
/// [`VCAN_PERIOD_US`]: the TPDO deadline is 0.9 T and up to 50 missed samples in a row are
/// held. The co-simulation's result must still match `pneumad simulate` (same config, same
/// period) within 1 mm.
#[test]
fn vcan_closed_loop_tracks_like_simulate() {
    let Some(iface) = vcan_iface_or_skip("vcan_closed_loop_tracks_like_simulate") else {
        return;
    };
    let _serial = common::exclusive();
    let scenario = "paper-vsc-under50-estimated";
    let (mut config, mut plant) = scenario_config(scenario);
    plant.integrator.step_s = VCAN_PLANT_STEP_S;
    config.loop_.period_us = VCAN_PERIOD_US;
    config.loop_.overrun_policy = pneuma_rt::OverrunPolicy::CatchUp;
    // a co-simulation: wall-clock overruns mean nothing against the SYNC-stepped responder
    // (switched off on purpose), and 50 held samples (0.25 s, the bounds' ceiling) need the
    // DAQ's deadline stated as 50 (the responder's is kept by the held command)
    config.limits.allow_disabled = pneuma_daemon::config::Protections::default()
        .with(pneuma_daemon::config::Protection::Overruns);
    config.loop_.max_missed_samples = 50;
    config.bus.daq_rpdo_deadline_periods = 50;
    config.bus.tpdo_deadline_fraction = 0.9;
    let address = format!("socketcan:{iface}");
    let daq_bus = io_drivers::open_bus(&address.parse().unwrap()).unwrap();
    let responder = Responder::start_on(
        daq_bus,
        address.clone(),
        plant,
        config.loop_.period_s(),
        7,
        Behaviour::default(),
    );
    config.bus.address = address.parse().unwrap();
    let outcome = run_against(&config, 4.2);
    let report = responder.stop();
    let mut file = pneuma_daemon::sim::scenario(scenario).unwrap();
    file.plant.integrator.step_s = VCAN_PLANT_STEP_S;
    file.daemon.loop_.period_us = VCAN_PERIOD_US;
    file.simulation.duration_s = 4.0;
    let sim = pneuma_daemon::sim::run(&file, scenario).unwrap().summary;
    let bus = &outcome.stats;
    eprintln!(
        "vcan: max after 2 s {:.3} mm (cycles {}, missed {}, overruns {}, faults {:?}); \
         simulate {:.3} mm; wake latency p99 {} us; SYNC->RPDO p50 {} us p99 {} us",
        bus.tracking_error_mm.max_after_2s,
        bus.cycles,
        bus.missed_samples,
        bus.overruns,
        bus.faults,
        sim.max_abs_err_mm_after_2s,
        bus.wake_latency_us.p99,
        outcome.timing.sync_to_command_us.p50_us,
        outcome.timing.sync_to_command_us.p99_us,
    );
    assert!(bus.faults.is_empty(), "{:?}", bus.faults);
    // 4 s of trajectory at 200 Hz
    assert!(report.rpdo_applied > 600, "{report:?}");
    assert!(
        (bus.tracking_error_mm.max_after_2s - sim.max_abs_err_mm_after_2s).abs() <= 1.0,
        "vcan {} mm vs simulate {} mm",
        bus.tracking_error_mm.max_after_2s,
        sim.max_abs_err_mm_after_2s
    );
}

/// On vcan: a silent DAQ faults the loop with `sensor_timeout` and the safe command follows
/// within `max_missed_samples + 1` SYNCs of the silence. Counted by the DAQ in SYNCs from the
/// first SYNC it leaves unanswered, whatever the loop did before (in a software-emulated guest
/// the loop may already have gone safe for a host stall; then the first RPDO after the silence
/// is safe at once, which the bound accepts and the test notes), so guest speed cannot matter.
#[test]
fn vcan_a_silent_daq_gets_the_safe_command_within_max_missed_plus_one() {
    const NAME: &str = "vcan_a_silent_daq_gets_the_safe_command_within_max_missed_plus_one";
    let Some(iface) = vcan_iface_or_skip(NAME) else {
        return;
    };
    let _serial = common::exclusive();
    let (mut config, mut plant) = scenario_config("paper-vsc-under50-estimated");
    plant.integrator.step_s = VCAN_PLANT_STEP_S;
    config.trajectory.kind = pneumatics::TrajectoryKind::Hold;
    config.loop_.period_us = VCAN_PERIOD_US;
    config.loop_.overrun_policy = pneuma_rt::OverrunPolicy::CatchUp;
    config.limits.allow_disabled = pneuma_daemon::config::Protections::default()
        .with(pneuma_daemon::config::Protection::Overruns);
    // held samples before the fault: a guest stall below 10 periods does not fault the loop
    // before the silence; the bound below follows the setting (and max_missed_samples x T must
    // fit the DAQ's RPDO deadline, stated alike)
    config.loop_.max_missed_samples = 10;
    config.bus.daq_rpdo_deadline_periods = 10;
    config.bus.tpdo_deadline_fraction = 0.9;
    let max_missed = u64::from(config.loop_.max_missed_samples);
    let address = format!("socketcan:{iface}");
    let daq_bus = io_drivers::open_bus(&address.parse().unwrap()).unwrap();
    // silent after 1 s of loop time (Running starts with the first heartbeat, ~0.2 s)
    let silent_after = 200;
    let responder = Responder::start_on(
        daq_bus,
        address.clone(),
        plant,
        config.loop_.period_s(),
        3,
        Behaviour {
            silent_after: Some(silent_after),
            ..Default::default()
        },
    );
    config.bus.address = address.parse().unwrap();
    let outcome = run_against(&config, 1.8);
    let report = responder.stop();
    let faults: Vec<&str> = outcome.stats.faults.iter().map(|f| f.fault).collect();
    // The silence is a sample fault: `sensor_timeout`. Missing and stale samples share one
    // consecutive-failure counter whose flag names the last kind (docs/design.md#safety-state-
    // machine), so where wall-clock timing is not real (an emulated guest, where TPDOs answering
    // the SYNCs just before the silence come late, stale) the flag may say `e2e_error`.
    let sample_fault = if testkit::vcan::timing_is_real() {
        faults.contains(&"sensor_timeout")
    } else {
        faults.contains(&"sensor_timeout") || faults.contains(&"e2e_error")
    };
    let safe_at = report
        .first_safe_rpdo_after_silence
        .expect("a safe RPDO after the silence");
    let enabled_at_silence = report.enabled_at_silence.expect("the DAQ fell silent");
    eprintln!(
        "silent after SYNC {silent_after}: valve enabled at the silence {enabled_at_silence}, \
         first safe RPDO at SYNC {safe_at}, faults {faults:?}"
    );
    if !enabled_at_silence {
        testkit::report::measured(
            NAME,
            &format!("the loop had gone safe before the silence ({faults:?}): bound met trivially"),
        );
    }
    assert!(
        safe_at > silent_after && safe_at <= silent_after + max_missed + 1,
        "safe command at SYNC {safe_at}, DAQ silent after {silent_after}, max_missed {max_missed}"
    );
    assert!(sample_fault, "no sample fault latched: {faults:?}");
}
