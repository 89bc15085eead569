//! `tita sim`: the simulator's model on its own.
//!
//! * `tita sim dynamics --state FILE`: the mass matrix, bias forces and one step's
//!   accelerations the simulator computes at a state (or at each state of a list), the hook
//!   for checking it against an independent rigid-body engine (see `sim_svc::dynamics`).
//! * `tita sim motion --state FILE --duration S [--fixed-base] [--hold-fingers]`: the passive
//!   motion from a state, step by step, with its energy.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use serde::{Deserialize, Serialize};
use shared_types::config::Config;
use sim_svc::dynamics::{Dynamics, Probe, ProbeState, BASE_DOFS};

#[derive(Debug, Args)]
pub struct SimArgs {
    #[command(subcommand)]
    command: SimCommand,
}

#[derive(Debug, Subcommand)]
enum SimCommand {
    /// The simulator's mass matrix, bias forces and accelerations at a state: gravity on,
    /// motors off, the given joint torques applied, no contact.
    Dynamics(DynamicsArgs),
    /// The robot's passive motion from a state: the simulator's steps with the state's
    /// constant joint torques and no control (no contact), one sample per step.
    Motion(MotionArgs),
}

#[derive(Debug, Args)]
pub struct DynamicsArgs {
    /// The state, a JSON object (or a list of them): `base_position_m` (3), `base_rpy_rad` (3),
    /// `base_velocity` (6: the torso origin's velocity, then its angular velocity, both world
    /// frame), and maps by URDF joint name `q`, `qd`, `tau`; absent values are 0.
    #[arg(long, value_name = "FILE")]
    state: PathBuf,
    /// The step the accelerations are taken over, s (default: the configuration's
    /// timing.dt_s, the simulator's step).
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    dt_s: Option<f64>,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args)]
pub struct MotionArgs {
    /// The start state, a JSON object as for `tita sim dynamics`.
    #[arg(long, value_name = "FILE")]
    state: PathBuf,
    /// How long, s.
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    duration: f64,
    /// Hold the torso where the state puts it (its velocity ignored).
    #[arg(long)]
    fixed_base: bool,
    /// Hold the gripper's fingers where the state puts them, by a rigid drive (their torques
    /// ignored).
    #[arg(long)]
    hold_fingers: bool,
    /// The simulator's step, s (default: the configuration's timing.dt_s).
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    dt_s: Option<f64>,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct MotionOutput<'a> {
    joint_names: &'a [String],
    dt_s: f64,
    fixed_base: bool,
    /// One per step, the start first.
    samples: Vec<SampleOutput<'a>>,
}

#[derive(Debug, Serialize)]
struct SampleOutput<'a> {
    t_s: f64,
    q: &'a [f64],
    qd: &'a [f64],
    kinetic_j: f64,
    potential_j: f64,
    com_m: [f64; 3],
}

/// One state as written in the file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct StateFile {
    #[serde(default)]
    base_position_m: [f64; 3],
    #[serde(default)]
    base_rpy_rad: [f64; 3],
    #[serde(default)]
    base_velocity: [f64; BASE_DOFS],
    #[serde(default)]
    q: BTreeMap<String, f64>,
    #[serde(default)]
    qd: BTreeMap<String, f64>,
    #[serde(default)]
    tau: BTreeMap<String, f64>,
}

/// One state or a list of them.
#[derive(Debug)]
enum StatesFile {
    One(StateFile),
    Many(Vec<StateFile>),
}

#[derive(Debug, Serialize)]
struct DynamicsOutput<'a> {
    /// The actuated joints, URDF order: the order of the joint entries below.
    joint_names: &'a [String],
    /// What the base's six entries are.
    base_velocity_convention: &'static str,
    /// The relation the entries obey.
    equation: &'static str,
    dt_s: f64,
    /// (6 + n) x (6 + n), row by row.
    mass_matrix: Vec<Vec<f64>>,
    bias: &'a [f64],
    qdd: &'a [f64],
    damping: &'a [f64],
    mass_kg: f64,
    com_m: [f64; 3],
    com_acceleration_mps2: [f64; 3],
}

const BASE_CONVENTION: &str = "torso origin linear velocity (world frame), then torso angular \
                               velocity (world frame)";
const EQUATION: &str = "mass_matrix qdd + bias + damping (nu + dt_s qdd) = tau";

pub fn run(args: &SimArgs, config: Option<&Path>) -> Result<()> {
    match &args.command {
        SimCommand::Dynamics(a) => dynamics(a, config),
        SimCommand::Motion(a) => motion(a, config),
    }
}

/// The state of the file in the probe's joint order, every name checked.
fn to_probe_state(s: &StateFile, names: &[String], index: Option<usize>) -> Result<ProbeState> {
    let at = || index.map(|i| format!("state {i}: ")).unwrap_or_default();
    let per_joint = |field: &str, map: &BTreeMap<String, f64>| -> Result<Vec<f64>> {
        if let Some(unknown) = map.keys().find(|k| !names.contains(k)) {
            bail!(
                "{}{field}: `{unknown}` is not an actuated joint of the robot (joints: {})",
                at(),
                names.join(", ")
            );
        }
        Ok(names
            .iter()
            .map(|n| map.get(n).copied().unwrap_or(0.0))
            .collect())
    };
    Ok(ProbeState {
        base_position_m: s.base_position_m,
        base_rpy_rad: s.base_rpy_rad,
        base_velocity: s.base_velocity,
        q_rad: per_joint("q", &s.q)?,
        qd_radps: per_joint("qd", &s.qd)?,
        tau_nm: per_joint("tau", &s.tau)?,
    })
}

/// Reads the state file: one state or a list of them.
fn read_states(path: &Path) -> Result<StatesFile> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading the state file {}", path.display()))?;
    let what = || format!("{}: not a state or a list of states", path.display());
    let value: serde_json::Value = serde_json::from_str(&text).with_context(what)?;
    // A list is read element by element, so that an error names the state and the field.
    Ok(match value {
        serde_json::Value::Array(items) => StatesFile::Many(
            items
                .into_iter()
                .enumerate()
                .map(|(i, v)| {
                    serde_json::from_value(v).with_context(|| format!("{}: state {i}", what()))
                })
                .collect::<Result<_>>()?,
        ),
        v => StatesFile::One(serde_json::from_value(v).with_context(what)?),
    })
}

/// The probe of the configured robot stepping `dt_s`, the step checked.
fn probe(cfg: &Config, dt_s: Option<f64>) -> Result<Probe> {
    if let Some(dt) = dt_s {
        if !(dt.is_finite() && dt > 0.0 && dt <= 0.1) {
            bail!("--dt-s {dt}: the step must be in (0, 0.1] s");
        }
    }
    let urdf = tita_model::urdf_text(cfg.model.urdf_path())?;
    Ok(Probe::new(cfg, &urdf, dt_s)?)
}

fn dynamics(args: &DynamicsArgs, config: Option<&Path>) -> Result<()> {
    let cfg = Config::load(config)?;
    let file = read_states(&args.state)?;
    let mut probe = probe(&cfg, args.dt_s)?;
    let names = probe.joint_names().to_vec();
    let (states, list) = match &file {
        StatesFile::One(s) => (vec![to_probe_state(s, &names, None)?], false),
        StatesFile::Many(v) => (
            v.iter()
                .enumerate()
                .map(|(i, s)| to_probe_state(s, &names, Some(i)))
                .collect::<Result<Vec<_>>>()?,
            true,
        ),
    };
    let mut results = Vec::with_capacity(states.len());
    for (i, s) in states.iter().enumerate() {
        let d = probe.evaluate(s).with_context(|| {
            if list {
                format!("state {i}")
            } else {
                "the state".to_owned()
            }
        })?;
        results.push(d);
    }

    if args.json {
        let out: Vec<DynamicsOutput> = results.iter().map(|d| output(&names, d)).collect();
        if list {
            println!("{}", serde_json::to_string(&out)?);
        } else {
            println!("{}", serde_json::to_string(&out[0])?);
        }
    } else {
        for (i, d) in results.iter().enumerate() {
            if list {
                println!("state {i}:");
            }
            print_text(&names, d);
        }
    }
    Ok(())
}

fn motion(args: &MotionArgs, config: Option<&Path>) -> Result<()> {
    let cfg = Config::load(config)?;
    if !(args.duration.is_finite() && args.duration > 0.0 && args.duration <= 600.0) {
        bail!("--duration {}: must be in (0, 600] s", args.duration);
    }
    let StatesFile::One(file) = read_states(&args.state)? else {
        bail!(
            "{}: a motion starts from one state, the file holds a list",
            args.state.display()
        );
    };
    let mut probe = probe(&cfg, args.dt_s)?;
    let names = probe.joint_names().to_vec();
    let state = to_probe_state(&file, &names, None)?;
    let samples = probe
        .motion(&state, args.duration, args.fixed_base, args.hold_fingers)
        .context("the state")?;
    if args.json {
        let out = MotionOutput {
            joint_names: &names,
            dt_s: probe.dt_s(),
            fixed_base: args.fixed_base,
            samples: samples
                .iter()
                .map(|s| SampleOutput {
                    t_s: s.t_s,
                    q: &s.q_rad,
                    qd: &s.qd_radps,
                    kinetic_j: s.kinetic_j,
                    potential_j: s.potential_j,
                    com_m: s.com_m,
                })
                .collect(),
        };
        println!("{}", serde_json::to_string(&out)?);
    } else {
        let first = &samples[0];
        let energy = |s: &sim_svc::dynamics::MotionSample| s.kinetic_j + s.potential_j;
        println!("t_s       energy_j   {}", names.join(" "));
        let every = (samples.len() / 20).max(1);
        for s in samples.iter().step_by(every) {
            let q: Vec<String> = s.q_rad.iter().map(|v| format!("{v:.4}")).collect();
            println!("{:<9.4} {:<10.5} {}", s.t_s, energy(s), q.join(" "));
        }
        if let Some(last) = samples.last() {
            println!(
                "energy change over {:.3} s: {:.3e} J",
                last.t_s,
                energy(last) - energy(first)
            );
        }
    }
    Ok(())
}

fn output<'a>(names: &'a [String], d: &'a Dynamics) -> DynamicsOutput<'a> {
    let n = d.ndofs();
    DynamicsOutput {
        joint_names: names,
        base_velocity_convention: BASE_CONVENTION,
        equation: EQUATION,
        dt_s: d.dt_s,
        mass_matrix: d.mass_matrix.chunks(n).map(<[f64]>::to_vec).collect(),
        bias: &d.bias,
        qdd: &d.qdd,
        damping: &d.damping,
        mass_kg: d.mass_kg,
        com_m: d.com_m,
        com_acceleration_mps2: d.com_acceleration_mps2,
    }
}

fn print_text(names: &[String], d: &Dynamics) {
    println!("{EQUATION}; base: {BASE_CONVENTION}; dt_s = {}", d.dt_s);
    println!(
        "mass {:.3} kg, centre of mass [{:.4}, {:.4}, {:.4}] m, its acceleration [{:.4}, {:.4}, {:.4}] m/s²",
        d.mass_kg,
        d.com_m[0],
        d.com_m[1],
        d.com_m[2],
        d.com_acceleration_mps2[0],
        d.com_acceleration_mps2[1],
        d.com_acceleration_mps2[2]
    );
    println!(
        "{:<14} {:>12} {:>12} {:>12}",
        "dof", "M diagonal", "bias", "qdd"
    );
    let base = [
        "base vx", "base vy", "base vz", "base wx", "base wy", "base wz",
    ];
    let labels = base
        .iter()
        .map(|s| s.to_string())
        .chain(names.iter().cloned());
    for (i, label) in labels.enumerate() {
        println!(
            "{label:<14} {:>12.6} {:>12.5} {:>12.5}",
            d.mass(i, i),
            d.bias[i],
            d.qdd[i]
        );
    }
}
