//! Valve command profiles for open-loop runs: `u(t)` from a one-line spec.
//!
//! | spec | meaning |
//! |---|---|
//! | `const:U` | `u = U` |
//! | `step:U@T` | `u = 0` before `T` seconds, `U` from `T` on |
//! | `sine:A,F` | `u = A sin(2 pi F t)`, F in Hz |
//! | `file:PATH` | CSV rows `t,u` (s, normalized), linear interpolation; held constant before the first and after the last row; blank lines, `#` comments and one header line are skipped |
//!
//! Commands are normalized valve openings, so every `u` (and `A`) must lie in [-1, 1].

use std::path::Path;

/// A spec that could not be parsed, or a profile file that is malformed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("command spec '{spec}': {reason}")]
pub struct CommandSpecError {
    /// The spec as given.
    pub spec: String,
    /// What is wrong (names the part of the spec or the file line).
    pub reason: String,
}

/// A valve command as a function of time.
#[derive(Debug, Clone, PartialEq)]
pub enum CommandProfile {
    /// `u = value`.
    Constant {
        /// Command, in [-1, 1].
        value: f64,
    },
    /// `u = 0` before `at_s`, `value` from `at_s` on.
    Step {
        /// Command after the step, in [-1, 1].
        value: f64,
        /// Time of the step, s.
        at_s: f64,
    },
    /// `u = amplitude sin(2 pi frequency_hz t)`.
    Sine {
        /// Amplitude, in [0, 1].
        amplitude: f64,
        /// Frequency, Hz.
        frequency_hz: f64,
    },
    /// Linear interpolation of `(t, u)` points, strictly increasing in t.
    Table {
        /// Sample times, s (strictly increasing, at least one).
        times_s: Vec<f64>,
        /// Commands at those times, in [-1, 1].
        values: Vec<f64>,
    },
}

fn parse_number(text: &str, what: &str) -> Result<f64, String> {
    let t = text.trim();
    match t.parse::<f64>() {
        Ok(x) if x.is_finite() => Ok(x),
        _ => Err(format!("{what} '{t}' is not a finite number")),
    }
}

fn check_command(value: f64, what: &str) -> Result<f64, String> {
    if (-1.0..=1.0).contains(&value) {
        Ok(value)
    } else {
        Err(format!("{what} {value} is outside [-1, 1]"))
    }
}

impl CommandProfile {
    /// Parses a spec (see the module docs). `file:` specs read the file now.
    pub fn parse(spec: &str) -> Result<Self, CommandSpecError> {
        Self::parse_inner(spec).map_err(|reason| CommandSpecError {
            spec: spec.to_string(),
            reason,
        })
    }

    fn parse_inner(spec: &str) -> Result<Self, String> {
        let (kind, args) = spec
            .split_once(':')
            .ok_or("expected KIND:ARGS with KIND one of const, step, sine, file")?;
        match kind.trim() {
            "const" => Ok(Self::Constant {
                value: check_command(parse_number(args, "U")?, "U")?,
            }),
            "step" => {
                let (value, at) = args.split_once('@').ok_or("expected step:U@T")?;
                let value = check_command(parse_number(value, "U")?, "U")?;
                let at_s = parse_number(at, "T")?;
                if at_s < 0.0 {
                    return Err(format!("T {at_s} must be >= 0"));
                }
                Ok(Self::Step { value, at_s })
            }
            "sine" => {
                let (amplitude, frequency) = args
                    .split_once(',')
                    .ok_or("expected sine:AMPLITUDE,FREQ_HZ")?;
                let amplitude = parse_number(amplitude, "AMPLITUDE")?;
                if !(0.0..=1.0).contains(&amplitude) {
                    return Err(format!("AMPLITUDE {amplitude} is outside [0, 1]"));
                }
                let frequency_hz = parse_number(frequency, "FREQ_HZ")?;
                if frequency_hz <= 0.0 {
                    return Err(format!("FREQ_HZ {frequency_hz} must be > 0"));
                }
                Ok(Self::Sine {
                    amplitude,
                    frequency_hz,
                })
            }
            "file" => {
                let path = args.trim();
                if path.is_empty() {
                    return Err("expected file:PATH".into());
                }
                let text = std::fs::read_to_string(Path::new(path))
                    .map_err(|e| format!("cannot read '{path}': {e}"))?;
                Self::from_csv_text(&text).map_err(|e| format!("{path}: {e}"))
            }
            other => Err(format!(
                "unknown kind '{other}' (expected const, step, sine or file)"
            )),
        }
    }

    /// A table profile from CSV text with rows `t,u` (see the module docs).
    pub fn from_csv_text(text: &str) -> Result<Self, String> {
        let mut times_s = Vec::new();
        let mut values = Vec::new();
        let mut header_allowed = true;
        for (index, raw) in text.lines().enumerate() {
            let line_no = index + 1;
            let line = raw.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let mut fields = line.split(',').map(str::trim);
            let (Some(t), Some(u), None) = (fields.next(), fields.next(), fields.next()) else {
                return Err(format!("line {line_no}: expected two columns t,u"));
            };
            let parsed = (t.parse::<f64>(), u.parse::<f64>());
            let (Ok(t), Ok(u)) = parsed else {
                if header_allowed {
                    header_allowed = false;
                    continue;
                }
                return Err(format!("line {line_no}: '{line}' is not two numbers"));
            };
            header_allowed = false;
            if !t.is_finite() || !u.is_finite() {
                return Err(format!("line {line_no}: values must be finite"));
            }
            check_command(u, "u").map_err(|e| format!("line {line_no}: {e}"))?;
            if let Some(&previous) = times_s.last() {
                if t <= previous {
                    return Err(format!(
                        "line {line_no}: t = {t} is not after the previous t = {previous}"
                    ));
                }
            }
            times_s.push(t);
            values.push(u);
        }
        if times_s.is_empty() {
            return Err("no data rows (expected lines t,u)".into());
        }
        Ok(Self::Table { times_s, values })
    }

    /// The command at time `t_s`, in [-1, 1]. Allocation-free.
    pub fn value_at(&self, t_s: f64) -> f64 {
        match self {
            Self::Constant { value } => *value,
            Self::Step { value, at_s } => {
                if t_s >= *at_s {
                    *value
                } else {
                    0.0
                }
            }
            Self::Sine {
                amplitude,
                frequency_hz,
            } => amplitude * (std::f64::consts::TAU * frequency_hz * t_s).sin(),
            Self::Table { times_s, values } => {
                // index of the first time > t_s
                let upper = times_s.partition_point(|&t| t <= t_s);
                if upper == 0 {
                    values[0]
                } else if upper == times_s.len() {
                    values[values.len() - 1]
                } else {
                    let (t0, t1) = (times_s[upper - 1], times_s[upper]);
                    let (u0, u1) = (values[upper - 1], values[upper]);
                    u0 + (u1 - u0) * (t_s - t0) / (t1 - t0)
                }
            }
        }
    }
}

/// The values of a profile at `t = k * step_s`, k = 0, 1, 2, ..., cheaper than calling
/// [`CommandProfile::value_at`] at every integrator step: the sine advances its phase by a
/// rotation (re-synchronized with `sin`/`cos` every [`SINE_RESYNC_STEPS`] steps, so the error
/// stays below 1e-13), the table keeps a cursor instead of searching. Allocation-free.
#[derive(Debug, Clone)]
pub struct CommandSampler<'a> {
    profile: &'a CommandProfile,
    step_s: f64,
    index: u64,
    /// Sine: `(sin, cos)` of the current phase, and of one step's phase increment.
    rotation: (f64, f64, f64, f64),
    /// Table: index of the first time > t.
    cursor: usize,
}

/// Steps between exact re-evaluations of the sine in [`CommandSampler`].
pub const SINE_RESYNC_STEPS: u64 = 1024;

impl CommandProfile {
    /// A sampler of this profile at `t = k * step_s` (`step_s` > 0).
    pub fn sampler(&self, step_s: f64) -> CommandSampler<'_> {
        let increment = match self {
            Self::Sine { frequency_hz, .. } => std::f64::consts::TAU * frequency_hz * step_s,
            _ => 0.0,
        };
        CommandSampler {
            profile: self,
            step_s,
            index: 0,
            rotation: (0.0, 1.0, increment.sin(), increment.cos()),
            cursor: 0,
        }
    }
}

impl CommandSampler<'_> {
    /// The command at `t = k * step_s` for the next k (starting at 0).
    #[inline]
    pub fn next_value(&mut self) -> f64 {
        let k = self.index;
        self.index += 1;
        let t_s = k as f64 * self.step_s;
        match self.profile {
            CommandProfile::Sine {
                amplitude,
                frequency_hz,
            } => {
                let (sin, cos, sin_step, cos_step) = self.rotation;
                let (sin, cos) = if k.is_multiple_of(SINE_RESYNC_STEPS) {
                    let phase = std::f64::consts::TAU * frequency_hz * t_s;
                    (phase.sin(), phase.cos())
                } else {
                    (sin, cos)
                };
                // rotate to the next step's phase
                self.rotation.0 = sin * cos_step + cos * sin_step;
                self.rotation.1 = cos * cos_step - sin * sin_step;
                amplitude * sin
            }
            CommandProfile::Table { times_s, values } => {
                while self.cursor < times_s.len() && times_s[self.cursor] <= t_s {
                    self.cursor += 1;
                }
                let upper = self.cursor;
                if upper == 0 {
                    values[0]
                } else if upper == times_s.len() {
                    values[values.len() - 1]
                } else {
                    let (t0, t1) = (times_s[upper - 1], times_s[upper]);
                    let (u0, u1) = (values[upper - 1], values[upper]);
                    u0 + (u1 - u0) * (t_s - t0) / (t1 - t0)
                }
            }
            other => other.value_at(t_s),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn const_step_sine_evaluate_as_specified() {
        let c = CommandProfile::parse("const:0.25").unwrap();
        assert_eq!(c.value_at(0.0), 0.25);
        assert_eq!(c.value_at(9.0), 0.25);
        let s = CommandProfile::parse("step:-0.5@0.2").unwrap();
        assert_eq!(s.value_at(0.1999), 0.0);
        assert_eq!(s.value_at(0.2), -0.5);
        let w = CommandProfile::parse("sine:0.3,1.0").unwrap();
        assert!((w.value_at(0.25) - 0.3).abs() < 1e-12);
        assert!((w.value_at(0.75) + 0.3).abs() < 1e-12);
        assert!(w.value_at(0.5).abs() < 1e-12);
    }

    #[test]
    fn file_profile_interpolates_linearly_and_holds_the_ends() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("u.csv");
        std::fs::write(
            &path,
            "t,u\n# ramp up then down\n0.0,0.0\n1.0,0.5\n\n3.0,-0.5\n",
        )
        .unwrap();
        let p = CommandProfile::parse(&format!("file:{}", path.display())).unwrap();
        assert_eq!(p.value_at(-1.0), 0.0);
        assert!((p.value_at(0.5) - 0.25).abs() < 1e-12);
        assert_eq!(p.value_at(1.0), 0.5);
        assert!((p.value_at(2.0) - 0.0).abs() < 1e-12);
        assert_eq!(p.value_at(10.0), -0.5);
    }

    #[test]
    fn sampler_matches_value_at_on_the_step_grid() {
        let table =
            CommandProfile::from_csv_text("0.001,0.1\n0.5,-0.7\n0.50001,0.9\n3,0.2\n").unwrap();
        for profile in [
            CommandProfile::parse("sine:0.3,1.0").unwrap(),
            CommandProfile::parse("sine:1,37.5").unwrap(),
            CommandProfile::parse("step:0.4@0.25").unwrap(),
            CommandProfile::parse("const:-0.2").unwrap(),
            table,
        ] {
            let step_s = 1e-5;
            let mut sampler = profile.sampler(step_s);
            let mut worst: f64 = 0.0;
            for k in 0..400_000u64 {
                let expected = profile.value_at(k as f64 * step_s);
                worst = worst.max((sampler.next_value() - expected).abs());
            }
            assert!(worst < 1e-12, "{profile:?}: differs by {worst}");
        }
    }

    #[test]
    fn bad_specs_name_the_problem() {
        for (spec, needle) in [
            ("const:2", "outside [-1, 1]"),
            ("const:x", "U 'x' is not a finite number"),
            ("step:0.5", "step:U@T"),
            ("step:0.5@-1", "must be >= 0"),
            ("sine:0.3", "sine:AMPLITUDE,FREQ_HZ"),
            ("sine:0.3,0", "FREQ_HZ 0 must be > 0"),
            ("sine:1.5,1", "AMPLITUDE 1.5"),
            ("ramp:1", "unknown kind 'ramp'"),
            ("0.5", "KIND:ARGS"),
            ("file:/nonexistent/u.csv", "cannot read"),
        ] {
            let err = CommandProfile::parse(spec).unwrap_err().to_string();
            assert!(err.contains(needle), "{spec}: {err}");
        }
        for (text, needle) in [
            ("0,0\n0,0.1\n", "line 2: t = 0 is not after"),
            ("0,0\n1,3\n", "line 2: u 3 is outside"),
            ("t,u\n", "no data rows"),
            ("0,0\nx,y\n", "line 2"),
            ("0,0,1\n", "two columns"),
        ] {
            let err = CommandProfile::from_csv_text(text).unwrap_err();
            assert!(err.contains(needle), "{text:?}: {err}");
        }
    }
}
