//! `pneuma-supervisor watch`: the operator's terminal UI.
//!
//! [`App`] is the pure model: it takes samples, diagnostics and events, keeps the last
//! [`WINDOW_S`] seconds at about 100 Hz for the charts, and draws a frame. [`run`] is the shell:
//! terminal setup, keys, attaching to (and detaching from) the daemon. The daemon never notices
//! the UI: subscriptions do not slow its publisher, and detaching only removes a subscriber.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use ratatui::layout::{Constraint, Direction, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Block, Borders, Chart, Dataset, GraphType, Paragraph, Wrap};
use ratatui::Frame;
use shm_schema::{
    AxisName, ClientNode, Command, CommandClient, ControlLaw, Diagnostics, DiagnosticsSubscriber,
    EventRecord, EventSubscriber, MachineState, ShmError, StateSample, StateSubscriber,
};

use crate::commands::describe_response;
use crate::status::{EventLine, LatencyFigures};

/// Time span of the charts [s].
pub const WINDOW_S: f64 = 10.0;
/// Spacing of the chart points [s] (100 Hz is plenty for a terminal).
const POINT_SPACING_S: f64 = 0.01;
/// Events listed.
const EVENT_LINES: usize = 8;

/// One chart point, in display units.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Point {
    t_s: f64,
    y_m: f64,
    y_d_m: f64,
    error_mm: f64,
    u: f64,
    p1_bar: f64,
    p2_bar: f64,
    q_hat_g_s: [f64; 4],
}

/// Picks one displayed value out of a chart point.
type PointValue = Box<dyn Fn(&Point) -> f64>;
/// One line of a chart: label, colour, value.
type ChartLine = (&'static str, Color, PointValue);

/// What a key does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum KeyAction {
    /// Leave the UI.
    Quit,
    /// Send this command.
    Send(Command),
    /// Nothing.
    Ignore,
}

/// The key bindings: a arm, d disarm, r reset, l switch law, q/Esc/Ctrl-C quit.
pub fn key_action(
    code: KeyCode,
    modifiers: KeyModifiers,
    current_law: Option<ControlLaw>,
) -> KeyAction {
    match code {
        KeyCode::Char('c') if modifiers.contains(KeyModifiers::CONTROL) => KeyAction::Quit,
        KeyCode::Char('q') | KeyCode::Esc => KeyAction::Quit,
        KeyCode::Char('a') => KeyAction::Send(Command::Arm),
        KeyCode::Char('d') => KeyAction::Send(Command::Disarm),
        KeyCode::Char('r') => KeyAction::Send(Command::Reset),
        KeyCode::Char('l') => KeyAction::Send(Command::SetLaw(match current_law {
            Some(ControlLaw::Proportional) => ControlLaw::VariableStructure,
            _ => ControlLaw::Proportional,
        })),
        _ => KeyAction::Ignore,
    }
}

/// The UI model.
#[derive(Debug, Clone)]
pub struct App {
    axis: String,
    history: VecDeque<Point>,
    latest: Option<StateSample>,
    diagnostics: Option<Diagnostics>,
    events: VecDeque<EventLine>,
    attached: bool,
    message: String,
    samples_seen: u64,
}

impl App {
    /// A model for `axis`, not attached yet.
    pub fn new(axis: &str) -> Self {
        Self {
            axis: axis.to_owned(),
            history: VecDeque::new(),
            latest: None,
            diagnostics: None,
            events: VecDeque::new(),
            attached: false,
            message: String::new(),
            samples_seen: 0,
        }
    }

    /// Takes one state sample.
    pub fn on_state(&mut self, sample: StateSample) {
        self.samples_seen += 1;
        if self
            .history
            .back()
            .is_some_and(|last| sample.t_s < last.t_s)
        {
            self.history.clear(); // the daemon restarted
        }
        let due = self
            .history
            .back()
            .is_none_or(|last| sample.t_s - last.t_s >= POINT_SPACING_S);
        if due {
            self.history.push_back(Point {
                t_s: sample.t_s,
                y_m: sample.y,
                y_d_m: sample.y_d,
                error_mm: sample.tracking_error * 1e3,
                u: sample.u,
                p1_bar: sample.p1 * 1e-5,
                p2_bar: sample.p2 * 1e-5,
                q_hat_g_s: sample.q_hat.map(|q| q * 1e3),
            });
            while self
                .history
                .front()
                .is_some_and(|first| sample.t_s - first.t_s > WINDOW_S)
            {
                self.history.pop_front();
            }
        }
        self.latest = Some(sample);
    }

    /// Takes a diagnostics record.
    pub fn on_diagnostics(&mut self, diagnostics: Diagnostics) {
        self.diagnostics = Some(diagnostics);
    }

    /// Takes an event.
    pub fn on_event(&mut self, event: &EventRecord) {
        self.events.push_back(EventLine::from(event));
        while self.events.len() > EVENT_LINES {
            self.events.pop_front();
        }
    }

    /// Marks the daemon as attached or gone.
    pub fn set_attached(&mut self, attached: bool) {
        self.attached = attached;
    }

    /// Whether the daemon is attached.
    pub fn is_attached(&self) -> bool {
        self.attached
    }

    /// Sets the status line (command answers, errors).
    pub fn set_message(&mut self, message: impl Into<String>) {
        self.message = message.into();
    }

    /// The control law of the latest sample.
    pub fn current_law(&self) -> Option<ControlLaw> {
        self.latest.and_then(|s| s.law())
    }

    /// Samples received so far.
    pub fn samples_seen(&self) -> u64 {
        self.samples_seen
    }

    /// Draws the whole screen.
    pub fn draw(&self, frame: &mut Frame) {
        let rows = Layout::default()
            .direction(Direction::Vertical)
            .constraints([
                Constraint::Length(3),
                Constraint::Min(10),
                Constraint::Length(3),
            ])
            .split(frame.area());
        frame.render_widget(self.header(), rows[0]);
        if self.attached && self.latest.is_some() {
            let columns = Layout::default()
                .direction(Direction::Horizontal)
                .constraints([Constraint::Percentage(68), Constraint::Percentage(32)])
                .split(rows[1]);
            self.draw_charts(frame, columns[0]);
            self.draw_side(frame, columns[1]);
        } else {
            let waiting = Paragraph::new(vec![
                Line::from(""),
                Line::from(Span::styled(
                    format!("daemon not running on axis {}", self.axis),
                    Style::default()
                        .fg(Color::Yellow)
                        .add_modifier(Modifier::BOLD),
                )),
                Line::from("waiting for it to start... (q quits)"),
            ])
            .block(Block::default().borders(Borders::ALL).title(" pneumad "));
            frame.render_widget(waiting, rows[1]);
        }
        let footer = Paragraph::new(vec![
            Line::from("keys: a arm  d disarm  r reset  l switch law  q quit"),
            Line::from(Span::styled(
                self.message.clone(),
                Style::default().fg(Color::Cyan),
            )),
        ])
        .block(Block::default().borders(Borders::TOP));
        frame.render_widget(footer, rows[2]);
    }

    fn header(&self) -> Paragraph<'static> {
        let mut spans = vec![Span::styled(
            format!(" pneuma supervisor  axis {} ", self.axis),
            Style::default().add_modifier(Modifier::BOLD),
        )];
        if let (true, Some(sample)) = (self.attached, self.latest) {
            let state = sample.machine_state();
            let color = match state {
                Some(MachineState::Running) => Color::Green,
                Some(MachineState::Fault) => Color::Red,
                Some(MachineState::Ready) => Color::Cyan,
                _ => Color::Yellow,
            };
            let faults = sample.faults().names();
            spans.push(Span::styled(
                format!(" state {} ", state.map_or("unknown", MachineState::name)),
                Style::default()
                    .fg(Color::Black)
                    .bg(color)
                    .add_modifier(Modifier::BOLD),
            ));
            spans.push(Span::raw(format!(
                "  law {}  faults {}  adaptation {}  cycle {}  t {:.2} s",
                sample.law().map_or("?", ControlLaw::short_name),
                if faults.is_empty() {
                    "none".to_owned()
                } else {
                    faults.join(",")
                },
                if sample.is_adaptation_on() {
                    "on"
                } else {
                    "off"
                },
                sample.cycle,
                sample.t_s,
            )));
        } else {
            spans.push(Span::styled(
                " daemon not running ",
                Style::default().fg(Color::Black).bg(Color::Yellow),
            ));
        }
        Paragraph::new(Line::from(spans)).block(Block::default().borders(Borders::BOTTOM))
    }

    fn draw_charts(&self, frame: &mut Frame, area: Rect) {
        let areas = Layout::default()
            .direction(Direction::Vertical)
            .constraints([Constraint::Ratio(1, 5); 5])
            .split(area);
        let t_end = self.history.back().map_or(0.0, |p| p.t_s);
        let t_start = (t_end - WINDOW_S).max(self.history.front().map_or(0.0, |p| p.t_s));
        let q_colors = [Color::Blue, Color::Yellow, Color::Green, Color::Red];
        let charts: [(&str, Vec<ChartLine>); 5] = [
            (
                "y, y_d [m]",
                vec![
                    ("y_d", Color::Gray, Box::new(|p: &Point| p.y_d_m)),
                    ("y", Color::Cyan, Box::new(|p: &Point| p.y_m)),
                ],
            ),
            (
                "error [mm]",
                vec![("e", Color::Red, Box::new(|p: &Point| p.error_mm))],
            ),
            (
                "u [-]",
                vec![("u", Color::Green, Box::new(|p: &Point| p.u))],
            ),
            (
                "p1, p2 [bar]",
                vec![
                    ("p1", Color::Blue, Box::new(|p: &Point| p.p1_bar)),
                    ("p2", Color::Magenta, Box::new(|p: &Point| p.p2_bar)),
                ],
            ),
            (
                "Q_hat [g/s]",
                (0..4)
                    .map(|index| {
                        let label = ["Q1f", "Q1e", "Q2f", "Q2e"][index];
                        (
                            label,
                            q_colors[index],
                            Box::new(move |p: &Point| p.q_hat_g_s[index]) as PointValue,
                        )
                    })
                    .collect(),
            ),
        ];
        for (area, (title, lines)) in areas.iter().zip(charts.iter()) {
            let data: Vec<Vec<(f64, f64)>> = lines
                .iter()
                .map(|(_, _, value)| self.history.iter().map(|p| (p.t_s, value(p))).collect())
                .collect();
            let (mut low, mut high) = data
                .iter()
                .flatten()
                .map(|(_, v)| *v)
                .filter(|v| v.is_finite())
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                    (lo.min(v), hi.max(v))
                });
            if !low.is_finite() {
                (low, high) = (-1.0, 1.0);
            }
            let pad = ((high - low) * 0.1)
                .max(high.abs().max(low.abs()) * 0.02)
                .max(1e-3);
            let datasets: Vec<Dataset> = lines
                .iter()
                .zip(&data)
                .map(|((label, color, _), points)| {
                    Dataset::default()
                        .name(*label)
                        .marker(Marker::Braille)
                        .graph_type(GraphType::Line)
                        .style(Style::default().fg(*color))
                        .data(points)
                })
                .collect();
            let chart = Chart::new(datasets)
                .block(
                    Block::default()
                        .borders(Borders::ALL)
                        .title(format!(" {title} ")),
                )
                .x_axis(
                    Axis::default()
                        .bounds([t_start, t_end.max(t_start + 1e-3)])
                        .labels([format!("{t_start:.1}"), format!("{t_end:.1} s")]),
                )
                .y_axis(
                    Axis::default()
                        .bounds([low - pad, high + pad])
                        .labels([format!("{:.3}", low - pad), format!("{:.3}", high + pad)]),
                );
            frame.render_widget(chart, *area);
        }
    }

    fn draw_side(&self, frame: &mut Frame, area: Rect) {
        let parts = Layout::default()
            .direction(Direction::Vertical)
            .constraints([
                Constraint::Length(12),
                Constraint::Length(8),
                Constraint::Min(4),
            ])
            .split(area);
        if let Some(s) = self.latest {
            let lines = vec![
                Line::from(format!("y       {:>9.4} m", s.y)),
                Line::from(format!("y_d     {:>9.4} m", s.y_d)),
                Line::from(format!("error   {:>9.2} mm", s.tracking_error * 1e3)),
                Line::from(format!("y_dot   {:>9.4} m/s", s.y_dot)),
                Line::from(format!(
                    "u       {:>+9.4}{}",
                    s.u,
                    if s.is_saturated() { " SAT" } else { "" }
                )),
                Line::from(format!("p1      {:>9.3} bar", s.p1 * 1e-5)),
                Line::from(format!("p2      {:>9.3} bar", s.p2 * 1e-5)),
                Line::from(format!("p_s     {:>9.3} bar", s.p_supply * 1e-5)),
                Line::from(format!(
                    "Q_hat   {:.2} {:.2} {:.2} {:.2} g/s",
                    s.q_hat[0] * 1e3,
                    s.q_hat[1] * 1e3,
                    s.q_hat[2] * 1e3,
                    s.q_hat[3] * 1e3
                )),
                Line::from(format!(
                    "overruns {}  missed {}",
                    s.overruns, s.missed_samples
                )),
            ];
            frame.render_widget(
                Paragraph::new(lines)
                    .block(Block::default().borders(Borders::ALL).title(" values ")),
                parts[0],
            );
        }
        let latency_lines = match &self.diagnostics {
            Some(d) => {
                let figures = LatencyFigures::from(d);
                vec![
                    Line::from(format!(
                        "wake min {:.1} avg {:.1} us",
                        figures.min_us, figures.avg_us
                    )),
                    Line::from(format!(
                        "wake max {:.1} p99 {} us",
                        figures.max_us,
                        figures.p99_us.map_or("-".to_owned(), |p| format!("{p:.0}"))
                    )),
                    Line::from(format!(
                        "exec max {:.1} us  RT {}",
                        figures.exec_max_us, figures.realtime
                    )),
                    Line::from(format!("CAN tx {} rx {}", d.can_tx_frames, d.can_rx_frames)),
                    Line::from(format!(
                        "E2E crc {} cnt {} tmo {}",
                        d.e2e_crc_errors, d.e2e_counter_errors, d.e2e_timeouts
                    )),
                    Line::from(format!("shm discarded {}", d.state_samples_discarded)),
                ]
            }
            None => vec![Line::from("no diagnostics yet")],
        };
        frame.render_widget(
            Paragraph::new(latency_lines)
                .block(Block::default().borders(Borders::ALL).title(" loop ")),
            parts[1],
        );
        let event_lines: Vec<Line> = self
            .events
            .iter()
            .rev()
            .map(|e| {
                Line::from(format!(
                    "#{} {:.2}s {} {}",
                    e.sequence, e.t_s, e.kind, e.text
                ))
            })
            .collect();
        frame.render_widget(
            Paragraph::new(event_lines).wrap(Wrap { trim: true }).block(
                Block::default()
                    .borders(Borders::ALL)
                    .title(" events (newest first) "),
            ),
            parts[2],
        );
    }
}

/// The live connection to a daemon.
struct Attachment {
    state: StateSubscriber,
    diagnostics: DiagnosticsSubscriber,
    events: EventSubscriber,
    commands: CommandClient,
    last_sample_at: Instant,
}

fn attach(client: &ClientNode) -> Result<Attachment, ShmError> {
    Ok(Attachment {
        state: client.open_state(512)?,
        diagnostics: client.open_diagnostics()?,
        events: client.open_events()?,
        commands: client.open_commands()?,
        last_sample_at: Instant::now(),
    })
}

/// Moves what arrived into the model; `false` when the daemon is gone.
fn drain(attachment: &mut Attachment, app: &mut App) -> Result<bool, ShmError> {
    let mut any = false;
    while let Some(sample) = attachment.state.receive()? {
        app.on_state(sample);
        any = true;
    }
    while let Some(diagnostics) = attachment.diagnostics.receive()? {
        app.on_diagnostics(diagnostics);
    }
    while let Some(event) = attachment.events.receive()? {
        app.on_event(&event);
    }
    if any {
        attachment.last_sample_at = Instant::now();
    }
    let silent = attachment.last_sample_at.elapsed() > Duration::from_secs(1);
    Ok(!silent || attachment.state.publisher_connected())
}

/// What the terminal has for us.
enum TerminalInput {
    /// Nothing within the timeout.
    Idle,
    /// Input to read.
    Ready,
    /// The terminal is gone (tmux session killed, ssh dropped): time to leave.
    HungUp,
}

/// Waits up to `timeout` for terminal input on stdin. crossterm's own `poll` spins forever on a
/// hung-up terminal, so the hang-up is detected here first with poll(2).
fn terminal_input(timeout: Duration) -> TerminalInput {
    // SAFETY: isatty on fd 0 only queries it.
    if unsafe { libc::isatty(0) } != 1 {
        // Not a tty on stdin (crossterm then reads /dev/tty): let crossterm wait.
        return match event::poll(timeout) {
            Ok(true) => TerminalInput::Ready,
            Ok(false) => TerminalInput::Idle,
            Err(_) => TerminalInput::HungUp,
        };
    }
    let mut descriptor = libc::pollfd {
        fd: 0,
        events: libc::POLLIN,
        revents: 0,
    };
    // SAFETY: one valid pollfd, its count, a bounded timeout.
    let result = unsafe { libc::poll(&mut descriptor, 1, timeout.as_millis() as libc::c_int) };
    if result < 0 {
        return TerminalInput::Idle; // EINTR (a signal): the caller re-checks its stop flag
    }
    if descriptor.revents & (libc::POLLHUP | libc::POLLERR | libc::POLLNVAL) != 0 {
        TerminalInput::HungUp
    } else if descriptor.revents & libc::POLLIN != 0 {
        TerminalInput::Ready
    } else {
        TerminalInput::Idle
    }
}

/// Runs the UI on `axis` until the operator quits or `stop` is set (SIGTERM).
pub fn run(
    axis: &AxisName,
    stop: Arc<AtomicBool>,
    command_timeout: Duration,
) -> anyhow::Result<()> {
    let client =
        ClientNode::new(axis, "supervisor").context("creating the supervisor's iceoryx2 node")?;
    let mut terminal =
        ratatui::try_init().context("setting up the terminal (watch needs a TTY)")?;
    let result = (|| -> anyhow::Result<()> {
        let mut app = App::new(axis.as_str());
        let mut attachment: Option<Attachment> = None;
        let mut next_attach_try = Instant::now();
        while !stop.load(Ordering::Relaxed) {
            if attachment.is_none() && Instant::now() >= next_attach_try {
                match attach(&client) {
                    Ok(new) => {
                        attachment = Some(new);
                        app.set_attached(true);
                        app.set_message("attached");
                    }
                    Err(ShmError::DaemonNotRunning { .. }) => {}
                    Err(error) => app.set_message(format!("cannot attach: {error}")),
                }
                next_attach_try = Instant::now() + Duration::from_millis(500);
            }
            if let Some(current) = attachment.as_mut() {
                let alive = drain(current, &mut app).unwrap_or_else(|error| {
                    app.set_message(format!("receive failed: {error}"));
                    false
                });
                if !alive {
                    attachment = None;
                    app.set_attached(false);
                    app.set_message("daemon gone");
                }
            }
            terminal.draw(|frame| app.draw(frame)).context("drawing")?;
            match terminal_input(Duration::from_millis(40)) {
                TerminalInput::HungUp => break,
                TerminalInput::Idle => continue,
                TerminalInput::Ready => {}
            }
            if event::poll(Duration::ZERO).context("reading keys")? {
                if let Event::Key(key) = event::read().context("reading keys")? {
                    if key.kind != KeyEventKind::Press {
                        continue;
                    }
                    match key_action(key.code, key.modifiers, app.current_law()) {
                        KeyAction::Quit => break,
                        KeyAction::Send(command) => match attachment.as_mut() {
                            Some(current) => {
                                match current.commands.send(&command, command_timeout) {
                                    Ok(response) => app.set_message(format!(
                                        "{}: {}",
                                        command.kind().name(),
                                        describe_response(&response)
                                    )),
                                    Err(error) => app
                                        .set_message(format!("{}: {error}", command.kind().name())),
                                }
                            }
                            None => app.set_message("daemon not running: command not sent"),
                        },
                        KeyAction::Ignore => {}
                    }
                }
            }
        }
        Ok(())
    })();
    ratatui::restore();
    result
}

#[cfg(test)]
mod tests {
    use super::*;
    use ratatui::backend::TestBackend;
    use ratatui::Terminal;

    fn screen_text(app: &App) -> String {
        let mut terminal = Terminal::new(TestBackend::new(140, 45)).unwrap();
        terminal.draw(|frame| app.draw(frame)).unwrap();
        let buffer = terminal.backend().buffer().clone();
        let mut text = String::new();
        for y in 0..buffer.area.height {
            for x in 0..buffer.area.width {
                text.push_str(buffer[(x, y)].symbol());
            }
            text.push('\n');
        }
        text
    }

    #[test]
    fn waiting_screen_says_the_daemon_is_not_running() {
        let app = App::new("axis7");
        let text = screen_text(&app);
        assert!(text.contains("daemon not running on axis axis7"), "{text}");
    }

    #[test]
    fn attached_screen_shows_state_values_and_events() {
        let mut app = App::new("axis7");
        app.set_attached(true);
        for cycle in 0..3000 {
            let t_s = cycle as f64 * 1e-3;
            app.on_state(StateSample {
                cycle,
                t_s,
                y: 0.5 + 0.1 * t_s.sin(),
                y_d: 0.5,
                machine_state: MachineState::Running as u32,
                ..StateSample::default()
            });
        }
        app.on_event(&EventRecord {
            text: shm_schema::FixedText::new("Ready -> Running"),
            ..EventRecord::default()
        });
        let text = screen_text(&app);
        assert!(text.contains("state Running"), "{text}");
        assert!(text.contains("axis axis7"), "{text}");
        assert!(text.contains("Ready -> Running"), "{text}");
        assert!(text.contains("cycle 2999"), "{text}");
        // 3 s at 1 kHz became about 300 chart points.
        assert!(
            (290..=310).contains(&app.history.len()),
            "{}",
            app.history.len()
        );
    }

    #[test]
    fn keys() {
        let none = KeyModifiers::NONE;
        assert_eq!(
            key_action(KeyCode::Char('a'), none, None),
            KeyAction::Send(Command::Arm)
        );
        assert_eq!(
            key_action(KeyCode::Char('l'), none, Some(ControlLaw::Proportional)),
            KeyAction::Send(Command::SetLaw(ControlLaw::VariableStructure))
        );
        assert_eq!(
            key_action(
                KeyCode::Char('l'),
                none,
                Some(ControlLaw::VariableStructure)
            ),
            KeyAction::Send(Command::SetLaw(ControlLaw::Proportional))
        );
        assert_eq!(
            key_action(KeyCode::Char('c'), KeyModifiers::CONTROL, None),
            KeyAction::Quit
        );
        assert_eq!(
            key_action(KeyCode::Char('x'), none, None),
            KeyAction::Ignore
        );
    }
}
