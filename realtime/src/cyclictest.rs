//! Reading cyclictest's histogram output (`cyclictest -q -h MAX`, package rt-tests) back into a
//! [`LatencyHistogram`], so that pneuma's figures and cyclictest's are computed by the same code
//! (same percentile rule, same bound). Only the first thread's column is read.

use crate::histogram::LatencyHistogram;

/// Nanoseconds per microsecond.
const NS_PER_US: u64 = 1000;

/// What is wrong with a cyclictest output.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CyclictestParseError {
    /// No `# Histogram` line: cyclictest ran without `-h`, or failed before printing.
    #[error("no '# Histogram' line in the cyclictest output (was -h given?)")]
    NoHistogram,
    /// A footer line is missing.
    #[error("no '{0}' line in the cyclictest output")]
    MissingLine(&'static str),
    /// A line could not be read.
    #[error("line {line_number} of the cyclictest output is malformed: {line:?}")]
    Malformed {
        /// 1-based line number.
        line_number: usize,
        /// The line.
        line: String,
    },
}

/// Parses the histogram of `cyclictest -q -h MAX` (first thread) into a histogram whose
/// buckets, overflow count and overflow cycle numbers are cyclictest's, and whose min/max/avg
/// are the whole microseconds of its `# Min/Max/Avg Latencies:` lines.
pub fn parse_cyclictest_histogram(text: &str) -> Result<LatencyHistogram, CyclictestParseError> {
    let mut in_histogram = false;
    let mut bucket_counts: Vec<u64> = Vec::new();
    let mut min_us = None;
    let mut avg_us = None;
    let mut max_us = None;
    let mut overflows = None;
    let mut overflow_cycles = Vec::new();
    let mut in_thread_lines = false;

    for (index, raw_line) in text.lines().enumerate() {
        let line = raw_line.trim();
        let malformed = || CyclictestParseError::Malformed {
            line_number: index + 1,
            line: raw_line.to_string(),
        };
        if line == "# Histogram" {
            in_histogram = true;
            continue;
        }
        if !in_histogram {
            continue;
        }
        if in_thread_lines && !line.starts_with("# Thread") {
            break; // the histogram ends after the per-thread overflow lines
        }
        if line.is_empty() {
            continue;
        }
        if let Some(rest) = line.strip_prefix('#') {
            let rest = rest.trim();
            let first_number = |value: &str| -> Result<u64, CyclictestParseError> {
                value
                    .split_whitespace()
                    .next()
                    .and_then(|number| number.parse().ok())
                    .ok_or_else(malformed)
            };
            if let Some(value) = rest.strip_prefix("Min Latencies:") {
                min_us = Some(first_number(value)?);
            } else if let Some(value) = rest.strip_prefix("Avg Latencies:") {
                avg_us = Some(first_number(value)?);
            } else if let Some(value) = rest.strip_prefix("Max Latencies:") {
                max_us = Some(first_number(value)?);
            } else if let Some(value) = rest.strip_prefix("Histogram Overflows:") {
                overflows = Some(first_number(value)?);
            } else if rest.starts_with("Thread ") {
                in_thread_lines = true;
            }
            if let Some(value) = rest.strip_prefix("Thread 0:") {
                // "00001 00003 # 00001 others": the numbers before a '#' are cycle numbers.
                let listed = value.split('#').next().unwrap_or("");
                for number in listed.split_whitespace() {
                    overflow_cycles.push(number.parse().map_err(|_| malformed())?);
                }
            }
            continue;
        }
        // A bucket line: "%06d %06lu[\t%06lu...]".
        let mut fields = line.split_whitespace();
        let bucket: usize = fields
            .next()
            .and_then(|field| field.parse().ok())
            .ok_or_else(malformed)?;
        let count: u64 = fields
            .next()
            .and_then(|field| field.parse().ok())
            .ok_or_else(malformed)?;
        if bucket >= crate::histogram::MAX_BUCKETS {
            return Err(malformed());
        }
        if bucket >= bucket_counts.len() {
            bucket_counts.resize(bucket + 1, 0);
        }
        bucket_counts[bucket] = count;
    }

    if !in_histogram {
        return Err(CyclictestParseError::NoHistogram);
    }
    let min_us = min_us.ok_or(CyclictestParseError::MissingLine("# Min Latencies:"))?;
    let avg_us = avg_us.ok_or(CyclictestParseError::MissingLine("# Avg Latencies:"))?;
    let max_us = max_us.ok_or(CyclictestParseError::MissingLine("# Max Latencies:"))?;
    let overflows = overflows.ok_or(CyclictestParseError::MissingLine("# Histogram Overflows:"))?;
    if bucket_counts.is_empty() {
        return Err(CyclictestParseError::MissingLine("000000 (bucket lines)"));
    }
    let samples = bucket_counts.iter().sum::<u64>() + overflows;
    Ok(LatencyHistogram::from_parts(
        bucket_counts,
        overflows,
        overflow_cycles,
        min_us * NS_PER_US,
        max_us * NS_PER_US,
        avg_us * NS_PER_US * samples,
    ))
}

/// The arguments of the reference run `cyclictest -m -p P -i I -l L -q -h H [-a CPU]`
/// (one thread, clock_nanosleep with absolute deadlines, cyclictest's defaults otherwise).
pub fn cyclictest_args(
    priority: u8,
    interval_us: u64,
    loops: u64,
    histogram_max_us: usize,
    cpu: Option<usize>,
) -> Vec<String> {
    let mut args = vec![
        "-m".to_string(),
        "-p".to_string(),
        priority.to_string(),
        "-i".to_string(),
        interval_us.to_string(),
        "-l".to_string(),
        loops.to_string(),
        "-q".to_string(),
        "-h".to_string(),
        histogram_max_us.to_string(),
    ];
    if let Some(cpu) = cpu {
        args.push("-a".to_string());
        args.push(cpu.to_string());
    }
    args
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Output of `cyclictest -m -p 80 -i 1000 -l 2000 -q -h 20` (rt-tests 2.40), shortened to
    /// the interesting lines: buckets 0..=15 are zero except 10, and one more overflow cycle.
    const CYCLICTEST_OUTPUT: &str = "\
# /dev/cpu_dma_latency set to 0us
# Histogram
000000 000000
000010 000001
000016 000003
000017 000023
000018 000081
000019 000161
# Total: 000000269
# Min Latencies: 00010
# Avg Latencies: 00027
# Max Latencies: 00361
# Histogram Overflows: 01731
# Histogram Overflow at cycle number:
# Thread 0: 00000 00002 00003 # 01728 others

";

    #[test]
    fn reads_buckets_overflows_and_footer() {
        let histogram = parse_cyclictest_histogram(CYCLICTEST_OUTPUT).unwrap();
        assert_eq!(histogram.max_us(), 20);
        assert_eq!(histogram.bucketed_count(), 269);
        assert_eq!(histogram.overflow_count(), 1731);
        assert_eq!(histogram.sample_count(), 2000);
        assert_eq!(histogram.overflow_cycles(), &[0, 2, 3]);
        assert_eq!(histogram.min_ns(), Some(10_000));
        assert_eq!(histogram.max_ns(), Some(361_000));
        assert_eq!(histogram.avg_ns(), Some(27_000.0));
        assert_eq!(histogram.bucket_counts()[17], 23);
        // 269 of 2000 in range: the median is an overflow, reported at the bound.
        assert_eq!(histogram.percentile_us(0.5), Some(20));
        assert_eq!(histogram.percentile_us(0.0001), Some(10));
    }

    #[test]
    fn stops_at_the_end_of_the_histogram() {
        let text = format!("{CYCLICTEST_OUTPUT}{{\n  \"json\": 1\n}}\n000001 000007\n");
        let histogram = parse_cyclictest_histogram(&text).unwrap();
        assert_eq!(histogram.sample_count(), 2000);
    }

    #[test]
    fn round_trips_pneuma_output() {
        let mut histogram = LatencyHistogram::new(50, 8).unwrap();
        for cycle in 0..1000u64 {
            histogram.record(cycle, (cycle % 60) * 1000 + 500);
        }
        let parsed = parse_cyclictest_histogram(&histogram.to_cyclictest_string()).unwrap();
        assert_eq!(parsed.bucket_counts(), histogram.bucket_counts());
        assert_eq!(parsed.overflow_count(), histogram.overflow_count());
        assert_eq!(parsed.overflow_cycles(), histogram.overflow_cycles());
        for fraction in [0.5, 0.9, 0.99, 0.999] {
            assert_eq!(
                parsed.percentile_us(fraction),
                histogram.percentile_us(fraction)
            );
        }
    }

    #[test]
    fn rejects_output_without_histogram_or_footer() {
        assert_eq!(
            parse_cyclictest_histogram("T: 0 ( 123) P:80 I:1000 C: 10 Min: 1 Act: 2 Avg: 2 Max: 5"),
            Err(CyclictestParseError::NoHistogram)
        );
        let truncated = CYCLICTEST_OUTPUT
            .lines()
            .take(6)
            .collect::<Vec<_>>()
            .join("\n");
        assert_eq!(
            parse_cyclictest_histogram(&truncated),
            Err(CyclictestParseError::MissingLine("# Min Latencies:"))
        );
        assert!(matches!(
            parse_cyclictest_histogram("# Histogram\n000001 abc\n"),
            Err(CyclictestParseError::Malformed { line_number: 2, .. })
        ));
    }

    #[test]
    fn reference_arguments_match_the_documented_command() {
        assert_eq!(
            cyclictest_args(80, 1000, 5000, 400, None).join(" "),
            "-m -p 80 -i 1000 -l 5000 -q -h 400"
        );
        assert_eq!(
            cyclictest_args(90, 500, 10, 100, Some(1)).join(" "),
            "-m -p 90 -i 500 -l 10 -q -h 100 -a 1"
        );
    }
}
