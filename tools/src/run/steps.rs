//! A run's steps: the scenario file of `tita run scenario FILE.toml`, the tasks each step sends
//! and each step's report.
//!
//! A file is an ordered list of `[[step]]` tables, each with exactly one of:
//!
//! * `reach = { target = [x, y, z], orientation = [r, p, y], orientation_mask, duration_s, mode,
//!   tolerance_m, timeout_s }`: the EE to a target (only `target` is required), the tool turned
//!   to an orientation (roll, pitch, yaw in the world, rad; `orientation_mask` `all`, `point` or
//!   tool axes like `xy`; the whole arm's problem only);
//! * `hold = { seconds = S }`: the EE held where it is;
//! * `home = { duration_s, tolerance_m, timeout_s }`: the EE back to where the run started;
//! * `waypoints = { points = [[x, y, z], ...], speed_mps, tolerance_m, timeout_s }`: through each
//!   point in turn at a mean EE speed, coming to rest at each;
//! * `grip = { width_m, effort_nm, tolerance_m, timeout_s }`: the gripper to an opening (m) with
//!   at most an effort (N m, the PiPER's unit; default 2.5), the EE held where it is; done at
//!   the opening or once the fingers stall closing (grasped); stalled opening (blocked) fails.
//!
//! Each step becomes one task (a waypoint one per point); all are queued at the start, so the
//! planner starts each at the cycle its predecessor ends and a lockstep run is reproducible. A
//! step is done when its task has settled (within its tolerance and at rest; a hold: its time
//! held), failed when one was rejected or timed out.

use std::path::Path;

use anyhow::{bail, Context, Result};
use planner_svc::lifecycle::QUEUE_CAPACITY;
use recorder::tasks::TaskRecord;
use serde::{Deserialize, Serialize};
use shared_types::config::Config;
use shared_types::msg::{
    task_options, Task, TaskKind, TaskMode, TaskReason, TaskState, GRIPPER_EFFORT_MAX_NM,
};

use crate::task::orientation::{parse_mask, TaskOrientation};

/// One step of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// `reach`, `hold`, `home` or `waypoints`.
    pub kind: &'static str,
    /// Its tasks, in order (ids assigned by [`assign_tasks`]).
    pub tasks: Vec<Task>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct StepEntry {
    reach: Option<ReachStep>,
    hold: Option<HoldStep>,
    home: Option<HomeStep>,
    waypoints: Option<WaypointsStep>,
    grip: Option<GripStep>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ReachStep {
    target: [f64; 3],
    /// The tool's orientation, roll, pitch, yaw in the world, rad.
    orientation: Option<[f64; 3]>,
    /// Which of its rotations count (`all`, `point`, tool axes like `xy`; default all).
    orientation_mask: Option<String>,
    #[serde(default)]
    duration_s: f64,
    mode: Option<String>,
    tolerance_m: Option<f64>,
    #[serde(default)]
    timeout_s: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct HoldStep {
    seconds: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct HomeStep {
    #[serde(default)]
    duration_s: f64,
    tolerance_m: Option<f64>,
    #[serde(default)]
    timeout_s: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct GripStep {
    width_m: f64,
    effort_nm: Option<f64>,
    tolerance_m: Option<f64>,
    #[serde(default)]
    timeout_s: f64,
}

/// A grip's effort when its step names none: half the PiPER's, N m.
pub const DEFAULT_GRIP_EFFORT_NM: f64 = 2.5;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WaypointsStep {
    points: Vec<[f64; 3]>,
    speed_mps: f64,
    tolerance_m: Option<f64>,
    #[serde(default)]
    timeout_s: f64,
}

/// Where the EE starts and what a step may ask for.
#[derive(Debug, Clone, Copy)]
pub struct StepLimits {
    /// The EE at the run's start (the `home` step's goal), m.
    pub home_m: [f64; 3],
    /// `task.max_target_distance_m`: from one step's target to the next's, m.
    pub max_target_distance_m: f64,
    /// The mode of a step that names none.
    pub mode: TaskMode,
    /// The gripper's widest opening (the URDF's fingers), m.
    pub gripper_stroke_m: f64,
}

/// A grip's opening within `stroke_m` and its effort within the PiPER's range; an error names
/// `width_key` or `effort_key`.
pub fn check_grip_values(
    width_key: &str,
    effort_key: &str,
    stroke_m: f64,
    width_m: f64,
    effort_nm: f64,
) -> Result<()> {
    if !(width_m.is_finite() && (0.0..=stroke_m).contains(&width_m)) {
        bail!("{width_key} = {width_m} must be an opening in [0, {stroke_m}] m");
    }
    if !(effort_nm.is_finite() && effort_nm > 0.0 && effort_nm <= GRIPPER_EFFORT_MAX_NM) {
        bail!("{effort_key} = {effort_nm} must be an effort in (0, {GRIPPER_EFFORT_MAX_NM}] N m");
    }
    Ok(())
}

/// [`check_grip_values`] against the configured robot's gripper.
pub fn check_grip(
    width_key: &str,
    effort_key: &str,
    cfg: &Config,
    width_m: f64,
    effort_nm: f64,
) -> Result<()> {
    let urdf = tita_model::urdf_text(cfg.model.urdf_path())?;
    let stroke_m = tita_model::RobotModel::from_urdf_str(&urdf)?.gripper_stroke_m;
    check_grip_values(width_key, effort_key, stroke_m, width_m, effort_nm)
}

/// Reads a scenario file; an error names the step (from 1) and the key.
pub fn load(path: &Path, limits: &StepLimits) -> Result<Vec<Step>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading the scenario {}", path.display()))?;
    parse(&text, limits).with_context(|| format!("scenario {}", path.display()))
}

/// Parses a scenario's text (see the module docs).
pub fn parse(text: &str, limits: &StepLimits) -> Result<Vec<Step>> {
    let doc: toml::Table = text.parse().context("not valid TOML")?;
    if let Some(k) = doc.keys().find(|k| *k != "step") {
        bail!("unknown key `{k}` (a scenario holds `[[step]]` tables only)");
    }
    let entries = match doc.get("step") {
        Some(toml::Value::Array(a)) if !a.is_empty() => a,
        Some(_) => bail!("`step` must be a non-empty array of tables (`[[step]]`)"),
        None => bail!("no `[[step]]`: a scenario needs at least one step"),
    };
    let mut steps = Vec::new();
    let mut from = limits.home_m;
    for (i, value) in entries.iter().enumerate() {
        let n = i + 1;
        let entry: StepEntry = value
            .clone()
            .try_into()
            .with_context(|| format!("step {n}"))?;
        let step = step(entry, limits, &mut from).with_context(|| format!("step {n}"))?;
        steps.push(step);
    }
    let tasks: usize = steps.iter().map(|s| s.tasks.len()).sum();
    if tasks > QUEUE_CAPACITY {
        bail!(
            "{tasks} tasks (a waypoint is one): a scenario holds at most {QUEUE_CAPACITY}, the \
             planner's queue"
        );
    }
    Ok(steps)
}

fn step(entry: StepEntry, limits: &StepLimits, from: &mut [f64; 3]) -> Result<Step> {
    let StepEntry {
        reach,
        hold,
        home,
        waypoints,
        grip,
    } = entry;
    let given = [
        reach.is_some(),
        hold.is_some(),
        home.is_some(),
        waypoints.is_some(),
        grip.is_some(),
    ];
    if given.iter().filter(|g| **g).count() != 1 {
        bail!("needs exactly one of `reach`, `hold`, `home`, `waypoints`, `grip`");
    }
    let reach_task = |key: &str,
                      target: [f64; 3],
                      duration_s: f64,
                      mode: TaskMode,
                      tolerance_m: Option<f64>,
                      timeout_s: f64,
                      from: &mut [f64; 3]|
     -> Result<Task> {
        finite_point(&format!("{key}.target"), target)?;
        non_negative(&format!("{key}.duration_s"), duration_s)?;
        non_negative(&format!("{key}.timeout_s"), timeout_s)?;
        positive_tolerance(key, tolerance_m)?;
        let d = distance(*from, target);
        if d > limits.max_target_distance_m {
            bail!(
                "{key}.target {target:?} is {d:.3} m from the step before it, beyond \
                 task.max_target_distance_m = {} m",
                limits.max_target_distance_m
            );
        }
        *from = target;
        Ok(Task {
            target_m: target,
            duration_s,
            kind: TaskKind::Reach as u32,
            mode: mode as u32,
            tolerance_m: tolerance_m.unwrap_or(0.0),
            timeout_s,
            ..Task::default()
        })
    };
    if let Some(r) = reach {
        let mode = match r.mode.as_deref() {
            None => limits.mode,
            Some("auto") => TaskMode::Auto,
            Some("hard") => TaskMode::Hard,
            Some("soft") => TaskMode::Soft,
            Some(m) => bail!("reach.mode {m:?} is not one of auto, hard, soft"),
        };
        let mut t = reach_task(
            "reach",
            r.target,
            r.duration_s,
            mode,
            r.tolerance_m,
            r.timeout_s,
            from,
        )?;
        match (r.orientation, r.orientation_mask.as_deref()) {
            (Some(rpy), mask) => {
                if let Some(v) = rpy.iter().find(|v| !v.is_finite()) {
                    bail!("reach.orientation holds {v}, not a finite angle");
                }
                let mask = mask.map_or(Ok(0b111), |m| parse_mask(m, "reach.orientation_mask"))?;
                TaskOrientation::from_rpy(rpy, mask).apply(&mut t);
            }
            (None, Some(_)) => bail!("reach.orientation_mask needs reach.orientation"),
            (None, None) => {}
        }
        return Ok(Step {
            kind: "reach",
            tasks: vec![t],
        });
    }
    if let Some(h) = hold {
        if !(h.seconds.is_finite() && h.seconds > 0.0) {
            bail!("hold.seconds = {} must be a positive time, s", h.seconds);
        }
        return Ok(Step {
            kind: "hold",
            tasks: vec![Task {
                kind: TaskKind::Stand as u32,
                mode: limits.mode as u32,
                hold_s: h.seconds,
                ..Task::default()
            }],
        });
    }
    if let Some(g) = grip {
        let effort_nm = g.effort_nm.unwrap_or(DEFAULT_GRIP_EFFORT_NM);
        check_grip_values(
            "grip.width_m",
            "grip.effort_nm",
            limits.gripper_stroke_m,
            g.width_m,
            effort_nm,
        )?;
        non_negative("grip.timeout_s", g.timeout_s)?;
        positive_tolerance("grip", g.tolerance_m)?;
        return Ok(Step {
            kind: "grip",
            tasks: vec![Task {
                kind: TaskKind::Grip as u32,
                mode: limits.mode as u32,
                gripper_width_m: g.width_m,
                gripper_effort_nm: effort_nm,
                tolerance_m: g.tolerance_m.unwrap_or(0.0),
                timeout_s: g.timeout_s,
                ..Task::default()
            }],
        });
    }
    if let Some(h) = home {
        let t = reach_task(
            "home",
            limits.home_m,
            h.duration_s,
            limits.mode,
            h.tolerance_m,
            h.timeout_s,
            from,
        )?;
        return Ok(Step {
            kind: "home",
            tasks: vec![t],
        });
    }
    let w = waypoints.context("a step")?;
    if w.points.is_empty() {
        bail!("waypoints.points is empty");
    }
    if !(w.speed_mps.is_finite() && w.speed_mps > 0.0) {
        bail!(
            "waypoints.speed_mps = {} must be a positive speed, m/s",
            w.speed_mps
        );
    }
    let mut tasks = Vec::new();
    for (k, p) in w.points.iter().enumerate() {
        let key = format!("waypoints.points[{k}]");
        finite_point(&key, *p)?;
        // A minimum-jerk segment's mean speed is its length over its duration.
        let duration_s = distance(*from, *p) / w.speed_mps;
        tasks.push(reach_task(
            &key,
            *p,
            duration_s,
            limits.mode,
            w.tolerance_m,
            w.timeout_s,
            from,
        )?);
    }
    Ok(Step {
        kind: "waypoints",
        tasks,
    })
}

fn finite_point(key: &str, p: [f64; 3]) -> Result<()> {
    if p.iter().any(|v| !v.is_finite()) {
        bail!("{key} = {p:?} must be three finite numbers, m");
    }
    Ok(())
}

/// A step's `tolerance_m`, when given, is a positive distance.
fn positive_tolerance(key: &str, tolerance_m: Option<f64>) -> Result<()> {
    match tolerance_m {
        Some(t) if !(t.is_finite() && t > 0.0) => {
            bail!("{key}.tolerance_m = {t} must be a positive distance, m")
        }
        _ => Ok(()),
    }
}

fn non_negative(key: &str, v: f64) -> Result<()> {
    if !(v.is_finite() && v >= 0.0) {
        bail!("{key} = {v} must be a finite, non-negative number");
    }
    Ok(())
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt()
}

/// Numbers the steps' tasks from `first_id` on: the first task replaces whatever runs and starts
/// at the robot side's first state, every later one is queued behind it.
pub fn assign_tasks(steps: &mut [Step], first_id: u64) {
    for (id, t) in (first_id..).zip(steps.iter_mut().flat_map(|s| s.tasks.iter_mut())) {
        t.task_id = id;
        if id == first_id {
            t.start_state_seq = 1;
        } else {
            t.flags |= task_options::QUEUE;
        }
    }
}

/// A step's outcome in `result.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepReport {
    /// From 1, in the order of the file.
    pub index: usize,
    pub kind: &'static str,
    pub task_ids: Vec<u64>,
    /// When its first task became active, its last arrived and settled, s from the run's start.
    pub start_s: Option<f64>,
    pub arrived_s: Option<f64>,
    pub settled_s: Option<f64>,
    /// The EE's distance from the last task's goal when that task last ran, m.
    pub final_error_m: Option<f64>,
    /// `pass` (every task settled), `fail` (one was rejected, timed out or preempted, or a
    /// grip was blocked), or `incomplete` (the run ended first).
    pub verdict: &'static str,
    /// Why, when not `pass`; for a pass, what its last task settled on when that says more than
    /// `settled` (a grip that grasped something).
    pub reason: String,
}

/// Each step's report from the tasks' records.
pub fn report(steps: &[Step], tasks: &[TaskRecord]) -> Vec<StepReport> {
    steps
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let ids: Vec<u64> = s.tasks.iter().map(|t| t.task_id).collect();
            let records: Vec<Option<&TaskRecord>> = ids
                .iter()
                .map(|id| tasks.iter().find(|r| r.task_id == *id))
                .collect();
            let first = records.first().copied().flatten();
            let last = records.last().copied().flatten();
            // A grip blocked on its way open settled, but not where it was sent.
            let failed = records.iter().flatten().find(|r| {
                matches!(
                    r.state,
                    TaskState::Rejected | TaskState::TimedOut | TaskState::Preempted
                ) || r.reason == TaskReason::Blocked.text()
            });
            let all_settled = records
                .iter()
                .all(|r| r.is_some_and(|r| r.state == TaskState::Settled));
            let (verdict, reason) = match (failed, all_settled) {
                (Some(r), _) => ("fail", format!("task {} {}", r.task_id, r.outcome())),
                (None, true) => (
                    "pass",
                    last.filter(|r| !r.reason.is_empty())
                        .map_or(String::new(), |r| {
                            format!("task {} {}", r.task_id, r.outcome())
                        }),
                ),
                (None, false) => (
                    "incomplete",
                    "the run ended before the step settled".to_owned(),
                ),
            };
            StepReport {
                index: i + 1,
                kind: s.kind,
                task_ids: ids,
                start_s: first.and_then(|r| r.active_s),
                arrived_s: last.and_then(|r| r.arrived_s),
                settled_s: last.and_then(|r| r.settled_s),
                final_error_m: last.and_then(|r| r.final_error_m),
                verdict,
                reason,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIMITS: StepLimits = StepLimits {
        home_m: [0.6, 0.0, 0.8],
        max_target_distance_m: 50.0,
        mode: TaskMode::Auto,
        gripper_stroke_m: 0.07,
    };

    #[test]
    fn a_grip_step_is_one_grip_task_and_bad_values_are_named() {
        let text = r#"
            [[step]]
            grip = { width_m = 0.05 }
            [[step]]
            grip = { width_m = 0.0, effort_nm = 4.0, tolerance_m = 0.002, timeout_s = 3 }
        "#;
        let steps = parse(text, &LIMITS).expect("valid");
        assert_eq!(steps[0].kind, "grip");
        let t: Vec<&Task> = steps.iter().flat_map(|s| &s.tasks).collect();
        assert_eq!(t[0].kind, TaskKind::Grip as u32);
        assert_eq!(
            (t[0].gripper_width_m, t[0].gripper_effort_nm),
            (0.05, DEFAULT_GRIP_EFFORT_NM)
        );
        assert_eq!(
            (
                t[1].gripper_width_m,
                t[1].gripper_effort_nm,
                t[1].tolerance_m,
                t[1].timeout_s
            ),
            (0.0, 4.0, 0.002, 3.0)
        );
        for (bad, named) in [
            (
                "grip = { width_m = 0.08 }",
                "grip.width_m = 0.08 must be an opening in [0, 0.07] m",
            ),
            (
                "grip = { width_m = 0.02, effort_nm = 0.0 }",
                "grip.effort_nm = 0 must be an effort",
            ),
            (
                "grip = { width_m = 0.02, effort_nm = 5.5 }",
                "grip.effort_nm = 5.5",
            ),
            (
                "grip = { width_m = 0.02, tolerance_m = -1.0 }",
                "grip.tolerance_m",
            ),
            ("grip = { effort_nm = 1.0 }", "missing field `width_m`"),
        ] {
            let e = parse(&format!("[[step]]\n{bad}\n"), &LIMITS).expect_err(bad);
            assert!(format!("{e:#}").contains(named), "{bad}: {e:#}");
        }
    }

    /// A grip that stalled closing passes (something is held); one that stalled opening fails.
    #[test]
    fn a_blocked_grip_fails_its_step_and_a_grasp_passes() {
        let mut steps = parse(
            "[[step]]\ngrip = { width_m = 0.0 }\n[[step]]\ngrip = { width_m = 0.07 }\n",
            &LIMITS,
        )
        .expect("valid");
        assign_tasks(&mut steps, 10);
        let record = |id: u64, reason: TaskReason| {
            let mut tl = recorder::tasks::TaskTimeline::new();
            let mut s = shared_types::msg::PlannerStatus {
                task_id: id,
                task_state: TaskState::Settled as u32,
                task_reason: reason as u32,
                ..Default::default()
            };
            s.header.stamp_ns = 1;
            tl.observe(&s, 1.0);
            tl.task(id).cloned().expect("record")
        };
        let r = report(
            &steps,
            &[
                record(10, TaskReason::Grasped),
                record(11, TaskReason::Blocked),
            ],
        );
        assert_eq!((r[0].verdict, r[1].verdict), ("pass", "fail"));
        assert!(r[0].reason.contains("holding something"), "{}", r[0].reason);
        assert!(r[1].reason.contains("blocked"), "{}", r[1].reason);
    }

    #[test]
    fn a_reach_step_takes_an_orientation_and_its_mask() {
        let text = r#"
            [[step]]
            reach = { target = [0.9, 0.0, 0.5], orientation = [0.0, 3.14159265358979, 0.0], orientation_mask = "point" }
            [[step]]
            reach = { target = [0.9, 0.2, 0.5], orientation = [0.0, 1.5707963267949, 0.0] }
            [[step]]
            reach = { target = [0.9, 0.2, 0.6] }
        "#;
        let steps = parse(text, &LIMITS).expect("valid");
        let t: Vec<&Task> = steps.iter().flat_map(|s| &s.tasks).collect();
        assert_eq!(
            [
                t[0].orientation_mask,
                t[1].orientation_mask,
                t[2].orientation_mask
            ],
            [3, 7, 0]
        );
        // Pitch π: the tool's z axis points down, a quaternion about y.
        let [x, y, z, w] = t[0].orientation_xyzw;
        assert!(x.abs() < 1e-9 && (y - 1.0).abs() < 1e-9 && z.abs() < 1e-9 && w.abs() < 1e-6);
        for (bad, named) in [
            (
                "reach = { target = [0.9, 0.0, 0.5], orientation_mask = \"all\" }",
                "needs reach.orientation",
            ),
            (
                "reach = { target = [0.9, 0.0, 0.5], orientation = [0.0, 1.0, 0.0], orientation_mask = \"q\" }",
                "reach.orientation_mask \"q\"",
            ),
            (
                "reach = { target = [0.9, 0.0, 0.5], orientation = [0.0, nan, 0.0] }",
                "not a finite angle",
            ),
            (
                "reach = { target = [0.9, 0.0, 0.5], orientation = [0.0, 1.0] }",
                "step 1",
            ),
        ] {
            let e = parse(&format!("[[step]]\n{bad}\n"), &LIMITS).expect_err(bad);
            let text = format!("{e:#}");
            assert!(text.contains(named), "{bad}: {text}");
        }
    }

    #[test]
    fn a_scenario_becomes_queued_tasks() {
        let text = r#"
            [[step]]
            reach = { target = [1.2, -0.4, 0.7], tolerance_m = 0.001, timeout_s = 15 }
            [[step]]
            hold = { seconds = 2 }
            [[step]]
            waypoints = { points = [[1.0, 0.0, 0.8], [1.0, 0.3, 0.8]], speed_mps = 0.2 }
            [[step]]
            home = {}
        "#;
        let mut steps = parse(text, &LIMITS).expect("parses");
        assign_tasks(&mut steps, 1);
        let kinds: Vec<&str> = steps.iter().map(|s| s.kind).collect();
        assert_eq!(kinds, ["reach", "hold", "waypoints", "home"]);
        let tasks: Vec<&Task> = steps.iter().flat_map(|s| &s.tasks).collect();
        assert_eq!(tasks.len(), 5);
        assert_eq!(
            (tasks[0].task_id, tasks[0].start_state_seq, tasks[0].flags),
            (1, 1, 0)
        );
        assert!(tasks[1..]
            .iter()
            .all(|t| t.flags & task_options::QUEUE != 0));
        assert_eq!(
            (tasks[1].kind, tasks[1].hold_s),
            (TaskKind::Stand as u32, 2.0)
        );
        // The first waypoint is sqrt(0.21) = 0.458 m from the reach's target: 2.29 s at
        // 0.2 m/s.
        assert!((tasks[2].duration_s - 0.21f64.sqrt() / 0.2).abs() < 1e-12);
        assert_eq!(tasks[4].target_m, LIMITS.home_m);
        assert_eq!(tasks[0].timeout_s, 15.0);
    }

    #[test]
    fn a_bad_file_names_the_step_and_the_key() {
        let cases = [
            ("[[step]]\nreach = { target = [1, 0] }", "step 1"),
            (
                "[[step]]\nhold = { seconds = 1 }\n[[step]]\nreach = { taget = [1, 0, 1] }",
                "step 2",
            ),
            ("[[step]]\nhold = { seconds = -1 }", "hold.seconds"),
            (
                "[[step]]\nhold = { seconds = 1 }\nreach = { target = [1, 0, 1] }",
                "exactly one",
            ),
            ("[[step]]\nreach = { target = [1, 0, nan] }", "reach.target"),
            (
                "[[step]]\nreach = { target = [1, 0, 1], mode = \"fast\" }",
                "reach.mode",
            ),
            (
                "[[step]]\nreach = { target = [1, 0, 1], tolerance_m = 0 }",
                "reach.tolerance_m",
            ),
            (
                "[[step]]\nreach = { target = [100, 0, 1] }",
                "max_target_distance_m",
            ),
            (
                "[[step]]\nwaypoints = { points = [], speed_mps = 1 }",
                "points is empty",
            ),
            (
                "[[step]]\nwaypoints = { points = [[1, 0, 1]], speed_mps = 0 }",
                "speed_mps",
            ),
            ("steps = 1", "unknown key `steps`"),
            ("", "no `[[step]]`"),
            ("[[step]\n", "not valid TOML"),
        ];
        for (text, expected) in cases {
            let e = format!("{:#}", parse(text, &LIMITS).expect_err(text));
            assert!(e.contains(expected), "{text:?}: {e}");
        }
        let many = "[[step]]\nhold = { seconds = 1 }\n".repeat(QUEUE_CAPACITY + 1);
        let e = format!("{:#}", parse(&many, &LIMITS).expect_err("too many"));
        assert!(e.contains("at most"), "{e}");
    }
}
