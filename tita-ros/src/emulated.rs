//! The robot side: an emulated TITA base's ROS 2 face, for a simulator standing in for the
//! robot. It subscribes to `LocomotionCmd`, keeps the newest command with its receive instant,
//! and publishes joint states, IMU, odometry and the fsm mode at the robot's rates from the
//! values its caller supplies.
//!
//! Same threading as the client: one DDS thread; the caller (the simulator loop) hands it the
//! newest [`RobotFeedback`] and reads the newest [`CommandInbox`] through wait-free triple
//! buffers, never blocking and never allocating.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use rand::rngs::SmallRng;
use rand::{RngExt, SeedableRng};
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token};
use ros2_client::{Publisher, Subscription};

use crate::client::{ros_now, Stamped};
use crate::command::{received_command, ReceivedCommand};
use crate::error::LinkError;
use crate::feedback::{
    imu_msg, joint_state_msg, odometry_msg, ImuSample, JointSample, OdometrySample,
};
use crate::fsm_mode::FsmMode;
use crate::msg::{type_names, Imu, JointState, LocomotionCmd, Odometry, StringMsg};
use crate::participant::{next_deadline, publisher_qos, subscription_qos, Participant};
use crate::settings::{LinkSettings, RobotSettings};
use crate::supervision::Stream;

/// What the emulated robot reports, supplied by its caller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotFeedback {
    pub joints: JointSample,
    pub imu: ImuSample,
    pub odometry: OdometrySample,
    pub fsm_mode: FsmMode,
    /// Per [`Stream`] (by [`Stream::index`]): whether it is published (`false` emulates a
    /// sensor that fell silent).
    pub publishing: [bool; 4],
}

impl RobotFeedback {
    /// Level and at rest, reporting `fsm_mode`, every stream published.
    pub fn at_rest(fsm_mode: FsmMode) -> Self {
        Self {
            joints: JointSample::default(),
            imu: ImuSample::default(),
            odometry: OdometrySample::default(),
            fsm_mode,
            publishing: [true; 4],
        }
    }
}

/// What arrived from the bridge.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CommandInbox {
    /// The newest valid command with its receive instant.
    pub newest: Option<Stamped<ReceivedCommand>>,
    /// Valid commands received, and rejected ones (undecodable, non-finite, bad fsm mode).
    pub received: u64,
    pub rejected: u64,
    /// Per [`Stream`]: samples published, and publications that failed.
    pub published: [u64; 4],
    pub publish_failures: u64,
    /// Per [`Stream`]: samples lost on purpose ([`RobotSettings::sample_loss`]).
    pub lost: [u64; 4],
}

/// The emulated base. Dropping it stops its DDS thread.
pub struct EmulatedBase {
    feedback: triple_buffer::Input<RobotFeedback>,
    inbox: triple_buffer::Output<CommandInbox>,
    silence_limit: Duration,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl EmulatedBase {
    /// Joins the domain as the robot and starts publishing `initial`.
    pub fn start(settings: &RobotSettings, initial: RobotFeedback) -> Result<Self, LinkError> {
        let plan = settings.clone();
        let (feedback, feedback_out) = triple_buffer::triple_buffer(&initial);
        let (inbox_in, inbox) = triple_buffer::triple_buffer(&CommandInbox::default());
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = mpsc::channel();
        let thread_stop = stop.clone();
        let thread = std::thread::Builder::new()
            .name("tita-ros-robot".into())
            .spawn(move || robot_thread(plan, feedback_out, inbox_in, thread_stop, ready_tx))
            .map_err(|e| LinkError::Thread(e.to_string()))?;
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(Self {
                feedback,
                inbox,
                silence_limit: settings.command_silence,
                stop,
                thread: Some(thread),
            }),
            Ok(Err(e)) => {
                let _ = thread.join();
                Err(e)
            }
            Err(_) => {
                let _ = thread.join();
                Err(LinkError::Thread(
                    "the DDS thread ended during set-up".into(),
                ))
            }
        }
    }

    /// Hands the newest robot state to the DDS thread (published at the robot's rates).
    /// Wait-free, allocation-free.
    pub fn set_feedback(&mut self, fb: RobotFeedback) {
        self.feedback.write(fb);
    }

    /// The newest commands and counters. Wait-free, allocation-free.
    pub fn inbox(&mut self) -> &CommandInbox {
        self.inbox.read()
    }

    /// How long no valid command arrived; `None` if none ever did.
    pub fn silence(&mut self, now: Instant) -> Option<Duration> {
        self.inbox()
            .newest
            .map(|c| now.saturating_duration_since(c.at))
    }

    /// The command to apply at `now` as the robot would: the newest one while the bridge keeps
    /// talking, `None` (stop: zero twist) after `robot_command_silence_s` of silence or before
    /// any command.
    pub fn active_command(&mut self, now: Instant) -> Option<ReceivedCommand> {
        let limit = self.silence_limit;
        self.inbox()
            .newest
            .filter(|c| now.saturating_duration_since(c.at) <= limit)
            .map(|c| c.value)
    }
}

impl Drop for EmulatedBase {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

struct RobotEndpoints {
    joints: Publisher<JointState>,
    imu: Publisher<Imu>,
    odometry: Publisher<Odometry>,
    fsm_mode: Publisher<StringMsg>,
    command: Subscription<LocomotionCmd>,
    _participant: Participant,
}

fn open_robot(link: &LinkSettings) -> Result<(RobotEndpoints, Poll), LinkError> {
    let mut p = Participant::open(link, "tita_emulated_base")?;
    let topics = &link.topics;
    let pub_qos = publisher_qos();
    let sub_qos = subscription_qos();
    let dds = |what: &'static str| {
        move |e: ros2_client::CreateError| LinkError::Dds {
            what,
            reason: e.to_string(),
        }
    };
    let t = p.topic(
        link,
        &topics.joint_states,
        type_names::JOINT_STATE,
        &pub_qos,
    )?;
    let joints = p
        .node
        .create_publisher(&t, Some(pub_qos.clone()))
        .map_err(dds("create the joint state publisher"))?;
    let t = p.topic(link, &topics.imu, type_names::IMU, &pub_qos)?;
    let imu = p
        .node
        .create_publisher(&t, Some(pub_qos.clone()))
        .map_err(dds("create the IMU publisher"))?;
    let t = p.topic(link, &topics.odometry, type_names::ODOMETRY, &pub_qos)?;
    let odometry = p
        .node
        .create_publisher(&t, Some(pub_qos.clone()))
        .map_err(dds("create the odometry publisher"))?;
    let t = p.topic(link, &topics.fsm_mode, type_names::STRING, &pub_qos)?;
    let fsm_mode = p
        .node
        .create_publisher(&t, Some(pub_qos))
        .map_err(dds("create the fsm mode publisher"))?;
    let t = p.topic(link, &topics.command, type_names::LOCOMOTION_CMD, &sub_qos)?;
    let mut command = p
        .node
        .create_subscription(&t, Some(sub_qos))
        .map_err(dds("subscribe to LocomotionCmd"))?;
    let poll = Poll::new().map_err(|e| LinkError::Thread(format!("mio poll: {e}")))?;
    poll.registry()
        .register(&mut command, Token(0), Interest::READABLE)
        .map_err(|e| LinkError::Thread(format!("mio register: {e}")))?;
    Ok((
        RobotEndpoints {
            joints,
            imu,
            odometry,
            fsm_mode,
            command,
            _participant: p,
        },
        poll,
    ))
}

fn robot_thread(
    plan: RobotSettings,
    mut feedback_out: triple_buffer::Output<RobotFeedback>,
    mut inbox_in: triple_buffer::Input<CommandInbox>,
    stop: Arc<AtomicBool>,
    ready: mpsc::Sender<Result<(), LinkError>>,
) {
    let (ep, mut poll) = match open_robot(&plan.link) {
        Ok(v) => v,
        Err(e) => {
            let _ = ready.send(Err(e));
            return;
        }
    };
    let _ = ready.send(Ok(()));
    let mut events = Events::with_capacity(8);
    let mut inbox = CommandInbox::default();
    let start = Instant::now();
    let mut deadlines = plan.feedback_periods.map(|p| start + p);
    let mut loss = SmallRng::seed_from_u64(plan.loss_seed);
    while !stop.load(Ordering::Relaxed) {
        let first = deadlines.iter().min().copied().unwrap_or(start);
        // Wake at least every 10 ms to notice `stop`.
        let timeout = first
            .saturating_duration_since(Instant::now())
            .min(Duration::from_millis(10));
        if poll.poll(&mut events, Some(timeout)).is_err() {
            std::thread::sleep(timeout.min(Duration::from_millis(1)));
        }
        let mut changed = false;
        for _ in 0..1024 {
            match ep.command.take() {
                Ok(Some((msg, _))) => {
                    match received_command(&msg) {
                        Ok(c) => {
                            inbox.received += 1;
                            inbox.newest = Some(Stamped {
                                value: c,
                                at: Instant::now(),
                            });
                        }
                        Err(_) => inbox.rejected += 1,
                    }
                    changed = true;
                }
                Ok(None) => break,
                Err(_) => {
                    inbox.rejected += 1;
                    changed = true;
                }
            }
        }
        let now = Instant::now();
        let fb = *feedback_out.read();
        for s in Stream::ALL {
            let i = s.index();
            if now < deadlines[i] {
                continue;
            }
            deadlines[i] = next_deadline(deadlines[i], plan.feedback_periods[i], now);
            if !fb.publishing[i] {
                continue;
            }
            if plan.sample_loss > 0.0 && loss.random::<f64>() < plan.sample_loss {
                inbox.lost[i] += 1;
                changed = true;
                continue;
            }
            let stamp = ros_now();
            let sent = match s {
                Stream::JointStates => ep
                    .joints
                    .publish(joint_state_msg(&fb.joints, &plan.link.joint_names, stamp))
                    .is_ok(),
                Stream::Imu => ep.imu.publish(imu_msg(&fb.imu, stamp)).is_ok(),
                Stream::Odometry => ep
                    .odometry
                    .publish(odometry_msg(&fb.odometry, stamp))
                    .is_ok(),
                Stream::FsmMode => ep
                    .fsm_mode
                    .publish(StringMsg {
                        data: fb.fsm_mode.as_str().to_owned(),
                    })
                    .is_ok(),
            };
            if sent {
                inbox.published[i] += 1;
            } else {
                inbox.publish_failures += 1;
            }
            changed = true;
        }
        if changed {
            inbox_in.write(inbox);
        }
    }
}
