//! The wheeled-inverted-pendulum balance controller (what the TITA MCU does for the base).
//!
//! # Model
//!
//! Sagittal plane, both wheels lumped. Three bodies: the wheels (mass `m_w`, spin inertia `I_w`,
//! radius `r`), the legs (thighs and shanks: mass `m_l`, centre of mass `l_c` from the axle
//! along the axle-hip line, inertia `I_l` about their own centre of mass), and the upper body
//! carried by the hips (torso, hip-abduction links, arm: mass `m_b`, centre of mass `h_b` above
//! the hip axis). The legs form a virtual rod of length `L` from the axle to the hips, at angle
//! `θ` from the vertical; the hips hold the torso level, so the upper body translates with the
//! top of the rod without rotating. Generalised coordinates `[x, θ]` (axle position, rod angle);
//! the level-torso condition is eliminated by adding the torso's pitch equation (which fixes the
//! hip torque) to the rod's. Linearised about `θ = 0`:
//!
//! ```text
//! [m00 m01] [ẍ]   [0   0 ] [x]   [ 1/r ]
//! [m10 m11] [θ̈] + [0 -g k] [θ] = [ -1  ] T
//!
//! m00 = m_w + I_w/r² + m_l + m_b        m01 = m_l l_c + m_b L          k = m_l l_c + m_b L
//! m10 = m01 + m_b h_b                   m11 = m_l l_c² + I_l + m_b L² + m_b L h_b
//! ```
//!
//! `T` is the total wheel torque. The LQR state is
//! `[∫(v - v_ref), v - v_ref, s - s_ref, ṡ - ṡ_ref]`, where `v` is the axle's speed and
//! `s = (k / M) θ` is the lean of the whole-body centre of mass ahead of the axle (the quantity
//! that must be `≈ a h / g` to accelerate). All parameters are computed from the
//! Rapier bodies' masses and the current posture (in [`crate::onboard`]), and the gains are
//! re-solved at `sim.balance_gain_rate_hz` (discrete LQR at the control period), so they follow
//! the body height and the arm posture.
//!
//! Feed-forward for an acceleration `a` (steady state of the model with `ẍ = a`, `θ̈ = 0`):
//! `T_ff = r m00 a`, `s_ff = (k/M) (m10 a + T_ff) / (g k)`.
//!
//! # What is tracked: the torso
//!
//! The references (speed `v_t`, acceleration `a`, jerk `j`) are the torso's, which is what a
//! planner plans and what carries the arm. The hips hold the torso level, so it translates with
//! the top of the rod, `d = L θ = (L M / k) s` ahead of the axle. While the lean changes
//! (`ṡ_ref = (∂s_ff/∂a) j`) the torso and the axle move at different speeds, so the axle is given
//! `v_ref = v_t - (L M / k) ṡ_ref` and the lean rate its reference. Tracking the axle with a
//! zero lean-rate reference instead (as before) made the torso's speed overshoot a planned
//! profile while the acceleration rose and lag it while it fell: on the 2.7 s reach to
//! (0.6, -0.8, 0.9) the torso speed error was 0.065 m/s against the plan, and 0.011 m/s with
//! the torso tracked.

use nalgebra::{Matrix4, RowVector4, Vector4};

use crate::lqr::{self, LqrError};

/// Physical parameters of the sagittal pendulum model (SI units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PendulumParams {
    pub gravity_mps2: f64,
    pub wheel_radius_m: f64,
    pub wheel_mass_kg: f64,
    /// Spin inertia of both wheels together, kg m².
    pub wheel_inertia_kgm2: f64,
    pub leg_mass_kg: f64,
    /// Leg centre of mass from the axle, along the axle-hip line, m.
    pub leg_com_m: f64,
    /// Pitch inertia of the legs about their centre of mass, kg m².
    pub leg_inertia_kgm2: f64,
    pub upper_mass_kg: f64,
    /// Upper-body centre of mass above the hip axis, m.
    pub upper_com_height_m: f64,
    /// Axle to hip distance, m.
    pub leg_length_m: f64,
}

/// The linearised model in the controller's coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearModel {
    pub a: Matrix4<f64>,
    pub b: Vector4<f64>,
    /// Wheel torque per unit acceleration in steady acceleration, N m / (m/s²).
    pub torque_per_accel: f64,
    /// COM lean per unit acceleration in steady acceleration, m / (m/s²).
    pub lean_per_accel: f64,
    /// Torso offset ahead of the axle per unit COM lean (`L M / k`), dimensionless.
    pub torso_per_lean: f64,
}

impl PendulumParams {
    /// Total mass, kg.
    pub fn total_mass_kg(&self) -> f64 {
        self.wheel_mass_kg + self.leg_mass_kg + self.upper_mass_kg
    }

    /// The linearised model (see the module documentation).
    pub fn linearize(&self) -> Result<LinearModel, LqrError> {
        let r = self.wheel_radius_m;
        let (ml, lc, il) = (self.leg_mass_kg, self.leg_com_m, self.leg_inertia_kgm2);
        let (mb, hb, len) = (
            self.upper_mass_kg,
            self.upper_com_height_m,
            self.leg_length_m,
        );
        let k = ml * lc + mb * len;
        let m00 = self.wheel_mass_kg + self.wheel_inertia_kgm2 / (r * r) + ml + mb;
        let m01 = k;
        let m10 = k + mb * hb;
        let m11 = ml * lc * lc + il + mb * len * len + mb * len * hb;
        let det = m00 * m11 - m01 * m10;
        let gk = self.gravity_mps2 * k;
        let ks = k / self.total_mass_kg();
        if !(det.is_finite() && det.abs() > 1e-12 && gk > 0.0 && r > 0.0 && ks > 0.0) {
            return Err(LqrError::NonFinite);
        }
        let (w00, w01, w10, w11) = (m11 / det, -m01 / det, -m10 / det, m00 / det);
        // x'' = w01 gk θ + (w00/r - w01) T ;  θ'' = w11 gk θ + (w10/r - w11) T ; s = ks θ.
        #[rustfmt::skip]
        let a = Matrix4::new(
            0.0, 1.0, 0.0,            0.0,
            0.0, 0.0, w01 * gk / ks,  0.0,
            0.0, 0.0, 0.0,            1.0,
            0.0, 0.0, w11 * gk,       0.0,
        );
        let b = Vector4::new(0.0, w00 / r - w01, 0.0, ks * (w10 / r - w11));
        let torque_per_accel = r * m00;
        let lean_per_accel = ks * (m10 + torque_per_accel) / gk;
        Ok(LinearModel {
            a,
            b,
            torque_per_accel,
            lean_per_accel,
            torso_per_lean: len / ks,
        })
    }
}

/// Measured balance state (heading frame).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BalanceState {
    /// Axle-midpoint forward speed, m/s.
    pub speed_mps: f64,
    /// Whole-body COM ahead of the axle midpoint, m.
    pub lean_m: f64,
    /// Its rate, m/s.
    pub lean_rate_mps: f64,
}

/// The balance loop: LQR gains, their refresh schedule, and the speed-error integral.
#[derive(Debug, Clone)]
pub struct Balance {
    q: [f64; 4],
    r: f64,
    dt_s: f64,
    integral_max_m: f64,
    refresh_every: u64,
    steps: u64,
    gain: RowVector4<f64>,
    model: LinearModel,
    /// Integral of the speed error, m.
    integral_m: f64,
}

/// What the balance loop computed in one step (for diagnostics and tests).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BalanceOutput {
    /// Total wheel torque, N m (before saturation).
    pub wheel_torque_nm: f64,
    /// The COM lean reference, m.
    pub lean_ref_m: f64,
}

impl Balance {
    /// Solves the first gains for `params`.
    pub fn new(
        params: &PendulumParams,
        q: [f64; 4],
        r: f64,
        dt_s: f64,
        gain_rate_hz: f64,
        integral_max_m: f64,
    ) -> Result<Self, LqrError> {
        let model = params.linearize()?;
        let gain = lqr::dlqr(&model.a, &model.b, &q, r, dt_s)?;
        let refresh_every = ((1.0 / (gain_rate_hz * dt_s)).round() as u64).max(1);
        Ok(Self {
            q,
            r,
            dt_s,
            integral_max_m,
            refresh_every,
            steps: 0,
            gain,
            model,
            integral_m: 0.0,
        })
    }

    /// The current gains `K` (`T = -K z`).
    pub fn gain(&self) -> RowVector4<f64> {
        self.gain
    }

    /// The current linear model.
    pub fn model(&self) -> &LinearModel {
        &self.model
    }

    /// True when the gains are due for a refresh this step.
    pub fn refresh_due(&self) -> bool {
        self.steps.is_multiple_of(self.refresh_every)
    }

    /// Re-solves the gains for `params`. A failed solve keeps the previous gains (the model
    /// only drifts slowly with the posture; the failure is transient, e.g. while falling).
    pub fn refresh(&mut self, params: &PendulumParams) {
        if let Ok(model) = params.linearize() {
            if let Ok(gain) = lqr::dlqr(&model.a, &model.b, &self.q, self.r, self.dt_s) {
                self.gain = gain;
                self.model = model;
            }
        }
    }

    /// Clears the speed-error integral (e.g. when the hold takes over the speed reference).
    pub fn reset_integral(&mut self) {
        self.integral_m = 0.0;
    }

    /// One control step: total wheel torque for the torso's reference speed, acceleration and
    /// jerk (see the module documentation for how they become the axle's and the lean's).
    pub fn step(
        &mut self,
        state: &BalanceState,
        torso_speed_ref_mps: f64,
        accel_ref_mps2: f64,
        jerk_ref_mps3: f64,
    ) -> BalanceOutput {
        self.steps += 1;
        let m = &self.model;
        let lean_ref_m = m.lean_per_accel * accel_ref_mps2;
        let lean_rate_ref_mps = m.lean_per_accel * jerk_ref_mps3;
        let axle_speed_ref_mps = torso_speed_ref_mps - m.torso_per_lean * lean_rate_ref_mps;
        let speed_err = state.speed_mps - axle_speed_ref_mps;
        self.integral_m = (self.integral_m + speed_err * self.dt_s)
            .clamp(-self.integral_max_m, self.integral_max_m);
        let z = Vector4::new(
            self.integral_m,
            speed_err,
            state.lean_m - lean_ref_m,
            state.lean_rate_mps - lean_rate_ref_mps,
        );
        let feedback = -(self.gain * z)[0];
        BalanceOutput {
            wheel_torque_nm: self.model.torque_per_accel * accel_ref_mps2 + feedback,
            lean_ref_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Numbers of the order of the TITA-PiPER (not the robot's: those come from the URDF).
    fn params() -> PendulumParams {
        PendulumParams {
            gravity_mps2: 9.81,
            wheel_radius_m: 0.09,
            wheel_mass_kg: 3.0,
            wheel_inertia_kgm2: 0.014,
            leg_mass_kg: 7.0,
            leg_com_m: 0.2,
            leg_inertia_kgm2: 0.03,
            upper_mass_kg: 22.0,
            upper_com_height_m: 0.08,
            leg_length_m: 0.28,
        }
    }

    #[test]
    fn the_open_loop_is_unstable_and_the_lqr_stabilises_it() {
        let m = params().linearize().expect("model");
        assert!(m.a[(3, 2)] > 0.0, "gravity must destabilise the lean");
        let mut bal = Balance::new(
            &params(),
            [400.0, 1600.0, 40000.0, 200.0],
            1.0,
            0.001,
            50.0,
            1.0,
        )
        .expect("gains");
        let (phi, gamma) = lqr::discretize(&m.a, &m.b, 0.001);
        // Simulate the linear model from a 2 cm lean with the controller in the loop.
        let mut x = Vector4::new(0.0, 0.0, 0.02, 0.0); // [pos, v, s, sdot]
        let mut peak_lean: f64 = 0.0;
        for _ in 0..15_000 {
            let st = BalanceState {
                speed_mps: x[1],
                lean_m: x[2],
                lean_rate_mps: x[3],
            };
            let u = bal.step(&st, 0.0, 0.0, 0.0).wheel_torque_nm;
            x = phi * x + gamma * u;
            peak_lean = peak_lean.max(x[2].abs());
        }
        assert!(x.abs().max() < 1e-3, "did not settle: {x}");
        assert!(
            peak_lean <= 0.02 + 1e-9,
            "the lean only decays: {peak_lean}"
        );
    }

    #[test]
    fn feed_forward_is_the_steady_acceleration_of_the_model() {
        let p = params();
        let m = p.linearize().expect("model");
        let a = 0.5;
        // With s = lean_per_accel * a and T = torque_per_accel * a, the model accelerates at a
        // and the lean does not change.
        let x = Vector4::new(0.0, 0.0, m.lean_per_accel * a, 0.0);
        let xd = m.a * x + m.b * (m.torque_per_accel * a);
        assert!((xd[1] - a).abs() < 1e-9, "{xd}");
        assert!(xd[3].abs() < 1e-9, "{xd}");
        // Roughly a h / g for the whole-body COM height.
        assert!(
            m.lean_per_accel > 0.01 && m.lean_per_accel < 0.06,
            "{}",
            m.lean_per_accel
        );
    }
}
