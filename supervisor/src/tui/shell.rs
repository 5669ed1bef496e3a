//! The shell around the model: terminal setup, the event loop, keys to commands, and the
//! [`Feed`] the model's data comes from: [`LocalFeed`] attaches to (and detaches from) the
//! daemon's shared memory.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use ratatui::crossterm::event::{self, Event, KeyEventKind};
use shm_schema::{
    AxisName, ClientNode, Command, CommandClient, DiagnosticsSubscriber, EventSubscriber, ShmError,
    StateSubscriber,
};

use super::{key_action, App, KeyAction};
use crate::commands::describe_response;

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

/// Where the UI's data comes from and where its keys' commands go.
pub trait Feed {
    /// Attaches if it is not (and may retry), then moves what arrived into the model
    /// (`App::set_attached`, `App::on_state`, ...).
    fn pump(&mut self, app: &mut App);
    /// Sends one command and returns the status line's text (the answer or why there is none).
    fn send(&mut self, command: &Command, timeout: Duration) -> String;
}

/// The daemon's shared memory on this machine.
pub struct LocalFeed {
    client: ClientNode,
    attachment: Option<Attachment>,
    next_attach_try: Instant,
}

impl LocalFeed {
    /// A feed of `axis` (its iceoryx2 node; attaching happens in [`Feed::pump`]).
    pub fn new(axis: &AxisName) -> anyhow::Result<Self> {
        Ok(Self {
            client: ClientNode::new(axis, "supervisor")
                .context("creating the supervisor's iceoryx2 node")?,
            attachment: None,
            next_attach_try: Instant::now(),
        })
    }
}

impl Feed for LocalFeed {
    fn pump(&mut self, app: &mut App) {
        if self.attachment.is_none() && Instant::now() >= self.next_attach_try {
            match attach(&self.client) {
                Ok(new) => {
                    self.attachment = Some(new);
                    app.set_attached(true);
                    app.set_message("attached");
                }
                Err(ShmError::DaemonNotRunning { .. }) => {}
                Err(error) => app.set_message(format!("cannot attach: {error}")),
            }
            self.next_attach_try = Instant::now() + Duration::from_millis(500);
        }
        if let Some(current) = self.attachment.as_mut() {
            let alive = drain(current, app).unwrap_or_else(|error| {
                app.set_message(format!("receive failed: {error}"));
                false
            });
            if !alive {
                self.attachment = None;
                app.set_attached(false);
                app.set_message("daemon gone");
            }
        }
    }

    fn send(&mut self, command: &Command, timeout: Duration) -> String {
        match self.attachment.as_mut() {
            Some(current) => match current.commands.send(command, timeout) {
                Ok(response) => format!(
                    "{}: {}",
                    command.kind().name(),
                    describe_response(&response)
                ),
                Err(error) => format!("{}: {error}", command.kind().name()),
            },
            None => "daemon not running: command not sent".to_owned(),
        }
    }
}

/// Runs the UI of `app` on `feed` until the operator quits or `stop` is set (SIGTERM).
pub fn run(
    mut app: App,
    feed: &mut dyn Feed,
    stop: Arc<AtomicBool>,
    command_timeout: Duration,
) -> anyhow::Result<()> {
    let mut terminal =
        ratatui::try_init().context("setting up the terminal (watch needs a TTY)")?;
    let result = (|| -> anyhow::Result<()> {
        while !stop.load(Ordering::Relaxed) {
            feed.pump(&mut app);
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
                        KeyAction::Send(command) => {
                            app.set_message(format!("{}: sent...", command.kind().name()));
                            terminal.draw(|frame| app.draw(frame)).context("drawing")?;
                            let answer = feed.send(&command, command_timeout);
                            app.set_message(answer);
                        }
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
