//! The bridge side: a base client that publishes `LocomotionCmd` at the configured rate and
//! keeps the newest joint states, IMU, odometry and fsm mode with their receive instants.
//!
//! All DDS work runs on one thread of its own. The control loop talks to it through two
//! wait-free triple buffers (single writer, single reader, no locks, no allocation):
//! * feedback (DDS thread → loop): a `Copy` [`BaseFeedback`] snapshot, rewritten whenever a
//!   message arrives or a command is published; [`BaseClient::feedback`] returns the newest one;
//! * commands (loop → DDS thread): the newest [`BaseCommand`] with the instant it was given, read
//!   by the DDS thread at every publish tick.
//!
//! Neither side ever waits for the other: a reader always gets the newest complete snapshot, a
//! writer never blocks. The DDS thread runs the [`LinkSupervisor`] at every tick (start-up wait,
//! stale-feedback fault, hold) and publishes its decision.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token};
use ros2_client::{Publisher, Subscription};

use crate::command::locomotion_cmd;
use crate::error::LinkError;
use crate::feedback::{
    imu_sample, joint_sample, odometry_sample, ImuSample, JointSample, OdometrySample,
};
use crate::fsm_mode::FsmMode;
use crate::msg::{type_names, Imu, JointState, LocomotionCmd, Odometry, StringMsg, Time};
use crate::participant::{next_deadline, publisher_qos, subscription_qos, Participant};
use crate::settings::{ClientSettings, LinkSettings};
use crate::supervision::{
    BaseCommand, BaseLimits, BasePhase, CommandError, LinkSupervisor, Setpoint, Stream, StreamTimes,
};

/// A value with the instant it was received (or published).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stamped<T> {
    pub value: T,
    pub at: Instant,
}

/// Counters of the link, since start.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// `LocomotionCmd` samples published, and publications that failed.
    pub commands_published: u64,
    pub publish_failures: u64,
    /// Per [`Stream`] (by [`Stream::index`]): messages used, and messages rejected (undecodable
    /// or invalid content).
    pub received: [u64; 4],
    pub rejected: [u64; 4],
}

/// The newest feedback of the base, as the control loop sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaseFeedback {
    pub joints: Option<Stamped<JointSample>>,
    pub imu: Option<Stamped<ImuSample>>,
    pub odometry: Option<Stamped<OdometrySample>>,
    pub fsm_mode: Option<Stamped<FsmMode>>,
    /// The supervision's phase at the last publish tick.
    pub phase: BasePhase,
    /// The last published setpoint, with its publish instant.
    pub last_published: Option<Stamped<Setpoint>>,
    /// When the command behind the last published setpoint was handed over
    /// ([`BaseClient::command`]'s `now`); `None` for a hold. With `last_published` it gives
    /// the hand-over-to-publish latency.
    pub last_published_command_at: Option<Instant>,
    pub stats: LinkStats,
}

impl Default for BaseFeedback {
    fn default() -> Self {
        Self {
            joints: None,
            imu: None,
            odometry: None,
            fsm_mode: None,
            phase: BasePhase::WaitingForRobot,
            last_published: None,
            last_published_command_at: None,
            stats: LinkStats::default(),
        }
    }
}

impl BaseFeedback {
    /// When `s` last arrived.
    pub fn received_at(&self, s: Stream) -> Option<Instant> {
        match s {
            Stream::JointStates => self.joints.map(|v| v.at),
            Stream::Imu => self.imu.map(|v| v.at),
            Stream::Odometry => self.odometry.map(|v| v.at),
            Stream::FsmMode => self.fsm_mode.map(|v| v.at),
        }
    }

    /// How long ago `s` last arrived; `None` if never.
    pub fn age(&self, s: Stream, now: Instant) -> Option<Duration> {
        self.received_at(s)
            .map(|t| now.saturating_duration_since(t))
    }

    fn stream_times(&self) -> StreamTimes {
        StreamTimes {
            received_at: Stream::ALL.map(|s| self.received_at(s)),
            fsm_mode: self.fsm_mode.map(|m| m.value),
        }
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct CommandSlot {
    command: Option<(Instant, BaseCommand)>,
    resets: u32,
}

/// The bridge's handle on the base. Owned by the control loop; dropping it stops the DDS thread.
pub struct BaseClient {
    feedback: triple_buffer::Output<BaseFeedback>,
    commands: triple_buffer::Input<CommandSlot>,
    slot: CommandSlot,
    limits: BaseLimits,
    rejected_commands: u64,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl BaseClient {
    /// Joins the domain and starts the DDS thread. Returns once the participant, the publisher
    /// and the subscriptions exist (not once the robot is seen: see [`Self::wait_until_ready`]).
    pub fn start(settings: &ClientSettings) -> Result<Self, LinkError> {
        let plan = settings.clone();
        let limits = settings.limits;
        let (feedback_in, feedback) = triple_buffer::triple_buffer(&BaseFeedback::default());
        let (commands, commands_out) = triple_buffer::triple_buffer(&CommandSlot::default());
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = mpsc::channel();
        let thread_stop = stop.clone();
        let thread = std::thread::Builder::new()
            .name("tita-ros-client".into())
            .spawn(move || client_thread(plan, feedback_in, commands_out, thread_stop, ready_tx))
            .map_err(|e| LinkError::Thread(e.to_string()))?;
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(Self {
                feedback,
                commands,
                slot: CommandSlot::default(),
                limits,
                rejected_commands: 0,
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

    /// The newest feedback snapshot. Wait-free, allocation-free: safe in the control loop.
    pub fn feedback(&mut self) -> &BaseFeedback {
        self.feedback.read()
    }

    /// Hands the loop's newest command, given at `now`, to the DDS thread, which publishes it
    /// at its next tick if the base is ready. A command the robot would not accept is rejected
    /// and counted; the previous one then ages out into a hold. Wait-free, allocation-free.
    pub fn command(&mut self, cmd: BaseCommand, now: Instant) -> Result<(), CommandError> {
        if let Err(e) = self.limits.check(&cmd) {
            self.rejected_commands += 1;
            return Err(e);
        }
        self.slot.command = Some((now, cmd));
        self.commands.write(self.slot);
        Ok(())
    }

    /// Commands rejected by [`Self::command`] since start.
    pub fn rejected_commands(&self) -> u64 {
        self.rejected_commands
    }

    /// Clears a latched fault: the client waits for fresh feedback and a ready mode again.
    pub fn reset(&mut self) {
        self.slot.resets = self.slot.resets.wrapping_add(1);
        self.commands.write(self.slot);
    }

    /// Blocks (sleeping, start-up only) until the phase is `Ready`; a fault (including the
    /// start-up timeout of the configuration) or `timeout` is an error naming the reason.
    pub fn wait_until_ready(&mut self, timeout: Duration) -> Result<(), LinkError> {
        let start = Instant::now();
        loop {
            match self.feedback().phase {
                BasePhase::Ready => return Ok(()),
                BasePhase::Fault(f) => return Err(LinkError::NotReady(f.to_string())),
                BasePhase::WaitingForRobot if start.elapsed() > timeout => {
                    return Err(LinkError::NotReady(format!(
                        "no fresh feedback with a ready fsm mode within {:.1} s",
                        timeout.as_secs_f64()
                    )))
                }
                BasePhase::WaitingForRobot => std::thread::sleep(Duration::from_millis(5)),
            }
        }
    }
}

impl Drop for BaseClient {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The robot's clock is the wall clock: ROS stamps are Unix time.
pub(crate) fn ros_now() -> Time {
    Time::from_unix_duration(
        SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .unwrap_or_default(),
    )
}

struct ClientEndpoints {
    command: Publisher<LocomotionCmd>,
    joints: Subscription<JointState>,
    imu: Subscription<Imu>,
    odometry: Subscription<Odometry>,
    fsm_mode: Subscription<StringMsg>,
    _participant: Participant,
}

fn open_client(link: &LinkSettings) -> Result<(ClientEndpoints, Poll), LinkError> {
    let mut p = Participant::open(link, "tita_bridge_base")?;
    let topics = &link.topics;
    let pub_qos = publisher_qos();
    let sub_qos = subscription_qos();
    let t = p.topic(link, &topics.command, type_names::LOCOMOTION_CMD, &pub_qos)?;
    let dds = |what: &'static str| {
        move |e: ros2_client::CreateError| LinkError::Dds {
            what,
            reason: e.to_string(),
        }
    };
    let command = p
        .node
        .create_publisher(&t, Some(pub_qos))
        .map_err(dds("create the LocomotionCmd publisher"))?;
    let t = p.topic(
        link,
        &topics.joint_states,
        type_names::JOINT_STATE,
        &sub_qos,
    )?;
    let mut joints = p
        .node
        .create_subscription(&t, Some(sub_qos.clone()))
        .map_err(dds("subscribe to joint states"))?;
    let t = p.topic(link, &topics.imu, type_names::IMU, &sub_qos)?;
    let mut imu = p
        .node
        .create_subscription(&t, Some(sub_qos.clone()))
        .map_err(dds("subscribe to the IMU"))?;
    let t = p.topic(link, &topics.odometry, type_names::ODOMETRY, &sub_qos)?;
    let mut odometry = p
        .node
        .create_subscription(&t, Some(sub_qos.clone()))
        .map_err(dds("subscribe to odometry"))?;
    let t = p.topic(link, &topics.fsm_mode, type_names::STRING, &sub_qos)?;
    let mut fsm_mode = p
        .node
        .create_subscription(&t, Some(sub_qos))
        .map_err(dds("subscribe to the fsm mode"))?;
    let poll = Poll::new().map_err(|e| LinkError::Thread(format!("mio poll: {e}")))?;
    let reg = |e: std::io::Error| LinkError::Thread(format!("mio register: {e}"));
    let r = poll.registry();
    r.register(&mut joints, Token(0), Interest::READABLE)
        .map_err(reg)?;
    r.register(&mut imu, Token(1), Interest::READABLE)
        .map_err(reg)?;
    r.register(&mut odometry, Token(2), Interest::READABLE)
        .map_err(reg)?;
    r.register(&mut fsm_mode, Token(3), Interest::READABLE)
        .map_err(reg)?;
    Ok((
        ClientEndpoints {
            command,
            joints,
            imu,
            odometry,
            fsm_mode,
            _participant: p,
        },
        poll,
    ))
}

/// Takes every pending sample of `sub`, converting each with `convert`; returns the newest
/// converted value with its receive instant, counting used and rejected samples.
fn drain<M, T, E>(
    sub: &Subscription<M>,
    stream: Stream,
    stats: &mut LinkStats,
    mut convert: impl FnMut(&M) -> Result<T, E>,
) -> Option<Stamped<T>>
where
    M: 'static + serde::de::DeserializeOwned,
{
    let mut newest = None;
    // Bounded: never starve the publish tick under a flood.
    for _ in 0..1024 {
        match sub.take() {
            Ok(Some((msg, _info))) => match convert(&msg) {
                Ok(value) => {
                    stats.received[stream.index()] += 1;
                    newest = Some(Stamped {
                        value,
                        at: Instant::now(),
                    });
                }
                Err(_) => stats.rejected[stream.index()] += 1,
            },
            Ok(None) => break,
            Err(_) => stats.rejected[stream.index()] += 1,
        }
    }
    newest
}

fn client_thread(
    plan: ClientSettings,
    mut feedback_in: triple_buffer::Input<BaseFeedback>,
    mut commands_out: triple_buffer::Output<CommandSlot>,
    stop: Arc<AtomicBool>,
    ready: mpsc::Sender<Result<(), LinkError>>,
) {
    let (ep, mut poll) = match open_client(&plan.link) {
        Ok(v) => v,
        Err(e) => {
            let _ = ready.send(Err(e));
            return;
        }
    };
    let _ = ready.send(Ok(()));
    let mut events = Events::with_capacity(16);
    let mut fb = BaseFeedback::default();
    let mut supervisor = LinkSupervisor::new(plan.supervision, Instant::now());
    let mut deadline = Instant::now() + plan.command_period;
    while !stop.load(Ordering::Relaxed) {
        let timeout = deadline.saturating_duration_since(Instant::now());
        // A failed poll only costs a tick: the subscriptions are drained below regardless.
        if poll.poll(&mut events, Some(timeout)).is_err() {
            std::thread::sleep(timeout.min(Duration::from_millis(1)));
        }
        let mut changed = false;
        let names = &plan.link.joint_names;
        if let Some(v) = drain(&ep.joints, Stream::JointStates, &mut fb.stats, |m| {
            joint_sample(m, names)
        }) {
            fb.joints = Some(v);
            changed = true;
        }
        if let Some(v) = drain(&ep.imu, Stream::Imu, &mut fb.stats, imu_sample) {
            fb.imu = Some(v);
            changed = true;
        }
        if let Some(v) = drain(
            &ep.odometry,
            Stream::Odometry,
            &mut fb.stats,
            odometry_sample,
        ) {
            fb.odometry = Some(v);
            changed = true;
        }
        if let Some(v) = drain(&ep.fsm_mode, Stream::FsmMode, &mut fb.stats, |m| {
            FsmMode::new(&m.data)
        }) {
            fb.fsm_mode = Some(v);
            changed = true;
        }
        let now = Instant::now();
        if now >= deadline {
            let slot = *commands_out.read();
            let setpoint = supervisor.tick(now, &fb.stream_times(), slot.command, slot.resets);
            fb.phase = supervisor.phase();
            if let Some(sp) = setpoint {
                let msg = locomotion_cmd(&sp, &plan.command_fsm_mode, ros_now());
                match ep.command.publish(msg) {
                    Ok(()) => {
                        fb.stats.commands_published += 1;
                        fb.last_published = Some(Stamped {
                            value: sp,
                            at: Instant::now(),
                        });
                        fb.last_published_command_at =
                            slot.command.filter(|_| sp.motion).map(|(at, _)| at);
                    }
                    Err(_) => fb.stats.publish_failures += 1,
                }
            }
            deadline = next_deadline(deadline, plan.command_period, now);
            changed = true;
        }
        if changed {
            feedback_in.write(fb);
        }
    }
}
