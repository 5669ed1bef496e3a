//! The timer on the real clock (behaviour: cycle numbers, the deadline grid, overrun handling;
//! never durations) and the real-time setup on this machine.

use std::time::Duration;

use pneuma_rt::setup::{current_cpu_affinity, current_sched_policy_and_priority};
use pneuma_rt::{apply, monotonic_now_ns, OverrunPolicy, PeriodicTimer, RtConfig};

const PERIOD_NS: u64 = 200_000;

fn sleep_ns(ns: u64) {
    std::thread::sleep(Duration::from_nanos(ns));
}

#[test]
fn wakes_are_numbered_and_stay_on_the_deadline_grid() {
    let first_deadline = monotonic_now_ns() + PERIOD_NS;
    let mut timer =
        PeriodicTimer::starting_at(first_deadline, PERIOD_NS, OverrunPolicy::SkipMissed);
    let mut previous_deadline = None;
    for expected_cycle in 0..50 {
        let wake = timer.wait().unwrap();
        assert_eq!(wake.cycle, expected_cycle);
        assert_eq!(
            (wake.deadline_ns - first_deadline) % PERIOD_NS,
            0,
            "off the grid"
        );
        assert!(wake.woke_ns >= wake.deadline_ns, "woke before the deadline");
        assert_eq!(wake.wake_latency_ns, wake.woke_ns - wake.deadline_ns);
        if let Some(previous) = previous_deadline {
            // one period later, plus any skipped ones
            assert_eq!(
                wake.deadline_ns,
                previous + PERIOD_NS * (1 + wake.skipped_periods)
            );
        }
        previous_deadline = Some(wake.deadline_ns);
    }
    assert_eq!(timer.cycles(), 50);
}

#[test]
fn skip_missed_skips_the_deadlines_a_long_cycle_overran() {
    let mut timer =
        PeriodicTimer::new(Duration::from_nanos(PERIOD_NS), OverrunPolicy::SkipMissed).unwrap();
    let before = timer.wait().unwrap();
    // "work" for five periods: at least deadlines +1T..+4T are then in the past
    sleep_ns(5 * PERIOD_NS);
    let after = timer.wait().unwrap();
    assert!(after.overrun);
    assert!(
        after.skipped_periods >= 4,
        "skipped {}",
        after.skipped_periods
    );
    assert_eq!(
        after.deadline_ns,
        before.deadline_ns + PERIOD_NS * (1 + after.skipped_periods)
    );
    assert!(after.deadline_ns >= before.woke_ns + 4 * PERIOD_NS);
    assert_eq!(after.cycle, 1);
    assert_eq!(timer.overruns(), u64::from(before.overrun) + 1);
    assert_eq!(
        timer.skipped_periods(),
        before.skipped_periods + after.skipped_periods
    );
}

#[test]
fn catch_up_keeps_every_deadline_after_an_overrun() {
    let mut timer =
        PeriodicTimer::new(Duration::from_nanos(PERIOD_NS), OverrunPolicy::CatchUp).unwrap();
    let first = timer.wait().unwrap();
    sleep_ns(5 * PERIOD_NS);
    // the next four deadlines are already past: each wait returns for the next grid point
    for k in 1..=4u64 {
        let wake = timer.wait().unwrap();
        assert_eq!(wake.deadline_ns, first.deadline_ns + k * PERIOD_NS);
        assert_eq!(wake.skipped_periods, 0);
        assert!(wake.overrun);
        assert!(wake.wake_latency_ns >= (5 - k) * PERIOD_NS);
    }
    assert!(timer.overruns() >= 4);
    assert_eq!(timer.skipped_periods(), 0);
}

#[test]
fn rt_config_from_toml_names_the_bad_key() {
    let config: RtConfig = toml::from_str("priority = 90\ncpu_affinity = [0]\n").unwrap();
    assert_eq!(config.priority, 90);
    assert!(config.lock_memory, "defaults fill the missing keys");
    assert!(config.validate().is_ok());

    let bad: RtConfig = toml::from_str(
        "priority = 0\ncpu_affinity = [1, 1, 5000]\nprefault_stack_bytes = 1000000000\n",
    )
    .unwrap();
    let keys: Vec<&str> = bad.problems().iter().map(|problem| problem.key).collect();
    assert_eq!(
        keys,
        [
            "priority",
            "cpu_affinity",
            "cpu_affinity",
            "prefault_stack_bytes"
        ]
    );
    assert!(bad
        .validate()
        .unwrap_err()
        .to_string()
        .starts_with("priority: "));

    let unknown = toml::from_str::<RtConfig>("prio = 3\n").unwrap_err();
    assert!(unknown.to_string().contains("prio"), "{unknown}");
}

#[test]
fn apply_reports_what_the_kernel_did() {
    // On a thread of its own: SCHED_FIFO and affinity are per thread.
    let report = std::thread::spawn(|| {
        let config = RtConfig {
            priority: 7,
            cpu_affinity: vec![0],
            lock_memory: false,
            prefault_stack_bytes: 64 * 1024,
            hold_cpu_dma_latency: false,
            require_realtime: false,
        };
        let report = apply(&config).unwrap();
        let (policy, priority) = current_sched_policy_and_priority();
        let fifo_in_force = policy == libc::SCHED_FIFO && priority == 7;
        assert_eq!(report.sched_fifo_priority.is_some(), fifo_in_force);
        if report.cpu_affinity.is_some() {
            assert_eq!(current_cpu_affinity(), vec![0]);
        }
        report
    })
    .join()
    .unwrap();
    assert_eq!(report.stack_prefaulted_bytes, 64 * 1024);
    assert!(!report.memory_locked, "not requested");
    assert!(!report.cpu_dma_latency_held, "not requested");
    assert_eq!(report.realtime, report.warnings.is_empty());
    let fully_applied = report.sched_fifo_priority.is_some() && report.cpu_affinity.is_some();
    assert_eq!(report.realtime, fully_applied);
}

#[test]
fn apply_rejects_an_invalid_config_before_touching_anything() {
    let config = RtConfig {
        priority: 100,
        ..RtConfig::default()
    };
    let error = apply(&config).unwrap_err();
    assert!(error.to_string().contains("priority"), "{error}");
}
