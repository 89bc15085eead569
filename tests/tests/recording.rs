//! Recording, replay and live view against real services: `tita run` recording a lockstep run,
//! `tita replay` feeding it back through the planner node, and `planner-svc` and `sim-svc`
//! (real-time pace) in a private domain with `tita record` / `tita view` attached to them as
//! separate processes. Recordings are read back with the project's reader and with the `mcap`
//! crate's own reader; the live view is checked with a WebSocket client speaking the Foxglove
//! protocol.

use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use recorder::reader::Recording;
use serde_json::Value;
use shared_types::msg::{RobotState, Task, TaskKind, TaskMode, WholeBodyCommand};
use tita_ipc::{Domain, Inbox, Outbox};
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{ClientRequestBuilder, Message, WebSocket};

use tests::{scratch, tita, tita_run_short};

/// A child process, killed and reaped on drop.
struct Proc(Child);

impl Proc {
    fn start(bin: &Path, args: &[&str], log: PathBuf) -> Self {
        let f = std::fs::File::create(log).expect("log");
        Self(
            Command::new(bin)
                .args(args)
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(f)
                .spawn()
                .expect("spawn"),
        )
    }

    fn signal(&self, sig: libc::c_int) {
        let pid = libc::pid_t::try_from(self.0.id()).expect("pid");
        // SAFETY: plain kill(2) on our own child.
        unsafe { libc::kill(pid, sig) };
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.0.kill().ok();
        self.0.wait().ok();
    }
}

/// Both services running in real time in a private domain, a reach under way.
struct Stand {
    domain: String,
    dir: PathBuf,
    task: Task,
    tasks: Outbox<Task>,
    states: Inbox<RobotState>,
    commands: Inbox<WholeBodyCommand>,
    _observer: Domain,
    _sim: Proc,
    _planner: Proc,
}

impl Stand {
    fn start(test: &str) -> Self {
        let domain = format!("rec{}-{test}", std::process::id());
        let dir = scratch(test);
        let planner_bin = tests::workspace_binary("planner-svc", "planner-svc");
        let sim_bin = tests::workspace_binary("sim-svc", "sim-svc");
        let observer = Domain::open(&domain, "rec-observer").expect("domain");
        let mut states = observer.recorder::<RobotState>().expect("states");
        let mut commands = observer.recorder::<WholeBodyCommand>().expect("commands");
        let mut tasks: Outbox<Task> = observer.outbox().expect("tasks");
        let sim = Proc::start(
            &sim_bin,
            &["--domain", &domain, "--pace", "realtime"],
            dir.join("sim.log"),
        );
        let planner = Proc::start(
            &planner_bin,
            &["--domain", &domain],
            dir.join("planner.log"),
        );
        let t0 = Instant::now();
        let mut last = None;
        let mut answered = false;
        while !answered || last.is_none() {
            assert!(t0.elapsed() < Duration::from_secs(30), "services not up");
            states.drain(|s| last = Some(s)).expect("drain");
            commands.drain(|_| answered = true).expect("drain");
            std::thread::sleep(Duration::from_millis(5));
        }
        let start: RobotState = last.expect("a state");
        let task = Task {
            task_id: 77,
            target_m: planner_svc::reach::paper_reach_target(start.tcp_position_m),
            kind: TaskKind::Reach as u32,
            mode: TaskMode::Auto as u32,
            ..Task::default()
        };
        tasks.send(&task).expect("task");
        Self {
            domain,
            dir,
            task,
            tasks,
            states,
            commands,
            _observer: observer,
            _sim: sim,
            _planner: planner,
        }
    }

    /// Keeps the observer's inboxes empty and hands the task's history to new subscribers.
    fn tend(&mut self) {
        self.states.drain(|_| {}).expect("drain");
        self.commands.drain(|_| {}).expect("drain");
        self.tasks.update_connections().expect("connections");
    }

    fn tend_for(&mut self, d: Duration) {
        let t = Instant::now();
        while t.elapsed() < d {
            self.tend();
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

fn urdf_links() -> BTreeSet<String> {
    recorder::frames::FrameModel::from_urdf_str(tita_model::BUILTIN_URDF)
        .expect("model")
        .links()
        .map(str::to_owned)
        .collect()
}

/// The sequence numbers of one service's samples run without a hole from the first to the last.
fn assert_contiguous(name: &str, seqs: &[u64]) {
    assert!(!seqs.is_empty(), "{name}: nothing recorded");
    let first = seqs[0];
    let last = seqs[seqs.len() - 1];
    assert_eq!(
        seqs.len() as u64,
        last - first + 1,
        "{name}: {} messages for sequence numbers {first}..={last}",
        seqs.len()
    );
    assert!(seqs.windows(2).all(|w| w[1] == w[0] + 1), "{name}: order");
}

/// Messages per topic according to the `mcap` crate's own reader (strict for a finished file).
fn mcap_counts(path: &Path, finished: bool) -> BTreeMap<String, u64> {
    let bytes = std::fs::read(path).expect("bytes");
    let stream = if finished {
        mcap::MessageStream::new(&bytes)
    } else {
        mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
    }
    .expect("stream");
    let mut counts = BTreeMap::new();
    for m in stream {
        match m {
            Ok(m) => *counts.entry(m.channel.topic.clone()).or_insert(0) += 1,
            Err(e) if !finished => {
                println!("mcap stream ends at the torn tail: {e}");
                break;
            }
            Err(e) => panic!("mcap crate cannot read the finished file: {e}"),
        }
    }
    counts
}

/// `tita record` attached to a running stand for 2 s: every message of every service in order,
/// no gap, schemas and metadata present, a frame for every URDF link, the URDF itself, and the
/// `mcap` crate's reader agreeing on the counts.
#[test]
fn tita_record_attached_to_a_running_stand() {
    let mut stand = Stand::start("attach");
    stand.tend_for(Duration::from_millis(300));
    let out = stand.dir.join("stand.mcap");
    let mut rec = Command::new(tita())
        .args([
            "record",
            "--domain",
            &stand.domain,
            "--duration",
            "2",
            "--out",
        ])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("tita record");
    let t0 = Instant::now();
    while rec.try_wait().expect("wait").is_none() {
        assert!(t0.elapsed() < Duration::from_secs(30), "tita record hangs");
        stand.tend();
        std::thread::sleep(Duration::from_millis(5));
    }
    let output = rec.wait_with_output().expect("output");
    let stdout = String::from_utf8_lossy(&output.stdout);
    println!("{stdout}{}", String::from_utf8_lossy(&output.stderr));
    assert!(output.status.success(), "tita record failed");

    let r = Recording::read(&out).expect("a finished recording");
    assert!(!r.truncated);
    let state_seqs: Vec<u64> = r.states.iter().map(|s| s.header.seq).collect();
    let command_seqs: Vec<u64> = r.commands.iter().map(|c| c.header.seq).collect();
    let status_seqs: Vec<u64> = r.statuses.iter().map(|s| s.header.seq).collect();
    assert_contiguous("robot_state", &state_seqs);
    assert_contiguous("command", &command_seqs);
    assert_contiguous("planner_status", &status_seqs);
    assert!(r.sequence_events.is_empty(), "{:?}", r.sequence_events);
    // The task was sent before the recorder attached: its history reaches the recorder.
    assert_eq!(r.tasks.len(), 1);
    assert_eq!(r.tasks[0].task_id, stand.task.task_id);
    assert_eq!(r.tasks[0].target_m, stand.task.target_m);
    // Every command answers a recorded state (the first may answer one just before).
    let state_seqs: BTreeSet<u64> = r.states.iter().map(|s| s.header.seq).collect();
    let unanswered = r
        .commands
        .iter()
        .filter(|c| !state_seqs.contains(&c.answers_state_seq))
        .count();
    assert!(
        unanswered <= 2,
        "{unanswered} commands answer unrecorded states"
    );
    assert!(r.log_time_is_stamp);

    // The recorder's own counts, in the file, equal what is in it.
    let meta = &r.metadata[recorder::topics::SUMMARY_METADATA];
    assert_eq!(meta["robot_state.received"], r.states.len().to_string());
    assert_eq!(meta["robot_state.missing"], "0");
    assert_eq!(meta["command.received"], r.commands.len().to_string());
    assert_eq!(
        meta["planner_status.received"],
        r.statuses.len().to_string()
    );

    for (topic, schema) in [
        ("/robot_state", "tita_msgs/msg/RobotState"),
        ("/command", "tita_msgs/msg/WholeBodyCommand"),
        ("/planner_status", "tita_msgs/msg/PlannerStatus"),
        ("/task", "tita_msgs/msg/Task"),
    ] {
        let c = &r.channels[topic];
        assert_eq!(c.schema_name, schema);
        assert_eq!(c.schema_encoding, "ros2msg");
        assert_eq!(c.message_encoding, "cdr");
        let text = std::str::from_utf8(&c.schema).expect("ros2msg text");
        let stamp = text
            .lines()
            .find(|l| l.starts_with("uint64 stamp_ns"))
            .expect("the header's stamp");
        assert!(stamp.ends_with(", ns."), "{stamp}");
        assert_eq!(c.metadata["domain"], stand.domain);
        assert_eq!(
            c.metadata["protocol_version"],
            shared_types::PROTOCOL_VERSION.to_string()
        );
    }
    assert_eq!(r.framed_links, urdf_links(), "a frame for every URDF link");
    assert!(r.transform_messages > 0);
    assert_eq!(
        r.robot_description.as_deref(),
        Some(tita_model::BUILTIN_URDF)
    );
    assert!(r.channels["/markers"].messages > 0);

    let counts = mcap_counts(&out, true);
    assert_eq!(counts["/robot_state"], r.states.len() as u64);
    assert_eq!(counts["/command"], r.commands.len() as u64);
    assert_eq!(counts["/planner_status"], r.statuses.len() as u64);
    assert_eq!(counts["/task"], 1);
    assert_eq!(counts["/tf"], r.transform_messages);

    // Attached to a planner that was already running: the replay says why it cannot be exact.
    let (ok, v) = tita_replay(
        out.to_str().expect("utf-8"),
        &[],
        &stand.dir.join("replay.json"),
    );
    assert_eq!(v["starts_mid_run"], true, "{v:#}");
    assert_eq!(
        ok,
        v["identical"] == true,
        "the exit status says whether it is identical"
    );
}

/// Starts `tita record` without a duration and waits until a flushed chunk holds states.
fn start_recorder(stand: &mut Stand, out: &Path, log: &str) -> Proc {
    let p = Proc::start(
        &tita(),
        &[
            "record",
            "--domain",
            &stand.domain,
            "--out",
            out.to_str().expect("utf-8 path"),
        ],
        stand.dir.join(log),
    );
    let t0 = Instant::now();
    loop {
        assert!(t0.elapsed() < Duration::from_secs(30), "nothing flushed");
        stand.tend_for(Duration::from_millis(200));
        if Recording::recover(out).is_ok_and(|r| r.states.len() > 10) {
            break;
        }
    }
    p
}

/// A SIGKILLed recorder leaves a file whose flushed chunks both readers recover; Ctrl-C
/// (SIGINT) closes the file properly.
#[test]
fn killed_recorder_leaves_a_recoverable_file_and_ctrl_c_closes_it() {
    let mut stand = Stand::start("kill");
    let killed = stand.dir.join("killed.mcap");
    let p = start_recorder(&mut stand, &killed, "killed.log");
    p.signal(libc::SIGKILL);
    drop(p);
    let err = Recording::read(&killed).expect_err("a killed recording has no footer");
    println!("strict read: {err}");
    let r = Recording::recover(&killed).expect("recover");
    assert!(r.truncated);
    assert_contiguous(
        "robot_state",
        &r.states.iter().map(|s| s.header.seq).collect::<Vec<_>>(),
    );
    let counts = mcap_counts(&killed, false);
    assert_eq!(counts["/robot_state"], r.states.len() as u64);
    // `tita recover` makes a complete file of it: the mcap crate's strict reader opens it.
    let fixed = stand.dir.join("fixed.mcap");
    let recover = || {
        Command::new(tita())
            .arg("recover")
            .arg(&killed)
            .arg("--out")
            .arg(&fixed)
            .output()
            .expect("tita recover")
    };
    let out = recover();
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && said.contains("ended before its footer"),
        "{said}"
    );
    assert_eq!(
        mcap_counts(&fixed, true)["/robot_state"],
        r.states.len() as u64
    );
    // It refuses to overwrite what exists.
    assert!(!recover().status.success());

    let closed = stand.dir.join("closed.mcap");
    let mut p = start_recorder(&mut stand, &closed, "closed.log");
    p.signal(libc::SIGINT);
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = p.0.try_wait().expect("wait") {
            break s;
        }
        assert!(t0.elapsed() < Duration::from_secs(10), "SIGINT ignored");
        stand.tend();
        std::thread::sleep(Duration::from_millis(5));
    };
    assert!(status.success(), "{status}");
    let r = Recording::read(&closed).expect("Ctrl-C leaves a finished file");
    assert!(!r.truncated);
    assert!(r.sequence_events.is_empty(), "{:?}", r.sequence_events);
    assert_eq!(
        mcap_counts(&closed, true)["/robot_state"],
        r.states.len() as u64
    );
}

type Client = WebSocket<MaybeTlsStream<TcpStream>>;

fn connect(port: u16) -> Client {
    let uri: tungstenite::http::Uri = format!("ws://127.0.0.1:{port}").parse().expect("uri");
    let req = ClientRequestBuilder::new(uri).with_sub_protocol("foxglove.sdk.v1");
    let (ws, _) = tungstenite::connect(req).expect("WebSocket connection");
    if let MaybeTlsStream::Plain(s) = ws.get_ref() {
        s.set_read_timeout(Some(Duration::from_secs(2)))
            .expect("timeout");
    }
    ws
}

/// Reads the server's advertisements until every topic in `want` is advertised: topic → id.
fn advertised(ws: &mut Client, want: &[&str]) -> BTreeMap<String, u64> {
    let mut channels = BTreeMap::new();
    let t0 = Instant::now();
    while !want.iter().all(|t| channels.contains_key(*t)) {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "advertised only {channels:?}"
        );
        let Ok(Message::Text(text)) = ws.read() else {
            continue;
        };
        let v: Value = serde_json::from_str(&text).expect("JSON");
        if v["op"] == "advertise" {
            for c in v["channels"].as_array().expect("channels") {
                let topic = c["topic"].as_str().expect("topic").to_owned();
                if topic.starts_with("/robot_state") || topic == "/command" {
                    assert_eq!(c["encoding"], "cdr");
                    assert_eq!(c["schemaEncoding"], "ros2msg");
                }
                channels.insert(topic, c["id"].as_u64().expect("id"));
            }
        }
    }
    channels
}

fn subscribe(ws: &mut Client, channels: &BTreeMap<String, u64>) -> BTreeMap<u32, String> {
    let mut subs = BTreeMap::new();
    let list: Vec<Value> = channels
        .iter()
        .enumerate()
        .map(|(i, (topic, id))| {
            subs.insert(i as u32 + 1, topic.clone());
            serde_json::json!({"id": i + 1, "channelId": id})
        })
        .collect();
    let msg = serde_json::json!({"op": "subscribe", "subscriptions": list});
    ws.send(Message::Text(msg.to_string().into()))
        .expect("subscribe");
    subs
}

/// `tita view` advertises every channel to a Foxglove-protocol client and streams them; a viewer
/// that stops reading makes it lower the rate and say so.
#[test]
fn tita_view_serves_the_channels_live() {
    let mut stand = Stand::start("view");
    let mut view = Command::new(tita())
        .args([
            "view",
            "--domain",
            &stand.domain,
            "--port",
            "0",
            "--backlog",
            "16",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("tita view");
    let stdout = view.stdout.take().expect("stdout");
    let line = BufReader::new(stdout)
        .lines()
        .next()
        .expect("a line")
        .expect("utf-8");
    println!("{line}");
    let port = live_view_port(&line);
    let (err_tx, err_rx) = mpsc::channel::<String>();
    let stderr = view.stderr.take().expect("stderr");
    std::thread::spawn(move || {
        for l in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = err_tx.send(l);
        }
    });
    let view = Proc(view);

    let topics = [
        "/robot_state",
        "/command",
        "/planner_status",
        "/task",
        "/recorder/gap",
        "/robot_description",
        "/tf",
        "/markers",
    ];
    let mut ws = connect(port);
    let channels = advertised(&mut ws, &topics);
    let subs = subscribe(&mut ws, &channels);
    let mut seen: BTreeMap<String, u64> = BTreeMap::new();
    let mut a_state = None;
    let t0 = Instant::now();
    let needed = ["/robot_state", "/command", "/tf", "/robot_description"];
    while !needed.iter().all(|t| seen.contains_key(*t)) {
        assert!(t0.elapsed() < Duration::from_secs(30), "received {seen:?}");
        stand.tend();
        let Ok(Message::Binary(data)) = ws.read() else {
            continue;
        };
        // Message data: opcode 1, subscription id (u32 LE), log time (u64 LE), payload.
        if data.first() != Some(&1) || data.len() < 13 {
            continue;
        }
        let sub = u32::from_le_bytes(data[1..5].try_into().expect("4 bytes"));
        let topic = subs.get(&sub).cloned().unwrap_or_default();
        if topic == "/robot_state" && a_state.is_none() {
            let s: RobotState = recorder::cdr::decode(&data[13..]).expect("a RobotState");
            let stamp = u64::from_le_bytes(data[5..13].try_into().expect("8 bytes"));
            assert_eq!(stamp, s.header.stamp_ns, "log time is the header's stamp");
            a_state = Some(s);
        }
        *seen.entry(topic).or_insert(0) += 1;
    }
    println!("received {seen:?}");
    assert!(a_state.expect("a state").header.seq > 0);
    ws.close(None).ok();
    ws.flush().ok();

    // A viewer that subscribes to everything and then reads nothing.
    let mut stalled = connect(port);
    let channels = advertised(&mut stalled, &topics);
    subscribe(&mut stalled, &channels);
    let t0 = Instant::now();
    let mut said = None;
    while said.is_none() {
        assert!(
            t0.elapsed() < Duration::from_secs(90),
            "tita view never lowered the rate for a stalled viewer"
        );
        stand.tend();
        while let Ok(l) = err_rx.try_recv() {
            println!("tita view: {l}");
            if l.contains("falls behind") {
                said = Some(l);
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    drop(stalled);
    drop(view);
}

/// A lockstep run's `run.mcap`, read back: every state the simulator published and every
/// command and status the planner published, none missing, the same cycles as `run.csv`.
#[test]
fn lockstep_run_is_recorded_cycle_for_cycle() {
    let v = tita_run_short("rec-lockstep", &["reach", "--duration", "2"]);
    let cycles = v["cycles"].as_u64().expect("cycles");
    let file = v["artifacts"]["recording"]["file"]
        .as_str()
        .expect("a recording")
        .to_owned();
    let r = Recording::read(Path::new(&file)).expect("a finished recording");
    assert!(r.sequence_events.is_empty(), "{:?}", r.sequence_events);
    // The simulator numbers its states from 1: all of them are in the file, in order.
    let state_seqs: Vec<u64> = r.states.iter().map(|s| s.header.seq).collect();
    assert_contiguous("robot_state", &state_seqs);
    assert_eq!(state_seqs[0], 1);
    // Lockstep: the planner answered every state but those published while it was stopped.
    let commands = r.commands.len() as u64;
    assert_eq!(r.statuses.len() as u64, commands);
    assert_contiguous(
        "command",
        &r.commands.iter().map(|c| c.header.seq).collect::<Vec<_>>(),
    );
    let last = r.statuses.last().expect("a status");
    assert_eq!(
        last.solved_cycles + last.relaxed_cycles + last.failed_cycles,
        commands,
        "the planner's own cycle count"
    );
    assert!(
        commands >= cycles && r.states.len() as u64 >= cycles,
        "{commands} commands, {} states for {cycles} cycles",
        r.states.len()
    );
    // The run's cycles are the recording's first states, answered in order.
    for (k, c) in r.commands.iter().take(cycles as usize).enumerate() {
        assert_eq!(c.answers_state_seq, k as u64 + 1);
    }
    let csv = std::fs::read_to_string(v["artifacts"]["csv"].as_str().expect("csv")).expect("csv");
    assert_eq!(csv.lines().count() as u64, cycles + 1);
    for (line, s) in csv.lines().skip(1).zip(&r.states) {
        let t: f64 = line
            .split(',')
            .next()
            .expect("time")
            .parse()
            .expect("number");
        assert_eq!(format!("{t:.4}"), format!("{:.4}", s.time_s));
    }
    // The counts the recording reports in result.json are what the file holds.
    let messages = &v["artifacts"]["recording"]["messages"];
    assert_eq!(messages["robot_state"], r.states.len() as u64);
    assert_eq!(messages["command"], commands);
    assert_eq!(
        r.tasks.len() as u64,
        messages["task"].as_u64().expect("tasks")
    );
    assert!(!r.tasks.is_empty() && r.tasks.iter().all(|t| t.task_id == 1));
    assert!(r.log_time_is_stamp);
    assert_eq!(r.framed_links, urdf_links());
    let counts = mcap_counts(Path::new(&file), true);
    assert_eq!(counts["/robot_state"], r.states.len() as u64);
    // The MCAP project's own Python readers decode every channel from its schema alone, to the
    // same bits.
    independent_decoder_agrees(Path::new(&file), &r);

    // `tita plot` draws the run's figure from it.
    let png = Path::new(&file).with_extension("replot.png");
    let out = Command::new(tita())
        .arg("plot")
        .arg(&file)
        .arg("--out")
        .arg(&png)
        .output()
        .expect("tita plot");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(&std::fs::read(&png).expect("png")[1..4], b"PNG");
}

/// The IEEE-754 bits of `x`, as the Python oracle prints them.
fn bits(x: f64) -> String {
    format!("{:016x}", x.to_bits())
}

fn bits_of(v: &[f64]) -> Value {
    v.iter().map(|x| Value::from(bits(*x))).collect()
}

/// Reads `file` with the Python oracle (`mcap`, `mcap-ros2-support`, `mcap-protobuf-support`
/// from PyPI) and compares what it decoded on every channel with `r`, this project's reading.
fn independent_decoder_agrees(file: &Path, r: &Recording) {
    let venv = Path::new(env!("CARGO_TARGET_TMPDIR")).join("mcap-oracle-venv");
    let Some(python) = tests::oracle_python(
        &venv,
        &[
            "mcap==1.3.0",
            "mcap-ros2-support==0.5.7",
            "mcap-protobuf-support==0.5.4",
        ],
    ) else {
        return;
    };
    let out = Command::new(python)
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/oracle/read_recording.py"
        ))
        .arg(file)
        .output()
        .expect("the oracle runs");
    assert!(
        out.status.success(),
        "read_recording.py failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let py: Value = serde_json::from_slice(&out.stdout).expect("oracle JSON");
    // Every channel of the file, with its schema and every message decoded.
    let channels: BTreeSet<&str> = r.channels.keys().map(String::as_str).collect();
    let decoded: BTreeSet<&str> = py
        .as_object()
        .expect("topics")
        .keys()
        .map(String::as_str)
        .collect();
    assert_eq!(decoded, channels, "channels the oracle decoded");
    for (topic, c) in &r.channels {
        assert_eq!(py[topic]["messages"], c.messages, "{topic}: messages");
        assert_eq!(
            py[topic]["schema"],
            c.schema_name.as_str(),
            "{topic}: schema"
        );
    }
    let state = |s: &RobotState| {
        serde_json::json!({
            "seq": s.header.seq,
            "time_s": bits(s.time_s),
            "leg_q_rad": bits_of(&s.leg_q_rad),
            "tcp_position_m": bits_of(&s.tcp_position_m),
            "flags": s.flags,
        })
    };
    let command = |c: &WholeBodyCommand| {
        serde_json::json!({
            "seq": c.header.seq,
            "answers_state_seq": c.answers_state_seq,
            "qdd": bits_of(&c.qdd),
            "arm_q_rad": bits_of(&c.arm_q_rad),
            "mode": c.mode,
        })
    };
    let first_last = |topic: &str, first: Value, last: Value, seq_sum: u64| {
        assert_eq!(py[topic]["first"], first, "{topic}: first message");
        assert_eq!(py[topic]["last"], last, "{topic}: last message");
        assert_eq!(py[topic]["seq_sum"], seq_sum, "{topic}: sequence numbers");
    };
    let (s0, s1) = (&r.states[0], r.states.last().expect("a state"));
    first_last(
        "/robot_state",
        state(s0),
        state(s1),
        r.states.iter().map(|s| s.header.seq).sum(),
    );
    let (c0, c1) = (&r.commands[0], r.commands.last().expect("a command"));
    first_last(
        "/command",
        command(c0),
        command(c1),
        r.commands.iter().map(|c| c.header.seq).sum(),
    );
    let t = r.tasks.last().expect("a task");
    assert_eq!(py["/task"]["last"]["target_m"], bits_of(&t.target_m));
    let st = r.statuses.last().expect("a status");
    assert_eq!(
        py["/planner_status"]["last"]["ee_desired_m"],
        bits_of(&st.ee_desired_m)
    );
    assert_eq!(
        py["/robot_description"]["last"]["chars"],
        r.robot_description.as_deref().map_or(0, str::len)
    );
    // One transform per URDF link in every /tf message.
    assert_eq!(py["/tf"]["last"]["transforms"], r.framed_links.len());
}

/// Runs `tita replay` and returns its report.
fn tita_replay(file: &str, extra: &[&str], json: &Path) -> (bool, Value) {
    let out = Command::new(tita())
        .args(extra)
        .arg("replay")
        .arg(file)
        .arg("--json")
        .arg(json)
        .output()
        .expect("tita replay");
    println!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value =
        serde_json::from_str(&std::fs::read_to_string(json).expect("replay JSON")).expect("JSON");
    (out.status.success(), v)
}

/// Records a lockstep run toward `target` and replays it with the recorded configuration:
/// every command bit-identical.
fn replay_is_bit_identical(test: &str, target: &str) -> (String, Value) {
    let v = tita_run_short(test, &["reach", "--target", target, "--duration", "3"]);
    let file = v["artifacts"]["recording"]["file"]
        .as_str()
        .expect("a recording")
        .to_owned();
    let commands = v["artifacts"]["recording"]["messages"]["command"]
        .as_u64()
        .expect("commands");
    let json = scratch(test).join("replay.json");
    let (ok, r) = tita_replay(&file, &[], &json);
    assert!(ok, "tita replay failed");
    assert_eq!(r["identical"], true, "{r:#}");
    assert_eq!(r["compared"].as_u64(), Some(commands));
    assert!(r["first_divergence"].is_null());
    assert_eq!(r["starts_mid_run"], false);
    assert!(r["cycles_per_s"].as_f64().expect("speed") > 0.0);
    (file, v)
}

/// The paper's reach, replayed: bit-identical; with an overlay that changes the EE gain the
/// replay names the first divergent cycle and field and writes the replayed commands and a
/// figure of recorded vs replayed.
#[test]
fn replay_of_a_recorded_reach_is_bit_identical() {
    let (file, _) = replay_is_bit_identical("replay-reach", "2.0,0.0,0.8");
    let dir = scratch("replay-reach-overlay");
    let overlay = dir.join("overlay.toml");
    std::fs::write(&overlay, "[planner]\nee_kp = 300.0\n").expect("overlay");
    let json = dir.join("replay.json");
    let (ok, r) = tita_replay(
        &file,
        &["--config", overlay.to_str().expect("utf-8")],
        &json,
    );
    assert!(ok, "a replay with an overlay reports, it does not fail");
    assert_eq!(r["identical"], false, "{r:#}");
    let d = &r["first_divergence"];
    assert!(
        d["cycle"].as_u64().is_some() && d["field"].as_str().is_some(),
        "{r:#}"
    );
    let replayed = Recording::read(Path::new(r["replay_mcap"].as_str().expect("replay.mcap")))
        .expect("the replay's MCAP");
    assert_eq!(
        replayed.channels["/replay/command"].messages,
        r["compared"].as_u64().expect("compared")
    );
    let png = std::fs::read(r["plot"].as_str().expect("plot")).expect("png");
    assert_eq!(&png[1..4], b"PNG");
}

/// A target above the robot's reach (the planner drives to the closest reachable point),
/// replayed: bit-identical.
#[test]
fn replay_of_a_recorded_unreachable_target_is_bit_identical() {
    let (_, v) = replay_is_bit_identical("replay-unreachable", "1.0,0.0,1.6");
    assert_eq!(v["planner"]["target_unreachable"], true, "{v:#}");
}

/// `tita run --live` serves the run's channels while it runs: a WebSocket client sees them
/// advertised and receives states; the run's own recording is complete.
#[test]
fn tita_run_live_serves_the_run() {
    let dir = scratch("run-live");
    let domain = format!("e2e{}-run-live", std::process::id());
    let (mut run, port, rest) = start_live_run(&dir, &domain, &["--duration", "6"]);
    let mut ws = connect(port);
    let channels = advertised(&mut ws, &["/robot_state", "/command", "/tf", "/markers"]);
    let subs = subscribe(&mut ws, &channels);
    let t0 = Instant::now();
    let mut states = 0;
    while states < 10 {
        assert!(t0.elapsed() < Duration::from_secs(20), "no live state");
        let Ok(Message::Binary(data)) = ws.read() else {
            continue;
        };
        if data.first() == Some(&1) && data.len() > 13 {
            let sub = u32::from_le_bytes(data[1..5].try_into().expect("4 bytes"));
            if subs.get(&sub).map(String::as_str) == Some("/robot_state") {
                let _: RobotState = recorder::cdr::decode(&data[13..]).expect("a RobotState");
                states += 1;
            }
        }
    }
    ws.close(None).ok();
    drop(ws);
    let status = run.0.wait().expect("wait");
    let out = rest.join().expect("stdout reader").join("\n");
    println!("{out}");
    assert!(status.success(), "{status}");
    let file = dir.join("run.mcap");
    let r = Recording::read(&file).expect("the run's recording");
    assert!(r.sequence_events.is_empty(), "{:?}", r.sequence_events);
    assert_contiguous(
        "robot_state",
        &r.states.iter().map(|s| s.header.seq).collect::<Vec<_>>(),
    );
    // A real-time run replays bit-identically too: the states the planner never took
    // (overtaken by a newer one) have no recorded answer and are skipped.
    let (ok, v) = tita_replay(file.to_str().expect("utf-8"), &[], &dir.join("replay.json"));
    assert!(ok && v["identical"] == true, "{v:#}");
    assert_eq!(v["starts_mid_run"], false);
    assert_eq!(v["compared"].as_u64(), Some(r.commands.len() as u64));
}

/// Starts `tita run stand --pace realtime --live --live-port 0 ARGS` into `dir`: the run, the
/// live view's port from its first line, and a thread reading the rest of its output to the
/// end (so that the run never blocks on a full pipe).
fn start_live_run(
    dir: &Path,
    domain: &str,
    args: &[&str],
) -> (Proc, u16, std::thread::JoinHandle<Vec<String>>) {
    let mut run = Command::new(tita())
        .args([
            "run",
            "stand",
            "--pace",
            "realtime",
            "--live",
            "--live-port",
            "0",
        ])
        .args(args)
        .args(["--domain", domain, "--out"])
        .arg(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("tita run --live");
    let stdout = run.stdout.take().expect("stdout");
    let mut lines = BufReader::new(stdout).lines();
    let line = lines.next().expect("a line").expect("utf-8");
    println!("{line}");
    let port = live_view_port(&line);
    let rest = std::thread::spawn(move || lines.map_while(Result::ok).collect::<Vec<_>>());
    (Proc(run), port, rest)
}

/// The port of the live view's `ws://127.0.0.1:PORT` in the first line a command printed.
fn live_view_port(line: &str) -> u16 {
    line.split("ws://127.0.0.1:")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("no port in {line:?}"))
}

/// `tita plot`, `tita replay` and `tita recover` on an empty file or a text file renamed `.mcap`
/// exit non-zero saying what the file is (`tita plot` wrote an empty figure and exited 0 before).
#[test]
fn tools_refuse_files_that_are_no_recording() {
    let dir = tests::scratch("no-recording");
    let empty = dir.join("empty.mcap");
    std::fs::write(&empty, b"").expect("write");
    let text = dir.join("text.mcap");
    std::fs::write(&text, b"time,x\n0,1\n").expect("write");
    for (file, says) in [(&empty, "empty"), (&text, "not an MCAP file")] {
        for tool in ["plot", "replay", "recover"] {
            let out = Command::new(tita())
                .arg(tool)
                .arg(file)
                .output()
                .expect("tita runs");
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(!out.status.success(), "tita {tool} {}", file.display());
            assert!(err.contains(says), "tita {tool}: {err}");
        }
    }
    assert!(!dir.join("empty.png").exists() && !dir.join("text.png").exists());
}

/// `tita run --live --live-tasks`: a viewer that advertises the client channel `/task_request`
/// and publishes a JSON request (as Foxglove's Publish panel does) gives the run a task, which
/// settles; a malformed request is refused, named, and fails the run.
#[test]
fn tita_run_live_tasks_takes_targets_from_the_viewer() {
    let dir = scratch("run-live-tasks");
    let domain = format!("e2e{}-live-tasks", std::process::id());
    let (mut run, port, rest) = start_live_run(&dir, &domain, &["--duration", "8", "--live-tasks"]);
    let mut ws = connect(port);
    // The request channel is advertised with its JSON schema.
    let t0 = Instant::now();
    let schema = loop {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "no /task_request advertised"
        );
        let Ok(Message::Text(text)) = ws.read() else {
            continue;
        };
        let v: Value = serde_json::from_str(&text).expect("JSON");
        let found = v["channels"]
            .as_array()
            .and_then(|cs| cs.iter().find(|c| c["topic"] == "/task_request").cloned());
        if let Some(c) = found {
            break c;
        }
    };
    assert_eq!(schema["encoding"], "json", "{schema}");
    assert_eq!(schema["schemaName"], "tita.TaskRequest", "{schema}");
    assert!(
        schema["schema"].as_str().unwrap_or("").contains("target"),
        "{schema}"
    );
    let advertise = serde_json::json!({"op": "advertise", "channels": [{
        "id": 7, "topic": "/task_request", "encoding": "json", "schemaName": "tita.TaskRequest"}]});
    ws.send(Message::Text(advertise.to_string().into()))
        .expect("advertise");
    let publish = |ws: &mut Client, payload: &str| {
        let mut frame = vec![1u8];
        frame.extend_from_slice(&7u32.to_le_bytes());
        frame.extend_from_slice(payload.as_bytes());
        ws.send(Message::Binary(frame.into())).expect("publish");
    };
    std::thread::sleep(Duration::from_millis(300));
    publish(
        &mut ws,
        r#"{"target": [0.9, -0.1, 0.8], "duration_s": 2.5}"#,
    );
    publish(&mut ws, r#"{"target": [0.9, -0.1]}"#);
    ws.close(None).ok();
    drop(ws);
    let status = run.0.wait().expect("wait");
    let out = rest.join().expect("stdout reader").join("\n");
    println!("{out}");
    let result = tests::result_json(&dir);
    assert!(!status.success(), "the malformed request fails the run");
    let problems = result["problems"].to_string();
    assert!(
        problems.contains(
            "task requests from the live view refused: 1 (the first: not a tita.TaskRequest"
        ),
        "{problems}"
    );
    let task = result["tasks"]
        .as_array()
        .and_then(|t| t.iter().find(|t| t["task_id"].as_u64() == Some(1 << 16)))
        .cloned()
        .unwrap_or(Value::Null);
    assert_eq!(task["state"], "settled", "{}", result["tasks"]);
    assert!(
        out.contains("requested by the live view: reach to 0.900, -0.100, 0.800 m"),
        "{out}"
    );
}
