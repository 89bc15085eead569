//! `tita kin`: the planner's kinematics at one configuration.

use std::path::Path;

use anyhow::{bail, Context, Result};
use clap::Args;
use serde::Serialize;
use shared_types::config::Config;
use shared_types::NQ;
use tita_model::kinematics::WholeBodyKinematics;
use tita_model::RobotModel;

#[derive(Debug, Args)]
pub struct KinArgs {
    /// Generalized coordinates x,y,z,yaw,j1,j2,j3 (m, rad).
    #[arg(long, value_name = "x,y,z,yaw,j1,j2,j3", allow_hyphen_values = true)]
    q: String,
    /// Their velocities (m/s, rad/s); adds J̇q̇ to the output.
    #[arg(
        long,
        value_name = "xd,yd,zd,yawd,j1d,j2d,j3d",
        allow_hyphen_values = true
    )]
    qd: Option<String>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct KinOutput {
    /// World position of the tool centre point, m.
    ee_m: [f64; 3],
    /// The 3 x 7 Jacobian, row by row.
    jacobian: [[f64; NQ]; 3],
    /// J̇ q̇ (only with --qd), m/s².
    #[serde(skip_serializing_if = "Option::is_none")]
    jdot_qd: Option<[f64; 3]>,
    /// The six arm angles used: J1..J3 from --q, J4..J6 from the configuration.
    arm_q_rad: [f64; 6],
}

/// Parses exactly seven comma-separated finite numbers.
fn parse_vector(name: &str, text: &str) -> Result<[f64; NQ]> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != NQ {
        bail!(
            "--{name} needs {NQ} comma-separated values (x,y,z,yaw,j1,j2,j3), got {}",
            parts.len()
        );
    }
    let mut v = [0.0; NQ];
    for (i, p) in parts.iter().enumerate() {
        let x: f64 = p
            .parse()
            .with_context(|| format!("--{name} value {} ({p:?}) is not a number", i + 1))?;
        if !x.is_finite() {
            bail!("--{name} value {} ({p}) is not finite", i + 1);
        }
        v[i] = x;
    }
    Ok(v)
}

pub fn run(args: &KinArgs, config: Option<&Path>) -> Result<()> {
    let cfg = Config::load(config)?;
    let urdf = tita_model::urdf_text(cfg.model.urdf_path())?;
    let model = RobotModel::from_urdf_str(&urdf)?;
    let q = parse_vector("q", &args.q)?;
    let qd = args
        .qd
        .as_deref()
        .map(|t| parse_vector("qd", t))
        .transpose()?;

    let [h_lo, h_hi] = cfg.robot.height_range_m;
    if !(h_lo..=h_hi).contains(&q[2]) {
        bail!(
            "--q z = {} m is outside the torso height range [{h_lo}, {h_hi}] m (robot.height_range_m)",
            q[2]
        );
    }
    for j in 0..3 {
        let range = model.arm_ranges[j];
        if !range.contains(q[4 + j]) {
            bail!(
                "--q j{} = {} rad is outside its joint limits [{}, {}] rad (URDF joint{})",
                j + 1,
                q[4 + j],
                range.lower_rad,
                range.upper_rad,
                j + 1
            );
        }
    }

    let kin = WholeBodyKinematics::new(model, cfg.robot.arm_hold_j456_rad);
    let e = kin.evaluate(&q, &qd.unwrap_or([0.0; NQ]));
    let mut jacobian = [[0.0; NQ]; 3];
    for (r, row) in jacobian.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = e.jacobian[(r, c)];
        }
    }
    let out = KinOutput {
        ee_m: e.position_m.into(),
        jacobian,
        jdot_qd: qd.map(|_| e.jdot_qd.into()),
        arm_q_rad: kin.arm_angles(&q),
    };
    if args.json {
        println!("{}", serde_json::to_string(&out)?);
    } else {
        println!(
            "ee_m      = [{:.6}, {:.6}, {:.6}]",
            out.ee_m[0], out.ee_m[1], out.ee_m[2]
        );
        println!("arm_q_rad = {:?}", out.arm_q_rad);
        println!("jacobian (rows x, y, z; columns x, y, z, yaw, j1, j2, j3):");
        for row in &out.jacobian {
            let cells: Vec<String> = row.iter().map(|v| format!("{v:9.5}")).collect();
            println!("  [{}]", cells.join(", "));
        }
        if let Some(jd) = out.jdot_qd {
            println!("jdot_qd   = [{:.6}, {:.6}, {:.6}]", jd[0], jd[1], jd[2]);
        }
    }
    Ok(())
}
