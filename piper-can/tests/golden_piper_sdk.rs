//! Golden frames against the vendor's implementation: `piper_sdk` (PyPI) and its
//! `C_PiperParserV2`, run offline in a virtual environment that `scripts/oracle_venv.sh`
//! creates under the target directory (PyPI must be reachable the first time).
//!
//! Both directions for every message kind:
//! * commands (0x471, 0x150, 0x151, 0x155..0x157, 0x159): the SDK encodes, the bytes must equal
//!   this codec's, and this codec decodes them back to the message;
//! * feedback (0x2A1..0x2A8, 0x251..0x256, 0x261..0x266) and the commands the SDK can
//!   read (0x151, 0x155..0x157, 0x159): this codec encodes, the SDK decodes, the fields must
//!   match.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use piper_can::codec::{
    self, ArmErrorBits, ArmStatus, ArmStatusCode, CtrlMode, DriverStatus, EndPose, EndPosePart,
    GripperCommand, GripperFeedback, GripperStatus, JointAngles, JointPair, Message,
    MotionControl1, MotionMode, Motor, MotorEnable, MotorHighSpeed, MotorLowSpeed, MotorSelect,
    MoveMode, StopAction,
};
use serde_json::{json, Value};

/// A small deterministic generator (xorshift64*), so the cases are the same on every machine.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn i32(&mut self) -> i32 {
        self.next() as i32
    }
    fn i16(&mut self) -> i16 {
        self.next() as i16
    }
    fn u16(&mut self) -> u16 {
        self.next() as u16
    }
    fn u8(&mut self) -> u8 {
        self.next() as u8
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

fn oracle_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/oracle")
}

/// The virtual environment's python, created on first use (`None`: skipped, see
/// `tests::SKIP_UNAVAILABLE`).
fn oracle_python() -> Option<PathBuf> {
    let venv = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("piper-sdk-venv");
    tests::oracle_python(&venv, &["piper_sdk==0.6.2"])
}

fn run_oracle(python: &Path, request: &Value) -> Value {
    let mut child = Command::new(python)
        .arg(oracle_dir().join("piper_sdk_oracle.py"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the oracle starts");
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(request.to_string().as_bytes())
        .expect("request written");
    let out = child.wait_with_output().expect("the oracle ends");
    assert!(
        out.status.success(),
        "piper_sdk oracle failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("the oracle's JSON")
}

/// Command messages and the SDK's constructor arguments for them.
fn command_cases(rng: &mut Rng) -> Vec<(Message, Value)> {
    let mut v = Vec::new();
    for motor in 1..=7u8 {
        for enable in [false, true] {
            let motors = if motor == 7 {
                MotorSelect::All
            } else {
                MotorSelect::One(Motor::new(motor).unwrap())
            };
            v.push((
                Message::MotorEnable(MotorEnable { motors, enable }),
                json!({"kind": "motor_enable", "motor_num": motor,
                       "enable_flag": if enable { 2 } else { 1 }}),
            ));
        }
    }
    for (stop, code) in [
        (StopAction::None, 0),
        (StopAction::EmergencyStop, 1),
        (StopAction::Resume, 2),
    ] {
        for (track, teach) in [(0u8, 0u8), (rng.below(9) as u8, rng.below(8) as u8)] {
            v.push((
                Message::MotionControl1(MotionControl1 {
                    stop,
                    track_ctrl: track,
                    drag_teach_ctrl: teach,
                }),
                json!({"kind": "motion_control_1", "emergency_stop": code,
                       "track_ctrl": track, "grag_teach_ctrl": teach}),
            ));
        }
    }
    // The SDK refuses 0x02 (teaching) here although its message lists it.
    let ctrl_modes = [0u8, 1, 3, 4, 7];
    let mit_modes = [0u8, 0xAD, 0xFF];
    for k in 0..24 {
        let m = if k == 0 {
            MotionMode::move_j(100)
        } else {
            MotionMode {
                ctrl_mode: CtrlMode(ctrl_modes[rng.below(5) as usize]),
                move_mode: MoveMode(rng.below(6) as u8),
                speed_percent: rng.below(101) as u8,
                mit_mode: mit_modes[rng.below(3) as usize],
                residence_time_s: rng.u8(),
                installation: rng.below(4) as u8,
            }
        };
        v.push((
            Message::MotionMode(m),
            json!({"kind": "motion_mode", "ctrl_mode": m.ctrl_mode.0, "move_mode": m.move_mode.0,
                   "move_spd_rate_ctrl": m.speed_percent, "mit_mode": m.mit_mode,
                   "residence_time": m.residence_time_s, "installation_pos": m.installation}),
        ));
    }
    let edge = [0, 1, -1, 12345, -90000, i32::MAX, i32::MIN];
    for k in 0..30 {
        let millideg: [i32; 6] = std::array::from_fn(|j| {
            if k < edge.len() {
                edge[(k + j) % edge.len()]
            } else {
                rng.i32()
            }
        });
        for (pair, m) in JointPair::ALL
            .into_iter()
            .zip(codec::joint_targets(millideg))
        {
            let i = pair.first_index();
            let kind = ["joint_12", "joint_34", "joint_56"][i / 2];
            let mut args = json!({"kind": kind});
            args[format!("joint_{}", i + 1)] = json!(millideg[i]);
            args[format!("joint_{}", i + 2)] = json!(millideg[i + 1]);
            v.push((m, args));
        }
    }
    for k in 0..20 {
        let g = GripperCommand {
            stroke_um: if k == 0 { i32::MIN } else { rng.i32() },
            effort_mnm: if k == 1 { 5000 } else { rng.below(5001) as u16 },
            code: rng.below(4) as u8,
            set_zero: rng.below(2) == 1,
        };
        v.push((
            Message::Gripper(g),
            json!({"kind": "gripper", "grippers_angle": g.stroke_um,
                   "grippers_effort": g.effort_mnm, "status_code": g.code,
                   "set_zero": if g.set_zero { 0xAE } else { 0 }}),
        ));
    }
    v
}

/// Messages the SDK decodes, with the fields it must report.
fn decode_cases(rng: &mut Rng, commands: &[(Message, Value)]) -> Vec<(Message, Value)> {
    let mut v = Vec::new();
    for k in 0..40 {
        let s = ArmStatus {
            ctrl_mode: CtrlMode(rng.below(8) as u8),
            status: ArmStatusCode(if k < 16 { k as u8 } else { rng.below(16) as u8 }),
            mode_feed: MoveMode(rng.below(6) as u8),
            teach_status: rng.below(8) as u8,
            motion_status: rng.below(2) as u8,
            trajectory_number: rng.u8(),
            errors: ArmErrorBits(if k == 0 { 0 } else { rng.u16() }),
        };
        v.push((
            Message::ArmStatus(s),
            json!({"ctrl_mode": s.ctrl_mode.0, "arm_status": s.status.0,
                   "mode_feed": s.mode_feed.0, "teach_status": s.teach_status,
                   "motion_status": s.motion_status, "trajectory_num": s.trajectory_number,
                   "err_code": s.errors.0,
                   "angle_limit": (0..6).map(|j| s.errors.angle_limit(j)).collect::<Vec<_>>(),
                   "communication": (0..6).map(|j| s.errors.communication_error(j)).collect::<Vec<_>>()}),
        ));
    }
    for k in 0..30 {
        for pair in JointPair::ALL {
            let millideg = match k {
                0 => [12345, -90000],
                1 => [i32::MIN, i32::MAX],
                _ => [rng.i32(), rng.i32()],
            };
            let i = pair.first_index();
            let mut fields = json!({});
            fields[format!("joint_{}", i + 1)] = json!(millideg[0]);
            fields[format!("joint_{}", i + 2)] = json!(millideg[1]);
            v.push((
                Message::JointFeedback(JointAngles { pair, millideg }),
                fields,
            ));
        }
    }
    let names = [
        "X_axis", "Y_axis", "Z_axis", "RX_axis", "RY_axis", "RZ_axis",
    ];
    for k in 0..30 {
        for part in EndPosePart::ALL {
            let values = match k {
                0 => [213_270, -56_130],
                1 => [i32::MIN, i32::MAX],
                _ => [rng.i32(), rng.i32()],
            };
            let i = part.first_index();
            let mut fields = json!({});
            fields[names[i]] = json!(values[0]);
            fields[names[i + 1]] = json!(values[1]);
            v.push((Message::EndPose(EndPose { part, values }), fields));
        }
    }
    // The SDK's names of the status bits, in bit order (its foc_status).
    let sdk_bits = [
        "voltage_too_low",
        "motor_overheating",
        "driver_overcurrent",
        "driver_overheating",
        "sensor_status",
        "driver_error_status",
        "driver_enable_status",
        "homing_status",
    ];
    for k in 0..30 {
        let g = GripperFeedback {
            stroke_um: match k {
                0 => 70_000,
                1 => i32::MIN,
                _ => rng.i32(),
            },
            effort_mnm: match k {
                0 => -1500,
                1 => i16::MAX,
                _ => rng.i16(),
            },
            status: GripperStatus(match k {
                0 => GripperStatus::ENABLED | GripperStatus::ZEROED,
                2..=9 => 1 << (k - 2),
                _ => rng.u8(),
            }),
        };
        // Each named bit of this codec is the SDK's bit of the same position.
        let bits: Vec<&str> = GripperStatus::NAMES
            .iter()
            .zip(sdk_bits)
            .filter(|((bit, _), _)| g.status.0 & bit != 0)
            .map(|(_, sdk)| sdk)
            .collect();
        v.push((
            Message::GripperFeedback(g),
            json!({"grippers_angle": g.stroke_um, "grippers_effort": g.effort_mnm,
                   "status_code": g.status.0, "bits": bits}),
        ));
    }
    for k in 0..10 {
        for motor in Motor::all() {
            let h = MotorHighSpeed {
                motor,
                speed_mradps: if k == 0 { i16::MIN } else { rng.i16() },
                current_ma: if k == 0 { i16::MAX } else { rng.i16() },
                position_raw: rng.i32(),
            };
            v.push((
                Message::MotorHighSpeed(h),
                json!({"motor_speed": h.speed_mradps, "current": h.current_ma,
                       "pos": h.position_raw}),
            ));
            let l = MotorLowSpeed {
                motor,
                voltage_dv: rng.u16(),
                driver_temp_c: rng.i16(),
                motor_temp_c: if k == 0 { -128 } else { rng.u8() as i8 },
                status: DriverStatus(if k == 1 {
                    DriverStatus::ENABLED
                } else {
                    rng.u8()
                }),
                bus_current_ma: rng.u16(),
            };
            v.push((
                Message::MotorLowSpeed(l),
                json!({"vol": l.voltage_dv, "foc_temp": l.driver_temp_c,
                       "motor_temp": l.motor_temp_c, "foc_status_code": l.status.0,
                       "bus_current": l.bus_current_ma, "enabled": l.status.enabled(),
                       "collision": l.status.collision()}),
            ));
        }
    }
    // The commands the SDK also reads (a master arm's frames).
    for (m, args) in commands {
        let fields = match m {
            Message::MotionMode(_) => json!({
                "ctrl_mode": args["ctrl_mode"], "move_mode": args["move_mode"],
                "move_spd_rate_ctrl": args["move_spd_rate_ctrl"], "mit_mode": args["mit_mode"],
                "residence_time": args["residence_time"]}),
            Message::JointTarget(_) => {
                let mut f = args.clone();
                f.as_object_mut().expect("object").remove("kind");
                f
            }
            Message::Gripper(_) => {
                let mut f = args.clone();
                f.as_object_mut().expect("object").remove("kind");
                f
            }
            _ => continue,
        };
        v.push((*m, fields));
    }
    v
}

fn frame_json(m: &Message) -> Value {
    let f = codec::encode(m);
    json!({"id": f.id(), "data": f.data()})
}

#[test]
fn codec_matches_the_vendor_sdk_in_both_directions() {
    let mut rng = Rng(0x5EED_CAFE_F00D_0001);
    let commands = command_cases(&mut rng);
    let decodes = decode_cases(&mut rng, &commands);
    let request = json!({
        "encode": commands.iter().map(|(_, a)| a.clone()).collect::<Vec<_>>(),
        "decode": decodes.iter().map(|(m, _)| frame_json(m)).collect::<Vec<_>>(),
    });
    let Some(python) = oracle_python() else {
        return;
    };
    let reply = run_oracle(&python, &request);

    let encoded = reply["encode"].as_array().expect("encode list");
    assert_eq!(encoded.len(), commands.len());
    let mut kinds = std::collections::BTreeSet::new();
    for ((m, args), sdk) in commands.iter().zip(encoded) {
        assert_eq!(
            sdk,
            &frame_json(m),
            "SDK encoding of {args} differs from {m:?}"
        );
        let id = sdk["id"].as_u64().expect("id") as u32;
        let data: Vec<u8> = serde_json::from_value(sdk["data"].clone()).expect("bytes");
        assert_eq!(
            codec::decode_parts(id, &data).as_ref(),
            Ok(m),
            "decoding the SDK's frame"
        );
        kinds.insert(m.id());
    }
    let decoded = reply["decode"].as_array().expect("decode list");
    assert_eq!(decoded.len(), decodes.len());
    for ((m, fields), sdk) in decodes.iter().zip(decoded) {
        assert_eq!(sdk, fields, "SDK decoding of {:?} ({m:?})", frame_json(m));
        kinds.insert(m.id());
    }
    // Every identifier of the codec was exercised.
    let all: std::collections::BTreeSet<u16> = (0..0x800).filter(|&i| codec::known(i)).collect();
    assert_eq!(kinds, all);
}
