//! The desired EE trajectory and the PD reference of eq. (5)/(10).

use nalgebra::Vector3;

/// Desired EE position, velocity and acceleration at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EeSample {
    pub position_m: Vector3<f64>,
    pub velocity_mps: Vector3<f64>,
    pub accel_mps2: Vector3<f64>,
    /// Progress along the trajectory, 0..=1.
    pub progress: f64,
}

/// A minimum-jerk move from `start` to `goal` in `duration_s` (Flash & Hogan): the quintic with
/// the start's position, velocity and acceleration and zero velocity and acceleration at the
/// goal. From rest it is the straight line s(τ) = 10τ³ − 15τ⁴ + 6τ⁵. Chosen because its
/// acceleration is continuous, so the EE reference never steps and the balance-continuity bound
/// (13) is not provoked by the reference itself; a move that starts from a moving reference (a
/// new task while one runs) keeps position, velocity and acceleration continuous.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MinimumJerk {
    start_m: Vector3<f64>,
    /// Velocity and acceleration at the start (zero from rest).
    start_velocity_mps: Vector3<f64>,
    start_accel_mps2: Vector3<f64>,
    goal_m: Vector3<f64>,
    duration_s: f64,
}

/// Points at which [`MinimumJerk::max_jerk_mps3`] evaluates the jerk (a quadratic in time per
/// axis: its extremes over the move are found to well under a percent).
const JERK_SAMPLES: usize = 65;

impl MinimumJerk {
    /// A move from rest; a non-positive duration means "already there" (holds `goal`).
    pub fn new(start_m: Vector3<f64>, goal_m: Vector3<f64>, duration_s: f64) -> Self {
        Self::from_moving(
            start_m,
            Vector3::zeros(),
            Vector3::zeros(),
            goal_m,
            duration_s,
        )
    }

    /// A move from a reference that is under way: `start` moves at `velocity_mps` and
    /// accelerates at `accel_mps2`.
    pub fn from_moving(
        start_m: Vector3<f64>,
        velocity_mps: Vector3<f64>,
        accel_mps2: Vector3<f64>,
        goal_m: Vector3<f64>,
        duration_s: f64,
    ) -> Self {
        Self {
            start_m,
            start_velocity_mps: velocity_mps,
            start_accel_mps2: accel_mps2,
            goal_m,
            duration_s: duration_s.max(0.0),
        }
    }

    /// Holds `position` (a "stand" task).
    pub fn hold(position_m: Vector3<f64>) -> Self {
        Self::new(position_m, position_m, 0.0)
    }

    /// The move's duration, s.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// The goal, m.
    pub fn goal_m(&self) -> Vector3<f64> {
        self.goal_m
    }

    /// The sample `t_s` seconds after the start (clamped to the move).
    pub fn sample(&self, t_s: f64) -> EeSample {
        if self.duration_s <= 0.0 || t_s >= self.duration_s {
            return EeSample {
                position_m: self.goal_m,
                velocity_mps: Vector3::zeros(),
                accel_mps2: Vector3::zeros(),
                progress: 1.0,
            };
        }
        let big_t = self.duration_s;
        let tau = (t_s / big_t).max(0.0);
        let (t2, t3) = (tau * tau, tau * tau * tau);
        let t4 = t2 * t2;
        let s = t3 * (10.0 - 15.0 * tau + 6.0 * t2);
        let ds = 30.0 * t2 * (1.0 - 2.0 * tau + t2) / big_t;
        let dds = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2) / (big_t * big_t);
        let d = self.goal_m - self.start_m;
        // The start's velocity and acceleration, carried by the quintic's other basis
        // functions (zero from rest).
        let (v0, a0) = (self.start_velocity_mps, self.start_accel_mps2);
        let v_pos = big_t * (tau - 6.0 * t3 + 8.0 * t4 - 3.0 * t4 * tau);
        let a_pos = big_t * big_t * (0.5 * t2 - 1.5 * t3 + 1.5 * t4 - 0.5 * t4 * tau);
        let v_vel = 1.0 - 18.0 * t2 + 32.0 * t3 - 15.0 * t4;
        let a_vel = big_t * (tau - 4.5 * t2 + 6.0 * t3 - 2.5 * t4);
        let v_acc = (-36.0 * tau + 96.0 * t2 - 60.0 * t3) / big_t;
        let a_acc = 1.0 - 9.0 * tau + 18.0 * t2 - 10.0 * t3;
        EeSample {
            position_m: self.start_m + d * s + v0 * v_pos + a0 * a_pos,
            velocity_mps: d * ds + v0 * v_vel + a0 * a_vel,
            accel_mps2: d * dds + v0 * v_acc + a0 * a_acc,
            progress: tau,
        }
    }

    /// The jerk `t_s` into the move, m/s³.
    pub fn jerk_mps3(&self, t_s: f64) -> Vector3<f64> {
        if self.duration_s <= 0.0 || t_s >= self.duration_s {
            return Vector3::zeros();
        }
        let big_t = self.duration_s;
        let tau = (t_s / big_t).max(0.0);
        let t2 = tau * tau;
        let d = self.goal_m - self.start_m;
        let (v0, a0) = (self.start_velocity_mps, self.start_accel_mps2);
        d * ((60.0 - 360.0 * tau + 360.0 * t2) / big_t.powi(3))
            + v0 * ((-36.0 + 192.0 * tau - 180.0 * t2) / (big_t * big_t))
            + a0 * ((-9.0 + 36.0 * tau - 30.0 * t2) / big_t)
    }

    /// The largest jerk over the move, m/s³.
    pub fn max_jerk_mps3(&self) -> f64 {
        (0..JERK_SAMPLES)
            .map(|i| {
                let t = self.duration_s * i as f64 / (JERK_SAMPLES - 1) as f64;
                self.jerk_mps3(t.min(self.duration_s * (1.0 - 1e-12)))
                    .norm()
            })
            .fold(0.0, f64::max)
    }
}

/// Gains and saturations of the EE reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EeReferenceGains {
    /// Position gain K_p, 1/s².
    pub kp: f64,
    /// Velocity gain K_d, 1/s.
    pub kd: f64,
    /// The position error fed to the PD is clipped to this norm, m.
    pub error_max_m: f64,
    /// The feedback acceleration K_p e + K_d ė is clipped to this norm, m/s².
    pub feedback_max_mps2: f64,
}

/// Scales `v` down to norm `max` if it is longer.
pub(crate) fn clip_norm(v: Vector3<f64>, max: f64) -> Vector3<f64> {
    let n = v.norm();
    if n > max {
        v * (max / n)
    } else {
        v
    }
}

/// The EE acceleration reference of eq. (5)/(10):
/// p̈_ref = p̈_d + K_p (p_d − p) + K_d (ṗ_d − ṗ).
///
/// Departure from the paper: the position error and the feedback term are norm-clipped. Toward
/// an unreachable target the raw PD reference grows without bound and a relaxed EE task then
/// drives every joint into its bounds; clipped, the best effort stays calm and settles at the
/// closest reachable point. Inside the clip radii this is exactly eq. (5).
pub fn ee_reference(
    desired: &EeSample,
    position_m: &Vector3<f64>,
    velocity_mps: &Vector3<f64>,
    gains: &EeReferenceGains,
) -> Vector3<f64> {
    let e = clip_norm(desired.position_m - position_m, gains.error_max_m);
    let ed = desired.velocity_mps - velocity_mps;
    desired.accel_mps2 + clip_norm(gains.kp * e + gains.kd * ed, gains.feedback_max_mps2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minimum_jerk_boundary_conditions() {
        let a = Vector3::new(0.3, 0.1, 0.7);
        let b = Vector3::new(2.0, 0.1, 0.8);
        let m = MinimumJerk::new(a, b, 6.0);
        let s0 = m.sample(0.0);
        assert!((s0.position_m - a).norm() < 1e-15);
        assert!(s0.velocity_mps.norm() < 1e-15 && s0.accel_mps2.norm() < 1e-15);
        let s1 = m.sample(6.0);
        assert!((s1.position_m - b).norm() < 1e-15 && s1.progress == 1.0);
        let mid = m.sample(3.0);
        assert!((mid.position_m - (a + b) / 2.0).norm() < 1e-12);
        // Peak speed 1.875 D / T.
        let d = (b - a).norm();
        assert!((mid.velocity_mps.norm() - 1.875 * d / 6.0).abs() < 1e-12);
    }

    #[test]
    fn minimum_jerk_derivatives_are_consistent() {
        let m = MinimumJerk::new(Vector3::zeros(), Vector3::new(1.0, -2.0, 0.5), 4.0);
        let h = 1e-5;
        for i in 1..40 {
            let t = 0.1 * i as f64;
            let (sp, s, sm) = (m.sample(t + h), m.sample(t), m.sample(t - h));
            let v_fd = (sp.position_m - sm.position_m) / (2.0 * h);
            let a_fd = (sp.velocity_mps - sm.velocity_mps) / (2.0 * h);
            assert!((v_fd - s.velocity_mps).amax() < 1e-8);
            assert!((a_fd - s.accel_mps2).amax() < 1e-7);
        }
    }

    /// From a moving reference: the start's position, velocity and acceleration are kept, the
    /// goal is reached at rest, and the derivatives (jerk included) agree with finite
    /// differences.
    #[test]
    fn a_move_from_a_moving_reference_is_continuous() {
        let (p0, v0, a0) = (
            Vector3::new(0.5, -0.2, 0.8),
            Vector3::new(0.3, 0.1, -0.2),
            Vector3::new(-0.5, 0.4, 0.2),
        );
        let goal = Vector3::new(1.0, 0.3, 0.6);
        let m = MinimumJerk::from_moving(p0, v0, a0, goal, 3.0);
        let s0 = m.sample(0.0);
        assert!((s0.position_m - p0).norm() < 1e-15);
        assert!((s0.velocity_mps - v0).norm() < 1e-15);
        assert!((s0.accel_mps2 - a0).norm() < 1e-15);
        let end = m.sample(3.0 - 1e-9);
        assert!((end.position_m - goal).norm() < 1e-9 && end.velocity_mps.norm() < 1e-7);
        assert!(end.accel_mps2.norm() < 1e-6);
        let h = 1e-5;
        for i in 1..30 {
            let t = 0.1 * i as f64;
            let (sp, s, sm) = (m.sample(t + h), m.sample(t), m.sample(t - h));
            assert!(((sp.position_m - sm.position_m) / (2.0 * h) - s.velocity_mps).amax() < 1e-8);
            assert!(((sp.velocity_mps - sm.velocity_mps) / (2.0 * h) - s.accel_mps2).amax() < 1e-7);
            let jerk = (sp.accel_mps2 - sm.accel_mps2) / (2.0 * h);
            assert!((jerk - m.jerk_mps3(t)).amax() < 1e-6);
        }
        // From rest the largest jerk is 60 D / T³, at the ends.
        let rest = MinimumJerk::new(p0, goal, 3.0);
        let expected = 60.0 * (goal - p0).norm() / 27.0;
        assert!((rest.max_jerk_mps3() - expected).abs() < 1e-9 * expected);
    }

    #[test]
    fn reference_is_pd_inside_clip_and_bounded_outside() {
        let gains = EeReferenceGains {
            kp: 400.0,
            kd: 40.0,
            error_max_m: 0.05,
            feedback_max_mps2: 3.0,
        };
        let desired = MinimumJerk::hold(Vector3::new(1.0, 0.0, 1.0)).sample(0.0);
        let small = ee_reference(
            &desired,
            &Vector3::new(1.0, 0.0, 0.999),
            &Vector3::zeros(),
            &gains,
        );
        assert!((small - Vector3::new(0.0, 0.0, 0.4)).norm() < 1e-12);
        let far = ee_reference(&desired, &Vector3::zeros(), &Vector3::zeros(), &gains);
        assert!((far.norm() - 3.0).abs() < 1e-12);
    }
}
