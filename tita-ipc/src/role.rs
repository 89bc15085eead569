//! The roles a process takes in its domain.

/// What a process is in its domain. A domain holds at most one live process of each role, so
/// two runs in one domain never corrupt each other: the second is refused at once.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The planner service.
    Planner,
    /// The robot side: the simulator or the bridge to the real robot.
    Robot,
    /// The launcher of a run (`tita run`).
    Launcher,
}

impl Role {
    /// The iceoryx2 node name of the role (what iceoryx2's tools show).
    pub const fn node_name(self) -> &'static str {
        match self {
            Self::Planner => "planner",
            Self::Robot => "robot-side",
            Self::Launcher => "launcher",
        }
    }
}

impl core::fmt::Display for Role {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.node_name())
    }
}
