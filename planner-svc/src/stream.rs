//! Following a streamed target (a `Track` task): targets from a teleoperation device, a
//! perception node or a file arrive at their own rate (up to a few hundred Hz), jump, pause
//! and stop; the EE reference the QP tracks must stay continuous whatever they do.
//!
//! [`TargetTracker`] is that reference: a critically damped pull toward the newest target,
//! extrapolated with the stream's own velocity (estimated from its successive targets, fed
//! forward), the result bounded in speed, acceleration and jerk and integrated once per cycle.
//! A stream silent for longer than its timeout is held: the reference comes to rest by a
//! minimum-jerk stop from its motion (MoveIt Servo's behaviour for a silent command stream).

use nalgebra::Vector3;

use crate::trajectory::{EeSample, MinimumJerk};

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
    velocity_mps: Vector3<f64>,
    accel_mps2: Vector3<f64>,
    /// The last finite difference (the velocity half an interval before `received_s`) and
    /// the interval, `None` before the second target.
    last_difference: Option<(Vector3<f64>, f64)>,
}

impl StreamMotion {
    fn at_rest(target_m: Vector3<f64>, time_s: f64) -> Self {
        Self {
            target_m,
            received_s: time_s,
            velocity_mps: Vector3::zeros(),
            accel_mps2: Vector3::zeros(),
            last_difference: None,
        }
    }

    /// The next target, received at `time_s`.
    fn update(&mut self, target_m: Vector3<f64>, time_s: f64, limits: &StreamLimits) {
        let dt = time_s - self.received_s;
        if dt <= 0.0 {
            *self = Self::at_rest(target_m, time_s);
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
    limits: StreamLimits,
}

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
    /// toward `target_m`, received then.
    pub fn new(from: &EeSample, target_m: Vector3<f64>, time_s: f64, limits: StreamLimits) -> Self {
        Self {
            reference: EeSample {
                progress: 0.0,
                ..*from
            },
            time_s,
            stream: StreamMotion::at_rest(target_m, time_s),
            stop: None,
            limits,
        }
    }

    /// The stream's next target, received at robot time `time_s`. After a silence the
    /// stream's motion is estimated afresh.
    pub fn retarget(&mut self, target_m: Vector3<f64>, time_s: f64) {
        if self.stop.take().is_some() {
            self.stream = StreamMotion::at_rest(target_m, time_s);
        } else {
            self.stream.update(target_m, time_s, &self.limits);
        }
    }

    /// Advances the reference to robot time `time_s` and returns it (`progress` 1 while the
    /// stream is silent, else 0).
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
        if self.stop.is_none() && time_s - self.stream.received_s > l.timeout_s {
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
        self.reference = EeSample {
            position_m: r.position_m + (r.velocity_mps + velocity) * (0.5 * dt),
            velocity_mps: velocity,
            accel_mps2: accel,
            progress: 0.0,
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

fn clip_norm(v: Vector3<f64>, max: f64) -> Vector3<f64> {
    let n = v.norm();
    if n > max {
        v * (max / n)
    } else {
        v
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
                    tracker.retarget(p, t);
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
        let mut tr = TargetTracker::new(&at_rest([1.0, 0.0, 0.8]), goal, 0.0, LIMITS);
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
        let mut tr = TargetTracker::new(&at_rest([1.0, 0.0, 0.8]), line(0.0), 0.0, LIMITS);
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
        let mut tr = TargetTracker::new(&at_rest([1.0, 0.0, 0.8]), line(0.0), 0.0, LIMITS);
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
        tr.retarget(line(2.0), 2.001);
        let s = tr.advance(2.002);
        assert!(!tr.silent());
        assert_eq!(s.progress, 0.0);
    }
}
