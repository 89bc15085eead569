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

/// A minimum-jerk straight-line move from `start` to `goal` in `duration_s` (Flash & Hogan):
/// s(τ) = 10τ³ − 15τ⁴ + 6τ⁵, zero velocity and acceleration at both ends. Chosen because its
/// acceleration is continuous, so the EE reference never steps and the balance-continuity bound
/// (13) is not provoked by the reference itself.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MinimumJerk {
    start_m: Vector3<f64>,
    goal_m: Vector3<f64>,
    duration_s: f64,
}

impl MinimumJerk {
    /// A move; a non-positive duration means "already there" (holds `goal`).
    pub fn new(start_m: Vector3<f64>, goal_m: Vector3<f64>, duration_s: f64) -> Self {
        Self {
            start_m,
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
        let s = t3 * (10.0 - 15.0 * tau + 6.0 * t2);
        let ds = 30.0 * t2 * (1.0 - 2.0 * tau + t2) / big_t;
        let dds = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2) / (big_t * big_t);
        let d = self.goal_m - self.start_m;
        EeSample {
            position_m: self.start_m + d * s,
            velocity_mps: d * ds,
            accel_mps2: d * dds,
            progress: tau,
        }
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
fn clip_norm(v: Vector3<f64>, max: f64) -> Vector3<f64> {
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
