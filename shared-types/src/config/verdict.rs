//! `[verdict]`: what fails a `tita run` besides what always does.
//!
//! Always a failure: a fall, a rejected command, a watchdog hold, a planner silence beyond the
//! robot side's watchdog timeout, no solved cycle, a cycle that fell back to braking, a joint
//! outside its range, and an EE off its target once the plan has arrived there
//! (`steady_error_max_m`). The outcomes below are degraded but safe, and whether they fail a run is
//! the user's call: a regression test of a reachable task may want any of them to fail it; a
//! soak test on a loaded machine may not.

use serde::Deserialize;

/// `[verdict]`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VerdictConfig {
    /// Largest steady-state EE error per axis that passes, m: judged over the run's last
    /// steady-state window when the planned EE reached the target before that window began.
    pub steady_error_max_m: f64,
    /// Largest steady-state error of the tool's orientation that passes (a task with an
    /// orientation; about the axes its mask controls), rad: judged like `steady_error_max_m`.
    pub steady_orientation_error_max_rad: f64,
    /// Relaxed cycles (the hard EE task was infeasible; the best effort ran instead).
    pub relaxed_cycles_fail: bool,
    /// Cycles whose planner compute time exceeded the control period (timing depends on the
    /// machine; `tita jitter` judges it).
    pub deadline_misses_fail: bool,
    /// Robot states the planner did not answer (a late answer overtaken by a newer state).
    pub unanswered_cycles_fail: bool,
    /// A target out of reach (the planner drove to the closest reachable point).
    pub unreachable_target_fails: bool,
    /// Most frames and samples per second on the robot's interfaces that are not the robot's
    /// traffic (malformed, unknown, out-of-place CAN frames; rejected DDS samples), counted by
    /// the bridge over its run, that passes; more fails the run (any at all is reported).
    pub bad_traffic_per_s_max: f64,
}
