//! Kinematics of the whole arm: the tool's full pose (position and orientation), its 6 × 10
//! Jacobian and J̇q̇ over the torso and all six arm joints.
//!
//! Generalized coordinates q = [x_b, y_b, z_b, α, θ1, .., θ6]: eq. (1)-(3) of the paper carried
//! from J1..J3 to J1..J6. The paper takes the torso level; here its pitch and roll are measured
//! inputs ([`Tilt`]) that place the arm but are not planned (the robot's own balance controller
//! owns them), so the torso's world pose is `Trans(x_b, y_b, z_b) · RotZ(α) · RotY(pitch) ·
//! RotX(roll)`, the URDF's roll-pitch-yaw convention.
//!
//! The Jacobian's rows are the tool point's linear velocity, then its angular velocity, both in
//! the world frame (pinocchio's `LOCAL_WORLD_ALIGNED`); [`PoseKinematics::evaluate`]'s `jdot_qd`
//! is the matching classical acceleration at q̈ = 0: the tool point's linear acceleration and
//! the frame's angular acceleration.

use nalgebra::{Isometry3, Rotation3, SMatrix, Translation3, UnitQuaternion, Vector3, Vector6};
use shared_types::N_ARM;

use crate::robot::RobotModel;

/// Number of generalized coordinates of the whole arm: torso x, y, z, yaw and J1..J6.
pub const NQ_POSE: usize = 4 + N_ARM;

/// The 6 × 10 pose Jacobian: linear rows, then angular rows (world frame).
pub type PoseJacobian = SMatrix<f64, 6, NQ_POSE>;

/// Index of each generalized coordinate in q.
pub mod coord {
    pub const X: usize = 0;
    pub const Y: usize = 1;
    pub const Z: usize = 2;
    pub const YAW: usize = 3;
    /// J1; J(k) is at `J1 + k - 1`.
    pub const J1: usize = 4;
}

/// The torso's measured pitch and roll: they place the arm but are not planned.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Tilt {
    /// Rotation about the torso's y axis (after yaw), rad.
    pub pitch_rad: f64,
    /// Rotation about the torso's x axis (after pitch), rad.
    pub roll_rad: f64,
}

/// The tool's pose and its derivatives at one configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EePose {
    /// Tool centre point in the world, m (eq. 1).
    pub position_m: Vector3<f64>,
    /// Orientation of the tool frame in the world.
    pub rotation: Rotation3<f64>,
    /// J q̇: the tool point's velocity (m/s), then its angular velocity (rad/s).
    pub twist: Vector6<f64>,
    /// J (eq. 2-3 with orientation rows).
    pub jacobian: PoseJacobian,
    /// J̇ q̇: classical linear acceleration (m/s²), then angular acceleration (rad/s²).
    pub jdot_qd: Vector6<f64>,
}

/// Where each arm joint sits along the chain at one configuration.
#[derive(Debug, Clone, Copy)]
struct Frames {
    tool: Isometry3<f64>,
    /// World position of each arm joint's origin.
    joint_m: [Vector3<f64>; N_ARM],
    /// World direction of each arm joint's axis.
    axis: [Vector3<f64>; N_ARM],
}

/// The torso-to-tool chain of a [`RobotModel`] over all ten coordinates.
#[derive(Debug, Clone)]
pub struct PoseKinematics {
    model: RobotModel,
}

impl PoseKinematics {
    /// Kinematics of `model`'s arm chain.
    pub fn new(model: RobotModel) -> Self {
        Self { model }
    }

    /// The underlying robot model.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    /// World pose of the torso frame.
    fn torso_pose(q: &[f64; NQ_POSE], tilt: Tilt) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(q[coord::X], q[coord::Y], q[coord::Z]),
            UnitQuaternion::from_euler_angles(tilt.roll_rad, tilt.pitch_rad, q[coord::YAW]),
        )
    }

    fn walk(&self, q: &[f64; NQ_POSE], tilt: Tilt) -> Frames {
        let mut pose = Self::torso_pose(q, tilt);
        let mut joint_m = [Vector3::zeros(); N_ARM];
        let mut axis = [Vector3::zeros(); N_ARM];
        for link in &self.model.chain {
            pose *= link.origin;
            if let Some((a, i)) = link.revolute {
                joint_m[i] = pose.translation.vector;
                axis[i] = pose.rotation * a.into_inner();
                pose *= UnitQuaternion::from_axis_angle(&a, q[coord::J1 + i]);
            }
        }
        Frames {
            tool: pose,
            joint_m,
            axis,
        }
    }

    /// World pose of the tool frame, eq. (1) with its orientation.
    pub fn tool_pose(&self, q: &[f64; NQ_POSE], tilt: Tilt) -> Isometry3<f64> {
        self.walk(q, tilt).tool
    }

    /// Pose, twist, Jacobian and J̇q̇ of the tool at (q, q̇); the tilt is held (its rates are not
    /// planned and enter neither J nor J̇q̇).
    pub fn evaluate(&self, q: &[f64; NQ_POSE], qd: &[f64; NQ_POSE], tilt: Tilt) -> EePose {
        let f = self.walk(q, tilt);
        let p_e = f.tool.translation.vector;
        let p_b = Vector3::new(q[coord::X], q[coord::Y], q[coord::Z]);
        let e_z = Vector3::z();

        // Columns: the torso translations move the tool one-to-one; yaw turns it about the
        // vertical through the torso origin; J_i turns it about its axis through its origin.
        let mut jac = PoseJacobian::zeros();
        for k in 0..3 {
            jac[(k, coord::X + k)] = 1.0;
        }
        let mut set = |c: usize, linear: Vector3<f64>, angular: Vector3<f64>| {
            jac.fixed_view_mut::<3, 1>(0, c).copy_from(&linear);
            jac.fixed_view_mut::<3, 1>(3, c).copy_from(&angular);
        };
        set(coord::YAW, e_z.cross(&(p_e - p_b)), e_z);
        for i in 0..N_ARM {
            set(
                coord::J1 + i,
                f.axis[i].cross(&(p_e - f.joint_m[i])),
                f.axis[i],
            );
        }
        let twist = jac * SMatrix::<f64, NQ_POSE, 1>::from_column_slice(qd);
        let v_e = twist.fixed_rows::<3>(0).into_owned();

        // d/dt of each column along q̇. The torso turns at ω_b = α̇ e_z; the frame carrying J_i's
        // axis z_i turns at ω_b + Σ_{k<i} θ̇_k z_k. A linear column z × (p_e − p) changes by
        // (ω × z) × (p_e − p) + z × (v_e − v_p), an angular column z by ω × z.
        // Joint origins lie on their axes, so each moves with the link before it: v_i =
        // v_{i-1} + ω_{i-1} × (p_i − p_{i-1}), from the torso origin's v_b (one pass, no sums
        // over earlier joints).
        let v_b = Vector3::new(qd[coord::X], qd[coord::Y], qd[coord::Z]);
        let mut linear = e_z.cross(&(v_e - v_b)) * qd[coord::YAW];
        let mut angular = Vector3::zeros();
        let mut omega = e_z * qd[coord::YAW];
        let (mut v_prev, mut p_prev) = (v_b, p_b);
        for i in 0..N_ARM {
            let rate = qd[coord::J1 + i];
            let v_i = v_prev + omega.cross(&(f.joint_m[i] - p_prev));
            let dz = omega.cross(&f.axis[i]);
            linear += (dz.cross(&(p_e - f.joint_m[i])) + f.axis[i].cross(&(v_e - v_i))) * rate;
            angular += dz * rate;
            omega += f.axis[i] * rate;
            (v_prev, p_prev) = (v_i, f.joint_m[i]);
        }
        let mut jdot_qd = Vector6::zeros();
        jdot_qd.fixed_rows_mut::<3>(0).copy_from(&linear);
        jdot_qd.fixed_rows_mut::<3>(3).copy_from(&angular);

        EePose {
            position_m: p_e,
            rotation: f.tool.rotation.to_rotation_matrix(),
            twist,
            jacobian: jac,
            jdot_qd,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn kin() -> PoseKinematics {
        PoseKinematics::new(RobotModel::builtin().expect("built-in URDF"))
    }

    /// Configurations inside the arm's joint ranges, tilts within ±0.3 rad.
    fn config() -> impl Strategy<Value = ([f64; NQ_POSE], Tilt)> {
        let ranges = kin().model().arm_ranges;
        let arm: Vec<_> = ranges.iter().map(|r| r.lower_rad..r.upper_rad).collect();
        (
            (-3.0..3.0f64, -3.0..3.0f64, 0.2..0.5f64, -3.2..3.2f64),
            arm,
            (-0.3..0.3f64, -0.3..0.3f64),
        )
            .prop_map(|((x, y, z, a), arm, (pitch, roll))| {
                let mut q = [x, y, z, a, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
                q[coord::J1..].copy_from_slice(&arm);
                (
                    q,
                    Tilt {
                        pitch_rad: pitch,
                        roll_rad: roll,
                    },
                )
            })
    }

    fn velocity() -> impl Strategy<Value = [f64; NQ_POSE]> {
        proptest::collection::vec(-2.0..2.0f64, NQ_POSE).prop_map(|v| {
            let mut a = [0.0; NQ_POSE];
            a.copy_from_slice(&v);
            a
        })
    }

    /// The rotation from `a` to `b` as a world-frame rotation vector (from the quaternion: the
    /// matrix's trace loses the small angles a finite difference takes).
    fn rotation_vector(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> Vector3<f64> {
        (b * a.inverse()).scaled_axis()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]

        /// Each column against central finite differences of the pose.
        #[test]
        fn jacobian_matches_finite_differences((q, tilt) in config()) {
            let k = kin();
            let jac = k.evaluate(&q, &[0.0; NQ_POSE], tilt).jacobian;
            let h = 1e-6;
            for c in 0..NQ_POSE {
                let (mut qp, mut qm) = (q, q);
                qp[c] += h;
                qm[c] -= h;
                let (tp, tm) = (k.tool_pose(&qp, tilt), k.tool_pose(&qm, tilt));
                let lin = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
                let ang = rotation_vector(&tm.rotation, &tp.rotation) / (2.0 * h);
                let err_lin = (lin - jac.fixed_view::<3, 1>(0, c)).amax();
                let err_ang = (ang - jac.fixed_view::<3, 1>(3, c)).amax();
                prop_assert!(err_lin < 1e-7 && err_ang < 1e-7, "column {c}: {err_lin} {err_ang}");
            }
        }

        /// J̇q̇ against the finite-difference derivative of J along q̇.
        #[test]
        fn jdot_qd_matches_finite_differences((q, tilt) in config(), qd in velocity()) {
            let k = kin();
            let h = 1e-6;
            let step = |s: f64| {
                let mut qs = q;
                for i in 0..NQ_POSE { qs[i] += s * qd[i]; }
                qs
            };
            let jp = k.evaluate(&step(h), &qd, tilt).jacobian;
            let jm = k.evaluate(&step(-h), &qd, tilt).jacobian;
            let fd = (jp - jm) / (2.0 * h) * SMatrix::<f64, NQ_POSE, 1>::from_column_slice(&qd);
            let an = k.evaluate(&q, &qd, tilt).jdot_qd;
            let err = (fd - an).amax();
            prop_assert!(err < 1e-5 * (1.0 + an.amax()), "error {err}");
        }
    }

    /// The tilt turns the whole arm about the torso origin.
    #[test]
    fn tilt_rotates_the_arm_about_the_torso_origin() {
        let k = kin();
        let q = [0.4, -0.1, 0.37, 0.5, 0.2, 1.2, -1.1, 0.3, -0.4, 0.5];
        let tilt = Tilt {
            pitch_rad: 0.2,
            roll_rad: -0.1,
        };
        let level = k.tool_pose(
            &[0.0, 0.0, 0.0, 0.0, 0.2, 1.2, -1.1, 0.3, -0.4, 0.5],
            Tilt::default(),
        );
        let torso = Isometry3::from_parts(
            Translation3::new(0.4, -0.1, 0.37),
            UnitQuaternion::from_euler_angles(-0.1, 0.2, 0.5),
        );
        let tilted = k.tool_pose(&q, tilt);
        let expect = torso * level;
        assert!((tilted.translation.vector - expect.translation.vector).amax() < 1e-12);
        assert!(tilted.rotation.angle_to(&expect.rotation) < 1e-12);
    }
}
