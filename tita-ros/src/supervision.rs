//! What the bridge may send to the base, decided from the feedback's freshness, the robot's fsm
//! mode and the control loop's command: the start-up wait, the stale-feedback fault and the hold.
//!
//! Plain data in (instants are passed in, no clock is read), one decision out per command period.
//!
//! * **Waiting for the robot** (start-up, and after a reset): nothing but a hold is sent until
//!   every feedback stream (joint states, IMU, odometry) is fresh and the robot reported one of its
//!   ready fsm modes. Waiting longer than the start-up timeout is a fault naming what is missing.
//! * **Ready**: the control loop's command is sent while it is fresh; a command older than the
//!   command timeout is replaced by zero twist at the last commanded height.
//! * **Fault** (latched until reset): a feedback stream silent for longer than the stale limit,
//!   or an fsm mode report outside the ready modes while driving. Zero twist, height held.
//!
//! The fsm mode is exempt from staleness: a robot may publish it on change only.

use std::time::{Duration, Instant};

use crate::fsm_mode::{FsmMode, FsmModeSet};

/// A feedback stream of the base.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Stream {
    JointStates,
    Imu,
    Odometry,
    FsmMode,
}

impl Stream {
    pub const ALL: [Stream; 4] = [
        Stream::JointStates,
        Stream::Imu,
        Stream::Odometry,
        Stream::FsmMode,
    ];
    /// The streams that must keep arriving.
    pub const PERIODIC: [Stream; 3] = [Stream::JointStates, Stream::Imu, Stream::Odometry];

    pub fn index(self) -> usize {
        self as usize
    }

    pub fn name(self) -> &'static str {
        match self {
            Stream::JointStates => "joint states",
            Stream::Imu => "IMU",
            Stream::Odometry => "odometry",
            Stream::FsmMode => "fsm mode",
        }
    }
}

impl std::fmt::Display for Stream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What the control loop asks of the base.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaseCommand {
    /// Forward speed along the heading, m/s (`twist.linear.x`).
    pub forward_speed_mps: f64,
    /// Yaw rate, rad/s (`twist.angular.z`).
    pub yaw_rate_radps: f64,
    /// Body height, wheel axle to body centre, m (`pose.position.z`).
    pub body_height_m: f64,
}

/// The ranges the robot accepts (`[bridge.base]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaseLimits {
    pub max_forward_speed_mps: f64,
    pub max_yaw_rate_radps: f64,
    pub body_height_range_m: [f64; 2],
}

/// A command the robot would not accept.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum CommandError {
    #[error("{field} = {value} is not finite")]
    NonFinite { field: &'static str, value: f64 },
    #[error("{field} = {value} is outside [{min}, {max}]")]
    OutOfRange {
        field: &'static str,
        value: f64,
        min: f64,
        max: f64,
    },
}

impl BaseLimits {
    /// `Ok` if the robot accepts `cmd`, else the first offending field.
    pub fn check(&self, cmd: &BaseCommand) -> Result<(), CommandError> {
        let v = self.max_forward_speed_mps;
        let w = self.max_yaw_rate_radps;
        let [h0, h1] = self.body_height_range_m;
        for (field, value, min, max) in [
            ("forward_speed_mps", cmd.forward_speed_mps, -v, v),
            ("yaw_rate_radps", cmd.yaw_rate_radps, -w, w),
            ("body_height_m", cmd.body_height_m, h0, h1),
        ] {
            if !value.is_finite() {
                return Err(CommandError::NonFinite { field, value });
            }
            if !(min..=max).contains(&value) {
                return Err(CommandError::OutOfRange {
                    field,
                    value,
                    min,
                    max,
                });
            }
        }
        Ok(())
    }
}

/// Why the base is held.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BaseFault {
    /// This stream was silent for longer than the stale limit while driving.
    Stale(Stream),
    /// The robot reported this fsm mode, not one of the ready modes, while driving.
    NotReady(FsmMode),
    /// Start-up timed out; this stream was missing or stale (`FsmMode`: no ready mode seen).
    StartupTimeout(Stream),
}

impl std::fmt::Display for BaseFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BaseFault::Stale(s) => write!(f, "base feedback stale: no {s} within the limit"),
            BaseFault::NotReady(m) => write!(f, "base left its ready fsm modes: reports {m:?}"),
            BaseFault::StartupTimeout(Stream::FsmMode) => {
                f.write_str("base start-up timed out: no ready fsm mode reported")
            }
            BaseFault::StartupTimeout(s) => {
                write!(f, "base start-up timed out: no fresh {s}")
            }
        }
    }
}

/// Where the link to the base stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BasePhase {
    WaitingForRobot,
    Ready,
    Fault(BaseFault),
}

/// What to publish this period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setpoint {
    pub forward_speed_mps: f64,
    pub yaw_rate_radps: f64,
    pub body_height_m: f64,
    /// `true`: the control loop's command; `false`: a hold (zero twist at the held height).
    pub motion: bool,
}

/// Time limits and ready modes of the supervision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkLimits {
    pub feedback_stale: Duration,
    pub command_timeout: Duration,
    pub startup_timeout: Duration,
    pub ready_modes: FsmModeSet,
}

/// The newest receive instant of each stream and the newest fsm mode.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StreamTimes {
    pub received_at: [Option<Instant>; 4],
    pub fsm_mode: Option<FsmMode>,
}

impl StreamTimes {
    pub fn get(&self, s: Stream) -> Option<Instant> {
        self.received_at[s.index()]
    }

    /// How long ago `s` last arrived; `None` if never.
    pub fn age(&self, s: Stream, now: Instant) -> Option<Duration> {
        self.get(s).map(|t| now.saturating_duration_since(t))
    }
}

/// The supervision's state.
#[derive(Debug, Clone)]
pub struct LinkSupervisor {
    limits: LinkLimits,
    phase: BasePhase,
    waiting_since: Instant,
    held_height_m: Option<f64>,
    resets_seen: u32,
}

impl LinkSupervisor {
    pub fn new(limits: LinkLimits, now: Instant) -> Self {
        Self {
            limits,
            phase: BasePhase::WaitingForRobot,
            waiting_since: now,
            held_height_m: None,
            resets_seen: 0,
        }
    }

    pub fn phase(&self) -> BasePhase {
        self.phase
    }

    /// One decision: updates the phase from the feedback and returns what to publish (`None`:
    /// nothing, before any height is known). `command` is the loop's newest valid command with
    /// the instant it was given; `resets` counts the loop's reset requests (a change clears a
    /// fault and waits for the robot again).
    pub fn tick(
        &mut self,
        now: Instant,
        streams: &StreamTimes,
        command: Option<(Instant, BaseCommand)>,
        resets: u32,
    ) -> Option<Setpoint> {
        if resets != self.resets_seen {
            self.resets_seen = resets;
            if matches!(self.phase, BasePhase::Fault(_)) {
                self.phase = BasePhase::WaitingForRobot;
                self.waiting_since = now;
            }
        }
        let stale = Stream::PERIODIC.into_iter().find(|&s| {
            streams
                .age(s, now)
                .is_none_or(|age| age > self.limits.feedback_stale)
        });
        let mode_ready = streams
            .fsm_mode
            .filter(|m| self.limits.ready_modes.contains(m));
        self.phase = match self.phase {
            BasePhase::WaitingForRobot => match (stale, mode_ready) {
                (None, Some(_)) => BasePhase::Ready,
                (missing, _)
                    if now.saturating_duration_since(self.waiting_since)
                        > self.limits.startup_timeout =>
                {
                    BasePhase::Fault(BaseFault::StartupTimeout(
                        missing.unwrap_or(Stream::FsmMode),
                    ))
                }
                _ => BasePhase::WaitingForRobot,
            },
            BasePhase::Ready => match (stale, streams.fsm_mode) {
                (Some(s), _) => BasePhase::Fault(BaseFault::Stale(s)),
                (None, Some(m)) if mode_ready.is_none() => BasePhase::Fault(BaseFault::NotReady(m)),
                _ => BasePhase::Ready,
            },
            fault @ BasePhase::Fault(_) => fault,
        };
        let fresh_command = command
            .filter(|(at, _)| now.saturating_duration_since(*at) <= self.limits.command_timeout);
        match (self.phase, fresh_command) {
            (BasePhase::Ready, Some((_, c))) => {
                self.held_height_m = Some(c.body_height_m);
                Some(Setpoint {
                    forward_speed_mps: c.forward_speed_mps,
                    yaw_rate_radps: c.yaw_rate_radps,
                    body_height_m: c.body_height_m,
                    motion: true,
                })
            }
            _ => self.held_height_m.map(|h| Setpoint {
                forward_speed_mps: 0.0,
                yaw_rate_radps: 0.0,
                body_height_m: h,
                motion: false,
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    fn limits() -> LinkLimits {
        LinkLimits {
            feedback_stale: ms(100),
            command_timeout: ms(50),
            startup_timeout: ms(10_000),
            ready_modes: FsmModeSet::new(&["transform_up"]).expect("valid"),
        }
    }

    fn mode(name: &str) -> FsmMode {
        FsmMode::new(name).expect("valid")
    }

    fn all_fresh(at: Instant, m: &str) -> StreamTimes {
        StreamTimes {
            received_at: [Some(at); 4],
            fsm_mode: Some(mode(m)),
        }
    }

    const CMD: BaseCommand = BaseCommand {
        forward_speed_mps: 0.5,
        yaw_rate_radps: -0.2,
        body_height_m: 0.25,
    };

    #[test]
    fn no_motion_before_feedback_and_ready_mode() {
        let t0 = Instant::now();
        let mut s = LinkSupervisor::new(limits(), t0);
        // Nothing received: nothing published, even with a command.
        assert_eq!(
            s.tick(t0, &StreamTimes::default(), Some((t0, CMD)), 0),
            None
        );
        // Feedback fresh but the robot is not in a ready mode.
        let t1 = t0 + ms(10);
        assert_eq!(
            s.tick(t1, &all_fresh(t1, "passive"), Some((t1, CMD)), 0),
            None
        );
        assert_eq!(s.phase(), BasePhase::WaitingForRobot);
        // One stream missing.
        let mut st = all_fresh(t1, "transform_up");
        st.received_at[Stream::Odometry.index()] = None;
        assert_eq!(s.tick(t1, &st, Some((t1, CMD)), 0), None);
        // Everything there: the command goes out.
        let sp = s.tick(t1, &all_fresh(t1, "transform_up"), Some((t1, CMD)), 0);
        assert_eq!(s.phase(), BasePhase::Ready);
        assert_eq!(
            sp,
            Some(Setpoint {
                forward_speed_mps: 0.5,
                yaw_rate_radps: -0.2,
                body_height_m: 0.25,
                motion: true
            })
        );
    }

    #[test]
    fn stale_feedback_faults_and_holds_until_reset() {
        let t0 = Instant::now();
        let mut s = LinkSupervisor::new(limits(), t0);
        let st = all_fresh(t0, "transform_up");
        assert!(s
            .tick(t0, &st, Some((t0, CMD)), 0)
            .is_some_and(|p| p.motion));
        // IMU keeps coming, odometry stops: 101 ms later it is stale.
        let t1 = t0 + ms(101);
        let mut st1 = all_fresh(t1, "transform_up");
        st1.received_at[Stream::Odometry.index()] = Some(t0);
        let hold = s.tick(t1, &st1, Some((t1, CMD)), 0).expect("holds");
        assert_eq!(
            s.phase(),
            BasePhase::Fault(BaseFault::Stale(Stream::Odometry))
        );
        assert_eq!((hold.forward_speed_mps, hold.yaw_rate_radps), (0.0, 0.0));
        assert_eq!(hold.body_height_m, 0.25);
        assert!(!hold.motion);
        // Latched: fresh feedback alone does not resume.
        let t2 = t1 + ms(5);
        assert!(
            !s.tick(t2, &all_fresh(t2, "transform_up"), Some((t2, CMD)), 0)
                .expect("holds")
                .motion
        );
        // Reset: waits for the robot again, then resumes.
        let sp = s.tick(t2, &all_fresh(t2, "transform_up"), Some((t2, CMD)), 1);
        assert!(sp.is_some_and(|p| p.motion));
        assert_eq!(s.phase(), BasePhase::Ready);
    }

    #[test]
    fn leaving_the_ready_mode_is_a_fault() {
        let t0 = Instant::now();
        let mut s = LinkSupervisor::new(limits(), t0);
        s.tick(t0, &all_fresh(t0, "transform_up"), Some((t0, CMD)), 0);
        let sp = s.tick(t0, &all_fresh(t0, "passive"), Some((t0, CMD)), 0);
        assert_eq!(
            s.phase(),
            BasePhase::Fault(BaseFault::NotReady(mode("passive")))
        );
        assert!(!sp.expect("holds").motion);
    }

    #[test]
    fn an_old_command_becomes_a_hold_and_a_new_one_resumes() {
        let t0 = Instant::now();
        let mut s = LinkSupervisor::new(limits(), t0);
        s.tick(t0, &all_fresh(t0, "transform_up"), Some((t0, CMD)), 0);
        let t1 = t0 + ms(51);
        let hold = s
            .tick(t1, &all_fresh(t1, "transform_up"), Some((t0, CMD)), 0)
            .expect("holds");
        assert!(!hold.motion && hold.forward_speed_mps == 0.0 && hold.body_height_m == 0.25);
        assert_eq!(s.phase(), BasePhase::Ready);
        assert!(
            s.tick(t1, &all_fresh(t1, "transform_up"), Some((t1, CMD)), 0)
                .expect("moves")
                .motion
        );
    }

    #[test]
    fn start_up_timeout_names_what_is_missing() {
        let t0 = Instant::now();
        let mut s = LinkSupervisor::new(limits(), t0);
        let t1 = t0 + ms(10_001);
        let mut st = all_fresh(t1, "passive");
        st.received_at[Stream::Imu.index()] = None;
        s.tick(t1, &st, None, 0);
        assert_eq!(
            s.phase(),
            BasePhase::Fault(BaseFault::StartupTimeout(Stream::Imu))
        );
        let mut s = LinkSupervisor::new(limits(), t0);
        s.tick(t1, &all_fresh(t1, "passive"), None, 0);
        assert_eq!(
            s.phase(),
            BasePhase::Fault(BaseFault::StartupTimeout(Stream::FsmMode))
        );
        assert!(BaseFault::StartupTimeout(Stream::FsmMode)
            .to_string()
            .contains("fsm mode"));
    }

    #[test]
    fn limits_reject_bad_commands() {
        let l = BaseLimits {
            max_forward_speed_mps: 3.0,
            max_yaw_rate_radps: 6.0,
            body_height_range_m: [0.1, 0.3],
        };
        assert_eq!(l.check(&CMD), Ok(()));
        let bad = |f: fn(&mut BaseCommand)| {
            let mut c = CMD;
            f(&mut c);
            l.check(&c)
        };
        assert!(matches!(
            bad(|c| c.forward_speed_mps = f64::NAN),
            Err(CommandError::NonFinite {
                field: "forward_speed_mps",
                ..
            })
        ));
        assert!(matches!(
            bad(|c| c.yaw_rate_radps = -6.5),
            Err(CommandError::OutOfRange {
                field: "yaw_rate_radps",
                ..
            })
        ));
        assert!(matches!(
            bad(|c| c.body_height_m = 0.371),
            Err(CommandError::OutOfRange {
                field: "body_height_m",
                ..
            })
        ));
    }
}
