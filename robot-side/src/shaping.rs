//! The onboard shaping of the base references: what the TITA's own controller does to the
//! forward speed, yaw rate and height it is given before its balance loop tracks them.

/// Limits of the onboard reference shaping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShapingLimits {
    pub accel_max_mps2: f64,
    pub jerk_max_mps3: f64,
    pub speed_gain_per_s: f64,
    pub yaw_accel_max_radps2: f64,
    pub height_rate_max_mps: f64,
    pub height_range_m: [f64; 2],
}

/// The base targets the shaper follows.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BaseTarget {
    pub speed_mps: f64,
    pub accel_mps2: f64,
    pub yaw_rate_radps: f64,
    pub yaw_accel_radps2: f64,
    pub height_m: f64,
    pub height_rate_mps: f64,
}

/// Shaped base references: what the balance, yaw and height loops track.
///
/// The forward speed follows its target with bounded acceleration and jerk, the commanded
/// acceleration passing as feed-forward (`a = clamp(a_cmd + k (v_cmd - v))`), so a planner's
/// smooth profile passes unchanged and a raw speed step becomes a ramp the pendulum can follow.
/// The jerk of the last step is kept: a balance loop needs it for the rate at which the lean
/// of the pendulum must change.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BaseReference {
    pub speed_mps: f64,
    pub accel_mps2: f64,
    pub jerk_mps3: f64,
    pub yaw_rate_radps: f64,
    pub yaw_accel_radps2: f64,
    pub height_m: f64,
    pub height_rate_mps: f64,
}

impl BaseReference {
    /// Standing still at `height_m`.
    pub fn standing(height_m: f64) -> Self {
        Self {
            height_m,
            ..Self::default()
        }
    }

    /// One step towards `target`; `accel_max_mps2` overrides the forward limit (the hold's
    /// deceleration).
    pub fn step(
        &mut self,
        target: &BaseTarget,
        limits: &ShapingLimits,
        accel_max_mps2: f64,
        dt_s: f64,
    ) {
        let k = limits.speed_gain_per_s;
        let a_des = (target.accel_mps2 + k * (target.speed_mps - self.speed_mps))
            .clamp(-accel_max_mps2, accel_max_mps2);
        let dj = limits.jerk_max_mps3 * dt_s;
        let da = (a_des - self.accel_mps2).clamp(-dj, dj);
        self.jerk_mps3 = da / dt_s;
        self.accel_mps2 += da;
        self.speed_mps += self.accel_mps2 * dt_s;

        let alpha = (target.yaw_accel_radps2 + k * (target.yaw_rate_radps - self.yaw_rate_radps))
            .clamp(-limits.yaw_accel_max_radps2, limits.yaw_accel_max_radps2);
        self.yaw_accel_radps2 = alpha;
        self.yaw_rate_radps += alpha * dt_s;

        let rate = (target.height_rate_mps + k * (target.height_m - self.height_m))
            .clamp(-limits.height_rate_max_mps, limits.height_rate_max_mps);
        self.height_rate_mps = rate;
        self.height_m =
            (self.height_m + rate * dt_s).clamp(limits.height_range_m[0], limits.height_range_m[1]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shaped_speed_respects_accel_and_jerk_and_reaches_the_target() {
        let limits = ShapingLimits {
            accel_max_mps2: 1.5,
            jerk_max_mps3: 10.0,
            speed_gain_per_s: 6.0,
            yaw_accel_max_radps2: 6.0,
            height_rate_max_mps: 0.3,
            height_range_m: [0.1, 0.4],
        };
        let mut r = BaseReference::standing(0.28);
        let target = BaseTarget {
            speed_mps: 0.5,
            height_m: 0.28,
            ..BaseTarget::default()
        };
        let dt = 0.001;
        let mut max_jerk: f64 = 0.0;
        let mut max_speed: f64 = 0.0;
        for _ in 0..3000 {
            let a0 = r.accel_mps2;
            r.step(&target, &limits, limits.accel_max_mps2, dt);
            let jerk = (r.accel_mps2 - a0) / dt;
            assert!(
                (r.jerk_mps3 - jerk).abs() < 1e-9,
                "the kept jerk is the step's"
            );
            max_jerk = max_jerk.max(jerk.abs());
            max_speed = max_speed.max(r.speed_mps);
            assert!(r.accel_mps2.abs() <= 1.5 + 1e-12);
        }
        assert!(max_jerk <= 10.0 + 1e-9, "{max_jerk}");
        assert!((r.speed_mps - 0.5).abs() < 1e-3, "{}", r.speed_mps);
        assert!(max_speed < 0.52, "overshoot {max_speed}");
    }
}
