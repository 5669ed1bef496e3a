//! The controller integrates over the interval between the DAQ's sample instants, not the
//! nominal cycle difference. A late wake-up followed by skipped deadlines (skip-missed) makes
//! the two differ by up to the length of the stall; the flow estimates of eqs. (2)-(3) divide by
//! that interval and the adaptation (eqs. 19-20) integrates over it.
//!
//! The loop runs in simulated time against a plant sampled at the instant the loop woke (as a
//! DAQ sampling on SYNC does), with a 12 ms late wake-up every 0.4 s. Told the sample times
//! (`DaqPort::sample_time_ns`, what `bus.sample_time = "sync-sent"` does), Q_hat converges as
//! without stalls; on the nominal grid it does not.

use std::cell::Cell;
use std::rc::Rc;

use plant_emulator::{Plant, PlantState};
use pneuma_daemon::{ControlLoop, CycleClock, DaqPort, SampleFault, ValveCommand};
use pneumatics::Measurement;

/// Late wake-up of every stalled cycle, ns.
const STALL_NS: u64 = 12_000_000;
/// Every this many deadlines one wakes late.
const STALL_EVERY: u64 = 400;

/// Simulated time with a late wake-up every [`STALL_EVERY`] deadlines; `now` is shared with
/// the DAQ, which samples the plant at that instant.
struct StallingClock {
    now_ns: Rc<Cell<u64>>,
    period_ns: u64,
}

impl CycleClock for StallingClock {
    fn wait_until(&mut self, deadline_ns: u64) -> u64 {
        let stalled = (deadline_ns / self.period_ns) % STALL_EVERY == STALL_EVERY - 1;
        let wake = deadline_ns + if stalled { STALL_NS } else { 0 };
        self.now_ns.set(self.now_ns.get().max(wake));
        self.now_ns.get() - deadline_ns
    }
    fn now_ns(&mut self) -> u64 {
        self.now_ns.get()
    }
}

/// The plant, sampled (noise-free sensors, no true signals: the estimators run) at the
/// clock's instant; reports that instant as the sample time if `report_sample_time`.
struct PlantDaq {
    plant: Plant,
    state: PlantState,
    command: f64,
    now_ns: Rc<Cell<u64>>,
    report_sample_time: bool,
    sample_ns: u64,
}

impl DaqPort for PlantDaq {
    fn read(&mut self, _cycle: u64) -> Result<Measurement, SampleFault> {
        self.sample_ns = self.now_ns.get();
        let target_s = self.sample_ns as f64 * 1e-9;
        let remaining_s = target_s - self.state.time_s;
        if remaining_s > 1e-12 {
            self.plant
                .advance(&mut self.state, self.command, remaining_s);
        }
        Ok(Measurement {
            position_m: self.state.position_m,
            pressure_1_pa: self.state.p1_pa,
            pressure_2_pa: self.state.p2_pa,
            supply_pressure_pa: self.plant.config().cylinder.supply_pressure_pa,
            truth: None,
        })
    }
    fn sample_time_ns(&self) -> Option<u64> {
        self.report_sample_time.then_some(self.sample_ns)
    }
    fn write(&mut self, _cycle: u64, command: ValveCommand) {
        self.command = if command.enable { command.command } else { 0.0 };
    }
    fn safe(&mut self) {
        self.command = 0.0;
    }
}

struct Outcome {
    /// Largest relative error of the four Q_hat at the end.
    worst_q_hat_error: f64,
    /// Largest |sample_interval_s - true interval| seen, s.
    worst_interval_error_s: f64,
    stalls: u64,
    overruns: u64,
}

fn run(report_sample_time: bool, stalls: bool) -> Outcome {
    let file = pneuma_daemon::sim::scenario("paper-vsc-under50-estimated").unwrap();
    let mut config = file.daemon.clone();
    // a 12 ms stall is 13 periods between two samples: the DAQ's RPDO deadline (else a
    // `stall`) and the controller's dt clamp (`loop.max_dt_periods`) set above it, since this
    // test is about integrating over the true interval
    config.bus.daq_rpdo_deadline_periods = 20;
    config.loop_.max_dt_periods = 20;
    let plant = Plant::new(file.plant).unwrap();
    let true_q = file.plant.valve.flow_maxima();
    let now_ns = Rc::new(Cell::new(0));
    let period_ns = u64::from(config.loop_.period_us) * 1000;
    let daq = PlantDaq {
        state: plant.initial_state(),
        plant,
        command: 0.0,
        now_ns: now_ns.clone(),
        report_sample_time,
        sample_ns: 0,
    };
    let clock = StallingClock {
        now_ns: now_ns.clone(),
        period_ns: if stalls { period_ns } else { u64::MAX },
    };
    let mut control = ControlLoop::new_running(&config, daq, clock).unwrap();
    let mut previous_sample_ns = None;
    let mut worst_interval_error_s: f64 = 0.0;
    let mut stalls_seen = 0;
    let mut last = None;
    while now_ns.get() < 10_000_000_000 {
        let sample = control.run_cycle();
        if sample.wake_latency_ns > 0 {
            stalls_seen += 1;
        }
        let sample_ns = control.daq().sample_ns;
        if let Some(previous) = previous_sample_ns {
            let true_interval_s = (sample_ns - previous) as f64 * 1e-9;
            worst_interval_error_s =
                worst_interval_error_s.max((sample.sample_interval_s - true_interval_s).abs());
        }
        previous_sample_ns = Some(sample_ns);
        last = Some(sample);
    }
    let last = last.unwrap();
    assert!(last.faults.is_empty(), "{:?}", last.faults);
    let worst_q_hat_error = (0..4)
        .map(|i| ((last.q_hat_kgps[i] - true_q[i]) / true_q[i]).abs())
        .fold(0.0, f64::max);
    Outcome {
        worst_q_hat_error,
        worst_interval_error_s,
        stalls: stalls_seen,
        overruns: last.overruns,
    }
}

#[test]
fn the_controller_integrates_over_the_true_sample_interval_across_stalls() {
    let clean = run(true, false);
    let told = run(true, true);
    let nominal = run(false, true);
    eprintln!(
        "Q_hat worst final error: no stalls {:.2} %, stalls with sample times {:.2} %, stalls on \
         the nominal grid {:.2} %; {} stalls, {} deadlines skipped; worst interval error {:.3} ms \
         told vs {:.3} ms nominal",
        100.0 * clean.worst_q_hat_error,
        100.0 * told.worst_q_hat_error,
        100.0 * nominal.worst_q_hat_error,
        told.stalls,
        told.overruns,
        1e3 * told.worst_interval_error_s,
        1e3 * nominal.worst_interval_error_s,
    );
    assert!(told.stalls >= 20, "{} stalls", told.stalls);
    assert!(told.overruns >= 20 * (STALL_NS / 1_000_000 - 1));
    // told the sample times, the interval is exact; on the nominal grid it is off by the stall
    assert!(told.worst_interval_error_s < 1e-9);
    assert!(nominal.worst_interval_error_s > 0.9 * STALL_NS as f64 * 1e-9);
    assert!(
        clean.worst_q_hat_error < 0.05,
        "{}",
        clean.worst_q_hat_error
    );
    // the stalls cost the adaptation little when the interval is right ...
    assert!(
        told.worst_q_hat_error < 0.05,
        "with sample times: {}",
        told.worst_q_hat_error
    );
    // ... and much more when it is not (43.8 % when written)
    assert!(
        nominal.worst_q_hat_error > 0.2,
        "nominal {} vs told {}",
        nominal.worst_q_hat_error,
        told.worst_q_hat_error
    );
}
