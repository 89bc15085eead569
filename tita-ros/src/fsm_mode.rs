//! The robot's fsm mode name as a fixed-size value, so that it travels through the lock-free
//! hand-offs (and a control loop) without allocating.

/// Longest fsm mode name the link carries, bytes.
pub const MAX_LEN: usize = 32;

/// An fsm mode name of at most [`MAX_LEN`] bytes of ASCII (`transform_up`, ...).
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct FsmMode {
    bytes: [u8; MAX_LEN],
    len: u8,
}

/// A name that does not fit an [`FsmMode`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("fsm mode {name:?} is not 1 to 32 ASCII characters")]
pub struct FsmModeError {
    pub name: String,
}

impl FsmMode {
    /// The name, if it is 1..=32 ASCII characters.
    pub fn new(name: &str) -> Result<Self, FsmModeError> {
        if name.is_empty() || name.len() > MAX_LEN || !name.is_ascii() {
            return Err(FsmModeError {
                name: name.to_owned(),
            });
        }
        let mut bytes = [0; MAX_LEN];
        bytes[..name.len()].copy_from_slice(name.as_bytes());
        Ok(Self {
            bytes,
            len: name.len() as u8,
        })
    }

    pub fn as_str(&self) -> &str {
        // Only ASCII is ever stored (checked in `new`).
        std::str::from_utf8(&self.bytes[..usize::from(self.len)]).unwrap_or("")
    }
}

impl std::fmt::Display for FsmMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::fmt::Debug for FsmMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "FsmMode({:?})", self.as_str())
    }
}

/// Up to 8 fsm modes (the robot's ready modes) as a fixed-size set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FsmModeSet {
    modes: [Option<FsmMode>; 8],
}

impl FsmModeSet {
    /// The set of `names`; errors on a name that is not a valid [`FsmMode`] or on more than 8.
    pub fn new<S: AsRef<str>>(names: &[S]) -> Result<Self, FsmModeError> {
        let mut modes = [None; 8];
        if names.len() > modes.len() {
            return Err(FsmModeError {
                name: format!("{} modes (at most 8)", names.len()),
            });
        }
        for (slot, name) in modes.iter_mut().zip(names) {
            *slot = Some(FsmMode::new(name.as_ref())?);
        }
        Ok(Self { modes })
    }

    pub fn contains(&self, mode: &FsmMode) -> bool {
        self.modes.iter().flatten().any(|m| m == mode)
    }

    /// The first mode of the set.
    pub fn first(&self) -> Option<FsmMode> {
        self.modes[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_bad_names_are_errors() {
        assert_eq!(
            FsmMode::new("transform_up").expect("fits").as_str(),
            "transform_up"
        );
        assert!(FsmMode::new("").is_err());
        assert!(FsmMode::new(&"x".repeat(33)).is_err());
        assert!(FsmMode::new("stehen_ü").is_err());
        let set = FsmModeSet::new(&["balance", "transform_up"]).expect("valid");
        assert!(set.contains(&FsmMode::new("transform_up").expect("fits")));
        assert!(!set.contains(&FsmMode::new("passive").expect("fits")));
        assert!(FsmModeSet::new(&["a"; 9]).is_err());
    }
}
