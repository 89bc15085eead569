//! `tita can`: PiPER CAN frames for people debugging the arm's bus.
//!
//! * `tita can encode joints --rad J1,J2,J3,J4,J5,J6`: the joint-target frames (0x155..0x157)
//!   for six arm joint angles, as `candump -l` log lines (replayable with `canplayer`).
//! * `tita can encode gripper --width-m W --effort-nm E`: the gripper command (0x159).
//! * `tita can decode FILE.log [--json] [--strict]`: decodes a `candump -l` log into PiPER
//!   messages; with `--json` one object per frame (a gripper feedback, 0x2A8, also as
//!   `gripper_width_m`, `gripper_effort_nm` and its status bits by name) and a final summary with
//!   the last joint angles (`arm_q_rad`), the last arm status and the last gripper feedback. Lines that are no log line are counted and skipped
//!   (the first few quoted, cut; a line is read no further than 4 KiB) and make the exit code 1;
//!   `--strict` stops at the first.
//!
//! Angles are the arm's own (as on the bus, no calibration), in rad.

use std::collections::BTreeMap;
use std::io::{BufRead, Write};
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use piper_can::codec::{
    self, ArmStatus, DecodeError, GripperCommand, GripperError, GripperFeedback, JointAngles,
    Message,
};
use piper_can::transport::candump::{self, Timestamp};
use serde::Serialize;

#[derive(Debug, Args)]
pub struct CanArgs {
    #[command(subcommand)]
    command: CanCommand,
}

#[derive(Debug, Subcommand)]
enum CanCommand {
    /// Print PiPER command frames as candump log lines.
    Encode {
        #[command(subcommand)]
        what: EncodeWhat,
    },
    /// Decode a `candump -l` log into PiPER messages.
    Decode {
        /// The log file (`(SECONDS.MICROS) IFACE ID#DATA` per line).
        file: PathBuf,
        /// One JSON object per frame, then one summary object.
        #[arg(long)]
        json: bool,
        /// Stop at the first line that is no candump log line (by default such lines are
        /// counted, the first few quoted on stderr, and the exit code is 1 at the end).
        #[arg(long)]
        strict: bool,
    },
}

#[derive(Debug, Subcommand)]
enum EncodeWhat {
    /// Joint targets 0x155..0x157 (0.001 degree per unit, rounded).
    Joints {
        /// The six joint angles J1..J6, rad (the arm's angles; limits are not checked, so
        /// over-limit frames can be made on purpose).
        #[arg(long, value_name = "J1,J2,J3,J4,J5,J6", allow_hyphen_values = true)]
        rad: String,
        #[command(flatten)]
        line: LineArgs,
    },
    /// The gripper command 0x159 (stroke in 0.001 mm, effort in 0.001 N·m, rounded).
    Gripper {
        /// Opening between the fingers, m (the PiPER's gripper strokes 0..0.07 m; wider is
        /// not refused here, so over-limit frames can be made on purpose).
        #[arg(long, value_name = "METRES", allow_hyphen_values = true)]
        width_m: f64,
        /// Gripping effort, N·m (0..5, what the frame carries).
        #[arg(
            long,
            value_name = "NM",
            default_value_t = 1.0,
            allow_hyphen_values = true
        )]
        effort_nm: f64,
        /// The command's code.
        #[arg(long, value_enum, default_value_t = GripperCode::Enable)]
        code: GripperCode,
        /// Make the present opening the gripper's zero.
        #[arg(long)]
        set_zero: bool,
        #[command(flatten)]
        line: LineArgs,
    },
}

/// How encoded frames' log lines are written.
#[derive(Debug, Args)]
struct LineArgs {
    /// Interface name written in the log lines.
    #[arg(long, default_value = "can0")]
    interface: String,
    /// Timestamp of the lines, s (default: now).
    #[arg(long, value_name = "SECONDS", allow_hyphen_values = true)]
    time: Option<f64>,
}

/// The code byte of 0x159.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum GripperCode {
    Disable,
    Enable,
    DisableClearError,
    EnableClearError,
}

impl GripperCode {
    fn byte(self) -> u8 {
        match self {
            GripperCode::Disable => 0x00,
            GripperCode::Enable => 0x01,
            GripperCode::DisableClearError => 0x02,
            GripperCode::EnableClearError => 0x03,
        }
    }
}

pub fn run(args: &CanArgs) -> Result<()> {
    match &args.command {
        CanCommand::Encode {
            what: EncodeWhat::Joints { rad, line },
        } => encode_joints(rad, line),
        CanCommand::Encode {
            what:
                EncodeWhat::Gripper {
                    width_m,
                    effort_nm,
                    code,
                    set_zero,
                    line,
                },
        } => encode_gripper(*width_m, *effort_nm, *code, *set_zero, line),
        CanCommand::Decode { file, json, strict } => decode(file, *json, *strict),
    }
}

/// Parses exactly six comma-separated finite numbers.
fn parse_joints(text: &str) -> Result<[f64; 6]> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != 6 {
        bail!(
            "--rad needs 6 comma-separated values (J1..J6, rad), got {}",
            parts.len()
        );
    }
    let mut v = [0.0; 6];
    for (i, p) in parts.iter().enumerate() {
        let x: f64 = p
            .parse()
            .with_context(|| format!("--rad J{} ({p:?}) is not a number", i + 1))?;
        if !x.is_finite() {
            bail!("--rad J{} ({p}) is not finite", i + 1);
        }
        v[i] = x;
    }
    Ok(v)
}

fn encode_joints(rad: &str, line: &LineArgs) -> Result<()> {
    let q = parse_joints(rad)?;
    let mut millideg = [0; 6];
    for (j, (m, r)) in millideg.iter_mut().zip(q).enumerate() {
        *m = codec::rad_to_millideg(r).with_context(|| format!("--rad J{}", j + 1))?;
    }
    let ts = line_time(line.time, &line.interface)?;
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    for m in codec::joint_targets(millideg) {
        candump::write_line(&mut out, ts, &line.interface, &codec::encode(&m))?;
    }
    out.flush()?;
    Ok(())
}

/// The timestamp of encoded lines (`None`: now), once the interface name is checked too.
fn line_time(time: Option<f64>, interface: &str) -> Result<Timestamp> {
    if interface.is_empty() || interface.contains(char::is_whitespace) {
        bail!("--interface {interface:?} must be a non-empty name without spaces");
    }
    Ok(match time {
        None => Timestamp::now(),
        Some(t) if t.is_finite() && t >= 0.0 => {
            Timestamp::from_duration(std::time::Duration::from_secs_f64(t))
        }
        Some(t) => bail!("--time {t} must be a finite, non-negative number of seconds"),
    })
}

fn encode_gripper(
    width_m: f64,
    effort_nm: f64,
    code: GripperCode,
    set_zero: bool,
    line: &LineArgs,
) -> Result<()> {
    let command = GripperCommand::from_si(width_m, effort_nm, code.byte(), set_zero).map_err(
        |e| match e {
            GripperError::Width { .. } => anyhow::anyhow!("--width-m {width_m} {e}"),
            GripperError::Effort { .. } => anyhow::anyhow!("--effort-nm {effort_nm} {e}"),
        },
    )?;
    let m = Message::Gripper(command);
    let ts = line_time(line.time, &line.interface)?;
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    candump::write_line(&mut out, ts, &line.interface, &codec::encode(&m))?;
    out.flush()?;
    Ok(())
}

#[derive(Debug, Serialize)]
struct FrameOut<'a> {
    line: usize,
    t: f64,
    interface: &'a str,
    id: String,
    data: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    message: Option<Message>,
    /// Joint angles of a joint-target or joint-feedback frame, rad.
    #[serde(skip_serializing_if = "Option::is_none")]
    rad: Option<[f64; 2]>,
    /// A gripper feedback's values in SI units and its status bits by name.
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    gripper: Option<GripperOut>,
    #[serde(skip_serializing_if = "Option::is_none")]
    error: Option<String>,
}

#[derive(Debug, Serialize)]
struct DecodeSummary {
    /// Lines that are no candump log line (skipped).
    bad_lines: u64,
    frames: u64,
    decoded: u64,
    /// Frames with identifiers the codec does not know.
    unknown: u64,
    /// Frames with known identifiers that did not decode (short frames, invalid fields).
    invalid: u64,
    /// Frames per identifier.
    by_id: BTreeMap<String, u64>,
    /// Time from the first to the last frame, s.
    duration_s: f64,
    /// Frames per second over that time (null for fewer than two frames).
    frames_per_s: Option<f64>,
    /// The last joint angles J1..J6, rad: from the joint feedback (0x2A5..0x2A7), or from the
    /// joint targets (0x155..0x157) when the log has no feedback; null for a joint never seen.
    arm_q_rad: [Option<f64>; 6],
    /// "feedback", "target", or null when the log has neither.
    arm_q_source: Option<&'static str>,
    arm_feedback_rad: [Option<f64>; 6],
    arm_target_rad: [Option<f64>; 6],
    /// The last arm status (0x2A1), with its status name.
    arm_status: Option<StatusOut>,
    /// The last gripper feedback (0x2A8).
    gripper: Option<GripperOut>,
}

/// A gripper feedback (0x2A8) as a user reads it.
#[derive(Debug, Clone, Serialize)]
struct GripperOut {
    /// Opening between the fingers, m.
    gripper_width_m: f64,
    /// Effort, N·m.
    gripper_effort_nm: f64,
    /// The status bits set, by name (`enabled`, `zeroed`, the faults).
    gripper_status: Vec<&'static str>,
}

impl GripperOut {
    fn new(g: &GripperFeedback) -> Self {
        Self {
            gripper_width_m: g.width_m(),
            gripper_effort_nm: g.effort_nm(),
            gripper_status: g.status.names().collect(),
        }
    }
}

#[derive(Debug, Serialize)]
struct StatusOut {
    #[serde(flatten)]
    status: ArmStatus,
    status_name: Option<&'static str>,
    angle_limit_joints: Vec<u8>,
    communication_error_joints: Vec<u8>,
}

impl StatusOut {
    fn new(s: ArmStatus) -> Self {
        let joints = |mask: u8| {
            (0..6)
                .filter(|j| mask & (1 << j) != 0)
                .map(|j| j + 1)
                .collect()
        };
        Self {
            status_name: s.status.name(),
            angle_limit_joints: joints(s.errors.angle_limit_mask()),
            communication_error_joints: joints(s.errors.communication_error_mask()),
            status: s,
        }
    }
}

fn store(pair: &JointAngles, into: &mut [Option<f64>; 6]) -> [f64; 2] {
    let i = pair.pair.first_index();
    let r = pair.millideg.map(codec::millideg_to_rad);
    into[i] = Some(r[0]);
    into[i + 1] = Some(r[1]);
    r
}

/// Longest line read whole, bytes (a classic CAN frame's candump line is under 60): the rest
/// of a longer line is skipped unread into memory, and the line is a bad one.
const LINE_MAX_BYTES: usize = 4096;
/// Bad lines quoted on stderr at most (the others are counted).
const BAD_LINES_QUOTED: u64 = 10;
/// Characters of a bad line's error quoted.
const QUOTE_CHARS: usize = 120;

/// Reads one line into `buf` (without its line end), keeping at most `max` bytes and skipping
/// the rest. `None` at the end of the input; otherwise whether the line was cut.
fn read_line_bounded(
    r: &mut impl BufRead,
    buf: &mut Vec<u8>,
    max: usize,
) -> std::io::Result<Option<bool>> {
    buf.clear();
    let (mut cut, mut any) = (false, false);
    loop {
        let chunk = r.fill_buf()?;
        if chunk.is_empty() {
            return Ok(any.then_some(cut));
        }
        any = true;
        let end = chunk.iter().position(|&b| b == b'\n');
        let part = &chunk[..end.unwrap_or(chunk.len())];
        let room = max.saturating_sub(buf.len());
        cut |= part.len() > room;
        buf.extend_from_slice(&part[..part.len().min(room)]);
        let used = end.map_or(chunk.len(), |i| i + 1);
        r.consume(used);
        if end.is_some() {
            if buf.last() == Some(&b'\r') {
                buf.pop();
            }
            return Ok(Some(cut));
        }
    }
}

/// `text` cut to [`QUOTE_CHARS`] characters, saying how long it was.
fn quoted(text: &str) -> String {
    let n = text.chars().count();
    if n <= QUOTE_CHARS {
        return text.to_owned();
    }
    let head: String = text.chars().take(QUOTE_CHARS).collect();
    format!("{head}… ({n} characters)")
}

fn decode(path: &PathBuf, json: bool, strict: bool) -> Result<()> {
    let file = std::fs::File::open(path)
        .with_context(|| format!("cannot open CAN log {}", path.display()))?;
    let mut reader = std::io::BufReader::new(file);
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    let mut s = DecodeSummary {
        bad_lines: 0,
        frames: 0,
        decoded: 0,
        unknown: 0,
        invalid: 0,
        by_id: BTreeMap::new(),
        duration_s: 0.0,
        frames_per_s: None,
        arm_q_rad: [None; 6],
        arm_q_source: None,
        arm_feedback_rad: [None; 6],
        arm_target_rad: [None; 6],
        arm_status: None,
        gripper: None,
    };
    let mut first_t: Option<f64> = None;
    let mut last_t = 0.0;
    let mut buf = Vec::new();
    let mut line_no = 0usize;
    while let Some(cut) = read_line_bounded(&mut reader, &mut buf, LINE_MAX_BYTES)
        .with_context(|| format!("{}:{}: cannot read", path.display(), line_no + 1))?
    {
        line_no += 1;
        let line = String::from_utf8_lossy(&buf);
        if !cut && line.trim().is_empty() {
            continue;
        }
        let parsed = if cut {
            Err(format!("longer than {LINE_MAX_BYTES} bytes"))
        } else {
            candump::parse_line(&line).map_err(|e| e.to_string())
        };
        let entry = match parsed {
            Ok(e) => e,
            Err(e) => {
                s.bad_lines += 1;
                let what = format!(
                    "{}:{line_no}: not a candump log line: {}",
                    path.display(),
                    quoted(&e)
                );
                if strict {
                    bail!("{what}");
                }
                if s.bad_lines <= BAD_LINES_QUOTED {
                    eprintln!("tita can decode: {what}");
                }
                continue;
            }
        };
        let t = entry.timestamp.as_secs_f64();
        first_t.get_or_insert(t);
        last_t = t;
        s.frames += 1;
        let f = entry.frame;
        let id_text = if f.is_extended() {
            format!("0x{:08X}", f.id())
        } else {
            format!("0x{:03X}", f.id())
        };
        *s.by_id.entry(id_text.clone()).or_default() += 1;
        let mut gripper = None;
        let (message, rad, error) = match codec::decode(&f) {
            Ok(m) => {
                s.decoded += 1;
                if let Message::GripperFeedback(g) = &m {
                    gripper = Some(GripperOut::new(g));
                    s.gripper.clone_from(&gripper);
                }
                let rad = match &m {
                    Message::JointFeedback(j) => Some(store(j, &mut s.arm_feedback_rad)),
                    Message::JointTarget(j) => Some(store(j, &mut s.arm_target_rad)),
                    Message::ArmStatus(st) => {
                        s.arm_status = Some(StatusOut::new(*st));
                        None
                    }
                    _ => None,
                };
                (Some(m), rad, None)
            }
            Err(e) => {
                match e {
                    DecodeError::UnknownId { .. } | DecodeError::ExtendedId { .. } => {
                        s.unknown += 1
                    }
                    _ => s.invalid += 1,
                }
                (None, None, Some(e.to_string()))
            }
        };
        let data: String = f.data().iter().map(|b| format!("{b:02X}")).collect();
        if json {
            let o = FrameOut {
                line: line_no,
                t,
                interface: &entry.interface,
                id: id_text,
                data,
                message,
                rad,
                gripper,
                error,
            };
            serde_json::to_writer(&mut out, &o)?;
            writeln!(out)?;
        } else {
            let what = match (&message, &error) {
                (Some(m), _) => describe(m),
                (None, Some(e)) => format!("? {e}"),
                (None, None) => String::new(),
            };
            writeln!(
                out,
                "{t:.6} {} {f:<24} {what}",
                entry.interface,
                f = f.to_string()
            )?;
        }
    }
    if let Some(t0) = first_t {
        s.duration_s = last_t - t0;
        if s.frames > 1 && s.duration_s > 0.0 {
            s.frames_per_s = Some((s.frames - 1) as f64 / s.duration_s);
        }
    }
    if s.arm_feedback_rad.iter().any(Option::is_some) {
        s.arm_q_rad = s.arm_feedback_rad;
        s.arm_q_source = Some("feedback");
    } else if s.arm_target_rad.iter().any(Option::is_some) {
        s.arm_q_rad = s.arm_target_rad;
        s.arm_q_source = Some("target");
    }
    if json {
        serde_json::to_writer(&mut out, &serde_json::json!({ "summary": s }))?;
        writeln!(out)?;
    } else {
        writeln!(
            out,
            "{} frames ({} decoded, {} unknown id, {} invalid) over {:.3} s; {} bad lines",
            s.frames, s.decoded, s.unknown, s.invalid, s.duration_s, s.bad_lines
        )?;
        for (id, count) in &s.by_id {
            writeln!(out, "  {id}: {count}")?;
        }
        let q: Vec<String> = s
            .arm_q_rad
            .iter()
            .map(|v| v.map_or("-".into(), |x| format!("{x:.6}")))
            .collect();
        writeln!(
            out,
            "arm_q_rad ({}): [{}]",
            s.arm_q_source.unwrap_or("none"),
            q.join(", ")
        )?;
        match &s.arm_status {
            Some(st) => writeln!(
                out,
                "arm status: {} (0x{:02X}), angle limit joints {:?}, communication error joints {:?}",
                st.status_name.unwrap_or("unknown"),
                st.status.status.0,
                st.angle_limit_joints,
                st.communication_error_joints
            )?,
            None => writeln!(out, "arm status: none in the log")?,
        }
        if let Some(g) = &s.gripper {
            writeln!(
                out,
                "gripper: width {:.3} mm, effort {:.3} N·m, status [{}]",
                g.gripper_width_m * 1e3,
                g.gripper_effort_nm,
                g.gripper_status.join(", ")
            )?;
        }
    }
    out.flush()?;
    if s.bad_lines > BAD_LINES_QUOTED {
        eprintln!(
            "tita can decode: … and {} more bad lines",
            s.bad_lines - BAD_LINES_QUOTED
        );
    }
    if s.bad_lines > 0 {
        bail!(
            "{}: {} of {line_no} lines are no candump log line (skipped; --strict stops at the \
             first)",
            path.display(),
            s.bad_lines
        );
    }
    Ok(())
}

/// One short human-readable line for a message.
fn describe(m: &Message) -> String {
    let deg = |md: i32| f64::from(md) / 1000.0;
    match m {
        Message::MotorEnable(e) => format!(
            "motor {} {}",
            match e.motors {
                codec::MotorSelect::All => "all".to_string(),
                codec::MotorSelect::One(m) => m.number().to_string(),
            },
            if e.enable { "enable" } else { "disable" }
        ),
        Message::MotionControl1(c) => format!("motion control: {:?}", c.stop),
        Message::MotionMode(mm) => format!(
            "motion mode: ctrl 0x{:02X} move 0x{:02X} speed {} % mit 0x{:02X}",
            mm.ctrl_mode.0, mm.move_mode.0, mm.speed_percent, mm.mit_mode
        ),
        Message::JointTarget(j) | Message::JointFeedback(j) => {
            let i = j.pair.first_index();
            format!(
                "joint {} J{} {:.3}° J{} {:.3}°",
                if matches!(m, Message::JointTarget(_)) {
                    "target"
                } else {
                    "feedback"
                },
                i + 1,
                deg(j.millideg[0]),
                i + 2,
                deg(j.millideg[1])
            )
        }
        Message::EndPose(e) => {
            let names = ["X", "Y", "Z", "RX", "RY", "RZ"];
            let i = e.part.first_index();
            let show = |k: usize| {
                let v = f64::from(e.values[k - i]);
                if k < 3 {
                    format!("{} {:.3} mm", names[k], v / 1000.0)
                } else {
                    format!("{} {:.3}°", names[k], v / 1000.0)
                }
            };
            format!("end pose {} {}", show(i), show(i + 1))
        }
        Message::Gripper(g) => format!(
            "gripper: stroke {} µm effort {} mN·m code 0x{:02X}",
            g.stroke_um, g.effort_mnm, g.code
        ),
        Message::GripperFeedback(g) => format!(
            "gripper feedback: width {:.3} mm effort {:.3} N·m status 0x{:02X} [{}]",
            g.width_m() * 1e3,
            g.effort_nm(),
            g.status.0,
            g.status.names().collect::<Vec<_>>().join(", ")
        ),
        Message::ArmStatus(s) => format!(
            "arm status: {} (0x{:02X}) ctrl 0x{:02X} mode 0x{:02X} errors 0x{:04X}",
            s.status.name().unwrap_or("unknown"),
            s.status.0,
            s.ctrl_mode.0,
            s.mode_feed.0,
            s.errors.0
        ),
        Message::MotorHighSpeed(h) => format!(
            "motor {} speed {:.3} rad/s current {:.3} A",
            h.motor.number(),
            h.speed_radps(),
            h.current_a()
        ),
        Message::MotorLowSpeed(l) => format!(
            "motor {} {:.1} V driver {} °C motor {} °C status 0x{:02X}{}",
            l.motor.number(),
            l.voltage_v(),
            l.driver_temp_c,
            l.motor_temp_c,
            l.status.0,
            if l.status.enabled() { " enabled" } else { "" }
        ),
    }
}
