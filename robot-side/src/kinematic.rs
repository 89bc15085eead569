//! [`KinematicRobot`]: a robot side without dynamics, for tests of the planner node and of the
//! driver: it validates commands like every robot side and then is exactly where they put it.

use shared_types::contract::{CommandLimits, CommandRejection};
use shared_types::msg::{RobotState, WholeBodyCommand};
use shared_types::NQ;

use crate::side::RobotSide;
use crate::supervisor::{Directive, Supervisor};

/// A robot side that follows every accepted command exactly: the torso and the arm are where
/// the command's references put them one period later (no dynamics, no lag). It validates
/// commands as every robot side does ([`robot_side::Supervisor`]), so tests of the planner
/// node see the same acceptance rules as the simulator and the bridge.
#[derive(Debug, Clone)]
pub struct KinematicRobot {
    supervisor: Supervisor,
    state: RobotState,
    dt_s: f64,
    periods: u64,
}

impl KinematicRobot {
    /// Standing at `q` (torso at rest, the arm's J4..J6 at `hold_j456_rad`).
    pub fn new(
        limits: CommandLimits,
        watchdog_timeout_s: f64,
        q: [f64; NQ],
        hold_j456_rad: [f64; 3],
        wheel_radius_m: f64,
        dt_s: f64,
    ) -> Self {
        let state = RobotState {
            torso_position_m: [q[0], q[1], q[2]],
            torso_rpy_rad: [0.0, 0.0, q[3]],
            arm_q_rad: [
                q[4],
                q[5],
                q[6],
                hold_j456_rad[0],
                hold_j456_rad[1],
                hold_j456_rad[2],
            ],
            ..RobotState::default()
        };
        let standing = WholeBodyCommand {
            q,
            body_height_m: q[2] - wheel_radius_m,
            arm_q_rad: state.arm_q_rad,
            ..WholeBodyCommand::default()
        };
        Self {
            supervisor: Supervisor::new(limits, watchdog_timeout_s, dt_s, standing),
            state,
            dt_s,
            periods: 0,
        }
    }

    pub fn supervisor(&self) -> &Supervisor {
        &self.supervisor
    }
}

impl RobotSide for KinematicRobot {
    type Error = std::convert::Infallible;

    fn time_s(&self) -> f64 {
        self.periods as f64 * self.dt_s
    }

    fn offer(&mut self, cmd: &WholeBodyCommand) -> Result<(), CommandRejection> {
        let now_s = self.time_s();
        self.supervisor.offer(cmd, now_s)
    }

    fn advance(&mut self) -> Result<(), Self::Error> {
        let now_s = self.time_s();
        if let Directive::Track(c) = self.supervisor.update(now_s) {
            let s = &mut self.state;
            s.torso_position_m = [c.q[0], c.q[1], c.q[2]];
            s.torso_rpy_rad = [0.0, 0.0, c.q[3]];
            s.torso_velocity_mps = [c.qd[0], c.qd[1], c.qd[2]];
            s.torso_angular_velocity_radps = [0.0, 0.0, c.qd[3]];
            s.arm_q_rad = c.arm_q_rad;
            s.arm_qd_radps = c.arm_qd_radps;
        } else {
            self.state.torso_velocity_mps = [0.0; 3];
            self.state.torso_angular_velocity_radps = [0.0; 3];
            self.state.arm_qd_radps = [0.0; shared_types::N_ARM];
        }
        self.periods += 1;
        Ok(())
    }

    fn fill_state(&self, out: &mut RobotState) {
        let header = out.header;
        *out = self.state;
        out.header = header;
        out.time_s = self.time_s();
        self.supervisor.fill(out);
    }

    fn note_unanswered(&mut self) {
        self.supervisor.note_unanswered();
    }
}
