//! `tita kin`: the planner's kinematics at one configuration, in the paper's seven coordinates
//! (x, y, z, yaw, J1..J3; J4..J6 held as configured) or the whole arm's ten (J1..J6, the tool's
//! orientation and its 6 x 10 Jacobian).

use std::path::Path;

use anyhow::{bail, Context, Result};
use clap::Args;
use serde::Serialize;
use shared_types::config::Config;
use shared_types::NQ;
use tita_model::kinematics::WholeBodyKinematics;
use tita_model::pose::{PoseKinematics, Tilt, NQ_POSE};
use tita_model::RobotModel;

#[derive(Debug, Args)]
pub struct KinArgs {
    /// Generalized coordinates (m, rad): x,y,z,yaw,j1,j2,j3 (J4..J6 held at
    /// robot.arm_hold_j456_rad) or x,y,z,yaw,j1,..,j6 (the whole arm, with the tool's orientation).
    #[arg(long, value_name = "x,y,z,yaw,j1,..", allow_hyphen_values = true)]
    q: String,
    /// Their velocities (m/s, rad/s), as many as --q; adds J̇q̇ to the output.
    #[arg(long, value_name = "xd,yd,zd,yawd,j1d,..", allow_hyphen_values = true)]
    qd: Option<String>,
    /// The torso's measured pitch and roll (rad), with the ten-value --q only.
    #[arg(long, value_name = "pitch,roll", allow_hyphen_values = true)]
    tilt: Option<String>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// The paper's seven coordinates.
#[derive(Debug, Serialize)]
struct PositionOutput {
    /// World position of the tool centre point, m.
    ee_m: [f64; 3],
    /// The 3 x 7 Jacobian, row by row.
    jacobian: Vec<Vec<f64>>,
    /// J̇ q̇ (only with --qd), m/s².
    #[serde(skip_serializing_if = "Option::is_none")]
    jdot_qd: Option<Vec<f64>>,
    /// The six arm angles used: J1..J3 from --q, J4..J6 from the configuration.
    arm_q_rad: [f64; 6],
}

/// The whole arm's ten coordinates.
#[derive(Debug, Serialize)]
struct PoseOutput {
    /// World position of the tool centre point, m.
    ee_m: [f64; 3],
    /// Orientation of the tool frame in the world, row by row.
    ee_rotation: [[f64; 3]; 3],
    /// The 6 x 10 Jacobian, row by row: the tool point's linear velocity, then its angular
    /// velocity, both in the world frame.
    jacobian: Vec<Vec<f64>>,
    /// J̇ q̇ (only with --qd): linear (m/s²), then angular (rad/s²) acceleration.
    #[serde(skip_serializing_if = "Option::is_none")]
    jdot_qd: Option<Vec<f64>>,
    /// The six arm angles, from --q.
    arm_q_rad: [f64; 6],
    /// The torso's pitch and roll used, rad.
    tilt_rad: [f64; 2],
}

/// Parses comma-separated finite numbers.
fn parse_values(name: &str, text: &str) -> Result<Vec<f64>> {
    text.split(',')
        .map(str::trim)
        .enumerate()
        .map(|(i, p)| {
            let x: f64 = p
                .parse()
                .with_context(|| format!("--{name} value {} ({p:?}) is not a number", i + 1))?;
            if !x.is_finite() {
                bail!("--{name} value {} ({p}) is not finite", i + 1);
            }
            Ok(x)
        })
        .collect()
}

/// A matrix as rows.
fn rows<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> Vec<Vec<f64>> {
    (0..R)
        .map(|r| (0..C).map(|c| m[(r, c)]).collect())
        .collect()
}

fn print_rows(title: &str, rows: &[Vec<f64>]) {
    println!("{title}");
    for row in rows {
        let cells: Vec<String> = row.iter().map(|v| format!("{v:9.5}")).collect();
        println!("  [{}]", cells.join(", "));
    }
}

pub fn run(args: &KinArgs, config: Option<&Path>) -> Result<()> {
    let cfg = Config::load(config)?;
    let urdf = tita_model::urdf_text(cfg.model.urdf_path())?;
    let model = RobotModel::from_urdf_str(&urdf)?;
    let q = parse_values("q", &args.q)?;
    if q.len() != NQ && q.len() != NQ_POSE {
        bail!(
            "--q needs {NQ} comma-separated values (x,y,z,yaw,j1,j2,j3) or {NQ_POSE} \
             (x,y,z,yaw,j1,..,j6), got {}",
            q.len()
        );
    }
    let qd = match &args.qd {
        Some(t) => {
            let v = parse_values("qd", t)?;
            if v.len() != q.len() {
                bail!(
                    "--qd needs {} comma-separated values, as many as --q, got {}",
                    q.len(),
                    v.len()
                );
            }
            Some(v)
        }
        None => None,
    };
    let tilt = match &args.tilt {
        Some(_) if q.len() == NQ => {
            bail!("--tilt needs the whole arm's {NQ_POSE}-value --q (the paper's form is level)")
        }
        Some(t) => match parse_values("tilt", t)?[..] {
            [pitch_rad, roll_rad] => Tilt {
                pitch_rad,
                roll_rad,
            },
            ref v => bail!(
                "--tilt needs 2 comma-separated values (pitch,roll), got {}",
                v.len()
            ),
        },
        None => Tilt::default(),
    };

    let [h_lo, h_hi] = cfg.robot.height_range_m;
    if !(h_lo..=h_hi).contains(&q[2]) {
        bail!(
            "--q z = {} m is outside the torso height range [{h_lo}, {h_hi}] m (robot.height_range_m)",
            q[2]
        );
    }
    for (j, angle) in q[4..].iter().enumerate() {
        let range = model.arm_ranges[j];
        if !range.contains(*angle) {
            bail!(
                "--q j{} = {angle} rad is outside its joint limits [{}, {}] rad (URDF joint{})",
                j + 1,
                range.lower_rad,
                range.upper_rad,
                j + 1
            );
        }
    }

    if q.len() == NQ {
        position_form(args, model, &cfg, &q, qd.as_deref())
    } else {
        pose_form(args, model, &q, qd.as_deref(), tilt)
    }
}

fn position_form(
    args: &KinArgs,
    model: RobotModel,
    cfg: &Config,
    q: &[f64],
    qd: Option<&[f64]>,
) -> Result<()> {
    let mut q7 = [0.0; NQ];
    q7.copy_from_slice(q);
    let mut qd7 = [0.0; NQ];
    if let Some(v) = qd {
        qd7.copy_from_slice(v);
    }
    let kin = WholeBodyKinematics::new(model, cfg.robot.arm_hold_j456_rad);
    let e = kin.evaluate(&q7, &qd7);
    let out = PositionOutput {
        ee_m: e.position_m.into(),
        jacobian: rows(&e.jacobian),
        jdot_qd: qd.map(|_| e.jdot_qd.iter().copied().collect()),
        arm_q_rad: kin.arm_angles(&q7),
    };
    if args.json {
        println!("{}", serde_json::to_string(&out)?);
        return Ok(());
    }
    print_ee(&out.ee_m, &out.arm_q_rad);
    print_rows(
        "jacobian (rows x, y, z; columns x, y, z, yaw, j1, j2, j3):",
        &out.jacobian,
    );
    if let Some(jd) = &out.jdot_qd {
        println!("jdot_qd   = {jd:.6?}");
    }
    Ok(())
}

fn pose_form(
    args: &KinArgs,
    model: RobotModel,
    q: &[f64],
    qd: Option<&[f64]>,
    tilt: Tilt,
) -> Result<()> {
    let mut q10 = [0.0; NQ_POSE];
    q10.copy_from_slice(q);
    let mut qd10 = [0.0; NQ_POSE];
    if let Some(v) = qd {
        qd10.copy_from_slice(v);
    }
    let e = PoseKinematics::new(model).evaluate(&q10, &qd10, tilt);
    let mut ee_rotation = [[0.0; 3]; 3];
    for (r, row) in ee_rotation.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = e.rotation[(r, c)];
        }
    }
    let mut arm_q_rad = [0.0; 6];
    arm_q_rad.copy_from_slice(&q[4..]);
    let out = PoseOutput {
        ee_m: e.position_m.into(),
        ee_rotation,
        jacobian: rows(&e.jacobian),
        jdot_qd: qd.map(|_| e.jdot_qd.iter().copied().collect()),
        arm_q_rad,
        tilt_rad: [tilt.pitch_rad, tilt.roll_rad],
    };
    if args.json {
        println!("{}", serde_json::to_string(&out)?);
        return Ok(());
    }
    print_ee(&out.ee_m, &out.arm_q_rad);
    let rotation: Vec<Vec<f64>> = out.ee_rotation.iter().map(|r| r.to_vec()).collect();
    print_rows("ee_rotation (world frame):", &rotation);
    print_rows(
        "jacobian (rows vx, vy, vz, wx, wy, wz; columns x, y, z, yaw, j1, .., j6):",
        &out.jacobian,
    );
    if let Some(jd) = &out.jdot_qd {
        println!("jdot_qd   = {jd:.6?}");
    }
    Ok(())
}

fn print_ee(ee_m: &[f64; 3], arm_q_rad: &[f64; 6]) {
    println!(
        "ee_m      = [{:.6}, {:.6}, {:.6}]",
        ee_m[0], ee_m[1], ee_m[2]
    );
    println!("arm_q_rad = {arm_q_rad:?}");
}
