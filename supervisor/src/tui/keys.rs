//! The key bindings of the UI: which key does what.

use ratatui::crossterm::event::{KeyCode, KeyModifiers};
use shm_schema::{Command, ControlLaw};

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

#[cfg(test)]
mod tests {
    use super::*;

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
