//! The iceoryx2 service names, in one place.
//!
//! Every service name is `<prefix>/<service>`. The prefix defaults to `dmpwalk`; tests give each
//! run its own prefix so that concurrent or consecutive runs never see each other's samples.

/// Default service-name prefix.
pub const DEFAULT_PREFIX: &str = "dmpwalk";

/// Sensor samples, sim host (or robot) → controller (publish-subscribe).
pub const SENSOR: &str = "sensor";
/// Joint commands, controller → sim host (or robot) (publish-subscribe).
pub const COMMAND: &str = "command";
/// Operator gait requests → controller (request-response).
pub const GAIT: &str = "gait";
/// Controller status → operator tools (publish-subscribe with history 1).
pub const STATUS: &str = "status";

/// The longest prefix accepted (iceoryx2 service names are bounded).
pub const MAX_PREFIX_LEN: usize = 64;

/// Why a prefix was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PrefixError {
    /// The prefix is empty.
    Empty,
    /// The prefix is longer than [`MAX_PREFIX_LEN`].
    TooLong(usize),
    /// The prefix holds a character other than ASCII letters, digits, `-`, `_` and `.`.
    BadCharacter(char),
}

impl core::fmt::Display for PrefixError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            PrefixError::Empty => write!(f, "the service prefix is empty"),
            PrefixError::TooLong(n) => write!(
                f,
                "the service prefix is {n} characters long (at most {MAX_PREFIX_LEN})"
            ),
            PrefixError::BadCharacter(c) => write!(
                f,
                "the service prefix holds {c:?} (allowed: ASCII letters, digits, '-', '_', '.')"
            ),
        }
    }
}

impl std::error::Error for PrefixError {}

/// The full service names for one prefix.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceNames {
    prefix: String,
}

impl ServiceNames {
    /// Names under `prefix`, which must be 1–64 characters of `[A-Za-z0-9._-]`.
    pub fn new(prefix: &str) -> Result<Self, PrefixError> {
        if prefix.is_empty() {
            return Err(PrefixError::Empty);
        }
        if prefix.len() > MAX_PREFIX_LEN {
            return Err(PrefixError::TooLong(prefix.len()));
        }
        if let Some(c) = prefix
            .chars()
            .find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.')))
        {
            return Err(PrefixError::BadCharacter(c));
        }
        Ok(Self {
            prefix: prefix.to_string(),
        })
    }

    /// The prefix.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    fn join(&self, service: &str) -> String {
        format!("{}/{}", self.prefix, service)
    }

    /// Sensor samples.
    pub fn sensor(&self) -> String {
        self.join(SENSOR)
    }

    /// Joint commands.
    pub fn command(&self) -> String {
        self.join(COMMAND)
    }

    /// Operator gait requests.
    pub fn gait(&self) -> String {
        self.join(GAIT)
    }

    /// Controller status.
    pub fn status(&self) -> String {
        self.join(STATUS)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefixes_are_checked() {
        assert_eq!(ServiceNames::new(""), Err(PrefixError::Empty));
        assert_eq!(
            ServiceNames::new("a/b"),
            Err(PrefixError::BadCharacter('/'))
        );
        assert!(matches!(
            ServiceNames::new(&"x".repeat(65)),
            Err(PrefixError::TooLong(65))
        ));
        let n = ServiceNames::new("test-42.a_b").unwrap();
        assert_eq!(n.command(), "test-42.a_b/command");
        assert_eq!(n.gait(), "test-42.a_b/gait");
    }
}
