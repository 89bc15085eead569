//! Every PiPER message survives encode → decode, every valid frame survives decode → encode,
//! and no input makes the decoder panic.

use piper_can::codec::{
    self, ArmErrorBits, ArmStatus, ArmStatusCode, CtrlMode, DecodeError, DriverStatus, EndPose,
    EndPosePart, GripperCommand, GripperFeedback, GripperStatus, JointAngles, JointPair, Message,
    MotionControl1, MotionMode, Motor, MotorEnable, MotorHighSpeed, MotorLowSpeed, MotorSelect,
    MoveMode, StopAction,
};
use piper_can::frame::CanFrame;
use proptest::prelude::*;

fn motor() -> impl Strategy<Value = Motor> {
    (1u8..=6).prop_map(|n| Motor::new(n).expect("1..=6"))
}

fn pair() -> impl Strategy<Value = JointPair> {
    prop_oneof![
        Just(JointPair::J12),
        Just(JointPair::J34),
        Just(JointPair::J56)
    ]
}

fn angles() -> impl Strategy<Value = JointAngles> {
    (pair(), any::<[i32; 2]>()).prop_map(|(pair, millideg)| JointAngles { pair, millideg })
}

fn message() -> impl Strategy<Value = Message> {
    prop_oneof![
        (
            prop_oneof![motor().prop_map(MotorSelect::One), Just(MotorSelect::All)],
            any::<bool>()
        )
            .prop_map(|(motors, enable)| Message::MotorEnable(MotorEnable { motors, enable })),
        (
            prop_oneof![
                Just(StopAction::None),
                Just(StopAction::EmergencyStop),
                Just(StopAction::Resume)
            ],
            any::<u8>(),
            any::<u8>()
        )
            .prop_map(|(stop, track_ctrl, drag_teach_ctrl)| {
                Message::MotionControl1(MotionControl1 {
                    stop,
                    track_ctrl,
                    drag_teach_ctrl,
                })
            }),
        (any::<[u8; 5]>(), 0u8..=100).prop_map(|(b, speed_percent)| {
            Message::MotionMode(MotionMode {
                ctrl_mode: CtrlMode(b[0]),
                move_mode: MoveMode(b[1]),
                speed_percent,
                mit_mode: b[2],
                residence_time_s: b[3],
                installation: b[4],
            })
        }),
        angles().prop_map(Message::JointTarget),
        angles().prop_map(Message::JointFeedback),
        (
            prop_oneof![
                Just(EndPosePart::XY),
                Just(EndPosePart::ZRx),
                Just(EndPosePart::RyRz)
            ],
            any::<[i32; 2]>()
        )
            .prop_map(|(part, values)| Message::EndPose(EndPose { part, values })),
        (any::<i32>(), 0u16..=5000, any::<u8>(), any::<bool>()).prop_map(
            |(stroke_um, effort_mnm, code, set_zero)| {
                Message::Gripper(GripperCommand {
                    stroke_um,
                    effort_mnm,
                    code,
                    set_zero,
                })
            }
        ),
        (any::<i32>(), any::<i16>(), any::<u8>()).prop_map(|(stroke_um, effort_mnm, s)| {
            Message::GripperFeedback(GripperFeedback {
                stroke_um,
                effort_mnm,
                status: GripperStatus(s),
            })
        }),
        (any::<[u8; 6]>(), any::<u16>()).prop_map(|(b, e)| {
            Message::ArmStatus(ArmStatus {
                ctrl_mode: CtrlMode(b[0]),
                status: ArmStatusCode(b[1]),
                mode_feed: MoveMode(b[2]),
                teach_status: b[3],
                motion_status: b[4],
                trajectory_number: b[5],
                errors: ArmErrorBits(e),
            })
        }),
        (motor(), any::<i16>(), any::<i16>(), any::<i32>()).prop_map(
            |(motor, speed_mradps, current_ma, position_raw)| {
                Message::MotorHighSpeed(MotorHighSpeed {
                    motor,
                    speed_mradps,
                    current_ma,
                    position_raw,
                })
            }
        ),
        (
            motor(),
            any::<u16>(),
            any::<i16>(),
            any::<i8>(),
            any::<u8>(),
            any::<u16>()
        )
            .prop_map(|(motor, v, dt, mt, s, c)| {
                Message::MotorLowSpeed(MotorLowSpeed {
                    motor,
                    voltage_dv: v,
                    driver_temp_c: dt,
                    motor_temp_c: mt,
                    status: DriverStatus(s),
                    bus_current_ma: c,
                })
            }),
    ]
}

/// Every identifier the codec knows.
fn known_ids() -> Vec<u16> {
    (0u16..0x800).filter(|&i| codec::known(i)).collect()
}

#[test]
fn the_codec_knows_exactly_the_protocol_ids() {
    let mut expected = vec![
        0x150, 0x151, 0x155, 0x156, 0x157, 0x159, 0x2A1, 0x2A2, 0x2A3, 0x2A4, 0x2A5, 0x2A6, 0x2A7,
        0x2A8,
    ];
    expected.extend(0x251..=0x256);
    expected.extend(0x261..=0x266);
    expected.push(0x471);
    expected.sort_unstable();
    assert_eq!(known_ids(), expected);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(4000))]

    #[test]
    fn message_round_trips(m in message()) {
        let f = codec::encode(&m);
        prop_assert_eq!(f.id(), u32::from(m.id()));
        prop_assert_eq!(f.data().len(), 8);
        prop_assert!(!f.is_extended());
        prop_assert_eq!(codec::decode(&f), Ok(m));
    }

    #[test]
    fn valid_frame_round_trips(id in proptest::sample::select(known_ids()), data in any::<[u8; 8]>()) {
        let frame = CanFrame::standard(id, data).expect("11-bit");
        match codec::decode(&frame) {
            Ok(m) => {
                let mask = codec::reserved_mask(id);
                let mut expected = data;
                for (b, m) in expected.iter_mut().zip(mask) {
                    *b &= !m;
                }
                prop_assert_eq!(codec::encode(&m), CanFrame::standard(id, expected).expect("11-bit"));
            }
            // Only the checked fields of commands may be invalid; feedback always decodes.
            Err(DecodeError::InvalidField { id: eid, .. }) => {
                prop_assert_eq!(eid, id);
                prop_assert!(matches!(id, 0x471 | 0x150 | 0x151 | 0x159), "0x{:X}", id);
            }
            Err(e) => prop_assert!(false, "0x{:X}: {}", id, e),
        }
    }

    #[test]
    fn decoder_never_panics(id in any::<u32>(), data in proptest::collection::vec(any::<u8>(), 0..16)) {
        let r = codec::decode_parts(id, &data);
        let known = u16::try_from(id).map(codec::known).unwrap_or(false);
        if !known {
            prop_assert_eq!(r, Err(DecodeError::UnknownId { id }));
        } else if data.len() != 8 {
            let is_short = matches!(r, Err(DecodeError::ShortFrame { len, .. }) if len == data.len());
            prop_assert!(is_short);
        }
    }

    #[test]
    fn angles_round_trip_through_radians(millideg in any::<i32>()) {
        let rad = codec::millideg_to_rad(millideg);
        prop_assert_eq!(codec::rad_to_millideg(rad), Ok(millideg));
    }
}
