//! What a cycle plans from when the robot's own controllers sit between the plan and the robot.
//!
//! The QP's output is a reference for the robot's controllers (the TITA balance/speed loop, the
//! PiPER servos), which track it with their own lag. Planning every cycle from the measured state
//! puts that lag inside the EE task's 20 rad/s feedback loop, which it destabilises. So, as in the
//! paper's set-up, the planner integrates its own references (eq. 7) and plans from them; the
//! measured state:
//! * seeds them at start and after any interruption, so a (re)started planner continues from
//!   where the robot is, without a jump;
//! * re-seeds them when they diverge from it by more than a bound (the robot could not follow:
//!   pushed, blocked, fallen back to its hold);
//! * corrects the EE target slowly ([`EeCorrection`]), so that the *measured* EE converges to
//!   the target, not only the reference's.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use shared_types::{NQ, N_ARM};
use tita_model::pose::{PoseKinematics, Tilt, NQ_POSE};

use crate::orientation::rotation_log;

use shared_types::msg::WholeBodyCommand;

use crate::planner::{CycleOutput, PlannerInput};
use tita_model::kinematics::{coord, WholeBodyKinematics};

/// The integrated references and their re-seeding rule.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceTracker<const N: usize = NQ> {
    reference: Option<([f64; N], [f64; N])>,
    max_divergence: [f64; N],
    reseeds: u64,
    bleed: LateralBleed,
    /// Since when the base reference has been at rest (robot time), s.
    rest_since_s: Option<f64>,
}

/// The base reference is at rest below this speed: only then is its lateral error bled off,
/// m/s.
const BLEED_REST_SPEED_MPS: f64 = 0.01;
/// ... and only after it has rested this long, s.
const BLEED_AFTER_REST_S: f64 = 1.0;

/// How the base reference's lateral error is bled off (`planner.reference.lateral_*`).
///
/// Beyond the paper: its one reach drives straight ahead. The base cannot move sideways, and
/// [`BasePoseFeedback`] corrects the forward and heading errors only, so over tasks that turn
/// the base its lateral error against the reference grows until the arm correction saturates.
/// Moving the reference sideways toward the measurement, slowly and with the base at rest,
/// leaves the EE task to absorb the shift as a slowly growing EE error; position, velocity and
/// acceleration stay continuous.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LateralBleed {
    /// Lateral errors up to this are left alone, m.
    pub deadband_m: f64,
    /// Largest lateral shift of the reference per cycle, m.
    pub step_m: f64,
}

impl<const N: usize> ReferenceTracker<N> {
    /// A tracker that re-seeds when |q_ref − q_measured| exceeds `max_divergence` in any
    /// coordinate.
    pub fn new(max_divergence: [f64; N]) -> Self {
        Self {
            reference: None,
            max_divergence,
            reseeds: 0,
            bleed: LateralBleed::default(),
            rest_since_s: None,
        }
    }

    /// The same, bleeding the base's lateral error off as `bleed` says.
    pub fn with_lateral_bleed(mut self, bleed: LateralBleed) -> Self {
        self.bleed = bleed;
        self
    }

    /// Forgets the references: the next cycle seeds them from the measurement.
    pub fn reset(&mut self) {
        self.reference = None;
    }

    /// Times the references were (re)seeded from the measurement.
    pub fn reseeds(&self) -> u64 {
        self.reseeds
    }

    /// The state to plan from for `measured`, and whether it was (re)seeded this cycle (the
    /// caller then resets q̈_pre). A measurement holding a non-finite value is returned as it is,
    /// so that the planner refuses the cycle rather than answering it from stale references.
    pub fn input(&mut self, measured: &PlannerInput<N>) -> (PlannerInput<N>, bool) {
        let finite = measured
            .q
            .iter()
            .chain(&measured.qd)
            .chain(std::iter::once(&measured.time_s))
            .all(|v| v.is_finite());
        if !finite {
            return (*measured, false);
        }
        let diverged = match &self.reference {
            None => true,
            Some((q, _)) => q
                .iter()
                .zip(&measured.q)
                .zip(&self.max_divergence)
                .any(|((r, m), max)| (r - m).abs() > *max),
        };
        if diverged {
            self.reference = Some((measured.q, measured.qd));
            self.reseeds += 1;
            return (*measured, true);
        }
        let (mut q, qd) = self.reference.unwrap_or((measured.q, measured.qd));
        let b = self.bleed;
        // Only once the base reference has rested for `BLEED_AFTER_REST_S`: while the base
        // turns, its lag shows as a lateral error that recovers by itself (bled off then too, at
        // 0.02 m/s the tracking error of a reach beside the robot rose from 0.4 to 1.8 mm).
        if qd[coord::X].hypot(qd[coord::Y]) >= BLEED_REST_SPEED_MPS {
            self.rest_since_s = None;
        }
        let rest_s = measured.time_s - *self.rest_since_s.get_or_insert(measured.time_s);
        if b.step_m > 0.0 && rest_s >= BLEED_AFTER_REST_S {
            let (s, c) = measured.q[coord::YAW].sin_cos();
            let lateral = -s * (q[coord::X] - measured.q[coord::X])
                + c * (q[coord::Y] - measured.q[coord::Y]);
            let excess = lateral.abs() - b.deadband_m;
            if excess > 0.0 {
                let shift = excess.min(b.step_m) * lateral.signum();
                q[coord::X] += s * shift;
                q[coord::Y] -= c * shift;
                if let Some(r) = self.reference.as_mut() {
                    r.0 = q;
                }
            }
        }
        (
            PlannerInput {
                time_s: measured.time_s,
                q,
                qd,
                tilt: measured.tilt,
            },
            false,
        )
    }

    /// Takes the cycle's predicted position and velocity (eq. 7) as the next references.
    pub fn advance<const D: usize>(&mut self, out: &CycleOutput<N, D>) {
        self.reference = Some((out.q_next, out.qd_next));
    }
}

/// A slow integral of the measured EE error that shifts the target of the reference.
///
/// offset̊ = k (p_desired − p_measured), |offset| ≤ max. With the reference at
/// p_desired + offset, the measured EE settles at p_desired whatever constant offset the robot's
/// controllers leave (gravity sag, a drift of the base); the gain is far below the robot's
/// tracking bandwidth, so it does not bring the lag back into the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EeCorrection {
    offset_m: Vector3<f64>,
    gain_per_s: f64,
    max_m: f64,
}

impl EeCorrection {
    pub fn new(gain_per_s: f64, max_m: f64) -> Self {
        Self {
            offset_m: Vector3::zeros(),
            gain_per_s,
            max_m,
        }
    }

    /// The current offset, m.
    pub fn offset_m(&self) -> Vector3<f64> {
        self.offset_m
    }

    pub fn reset(&mut self) {
        self.offset_m = Vector3::zeros();
    }

    /// Integrates one period `dt_s` of the error; non-finite inputs leave it unchanged.
    pub fn update(&mut self, desired_m: &Vector3<f64>, measured_m: &Vector3<f64>, dt_s: f64) {
        self.integrate(&(desired_m - measured_m), dt_s);
    }

    /// Integrates one period `dt_s` of the error vector `e` (any unit: the same integral serves
    /// the orientation's rotation vector, see [`crate::Planner::set_orientation_offset`]);
    /// a non-finite one leaves it unchanged.
    pub fn integrate(&mut self, e: &Vector3<f64>, dt_s: f64) {
        if !e.iter().all(|v| v.is_finite()) {
            return;
        }
        let next = self.offset_m + e * (self.gain_per_s * dt_s);
        let n = next.norm();
        self.offset_m = if n > self.max_m {
            next * (self.max_m / n)
        } else {
            next
        };
    }
}

/// The EE correction through the arm's joints (`planner.reference.arm_correction`).
///
/// The references are where the robot should be. The wheeled base follows them with a lag of
/// tens of milliseconds (it must roll back before it can lean forward), the arm's servos within
/// a few. So each cycle this puts the EE where the plan has it *from the measured torso pose*:
/// with p(torso, θ) the tool position for a torso pose and the arm angles θ, it finds the offset
/// Δθ of J1..J3 with
///
/// p(measured torso, θ_plan + Δθ) = p(planned torso, θ_plan) + offset,
///
/// where `offset` is the slow integral of the remaining measured error ([`EeCorrection`]: arm
/// sag, model error). Two Gauss-Newton steps with damped least squares on the arm's 3×3
/// position Jacobian (damping `damping_m`, so a stretched arm near its singularity moves less
/// rather than far); each joint's offset is clipped to `max_rad`. The QP, its constraints and the
/// references are untouched: the robot side gets arm targets that cancel the base's tracking
/// error, bounded afterwards like every command (`CommandLimits::enforce`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmCorrection {
    pub max_rad: f64,
    pub damping_m: f64,
}

impl ArmCorrection {
    /// The J1..J3 offsets for the planned coordinates `q_plan`, the measured torso pose
    /// (`q_measured` for position and unwrapped yaw, `torso_rpy_rad` for roll and pitch) and
    /// the integral `offset_m`. Zero for non-finite inputs.
    pub fn joint_offsets(
        &self,
        kin: &WholeBodyKinematics,
        q_plan: &[f64; NQ],
        q_measured: &[f64; NQ],
        torso_rpy_rad: &[f64; 3],
        offset_m: &Vector3<f64>,
    ) -> [f64; 3] {
        let target = kin.ee_position(q_plan) + offset_m;
        let torso_m = [
            q_measured[coord::X],
            q_measured[coord::Y],
            q_measured[coord::Z],
        ];
        let rpy = [torso_rpy_rad[0], torso_rpy_rad[1], q_measured[coord::YAW]];
        // The Jacobian of the arm joints on the measured (level) torso at the planned angles.
        let mut q_lin = *q_plan;
        q_lin[..=coord::YAW].copy_from_slice(&q_measured[..=coord::YAW]);
        let jac = kin.evaluate(&q_lin, &[0.0; NQ]).jacobian;
        let a: Matrix3<f64> = jac.fixed_columns::<3>(coord::J1).into_owned();
        let damped = a * a.transpose() + Matrix3::identity() * (self.damping_m * self.damping_m);
        let Some(inv) = damped.try_inverse() else {
            return [0.0; 3];
        };
        let step = a.transpose() * inv;
        let mut dtheta = Vector3::zeros();
        for _ in 0..2 {
            let mut arm = kin.arm_angles(q_plan);
            for i in 0..3 {
                arm[i] += dtheta[i];
            }
            let here = kin.model().tcp_in_world(&torso_m, &rpy, &arm);
            dtheta += step * (target - here);
        }
        if !dtheta.iter().all(|v| v.is_finite()) {
            return [0.0; 3];
        }
        dtheta.map(|v| v.clamp(-self.max_rad, self.max_rad)).into()
    }

    /// The whole arm's counterpart of [`ArmCorrection::joint_offsets`]: the J1..J6 offsets that
    /// put the tool's pose, position and orientation, where the plan has it, from the measured
    /// torso pose (`q_measured`'s position and yaw, the measured `tilt`). The slow integrals are
    /// not added here: they shift the planner's targets (the node's `correct_ee`). Three
    /// Gauss-Newton steps with damped least squares on the arm joints' 6 × 6 pose Jacobian,
    /// evaluated anew at each (the offsets reach 0.1 rad, where a fixed Jacobian left 0.5 mm
    /// and 1 mrad after two); one damping for its linear and its angular rows: at the arm's
    /// scale, 0.1-0.6 m, a metre and a radian weigh alike. Beyond `max_rad` the offsets are
    /// scaled down together. Zero for non-finite inputs.
    pub fn pose_offsets(
        &self,
        pose: &PoseKinematics,
        q_plan: &[f64; NQ_POSE],
        q_measured: &[f64; NQ_POSE],
        tilt: Tilt,
    ) -> [f64; N_ARM] {
        let planned = pose.tool_pose(q_plan, tilt);
        let target_m = planned.translation.vector;
        let target = planned.rotation.to_rotation_matrix();
        let mut q = *q_plan;
        q[..=coord::YAW].copy_from_slice(&q_measured[..=coord::YAW]);
        let mut dtheta = Vector6::zeros();
        for _ in 0..POSE_CORRECTION_STEPS {
            let mut q_try = q;
            for i in 0..N_ARM {
                q_try[coord::J1 + i] += dtheta[i];
            }
            let here = pose.evaluate(&q_try, &[0.0; NQ_POSE], tilt);
            let a: Matrix6<f64> = here.jacobian.fixed_columns::<N_ARM>(coord::J1).into_owned();
            let damped =
                a * a.transpose() + Matrix6::identity() * (self.damping_m * self.damping_m);
            let Some(inv) = damped.try_inverse() else {
                return [0.0; N_ARM];
            };
            let e_m = target_m - here.position_m;
            let e_rad = rotation_log(&(target * here.rotation.transpose()));
            let e = Vector6::new(e_m.x, e_m.y, e_m.z, e_rad.x, e_rad.y, e_rad.z);
            dtheta += a.transpose() * (inv * e);
        }
        if !dtheta.iter().all(|v| v.is_finite()) {
            return [0.0; N_ARM];
        }
        // Scaled as a whole, not clipped joint by joint: a part of the pose correction rather
        // than a distorted one (J1 swinging the tool without the wrist turning it back).
        let largest = dtheta.amax();
        if largest > self.max_rad {
            dtheta *= self.max_rad / largest;
        }
        dtheta.into()
    }
}

/// Gauss-Newton steps of [`ArmCorrection::pose_offsets`].
const POSE_CORRECTION_STEPS: usize = 3;

/// Pose feedback for a base that accepts only speed and yaw-rate commands.
///
/// The TITA base tracks forward speed and yaw rate; integrating them on the robot drifts from the
/// reference pose. This adds k_x·e_forward to the commanded speed and k_α·e_α to the yaw rate
/// (clipped), where e is reference minus measured pose in the measured heading frame. The
/// lateral error cannot be driven by a nonholonomic base; the EE correction absorbs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BasePoseFeedback {
    pub position_gain_per_s: f64,
    pub yaw_gain_per_s: f64,
    pub speed_correction_max_mps: f64,
    pub yaw_rate_correction_max_radps: f64,
}

impl BasePoseFeedback {
    /// Corrects `cmd` for the reference pose `q_ref` and the measured pose `q_measured`.
    pub fn correct<const N: usize>(
        &self,
        cmd: &mut WholeBodyCommand,
        q_ref: &[f64; N],
        q_measured: &[f64; N],
    ) {
        let (s, c) = q_measured[coord::YAW].sin_cos();
        let ex = q_ref[coord::X] - q_measured[coord::X];
        let ey = q_ref[coord::Y] - q_measured[coord::Y];
        let e_forward = c * ex + s * ey;
        let e_yaw = q_ref[coord::YAW] - q_measured[coord::YAW];
        if !(e_forward.is_finite() && e_yaw.is_finite()) {
            return;
        }
        let dv = (self.position_gain_per_s * e_forward).clamp(
            -self.speed_correction_max_mps,
            self.speed_correction_max_mps,
        );
        let dw = (self.yaw_gain_per_s * e_yaw).clamp(
            -self.yaw_rate_correction_max_radps,
            self.yaw_rate_correction_max_radps,
        );
        cmd.forward_speed_mps += dv;
        cmd.yaw_rate_radps += dw;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn input(q0: f64) -> PlannerInput {
        PlannerInput {
            time_s: 0.0,
            q: [q0; NQ],
            qd: [0.0; NQ],
            tilt: Default::default(),
        }
    }

    /// The reference's lateral error is bled off only after the base reference has rested for
    /// a second, at most one step per cycle, down to the deadband; the forward error is left to
    /// the base's pose feedback.
    #[test]
    fn the_lateral_error_is_bled_off_at_rest_down_to_the_deadband() {
        let bleed = LateralBleed {
            deadband_m: 0.002,
            step_m: 1e-4,
        };
        let mut r = ReferenceTracker::new([1.0; NQ]).with_lateral_bleed(bleed);
        let mut m = input(0.0);
        m.q[coord::YAW] = 0.0;
        r.input(&m);
        // The reference 10 mm to the left of the measured base (lateral at yaw 0: +y) and 5 mm
        // ahead.
        let mut q = m.q;
        q[coord::X] += 0.005;
        q[coord::Y] += 0.010;
        r.reference = Some((q, [0.0; NQ]));
        let mut last = q;
        for k in 0..3000 {
            m.time_s = k as f64 * 1e-3;
            let (i, _) = r.input(&m);
            let moved = i.q[coord::Y] - last[coord::Y];
            if m.time_s < BLEED_AFTER_REST_S {
                assert_eq!(moved, 0.0, "bled at {} s", m.time_s);
            }
            assert!((-1e-4 - 1e-15..=0.0).contains(&moved));
            assert_eq!(i.q[coord::X], q[coord::X]);
            last = i.q;
        }
        assert!((last[coord::Y] - 0.002).abs() < 1e-12, "{}", last[coord::Y]);
    }

    #[test]
    fn seeds_then_keeps_then_reseeds_on_divergence() {
        let mut r = ReferenceTracker::new([0.1; NQ]);
        let (i, seeded) = r.input(&input(1.0));
        assert!(seeded && i.q[0] == 1.0);
        let mut out_q = [1.05; NQ];
        out_q[6] = 1.02;
        r.reference = Some((out_q, [0.0; NQ]));
        let (i, seeded) = r.input(&input(1.0));
        assert!(
            !seeded && i.q[0] == 1.05,
            "within the bound the reference is kept"
        );
        let (i, seeded) = r.input(&input(0.9));
        assert!(seeded && i.q[0] == 0.9, "beyond it the measurement wins");
        assert_eq!(r.reseeds(), 2);
        r.reset();
        assert!(r.input(&input(0.5)).1);
        let mut bad = input(0.5);
        bad.qd[2] = f64::NAN;
        let (i, seeded) = r.input(&bad);
        assert!(
            !seeded && i.qd[2].is_nan(),
            "a NaN measurement is passed on to be refused"
        );
    }

    #[test]
    fn base_feedback_pushes_toward_the_reference_pose() {
        let fb = BasePoseFeedback {
            position_gain_per_s: 2.0,
            yaw_gain_per_s: 2.0,
            speed_correction_max_mps: 0.1,
            yaw_rate_correction_max_radps: 0.2,
        };
        let mut cmd = WholeBodyCommand::default();
        let mut q_ref = [0.0; NQ];
        q_ref[coord::X] = 1.01;
        q_ref[coord::YAW] = 0.02;
        let mut q_meas = [0.0; NQ];
        q_meas[coord::X] = 1.0;
        fb.correct(&mut cmd, &q_ref, &q_meas);
        assert!((cmd.forward_speed_mps - 0.02).abs() < 1e-12);
        assert!((cmd.yaw_rate_radps - 0.04).abs() < 1e-12);
        // Far off: clipped.
        q_ref[coord::X] = 3.0;
        let mut cmd = WholeBodyCommand::default();
        fb.correct(&mut cmd, &q_ref, &q_meas);
        assert!((cmd.forward_speed_mps - 0.1).abs() < 1e-12);
    }

    /// The whole arm's correction puts the tool's pose from the measured torso where the plan
    /// has it: a torso 4 mm beside and 3 mm behind its reference, turned 5 mrad.
    #[test]
    fn the_whole_arms_correction_restores_the_planned_pose() {
        let model = tita_model::RobotModel::from_urdf_str(tita_model::BUILTIN_URDF).expect("urdf");
        let pose = PoseKinematics::new(model);
        let q_plan = [0.3, 0.1, 0.45, 0.2, 0.3, 0.9, -1.1, 0.2, 0.6, -0.3];
        let mut q_meas = q_plan;
        q_meas[coord::X] -= 0.003;
        q_meas[coord::Y] += 0.004;
        q_meas[coord::YAW] += 0.005;
        let tilt = Tilt {
            pitch_rad: 0.01,
            roll_rad: -0.005,
        };
        let arm = ArmCorrection {
            max_rad: 0.15,
            damping_m: 0.02,
        };
        let dtheta = arm.pose_offsets(&pose, &q_plan, &q_meas, tilt);
        let mut q = q_meas;
        for (i, d) in dtheta.iter().enumerate() {
            q[coord::J1 + i] = q_plan[coord::J1 + i] + d;
        }
        let (want, got) = (pose.tool_pose(&q_plan, tilt), pose.tool_pose(&q, tilt));
        let off_m = (want.translation.vector - got.translation.vector).norm();
        let off_rad = want.rotation.angle_to(&got.rotation);
        let before_m = (want.translation.vector
            - pose
                .tool_pose(
                    &{
                        let mut q = q_meas;
                        q[coord::J1..].copy_from_slice(&q_plan[coord::J1..]);
                        q
                    },
                    tilt,
                )
                .translation
                .vector)
            .norm();
        assert!(before_m > 3e-3, "{before_m}");
        assert!(dtheta.iter().all(|d| d.abs() < arm.max_rad), "{dtheta:?}");
        // Damped least squares leaves a little (measured: 0.085 mm and 0.024 mrad of 7.2 mm).
        assert!(
            off_m < 2e-4 && off_rad < 5e-5,
            "{off_m} m, {off_rad} rad, before {before_m} m, {dtheta:?}"
        );
        // Beyond the clip the offsets shrink together, direction kept.
        let tight = ArmCorrection {
            max_rad: 0.005,
            ..arm
        };
        let scaled = tight.pose_offsets(&pose, &q_plan, &q_meas, tilt);
        let ratio = scaled[0] / dtheta[0];
        assert!(scaled.iter().all(|d| d.abs() <= 0.005 + 1e-15));
        for (s, d) in scaled.iter().zip(dtheta) {
            assert!((s - ratio * d).abs() < 1e-12);
        }
    }

    #[test]
    fn correction_integrates_and_saturates() {
        let mut c = EeCorrection::new(2.0, 0.01);
        let d = Vector3::new(1.0, 0.0, 0.0);
        let m = Vector3::new(0.999, 0.0, 0.0);
        for _ in 0..100 {
            c.update(&d, &m, 0.001);
        }
        assert!((c.offset_m().x - 2.0 * 0.001 * 0.1).abs() < 1e-12);
        for _ in 0..100_000 {
            c.update(&d, &Vector3::zeros(), 0.001);
        }
        assert!((c.offset_m().norm() - 0.01).abs() < 1e-12);
        c.update(&d, &Vector3::new(f64::NAN, 0.0, 0.0), 0.001);
        assert!(c.offset_m().norm().is_finite());
    }
}
