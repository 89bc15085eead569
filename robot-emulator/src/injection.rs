//! Faults the emulated robot injects on a schedule (`robot-emulator --inject KIND@SECONDS`), so
//! that a rehearsal exercises the bridge's fault handling through the robot's own interfaces.
//!
//! | kind | what the robot does from then on |
//! |---|---|
//! | `arm-over-limit[:J]` | the arm reports status 0x04 "target over limit" with joint J's angle-limit bit (J1 by default) and stops moving, as the firmware does for a target beyond its limits |
//! | `arm-feedback-silence` | the arm sends no more feedback frames |
//! | `joint-states-silence`, `imu-silence`, `odometry-silence` | the base stops publishing that stream |
//! | `can-garbage` | for a second the arm's link also carries junk datagrams at 5 kHz ([`crate::garbage`]) |
//!
//! Pure: parsing and the schedule on the robot's clock.

use std::fmt;
use std::str::FromStr;

use tita_ros::Stream;

/// One kind of injected fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultKind {
    /// Joint index 0..=5.
    ArmOverLimit {
        joint: usize,
    },
    ArmFeedbackSilence,
    BaseSilence(Stream),
    CanGarbage,
}

impl fmt::Display for FaultKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::ArmOverLimit { joint } => write!(f, "arm-over-limit:J{}", joint + 1),
            Self::ArmFeedbackSilence => f.write_str("arm-feedback-silence"),
            Self::BaseSilence(Stream::JointStates) => f.write_str("joint-states-silence"),
            Self::BaseSilence(Stream::Imu) => f.write_str("imu-silence"),
            Self::BaseSilence(Stream::Odometry) => f.write_str("odometry-silence"),
            Self::BaseSilence(Stream::FsmMode) => f.write_str("fsm-mode-silence"),
            Self::CanGarbage => f.write_str("can-garbage"),
        }
    }
}

/// A fault and when it starts, s on the robot's clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Injection {
    pub kind: FaultKind,
    pub at_s: f64,
}

/// Why an injection does not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum InjectionError {
    #[error("expected KIND@SECONDS (e.g. odometry-silence@3.5), got {0:?}")]
    Form(String),
    #[error(
        "unknown fault {0:?}: one of arm-over-limit[:J1..J6], arm-feedback-silence, \
         joint-states-silence, imu-silence, odometry-silence, can-garbage"
    )]
    Kind(String),
    #[error("start time {0:?} must be a finite number of seconds >= 0")]
    Time(String),
}

impl FromStr for Injection {
    type Err = InjectionError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (kind, at) = s
            .split_once('@')
            .ok_or_else(|| InjectionError::Form(s.to_owned()))?;
        let at_s = at
            .trim()
            .parse::<f64>()
            .ok()
            .filter(|t| t.is_finite() && *t >= 0.0)
            .ok_or_else(|| InjectionError::Time(at.to_owned()))?;
        let kind = match kind.trim() {
            "arm-over-limit" => FaultKind::ArmOverLimit { joint: 0 },
            "arm-feedback-silence" => FaultKind::ArmFeedbackSilence,
            "joint-states-silence" => FaultKind::BaseSilence(Stream::JointStates),
            "imu-silence" => FaultKind::BaseSilence(Stream::Imu),
            "odometry-silence" => FaultKind::BaseSilence(Stream::Odometry),
            "can-garbage" => FaultKind::CanGarbage,
            other => match other.strip_prefix("arm-over-limit:") {
                Some(j) => {
                    let n = j
                        .trim_start_matches(['J', 'j'])
                        .parse::<usize>()
                        .ok()
                        .filter(|n| (1..=6).contains(n))
                        .ok_or_else(|| InjectionError::Kind(other.to_owned()))?;
                    FaultKind::ArmOverLimit { joint: n - 1 }
                }
                None => return Err(InjectionError::Kind(other.to_owned())),
            },
        };
        Ok(Self { kind, at_s })
    }
}

/// The injections of a run, fired once each when the robot's clock reaches them.
#[derive(Debug, Clone, Default)]
pub struct Schedule {
    pending: Vec<Injection>,
    fired: usize,
}

impl Schedule {
    pub fn new(mut injections: Vec<Injection>) -> Self {
        injections.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
        Self {
            pending: injections,
            fired: 0,
        }
    }

    /// The next injection due at `t_s`, if any (call until `None`). No allocation.
    pub fn next_due(&mut self, t_s: f64) -> Option<Injection> {
        let next = *self.pending.get(self.fired)?;
        (next.at_s <= t_s).then(|| {
            self.fired += 1;
            next
        })
    }

    /// The injections fired so far.
    pub fn fired(&self) -> &[Injection] {
        &self.pending[..self.fired]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn injections_parse_and_fire_in_time_order() {
        let a: Injection = "odometry-silence@2.5".parse().expect("parses");
        assert_eq!(a.kind, FaultKind::BaseSilence(Stream::Odometry));
        let g: Injection = "can-garbage@0.5".parse().expect("parses");
        assert_eq!(
            (g.kind, g.kind.to_string()),
            (FaultKind::CanGarbage, "can-garbage".into())
        );
        let b: Injection = "arm-over-limit:J2@1".parse().expect("parses");
        assert_eq!(b.kind, FaultKind::ArmOverLimit { joint: 1 });
        assert_eq!(b.kind.to_string(), "arm-over-limit:J2");
        let mut s = Schedule::new(vec![a, b]);
        assert_eq!(s.next_due(0.9), None);
        assert_eq!(s.next_due(1.0), Some(b));
        assert_eq!(s.next_due(2.0), None);
        assert_eq!(s.next_due(3.0), Some(a));
        assert_eq!(s.next_due(9.0), None);
        assert_eq!(s.fired().len(), 2);
    }

    #[test]
    fn malformed_injections_name_the_problem() {
        for (text, want) in [
            ("odometry-silence", "KIND@SECONDS"),
            ("wheel-off@1", "unknown fault"),
            ("arm-over-limit:J7@1", "unknown fault"),
            ("imu-silence@-1", "start time"),
            ("imu-silence@nan", "start time"),
        ] {
            let e = text.parse::<Injection>().expect_err(text).to_string();
            assert!(e.contains(want), "{text}: {e}");
        }
    }
}
