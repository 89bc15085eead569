//! The PiPER gripper's drive: two fingers sliding to an opening with a bounded effort.
//!
//! A command asks for an opening (`width_m`, the two fingers' travels added) and an effort in
//! the unit of the PiPER's 0x159 (N m, 0..[`GRIPPER_EFFORT_MAX_NM`]). Each finger's reference
//! moves to half the opening at the finger's URDF velocity limit, and the finger follows it on
//! a stiff spring and damper tuned like the arm's servos (`k = m ω²`, `c = 2 ζ m ω` with the
//! finger's own mass, `sim.gripper_bandwidth_hz` and `sim.gripper_damping_ratio`). The spring's
//! force is bounded by the effort: full effort is the URDF's finger force (40 N). Rapier's
//! joint motor applies the spring implicitly, so a 200 Hz loop on a 25 g finger is stable at a
//! 1 ms step.
//!
//! A finger that is stopped (slower than `sim.gripper_stall_speed_mps`) while its drive pushes
//! at 90 % of its bound or more holds something, or is blocked: once both fingers have been
//! stopped, one of them so, for `sim.gripper_stall_time_s`, the gripper is *stalled*. A finger
//! closing on nothing reaches its stop (0) and is not stalled: it has arrived.
//!
//! Pure logic: measured coordinates in, motor settings and readings out.

pub use shared_types::contract::GripperTarget;
use shared_types::msg::GRIPPER_EFFORT_MAX_NM;

use crate::world::Finger;

/// Share of the drive's force bound a stopped finger must push with to count as stalled.
const STALL_FORCE_SHARE: f64 = 0.9;

/// The drive's loop settings (`[sim]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperSettings {
    pub bandwidth_hz: f64,
    pub damping_ratio: f64,
    pub stall_speed_mps: f64,
    pub stall_time_s: f64,
}

/// One finger's joint motor for the next step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FingerMotor {
    pub target_m: f64,
    pub velocity_mps: f64,
    pub stiffness_npm: f64,
    pub damping_nspm: f64,
    pub force_max_n: f64,
}

/// What the gripper measures.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GripperReading {
    /// Opening between the fingers, m.
    pub width_m: f64,
    /// Effort the drive pushes with, positive closing, N m.
    pub effort_nm: f64,
    /// Stopped short of the target while pushing at the effort.
    pub stalled: bool,
}

/// One finger's drive.
#[derive(Debug, Clone, Copy, PartialEq)]
struct FingerDrive {
    lower_m: f64,
    upper_m: f64,
    speed_mps: f64,
    stiffness_npm: f64,
    damping_nspm: f64,
    /// The reference and its velocity of the last step.
    reference_m: f64,
    velocity_mps: f64,
    /// The force of the last step (the spring's at the measured state, bounded), N.
    force_n: f64,
}

/// The gripper's drive.
#[derive(Debug, Clone, PartialEq)]
pub struct GripperDrive {
    fingers: [FingerDrive; 2],
    /// The finger force at full effort, N.
    force_limit_n: f64,
    settings: GripperSettings,
    target: GripperTarget,
    stopped_for_s: f64,
    reading: GripperReading,
}

impl GripperDrive {
    /// The drive of `fingers` (their masses `mass_kg`), holding them where they are (`q_m`)
    /// at full effort.
    pub fn new(
        fingers: &[Finger; 2],
        mass_kg: [f64; 2],
        settings: GripperSettings,
        q_m: [f64; 2],
    ) -> Self {
        let w = 2.0 * std::f64::consts::PI * settings.bandwidth_hz;
        let drives = std::array::from_fn(|i| {
            let f = &fingers[i];
            FingerDrive {
                lower_m: f.lower_m,
                upper_m: f.upper_m,
                speed_mps: f.velocity_limit_mps,
                stiffness_npm: mass_kg[i] * w * w,
                damping_nspm: 2.0 * settings.damping_ratio * mass_kg[i] * w,
                reference_m: q_m[i].clamp(f.lower_m, f.upper_m),
                velocity_mps: 0.0,
                force_n: 0.0,
            }
        });
        // Both fingers push alike; the weaker bound is the gripper's.
        let force_limit_n = fingers[0].force_limit_n.min(fingers[1].force_limit_n);
        Self {
            fingers: drives,
            force_limit_n,
            settings,
            target: GripperTarget {
                width_m: q_m[0] + q_m[1],
                effort_nm: GRIPPER_EFFORT_MAX_NM,
            },
            stopped_for_s: 0.0,
            reading: GripperReading {
                width_m: q_m[0] + q_m[1],
                ..GripperReading::default()
            },
        }
    }

    /// A new target; the fingers move to it from where their references are.
    pub fn set_target(&mut self, target: GripperTarget) {
        if target != self.target {
            self.stopped_for_s = 0.0;
            self.reading.stalled = false;
        }
        self.target = target;
    }

    pub fn target(&self) -> &GripperTarget {
        &self.target
    }

    /// The finger force the effort allows, N.
    pub fn force_max_n(&self) -> f64 {
        let share = (self.target.effort_nm / GRIPPER_EFFORT_MAX_NM).clamp(0.0, 1.0);
        self.force_limit_n * share
    }

    /// Moves each finger's reference one step `dt_s` toward half the target opening (at its
    /// velocity limit) and returns the fingers' motors for the step.
    pub fn motors(&mut self, dt_s: f64) -> [FingerMotor; 2] {
        let force_max_n = self.force_max_n();
        let half_m = 0.5 * self.target.width_m;
        self.fingers.each_mut().map(|f| {
            let goal = half_m.clamp(f.lower_m, f.upper_m);
            let step = (goal - f.reference_m).clamp(-f.speed_mps * dt_s, f.speed_mps * dt_s);
            f.reference_m += step;
            f.velocity_mps = if f.reference_m == goal {
                0.0
            } else {
                step / dt_s
            };
            FingerMotor {
                target_m: f.reference_m,
                velocity_mps: f.velocity_mps,
                stiffness_npm: f.stiffness_npm,
                damping_nspm: f.damping_nspm,
                force_max_n,
            }
        })
    }

    /// Takes the fingers' measured travel `q_m` and rate `qd_mps` after the step `dt_s`: the
    /// drive's forces there, the opening, the effort and whether the fingers stall.
    pub fn observe(&mut self, q_m: [f64; 2], qd_mps: [f64; 2], dt_s: f64) -> GripperReading {
        let force_max_n = self.force_max_n();
        let mut stopped = true;
        let mut pushing = false;
        for (i, f) in self.fingers.iter_mut().enumerate() {
            let spring = f.stiffness_npm * (f.reference_m - q_m[i])
                + f.damping_nspm * (f.velocity_mps - qd_mps[i]);
            f.force_n = spring.clamp(-force_max_n, force_max_n);
            stopped &= qd_mps[i].abs() < self.settings.stall_speed_mps;
            pushing |= force_max_n > 0.0 && f.force_n.abs() >= STALL_FORCE_SHARE * force_max_n;
        }
        if stopped && pushing {
            self.stopped_for_s += dt_s;
        } else {
            self.stopped_for_s = 0.0;
        }
        // Closing is toward lower travel: a closing force is negative along the axes.
        let closing_n = -0.5 * (self.fingers[0].force_n + self.fingers[1].force_n);
        self.reading = GripperReading {
            width_m: q_m[0] + q_m[1],
            effort_nm: closing_n / self.force_limit_n * GRIPPER_EFFORT_MAX_NM,
            stalled: self.stopped_for_s >= self.settings.stall_time_s,
        };
        self.reading
    }

    /// The reading of the last [`Self::observe`].
    pub fn reading(&self) -> &GripperReading {
        &self.reading
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fingers() -> [Finger; 2] {
        std::array::from_fn(|i| Finger {
            name: format!("finger{i}"),
            child: 0,
            parent: 0,
            link_id: 0,
            axis_child: rapier3d::glamx::DVec3::Y,
            lower_m: 0.0,
            upper_m: 0.035,
            velocity_limit_mps: 0.1,
            force_limit_n: 40.0,
        })
    }

    fn drive() -> GripperDrive {
        let settings = GripperSettings {
            bandwidth_hz: 200.0,
            damping_ratio: 1.0,
            stall_speed_mps: 0.002,
            stall_time_s: 0.05,
        };
        GripperDrive::new(&fingers(), [0.025; 2], settings, [0.0; 2])
    }

    #[test]
    fn the_references_move_at_the_velocity_limit_and_stop_at_the_travel() {
        let mut d = drive();
        d.set_target(GripperTarget {
            width_m: 0.05,
            effort_nm: 2.5,
        });
        let m = d.motors(0.001);
        assert!((m[0].target_m - 1e-4).abs() < 1e-15 && (m[0].velocity_mps - 0.1).abs() < 1e-9);
        assert!(
            (m[0].force_max_n - 20.0).abs() < 1e-12,
            "half effort, half force"
        );
        // k = m (2 pi 200)^2, c = 2 m (2 pi 200).
        assert!((m[0].stiffness_npm - 0.025 * (400.0 * std::f64::consts::PI).powi(2)).abs() < 1e-9);
        for _ in 0..1000 {
            d.motors(0.001);
        }
        let m = d.motors(0.001);
        assert_eq!((m[0].target_m, m[0].velocity_mps), (0.025, 0.0));
        d.set_target(GripperTarget {
            width_m: 0.2,
            effort_nm: 5.0,
        });
        for _ in 0..1000 {
            d.motors(0.001);
        }
        assert_eq!(
            d.motors(0.001)[1].target_m,
            0.035,
            "the travel bounds the reference"
        );
    }

    #[test]
    fn a_finger_pushing_at_its_bound_while_stopped_stalls() {
        let mut d = drive();
        d.set_target(GripperTarget {
            width_m: 0.0,
            effort_nm: 5.0,
        });
        // Held open at 20 mm each against a closed target: the references run to 0.
        for _ in 0..400 {
            d.motors(0.001);
            d.observe([0.02; 2], [0.0; 2], 0.001);
        }
        let r = *d.reading();
        assert!(r.stalled, "{r:?}");
        assert!(
            (r.effort_nm - 5.0).abs() < 1e-9,
            "full effort closing: {r:?}"
        );
        assert!((r.width_m - 0.04).abs() < 1e-15);
        // At the target and still, nothing pushes: arrived, not stalled.
        let mut d = drive();
        for _ in 0..400 {
            d.motors(0.001);
            d.observe([0.0; 2], [0.0; 2], 0.001);
        }
        assert!(!d.reading().stalled && d.reading().effort_nm.abs() < 1e-12);
        // Moving fingers do not stall.
        let mut d = drive();
        d.set_target(GripperTarget {
            width_m: 0.07,
            effort_nm: 5.0,
        });
        for k in 0..100 {
            d.motors(0.001);
            let q = 1e-4 * f64::from(k);
            d.observe([q; 2], [0.1; 2], 0.001);
        }
        assert!(!d.reading().stalled);
    }
}
