//! Whole-body kinematics of the end effector, eq. (1)-(3) of the paper.
//!
//! Generalized coordinates q = [x_b, y_b, z_b, α, θ1, θ2, θ3]: the torso position in the world,
//! its yaw, and the arm joints J1..J3. Torso pitch and roll are taken as zero (the robot's own
//! balance controller keeps the torso level); J4..J6 are held at a configured posture.
//!
//! The world pose of the tool centre point is
//! `T_w,tcp(q) = Trans(x_b, y_b, z_b) · RotZ(α) · T_b,tcp(θ1..θ6)` (eq. 1), its Jacobian
//! `J_a = ∂p/∂q` (eq. 2-3) is built column by column from the joint axes (analytic, no
//! differentiation of matrices), and `J̇_a q̇` from the frames' angular velocities.

use nalgebra::{Isometry3, SMatrix, Translation3, UnitQuaternion, Vector3};
use shared_types::{NQ, N_ARM};

use crate::robot::RobotModel;

/// The 3 x 7 EE Jacobian.
pub type Jacobian = SMatrix<f64, 3, NQ>;

/// Index of each generalized coordinate in q.
pub mod coord {
    pub const X: usize = 0;
    pub const Y: usize = 1;
    pub const Z: usize = 2;
    pub const YAW: usize = 3;
    pub const J1: usize = 4;
    pub const J2: usize = 5;
    pub const J3: usize = 6;
}

/// Number of planned arm joints (J1..J3).
const N_PLANNED_ARM: usize = 3;

/// EE kinematics at one configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EeKinematics {
    /// Tool centre point in the world, m (eq. 1).
    pub position_m: Vector3<f64>,
    /// Its velocity J_a q̇, m/s.
    pub velocity_mps: Vector3<f64>,
    /// J_a (eq. 2-3).
    pub jacobian: Jacobian,
    /// J̇_a q̇, m/s².
    pub jdot_qd: Vector3<f64>,
}

/// The planner's kinematic model: the torso-to-tool chain with J4..J6 fixed.
#[derive(Debug, Clone)]
pub struct WholeBodyKinematics {
    model: RobotModel,
    hold_j456_rad: [f64; 3],
}

impl WholeBodyKinematics {
    /// Kinematics of `model` with J4..J6 held at `hold_j456_rad`.
    pub fn new(model: RobotModel, hold_j456_rad: [f64; 3]) -> Self {
        Self {
            model,
            hold_j456_rad,
        }
    }

    /// The underlying robot model.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    /// All six arm angles for the planned J1..J3 in `q` and the held J4..J6.
    pub fn arm_angles(&self, q: &[f64; NQ]) -> [f64; N_ARM] {
        [
            q[coord::J1],
            q[coord::J2],
            q[coord::J3],
            self.hold_j456_rad[0],
            self.hold_j456_rad[1],
            self.hold_j456_rad[2],
        ]
    }

    /// World pose of the torso frame (pitch and roll zero).
    fn torso_pose(q: &[f64; NQ]) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(q[coord::X], q[coord::Y], q[coord::Z]),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), q[coord::YAW]),
        )
    }

    /// Walks the chain: the tool position and, for J1..J3, each joint's world position and axis.
    fn walk(
        &self,
        q: &[f64; NQ],
    ) -> (
        Vector3<f64>,
        [Vector3<f64>; N_PLANNED_ARM],
        [Vector3<f64>; N_PLANNED_ARM],
    ) {
        let arm = self.arm_angles(q);
        let mut pose = Self::torso_pose(q);
        let mut joint_pos = [Vector3::zeros(); N_PLANNED_ARM];
        let mut joint_axis = [Vector3::zeros(); N_PLANNED_ARM];
        for link in &self.model.chain {
            pose *= link.origin;
            if let Some((axis, i)) = link.revolute {
                if i < N_PLANNED_ARM {
                    joint_pos[i] = pose.translation.vector;
                    joint_axis[i] = pose.rotation * axis.into_inner();
                }
                pose *= UnitQuaternion::from_axis_angle(&axis, arm[i]);
            }
        }
        (pose.translation.vector, joint_pos, joint_axis)
    }

    /// World position of the tool centre point, eq. (1).
    pub fn ee_position(&self, q: &[f64; NQ]) -> Vector3<f64> {
        self.walk(q).0
    }

    /// Position, velocity, Jacobian (eq. 2-3) and J̇q̇ of the tool centre point.
    pub fn evaluate(&self, q: &[f64; NQ], qd: &[f64; NQ]) -> EeKinematics {
        let (p_e, p_j, z_j) = self.walk(q);
        let p_b = Vector3::new(q[coord::X], q[coord::Y], q[coord::Z]);
        let e_z = Vector3::z();

        // Columns: the torso translations move the tool one-to-one; yaw turns it about the
        // vertical through the torso origin; J_i turns it about its axis through its origin.
        let mut jac = Jacobian::zeros();
        jac[(0, coord::X)] = 1.0;
        jac[(1, coord::Y)] = 1.0;
        jac[(2, coord::Z)] = 1.0;
        jac.set_column(coord::YAW, &e_z.cross(&(p_e - p_b)));
        for i in 0..N_PLANNED_ARM {
            jac.set_column(coord::J1 + i, &z_j[i].cross(&(p_e - p_j[i])));
        }
        let qd_v = SMatrix::<f64, NQ, 1>::from_column_slice(qd);
        let v_e = jac * qd_v;

        // d/dt of each column along q̇. The torso frame turns at ω_b = α̇ e_z; the frame that
        // carries J_i's axis turns at ω_b + Σ_{k<i} q̇_k z_k. A column a × (p_e − p) changes by
        // (ω × a) × (p_e − p) + a × (v_e − v_p).
        let v_b = Vector3::new(qd[coord::X], qd[coord::Y], qd[coord::Z]);
        let omega_b = e_z * qd[coord::YAW];
        let mut jdot_qd = e_z.cross(&(v_e - v_b)) * qd[coord::YAW];
        let mut omega = omega_b;
        for i in 0..N_PLANNED_ARM {
            let mut v_i = v_b + omega_b.cross(&(p_j[i] - p_b));
            for k in 0..i {
                v_i += z_j[k].cross(&(p_j[i] - p_j[k])) * qd[coord::J1 + k];
            }
            let dz = omega.cross(&z_j[i]);
            let dcol = dz.cross(&(p_e - p_j[i])) + z_j[i].cross(&(v_e - v_i));
            jdot_qd += dcol * qd[coord::J1 + i];
            omega += z_j[i] * qd[coord::J1 + i];
        }

        EeKinematics {
            position_m: p_e,
            velocity_mps: v_e,
            jacobian: jac,
            jdot_qd,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn kin() -> WholeBodyKinematics {
        let model = RobotModel::builtin().expect("built-in URDF");
        WholeBodyKinematics::new(model, [0.3, -0.4, 0.5])
    }

    fn arr(v: &[f64]) -> [f64; NQ] {
        let mut a = [0.0; NQ];
        a.copy_from_slice(v);
        a
    }

    fn config() -> impl Strategy<Value = [f64; NQ]> {
        (
            -3.0..3.0f64,
            -3.0..3.0f64,
            0.25..0.45f64,
            -3.2..3.2f64,
            -2.6..2.6f64,
            0.0..3.1f64,
            -2.96..0.0f64,
        )
            .prop_map(|(x, y, z, a, j1, j2, j3)| [x, y, z, a, j1, j2, j3])
    }

    fn velocity() -> impl Strategy<Value = [f64; NQ]> {
        proptest::collection::vec(-2.0..2.0f64, NQ).prop_map(|v| arr(&v))
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(500))]

        /// J_a against central finite differences of eq. (1).
        #[test]
        fn jacobian_matches_finite_differences(q in config()) {
            let k = kin();
            let jac = k.evaluate(&q, &[0.0; NQ]).jacobian;
            let h = 1e-6;
            for c in 0..NQ {
                let (mut qp, mut qm) = (q, q);
                qp[c] += h;
                qm[c] -= h;
                let fd = (k.ee_position(&qp) - k.ee_position(&qm)) / (2.0 * h);
                let err = (fd - jac.column(c)).amax();
                prop_assert!(err < 1e-7, "column {c}: error {err}");
            }
        }

        /// J̇q̇ against the finite-difference derivative of J along q̇.
        #[test]
        fn jdot_qd_matches_finite_differences(q in config(), qd in velocity()) {
            let k = kin();
            let h = 1e-6;
            let step = |s: f64| {
                let mut qs = q;
                for i in 0..NQ { qs[i] += s * qd[i]; }
                qs
            };
            let jp = k.evaluate(&step(h), &qd).jacobian;
            let jm = k.evaluate(&step(-h), &qd).jacobian;
            let qd_v = SMatrix::<f64, NQ, 1>::from_column_slice(&qd);
            let fd = (jp - jm) / (2.0 * h) * qd_v;
            let an = k.evaluate(&q, &qd).jdot_qd;
            let err = (fd - an).amax();
            prop_assert!(err < 1e-5 * (1.0 + an.amax()), "error {err}");
        }
    }

    /// Along a smooth trajectory q(t), the EE acceleration from finite differences of
    /// positions equals J q̈ + J̇ q̇.
    #[test]
    fn ee_acceleration_along_trajectory() {
        let k = kin();
        let traj = |t: f64| -> ([f64; NQ], [f64; NQ], [f64; NQ]) {
            let mut q = [0.0; NQ];
            let mut qd = [0.0; NQ];
            let mut qdd = [0.0; NQ];
            let base = [0.1, -0.2, 0.35, 0.3, 0.2, 1.2, -1.1];
            for i in 0..NQ {
                let w = 0.7 + 0.3 * i as f64;
                let a = 0.3;
                q[i] = base[i] + a * (w * t).sin();
                qd[i] = a * w * (w * t).cos();
                qdd[i] = -a * w * w * (w * t).sin();
            }
            (q, qd, qdd)
        };
        let h = 1e-4;
        for n in 0..50 {
            let t = 0.1 * n as f64;
            let (q, qd, qdd) = traj(t);
            let e = k.evaluate(&q, &qd);
            let acc = e.jacobian * SMatrix::<f64, NQ, 1>::from_column_slice(&qdd) + e.jdot_qd;
            let fd = (k.ee_position(&traj(t + h).0) - 2.0 * e.position_m
                + k.ee_position(&traj(t - h).0))
                / (h * h);
            assert!((fd - acc).amax() < 1e-4, "t = {t}: {fd} vs {acc}");
        }
    }

    #[test]
    fn torso_translation_moves_tool_one_to_one() {
        let k = kin();
        let q = [0.0, 0.0, 0.37, 0.0, 0.0, 1.2, -1.2];
        let mut q2 = q;
        q2[coord::X] += 1.5;
        let d = k.ee_position(&q2) - k.ee_position(&q);
        assert!((d - Vector3::new(1.5, 0.0, 0.0)).amax() < 1e-12);
    }
}
