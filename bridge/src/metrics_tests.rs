//! Unit tests of the exposition text (metrics.rs).

use super::*;

/// The value of the sample line that starts with `series` (`name{labels}`).
fn value(text: &str, series: &str) -> f64 {
    let line = text
        .lines()
        .find(|line| line.starts_with(series) && line[series.len()..].starts_with(' '))
        .unwrap_or_else(|| panic!("no sample {series} in\n{text}"));
    line[series.len() + 1..].parse().unwrap()
}

fn diagnostics_with(latencies_ns: &[u64]) -> Diagnostics {
    let mut diagnostics = Diagnostics::default();
    for latency in latencies_ns {
        diagnostics.record_latency(*latency);
    }
    diagnostics
}

fn snapshot(diagnostics: Option<Diagnostics>, state: Option<StateSample>) -> Snapshot {
    Snapshot {
        diagnostics,
        state,
        bridge: BridgeCounters::default(),
    }
}

const LATENCIES_NS: [u64; 7] = [3_500, 7_200, 10_000, 12_000, 45_000, 999_999, 2_000_000];

#[test]
fn histogram_buckets_are_cumulative_and_inf_is_every_sample() {
    let d = diagnostics_with(&LATENCIES_NS);
    let text = render_to_string("ax", &snapshot(Some(d), None), &LatencyBounds::default());
    let buckets: Vec<(String, f64)> = text
        .lines()
        .filter_map(|line| {
            line.strip_prefix("pneuma_wake_latency_seconds_bucket{axis=\"ax\",le=\"")
        })
        .map(|rest| {
            let (le, value) = rest.split_once("\"} ").unwrap();
            (le.to_owned(), value.parse().unwrap())
        })
        .collect();
    let les: Vec<&str> = buckets.iter().map(|(le, _)| le.as_str()).collect();
    assert_eq!(
        les,
        ["0.00001", "0.00002", "0.00005", "0.0001", "0.0002", "0.0005", "0.001", "+Inf"]
    );
    let counts: Vec<f64> = buckets.iter().map(|(_, v)| *v).collect();
    // < 10 us: 3.5, 7.2; 10.000 us lies in the daemon's [10, 11) us bucket
    assert_eq!(counts, [2.0, 4.0, 5.0, 5.0, 5.0, 5.0, 6.0, 7.0]);
    assert!(counts.windows(2).all(|pair| pair[0] <= pair[1]));
    let count = value(&text, "pneuma_wake_latency_seconds_count{axis=\"ax\"}");
    assert_eq!(count, 7.0);
    assert_eq!(count, *counts.last().unwrap());
}

#[test]
fn histogram_sum_is_the_exact_latency_sum() {
    let d = diagnostics_with(&LATENCIES_NS);
    let text = render_to_string("ax", &snapshot(Some(d), None), &LatencyBounds::default());
    let sum = value(&text, "pneuma_wake_latency_seconds_sum{axis=\"ax\"}");
    let expected_ns: u64 = LATENCIES_NS.iter().sum();
    assert_eq!(sum, expected_ns as f64 / 1e9);
    assert_eq!((sum * 1e9).round() as u64, expected_ns);
}

#[test]
fn label_values_are_escaped() {
    assert_eq!(escape_label_value("a\"b\\c\nd"), "a\\\"b\\\\c\\nd");
    let text = render_to_string("a\"x\\\n", &Snapshot::default(), &LatencyBounds::default());
    assert!(
        text.contains("pneuma_bridge_daemon_connected{axis=\"a\\\"x\\\\\\n\"} 0\n"),
        "{text}"
    );
    // every sample line stays one line
    assert!(text
        .lines()
        .all(|line| line.starts_with('#') || line.ends_with(" 0")));
}

#[test]
fn faults_by_name_and_the_current_state() {
    let mut state = sample_state();
    state.fault_flags = FaultFlags::E2E_ERROR.union(FaultFlags::STALL).0;
    state.machine_state = MachineState::Fault as u32;
    let text = render_to_string(
        "ax",
        &snapshot(None, Some(state)),
        &LatencyBounds::default(),
    );
    for (_, name) in FaultFlags::NAMED {
        let expected = f64::from(u8::from(name == "e2e_error" || name == "stall"));
        let series = format!("pneuma_fault_latched{{axis=\"ax\",fault=\"{name}\"}}");
        assert_eq!(value(&text, &series), expected, "{name}");
    }
    for candidate in MachineState::ALL {
        let series = format!(
            "pneuma_machine_state{{axis=\"ax\",state=\"{}\"}}",
            candidate.name()
        );
        let expected = f64::from(u8::from(candidate == MachineState::Fault));
        assert_eq!(value(&text, &series), expected);
    }
    assert_eq!(value(&text, "pneuma_machine_state_code{axis=\"ax\"}"), 4.0);
    assert_eq!(
        value(
            &text,
            "pneuma_q_hat_kilograms_per_second{axis=\"ax\",index=\"2\",flow=\"q2_fill\"}"
        ),
        state.q_hat[2]
    );
    assert_eq!(
        value(&text, "pneuma_tracking_error_meters{axis=\"ax\"}"),
        -0.0025
    );
    // an unknown state code: no state is current, the code says which it was
    state.machine_state = 99;
    let text = render_to_string(
        "ax",
        &snapshot(None, Some(state)),
        &LatencyBounds::default(),
    );
    assert!(!text
        .lines()
        .any(|l| l.starts_with("pneuma_machine_state{") && l.ends_with(" 1")));
    assert_eq!(value(&text, "pneuma_machine_state_code{axis=\"ax\"}"), 99.0);
}

fn sample_state() -> StateSample {
    StateSample {
        q_hat: [0.011, 0.0125, 0.0105, 0.012],
        tracking_error: -0.0025,
        ..StateSample::default()
    }
}

#[test]
fn counters_come_from_the_diagnostics_record() {
    let mut d = diagnostics_with(&[5_000]);
    d.cycle = 4_999;
    (d.overruns, d.missed_samples) = (3, 7);
    (
        d.e2e_crc_errors,
        d.e2e_counter_errors,
        d.e2e_length_errors,
        d.e2e_timeouts,
    ) = (1, 2, 3, 4);
    (
        d.can_tx_frames,
        d.can_rx_frames,
        d.can_tx_errors,
        d.can_bus_off,
    ) = (10, 20, 5, 1);
    d.exec_time_avg_ns = 42_000;
    let text = render_to_string("ax", &snapshot(Some(d), None), &LatencyBounds::default());
    assert_eq!(value(&text, "pneuma_cycles_total{axis=\"ax\"}"), 5_000.0);
    assert_eq!(value(&text, "pneuma_overruns_total{axis=\"ax\"}"), 3.0);
    assert_eq!(
        value(&text, "pneuma_missed_samples_total{axis=\"ax\"}"),
        7.0
    );
    for (reason, expected) in [
        ("crc", 1.0),
        ("counter", 2.0),
        ("length", 3.0),
        ("timeout", 4.0),
    ] {
        let series = format!("pneuma_e2e_errors_total{{axis=\"ax\",reason=\"{reason}\"}}");
        assert_eq!(value(&text, &series), expected);
    }
    assert_eq!(
        value(
            &text,
            "pneuma_can_frames_total{axis=\"ax\",direction=\"rx\"}"
        ),
        20.0
    );
    assert_eq!(value(&text, "pneuma_can_bus_off_total{axis=\"ax\"}"), 1.0);
    assert_eq!(
        value(&text, "pneuma_exec_time_avg_seconds{axis=\"ax\"}"),
        42e-6
    );
    // no state sample yet: its families are left out, not zeros
    assert!(!text.contains("pneuma_fault_latched"));
}

#[test]
fn every_sample_belongs_to_a_declared_family() {
    let d = diagnostics_with(&LATENCIES_NS);
    let text = render_to_string(
        "ax",
        &snapshot(Some(d), Some(sample_state())),
        &LatencyBounds::default(),
    );
    let mut declared: Vec<(String, String)> = Vec::new();
    for line in text.lines() {
        if let Some(rest) = line.strip_prefix("# TYPE ") {
            let (name, kind) = rest.split_once(' ').unwrap();
            declared.push((name.to_owned(), kind.to_owned()));
        } else if !line.starts_with('#') {
            let name = &line[..line.find('{').unwrap()];
            let (family, kind) = declared.last().expect("a sample before any TYPE");
            let ok = match kind.as_str() {
                "histogram" => ["_bucket", "_sum", "_count"]
                    .iter()
                    .any(|suffix| name == format!("{family}{suffix}")),
                _ => name == family,
            };
            assert!(ok, "{name} under the family {family} ({kind})");
        }
    }
    let names: Vec<&str> = declared.iter().map(|(n, _)| n.as_str()).collect();
    let mut unique = names.clone();
    unique.dedup();
    assert_eq!(names, unique, "a family declared twice");
    assert!(declared
        .iter()
        .all(|(name, kind)| (kind == "counter") == name.ends_with("_total")));
}

#[test]
fn bucket_bounds_are_checked() {
    assert_eq!(LatencyBounds::new(vec![]), Err(BoundsError::Empty));
    assert_eq!(
        LatencyBounds::new(vec![0, 5]),
        Err(BoundsError::OutOfRange(0))
    );
    assert_eq!(
        LatencyBounds::new(vec![10, 1001]),
        Err(BoundsError::OutOfRange(1001))
    );
    assert_eq!(
        LatencyBounds::new(vec![10, 10]),
        Err(BoundsError::NotAscending(10, 10))
    );
    assert_eq!(
        LatencyBounds::new(vec![1, 1000]).unwrap().as_us(),
        [1, 1000]
    );
}

#[test]
fn execution_time_is_a_histogram_from_the_daemons_buckets_with_an_exact_sum() {
    let mut d = Diagnostics::default();
    let exec_ns = [95_000u64, 101_000, 450_000, 1_200_000];
    for ns in exec_ns {
        d.record_exec_time(ns);
    }
    assert_eq!(d.exec_time_avg_ns, exec_ns.iter().sum::<u64>() / 4);
    assert_eq!(d.exec_time_max_ns, 1_200_000);
    let text = render_to_string("ax", &snapshot(Some(d), None), &LatencyBounds::default());
    let bucket = |le: &str| {
        value(
            &text,
            &format!("pneuma_exec_time_seconds_bucket{{axis=\"ax\",le=\"{le}\"}}"),
        )
    };
    assert_eq!(bucket("0.0001"), 1.0);
    assert_eq!(bucket("0.0002"), 2.0);
    assert_eq!(bucket("0.0005"), 3.0);
    // 1.2 ms is past the daemon's 1000 buckets: only in +Inf and the count
    assert_eq!(bucket("0.001"), 3.0);
    assert_eq!(bucket("+Inf"), 4.0);
    assert_eq!(
        value(&text, "pneuma_exec_time_seconds_count{axis=\"ax\"}"),
        4.0
    );
    let sum = value(&text, "pneuma_exec_time_seconds_sum{axis=\"ax\"}");
    assert_eq!((sum * 1e9).round() as u64, exec_ns.iter().sum::<u64>());
}
