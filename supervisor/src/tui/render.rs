//! Drawing one frame of the UI from the model: header, charts, values, loop figures, events.

use ratatui::layout::{Constraint, Direction, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Block, Borders, Chart, Dataset, GraphType, Paragraph, Wrap};
use ratatui::Frame;
use shm_schema::{ControlLaw, MachineState};

use super::{App, Point, WINDOW_S};
use crate::status::LatencyFigures;

/// Picks one displayed value out of a chart point.
type PointValue = Box<dyn Fn(&Point) -> f64>;
/// One line of a chart: label, colour, value.
type ChartLine = (&'static str, Color, PointValue);

impl App {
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
                    format!("{} {}", self.waiting.0, self.axis),
                    Style::default()
                        .fg(Color::Yellow)
                        .add_modifier(Modifier::BOLD),
                )),
                Line::from(self.waiting.1),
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
                self.waiting.2,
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

#[cfg(test)]
mod tests {
    use super::*;
    use ratatui::backend::TestBackend;
    use ratatui::Terminal;

    use shm_schema::{EventRecord, StateSample};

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
}
