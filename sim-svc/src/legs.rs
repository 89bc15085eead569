//! Leg kinematics: inverse kinematics of the thigh-shank leg and the virtual-leg force mapping.
//!
//! Each TITA leg is planar in the torso's x-z plane (hip pitch, knee and wheel axes along y).
//! The "virtual leg" is the segment from the hip-pitch axis to the wheel axle. The onboard
//! controller commands a force along it (body height) and a torque about the hip (torso pitch);
//! [`joint_torques`] maps those to joint torques through the leg Jacobian, `tau = Jᵀ f`, so the
//! extension force exerts no pitch moment on the torso and the hip torque no leg extension.
//!
//! Planar convention: vectors are `[x, z]`; a rotation by `a` about +y (right-handed, as the
//! URDF's joint axes) maps `(x, z)` to `(x cos a + z sin a, -x sin a + z cos a)`, so a positive
//! hip angle swings a downward link backwards (towards -x).

use rapier3d::glamx::DVec3;

/// Rotation of a planar `[x, z]` vector about +y.
pub fn rot_y(v: [f64; 2], angle: f64) -> [f64; 2] {
    let (s, c) = angle.sin_cos();
    [v[0] * c + v[1] * s, -v[0] * s + v[1] * c]
}

/// The thigh-shank geometry of one leg, from the URDF joint origins.
#[derive(Debug, Clone, Copy)]
pub struct LegGeometry {
    /// Hip-pitch axis to knee axis, thigh frame at zero angle, `[x, z]`, m.
    pub thigh: [f64; 2],
    /// Knee axis to wheel axle, shank frame at zero angle, `[x, z]`, m.
    pub shank: [f64; 2],
}

impl LegGeometry {
    fn lengths_and_offsets(&self) -> (f64, f64, f64, f64) {
        let l1 = (self.thigh[0].powi(2) + self.thigh[1].powi(2)).sqrt();
        let l2 = (self.shank[0].powi(2) + self.shank[1].powi(2)).sqrt();
        // Angle of each link vector from straight down (-z), about +y.
        let b1 = (-self.thigh[0]).atan2(-self.thigh[1]);
        let b2 = (-self.shank[0]).atan2(-self.shank[1]);
        (l1, l2, b1, b2)
    }

    /// Axle position relative to the hip-pitch axis for joint angles `(hip, knee)`, `[x, z]`.
    pub fn forward(&self, hip_rad: f64, knee_rad: f64) -> [f64; 2] {
        let a = rot_y(self.thigh, hip_rad);
        let b = rot_y(self.shank, hip_rad + knee_rad);
        [a[0] + b[0], a[1] + b[1]]
    }

    /// Hip-axle distance for a knee angle, m.
    pub fn length_at_knee(&self, knee_rad: f64) -> f64 {
        let p = self.forward(0.0, knee_rad);
        (p[0] * p[0] + p[1] * p[1]).sqrt()
    }

    /// Joint angles `(hip, knee)` placing the axle at `target` (`[x, z]` from the hip axis), with
    /// the knee bent backwards (negative knee angle, as TITA's legs). `None` if out of reach.
    pub fn inverse(&self, target: [f64; 2]) -> Option<(f64, f64)> {
        let (l1, l2, b1, b2) = self.lengths_and_offsets();
        let d2 = target[0] * target[0] + target[1] * target[1];
        let c = (d2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2);
        if !(-1.0..=1.0).contains(&c) || !c.is_finite() {
            return None;
        }
        // Relative angle between the two link vectors (negative: knee behind).
        let rel = -c.acos();
        let a = l1 + l2 * rel.cos();
        let b = l2 * rel.sin();
        let u1 = (-target[0]).atan2(-target[1]) - b.atan2(a);
        let hip = u1 - b1;
        let knee = rel - b2 + b1;
        Some((hip, knee))
    }
}

/// Joint torques `[abduction, hip pitch, knee]` that make the leg push on its wheel axle with
/// force `f` (torso frame), given the joint and axle positions (torso frame) and the joint axes.
///
/// `tau_j = a_j · ((p_axle - p_j) × f)`: the transpose of the leg Jacobian.
pub fn joint_torques(joints: [DVec3; 3], axes: [DVec3; 3], axle: DVec3, force: DVec3) -> [f64; 3] {
    std::array::from_fn(|i| axes[i].dot((axle - joints[i]).cross(force)))
}

/// The foot force (torso frame, x-z plane) of a virtual leg from hip to axle (`p`, `[x, z]`)
/// that extends it with `extension_n` and turns it about the hip with `hip_torque_nm` (the torque
/// the hip motor applies to the thigh, about +y).
pub fn virtual_leg_force(p: [f64; 2], extension_n: f64, hip_torque_nm: f64) -> DVec3 {
    let len = (p[0] * p[0] + p[1] * p[1]).sqrt().max(1e-6);
    let along = [p[0] / len, p[1] / len];
    // +y × along: the direction in which a positive hip torque pushes the axle.
    let normal = [along[1], -along[0]];
    let c = hip_torque_nm / len;
    DVec3::new(
        extension_n * along[0] + c * normal[0],
        0.0,
        extension_n * along[1] + c * normal[1],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    const GEOM: LegGeometry = LegGeometry {
        thigh: [0.0, -0.2],
        shank: [0.0, -0.2],
    };

    #[test]
    fn knee_minus_two_hip_puts_the_wheel_under_the_hip() {
        for hip in [0.5, 0.8, 1.3] {
            let p = GEOM.forward(hip, -2.0 * hip);
            assert!(p[0].abs() < 1e-12, "{p:?}");
            assert!((p[1] + 0.4 * f64::cos(hip)).abs() < 1e-12, "{p:?}");
        }
    }

    #[test]
    fn inverse_kinematics_round_trips() {
        let skewed = LegGeometry {
            thigh: [0.01, -0.2],
            shank: [-0.02, -0.18],
        };
        for geom in [GEOM, skewed] {
            for target in [[0.0, -0.2785], [0.05, -0.3], [-0.04, -0.15]] {
                let (h, k) = geom.inverse(target).expect("reachable");
                let p = geom.forward(h, k);
                assert!((p[0] - target[0]).abs() < 1e-12 && (p[1] - target[1]).abs() < 1e-12);
                assert!(k < 0.0, "knee bends backwards: {k}");
            }
        }
        let (h, k) = GEOM
            .inverse([0.0, -0.4 * f64::cos(0.8)])
            .expect("reachable");
        assert!(
            (h - 0.8).abs() < 1e-12 && (k + 1.6).abs() < 1e-12,
            "{h} {k}"
        );
        assert!(GEOM.inverse([0.0, -0.45]).is_none());
    }

    #[test]
    fn virtual_leg_force_maps_to_the_requested_hip_torque_and_no_moment_from_extension() {
        let (hip, knee) = (0.7, -1.5);
        let p = GEOM.forward(hip, knee);
        let knee_pos = rot_y(GEOM.thigh, hip);
        let joints = [
            DVec3::new(0.0, -0.14, 0.0),
            DVec3::ZERO,
            DVec3::new(knee_pos[0], 0.0, knee_pos[1]),
        ];
        let axes = [DVec3::X, DVec3::Y, DVec3::Y];
        let axle = DVec3::new(p[0], 0.05, p[1]);
        let pure_extension = joint_torques(joints, axes, axle, virtual_leg_force(p, 150.0, 0.0));
        assert!(pure_extension[1].abs() < 1e-9, "{pure_extension:?}");
        let pure_torque = joint_torques(joints, axes, axle, virtual_leg_force(p, 0.0, 7.0));
        assert!((pure_torque[1] - 7.0).abs() < 1e-9, "{pure_torque:?}");
        // Virtual work: a small joint motion gives the same work through tau and through f.
        let f = virtual_leg_force(p, 120.0, -4.0);
        let tau = joint_torques(joints, axes, axle, f);
        let (dh, dk) = (1e-6, -2e-6);
        let p2 = GEOM.forward(hip + dh, knee + dk);
        let work_f = f.x * (p2[0] - p[0]) + f.z * (p2[1] - p[1]);
        let work_tau = tau[1] * dh + tau[2] * dk;
        assert!((work_f - work_tau).abs() < 1e-9, "{work_f} vs {work_tau}");
    }
}
