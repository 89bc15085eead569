//! PiPER joint servos.
//!
//! Each joint runs a position loop with velocity and acceleration feed-forward and gravity
//! compensation, as a servo drive with a model would:
//!
//! `tau = I (qdd_ref + 2 ζ ω (qd_ref - qd) + ω² (q_ref - q)) + tau_gravity + d qd`
//!
//! `d qd` compensates the joint's own viscous loss (`sim.joint_damping_nms`, known to the drive
//! as its gearbox's): without it that damping, large against the wrist's inertias (3e-4 kg m²
//! for J6), slowed J4's and J6's 12 Hz loops to a rise time of 78 and 116 ms instead of 45 ms
//! (the step-response check of docs/physics.md). `I` is the joint's inertia with the joints beyond it locked and `tau_gravity` the torque that
//! holds the links beyond it against gravity; both are computed every step from the Rapier
//! bodies (the moving links' masses, centres of mass and inertias), so the configured bandwidth
//! `ω = 2π f` holds whatever the posture. The result is saturated at the joint's torque limit.

use rapier3d::glamx::{DMat3, DVec3};

/// Reference of one joint.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointRef {
    pub q_rad: f64,
    pub qd_radps: f64,
    pub qdd_radps2: f64,
}

/// Mass properties of one moving link, world frame.
#[derive(Debug, Clone, Copy)]
pub struct LinkMass {
    pub mass_kg: f64,
    pub com: DVec3,
    /// Inertia about the centre of mass, world frame.
    pub inertia: DMat3,
}

/// Inertia about the joint axis (through `pivot`, direction `axis`) of the links it moves, and
/// the torque about that axis that holds them against `gravity`.
pub fn joint_inertia_and_gravity(
    pivot: DVec3,
    axis: DVec3,
    links: impl Iterator<Item = LinkMass>,
    gravity: DVec3,
) -> (f64, f64) {
    let mut inertia = 0.0;
    let mut gravity_torque = 0.0;
    for l in links {
        let r = l.com - pivot;
        let perp = axis.cross(r);
        inertia += l.mass_kg * perp.length_squared() + axis.dot(l.inertia * axis);
        // Gravity's moment about the axis; the servo must supply its opposite.
        gravity_torque -= axis.dot(r.cross(gravity * l.mass_kg));
    }
    (inertia, gravity_torque)
}

/// One servo's gains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Servo {
    pub omega_radps: f64,
    pub damping_ratio: f64,
    pub torque_max_nm: f64,
    /// The joint's viscous damping the servo compensates, N m s/rad.
    pub viscous_nms: f64,
}

impl Servo {
    /// The saturated joint torque.
    pub fn torque(
        &self,
        reference: &JointRef,
        q_rad: f64,
        qd_radps: f64,
        inertia_kgm2: f64,
        gravity_nm: f64,
    ) -> f64 {
        let w = self.omega_radps;
        let acc = reference.qdd_radps2
            + 2.0 * self.damping_ratio * w * (reference.qd_radps - qd_radps)
            + w * w * (reference.q_rad - q_rad);
        (inertia_kgm2 * acc + gravity_nm + self.viscous_nms * qd_radps)
            .clamp(-self.torque_max_nm, self.torque_max_nm)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_point_mass_on_a_horizontal_lever() {
        // 2 kg at 0.3 m along x, joint axis y through the origin, gravity -z.
        let link = LinkMass {
            mass_kg: 2.0,
            com: DVec3::new(0.3, 0.0, 0.0),
            inertia: DMat3::ZERO,
        };
        let g = DVec3::new(0.0, 0.0, -9.81);
        let (i, tau) = joint_inertia_and_gravity(DVec3::ZERO, DVec3::Y, [link].into_iter(), g);
        assert!((i - 0.18).abs() < 1e-12);
        // Gravity pulls the mass down: about +y that is a positive moment (x × -z = +y);
        // the servo holds it with the opposite torque.
        assert!((tau + 2.0 * 9.81 * 0.3).abs() < 1e-12, "{tau}");
    }

    #[test]
    fn torque_is_saturated() {
        let s = Servo {
            omega_radps: 50.0,
            damping_ratio: 1.0,
            torque_max_nm: 10.0,
            viscous_nms: 0.5,
        };
        let r = JointRef {
            q_rad: 1.0,
            ..JointRef::default()
        };
        assert_eq!(s.torque(&r, 0.0, 0.0, 1.0, 0.0), 10.0);
        assert_eq!(s.torque(&r, 2.0, 0.0, 1.0, 0.0), -10.0);
        let t = s.torque(&r, 1.0, 0.0, 1.0, 3.0);
        assert!((t - 3.0).abs() < 1e-12);
        // At the reference but moving: the PD brakes, the viscous loss is paid for.
        let t = s.torque(
            &JointRef {
                q_rad: 1.0,
                qd_radps: 0.1,
                ..r
            },
            1.0,
            0.1,
            1.0,
            0.0,
        );
        assert!((t - 0.05).abs() < 1e-12, "{t}");
    }
}
