//! One control cycle as seen from outside both services, how it is built from a robot state and
//! the planner's answer, and a bounded subset of the cycles for a figure: what `tita run` writes
//! as it goes and `tita plot` rebuilds from a recording.

use nalgebra::{Quaternion, UnitQuaternion};
use planner_svc::orientation::{orientation_error, OrientationMask};
use shared_types::msg::{robot_flags, CycleMode, PlannerStatus, RobotState};
use tita_model::JointRange;

/// Points kept for the plot (between half and all of them whatever the duration).
pub const PLOT_POINTS: usize = 16_384;

/// How far past a joint range the simulated joint may go before it counts as a violation, rad
/// (joint-limit contacts in the simulator are stiff but not rigid).
const JOINT_RANGE_TOL_RAD: f64 = 0.01;

/// One control cycle as seen from outside both services: a robot state and, when the planner
/// answered it, the command and status of that answer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleRecord {
    /// Robot clock, s.
    pub time_s: f64,
    /// The planner answered this state (a command and a status for it were seen). When it did
    /// not (a stall, a late answer overtaken by a newer one), the planner's fields are NaN.
    pub answered: bool,
    /// Desired EE position of the planner's trajectory, m.
    pub ee_desired_m: [f64; 3],
    /// The target of the task the planner ran (NaN when unanswered): what the EE is judged
    /// against, whichever task it was (live tasks, a scenario's steps), m.
    pub task_target_m: [f64; 3],
    /// Measured tool centre point, m.
    pub ee_actual_m: [f64; 3],
    /// Torso position in the world, m.
    pub torso_position_m: [f64; 3],
    /// Forward speed the planner commanded, m/s.
    pub forward_speed_planned_mps: f64,
    /// Measured forward speed along the torso heading, m/s.
    pub forward_speed_measured_mps: f64,
    /// Measured lateral speed (across the heading), m/s.
    pub lateral_speed_mps: f64,
    pub pitch_rad: f64,
    pub roll_rad: f64,
    /// Planner cycle compute time, µs.
    pub compute_us: f64,
    pub mode: CycleMode,
    /// Progress along the planner's EE trajectory, 0 to 1 (NaN when unanswered): 1 once the
    /// planned EE is at the end of its trajectory, the task's goal.
    pub progress: f64,
    /// Any joint outside its range in this cycle's state.
    pub joint_limit_violation: bool,
    /// The robot side reported a fall.
    pub fallen: bool,
    /// The fault bits of the state (`robot_flags::ARM_FAULT`, `BASE_FAULT`,
    /// `FEEDBACK_STALE`): the robot side is not following commands.
    pub faults: u32,
    /// `RobotState::arm_contact`: which arm link touched what (0: nothing).
    pub arm_contact: u32,
    /// The measured tool orientation's error against the planner's orientation reference of
    /// this cycle, about the axes the task's mask controls (NaN without an orientation task or
    /// an answer), rad.
    pub orientation_tracking_error_rad: f64,
    /// ... and against the task's orientation (NaN likewise), rad.
    pub orientation_error_rad: f64,
    /// The gripper's opening as the robot side measured it, m.
    pub gripper_width_m: f64,
}

impl CycleRecord {
    /// A cycle that holds nothing (NaN signals, not answered): where a run has no cycle.
    pub fn none() -> Self {
        Self {
            time_s: 0.0,
            answered: false,
            ee_desired_m: [f64::NAN; 3],
            task_target_m: [f64::NAN; 3],
            ee_actual_m: [f64::NAN; 3],
            torso_position_m: [f64::NAN; 3],
            forward_speed_planned_mps: f64::NAN,
            forward_speed_measured_mps: f64::NAN,
            lateral_speed_mps: f64::NAN,
            pitch_rad: f64::NAN,
            roll_rad: f64::NAN,
            compute_us: f64::NAN,
            mode: CycleMode::Idle,
            progress: f64::NAN,
            joint_limit_violation: false,
            fallen: false,
            faults: 0,
            arm_contact: 0,
            gripper_width_m: f64::NAN,
            orientation_tracking_error_rad: f64::NAN,
            orientation_error_rad: f64::NAN,
        }
    }
}

/// The error of the measured tool orientation `measured_xyzw` against `desired_xyzw` about the
/// axes of `mask_bits` (`Task::orientation_mask`), rad; NaN when there is no orientation to
/// judge (mask 0, a zero quaternion) or a quaternion is not finite.
pub fn orientation_error_rad(
    measured_xyzw: [f64; 4],
    desired_xyzw: [f64; 4],
    mask_bits: u32,
) -> f64 {
    let mask = u8::try_from(mask_bits)
        .ok()
        .and_then(OrientationMask::from_bits)
        .filter(|m| *m != OrientationMask::NONE);
    let rotation = |[x, y, z, w]: [f64; 4]| {
        let q = Quaternion::new(w, x, y, z);
        (q.norm() > 0.5 && q.coords.iter().all(|v| v.is_finite()))
            .then(|| UnitQuaternion::new_normalize(q).to_rotation_matrix())
    };
    match (mask, rotation(measured_xyzw), rotation(desired_xyzw)) {
        (Some(mask), Some(m), Some(d)) => orientation_error(&m, &d, mask).norm(),
        _ => f64::NAN,
    }
}

/// The record of one state and, when the planner answered it, of that answer.
pub fn record(
    state: &RobotState,
    status: Option<&PlannerStatus>,
    forward_speed_planned_mps: f64,
    leg_ranges: &[(usize, JointRange)],
    arm_ranges: &[(usize, JointRange)],
) -> CycleRecord {
    let yaw = state.torso_rpy_rad[2];
    let (s, c) = yaw.sin_cos();
    let [vx, vy, _] = state.torso_velocity_mps;
    let outside = |q: f64, r: &JointRange| {
        q < r.lower_rad - JOINT_RANGE_TOL_RAD || q > r.upper_rad + JOINT_RANGE_TOL_RAD
    };
    let violation = leg_ranges
        .iter()
        .any(|(i, r)| outside(state.leg_q_rad[*i], r))
        || arm_ranges
            .iter()
            .any(|(i, r)| outside(state.arm_q_rad[*i], r));
    CycleRecord {
        time_s: state.time_s,
        answered: status.is_some(),
        ee_desired_m: status.map_or([f64::NAN; 3], |s| s.ee_desired_m),
        task_target_m: status.map_or([f64::NAN; 3], |s| s.task_target_m),
        ee_actual_m: state.tcp_position_m,
        torso_position_m: state.torso_position_m,
        forward_speed_planned_mps,
        forward_speed_measured_mps: c * vx + s * vy,
        lateral_speed_mps: -s * vx + c * vy,
        pitch_rad: state.torso_rpy_rad[1],
        roll_rad: state.torso_rpy_rad[0],
        compute_us: status.map_or(f64::NAN, |s| s.compute_ns as f64 / 1000.0),
        mode: status
            .and_then(|s| CycleMode::from_u32(s.mode_used))
            .unwrap_or(CycleMode::Idle),
        progress: status.map_or(f64::NAN, |s| s.progress),
        joint_limit_violation: violation,
        fallen: state.flags & robot_flags::FALLEN != 0,
        faults: state.flags & robot_flags::FAULTS & !robot_flags::FALLEN,
        arm_contact: state.arm_contact,
        gripper_width_m: state.gripper_width_m,
        orientation_tracking_error_rad: status.map_or(f64::NAN, |s| {
            orientation_error_rad(
                state.tcp_orientation_xyzw,
                s.ee_desired_orientation_xyzw,
                s.task_orientation_mask,
            )
        }),
        orientation_error_rad: status.map_or(f64::NAN, |s| {
            orientation_error_rad(
                state.tcp_orientation_xyzw,
                s.task_orientation_xyzw,
                s.task_orientation_mask,
            )
        }),
    }
}

/// A bounded, evenly spaced subset of the records for the plot: every `stride`-th record; when
/// full, every other one is dropped and the stride doubles. A plot of any duration keeps
/// between `capacity / 2` and `capacity` points.
#[derive(Debug, Clone)]
pub struct Decimated<T = CycleRecord> {
    points: Vec<T>,
    stride: u64,
    seen: u64,
}

impl<T: Copy> Decimated<T> {
    /// At most `capacity` (at least 2) points.
    pub fn new(capacity: usize) -> Self {
        Self {
            points: Vec::with_capacity(capacity.max(2)),
            stride: 1,
            seen: 0,
        }
    }

    pub fn push(&mut self, r: &T) {
        if self.seen.is_multiple_of(self.stride) {
            if self.points.len() == self.points.capacity() {
                let mut k = 0;
                self.points.retain(|_| {
                    k += 1;
                    k % 2 == 1
                });
                self.stride *= 2;
            }
            if self.seen.is_multiple_of(self.stride) {
                self.points.push(*r);
            }
        }
        self.seen += 1;
    }

    pub fn points(&self) -> &[T] {
        &self.points
    }

    /// Records offered so far.
    pub fn seen(&self) -> u64 {
        self.seen
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The error about the mask's axes: a tool turned 0.01 rad about its own z axis (its roll)
    /// is off by that with the whole orientation asked for, on target with the roll free; no
    /// orientation (mask 0, a zero quaternion) is NaN.
    #[test]
    fn the_orientation_error_counts_the_masked_axes_only() {
        let down = [1.0, 0.0, 0.0, 0.0];
        let (s, c) = 0.005f64.sin_cos();
        // Down, then rolled about the tool's z: q_down * q_z(0.01).
        let rolled = [c, -s, 0.0, 0.0];
        let all = orientation_error_rad(rolled, down, 7);
        assert!((all - 0.01).abs() < 1e-9, "{all}");
        assert!(orientation_error_rad(rolled, down, 3) < 1e-9);
        assert!(orientation_error_rad(rolled, down, 0).is_nan());
        assert!(orientation_error_rad(rolled, [0.0; 4], 7).is_nan());
        assert!(orientation_error_rad([f64::NAN, 0.0, 0.0, 1.0], down, 7).is_nan());
    }

    pub(crate) fn record(t: f64, ee: [f64; 3], des: [f64; 3]) -> CycleRecord {
        CycleRecord {
            time_s: t,
            answered: true,
            ee_desired_m: des,
            task_target_m: [f64::NAN; 3],
            ee_actual_m: ee,
            torso_position_m: [t * 0.1, 0.0, 0.37],
            forward_speed_planned_mps: 0.1,
            forward_speed_measured_mps: 0.1 + 0.01 * t,
            lateral_speed_mps: 0.0,
            pitch_rad: if t < 0.2 { 0.5 } else { 0.001 },
            roll_rad: -0.002,
            compute_us: 40.0 + t,
            mode: if t < 1.0 {
                CycleMode::Hard
            } else {
                CycleMode::Relaxed
            },
            progress: 1.0,
            joint_limit_violation: false,
            fallen: false,
            faults: 0,
            arm_contact: 0,
            gripper_width_m: f64::NAN,
            orientation_tracking_error_rad: f64::NAN,
            orientation_error_rad: f64::NAN,
        }
    }

    #[test]
    fn decimation_keeps_evenly_spaced_points_within_capacity() {
        let mut d = Decimated::new(100);
        for k in 0..100_000 {
            d.push(&record(k as f64, [0.0; 3], [0.0; 3]));
            assert!(d.points().len() <= 100);
        }
        let p = d.points();
        assert!(p.len() >= 50, "{}", p.len());
        assert_eq!(p[0].time_s, 0.0);
        let step = p[1].time_s - p[0].time_s;
        assert!(step.is_sign_positive() && step.fract() == 0.0);
        assert!(p.windows(2).all(|w| w[1].time_s - w[0].time_s == step));
        // The last point is within one stride of the end.
        assert!(99_999.0 - p[p.len() - 1].time_s < step);
        assert_eq!(d.seen(), 100_000);
    }
}
