//! What the robot can reach, and the closest reachable goal of a task.
//!
//! The wheeled base drives and turns anywhere on the floor, and arm J1 turns about the
//! vertical (the torso is held level), so every horizontal EE position is reachable; the height
//! is not. The EE height is the torso height plus an offset that depends on J2 and J3 only
//! (J4..J6 are held), so the reachable heights are one interval, found once from the URDF over
//! the configured torso-height range and the arm's joint ranges. Goals are kept a margin below
//! the highest (the stretched arm is near its singularity and limits) and above a configured
//! lowest height (the planner models neither the floor nor the robot's own legs).
//!
//! Beyond the paper: the paper's tasks are reachable. Toward an unreachable target the relaxed
//! EE task (a weighted cost on the EE rows) keeps pushing against the limits, and on a robot
//! whose base lags its references that push never settles (the base wanders while the arm sits
//! at its limits). Planning to the closest reachable point instead makes the best effort an
//! ordinary, feasible task that ends still; the status reports that the target was out of reach.

use nalgebra::Vector3;
use shared_types::NQ;
use tita_model::kinematics::{coord, WholeBodyKinematics};

use crate::qp::bounds::Interval;

/// The paper's reach experiment: the EE goes to world x = 2.0 m, z = 0.8 m (y of its start).
pub const PAPER_REACH_X_M: f64 = 2.0;
/// See [`PAPER_REACH_X_M`].
pub const PAPER_REACH_Z_M: f64 = 0.8;

/// The paper's reach target for an EE that starts at `start_ee_m`.
pub fn paper_reach_target(start_ee_m: [f64; 3]) -> [f64; 3] {
    [PAPER_REACH_X_M, start_ee_m[1], PAPER_REACH_Z_M]
}

/// Grid points per joint of the coarse search; each refinement searches around the best point
/// with the same count over a range shrunk by [`REFINE_SHRINK`].
const GRID: usize = 41;
const REFINEMENTS: usize = 3;
const REFINE_SHRINK: f64 = 0.1;

/// The EE heights the robot can reach, m, with a margin inside the extremes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReachableHeights {
    /// Lowest and highest EE height over the ranges (the floor bounds the lowest), m.
    pub extreme_m: Interval,
    /// The goal band: `extreme_m` shrunk by the margin at both ends, m.
    pub goal_m: Interval,
}

/// A task goal after projection onto what the robot can reach.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Goal {
    pub target_m: Vector3<f64>,
    /// The requested target lay outside the goal band (then `target_m` is the closest point in
    /// it).
    pub unreachable: bool,
}

impl ReachableHeights {
    /// Searches the EE height over torso heights in `height_m` and J2, J3 in `j2_rad`,
    /// `j3_rad`; the goal band keeps `margin_m` inside the extremes and is at least
    /// `min_goal_m` high.
    pub fn new(
        kin: &WholeBodyKinematics,
        height_m: Interval,
        j2_rad: Interval,
        j3_rad: Interval,
        margin_m: f64,
        min_goal_m: f64,
    ) -> Self {
        // The offset of the EE above the torso does not depend on the torso height.
        let offset = |j2: f64, j3: f64| {
            let mut q = [0.0; NQ];
            q[coord::J2] = j2;
            q[coord::J3] = j3;
            kin.ee_position(&q).z
        };
        let lowest = search(&offset, j2_rad, j3_rad, -1.0);
        let highest = search(&offset, j2_rad, j3_rad, 1.0);
        let extreme_m = Interval::new((height_m.lo + lowest).max(0.0), height_m.hi + highest);
        let lowest_goal = (extreme_m.lo + margin_m).max(min_goal_m);
        let goal_m = Interval::new(lowest_goal, (extreme_m.hi - margin_m).max(lowest_goal));
        Self { extreme_m, goal_m }
    }

    /// The closest goal in the band to `target_m` (the same horizontal position).
    pub fn project(&self, target_m: Vector3<f64>) -> Goal {
        let z = target_m.z.clamp(self.goal_m.lo, self.goal_m.hi);
        Goal {
            target_m: Vector3::new(target_m.x, target_m.y, z),
            unreachable: z != target_m.z,
        }
    }
}

/// The extreme of `sign * f` over the rectangle: a grid search refined around the best point
/// (`f` is smooth; the grid finds the right basin, the refinements its extreme to well below a
/// millimetre).
fn search(f: &impl Fn(f64, f64) -> f64, a: Interval, b: Interval, sign: f64) -> f64 {
    let (mut a_lo, mut a_hi, mut b_lo, mut b_hi) = (a.lo, a.hi, b.lo, b.hi);
    let mut best = (f64::NEG_INFINITY, a_lo, b_lo);
    for _ in 0..=REFINEMENTS {
        for i in 0..GRID {
            let x = a_lo + (a_hi - a_lo) * i as f64 / (GRID - 1) as f64;
            for k in 0..GRID {
                let y = b_lo + (b_hi - b_lo) * k as f64 / (GRID - 1) as f64;
                let v = sign * f(x, y);
                if v > best.0 {
                    best = (v, x, y);
                }
            }
        }
        let (half_a, half_b) = ((a_hi - a_lo) * REFINE_SHRINK, (b_hi - b_lo) * REFINE_SHRINK);
        a_lo = (best.1 - half_a).max(a.lo);
        a_hi = (best.1 + half_a).min(a.hi);
        b_lo = (best.2 - half_b).max(b.lo);
        b_hi = (best.2 + half_b).min(b.hi);
    }
    sign * best.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use tita_model::RobotModel;

    fn setup() -> (WholeBodyKinematics, Interval, Interval, Interval) {
        let model = RobotModel::builtin().expect("model");
        let (j2, j3) = (model.arm_ranges[1], model.arm_ranges[2]);
        (
            WholeBodyKinematics::new(model, [0.0; 3]),
            Interval::new(0.25, 0.45),
            Interval::new(j2.lower_rad, j2.upper_rad),
            Interval::new(j3.lower_rad, j3.upper_rad),
        )
    }

    fn reach() -> &'static (WholeBodyKinematics, ReachableHeights, [Interval; 3]) {
        static REACH: std::sync::OnceLock<(WholeBodyKinematics, ReachableHeights, [Interval; 3])> =
            std::sync::OnceLock::new();
        REACH.get_or_init(|| {
            let (kin, hr, j2r, j3r) = setup();
            let reach = ReachableHeights::new(&kin, hr, j2r, j3r, 0.03, 0.2);
            (kin, reach, [hr, j2r, j3r])
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]
        /// No configuration in the ranges reaches outside the extremes (sampled independently of
        /// the search, over the whole robot including yaw and J1).
        #[test]
        fn no_configuration_reaches_beyond_the_extremes(
            x in -2.0..2.0f64, y in -2.0..2.0f64, yaw in -3.2..3.2f64,
            h in 0.0..1.0f64, j1 in -2.6..2.6f64, j2 in 0.0..1.0f64, j3 in 0.0..1.0f64,
        ) {
            let (kin, reach, [hr, j2r, j3r]) = reach();
            let q = [
                x, y, hr.lo + h * (hr.hi - hr.lo), yaw, j1,
                j2r.lo + j2 * (j2r.hi - j2r.lo),
                j3r.lo + j3 * (j3r.hi - j3r.lo),
            ];
            let z = kin.ee_position(&q).z;
            prop_assert!(z <= reach.extreme_m.hi + 1e-9, "{z} above {:?}", reach.extreme_m);
            prop_assert!(z >= reach.extreme_m.lo - 1e-9 || reach.extreme_m.lo == 0.0);
        }
    }

    #[test]
    fn the_extremes_are_attained_and_the_band_keeps_its_margin() {
        let (kin, reach, [hr, j2r, j3r]) = reach();
        // A fine scan of the top torso height: its best is at most the extreme, and close to it.
        let mut top = f64::NEG_INFINITY;
        for i in 0..=200 {
            for k in 0..=200 {
                let mut q = [0.0; NQ];
                q[coord::Z] = hr.hi;
                q[coord::J2] = j2r.lo + (j2r.hi - j2r.lo) * i as f64 / 200.0;
                q[coord::J3] = j3r.lo + (j3r.hi - j3r.lo) * k as f64 / 200.0;
                top = top.max(kin.ee_position(&q).z);
            }
        }
        assert!(top <= reach.extreme_m.hi + 1e-9);
        assert!(
            reach.extreme_m.hi - top < 1e-3,
            "{top} vs {:?}",
            reach.extreme_m
        );
        assert!((reach.goal_m.hi - (reach.extreme_m.hi - 0.03)).abs() < 1e-12);
        assert_eq!(reach.goal_m.lo, 0.2);

        let inside = Vector3::new(1.0, -0.5, 0.8);
        assert_eq!(
            reach.project(inside),
            Goal {
                target_m: inside,
                unreachable: false
            }
        );
        let high = reach.project(Vector3::new(1.0, -0.5, 3.0));
        assert!(high.unreachable);
        assert_eq!(high.target_m, Vector3::new(1.0, -0.5, reach.goal_m.hi));
        let low = reach.project(Vector3::new(1.0, -0.5, -1.0));
        assert!(low.unreachable && low.target_m.z == reach.goal_m.lo);
    }
}
