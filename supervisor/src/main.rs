//! pneuma-supervisor: operator TUI (`watch`, the default) and one-shot commands over shm, or
//! through a bridge's zenoh keys with `--remote`.
//! Exit codes: 0 accepted/ok, 1 rejected, 2 bad arguments, 3 no daemon or no answer.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

use clap::{Parser, Subcommand, ValueEnum};
use pneuma_supervisor::commands::{describe_response, parse_gain_assignment};
use pneuma_supervisor::remote::{self, RemoteError, RemoteTarget};
use pneuma_supervisor::status::StatusReport;
use pneuma_supervisor::{tui, EXIT_NO_DAEMON, EXIT_OK, EXIT_REJECTED, EXIT_USAGE};
use shm_schema::{AdaptationMode, AxisName, ClientNode, Command, ControlLaw, GainSet, ShmError};

#[derive(Debug, Parser)]
#[command(
    name = "pneuma-supervisor",
    version,
    about = "Operator UI and one-shot commands for pneumad over shared memory",
    after_help = "Exit codes: 0 accepted, 1 rejected by the daemon, 2 bad arguments, 3 no daemon or no answer.\n\
                  Access: run as the daemon's user (members of the `pneuma` group: sudo -u pneuma pneuma-supervisor ...)."
)]
struct Cli {
    /// Axis name (as in the daemon's config).
    #[arg(long, global = true, default_value = "axis0")]
    axis: AxisName,
    /// How long to wait for the daemon's answer [s].
    #[arg(long, global = true, default_value_t = 2.0, value_parser = positive_seconds)]
    timeout: f64,
    /// Talk to a remote axis through its bridge's zenoh keys instead of shared memory: the
    /// zenoh endpoint of the bridge (or of a router), e.g. tcp/192.0.2.10:7447 (docs/remote.md).
    /// Read-only unless the bridge's [zenoh.commands] allows this user the command.
    /// `watch`, `status` and the commands.
    #[arg(long, global = true, value_name = "ENDPOINT")]
    remote: Option<String>,
    /// The site of the remote axis's keys pneuma/<site>/<axis>/... (with --remote).
    #[arg(long, global = true, default_value = pneuma_logger::remote::wire::DEFAULT_SITE)]
    site: String,
    /// zenoh user to authenticate as (with --remote; needs --password-file).
    #[arg(long, global = true, requires = "password_file")]
    user: Option<String>,
    /// File whose first line is the password of --user.
    #[arg(long, global = true, requires = "user")]
    password_file: Option<PathBuf>,
    #[command(subcommand)]
    action: Option<Action>,
}

#[derive(Debug, Subcommand)]
enum Action {
    /// Live terminal UI (the default): state, faults, charts, latency; keys a/d/r/l/q.
    Watch,
    /// Print the axis's state, faults, signals and loop figures once.
    Status {
        /// As JSON.
        #[arg(long)]
        json: bool,
    },
    /// Start control (Ready -> Running).
    Arm,
    /// Stop control (valve to the safe command).
    Disarm,
    /// Clear latched faults (Fault -> Ready).
    Reset,
    /// Select the pneumatic control law.
    Law {
        /// prop = proportional (eq. 14), vsc = variable structure (eqs. 15-16).
        law: LawArg,
    },
    /// Set the reference trajectory.
    Trajectory {
        #[command(subcommand)]
        shape: TrajectoryArg,
    },
    /// Set controller gains: kp, kd, lambda, k, phi (e.g. `gains kp=120 lambda=30`).
    Gains {
        /// KEY=VALUE pairs.
        #[arg(required = true, value_parser = parse_gain_assignment)]
        assignments: Vec<(shm_schema::GainKey, f64)>,
    },
    /// Flow-rate adaptation (eqs. 18-20): on, off, or reset Q_hat and P.
    Adaptation {
        /// on | off | reset
        mode: AdaptationArg,
    },
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum LawArg {
    Prop,
    Vsc,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum AdaptationArg {
    On,
    Off,
    Reset,
}

#[derive(Debug, Subcommand)]
enum TrajectoryArg {
    /// y_d = offset + amplitude*sin(omega*t).
    Sine {
        /// Amplitude [m].
        #[arg(long, allow_negative_numbers = true)]
        amplitude: f64,
        /// Angular frequency [rad/s].
        #[arg(long, allow_negative_numbers = true)]
        omega: f64,
        /// Centre position [m].
        #[arg(long, default_value_t = 0.5, allow_negative_numbers = true)]
        offset: f64,
    },
    /// Smooth move to a position.
    Move {
        /// Target position [m].
        #[arg(long, allow_negative_numbers = true)]
        to: f64,
        /// Duration [s].
        #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
        time: f64,
    },
}

fn positive_seconds(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(value) if value.is_finite() && value > 0.0 => Ok(value),
        _ => Err(format!(
            "expected a positive number of seconds, got {text:?}"
        )),
    }
}

fn commands_of(action: &Action) -> Vec<Command> {
    match action {
        Action::Arm => vec![Command::Arm],
        Action::Disarm => vec![Command::Disarm],
        Action::Reset => vec![Command::Reset],
        Action::Law { law } => vec![Command::SetLaw(match law {
            LawArg::Prop => ControlLaw::Proportional,
            LawArg::Vsc => ControlLaw::VariableStructure,
        })],
        Action::Trajectory {
            shape:
                TrajectoryArg::Sine {
                    amplitude,
                    omega,
                    offset,
                },
        } => {
            vec![Command::TrajectorySine {
                amplitude_m: *amplitude,
                omega_rad_s: *omega,
                offset_m: *offset,
            }]
        }
        Action::Trajectory {
            shape: TrajectoryArg::Move { to, time },
        } => {
            vec![Command::TrajectoryMove {
                to_m: *to,
                time_s: *time,
            }]
        }
        // one atomic set: every key applied, or none
        Action::Gains { assignments } => vec![Command::SetGains(
            assignments
                .iter()
                .fold(GainSet::default(), |set, (key, value)| {
                    set.with(*key, *value)
                }),
        )],
        Action::Adaptation { mode } => vec![Command::Adaptation(match mode {
            AdaptationArg::On => AdaptationMode::On,
            AdaptationArg::Off => AdaptationMode::Off,
            AdaptationArg::Reset => AdaptationMode::Reset,
        })],
        Action::Watch | Action::Status { .. } => Vec::new(),
    }
}

fn fail(error: &ShmError) -> ExitCode {
    eprintln!("pneuma-supervisor: {error}");
    ExitCode::from(match error {
        ShmError::DaemonNotRunning { .. } | ShmError::Timeout { .. } => EXIT_NO_DAEMON,
        ShmError::SchemaMismatch { .. } | ShmError::PayloadVersion { .. } => EXIT_NO_DAEMON,
        _ => EXIT_NO_DAEMON,
    })
}

fn status(axis: &AxisName, timeout: Duration, json: bool) -> ExitCode {
    let client = match ClientNode::new(axis, "supervisor") {
        Ok(client) => client,
        Err(error) => return fail(&error),
    };
    let opened = client
        .open_state(4096) // deep enough that a descheduled status never makes the daemon discard
        .and_then(|state| Ok((state, client.open_diagnostics()?, client.open_events()?)));
    let (state, diagnostics, events) = match opened {
        Ok(opened) => opened,
        Err(error) => return fail(&error),
    };
    let sample = match state.receive_timeout(timeout, Duration::from_millis(1)) {
        Ok(Some(sample)) => sample,
        Ok(None) if !state.publisher_connected() => {
            return fail(&ShmError::DaemonNotRunning { axis: axis.clone() })
        }
        Ok(None) => {
            return fail(&ShmError::Timeout {
                timeout_ms: timeout.as_millis() as u64,
            })
        }
        Err(error) => return fail(&error),
    };
    // The latest diagnostics and the event history arrive once the daemon connects us; give it
    // a moment (its service thread does that every few milliseconds).
    let settle = Instant::now() + Duration::from_millis(150).min(timeout);
    let (mut last, mut latest_diagnostics, mut recent_events) = (sample, None, Vec::new());
    while Instant::now() < settle {
        // Keep draining the state too: an undrained buffer would make the daemon discard.
        while let Ok(Some(next)) = state.receive() {
            last = next;
        }
        while let Ok(Some(record)) = diagnostics.receive() {
            latest_diagnostics = Some(record);
        }
        while let Ok(Some(event)) = events.receive() {
            recent_events.push(event);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let keep_from = recent_events.len().saturating_sub(5);
    let report = StatusReport::new(
        axis.as_str(),
        &last,
        latest_diagnostics.as_ref(),
        &recent_events[keep_from..],
    );
    if json {
        match serde_json::to_string_pretty(&report) {
            Ok(text) => println!("{text}"),
            Err(error) => {
                eprintln!("pneuma-supervisor: cannot encode the status: {error}");
                return ExitCode::FAILURE;
            }
        }
    } else {
        print!("{}", report.to_text());
    }
    ExitCode::from(EXIT_OK)
}

fn send(axis: &AxisName, timeout: Duration, commands: &[Command]) -> ExitCode {
    let client = match ClientNode::new(axis, "supervisor") {
        Ok(client) => client,
        Err(error) => return fail(&error),
    };
    let mut command_client = match client.open_commands() {
        Ok(command_client) => command_client,
        Err(error) => return fail(&error),
    };
    let mut all_accepted = true;
    for command in commands {
        match command_client.send(command, timeout) {
            Ok(response) => {
                println!(
                    "{}: {}",
                    command.kind().name(),
                    describe_response(&response)
                );
                all_accepted &= response.is_accepted();
            }
            Err(error) => return fail(&error),
        }
    }
    ExitCode::from(if all_accepted { EXIT_OK } else { EXIT_REJECTED })
}

fn remote_fail(error: &RemoteError) -> ExitCode {
    eprintln!("pneuma-supervisor: {error}");
    ExitCode::from(match error {
        RemoteError::Refused(_) => EXIT_REJECTED,
        RemoteError::Password { .. } | RemoteError::BadConfig(_) => EXIT_USAGE,
        _ => EXIT_NO_DAEMON,
    })
}

/// `status` or the commands of `action` against the remote axis of `target`.
fn run_remote(target: &RemoteTarget, action: &Action, timeout: Duration) -> ExitCode {
    match action {
        Action::Watch => match remote::RemoteFeed::open(target) {
            Ok(mut feed) => {
                let label = format!("{} (remote, {})", target.keys.prefix(), target.endpoint);
                let app = tui::App::new(&label).with_waiting(tui::WAITING_REMOTE);
                watch(app, &mut feed, timeout)
            }
            Err(error) => remote_fail(&error),
        },
        Action::Status { json } => match remote::status(target, timeout) {
            Ok(status) if *json => match serde_json::to_string_pretty(&status) {
                Ok(text) => {
                    println!("{text}");
                    ExitCode::from(EXIT_OK)
                }
                Err(error) => {
                    eprintln!("pneuma-supervisor: cannot encode the status: {error}");
                    ExitCode::FAILURE
                }
            },
            Ok(status) => {
                println!(
                    "remote axis {}/{} (daemon {})",
                    status.site,
                    status.axis,
                    if status.daemon_connected {
                        "attached"
                    } else {
                        "not attached"
                    }
                );
                if let Some(state) = &status.state {
                    print!(
                        "{}",
                        StatusReport::new(&status.axis, state, None, &[]).to_text()
                    );
                }
                // as locally: no daemon is exit 3 (the bridge answers, the daemon is gone)
                ExitCode::from(if status.daemon_connected && status.state.is_some() {
                    EXIT_OK
                } else {
                    EXIT_NO_DAEMON
                })
            }
            Err(error) => remote_fail(&error),
        },
        action => match remote::send(target, &commands_of(action), timeout) {
            Ok(outcomes) => {
                let mut code = EXIT_OK;
                for (command, outcome) in outcomes {
                    println!("{}", remote::describe(&command, &outcome));
                    code = code.max(match outcome {
                        Ok(reply) if reply.accepted => EXIT_OK,
                        Ok(_) | Err(RemoteError::Refused(_)) => EXIT_REJECTED,
                        Err(_) => EXIT_NO_DAEMON,
                    });
                }
                ExitCode::from(code)
            }
            Err(error) => remote_fail(&error),
        },
    }
}

/// The UI of `app` on `feed` until the operator quits, SIGTERM or SIGHUP.
fn watch(app: tui::App, feed: &mut dyn tui::Feed, timeout: Duration) -> ExitCode {
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGHUP] {
        if let Err(error) = signal_hook::flag::register(signal, stop.clone()) {
            eprintln!("pneuma-supervisor: cannot install signal handler: {error}");
            return ExitCode::from(EXIT_USAGE);
        }
    }
    match tui::run(app, feed, stop, timeout) {
        Ok(()) => ExitCode::from(EXIT_OK),
        Err(error) => {
            eprintln!("pneuma-supervisor: {error:#}");
            ExitCode::FAILURE
        }
    }
}

fn main() -> ExitCode {
    pneuma_cli::init_logging("warn");
    let cli = Cli::parse();
    let timeout = Duration::from_secs_f64(cli.timeout);
    if let Some(endpoint) = cli.remote.clone() {
        let keys = match pneuma_logger::remote::wire::Keys::new(&cli.site, cli.axis.as_str()) {
            Ok(keys) => keys,
            Err(error) => {
                eprintln!("pneuma-supervisor: --site/--axis: {error}");
                return ExitCode::from(EXIT_USAGE);
            }
        };
        let target = RemoteTarget {
            endpoint,
            keys,
            user: cli.user.clone().zip(cli.password_file.clone()),
        };
        return run_remote(&target, &cli.action.unwrap_or(Action::Watch), timeout);
    }
    match cli.action.unwrap_or(Action::Watch) {
        Action::Watch => match tui::LocalFeed::new(&cli.axis) {
            Ok(mut feed) => watch(tui::App::new(cli.axis.as_str()), &mut feed, timeout),
            Err(error) => {
                eprintln!("pneuma-supervisor: {error:#}");
                ExitCode::FAILURE
            }
        },
        Action::Status { json } => status(&cli.axis, timeout, json),
        action => send(&cli.axis, timeout, &commands_of(&action)),
    }
}
