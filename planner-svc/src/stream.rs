//! Following a streamed target (a `Track` task): targets from a teleoperation device, a
//! perception node or a file arrive at their own rate (up to a few hundred Hz), jump, pause
//! and stop; the EE reference the QP tracks must stay continuous whatever they do.
//!
//! [`TargetTracker`] is that reference: a critically damped pull toward the newest target,
//! extrapolated with the stream's own velocity (estimated from its successive targets, fed
//! forward), the result bounded in speed, acceleration and jerk and integrated once per cycle.
//! A stream silent for longer than its timeout is held: the reference comes to rest by a
//! minimum-jerk stop from its motion (MoveIt Servo's behaviour for a silent command stream).
//! The stream's last target is approached by the same loops, the stream then at rest there.
//!
//! The stream's velocity is estimated over the intervals at which its targets were sent (the
//! sender's stamps), not over the cycles in which they arrived: on a loaded machine targets
//! arrive in bursts, and differences over arrival times would read a burst as a sprint.

use nalgebra::Vector3;

use crate::trajectory::{clip_norm, EeSample, MinimumJerk};

/// Limits of a streamed target's reference (`[task]` `stream_*`, `max_ee_jerk_mps3`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamLimits {
    /// Bandwidth of the pull toward the target, Hz.
    pub bandwidth_hz: f64,
    /// Largest speed of the reference, m/s.
    pub max_speed_mps: f64,
    /// Largest acceleration of the reference, m/s².
    pub max_accel_mps2: f64,
    /// Largest jerk of the reference, m/s³.
    pub max_jerk_mps3: f64,
    /// A stream without a new target this long is silent, s.
    pub timeout_s: f64,
}

/// Weight of a new second difference in the stream's acceleration estimate (a first-order
/// filter: second differences of a sampled stream are noisy).
const STREAM_ACCEL_FILTER: f64 = 0.5;

/// The stream's motion as its targets tell it: the newest target, the velocity and
/// acceleration estimated from successive targets, extrapolated between them.
#[derive(Debug, Clone, Copy, PartialEq)]
struct StreamMotion {
    target_m: Vector3<f64>,
    /// Robot time at which `target_m` was received, s.
    received_s: f64,
    /// The sender's time at which `target_m` was sent (any origin), s; `None` unknown.
    sent_s: Option<f64>,
    velocity_mps: Vector3<f64>,
    accel_mps2: Vector3<f64>,
    /// The last finite difference (the velocity half an interval before `received_s`) and
    /// the interval, `None` before the second target.
    last_difference: Option<(Vector3<f64>, f64)>,
}

impl StreamMotion {
    fn at_rest(target_m: Vector3<f64>, time_s: f64, sent_s: Option<f64>) -> Self {
        Self {
            target_m,
            received_s: time_s,
            sent_s,
            velocity_mps: Vector3::zeros(),
            accel_mps2: Vector3::zeros(),
            last_difference: None,
        }
    }

    /// The next target, sent at `sent_s` and received at robot time `time_s`. The interval
    /// from the previous target is the sender's when both carry a stamp, else the arrivals';
    /// a target without an interval (two in one cycle from a sender without stamps) moves the
    /// target and keeps the motion's estimate.
    fn update(
        &mut self,
        target_m: Vector3<f64>,
        time_s: f64,
        sent_s: Option<f64>,
        limits: &StreamLimits,
    ) {
        let dt = match (sent_s, self.sent_s) {
            (Some(now), Some(before)) => now - before,
            _ => time_s - self.received_s,
        };
        if dt <= 0.0 {
            self.target_m = target_m;
            self.received_s = time_s;
            self.sent_s = sent_s;
            return;
        }
        let difference = (target_m - self.target_m) / dt;
        if let Some((previous, previous_dt)) = self.last_difference {
            let raw = (difference - previous) / (0.5 * (dt + previous_dt));
            self.accel_mps2 = clip_norm(
                self.accel_mps2 + (raw - self.accel_mps2) * STREAM_ACCEL_FILTER,
                limits.max_accel_mps2,
            );
        }
        // The difference is the velocity half an interval ago.
        self.velocity_mps = clip_norm(
            difference + self.accel_mps2 * (0.5 * dt),
            limits.max_speed_mps,
        );
        self.last_difference = Some((difference, dt));
        self.target_m = target_m;
        self.received_s = time_s;
        self.sent_s = sent_s;
    }

    /// Position, velocity and acceleration extrapolated to `time_s`.
    fn at(&self, time_s: f64) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        let tau = time_s - self.received_s;
        (
            self.target_m + self.velocity_mps * tau + self.accel_mps2 * (0.5 * tau * tau),
            self.velocity_mps + self.accel_mps2 * tau,
            self.accel_mps2,
        )
    }
}

/// The EE reference of a streamed target, advanced once per cycle (see the module's text).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetTracker {
    reference: EeSample,
    /// Robot time of `reference`, s.
    time_s: f64,
    stream: StreamMotion,
    /// The stop of a silent stream and when it began, s (`None`: following).
    stop: Option<(MinimumJerk, f64)>,
    /// The stream has ended (its last target came): the reference comes to rest on it.
    ending: Ending,
    limits: StreamLimits,
}

/// Whether a stream has ended, and whether its reference has come to rest on the last target.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Ending {
    Following,
    Approaching,
    AtRest,
}

/// The reference of an ended stream is at rest on its last target once this close to it and
/// this slow (its trajectory has arrived; the loops go on closing the rest: a step onto the
/// target, however small, would be a jerk of its size over a period cubed).
const AT_REST_M: f64 = 1e-6;
const AT_REST_MPS: f64 = 1e-5;
const AT_REST_MPS2: f64 = 1e-4;

/// How often, and by how much, a stop is lengthened to bring its jerk within bounds.
const STOP_LENGTHENINGS: usize = 40;
const STOP_LENGTHENING: f64 = 1.2;

/// The minimum-jerk stop from `from` at rest: over at least the time a uniform deceleration
/// at `max_accel_mps2` takes, lengthened until its jerk is within `max_jerk_mps3`, ending where
/// that deceleration would (half the speed times the duration further on).
fn stop_from(from: &EeSample, max_accel_mps2: f64, max_jerk_mps3: f64) -> MinimumJerk {
    let speed = from.velocity_mps.norm();
    let plan = |d: f64| {
        let goal = from.position_m + from.velocity_mps * (0.5 * d);
        MinimumJerk::from_moving(from.position_m, from.velocity_mps, from.accel_mps2, goal, d)
    };
    let mut stop = plan((2.0 * speed / max_accel_mps2).max(0.05));
    for _ in 0..STOP_LENGTHENINGS {
        if stop.max_jerk_mps3() <= max_jerk_mps3 {
            break;
        }
        stop = plan(stop.duration_s() * STOP_LENGTHENING);
    }
    stop
}

impl TargetTracker {
    /// A reference starting at `from` (moving as it does) at robot time `time_s`, pulled
    /// toward `target_m`, received then and sent at the sender's `sent_s`.
    pub fn new(
        from: &EeSample,
        target_m: Vector3<f64>,
        time_s: f64,
        sent_s: Option<f64>,
        limits: StreamLimits,
    ) -> Self {
        Self {
            reference: EeSample {
                progress: 0.0,
                ..*from
            },
            time_s,
            stream: StreamMotion::at_rest(target_m, time_s, sent_s),
            stop: None,
            ending: Ending::Following,
            limits,
        }
    }

    /// The stream's next target, received at robot time `time_s` and sent at the sender's
    /// `sent_s`. After a silence the stream's motion is estimated afresh; after the last
    /// target the stream has ended and further targets are ignored.
    pub fn retarget(&mut self, target_m: Vector3<f64>, time_s: f64, sent_s: Option<f64>) {
        if self.ending != Ending::Following {
            return;
        }
        if self.stop.take().is_some() {
            self.stream = StreamMotion::at_rest(target_m, time_s, sent_s);
        } else {
            self.stream.update(target_m, time_s, sent_s, &self.limits);
        }
    }

    /// The stream's last target, received at robot time `time_s`: the stream is at rest there
    /// from now on and the reference comes to rest on it by the same loops that followed it,
    /// past it by no more than braking within the limits takes. (A minimum-jerk move from the
    /// reference's motion, lengthened until its jerk is within bounds, first carries on along
    /// that motion much farther.)
    pub fn finish(&mut self, target_m: Vector3<f64>, time_s: f64) {
        self.stop = None;
        self.stream = StreamMotion::at_rest(target_m, time_s, None);
        self.ending = Ending::Approaching;
    }

    /// The stream's last target has come.
    pub fn ended(&self) -> bool {
        self.ending != Ending::Following
    }

    /// The stream has ended and its reference is at rest on the last target.
    pub fn at_rest(&self) -> bool {
        self.ending == Ending::AtRest
    }

    /// Advances the reference to robot time `time_s` and returns it (`progress` 1 while the
    /// stream is silent and once an ended stream's reference is at rest, else 0).
    ///
    /// Three nested loops, each three times faster than the one around it (together a triple
    /// pole at the bandwidth) and each saturated: the position error asks for a velocity
    /// (within the speed limit), the velocity error for an acceleration (within its limit),
    /// the acceleration error for a jerk (within its limit), the stream's extrapolated
    /// velocity and acceleration fed forward. Saturated nested loops with separated time
    /// scales approach a far target at the limits without the overshoot a single saturated
    /// loop winds up into.
    pub fn advance(&mut self, time_s: f64) -> EeSample {
        let dt = time_s - self.time_s;
        if dt <= 0.0 {
            return self.reference;
        }
        let l = self.limits;
        if self.ending == Ending::Following
            && self.stop.is_none()
            && time_s - self.stream.received_s > l.timeout_s
        {
            let stop = stop_from(&self.reference, l.max_accel_mps2, l.max_jerk_mps3);
            self.stop = Some((stop, self.time_s));
        }
        if let Some((stop, since_s)) = &self.stop {
            self.reference = EeSample {
                progress: 1.0,
                ..stop.sample(time_s - since_s)
            };
            self.time_s = time_s;
            return self.reference;
        }
        let r = self.reference;
        let (target_m, target_mps, target_mps2) = self.stream.at(time_s);
        let w = std::f64::consts::TAU * l.bandwidth_hz;
        let (k_position, k_velocity, k_accel) = (w / 3.0, w, 3.0 * w);
        // Each outer loop acts on where its state is headed once the inner one brakes at its
        // limit (relative to the stream: v|v|/a, a|a|/2j): without it the slow approach of the
        // inner limit carries the state past the outer one (a speed above its limit, an
        // overshoot of the target).
        let slip_mps = r.velocity_mps - target_mps;
        let slip_mps2 = r.accel_mps2 - target_mps2;
        let headed_m = r.position_m + slip_mps * (slip_mps.norm() / l.max_accel_mps2);
        let headed_mps = r.velocity_mps + slip_mps2 * (slip_mps2.norm() / (2.0 * l.max_jerk_mps3));
        let velocity_wanted = clip_norm(
            target_mps + (target_m - headed_m) * k_position,
            l.max_speed_mps,
        );
        let accel_wanted = clip_norm(
            target_mps2 + (velocity_wanted - headed_mps) * k_velocity,
            l.max_accel_mps2,
        );
        let jerk = clip_norm((accel_wanted - r.accel_mps2) * k_accel, l.max_jerk_mps3);
        let accel = r.accel_mps2 + jerk * dt;
        let velocity = r.velocity_mps + (r.accel_mps2 + accel) * (0.5 * dt);
        let position = r.position_m + (r.velocity_mps + velocity) * (0.5 * dt);
        if self.ending == Ending::Approaching
            && (position - target_m).norm() <= AT_REST_M
            && velocity.norm() <= AT_REST_MPS
            && accel.norm() <= AT_REST_MPS2
        {
            self.ending = Ending::AtRest;
        }
        self.reference = EeSample {
            position_m: position,
            velocity_mps: velocity,
            accel_mps2: accel,
            progress: if self.ending == Ending::AtRest {
                1.0
            } else {
                0.0
            },
        };
        self.time_s = time_s;
        self.reference
    }

    /// The reference at its last advance.
    pub fn reference(&self) -> EeSample {
        self.reference
    }

    /// The stream is silent: the reference is held.
    pub fn silent(&self) -> bool {
        self.stop.is_some()
    }

    /// The newest target, m.
    pub fn target_m(&self) -> Vector3<f64> {
        self.stream.target_m
    }

    /// Where the reference is headed: the newest target, or where it rests when held, m.
    pub fn goal_m(&self) -> Vector3<f64> {
        match &self.stop {
            Some((stop, _)) => stop.goal_m(),
            None => self.stream.target_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIMITS: StreamLimits = StreamLimits {
        bandwidth_hz: 2.0,
        max_speed_mps: 0.5,
        max_accel_mps2: 2.0,
        max_jerk_mps3: 5.0,
        timeout_s: 0.1,
    };
    const DT: f64 = 0.001;

    fn at_rest(p: [f64; 3]) -> EeSample {
        EeSample {
            position_m: Vector3::from(p),
            velocity_mps: Vector3::zeros(),
            accel_mps2: Vector3::zeros(),
            progress: 0.0,
        }
    }

    /// Runs `cycles` cycles from `t0`, feeding `target(t)` every `every` cycles; returns the
    /// samples and the largest speed, acceleration and jerk seen.
    fn run(
        tracker: &mut TargetTracker,
        t0: f64,
        cycles: usize,
        every: usize,
        target: impl Fn(f64) -> Option<Vector3<f64>>,
    ) -> (Vec<(f64, EeSample)>, [f64; 3]) {
        let mut out = Vec::new();
        let mut peak = [0.0f64; 3];
        let mut prev_a = tracker.reference().accel_mps2;
        for i in 1..=cycles {
            let t = t0 + i as f64 * DT;
            if i % every == 0 {
                if let Some(p) = target(t) {
                    tracker.retarget(p, t, None);
                }
            }
            let s = tracker.advance(t);
            peak[0] = peak[0].max(s.velocity_mps.norm());
            peak[1] = peak[1].max(s.accel_mps2.norm());
            peak[2] = peak[2].max((s.accel_mps2 - prev_a).norm() / DT);
            prev_a = s.accel_mps2;
            out.push((t, s));
        }
        (out, peak)
    }

    #[test]
    fn a_jump_of_the_target_is_a_bounded_ramp_that_settles_without_overshoot() {
        let goal = Vector3::new(1.3, -0.2, 0.8);
        let mut tr = TargetTracker::new(&at_rest([1.0, 0.0, 0.8]), goal, 0.0, None, LIMITS);
        // The same target repeated (a stream that does not move), for 4 s.
        let (samples, peak) = run(&mut tr, 0.0, 4000, 20, |_| Some(goal));
        assert!(peak[0] <= LIMITS.max_speed_mps + 1e-9, "{peak:?}");
        assert!(peak[1] <= LIMITS.max_accel_mps2 + 1e-6, "{peak:?}");
        let start = Vector3::new(1.0, 0.0, 0.8);
        let span = (goal - start).norm();
        let overshoot = samples
            .iter()
            .map(|(_, s)| (s.position_m - start).dot(&(goal - start)) / span - span)
            .fold(f64::MIN, f64::max);
        assert!(overshoot < 0.02 * span, "overshoot {overshoot}");
        let last = samples.last().unwrap().1;
        assert!(
            (last.position_m - goal).norm() < 1e-4,
            "{:?}",
            last.position_m
        );
        assert!(!tr.silent());
    }

    #[test]
    fn a_moving_stream_is_followed_with_its_velocity_fed_forward() {
        // A line at 0.1 m/s streamed at 50 Hz: once the reference has caught up it lags by
        // far less than the stream's own spacing (2 mm).
        let line = |t: f64| Vector3::new(1.0 + 0.1 * t, 0.0, 0.8);
        let mut tr = TargetTracker::new(&at_rest([1.0, 0.0, 0.8]), line(0.0), 0.0, None, LIMITS);
        let (samples, _) = run(&mut tr, 0.0, 3000, 20, |t| Some(line(t)));
        let (t, s) = samples.last().unwrap();
        let lag_m = (line(*t) - s.position_m).norm();
        assert!(lag_m < 2e-4, "lag {lag_m}");
        assert!(
            (s.velocity_mps.x - 0.1).abs() < 1e-3,
            "{:?}",
            s.velocity_mps
        );
    }

    #[test]
    fn a_silent_stream_is_held_at_rest_and_resumes() {
        let line = |t: f64| Vector3::new(1.0 + 0.2 * t, 0.0, 0.8);
        let mut tr = TargetTracker::new(&at_rest([1.0, 0.0, 0.8]), line(0.0), 0.0, None, LIMITS);
        run(&mut tr, 0.0, 1000, 20, |t| Some(line(t)));
        // The stream stops at 1 s.
        let (samples, peak) = run(&mut tr, 1.0, 1000, 20, |_| None);
        assert!(tr.silent());
        let held = samples.last().unwrap().1;
        assert_eq!(held.progress, 1.0);
        assert_eq!(held.velocity_mps, Vector3::zeros());
        assert!(peak[1] <= LIMITS.max_accel_mps2 + 1e-6);
        // Held where the reference came to rest: the timeout's extrapolation (0.1 s at 0.2 m/s,
        // 20 mm) and a stop from 0.2 m/s within the jerk bound (0.5 s, 50 mm) past the last
        // target.
        assert_eq!(tr.goal_m(), held.position_m);
        let past_m = held.position_m.x - line(1.0).x;
        assert!(past_m > 0.0 && past_m < 0.08, "{:?}", held.position_m);
        // Resumed: following again, the velocity estimate restarted.
        tr.retarget(line(2.0), 2.001, None);
        let s = tr.advance(2.002);
        assert!(!tr.silent());
        assert_eq!(s.progress, 0.0);
    }

    #[test]
    fn targets_arriving_in_bursts_are_timed_by_their_stamps() {
        // A line at 0.1 m/s sent at 50 Hz, delivered two at a time every 40 ms (a loaded
        // machine): the velocity is the stream's, not the bursts'.
        let line = |t: f64| Vector3::new(1.0 + 0.1 * t, 0.0, 0.8);
        let mut tr =
            TargetTracker::new(&at_rest([1.0, 0.0, 0.8]), line(0.0), 0.0, Some(0.0), LIMITS);
        let mut t = 0.0;
        for i in 1..=3000 {
            t = i as f64 * DT;
            if i % 40 == 0 {
                for sent in [t - 0.02, t] {
                    tr.retarget(line(sent), t, Some(sent));
                }
            }
            tr.advance(t);
        }
        let s = tr.reference();
        assert!(
            (s.velocity_mps.x - 0.1).abs() < 2e-3,
            "{:?}",
            s.velocity_mps
        );
        let lag_m = (line(t) - s.position_m).norm();
        assert!(lag_m < 1e-3, "lag {lag_m}");
    }

    #[test]
    fn an_ended_stream_comes_to_rest_on_its_last_target_within_the_limits() {
        let line = |t: f64| Vector3::new(1.0 + 0.2 * t, 0.0, 0.8);
        let mut tr = TargetTracker::new(&at_rest([1.0, 0.0, 0.8]), line(0.0), 0.0, None, LIMITS);
        run(&mut tr, 0.0, 2000, 20, |t| Some(line(t)));
        // The last target where the stream is now, the reference moving at 0.2 m/s.
        let last = line(2.0);
        tr.finish(last, 2.0);
        tr.retarget(line(2.02), 2.02, None);
        let (samples, peak) = run(&mut tr, 2.0, 4000, 20, |_| None);
        assert!(peak[1] <= LIMITS.max_accel_mps2 + 1e-6, "{peak:?}");
        assert!(peak[2] <= LIMITS.max_jerk_mps3 + 1e-6, "{peak:?}");
        // Braking from 0.2 m/s within 5 m/s^3 takes 0.4 s and 40 mm; the reference goes no
        // farther past the target than that, and never stops short of it to go on.
        let past_m = samples
            .iter()
            .map(|(_, s)| s.position_m.x - last.x)
            .fold(f64::MIN, f64::max);
        assert!(past_m < 0.05, "past the last target by {past_m}");
        let (rested_s, _) = samples
            .iter()
            .find(|(_, s)| s.progress == 1.0)
            .expect("at rest within 4 s");
        // At rest 1.74 s after the last target (38 mm past it at most).
        assert!(*rested_s < 2.0 + 3.0, "at rest at {rested_s}");
        let held = samples.last().unwrap().1;
        assert!(tr.at_rest() && !tr.silent());
        assert!((held.position_m - last).norm() < AT_REST_M, "{held:?}");
        assert!(held.velocity_mps.norm() < AT_REST_MPS, "{held:?}");
    }
}
