//! Recording synthetic samples and reading them back: exact numbers, sequence events, recovery of
//! a file whose recorder never finished, and the MCAP crate's own reader as a second opinion.

use std::path::PathBuf;

use proptest::prelude::*;
use recorder::reader::Recording;
use recorder::sequence::SequenceEventKind;
use recorder::{RecordOptions, Recorder, Sample};
use shared_types::msg::{Header, PlannerStatus, RobotState, Task, TaskKind, WholeBodyCommand};

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tita-recorder-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("scratch dir");
    d.join(name)
}

fn options() -> RecordOptions {
    RecordOptions::new("unit", tita_model::BUILTIN_URDF)
}

fn state(seq: u64, x: f64) -> RobotState {
    RobotState {
        header: Header::new(seq, 1_000_000 * seq),
        time_s: seq as f64 * 1e-3,
        torso_position_m: [x, 0.0, 0.37],
        tcp_position_m: [x + 0.5, 0.0, 0.9],
        ..RobotState::default()
    }
}

fn command(seq: u64, answers: u64, v: f64) -> WholeBodyCommand {
    WholeBodyCommand {
        header: Header::new(seq, 1_000_000 * answers + 50_000),
        answers_state_seq: answers,
        forward_speed_mps: v,
        ..WholeBodyCommand::default()
    }
}

fn status(seq: u64, answers: u64) -> PlannerStatus {
    PlannerStatus {
        header: Header::new(seq, 1_000_000 * answers + 60_000),
        answers_state_seq: answers,
        ee_desired_m: [answers as f64 * 0.01, 0.0, 0.9],
        ..PlannerStatus::default()
    }
}

fn task() -> Task {
    Task {
        header: Header::new(1, 500_000),
        task_id: 42,
        target_m: [2.0, 0.0, 0.8],
        kind: TaskKind::Reach as u32,
        ..Task::default()
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(16))]

    /// Any bit pattern comes back bit for bit, NaN payloads included (a replay compares bits).
    #[test]
    fn numbers_come_back_bit_for_bit(bits in prop::collection::vec(any::<u64>(), 60)) {
        let vals: Vec<f64> = bits.iter().map(|b| f64::from_bits(*b)).collect();
        let mut s = state(1, vals[0]);
        s.leg_q_rad.copy_from_slice(&vals[1..9]);
        s.arm_qd_radps.copy_from_slice(&vals[9..15]);
        s.imu_linear_acceleration_mps2.copy_from_slice(&vals[15..18]);
        let mut c = command(1, 1, vals[18]);
        c.q.copy_from_slice(&vals[19..26]);
        c.qdd.copy_from_slice(&vals[26..33]);
        c.arm_qdd_radps2.copy_from_slice(&vals[33..39]);
        let path = scratch(&format!("bits-{}.mcap", bits[0]));
        let mut r = Recorder::create(&path, &options()).expect("create");
        r.log(&Sample::State(s)).expect("log");
        r.log(&Sample::Command(c)).expect("log");
        r.finish().expect("finish");
        let back = Recording::read(&path).expect("read");
        let bits_of = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        prop_assert_eq!(back.states.len(), 1);
        let b = &back.states[0];
        prop_assert_eq!(bits_of(&b.leg_q_rad), bits_of(&s.leg_q_rad));
        prop_assert_eq!(bits_of(&b.arm_qd_radps), bits_of(&s.arm_qd_radps));
        prop_assert_eq!(
            bits_of(&b.imu_linear_acceleration_mps2),
            bits_of(&s.imu_linear_acceleration_mps2)
        );
        prop_assert_eq!(b.torso_position_m[0].to_bits(), s.torso_position_m[0].to_bits());
        let bc = &back.commands[0];
        prop_assert_eq!(bits_of(&bc.q), bits_of(&c.q));
        prop_assert_eq!(bits_of(&bc.qdd), bits_of(&c.qdd));
        prop_assert_eq!(bits_of(&bc.arm_qdd_radps2), bits_of(&c.arm_qdd_radps2));
        prop_assert_eq!(bc.forward_speed_mps.to_bits(), c.forward_speed_mps.to_bits());
        std::fs::remove_file(&path).ok();
    }
}

/// The values a fault produces (NaN with any payload, ±inf, −0.0, subnormals) in a state, a
/// command and a task: recorded and read back, every bit is the same.
#[test]
fn special_values_come_back_bit_for_bit() {
    let special = [
        f64::NAN,
        -f64::NAN,
        f64::from_bits(0x7ff0_0000_0000_0001),
        f64::from_bits(0xfff8_0000_dead_beef),
        f64::INFINITY,
        f64::NEG_INFINITY,
        -0.0,
        f64::MIN_POSITIVE / 2.0,
        -f64::from_bits(1),
    ];
    let mut s = state(1, special[0]);
    s.leg_q_rad.copy_from_slice(&special[1..9]);
    s.feedback_age_s.copy_from_slice(&special[5..9]);
    let mut c = command(1, 1, special[6]);
    c.q.copy_from_slice(&special[..7]);
    c.qd.copy_from_slice(&special[2..9]);
    let mut t = task();
    t.target_m.copy_from_slice(&special[..3]);
    t.duration_s = special[7];
    let path = scratch("special.mcap");
    let mut r = Recorder::create(&path, &options()).expect("create");
    r.log(&Sample::Task(t)).expect("log");
    r.log(&Sample::State(s)).expect("log");
    r.log(&Sample::Command(c)).expect("log");
    r.finish().expect("finish");
    let back = Recording::read(&path).expect("a recording with NaN and inf reads back");
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let b = &back.states[0];
    assert_eq!(
        b.torso_position_m[0].to_bits(),
        s.torso_position_m[0].to_bits()
    );
    assert_eq!(bits(&b.leg_q_rad), bits(&s.leg_q_rad));
    assert_eq!(bits(&b.feedback_age_s), bits(&s.feedback_age_s));
    let bc = &back.commands[0];
    assert_eq!(bits(&bc.q), bits(&c.q));
    assert_eq!(bits(&bc.qd), bits(&c.qd));
    assert_eq!(bc.forward_speed_mps.to_bits(), (-0.0f64).to_bits());
    let bt = &back.tasks[0];
    assert_eq!(bits(&bt.target_m), bits(&t.target_m));
    assert_eq!(bt.duration_s.to_bits(), t.duration_s.to_bits());
    std::fs::remove_file(&path).ok();
}

/// A short run: every payload in order, a gap as an event, the summary counts, the 3-D view's
/// channels, and the same counts from the MCAP crate's own reader.
#[test]
fn a_recorded_run_reads_back_in_order() {
    let path = scratch("run.mcap");
    let mut r = Recorder::create(&path, &options()).expect("create");
    r.log(&Sample::Task(task())).expect("task");
    let mut sent_states = Vec::new();
    for seq in (1..=300u64).filter(|s| !(101..=103).contains(s)) {
        let s = state(seq, seq as f64 * 1e-3);
        r.log(&Sample::State(s)).expect("state");
        r.log(&Sample::Status(status(seq, seq))).expect("status");
        r.log(&Sample::Command(command(seq, seq, 0.1)))
            .expect("command");
        sent_states.push(s);
    }
    let summary = r.finish().expect("finish");
    assert_eq!(summary.services["robot_state"].received, 297);
    assert_eq!(summary.services["robot_state"].missing, 3);
    assert_eq!(summary.services["robot_state"].sent(), 300);
    assert_eq!(summary.sequence_events, 3, "one gap per service");

    let rec = Recording::read(&path).expect("read");
    assert!(!rec.truncated);
    assert_eq!(rec.states, sent_states);
    assert_eq!(rec.tasks, vec![task()]);
    assert_eq!(rec.commands.len(), 297);
    assert!(rec
        .commands
        .windows(2)
        .all(|w| w[0].header.seq < w[1].header.seq));
    assert_eq!(rec.statuses.len(), 297);
    assert!(rec.log_time_is_stamp);
    let gaps: Vec<_> = rec
        .sequence_events
        .iter()
        .map(|e| {
            (
                e.service.as_str(),
                e.kind,
                e.last_seq,
                e.next_seq,
                e.missing,
            )
        })
        .collect();
    assert_eq!(
        gaps,
        [
            ("robot_state", SequenceEventKind::Gap, 100, 104, 3),
            ("planner_status", SequenceEventKind::Gap, 100, 104, 3),
            ("command", SequenceEventKind::Gap, 100, 104, 3),
        ]
    );
    assert_eq!(
        rec.robot_description.as_deref(),
        Some(tita_model::BUILTIN_URDF)
    );
    let links =
        recorder::frames::FrameModel::from_urdf_str(tita_model::BUILTIN_URDF).expect("model");
    let all: std::collections::BTreeSet<String> = links.links().map(str::to_owned).collect();
    assert_eq!(rec.framed_links, all);
    // 0.3 s of robot time at one frame message per 20 ms.
    assert!(rec.transform_messages >= 14, "{}", rec.transform_messages);
    let meta = &rec.metadata[recorder::topics::SUMMARY_METADATA];
    assert_eq!(meta["robot_state.received"], "297");
    assert_eq!(meta["robot_state.first_seq"], "1");
    assert_eq!(meta["robot_state.last_seq"], "300");
    for topic in ["/robot_state", "/command", "/planner_status", "/task"] {
        let c = &rec.channels[topic];
        assert_eq!(c.message_encoding, "cdr");
        assert_eq!(c.schema_encoding, "ros2msg");
        assert!(
            c.schema_name.starts_with("tita_msgs/msg/"),
            "{}",
            c.schema_name
        );
        let schema = std::str::from_utf8(&c.schema).expect("ros2msg text");
        assert!(
            schema.starts_with("tita_msgs/Header header  # "),
            "{schema}"
        );
        assert_eq!(c.metadata["domain"], "unit");
        assert_eq!(
            c.metadata["protocol_version"],
            shared_types::PROTOCOL_VERSION.to_string()
        );
    }
    assert_eq!(rec.channels["/tf"].schema_name, "foxglove.FrameTransforms");
    assert_eq!(rec.channels["/markers"].schema_name, "foxglove.SceneUpdate");
    assert!(rec.channels["/markers"].messages >= 2);

    // The MCAP crate's own message stream and summary agree.
    let bytes = std::fs::read(&path).expect("bytes");
    let mut per_topic = std::collections::BTreeMap::<String, u64>::new();
    for m in mcap::MessageStream::new(&bytes).expect("stream") {
        let m = m.expect("message");
        *per_topic.entry(m.channel.topic.clone()).or_default() += 1;
    }
    assert_eq!(per_topic["/robot_state"], 297);
    assert_eq!(per_topic["/task"], 1);
    assert_eq!(per_topic["/recorder/gap"], 3);
    let summary = mcap::Summary::read(&bytes)
        .expect("summary")
        .expect("has a summary");
    let stats = summary.stats.expect("statistics");
    assert_eq!(stats.message_count, per_topic.values().sum::<u64>());
    std::fs::remove_file(&path).ok();
}

/// A recorder that never finishes (killed) leaves its flushed chunks readable.
#[test]
fn an_unfinished_recording_is_recovered() {
    let path = scratch("killed.mcap");
    let copy = scratch("killed-copy.mcap");
    let mut r = Recorder::create(&path, &options()).expect("create");
    for seq in 1..=500u64 {
        r.log(&Sample::State(state(seq, 0.0))).expect("state");
    }
    r.flush().expect("flush");
    for seq in 501..=600u64 {
        r.log(&Sample::State(state(seq, 0.0))).expect("state");
    }
    // What a SIGKILL leaves: the bytes on disk now, without summary and footer.
    std::fs::copy(&path, &copy).expect("copy");
    drop(r);

    let err = Recording::read(&copy).expect_err("an unfinished file is not complete");
    assert!(err.to_string().contains("not finished"), "{err}");
    let rec = Recording::recover(&copy).expect("recover");
    assert!(rec.truncated);
    assert!(rec.states.len() >= 500, "{}", rec.states.len());
    assert!(rec
        .states
        .iter()
        .enumerate()
        .all(|(i, s)| s.header.seq == i as u64 + 1));
    // The MCAP crate reads the same messages from the torn file.
    let bytes = std::fs::read(&copy).expect("bytes");
    let n =
        mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
            .expect("stream")
            .take_while(Result::is_ok)
            .filter(|m| m.as_ref().is_ok_and(|m| m.channel.topic == "/robot_state"))
            .count();
    assert_eq!(n, rec.states.len());

    // Recovered into a complete file: a strict reader opens it, with the same states, and the
    // URDF and metadata of the original.
    let fixed = scratch("killed-fixed.mcap");
    let got = recorder::recover::recover(&copy, &fixed).expect("recover into a file");
    assert!(got.truncated);
    assert!(got.messages as usize > rec.states.len(), "{got:?}");
    let whole = Recording::read(&fixed).expect("the recovered file is complete");
    assert!(!whole.truncated);
    assert_eq!(whole.states, rec.states);
    // A complete file is copied whole.
    let again = scratch("killed-fixed-again.mcap");
    let got2 = recorder::recover::recover(&fixed, &again).expect("copy");
    assert!(!got2.truncated);
    assert_eq!(got2.messages, got.messages);
    for p in [&path, &copy, &fixed, &again] {
        std::fs::remove_file(p).ok();
    }
}

/// Files that are no recording at all are refused by what they are, leniently read or not.
#[test]
fn an_empty_or_foreign_file_is_refused_by_what_it_is() {
    let empty = scratch("empty.mcap");
    std::fs::write(&empty, b"").expect("write");
    let text = scratch("text.mcap");
    std::fs::write(&text, b"hello, this is a text file\n").expect("write");
    for (p, says) in [(&empty, "empty"), (&text, "not an MCAP file")] {
        let e = Recording::recover(p).expect_err("refused");
        assert!(e.to_string().contains(says), "{e}");
        let e = recorder::recover::recover(p, &scratch("out.mcap")).expect_err("refused");
        assert!(e.to_string().contains(says), "{e}");
        std::fs::remove_file(p).ok();
    }
}

/// A recording from before CDR (JSON payloads, as this stack wrote them before) is refused
/// with a message that names its format, not misread.
#[test]
fn a_json_era_recording_is_refused_by_name() {
    let path = scratch("json-era.mcap");
    {
        let file = std::io::BufWriter::new(std::fs::File::create(&path).expect("create"));
        let mut w = mcap::Writer::new(file).expect("writer");
        let schema = w
            .add_schema("tita.RobotState", "jsonschema", b"{\"type\":\"object\"}")
            .expect("schema");
        let channel = w
            .add_channel(schema, "/robot_state", "json", &Default::default())
            .expect("channel");
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: 1,
            log_time: 1,
            publish_time: 1,
        };
        w.write_to_known_channel(&header, b"{\"time_s\":null}")
            .expect("message");
        w.finish().expect("finish");
    }
    let err = recorder::RecordingReader::open(&path)
        .and_then(|mut r| r.next_message())
        .expect_err("refused");
    let msg = err.to_string();
    assert!(
        matches!(err, recorder::RecorderError::JsonEra { .. }),
        "{msg}"
    );
    assert!(msg.contains("JSON payloads"), "{msg}");
    std::fs::remove_file(&path).ok();
}
