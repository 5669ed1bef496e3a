//! Axis names and the service names derived from them: `pneuma/<axis>/v<SCHEMA_VERSION>/<service>`.

use std::fmt;

/// Version of every payload layout in this crate. Bump it on any change of a payload's fields,
/// their order, meaning or units; old and new processes then no longer see each other's services.
/// Version 2: the command request carries the client's deadline and the atomic gain set.
pub const SCHEMA_VERSION: u32 = 2;

/// Longest accepted axis name, in bytes.
pub const AXIS_NAME_MAX_LEN: usize = 32;

/// A validated axis name: 1 to 32 characters of `[A-Za-z0-9_-]` (it becomes part of service and
/// file names).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct AxisName(String);

/// Why a string is not a valid [`AxisName`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AxisNameError {
    #[error("axis name is empty")]
    Empty,
    #[error("axis name is longer than {AXIS_NAME_MAX_LEN} bytes")]
    TooLong,
    #[error("axis name contains {0:?}; allowed are letters, digits, '_' and '-'")]
    InvalidCharacter(char),
}

impl AxisName {
    /// Validates `name`.
    pub fn new(name: &str) -> Result<Self, AxisNameError> {
        if name.is_empty() {
            return Err(AxisNameError::Empty);
        }
        if name.len() > AXIS_NAME_MAX_LEN {
            return Err(AxisNameError::TooLong);
        }
        if let Some(bad) = name
            .chars()
            .find(|c| !(c.is_ascii_alphanumeric() || *c == '_' || *c == '-'))
        {
            return Err(AxisNameError::InvalidCharacter(bad));
        }
        Ok(Self(name.to_owned()))
    }

    /// The name as a string slice.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl Default for AxisName {
    /// `axis0`, the daemon's default axis.
    fn default() -> Self {
        Self("axis0".to_owned())
    }
}

impl fmt::Display for AxisName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::str::FromStr for AxisName {
    type Err = AxisNameError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::new(s)
    }
}

/// The service names of one axis at one schema version.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceNames {
    /// `pneuma/<axis>/v<N>/state`
    pub state: String,
    /// `pneuma/<axis>/v<N>/diagnostics`
    pub diagnostics: String,
    /// `pneuma/<axis>/v<N>/events`
    pub events: String,
    /// `pneuma/<axis>/v<N>/command`
    pub command: String,
    /// `pneuma/<axis>/v<N>/inputs`
    pub inputs: String,
    /// `pneuma/<axis>/v<N>/keyframes`
    pub keyframes: String,
    /// `pneuma/<axis>/v<N>/state_ready` (event: new `state` samples are there)
    pub state_ready: String,
}

impl ServiceNames {
    /// Names of `axis` at this crate's [`SCHEMA_VERSION`].
    pub fn for_axis(axis: &AxisName) -> Self {
        Self::for_axis_version(axis, SCHEMA_VERSION)
    }

    /// Names of `axis` at an arbitrary schema `version` (for tests and version probing).
    pub fn for_axis_version(axis: &AxisName, version: u32) -> Self {
        let base = format!("{}v{version}/", axis_prefix(axis));
        Self {
            state: format!("{base}state"),
            diagnostics: format!("{base}diagnostics"),
            events: format!("{base}events"),
            command: format!("{base}command"),
            inputs: format!("{base}inputs"),
            keyframes: format!("{base}keyframes"),
            state_ready: format!("{base}state_ready"),
        }
    }
}

/// `pneuma/<axis>/`: the common prefix of every version's services of an axis.
pub fn axis_prefix(axis: &AxisName) -> String {
    format!("pneuma/{axis}/")
}

/// The schema version in a service name `pneuma/<axis>/v<N>/<service>`, if it has that form.
pub fn version_of_service_name(axis: &AxisName, service_name: &str) -> Option<u32> {
    let rest = service_name.strip_prefix(&axis_prefix(axis))?;
    let (version, _service) = rest.split_once('/')?;
    version.strip_prefix('v')?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_carry_axis_and_version() {
        let axis = AxisName::new("axis0").unwrap();
        let names = ServiceNames::for_axis(&axis);
        assert_eq!(names.state, format!("pneuma/axis0/v{SCHEMA_VERSION}/state"));
        assert_eq!(
            names.command,
            format!("pneuma/axis0/v{SCHEMA_VERSION}/command")
        );
        assert_eq!(
            version_of_service_name(&axis, &names.events),
            Some(SCHEMA_VERSION)
        );
        let v7 = ServiceNames::for_axis_version(&axis, 7);
        assert_eq!(version_of_service_name(&axis, &v7.diagnostics), Some(7));
        assert_eq!(
            version_of_service_name(&axis, "pneuma/other/v1/state"),
            None
        );
    }

    #[test]
    fn axis_names_are_validated() {
        assert!(AxisName::new("rig-2_b").is_ok());
        assert_eq!(AxisName::new(""), Err(AxisNameError::Empty));
        assert_eq!(
            AxisName::new("a/b"),
            Err(AxisNameError::InvalidCharacter('/'))
        );
        assert_eq!(AxisName::new(&"x".repeat(33)), Err(AxisNameError::TooLong));
    }
}
