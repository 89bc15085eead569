//! Whole-body kinematics of the end effector over the paper's coordinates, eq. (1)-(3).
//!
//! Generalized coordinates q = [x_b, y_b, z_b, α, θ1, θ2, θ3]: the torso position in the world,
//! its yaw, and the arm joints J1..J3. Torso pitch and roll are taken as zero (the robot's own
//! balance controller keeps the torso level); J4..J6 are held at a configured posture.
//!
//! This is the position part of [`crate::pose::PoseKinematics`] restricted to these seven
//! coordinates: one walk of the chain serves both.

use nalgebra::{SMatrix, Vector3};
use shared_types::{NQ, N_ARM};

use crate::pose::{PoseKinematics, Tilt, NQ_POSE};
use crate::robot::RobotModel;

/// The 3 x 7 EE Jacobian.
pub type Jacobian = SMatrix<f64, 3, NQ>;

/// Index of each generalized coordinate in q: the whole arm's first five, then J2, J3.
pub mod coord {
    pub use crate::pose::coord::{J1, X, Y, YAW, Z};
    pub const J2: usize = J1 + 1;
    pub const J3: usize = J1 + 2;
}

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
    pose: PoseKinematics,
    hold_j456_rad: [f64; 3],
}

impl WholeBodyKinematics {
    /// Kinematics of `model` with J4..J6 held at `hold_j456_rad`.
    pub fn new(model: RobotModel, hold_j456_rad: [f64; 3]) -> Self {
        Self {
            pose: PoseKinematics::new(model),
            hold_j456_rad,
        }
    }

    /// The underlying robot model.
    pub fn model(&self) -> &RobotModel {
        self.pose.model()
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

    /// The ten whole-arm coordinates of `q`: J4..J6 at `j456`.
    fn widen(q: &[f64; NQ], j456: [f64; 3]) -> [f64; NQ_POSE] {
        let mut wide = [0.0; NQ_POSE];
        wide[..NQ].copy_from_slice(q);
        wide[NQ..].copy_from_slice(&j456);
        wide
    }

    /// World position of the tool centre point, eq. (1).
    pub fn ee_position(&self, q: &[f64; NQ]) -> Vector3<f64> {
        let wide = Self::widen(q, self.hold_j456_rad);
        self.pose
            .tool_pose(&wide, Tilt::default())
            .translation
            .vector
    }

    /// Position, velocity, Jacobian (eq. 2-3) and J̇q̇ of the tool centre point.
    pub fn evaluate(&self, q: &[f64; NQ], qd: &[f64; NQ]) -> EeKinematics {
        let e = self.pose.evaluate(
            &Self::widen(q, self.hold_j456_rad),
            &Self::widen(qd, [0.0; 3]),
            Tilt::default(),
        );
        EeKinematics {
            position_m: e.position_m,
            velocity_mps: e.twist.fixed_rows::<3>(0).into_owned(),
            jacobian: e.jacobian.fixed_view::<3, NQ>(0, 0).into_owned(),
            jdot_qd: e.jdot_qd.fixed_rows::<3>(0).into_owned(),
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
