//! The launch of a run: the launcher's end of the domain ([`Session`]: the domain, the stop
//! flag, the task outbox and the recorder inboxes, the services' arguments) and the child
//! processes (find the sibling binaries, start them, stop and reap them on every path). `tita
//! run` and `tita jitter e2e` launch through it.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use std::os::unix::process::CommandExt;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::{bail, Context, Result};
use robot_emulator::Injection;
use shared_types::config::Config;
use shared_types::msg::{PlannerStatus, RobotState, Task, WholeBodyCommand};
use tita_ipc::{Domain, Inbox, Outbox, Role};

use super::robot::{RobotKind, RobotProcesses};

/// The launcher's end of a run's domain.
pub struct Session {
    /// The domain, held as its launcher (keep it alive for the run).
    pub domain: Domain,
    /// Raised by SIGINT and SIGTERM (installed after the domain opened: iceoryx2 installs its
    /// own handlers on first use, these replace them; see `tita_ipc::domain`).
    pub stop: Arc<AtomicBool>,
    pub ports: Ports,
    pub launcher: Launcher,
}

/// The launcher's ports: the task outbox and recorder inboxes of the other services (the
/// services' largest buffers; the publishers never wait for them).
pub struct Ports {
    pub tasks: Outbox<Task>,
    /// Every task sent in the domain: the launcher's own and those of other senders
    /// (`tita task send`), for the recording.
    pub sent_tasks: Inbox<Task>,
    pub states: Inbox<RobotState>,
    pub commands: Inbox<WholeBodyCommand>,
    pub statuses: Inbox<PlannerStatus>,
}

/// What starts the run's services.
pub struct Launcher {
    service_args: Vec<String>,
    planner_bin: PathBuf,
    robot: RobotKind,
}

impl Session {
    /// Checks what the run needs before anything starts (the planner's and the robot side's
    /// binaries next to `tita`, what the robot side would refuse of `cfg`), then opens
    /// `domain` as its launcher. `config` is the file the services are given.
    pub fn open(
        domain: &str,
        config: Option<&Path>,
        cfg: &Config,
        robot: RobotKind,
    ) -> Result<Self> {
        shared_types::service::validate_domain(domain)
            .with_context(|| format!("--domain {domain:?}"))?;
        let planner_bin = sibling_binary("planner-svc")?;
        RobotProcesses::check(robot, cfg)?;
        let d = Domain::open_as(domain, Role::Launcher)?;
        let stop = Arc::new(AtomicBool::new(false));
        signal_hook::flag::register(signal_hook::consts::SIGINT, Arc::clone(&stop))?;
        signal_hook::flag::register(signal_hook::consts::SIGTERM, Arc::clone(&stop))?;
        Ok(Self {
            ports: Ports {
                tasks: d.outbox()?,
                sent_tasks: d.recorder()?,
                states: d.recorder()?,
                commands: d.recorder()?,
                statuses: d.recorder()?,
            },
            domain: d,
            stop,
            launcher: Launcher {
                service_args: service_args(domain, config),
                planner_bin,
                robot,
            },
        })
    }
}

impl Launcher {
    /// The arguments every service of the run takes (the domain, the configuration file).
    pub fn service_args(&self) -> &[String] {
        &self.service_args
    }

    /// Starts `planner-svc` with the run's arguments and `extra`, logging to
    /// `log_dir/planner-svc.log`.
    pub fn start_planner(&self, extra: &[String], log_dir: &Path) -> Result<ServiceProcess> {
        let mut args = self.service_args.clone();
        args.extend_from_slice(extra);
        ServiceProcess::start(
            "planner-svc",
            &self.planner_bin,
            &args,
            &log_dir.join("planner-svc.log"),
        )
    }

    /// Starts the robot side the session was opened for, logging into `log_dir`.
    pub fn start_robot(
        &self,
        lockstep: bool,
        inject: &[Injection],
        log_dir: &Path,
    ) -> Result<RobotProcesses> {
        RobotProcesses::start(self.robot, lockstep, &self.service_args, inject, log_dir)
    }
}

/// Longest line of a child's log quoted in a message, characters.
const QUOTED_LINE_MAX: usize = 300;

/// `line` without terminal colour codes (`ESC [ … m`), cut to [`QUOTED_LINE_MAX`] characters.
fn readable(line: &str) -> String {
    let mut out = String::with_capacity(line.len().min(QUOTED_LINE_MAX));
    let mut chars = line.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            // Skip to the end of the escape sequence (a letter).
            for e in chars.by_ref() {
                if e.is_ascii_alphabetic() {
                    break;
                }
            }
            continue;
        }
        if out.chars().count() == QUOTED_LINE_MAX {
            out.push('…');
            break;
        }
        out.push(c);
    }
    out
}

/// The binary `name` next to the running `tita`.
pub fn sibling_binary(name: &str) -> Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the tita binary")?;
    let dir = exe
        .parent()
        .context("the tita binary has no parent directory")?;
    let path = dir.join(name);
    if !path.is_file() {
        bail!(
            "{} not found next to tita; build it with `cargo build --release -p {name}` \
             (or run tita through `cargo run`, which builds the workspace's binaries)",
            path.display()
        );
    }
    Ok(path)
}

/// The arguments both services take: the domain and, if given, the configuration file.
pub fn service_args(domain: &str, config: Option<&Path>) -> Vec<String> {
    let mut args = vec!["--domain".to_owned(), domain.to_owned()];
    if let Some(c) = config {
        args.push("--config".into());
        args.push(c.display().to_string());
    }
    args
}

/// Hands `task` to the planner before the robot side starts: sends it until the planner's task
/// inbox has received it (a subscriber besides the launcher's `Ports::sent_tasks` counted it). With `task.start_state_seq = 1` the task
/// then takes effect at the robot side's first state, so a lockstep run is reproducible.
/// `sent` gets every copy sent, with its header (a recording holds them all).
pub fn deliver_task(
    tasks: &mut Outbox<Task>,
    task: &Task,
    planner: &mut ServiceProcess,
    stop: &AtomicBool,
    timeout: Duration,
    mut sent: impl FnMut(Task),
) -> Result<()> {
    let t0 = Instant::now();
    loop {
        if let Some(status) = planner.exited()? {
            bail!(
                "planner-svc exited during start-up ({status}):\n{}",
                planner.log_tail(20)
            );
        }
        if stop.load(Ordering::Relaxed) {
            bail!("interrupted during start-up");
        }
        let header = tasks.send(task)?;
        sent(Task { header, ..*task });
        // The launcher's own recorder of the task service is one recipient; the planner's
        // inbox makes it two.
        if tasks.stats().last_recipients > 1 {
            return Ok(());
        }
        if t0.elapsed() > timeout {
            bail!(
                "planner-svc took no task within {} s:\n{}",
                timeout.as_secs(),
                planner.log_tail(20)
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Waits until both services are up, a state from the simulator and a status from the
/// planner, and returns the newest state. Fails when a service exits, `stop` is raised or
/// `timeout` passes.
pub fn wait_until_up(
    sim: &mut ServiceProcess,
    planner: &mut ServiceProcess,
    states: &mut Inbox<RobotState>,
    statuses: &mut Inbox<PlannerStatus>,
    stop: &AtomicBool,
    timeout: Duration,
) -> Result<RobotState> {
    let t0 = Instant::now();
    let mut first_state: Option<RobotState> = None;
    let mut planner_up = false;
    loop {
        for svc in [&mut *sim, &mut *planner] {
            if let Some(status) = svc.exited()? {
                bail!(
                    "{} exited during start-up ({status}):\n{}",
                    svc.name(),
                    svc.log_tail(20)
                );
            }
        }
        if stop.load(Ordering::Relaxed) {
            bail!("interrupted during start-up");
        }
        states.drain(|s| first_state = Some(s))?;
        statuses.drain(|_| planner_up = true)?;
        match first_state {
            Some(s) if planner_up => return Ok(s),
            _ => {}
        }
        if t0.elapsed() > timeout {
            bail!(
                "services not up after {} s (state seen: {}, planner seen: {planner_up})",
                timeout.as_secs(),
                first_state.is_some()
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// A running child whose output goes to a log file; stopped (SIGTERM, then SIGKILL) and reaped
/// when dropped, so no path leaves a zombie or an orphan holding shared memory.
#[derive(Debug)]
pub struct ServiceProcess {
    name: String,
    child: Option<Child>,
    log: PathBuf,
}

impl ServiceProcess {
    /// Starts `binary args…` with stdout and stderr appended to `log`.
    pub fn start(name: &str, binary: &Path, args: &[String], log: &Path) -> Result<Self> {
        let out = File::create(log).with_context(|| format!("creating {}", log.display()))?;
        let err = out.try_clone()?;
        // Own process group: a terminal's Ctrl-C reaches tita only, which then stops the
        // services in order instead of all three racing each other. Should tita itself die
        // (SIGKILL), the kernel sends the services SIGTERM (parent-death signal), so none is
        // left running.
        let mut command = Command::new(binary);
        command.process_group(0);
        // SAFETY: the closure runs in the forked child before exec and only calls prctl(2),
        // which is async-signal-safe; it touches no memory of the parent.
        unsafe {
            command.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let child = command
            .args(args)
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .spawn()
            .with_context(|| format!("starting {}", binary.display()))?;
        Ok(Self {
            name: name.to_owned(),
            child: Some(child),
            log: log.to_owned(),
        })
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// The child's process id (`None` once reaped).
    pub fn pid(&self) -> Option<u32> {
        self.child.as_ref().map(Child::id)
    }

    /// `Some(status)` if the child has exited.
    pub fn exited(&mut self) -> Result<Option<ExitStatus>> {
        match &mut self.child {
            Some(c) => Ok(c.try_wait()?),
            None => Ok(None),
        }
    }

    /// The last lines of the child's log, for error messages (terminal colour codes taken
    /// out, each line cut to a readable length).
    pub fn log_tail(&self, lines: usize) -> String {
        let text = std::fs::read_to_string(&self.log).unwrap_or_default();
        let all: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
        all[all.len().saturating_sub(lines)..]
            .iter()
            .map(|l| readable(l))
            .collect::<Vec<_>>()
            .join("\n")
    }

    /// Kills the child at once (SIGKILL, as a crash would) and reaps it.
    pub fn kill(&mut self) -> Result<Option<ExitStatus>> {
        let Some(mut child) = self.child.take() else {
            return Ok(None);
        };
        child.kill().ok();
        Ok(Some(child.wait()?))
    }

    /// Asks the child to stop (SIGTERM), waits up to `grace`, then kills it; always reaps.
    pub fn stop(&mut self, grace: Duration) -> Result<Option<ExitStatus>> {
        let Some(mut child) = self.child.take() else {
            return Ok(None);
        };
        if child.try_wait()?.is_none() {
            // SAFETY: kill(2) on our own child's pid; no memory is touched.
            unsafe {
                libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
            }
            let t0 = Instant::now();
            while t0.elapsed() < grace {
                if child.try_wait()?.is_some() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
        }
        if child.try_wait()?.is_none() {
            child.kill().ok();
        }
        Ok(Some(child.wait()?))
    }
}

impl Drop for ServiceProcess {
    fn drop(&mut self) {
        let _ = self.stop(Duration::from_secs(2));
    }
}

#[cfg(test)]
mod tests {
    use super::readable;

    #[test]
    fn quoted_log_lines_lose_their_colours_and_their_excess() {
        assert_eq!(
            readable("\u{1b}[2m2026\u{1b}[0m \u{1b}[32m INFO\u{1b}[0m x=1"),
            "2026  INFO x=1"
        );
        let long = "a".repeat(1000);
        assert_eq!(readable(&long).chars().count(), 301);
    }
}
