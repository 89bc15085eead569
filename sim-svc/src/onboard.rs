//! The onboard low-level control, run every simulation step: what the TITA MCU does for the base
//! and the PiPER servos do for the arm.
//!
//! * Balance ([`crate::balance`]): the total wheel torque from an LQR on the whole-body COM lean
//!   over the axle, tracking the torso's shaped forward speed, acceleration and jerk.
//! * Yaw: the wheel-torque difference from a yaw-rate loop (gyro) with acceleration feed-forward.
//! * Torso level: the hips apply a pitch torque to the torso (PD on the IMU pitch and pitch
//!   rate, plus the gravity and acceleration moments of the upper body as feed-forward). The
//!   legs therefore swing the wheels fore and aft under a level torso to produce the lean the
//!   LQR asks for.
//! * Height and roll: the mean and the difference of the two legs' extension forces (PD on the
//!   measured axle-to-torso height and the IMU roll, with weight and lateral-COM feed-forward),
//!   mapped to hip and knee torques through the leg Jacobian ([`crate::legs`]), with the legs'
//!   own gravity compensated; hip abduction held at zero.
//! * Arm: joint servos ([`crate::arm`]).
//!
//! Loop gains are `inertia * ω²` and `2 ζ ω * inertia` with the inertias computed from the
//! bodies at the LQR refresh rate. Every torque is saturated at its actuator limit.

use rapier3d::glamx::DVec3;
use shared_types::config::Config;
use shared_types::{N_ARM, N_LEG};

use crate::arm::{self, JointRef, LinkMass, Servo};
use crate::balance::{Balance, BalanceOutput, BalanceState, PendulumParams};
use crate::error::SimError;
use crate::legs;
use crate::sensors::{Measurement, GRAVITY};
use crate::world::{BodyGroup, SimRobot};
use robot_side::BaseReference;

fn omega(hz: f64) -> f64 {
    2.0 * std::f64::consts::PI * hz
}

/// Joint torques of one step, N m, saturated.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Torques {
    /// In the order of `model::LEG_JOINTS` (wheels at indices 3 and 7).
    pub leg_nm: [f64; N_LEG],
    pub arm_nm: [f64; N_ARM],
}

/// Sagittal/heading frame of the base.
#[derive(Debug, Clone, Copy)]
struct BaseFrame {
    forward: DVec3,
    lateral: DVec3,
    axle: DVec3,
    axle_velocity: DVec3,
    hip: DVec3,
    /// Lateral distance between the hips, m.
    hip_width_m: f64,
    /// Lateral distance between the wheel contacts, m.
    track_m: f64,
}

impl BaseFrame {
    fn new(model: &SimRobot, m: &Measurement) -> Self {
        let yaw = m.torso_rpy_rad[2];
        let forward = DVec3::new(yaw.cos(), yaw.sin(), 0.0);
        let lateral = DVec3::new(-yaw.sin(), yaw.cos(), 0.0);
        let wl = m.bodies[model.legs[0].wheel.child];
        let wr = m.bodies[model.legs[1].wheel.child];
        let hl = m.bodies[model.legs[0].hip.child].origin;
        let hr = m.bodies[model.legs[1].hip.child].origin;
        Self {
            forward,
            lateral,
            axle: (wl.com + wr.com) * 0.5,
            axle_velocity: (wl.velocity + wr.velocity) * 0.5,
            hip: (hl + hr) * 0.5,
            hip_width_m: (hl - hr).dot(lateral).abs().max(1e-3),
            track_m: (wl.com - wr.com).dot(lateral).abs().max(1e-3),
        }
    }
}

/// Model-derived quantities the loops need, refreshed with the LQR gains.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Inertias {
    /// Upper body (carried by the hips) and legs, kg.
    upper_mass_kg: f64,
    leg_mass_kg: f64,
    /// Upper body about the hip axis (pitch), kg m².
    pitch_kgm2: f64,
    /// Upper body about the longitudinal axis through the hips (roll), kg m².
    roll_kgm2: f64,
    /// Whole robot about the vertical through the axle, with the wheels' spin, kg m².
    yaw_kgm2: f64,
    /// One leg (thigh, shank, wheel) about its hip axis, kg m².
    leg_about_hip_kgm2: f64,
}

/// Diagnostics of the last step (for tests and logs).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Diagnostics {
    pub balance: BalanceState,
    pub balance_out: BalanceOutput,
    /// Measured axle-to-torso height, m.
    pub body_height_m: f64,
}

/// The onboard controllers.
#[derive(Debug, Clone)]
pub struct Onboard {
    balance: Balance,
    inertias: Inertias,
    pitch: (f64, f64),
    height: (f64, f64),
    roll: (f64, f64),
    abduction: (f64, f64),
    leg_sync: (f64, f64),
    yaw_omega: f64,
    leg_torque_max_nm: f64,
    wheel_torque_max_nm: f64,
    servos: [Servo; N_ARM],
    last: Diagnostics,
}

/// Pendulum parameters and loop inertias from the current posture.
fn mass_distribution(
    model: &SimRobot,
    m: &Measurement,
    f: &BaseFrame,
) -> (PendulumParams, Inertias) {
    let (mut mw, mut iw) = (0.0, 0.0);
    let (mut ml, mut cl) = (0.0, DVec3::ZERO);
    let (mut mb, mut cb) = (0.0, DVec3::ZERO);
    let mut yaw = 0.0;
    for (b, s) in model.bodies.iter().zip(&m.bodies) {
        match b.group {
            BodyGroup::Wheel => {
                mw += b.mass_kg;
                let axis = s.rotation * DVec3::Y;
                iw += axis.dot(s.inertia * axis);
            }
            BodyGroup::Leg => {
                ml += b.mass_kg;
                cl += s.com * b.mass_kg;
            }
            BodyGroup::Upper => {
                mb += b.mass_kg;
                cb += s.com * b.mass_kg;
            }
        }
        let d = s.com - f.axle;
        let horiz = d - DVec3::Z * d.z;
        yaw += DVec3::Z.dot(s.inertia * DVec3::Z) + b.mass_kg * horiz.length_squared();
    }
    let cl = cl / ml.max(1e-9);
    let cb = cb / mb.max(1e-9);
    let r = model.wheel_radius_m;
    yaw += iw * (f.track_m / (2.0 * r)).powi(2);

    // Sagittal axle-to-hip line.
    let d = f.hip - f.axle;
    let d = d - f.lateral * d.dot(f.lateral);
    let leg_length_m = d.length().max(1e-3);
    let e = d / leg_length_m;
    let sagittal = |v: DVec3| v - f.lateral * v.dot(f.lateral);
    let (mut il, mut pitch, mut roll, mut leg_hip) = (0.0, 0.0, 0.0, 0.0);
    for (b, s) in model.bodies.iter().zip(&m.bodies) {
        let about_y = f.lateral.dot(s.inertia * f.lateral);
        if b.group != BodyGroup::Upper {
            // Both legs about the (mean) hip axis; halved below.
            leg_hip += about_y + b.mass_kg * sagittal(s.com - f.hip).length_squared();
        }
        match b.group {
            BodyGroup::Leg => il += about_y + b.mass_kg * sagittal(s.com - cl).length_squared(),
            BodyGroup::Upper => {
                pitch += about_y + b.mass_kg * sagittal(s.com - f.hip).length_squared();
                let v = s.com - f.hip;
                let perp = v - f.forward * v.dot(f.forward);
                roll += f.forward.dot(s.inertia * f.forward) + b.mass_kg * perp.length_squared();
            }
            BodyGroup::Wheel => {}
        }
    }
    let params = PendulumParams {
        gravity_mps2: -GRAVITY.z,
        wheel_radius_m: r,
        wheel_mass_kg: mw,
        wheel_inertia_kgm2: iw,
        leg_mass_kg: ml,
        leg_com_m: (cl - f.axle).dot(e),
        leg_inertia_kgm2: il,
        upper_mass_kg: mb,
        upper_com_height_m: cb.z - f.hip.z,
        leg_length_m,
    };
    let inertias = Inertias {
        upper_mass_kg: mb,
        leg_mass_kg: ml,
        pitch_kgm2: pitch,
        roll_kgm2: roll,
        yaw_kgm2: yaw,
        leg_about_hip_kgm2: 0.5 * leg_hip,
    };
    (params, inertias)
}

impl Onboard {
    /// Builds the controllers for the robot in its current posture.
    pub fn new(cfg: &Config, model: &SimRobot, m: &Measurement) -> Result<Self, SimError> {
        let s = &cfg.sim;
        let frame = BaseFrame::new(model, m);
        let (params, inertias) = mass_distribution(model, m, &frame);
        let balance = Balance::new(
            &params,
            s.balance_q,
            s.balance_r,
            cfg.timing.dt_s,
            s.balance_gain_rate_hz,
            s.balance_position_error_max_m,
        )?;
        let pd = |hz: f64, zeta: f64| (omega(hz), zeta);
        Ok(Self {
            balance,
            inertias,
            pitch: pd(s.pitch_bandwidth_hz, s.pitch_damping_ratio),
            height: pd(s.height_bandwidth_hz, s.height_damping_ratio),
            roll: pd(s.roll_bandwidth_hz, s.roll_damping_ratio),
            abduction: pd(s.abduction_bandwidth_hz, s.abduction_damping_ratio),
            leg_sync: pd(s.leg_sync_bandwidth_hz, s.leg_sync_damping_ratio),
            yaw_omega: omega(s.yaw_bandwidth_hz),
            leg_torque_max_nm: s.leg_torque_max_nm,
            wheel_torque_max_nm: s.wheel_torque_max_nm,
            servos: std::array::from_fn(|i| Servo {
                omega_radps: omega(s.arm_bandwidth_hz[i]),
                damping_ratio: s.arm_damping_ratio,
                torque_max_nm: s.arm_torque_max_nm[i],
                viscous_nms: s.joint_damping_nms,
            }),
            last: Diagnostics::default(),
        })
    }

    /// The PiPER joint servos J1..J6.
    pub fn servos(&self) -> &[Servo; N_ARM] {
        &self.servos
    }

    /// The balance loop (gains, model).
    pub fn balance(&self) -> &Balance {
        &self.balance
    }

    /// Diagnostics of the last step.
    pub fn diagnostics(&self) -> &Diagnostics {
        &self.last
    }

    /// Clears the balance loop's speed-error integral.
    pub fn reset_speed_integral(&mut self) {
        self.balance.reset_integral();
    }

    /// One control step.
    pub fn step(
        &mut self,
        model: &SimRobot,
        m: &Measurement,
        base: &BaseReference,
        arm_ref: &[JointRef; N_ARM],
    ) -> Torques {
        let f = BaseFrame::new(model, m);
        if self.balance.refresh_due() {
            let (params, inertias) = mass_distribution(model, m, &f);
            self.balance.refresh(&params);
            self.inertias = inertias;
        }
        let mut out = Torques::default();

        // --- balance and yaw: wheel torques -------------------------------------------------
        let state = BalanceState {
            speed_mps: f.axle_velocity.dot(f.forward),
            lean_m: (m.com - f.axle).dot(f.forward),
            lean_rate_mps: (m.com_velocity - f.axle_velocity).dot(f.forward),
        };
        let bal = self
            .balance
            .step(&state, base.speed_mps, base.accel_mps2, base.jerk_mps3);
        let wheel_max = self.wheel_torque_max_nm;
        let total = bal.wheel_torque_nm.clamp(-2.0 * wheel_max, 2.0 * wheel_max);
        let yaw_rate = m.bodies[model.torso].angular_velocity.z;
        let yaw_moment = self.inertias.yaw_kgm2
            * (base.yaw_accel_radps2 + self.yaw_omega * (base.yaw_rate_radps - yaw_rate));
        // Balance has priority: the difference only uses the torque the sum leaves.
        let diff_max = 2.0 * (wheel_max - 0.5 * total.abs());
        let diff = (2.0 * model.wheel_radius_m * yaw_moment / f.track_m).clamp(-diff_max, diff_max);
        out.leg_nm[3] = (0.5 * (total - diff)).clamp(-wheel_max, wheel_max);
        out.leg_nm[7] = (0.5 * (total + diff)).clamp(-wheel_max, wheel_max);

        // --- torso pitch (hips), height and roll (leg forces) --------------------------------
        let torso = m.bodies[model.torso];
        let [roll, pitch, _] = m.torso_rpy_rad;
        let gyro = m.gyro_radps;
        let mut gravity_pitch = 0.0;
        let mut gravity_roll = 0.0;
        let mut inertial_pitch = 0.0;
        for (b, s) in model.bodies.iter().zip(&m.bodies) {
            if b.group == BodyGroup::Upper {
                let r = s.com - f.hip;
                let weight = GRAVITY * b.mass_kg;
                gravity_pitch += f.lateral.dot(r.cross(weight));
                gravity_roll += f.forward.dot(r.cross(weight));
                inertial_pitch += b.mass_kg * r.z;
            }
        }
        let (wp, zp) = self.pitch;
        let torso_pitch_torque =
            self.inertias.pitch_kgm2 * (-wp * wp * pitch - 2.0 * zp * wp * gyro.y) - gravity_pitch
                + inertial_pitch * base.accel_mps2;
        let (wr, zr) = self.roll;
        let roll_moment =
            self.inertias.roll_kgm2 * (-wr * wr * roll - 2.0 * zr * wr * gyro.x) - gravity_roll;
        let (wh, zh) = self.height;
        let height = (torso.origin - f.axle).z;
        let height_rate = m.torso_velocity.z - f.axle_velocity.z;
        let supported = self.inertias.upper_mass_kg + self.inertias.leg_mass_kg;
        let vertical = supported
            * (-GRAVITY.z
                + wh * wh * (base.height_m - height)
                + 2.0 * zh * wh * (base.height_rate_mps - height_rate));
        let vertical = vertical.max(0.0);

        let inv = torso.rotation.inverse();
        let to_torso = |p: DVec3| inv * (p - torso.origin);

        // Leg synchronisation: the virtual legs' angles in the torso frame (positive with the
        // wheel ahead of the hip) are kept equal by opposite hip torques.
        let leg_angle = |leg: &crate::world::Leg| -> (f64, f64) {
            let hip = m.bodies[leg.hip.child];
            let wheel = m.bodies[leg.wheel.child];
            let hip_v = hip.velocity + hip.angular_velocity.cross(hip.origin - hip.com);
            let d = inv * (wheel.origin - hip.origin);
            let dd = inv * (wheel.velocity - hip_v) - gyro.cross(d);
            let angle = d.x.atan2(-d.z);
            let rate = (-d.z * dd.x + d.x * dd.z) / (d.x * d.x + d.z * d.z).max(1e-9);
            (angle, rate)
        };
        let (al, rl) = leg_angle(&model.legs[0]);
        let (ar, rr) = leg_angle(&model.legs[1]);
        let (ws, zs) = self.leg_sync;
        let sync_torque =
            self.inertias.leg_about_hip_kgm2 * (ws * ws * (al - ar) + 2.0 * zs * ws * (rl - rr));
        let (wa, za) = self.abduction;
        let leg_max = self.leg_torque_max_nm;
        for (side, leg) in model.legs.iter().enumerate() {
            let sign = if side == 0 { 1.0 } else { -1.0 };
            let leg_vertical = 0.5 * vertical + sign * roll_moment / f.hip_width_m;
            let joints = [&leg.abduction, &leg.hip, &leg.knee];
            let pos_w: [DVec3; 3] = std::array::from_fn(|k| m.bodies[joints[k].child].origin);
            let axis_w: [DVec3; 3] =
                std::array::from_fn(|k| m.bodies[joints[k].child].rotation * joints[k].axis_child);
            let axle_w = m.bodies[leg.wheel.child].origin;
            // Gravity of this leg's links (wheel excluded: it stands on the ground itself) and
            // the abduction inertia.
            let mut grav = [0.0; 3];
            let mut abd_inertia = 0.0;
            for (k, j) in joints.iter().enumerate() {
                let start = j.child;
                let links = model
                    .bodies
                    .iter()
                    .zip(&m.bodies)
                    .enumerate()
                    .filter(|(i, _)| leg_chain_contains(leg, start, *i))
                    .map(|(_, (b, s))| LinkMass {
                        mass_kg: b.mass_kg,
                        com: s.com,
                        inertia: s.inertia,
                    });
                let (inertia, g) =
                    arm::joint_inertia_and_gravity(pos_w[k], axis_w[k], links, GRAVITY);
                grav[k] = g;
                if k == 0 {
                    abd_inertia = inertia;
                }
            }
            let pos_t = pos_w.map(to_torso);
            let axis_t = axis_w.map(|a| inv * a);
            let axle_t = to_torso(axle_w);
            let p = [axle_t.x - pos_t[1].x, axle_t.z - pos_t[1].z];
            let len = (p[0] * p[0] + p[1] * p[1]).sqrt().max(1e-3);
            let down = (-p[1] / len).max(0.2);
            // Positive hip torque swings the wheel backwards: the leg ahead gets +sync/2.
            let hip_torque = -0.5 * torso_pitch_torque + sign * 0.5 * sync_torque;
            // The foot force makes the hip deliver exactly `hip_torque` with the legs' gravity
            // compensated: tau = Jᵀ f + g.
            let f_foot = legs::virtual_leg_force(p, leg_vertical / down, hip_torque - grav[1]);
            let tau = legs::joint_torques(pos_t, axis_t, axle_t, f_foot);
            let qa = m.leg_q_rad[side * 4];
            let qda = m.leg_qd_radps[side * 4];
            let abd_pd = abd_inertia * (-wa * wa * qa - 2.0 * za * wa * qda);
            out.leg_nm[side * 4] = (tau[0] + grav[0] + abd_pd).clamp(-leg_max, leg_max);
            out.leg_nm[side * 4 + 1] = (tau[1] + grav[1]).clamp(-leg_max, leg_max);
            out.leg_nm[side * 4 + 2] = (tau[2] + grav[2]).clamp(-leg_max, leg_max);
        }

        // --- arm servos ----------------------------------------------------------------------
        for (i, (servo, reference)) in self.servos.iter().zip(arm_ref).enumerate() {
            let (inertia, g) = arm_joint_load(model, m, i);
            out.arm_nm[i] = servo.torque(reference, m.arm_q_rad[i], m.arm_qd_radps[i], inertia, g);
        }

        self.last = Diagnostics {
            balance: state,
            balance_out: bal,
            body_height_m: height,
        };
        out
    }
}

/// The inertia about arm joint `i`'s axis of the links it moves (the joints beyond locked) and
/// the torque that holds them against gravity, at the measured posture: what its servo's model
/// knows.
pub fn arm_joint_load(model: &SimRobot, m: &Measurement, i: usize) -> (f64, f64) {
    let j = &model.arm[i];
    let child = m.bodies[j.child];
    let axis = child.rotation * j.axis_child;
    let links = model.arm_subtree[i].iter().map(|&k| LinkMass {
        mass_kg: model.bodies[k].mass_kg,
        com: m.bodies[k].com,
        inertia: m.bodies[k].inertia,
    });
    arm::joint_inertia_and_gravity(child.origin, axis, links, GRAVITY)
}

/// Whether body `i` is moved by the leg joint whose child is `start` (thigh, shank, abduction
/// link chain; the wheel is excluded).
fn leg_chain_contains(leg: &crate::world::Leg, start: usize, i: usize) -> bool {
    let chain = [leg.abduction.child, leg.hip.child, leg.knee.child];
    match chain.iter().position(|&c| c == start) {
        Some(from) => chain[from..].contains(&i),
        None => false,
    }
}
