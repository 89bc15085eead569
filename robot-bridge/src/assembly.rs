//! One `RobotState` per control period from feedback that arrives at its own rates: the arm's
//! joint angles (~200 Hz over CAN), the base's joint states, IMU and odometry (500 / 500 /
//! 100 Hz over ROS 2). Each stream contributes its newest sample; its age goes into
//! `RobotState::feedback_age_s`, and an age beyond its limit flags
//! [`robot_flags::FEEDBACK_STALE`].
//!
//! Pure: plain data in (ages, not instants), no I/O, no clock.
//!
//! Where each field comes from:
//!
//! | field | source |
//! |---|---|
//! | `leg_q_rad`, `leg_qd_radps` | joint states, in the configured joint order |
//! | `arm_q_rad`, `arm_qd_radps` | arm joint feedback (model angles), the drivers' motor speeds |
//! | `torso_rpy_rad` | roll and pitch from the IMU orientation, yaw from the odometry's heading (the frame the position is in) |
//! | `torso_position_m` | x, y from the odometry; z = wheel radius + body height from the legs ([`crate::legs`]) |
//! | `torso_velocity_mps`, `torso_angular_velocity_radps` | odometry's body-frame twist and the IMU's rate, rotated into the world by the torso attitude |
//! | `imu_*` | the IMU as it reports them (torso frame, specific force) |
//! | `gripper_width_m`, `gripper_effort_nm`, `gripper_status` | the gripper's feedback (0x2A8: stroke, effort, its enabled and fault bits); stalled from [`robot_side::gripper::StallWatch`] |
//! | `gripper_target_width_m` | the gripper's last command (0x159) |
//! | `tcp_position_m` | the URDF's forward kinematics of the torso pose and the measured arm angles: the measured EE of the contract (`shared_types::contract`), computed as the planner computes it |

use nalgebra::{UnitQuaternion, Vector3};
use piper_can::arm::ArmFaults;
use piper_can::codec::{GripperFeedback, GripperStatus};
use shared_types::msg::{feedback_stream, gripper_flags, robot_flags, RobotState};
use shared_types::{N_ARM, N_LEG};
use tita_model::{Legs, RobotModel};
use tita_ros::feedback::{ImuSample, JointSample, OdometrySample};

/// The newest sample of a stream and how old it is, s. A stream never received carries its
/// default sample and the time since the bridge started.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aged<T> {
    pub value: T,
    pub age_s: f64,
}

/// What the arm reported, in the model's angles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmReading {
    pub q_rad: [f64; N_ARM],
    pub qd_radps: [f64; N_ARM],
    /// The arm state machine's latched faults.
    pub faults: ArmFaults,
    /// The gripper's newest feedback (0x2A8), if any came.
    pub gripper: Option<GripperFeedback>,
    /// The opening the gripper was last commanded to (0x159), m.
    pub gripper_target_width_m: Option<f64>,
    /// The gripper stalled on its way to that target.
    pub gripper_stalled: bool,
}

/// Everything one period's state is assembled from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Feeds {
    /// The robot side's clock, s.
    pub time_s: f64,
    pub arm: Aged<ArmReading>,
    pub base_joints: Aged<JointSample>,
    pub imu: Aged<ImuSample>,
    pub odometry: Aged<OdometrySample>,
    /// The base link's supervision latched a fault (stale feedback, left its ready mode,
    /// start-up timeout).
    pub base_fault: bool,
}

/// The oldest each stream may be, s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgeLimits {
    /// `bridge.arm.feedback_timeout_s`.
    pub arm_s: f64,
    /// `bridge.base.feedback_stale_s`.
    pub base_s: f64,
}

impl AgeLimits {
    /// The limit of each stream, by [`feedback_stream`] index.
    pub fn by_stream(&self) -> [f64; feedback_stream::COUNT] {
        let mut l = [self.base_s; feedback_stream::COUNT];
        l[feedback_stream::ARM_JOINTS] = self.arm_s;
        l
    }
}

/// The robot's geometry the assembly needs, from the URDF.
#[derive(Debug, Clone)]
pub struct Assembler {
    model: RobotModel,
    legs: Legs,
    limits: AgeLimits,
}

impl Feeds {
    /// The ages by [`feedback_stream`] index.
    pub fn ages_s(&self) -> [f64; feedback_stream::COUNT] {
        let mut a = [0.0; feedback_stream::COUNT];
        a[feedback_stream::ARM_JOINTS] = self.arm.age_s;
        a[feedback_stream::BASE_JOINTS] = self.base_joints.age_s;
        a[feedback_stream::IMU] = self.imu.age_s;
        a[feedback_stream::ODOMETRY] = self.odometry.age_s;
        a
    }
}

impl Assembler {
    pub fn new(model: RobotModel, legs: Legs, limits: AgeLimits) -> Self {
        Self {
            model,
            legs,
            limits,
        }
    }

    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    pub fn legs(&self) -> &Legs {
        &self.legs
    }

    pub fn limits(&self) -> &AgeLimits {
        &self.limits
    }

    /// The streams whose age exceeds its limit, as a bit set by [`feedback_stream`] index.
    pub fn stale_mask(&self, feeds: &Feeds) -> u32 {
        let limits = self.limits.by_stream();
        feeds
            .ages_s()
            .iter()
            .zip(limits)
            .enumerate()
            // A NaN age counts as stale.
            .filter(|(_, (age, limit))| age.is_nan() || **age > *limit)
            .fold(0, |m, (i, _)| m | 1 << i)
    }

    /// Torso height above flat ground from the legs and the IMU's roll and pitch, m.
    pub fn torso_height_m(&self, leg_q_rad: &[f64; N_LEG], roll_rad: f64, pitch_rad: f64) -> f64 {
        self.model.wheel_radius_m + self.legs.body_height_m(leg_q_rad, roll_rad, pitch_rad)
    }

    /// Writes the measured fields, the ages and the fault flags of `out` (header, time and
    /// the command counters excepted: the supervisor writes those). Other flags are untouched.
    pub fn assemble(&self, feeds: &Feeds, out: &mut RobotState) {
        let joints = &feeds.base_joints.value;
        let imu = &feeds.imu.value;
        let odom = &feeds.odometry.value;
        let arm = &feeds.arm.value;

        out.time_s = feeds.time_s;
        out.leg_q_rad = joints.position_rad;
        out.leg_qd_radps = joints.velocity_radps;
        out.arm_q_rad = arm.q_rad;
        out.arm_qd_radps = arm.qd_radps;
        out.gripper_target_width_m = arm.gripper_target_width_m.unwrap_or(0.0);
        out.gripper_status = 0;
        if let Some(g) = &arm.gripper {
            out.gripper_width_m = g.width_m();
            out.gripper_effort_nm = g.effort_nm();
            if g.status.0 & GripperStatus::ENABLED != 0 {
                out.gripper_status |= gripper_flags::ENABLED;
            }
            if g.status.0 & GripperStatus::FAULT_BITS != 0 {
                out.gripper_status |= gripper_flags::FAULT;
            }
            if arm.gripper_stalled {
                out.gripper_status |= gripper_flags::STALLED;
            }
        }

        let (roll, pitch, yaw) = (imu.roll_rad, imu.pitch_rad, odom.yaw_rad);
        out.torso_rpy_rad = [roll, pitch, yaw];
        out.torso_position_m = [
            odom.position_m[0],
            odom.position_m[1],
            self.torso_height_m(&joints.position_rad, roll, pitch),
        ];
        let attitude = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
        let v = attitude * Vector3::from(odom.linear_velocity_mps);
        out.torso_velocity_mps = [v.x, v.y, v.z];
        let w = attitude * Vector3::from(imu.angular_velocity_radps);
        out.torso_angular_velocity_radps = [w.x, w.y, w.z];
        out.imu_angular_velocity_radps = imu.angular_velocity_radps;
        out.imu_linear_acceleration_mps2 = imu.linear_acceleration_mps2;

        let tcp =
            self.model
                .tcp_pose_in_world(&out.torso_position_m, &out.torso_rpy_rad, &out.arm_q_rad);
        out.tcp_position_m = tcp.translation.vector.into();
        let q = tcp.rotation;
        out.tcp_orientation_xyzw = [q.i, q.j, q.k, q.w];

        out.feedback_age_s = feeds.ages_s();
        let mut flags = out.flags
            & !(robot_flags::ARM_FAULT | robot_flags::BASE_FAULT | robot_flags::FEEDBACK_STALE);
        if !arm.faults.is_empty() {
            flags |= robot_flags::ARM_FAULT;
        }
        if feeds.base_fault {
            flags |= robot_flags::BASE_FAULT;
        }
        if self.stale_mask(feeds) != 0 {
            flags |= robot_flags::FEEDBACK_STALE;
        }
        out.flags = flags;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tita_model::BUILTIN_URDF;
    use tita_ros::attitude::quaternion_from_roll_pitch_yaw;

    fn assembler() -> Assembler {
        Assembler::new(
            RobotModel::builtin().expect("model"),
            Legs::from_urdf_str(BUILTIN_URDF).expect("legs"),
            AgeLimits {
                arm_s: 0.1,
                base_s: 0.1,
            },
        )
    }

    const HOME: [f64; N_ARM] = [0.0, 1.2, -1.2, 0.0, 0.0, 0.0];

    fn feeds() -> Feeds {
        let fresh = 0.002;
        Feeds {
            time_s: 3.5,
            arm: Aged {
                value: ArmReading {
                    q_rad: HOME,
                    qd_radps: [0.1, 0.0, 0.0, 0.0, 0.0, 0.0],
                    faults: ArmFaults::NONE,
                    gripper: None,
                    gripper_target_width_m: None,
                    gripper_stalled: false,
                },
                age_s: fresh,
            },
            base_joints: Aged {
                value: JointSample {
                    position_rad: [0.0, 0.8, -1.6, 3.0, 0.0, 0.8, -1.6, -3.0],
                    velocity_radps: [0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 2.0],
                    ..JointSample::default()
                },
                age_s: fresh,
            },
            imu: Aged {
                value: ImuSample::default(),
                age_s: fresh,
            },
            odometry: Aged {
                value: OdometrySample {
                    position_m: [1.0, -0.5, 0.0],
                    linear_velocity_mps: [0.4, 0.0, 0.0],
                    ..OdometrySample::default()
                },
                age_s: 0.008,
            },
            base_fault: false,
        }
    }

    #[test]
    fn the_state_carries_each_streams_newest_value_and_age() {
        let a = assembler();
        let f = feeds();
        let mut s = RobotState::default();
        a.assemble(&f, &mut s);
        assert_eq!(s.time_s, 3.5);
        assert_eq!(s.leg_q_rad, f.base_joints.value.position_rad);
        assert_eq!(s.leg_qd_radps[3], 2.0);
        assert_eq!(s.arm_q_rad, HOME);
        assert_eq!(s.arm_qd_radps[0], 0.1);
        assert_eq!(s.feedback_age_s, [0.002, 0.002, 0.002, 0.008]);
        assert_eq!(s.flags, 0);
        // Standing on the nominal legs: the nominal torso height (README: 0.371 m).
        assert_eq!(&s.torso_position_m[..2], &[1.0, -0.5]);
        assert!(
            (s.torso_position_m[2] - 0.371).abs() < 1e-3,
            "{:?}",
            s.torso_position_m
        );
        assert_eq!(s.torso_velocity_mps, [0.4, 0.0, 0.0]);
    }

    #[test]
    fn the_measured_ee_is_the_urdf_kinematics_of_the_measured_pose() {
        let a = assembler();
        let mut f = feeds();
        f.imu.value.roll_rad = 0.01;
        f.imu.value.pitch_rad = -0.02;
        f.odometry.value.yaw_rad = 0.7;
        let mut s = RobotState::default();
        a.assemble(&f, &mut s);
        assert_eq!(s.torso_rpy_rad, [0.01, -0.02, 0.7]);
        let want = a
            .model()
            .tcp_in_world(&s.torso_position_m, &s.torso_rpy_rad, &s.arm_q_rad);
        assert_eq!(s.tcp_position_m, [want.x, want.y, want.z]);
        // Level, facing +x, at the origin: the home pose's tool is 0.557 m ahead and 0.930 m
        // up with the torso at the nominal height (README, "Robot model").
        let mut f = feeds();
        f.odometry.value.position_m = [0.0; 3];
        f.odometry.value.linear_velocity_mps = [0.0; 3];
        a.assemble(&f, &mut s);
        assert!(
            (s.tcp_position_m[0] - 0.557).abs() < 1e-3,
            "{:?}",
            s.tcp_position_m
        );
        assert!(
            (s.tcp_position_m[2] - 0.930).abs() < 1e-3,
            "{:?}",
            s.tcp_position_m
        );
    }

    #[test]
    fn velocities_are_rotated_into_the_world() {
        let a = assembler();
        let mut f = feeds();
        f.odometry.value.yaw_rad = std::f64::consts::FRAC_PI_2;
        f.imu.value.angular_velocity_radps = [0.0, 0.0, 0.3];
        let mut s = RobotState::default();
        a.assemble(&f, &mut s);
        // 0.4 m/s forward while facing +y.
        assert!(s.torso_velocity_mps[0].abs() < 1e-12);
        assert!((s.torso_velocity_mps[1] - 0.4).abs() < 1e-12);
        assert!((s.torso_angular_velocity_radps[2] - 0.3).abs() < 1e-12);
        // The IMU's own fields are passed as reported.
        assert_eq!(s.imu_angular_velocity_radps, [0.0, 0.0, 0.3]);
        assert_eq!(s.imu_linear_acceleration_mps2, [0.0, 0.0, 9.81]);
    }

    #[test]
    fn roll_and_pitch_come_from_the_imu_sample() {
        // The sample's roll and pitch are what tita-ros derived from its quaternion.
        let q = quaternion_from_roll_pitch_yaw(0.003, -0.002, 1.0);
        let [roll, pitch, _] = tita_ros::attitude::roll_pitch_yaw_rad(q).expect("unit");
        let a = assembler();
        let mut f = feeds();
        f.imu.value.orientation_xyzw = q;
        f.imu.value.roll_rad = roll;
        f.imu.value.pitch_rad = pitch;
        let mut s = RobotState::default();
        a.assemble(&f, &mut s);
        assert!((s.torso_rpy_rad[0] - 0.003).abs() < 1e-12);
        assert!((s.torso_rpy_rad[1] + 0.002).abs() < 1e-12);
    }

    #[test]
    fn an_age_beyond_its_limit_flags_stale_feedback() {
        let a = assembler();
        let mut s = RobotState {
            flags: robot_flags::WATCHDOG_HOLD,
            ..RobotState::default()
        };
        for (stream, set) in [
            (
                feedback_stream::ARM_JOINTS,
                (|f: &mut Feeds| f.arm.age_s = 0.15) as fn(&mut Feeds),
            ),
            (feedback_stream::BASE_JOINTS, |f| f.base_joints.age_s = 0.11),
            (feedback_stream::IMU, |f| f.imu.age_s = f64::NAN),
            (feedback_stream::ODOMETRY, |f| f.odometry.age_s = 5.0),
        ] {
            let mut f = feeds();
            set(&mut f);
            assert_eq!(a.stale_mask(&f), 1 << stream, "{stream}");
            a.assemble(&f, &mut s);
            assert_eq!(
                s.flags,
                robot_flags::FEEDBACK_STALE | robot_flags::WATCHDOG_HOLD,
                "{stream}"
            );
        }
        // At the limit is still fresh; fresh again clears the flag (other flags untouched).
        let mut f = feeds();
        f.arm.age_s = 0.1;
        a.assemble(&f, &mut s);
        assert_eq!(s.flags, robot_flags::WATCHDOG_HOLD);
    }

    #[test]
    fn arm_and_base_faults_are_flagged() {
        let a = assembler();
        let mut f = feeds();
        f.arm.value.faults = ArmFaults::COLLISION;
        let mut s = RobotState::default();
        a.assemble(&f, &mut s);
        assert_eq!(s.flags, robot_flags::ARM_FAULT);
        f.arm.value.faults = ArmFaults::NONE;
        f.base_fault = true;
        a.assemble(&f, &mut s);
        assert_eq!(s.flags, robot_flags::BASE_FAULT);
        assert_ne!(robot_flags::FAULTS & robot_flags::BASE_FAULT, 0);
    }

    /// The gripper's fields come from its feedback (0x2A8) and its last command: the opening,
    /// the effort, enabled and fault bits, the stall the bridge told.
    #[test]
    fn the_gripper_is_reported_from_its_feedback_and_its_command() {
        let a = assembler();
        let mut f = feeds();
        let mut s = RobotState::default();
        a.assemble(&f, &mut s);
        assert_eq!((s.gripper_status, s.gripper_target_width_m), (0, 0.0));
        f.arm.value.gripper = Some(GripperFeedback {
            stroke_um: 21_500,
            effort_mnm: -1_800,
            status: GripperStatus(GripperStatus::ENABLED | GripperStatus::ZEROED),
        });
        f.arm.value.gripper_target_width_m = Some(0.0);
        f.arm.value.gripper_stalled = true;
        a.assemble(&f, &mut s);
        assert!((s.gripper_width_m - 0.0215).abs() < 1e-12);
        assert!((s.gripper_effort_nm + 1.8).abs() < 1e-12);
        assert_eq!(s.gripper_target_width_m, 0.0);
        assert_eq!(
            s.gripper_status,
            gripper_flags::ENABLED | gripper_flags::STALLED
        );
        f.arm.value.gripper = f.arm.value.gripper.map(|g| GripperFeedback {
            status: GripperStatus(GripperStatus::SENSOR_FAULT),
            ..g
        });
        f.arm.value.gripper_stalled = false;
        a.assemble(&f, &mut s);
        assert_eq!(s.gripper_status, gripper_flags::FAULT);
    }
}
