//! `pneuma-logger export FILE.mcap --csv OUT.csv`: the state channel as CSV, one row per cycle,
//! columns as `shm_schema::StateSample::CSV_COLUMNS`.

use std::io::Write;
use std::path::Path;

use anyhow::Context;
use shm_schema::StateSample;

use crate::mcap_sink::{map_file, read_topic, topics};

/// The state samples of the (single) axis recorded in `bytes`, and the axis's topic.
pub fn read_state_samples(bytes: &[u8]) -> anyhow::Result<(String, Vec<StateSample>)> {
    let topic = topics(bytes)?
        .into_iter()
        .find(|topic| topic.starts_with("/pneuma/") && topic.ends_with("/state"))
        .context("no /pneuma/<axis>/state channel in this file")?;
    let samples = read_topic(bytes, &topic)?;
    Ok((topic, samples))
}

/// Writes `samples` as CSV to `out`.
pub fn write_csv<W: Write>(samples: &[StateSample], mut out: W) -> std::io::Result<()> {
    writeln!(out, "{}", StateSample::CSV_COLUMNS.join(","))?;
    for sample in samples {
        writeln!(out, "{}", sample.csv_values().join(","))?;
    }
    out.flush()
}

/// Exports the state channel of `input` to the CSV file `output`; returns the row count.
pub fn export_csv(input: &Path, output: &Path) -> anyhow::Result<usize> {
    let bytes = map_file(input).with_context(|| format!("opening {}", input.display()))?;
    let (_topic, samples) =
        read_state_samples(&bytes).with_context(|| format!("reading {}", input.display()))?;
    let file =
        std::fs::File::create(output).with_context(|| format!("creating {}", output.display()))?;
    write_csv(&samples, std::io::BufWriter::new(file))
        .with_context(|| format!("writing {}", output.display()))?;
    Ok(samples.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_has_a_header_and_a_row_per_sample() {
        let samples: Vec<StateSample> = (0..3)
            .map(|cycle| StateSample {
                cycle,
                u: -0.25,
                ..StateSample::default()
            })
            .collect();
        let mut out = Vec::new();
        write_csv(&samples, &mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 4);
        assert!(lines[0].starts_with("cycle,monotonic_ns,t_s"));
        assert!(lines[3].starts_with("2,"));
        let u_column = StateSample::CSV_COLUMNS
            .iter()
            .position(|c| *c == "u")
            .unwrap();
        assert_eq!(lines[1].split(',').nth(u_column), Some("-0.25"));
    }
}
