//! Random configuration overlays: every one is either refused before anything starts, with a
//! message naming one of the keys it sets, or runs a lockstep reach on the Rapier robot without
//! a panic and without a non-finite number in any state, command or status.
//!
//! The keys come from `config/default.toml` itself, so a key added there is covered without
//! touching this test. Each overlay sets a few of them to values drawn around and far from the
//! default: NaN, ±inf, zero, the negated default, 1e±300, the default scaled by 10^±3 or by
//! 0.5..1.5, arbitrary numbers, swapped [min, max] pairs, arrays of the wrong length, integers
//! out of their type's range, other strings (accepted words, empty, malformed names).
//!
//! A run must also solve some of its QPs: a configuration under which no cycle solves is as
//! wrong as one that produces a NaN. A case that passes validation and then fails either way is
//! a validation gap: the fix belongs in `shared_types::config`, never in this test.
//!
//! The overlays are the same on every run (fixed seed); `PROPTEST_CASES=2000` and
//! `PROPTEST_RNG_SEED=<n>` draw more or other ones.

use std::cell::Cell;
use std::error::Error;

use lockstep::{OneProcess, Step};
use planner_svc::reach::paper_reach_target;
use proptest::prelude::*;
use proptest::test_runner::{RngSeed, TestCaseError, TestRunner};
use shared_types::config::{Config, DEFAULT_TOML};
use shared_types::msg::{PlannerStatus, RobotState, Task, TaskKind, TaskMode, WholeBodyCommand};
use tita_model::home_configuration;
use tita_model::kinematics::WholeBodyKinematics;
use tita_model::RobotModel;

/// Simulated time of each accepted overlay's reach, s.
const REACH_S: f64 = 2.0;

/// Overlays per run: 118 of them are refused and 82 run the reach, in 26-30 s in the dev
/// profile on a 2-core machine (kept well under a minute).
const CASES: u32 = 200;

/// Fixed, so that CI runs the same overlays every time.
const SEED: u64 = 0x7174_a5ec_0f19_2026;

/// The accepted words of the enum-like keys (a wrong word is also drawn).
const WORDS: &[(&str, &[&str])] = &[
    ("planner.mode", &["auto", "hard", "soft"]),
    ("planner.rolling", &["velocity", "paper"]),
    ("planner.reference.source", &["reference", "measured"]),
    ("planner.solver.backend", &["active-set", "clarabel"]),
    ("planner.solver.equilibrate", &["off", "representative"]),
];

/// Every leaf key of `config/default.toml` (arrays are leaves), dotted, with its default.
fn default_keys() -> Vec<(String, toml::Value)> {
    fn walk(prefix: &str, table: &toml::Table, out: &mut Vec<(String, toml::Value)>) {
        for (k, v) in table {
            let path = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                toml::Value::Table(t) => walk(&path, t, out),
                other => out.push((path, other.clone())),
            }
        }
    }
    let table: toml::Table = DEFAULT_TOML.parse().expect("default.toml parses");
    let mut out = Vec::new();
    walk("", &table, &mut out);
    out
}

/// Floats around and far from `d`.
fn float(d: f64) -> BoxedStrategy<f64> {
    prop_oneof![
        3 => (0.5..1.5f64).prop_map(move |f| d * f),
        2 => (-3.0..3.0f64).prop_map(move |e| d * 10f64.powf(e)),
        1 => -1e3..1e3f64,
        2 => prop_oneof![
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
            Just(0.0),
            Just(-d),
            Just(1e300),
            Just(-1e300),
            Just(1e-300),
        ],
    ]
    .boxed()
}

/// Integers around and far from `d`, also outside every integer type's range.
fn integer(d: i64) -> BoxedStrategy<i64> {
    prop_oneof![
        3 => 0..=2 * d.max(1) + 2,
        1 => prop_oneof![
            Just(0),
            Just(-1),
            Just(-d),
            Just(d.saturating_mul(1000)),
            Just(i64::MAX),
            Just(i64::from(u32::MAX) + 1),
        ],
    ]
    .boxed()
}

/// Strings: other accepted words of enum-like keys, and malformed names.
fn string(key: &str, d: &str) -> BoxedStrategy<String> {
    let mut words: Vec<String> = vec![
        d.to_owned(),
        String::new(),
        "no such thing".into(),
        "/leading/slash".into(),
        "9starts_with_digit".into(),
        "a".repeat(40),
        "ok_name".into(),
    ];
    if let Some((_, accepted)) = WORDS.iter().find(|(k, _)| *k == key) {
        words.extend(accepted.iter().map(|w| (*w).to_owned()));
        words.extend(accepted.iter().map(|w| (*w).to_owned()));
    }
    if key == "model.urdf_path" {
        words.push(concat!(env!("CARGO_MANIFEST_DIR"), "/../models/tita_piper.urdf").into());
        words.push("/nonexistent/robot.urdf".into());
    }
    proptest::sample::select(words).boxed()
}

/// A value for `key` whose default is `d`: of the same kind mostly, another kind sometimes.
fn value(key: &str, d: &toml::Value) -> BoxedStrategy<toml::Value> {
    use toml::Value as V;
    match d {
        V::Float(x) => float(*x).prop_map(V::Float).boxed(),
        V::Integer(i) => prop_oneof![
            6 => integer(*i).prop_map(V::Integer),
            1 => float(*i as f64).prop_map(V::Float),
        ]
        .boxed(),
        V::Boolean(_) => any::<bool>().prop_map(V::Boolean).boxed(),
        V::String(s) => string(key, s).prop_map(V::String).boxed(),
        V::Array(items) => array(key, items),
        other => Just(other.clone()).boxed(),
    }
}

/// Arrays: one element changed, all scaled together, a [min, max] pair swapped, one element
/// short, or emptied.
fn array(key: &str, items: &[toml::Value]) -> BoxedStrategy<toml::Value> {
    use toml::Value as V;
    let n = items.len();
    let base = items.to_vec();
    let mut options: Vec<(u32, BoxedStrategy<V>)> = Vec::new();
    if n > 0 {
        let elements: Vec<BoxedStrategy<V>> = items.iter().map(|d| value(key, d)).collect();
        let b = base.clone();
        options.push((
            4,
            (0..n, elements)
                .prop_map(move |(i, vals)| {
                    let mut a = b.clone();
                    a[i] = vals[i].clone();
                    V::Array(a)
                })
                .boxed(),
        ));
        if base.iter().all(|v| v.as_float().is_some()) {
            let b = base.clone();
            options.push((
                2,
                prop_oneof![
                    3 => (-3.0..3.0f64).prop_map(|e| 10f64.powf(e)),
                    1 => prop_oneof![Just(1e300), Just(1e-300), Just(-1.0), Just(0.0)],
                ]
                .prop_map(move |f| {
                    V::Array(
                        b.iter()
                            .map(|v| V::Float(v.as_float().unwrap_or(0.0) * f))
                            .collect(),
                    )
                })
                .boxed(),
            ));
        }
        let mut short = base.clone();
        short.pop();
        options.push((1, Just(V::Array(short)).boxed()));
    }
    if n == 2 {
        options.push((
            2,
            Just(V::Array(vec![base[1].clone(), base[0].clone()])).boxed(),
        ));
    }
    options.push((1, Just(V::Array(Vec::new())).boxed()));
    proptest::strategy::Union::new_weighted(options).boxed()
}

/// One to three distinct keys of `default.toml`, each with a drawn value.
fn overlay() -> impl Strategy<Value = Vec<(String, toml::Value)>> {
    let keys = default_keys();
    let strategies: Vec<BoxedStrategy<(String, toml::Value)>> = keys
        .iter()
        .map(|(k, d)| {
            let key = k.clone();
            value(k, d).prop_map(move |v| (key.clone(), v)).boxed()
        })
        .collect();
    proptest::sample::subsequence((0..strategies.len()).collect::<Vec<_>>(), 1..=3).prop_flat_map(
        move |picked| {
            picked
                .into_iter()
                .map(|i| strategies[i].clone())
                .collect::<Vec<_>>()
        },
    )
}

/// The overlay as a TOML file.
fn overlay_text(entries: &[(String, toml::Value)]) -> String {
    let mut root = toml::Table::new();
    for (path, v) in entries {
        let mut parts: Vec<&str> = path.split('.').collect();
        let leaf = parts.pop().expect("non-empty key");
        let mut table = &mut root;
        for p in parts {
            table = table
                .entry(p)
                .or_insert_with(|| toml::Value::Table(toml::Table::new()))
                .as_table_mut()
                .expect("a table");
        }
        table.insert(leaf.to_owned(), v.clone());
    }
    toml::to_string(&root).expect("TOML text")
}

fn first_non_finite(fields: &[(&'static str, &[f64])]) -> Option<String> {
    fields.iter().find_map(|(name, values)| {
        values
            .iter()
            .position(|x| !x.is_finite())
            .map(|i| format!("{name}[{i}] = {}", values[i]))
    })
}

fn state_fields(s: &RobotState) -> Option<String> {
    first_non_finite(&[
        ("state.time_s", &[s.time_s]),
        ("state.leg_q_rad", &s.leg_q_rad),
        ("state.leg_qd_radps", &s.leg_qd_radps),
        ("state.arm_q_rad", &s.arm_q_rad),
        ("state.arm_qd_radps", &s.arm_qd_radps),
        ("state.torso_position_m", &s.torso_position_m),
        ("state.torso_rpy_rad", &s.torso_rpy_rad),
        ("state.torso_velocity_mps", &s.torso_velocity_mps),
        (
            "state.torso_angular_velocity_radps",
            &s.torso_angular_velocity_radps,
        ),
        (
            "state.imu_angular_velocity_radps",
            &s.imu_angular_velocity_radps,
        ),
        (
            "state.imu_linear_acceleration_mps2",
            &s.imu_linear_acceleration_mps2,
        ),
        ("state.tcp_position_m", &s.tcp_position_m),
    ])
}

fn command_fields(c: &WholeBodyCommand) -> Option<String> {
    first_non_finite(&[
        ("command.q", &c.q),
        ("command.qd", &c.qd),
        ("command.qdd", &c.qdd),
        (
            "command.base",
            &[
                c.forward_speed_mps,
                c.forward_accel_mps2,
                c.yaw_rate_radps,
                c.yaw_accel_radps2,
                c.body_height_m,
                c.body_height_rate_mps,
            ],
        ),
        ("command.arm_q_rad", &c.arm_q_rad),
        ("command.arm_qd_radps", &c.arm_qd_radps),
        ("command.arm_qdd_radps2", &c.arm_qdd_radps2),
    ])
}

fn status_fields(s: &PlannerStatus) -> Option<String> {
    first_non_finite(&[
        ("status.ee_desired_m", &s.ee_desired_m),
        ("status.ee_position_m", &s.ee_position_m),
        ("status.progress", &[s.progress]),
    ])
}

/// The paper's reach from the configured home posture, in the configured EE-task mode (as
/// `tita run reach` sends it).
fn reach_task(cfg: &Config, urdf: &str) -> Result<Task, Box<dyn Error>> {
    let kin = WholeBodyKinematics::new(
        RobotModel::from_urdf_str(urdf)?,
        cfg.robot.arm_hold_j456_rad,
    );
    let home = kin.ee_position(&home_configuration(&cfg.robot));
    Ok(Task {
        task_id: 1,
        target_m: paper_reach_target(home.into()),
        kind: TaskKind::Reach as u32,
        mode: TaskMode::from(cfg.planner.mode) as u32,
        start_state_seq: 1,
        ..Task::default()
    })
}

/// What became of one overlay.
#[derive(Debug)]
enum Outcome {
    /// Refused before anything ran, with this message.
    Refused(String),
    /// Ran the reach: this many cycles, of which this many were solved (hard, soft or
    /// relaxed; the others fell back to braking).
    Ran { cycles: usize, solved: u64 },
}

/// Loads the overlay as the binaries do (the file, then the URDF it names, then the planner and
/// the simulator built from both) and runs the reach. `Err` is a broken property.
fn try_overlay(entries: &[(String, toml::Value)]) -> Result<Outcome, String> {
    let text = overlay_text(entries);
    let cfg = match Config::from_toml_str(&text) {
        Ok(c) => c,
        Err(e) => return Ok(Outcome::Refused(e.to_string())),
    };
    let urdf = match tita_model::urdf_text(cfg.model.urdf_path()) {
        Ok(u) => u,
        Err(e) => return Ok(Outcome::Refused(e.to_string())),
    };
    let task = reach_task(&cfg, &urdf).map_err(|e| format!("home EE: {e}"))?;
    if let Some(i) = task.target_m.iter().position(|x| !x.is_finite()) {
        return Err(format!("target_m[{i}] not finite: {:?}", task.target_m));
    }
    let mut one = match OneProcess::new(&cfg, &urdf, &task) {
        Ok(o) => o,
        Err(e) => return Ok(Outcome::Refused(chain(&e))),
    };
    let mut samples: Vec<Step> = Vec::new();
    let run = one.run(REACH_S, |s| samples.push(*s));
    let bad = samples.iter().find_map(|s: &Step| {
        state_fields(&s.state)
            .or_else(|| command_fields(&s.command))
            .or_else(|| status_fields(&s.status))
            .map(|f| format!("{f} at t = {} s", s.state.time_s))
    });
    if let Some(b) = bad.or_else(|| state_fields(&one.robot_state())) {
        return Err(format!("non-finite value: {b}"));
    }
    run.map_err(|e| format!("the run stopped: {}", chain(&e)))?;
    let status = one.status();
    Ok(Outcome::Ran {
        cycles: samples.len(),
        solved: status.solved_cycles + status.relaxed_cycles,
    })
}

/// An error with its sources.
fn chain(e: &dyn Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(c) = src {
        s.push_str(": ");
        s.push_str(&c.to_string());
        src = c.source();
    }
    s
}

#[test]
fn every_overlay_is_refused_by_name_or_runs_finite() {
    let env = ProptestConfig::default();
    let set = |var: &str| std::env::var_os(var).is_some();
    let mut runner = TestRunner::new(ProptestConfig {
        cases: if set("PROPTEST_CASES") {
            env.cases
        } else {
            CASES
        },
        rng_seed: if set("PROPTEST_RNG_SEED") {
            env.rng_seed
        } else {
            RngSeed::Fixed(SEED)
        },
        failure_persistence: None,
        max_shrink_iters: 64,
        ..env
    });
    let (refused, ran) = (Cell::new(0u32), Cell::new(0u32));
    let result = runner.run(&overlay(), |entries| {
        let text = overlay_text(&entries);
        match try_overlay(&entries) {
            Ok(Outcome::Refused(msg)) => {
                refused.set(refused.get() + 1);
                prop_assert!(
                    entries.iter().any(|(k, _)| msg.contains(k.as_str())),
                    "refused without naming a key of the overlay:\n{text}\n-> {msg}"
                );
            }
            Ok(Outcome::Ran { cycles, solved }) => {
                ran.set(ran.get() + 1);
                prop_assert!(cycles > 0, "no cycle ran:\n{text}");
                prop_assert!(solved > 0, "no QP solved in {} cycles:\n{}", cycles, text);
            }
            Err(why) => return Err(TestCaseError::fail(format!("{why}\noverlay:\n{text}"))),
        }
        Ok(())
    });
    println!(
        "{} overlays: {} refused, {} ran the reach",
        runner.config().cases,
        refused.get(),
        ran.get()
    );
    if let Err(e) = result {
        panic!("{e}");
    }
    // Both outcomes are exercised (the overlays are the same on every run: fixed seed).
    assert!(refused.get() > 0 && ran.get() > 0);
}
