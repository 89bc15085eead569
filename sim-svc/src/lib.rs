//! Rapier simulation of the TITA-PiPER robot with its onboard low-level control.
//!
//! The library is pure logic: it takes the URDF text and the configuration, and is stepped by
//! its caller (the service loop, tests, benchmarks) on simulation time. No I/O, no clocks.
//!
//! * [`world`]: the Rapier world built from the URDF (multibody joints, ground, gravity).
//! * [`sensors`]: what the robot measures, and the [`shared_types::msg::RobotState`] it reports.
//! * [`contact`]: the arm touching the torso, a leg, a wheel or the ground.
//! * validation, the watchdog and the base reference shaping come from the `robot-side` crate,
//!   shared with every robot side; [`Simulator`] implements its `RobotSide` trait.
//! * [`dynamics`]: the mass matrix, bias forces and accelerations Rapier computes at a state.
//! * [`identify`]: least-squares identification of a discrete linear model, its eigenvalues.
//! * [`balance`] and [`lqr`]: the wheeled-inverted-pendulum LQR with gains solved from the model.
//! * [`legs`]: leg inverse kinematics and the virtual-leg force mapping.
//! * [`arm`]: the PiPER joint servos.
//! * [`gripper`]: the PiPER gripper's drive (two fingers, an opening, an effort, stalling).
//! * [`onboard`]: the onboard controllers put together (what the TITA MCU does).
//! * [`simulator`]: the façade, [`Simulator`].
//!
//! # The onboard control in one page
//!
//! Every step (`timing.dt_s`, 1 ms), before the physics:
//!
//! | loop | actuator | law | gains from |
//! |---|---|---|---|
//! | balance + speed | wheel torque sum | discrete LQR on `[∫(v - v_ref), v - v_ref, s - s_ff(a), ṡ]`, `s` = whole-body COM ahead of the axle, plus `T_ff(a)` | Riccati equation solved in code for the linearised 3-body sagittal model ([`balance`]), re-solved at `sim.balance_gain_rate_hz` (50 Hz) from the live mass distribution; weights `sim.balance_q`, `sim.balance_r` |
//! | yaw rate | wheel torque difference | `I_z (α_ref + ω (r_ref - r))` (gyro) | `I_z` of the whole robot about the axle's vertical (with the wheels' spin), `sim.yaw_bandwidth_hz` |
//! | torso level | hip-pitch torques (sum) | PD on IMU pitch + upper-body gravity and acceleration moments | upper-body pitch inertia about the hips, `sim.pitch_bandwidth_hz` |
//! | leg sync | hip-pitch torques (difference) | PD on the difference of the two virtual-leg angles | one leg's inertia about its hip, `sim.leg_sync_bandwidth_hz` |
//! | height | leg extension forces (sum) | PD on the axle-to-torso height + weight | supported mass, `sim.height_bandwidth_hz` |
//! | roll | leg extension forces (difference) | PD on IMU roll + lateral gravity moment | upper-body roll inertia, `sim.roll_bandwidth_hz` |
//! | hip abduction | abduction torques | PD to 0 + load moment | leg inertia about the abduction axis |
//! | arm J1..J6 | joint torques | PD + velocity/acceleration feed-forward + gravity | per-joint inertia and gravity from the links beyond, `sim.arm_bandwidth_hz` |
//! | gripper fingers | finger forces (Rapier's implicit joint motors) | spring and damper to a rate-limited reference, bounded by the commanded effort | each finger's mass, `sim.gripper_bandwidth_hz` |
//!
//! The leg forces and hip torques become hip/knee/abduction torques through the leg Jacobian
//! (`τ = Jᵀ f + g`, [`legs`]). Because the hips hold the torso level, the lean the pendulum needs
//! to accelerate (`≈ a h / g`) comes from the legs swinging the wheels fore and aft under it. All
//! torques are saturated at `sim.leg_torque_max_nm`, `sim.wheel_torque_max_nm`,
//! `sim.arm_torque_max_nm`; the wheel-torque difference only gets what the balance leaves.

pub mod arm;
pub mod balance;
pub mod contact;
pub mod dynamics;
pub mod error;
pub mod gripper;
pub mod identify;
pub mod legs;
pub mod lqr;
pub mod onboard;
pub mod sensors;
pub mod simulator;
pub mod world;

pub use error::SimError;
pub use robot_side::CommandRejection;
pub use simulator::Simulator;
