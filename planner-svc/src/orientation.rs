//! The tool's orientation task: its error on SO(3), a per-axis mask, the minimum-jerk reference
//! between two orientations and the PD reference of the angular acceleration.
//!
//! Beyond the paper, which plans the tool's position alone (eq. 8-10). The orientation follows
//! the same pattern as the position: a minimum-jerk reference R_d(t), ω_d(t), ω̇_d(t) and the
//! feedback ω̇_ref = ω̇_d + K_d (ω_d − ω) + K_p e, e the rotation vector from the measured to the
//! desired orientation (world frame), as TSID's SE(3) task and mc_rtc's orientation task do.
//!
//! The mask selects rotations about the tool's own axes (x, y, z of the `tcp` frame; z is the
//! approach axis, from the flange through the fingers). A mask with one free axis asks for that
//! axis's direction alone: "tool down, roll free" leaves z free. Its error is then the shortest
//! rotation taking the tool's axis onto the desired one, not a component of the full error: the
//! full error's components are coupled with the free rotation and would fight it.

use nalgebra::{Matrix3, Rotation3, Vector3};

use crate::trajectory::{clip_norm, MinimumJerk};

/// Which rotations about the tool's own axes the task controls.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct OrientationMask(u8);

impl OrientationMask {
    /// Rotation about the tool's x axis.
    pub const X: u8 = 1;
    /// Rotation about the tool's y axis.
    pub const Y: u8 = 1 << 1;
    /// Rotation about the tool's z (approach) axis: the tool's roll.
    pub const Z: u8 = 1 << 2;
    /// The whole orientation.
    pub const ALL: Self = Self(Self::X | Self::Y | Self::Z);
    /// The approach axis's direction, its roll free.
    pub const POINT: Self = Self(Self::X | Self::Y);
    /// No orientation task.
    pub const NONE: Self = Self(0);

    /// The mask of `bits` ([`Self::X`], [`Self::Y`], [`Self::Z`]), `None` if others are set.
    pub fn from_bits(bits: u8) -> Option<Self> {
        (bits & !Self::ALL.0 == 0).then_some(Self(bits))
    }

    /// The mask's bits.
    pub fn bits(self) -> u8 {
        self.0
    }

    /// Whether rotation about tool axis `axis` (0 = x, 1 = y, 2 = z) is controlled.
    pub fn controls(self, axis: usize) -> bool {
        axis < 3 && self.0 & (1 << axis) != 0
    }

    /// Number of controlled axes (rows of the task).
    pub fn count(self) -> usize {
        self.0.count_ones() as usize
    }

    /// The free axis of a mask that leaves exactly one free.
    pub fn free_axis(self) -> Option<usize> {
        (self.count() == 2).then(|| (0..3).find(|&k| !self.controls(k)).unwrap_or(2))
    }
}

/// The world-frame rotation vector of the rotation that `mask` asks for, from `current` to
/// `desired`: log(R_d Rᵀ) for the whole orientation; with one free axis k, the shortest
/// rotation taking the tool's axis k onto the desired one (perpendicular to it, so nothing
/// about k); otherwise the full error's components about the controlled tool axes.
pub fn orientation_error(
    current: &Rotation3<f64>,
    desired: &Rotation3<f64>,
    mask: OrientationMask,
) -> Vector3<f64> {
    match (mask.count(), mask.free_axis()) {
        (0, _) => Vector3::zeros(),
        (3, _) => rotation_log(&(desired * current.transpose())),
        (_, Some(k)) => {
            let (a, a_d) = (
                current * Vector3::ith(k, 1.0),
                desired * Vector3::ith(k, 1.0),
            );
            pointing_error(&a, &a_d)
        }
        _ => {
            let full = rotation_log(&(desired * current.transpose()));
            project_onto_axes(current, mask, &full)
        }
    }
}

/// log: the rotation vector of `r` (axis times angle, angle in [0, π]). From the skew part
/// and the trace, atan2 of the two: exact to rounding near the identity, where an angle from
/// the trace alone (acos) keeps only about 1e-8 rad.
pub fn rotation_log(r: &Rotation3<f64>) -> Vector3<f64> {
    let m = r.matrix();
    let v = 0.5
        * Vector3::new(
            m[(2, 1)] - m[(1, 2)],
            m[(0, 2)] - m[(2, 0)],
            m[(1, 0)] - m[(0, 1)],
        );
    let (sin, cos) = (v.norm(), 0.5 * (m.trace() - 1.0));
    if cos < -0.9 {
        // Near a half turn the skew part vanishes: the axis k comes from the symmetric part,
        // (R + Rᵀ)/2 − cos θ I = (1 − cos θ) k kᵀ, through its largest diagonal entry; the
        // skew part (sin θ k) only sets its sign.
        let angle = sin.atan2(cos);
        let b = (m + m.transpose()) * 0.5 - Matrix3::identity() * cos;
        let j = (0..3)
            .max_by(|&p, &q| b[(p, p)].total_cmp(&b[(q, q)]))
            .unwrap_or(0);
        let axis = b.column(j).into_owned();
        let axis = if axis.dot(&v) < 0.0 { -axis } else { axis };
        axis.normalize() * angle
    } else if sin == 0.0 {
        Vector3::zeros()
    } else {
        v * (sin.atan2(cos) / sin)
    }
}

/// The rotation vector taking unit vector `a` onto unit vector `b` by the shortest way; for
/// opposite vectors, a half turn about an axis perpendicular to `a`.
fn pointing_error(a: &Vector3<f64>, b: &Vector3<f64>) -> Vector3<f64> {
    let cross = a.cross(b);
    let sin = cross.norm();
    let angle = sin.atan2(a.dot(b));
    if sin > 1e-12 {
        cross * (angle / sin)
    } else if a.dot(b) > 0.0 {
        Vector3::zeros()
    } else {
        // Any axis perpendicular to a: its cross product with world x, or with world z when a
        // lies near x.
        let helper = if a.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::z()
        };
        a.cross(&helper).normalize() * std::f64::consts::PI
    }
}

/// The components of world vector `v` about the tool axes `mask` controls, as a world vector.
pub fn project_onto_axes(
    current: &Rotation3<f64>,
    mask: OrientationMask,
    v: &Vector3<f64>,
) -> Vector3<f64> {
    let mut out = Vector3::zeros();
    for k in (0..3).filter(|&k| mask.controls(k)) {
        let axis = current * Vector3::ith(k, 1.0);
        out += axis * axis.dot(v);
    }
    out
}

/// The orientation a task drives to: `desired` for the whole orientation; with one free axis,
/// `current` turned by the shortest rotation that points the axis as `desired` does (the free
/// rotation stays where it is); otherwise `current` turned by the controlled part of the error.
pub fn masked_goal(
    current: &Rotation3<f64>,
    desired: &Rotation3<f64>,
    mask: OrientationMask,
) -> Rotation3<f64> {
    if mask == OrientationMask::ALL {
        return *desired;
    }
    Rotation3::new(orientation_error(current, desired, mask)) * current
}

/// SO(3)'s left Jacobian J_l(φ): d/dt Exp(φ) = [J_l(φ) φ̇]× Exp(φ).
fn left_jacobian(phi: &Vector3<f64>) -> Matrix3<f64> {
    let theta2 = phi.norm_squared();
    let k = phi.cross_matrix();
    let (a, b) = if theta2 < 1e-8 {
        // Series to well below rounding for θ < 1e-4.
        (0.5 - theta2 / 24.0, 1.0 / 6.0 - theta2 / 120.0)
    } else {
        let theta = theta2.sqrt();
        (
            (1.0 - theta.cos()) / theta2,
            (theta - theta.sin()) / (theta2 * theta),
        )
    };
    Matrix3::identity() + k * a + k * k * b
}

/// Desired orientation, angular velocity and angular acceleration (world frame) at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientationSample {
    pub rotation: Rotation3<f64>,
    pub angular_velocity_radps: Vector3<f64>,
    pub angular_accel_radps2: Vector3<f64>,
    /// Progress along the trajectory, 0..=1.
    pub progress: f64,
}

/// A minimum-jerk move between two orientations: R_d(t) = Exp(w(t)) R₀ with w(t) the quintic of
/// [`MinimumJerk`] from 0 to log(R_goal R₀ᵀ) (world frame). From rest it turns about one fixed
/// axis (the geodesic). A move that starts from a turning reference starts with its angular
/// velocity and acceleration (exact: J_l(0) = I and its rate adds nothing at w = 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientationTrajectory {
    start: Rotation3<f64>,
    goal: Rotation3<f64>,
    /// The quintic of the rotation vector w (world frame).
    w: MinimumJerk,
}

/// Step of the central difference of J_l(v) along v̇ (in units of v̇'s time).
const JACOBIAN_RATE_STEP_S: f64 = 1e-5;

impl OrientationTrajectory {
    /// A move from rest; a non-positive duration holds `goal`.
    pub fn new(start: Rotation3<f64>, goal: Rotation3<f64>, duration_s: f64) -> Self {
        Self::from_moving(start, Vector3::zeros(), Vector3::zeros(), goal, duration_s)
    }

    /// A move from a reference at `start` turning at `angular_velocity_radps` and accelerating
    /// at `angular_accel_radps2` (world frame).
    pub fn from_moving(
        start: Rotation3<f64>,
        angular_velocity_radps: Vector3<f64>,
        angular_accel_radps2: Vector3<f64>,
        goal: Rotation3<f64>,
        duration_s: f64,
    ) -> Self {
        // World-frame left perturbation: R(t) = Exp(w(t)) R₀ with w(T) = log(R_goal R₀ᵀ).
        let w_goal = rotation_log(&(goal * start.transpose()));
        Self {
            start,
            goal,
            w: MinimumJerk::from_moving(
                Vector3::zeros(),
                angular_velocity_radps,
                angular_accel_radps2,
                w_goal,
                duration_s,
            ),
        }
    }

    /// Holds `rotation`.
    pub fn hold(rotation: Rotation3<f64>) -> Self {
        Self::new(rotation, rotation, 0.0)
    }

    /// The orientation the move ends at.
    pub fn goal(&self) -> Rotation3<f64> {
        self.goal
    }

    /// The move's duration, s.
    pub fn duration_s(&self) -> f64 {
        self.w.duration_s()
    }

    /// The sample `t_s` seconds after the start (clamped to the move).
    pub fn sample(&self, t_s: f64) -> OrientationSample {
        let s = self.w.sample(t_s);
        if s.progress >= 1.0 {
            return OrientationSample {
                rotation: self.goal,
                angular_velocity_radps: Vector3::zeros(),
                angular_accel_radps2: Vector3::zeros(),
                progress: 1.0,
            };
        }
        // R = Exp(w) R₀: ω = J_l(w) ẇ, ω̇ = J_l(w) ẅ + (d/dt J_l(w)) ẇ.
        let (w, wd, wdd) = (s.position_m, s.velocity_mps, s.accel_mps2);
        let h = JACOBIAN_RATE_STEP_S;
        let rate = (left_jacobian(&(w + wd * h)) - left_jacobian(&(w - wd * h))) / (2.0 * h);
        OrientationSample {
            rotation: Rotation3::new(w) * self.start,
            angular_velocity_radps: left_jacobian(&w) * wd,
            angular_accel_radps2: left_jacobian(&w) * wdd + rate * wd,
            progress: s.progress,
        }
    }
}

/// Gains and saturations of the orientation reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientationGains {
    /// Orientation gain K_p, 1/s².
    pub kp: f64,
    /// Angular velocity gain K_d, 1/s.
    pub kd: f64,
    /// The orientation error fed to the PD is clipped to this norm, rad.
    pub error_max_rad: f64,
    /// The feedback K_p e + K_d ė is clipped to this norm, rad/s².
    pub feedback_max_radps2: f64,
}

/// The angular acceleration reference ω̇_ref = ω̇_d + K_p e + K_d (ω_d − ω), world frame, with
/// error and velocity error restricted to what `mask` controls and the same clipping as the
/// position's [`crate::trajectory::ee_reference`].
pub fn orientation_reference(
    desired: &OrientationSample,
    rotation: &Rotation3<f64>,
    angular_velocity_radps: &Vector3<f64>,
    mask: OrientationMask,
    gains: &OrientationGains,
) -> Vector3<f64> {
    let e = clip_norm(
        orientation_error(rotation, &desired.rotation, mask),
        gains.error_max_rad,
    );
    let ed = project_onto_axes(
        rotation,
        mask,
        &(desired.angular_velocity_radps - angular_velocity_radps),
    );
    desired.angular_accel_radps2
        + clip_norm(gains.kp * e + gains.kd * ed, gains.feedback_max_radps2)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rpy(r: f64, p: f64, y: f64) -> Rotation3<f64> {
        Rotation3::from_euler_angles(r, p, y)
    }

    #[test]
    fn masks_are_read_from_their_bits() {
        assert_eq!(
            OrientationMask::from_bits(0b111),
            Some(OrientationMask::ALL)
        );
        assert_eq!(OrientationMask::from_bits(0b1000), None);
        assert_eq!(OrientationMask::POINT.free_axis(), Some(2));
        assert_eq!(
            OrientationMask::from_bits(0b110).and_then(|m| m.free_axis()),
            Some(0)
        );
        assert_eq!(OrientationMask::ALL.free_axis(), None);
        assert_eq!(OrientationMask::NONE.count(), 0);
    }

    /// The full error is the rotation vector of R_d Rᵀ: turning the current orientation by it
    /// gives the desired one.
    #[test]
    fn the_log_inverts_the_exponential_at_every_angle() {
        use std::f64::consts::PI;
        let axes = [
            Vector3::new(0.3, -0.5, 0.8),
            Vector3::x(),
            Vector3::new(0.0, -1.0, 1.0),
        ];
        for axis in axes.map(|a| a.normalize()) {
            for angle in [0.0, 1e-9, 1e-5, 0.3, 2.0, 2.8, 3.1, PI - 1e-7, PI] {
                let r = Rotation3::new(axis * angle);
                let back = rotation_log(&r);
                // At a half turn both directions of the axis are the same rotation.
                let err = (back - axis * angle)
                    .norm()
                    .min((back + axis * angle).norm());
                assert!(err < 1e-9, "{axis} {angle}: {back}");
            }
        }
    }

    #[test]
    fn the_full_error_turns_the_tool_onto_its_target() {
        let (r, d) = (rpy(0.3, -0.4, 1.2), rpy(-1.0, 0.2, -2.5));
        let e = orientation_error(&r, &d, OrientationMask::ALL);
        assert!(rotation_log(&(Rotation3::new(e) * r * d.transpose())).norm() < 1e-14);
        assert!(orientation_error(&d, &d, OrientationMask::ALL).norm() < 1e-15);
    }

    /// Roll free: the error points the tool's z axis as the target's, is perpendicular to it,
    /// and ignores any rotation about it.
    #[test]
    fn a_free_roll_leaves_the_rotation_about_the_tool_axis_alone() {
        let r = rpy(0.3, -0.4, 1.2);
        let down = rpy(std::f64::consts::PI, 0.0, 0.0);
        let e = orientation_error(&r, &down, OrientationMask::POINT);
        let z = r * Vector3::z();
        assert!(e.dot(&z).abs() < 1e-14, "nothing about the free axis");
        let turned = Rotation3::new(e) * r;
        assert!((turned * Vector3::z() - down * Vector3::z()).norm() < 1e-14);
        // Any roll of the target changes nothing.
        let rolled = down * Rotation3::from_axis_angle(&Vector3::z_axis(), 0.9);
        let e2 = orientation_error(&r, &rolled, OrientationMask::POINT);
        assert!((e - e2).norm() < 1e-14);
        // The goal keeps the current roll: from it the error is zero with every mask that
        // leaves z free, and its z axis is the target's.
        let goal = masked_goal(&r, &rolled, OrientationMask::POINT);
        assert!(orientation_error(&goal, &rolled, OrientationMask::POINT).norm() < 1e-14);
        assert!((goal * Vector3::z() - down * Vector3::z()).norm() < 1e-14);
        // Pointing opposite: a half turn perpendicular to the axis.
        let up = Rotation3::identity();
        let e = orientation_error(&up, &down, OrientationMask::POINT);
        assert!((e.norm() - std::f64::consts::PI).abs() < 1e-14 && e.z.abs() < 1e-14);
    }

    #[test]
    fn the_left_jacobian_is_the_derivative_of_the_exponential() {
        let phi = Vector3::new(0.4, -1.1, 0.7);
        let phid = Vector3::new(-0.3, 0.5, 0.2);
        let h = 1e-6;
        let r = |t: f64| Rotation3::new(phi + phid * t);
        // Ṙ Rᵀ = [ω]×.
        let rd = (r(h).matrix() - r(-h).matrix()) / (2.0 * h);
        let w = rd * r(0.0).matrix().transpose();
        let omega = Vector3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]);
        assert!((omega - left_jacobian(&phi) * phid).norm() < 1e-9);
        // Below the series' threshold: the same finite-difference check, and its first-order
        // term J_l(φ) ≈ I + [φ]×/2.
        let tiny: Vector3<f64> = Vector3::new(1e-6, -2e-6, 0.5e-6);
        let r = |t: f64| Rotation3::new(tiny + phid * t);
        let rd = (r(h).matrix() - r(-h).matrix()) / (2.0 * h);
        let w = rd * r(0.0).matrix().transpose();
        let omega = Vector3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]);
        assert!((omega - left_jacobian(&tiny) * phid).norm() < 1e-9);
        let first = Matrix3::identity() + tiny.cross_matrix() * 0.5;
        assert!((left_jacobian(&tiny) - first).amax() < 1e-12);
    }

    /// The trajectory starts and ends where it should, and its angular velocity and
    /// acceleration are those of its rotations (finite differences), from rest and from a
    /// turning start.
    #[test]
    fn orientation_trajectories_are_consistent() {
        let (a, b) = (rpy(0.2, 0.1, -0.3), rpy(2.5, -0.6, 1.4));
        let w0 = Vector3::new(0.4, -0.2, 0.3);
        let al0 = Vector3::new(-1.0, 0.5, 0.8);
        for (traj, start_w, start_a) in [
            (
                OrientationTrajectory::new(a, b, 2.0),
                Vector3::zeros(),
                Vector3::zeros(),
            ),
            (
                OrientationTrajectory::from_moving(a, w0, al0, b, 2.0),
                w0,
                al0,
            ),
        ] {
            let s0 = traj.sample(0.0);
            let gap =
                |x: &Rotation3<f64>, y: &Rotation3<f64>| rotation_log(&(x * y.transpose())).norm();
            assert!(gap(&s0.rotation, &a) < 1e-14);
            assert!((s0.angular_velocity_radps - start_w).norm() < 1e-12);
            assert!((s0.angular_accel_radps2 - start_a).norm() < 1e-9);
            assert!(gap(&traj.sample(2.0).rotation, &b) < 1e-14);
            assert!(gap(&traj.sample(2.0 - 1e-9).rotation, &b) < 1e-9);
            let h = 1e-5;
            for i in 1..20 {
                let t = 0.1 * i as f64;
                let (sp, s, sm) = (traj.sample(t + h), traj.sample(t), traj.sample(t - h));
                let rd = (sp.rotation.matrix() - sm.rotation.matrix()) / (2.0 * h);
                let w = rd * s.rotation.matrix().transpose();
                let omega = Vector3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]);
                assert!((omega - s.angular_velocity_radps).norm() < 1e-8, "t {t}");
                let alpha = (sp.angular_velocity_radps - sm.angular_velocity_radps) / (2.0 * h);
                assert!((alpha - s.angular_accel_radps2).norm() < 1e-6, "t {t}");
            }
        }
    }

    /// Integrating ω̇ = ω̇_ref from a wrong orientation converges onto the target (whole
    /// orientation), or onto its pointing with the roll kept (roll free).
    #[test]
    fn the_reference_converges_onto_the_target() {
        let gains = OrientationGains {
            kp: 400.0,
            kd: 40.0,
            error_max_rad: 0.3,
            feedback_max_radps2: 30.0,
        };
        let target = rpy(std::f64::consts::PI, 0.0, 0.4);
        for mask in [OrientationMask::ALL, OrientationMask::POINT] {
            let start = rpy(0.5, 0.8, -0.7);
            let (mut r, mut w) = (start, Vector3::zeros());
            let hold = OrientationTrajectory::hold(target).sample(0.0);
            let dt = 1e-3;
            for _ in 0..3000 {
                let a = orientation_reference(&hold, &r, &w, mask, &gains);
                w += a * dt;
                r = Rotation3::new(w * dt) * r;
            }
            let left = orientation_error(&r, &target, mask).norm();
            assert!(left < 1e-9, "{mask:?}: {left}");
            if mask == OrientationMask::POINT {
                assert!(orientation_error(&r, &target, OrientationMask::ALL).norm() > 0.1);
            }
        }
    }
}
