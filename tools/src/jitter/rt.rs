//! Real-time settings: CPU pinning, SCHED_FIFO and locked memory, for the measuring thread
//! itself, and pinning and SCHED_FIFO for the services `tita jitter e2e` starts (set from
//! outside, like `taskset` and `chrt`, on every thread, and read back from `/proc`; another
//! process's memory cannot be locked from outside).
//!
//! Every setting is best effort: a machine that refuses one (no `CAP_SYS_NICE`, a container
//! without the CPU, an `RLIMIT_MEMLOCK`) still gets measured, and the report says which
//! settings were in force, so a number taken without them is never mistaken for one taken with
//! them.

use std::io;

use serde::Serialize;

/// The settings to ask for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RtRequest {
    /// Pin the calling thread to this CPU.
    pub cpu: Option<usize>,
    /// Run the calling thread under SCHED_FIFO at this priority.
    pub fifo_priority: Option<i32>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`: no page fault on the measured path.
    pub lock_memory: bool,
}

/// Which settings are in force (the `rt` object of the JSON summary).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct RtFlags {
    pub fifo: bool,
    pub pinned: bool,
    pub mlocked: bool,
}

impl RtFlags {
    /// Both sets of settings in force (the two services of an end-to-end run).
    pub fn and(self, other: Self) -> Self {
        Self {
            fifo: self.fifo && other.fifo,
            pinned: self.pinned && other.pinned,
            mlocked: self.mlocked && other.mlocked,
        }
    }
}

/// What applying an [`RtRequest`] achieved.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct RtOutcome {
    pub flags: RtFlags,
    /// One line per refused setting, with the operating system's reason.
    pub refused: Vec<String>,
}

/// Applies `req` to the calling thread. Refusals are collected, never fatal.
pub fn apply(req: &RtRequest) -> RtOutcome {
    let mut out = RtOutcome::default();
    if let Some(cpu) = req.cpu {
        match pin_thread(0, cpu) {
            Ok(()) => out.flags.pinned = true,
            Err(e) => out.refused.push(format!("pinning to CPU {cpu}: {e}")),
        }
    }
    if let Some(priority) = req.fifo_priority {
        match set_fifo_thread(0, priority) {
            Ok(()) => out.flags.fifo = true,
            Err(e) => out
                .refused
                .push(format!("SCHED_FIFO priority {priority}: {e}")),
        }
    }
    if req.lock_memory {
        match lock_all_memory() {
            Ok(()) => out.flags.mlocked = true,
            Err(e) => out.refused.push(format!("mlockall: {e}")),
        }
    }
    out
}

/// Online CPUs of the machine (not only those this process may use).
pub fn online_cpus() -> usize {
    // SAFETY: sysconf reads a system constant; no memory is touched.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    usize::try_from(n).ok().filter(|&n| n > 0).unwrap_or(1)
}

/// Pins thread `tid` (0: the calling thread) to `cpu`.
fn pin_thread(tid: libc::pid_t, cpu: usize) -> io::Result<()> {
    if cpu >= libc::CPU_SETSIZE as usize {
        return Err(io::Error::from(io::ErrorKind::InvalidInput));
    }
    // SAFETY: `set` is a plain bit set initialised by CPU_ZERO; CPU_SET stays in bounds (checked
    // above); the call only reads `set`.
    let rc = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_ZERO(&mut set);
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(tid, std::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// Puts thread `tid` (0: the calling thread) under SCHED_FIFO at `priority`.
fn set_fifo_thread(tid: libc::pid_t, priority: i32) -> io::Result<()> {
    // SAFETY: sched_get_priority_{min,max} only read constants.
    let (lo, hi) = unsafe {
        (
            libc::sched_get_priority_min(libc::SCHED_FIFO),
            libc::sched_get_priority_max(libc::SCHED_FIFO),
        )
    };
    if priority < lo || priority > hi {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("priority outside {lo}..={hi}"),
        ));
    }
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `param` is a valid sched_param, only read.
    let rc = unsafe { libc::sched_setscheduler(tid, libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

fn lock_all_memory() -> io::Result<()> {
    // SAFETY: mlockall takes flags only.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// Pins every thread of process `pid` to `cpu` and puts them under SCHED_FIFO at
/// `fifo_priority`; threads it starts later inherit both. Returns the refusals.
pub fn apply_to_process(pid: i32, cpu: Option<usize>, fifo_priority: Option<i32>) -> Vec<String> {
    let mut refused = Vec::new();
    let tids: Vec<i32> = match std::fs::read_dir(format!("/proc/{pid}/task")) {
        Ok(dir) => dir
            .filter_map(|e| e.ok()?.file_name().to_str()?.parse().ok())
            .collect(),
        Err(e) => {
            refused.push(format!("listing the threads of process {pid}: {e}"));
            return refused;
        }
    };
    for tid in tids {
        if let Some(cpu) = cpu {
            if let Err(e) = pin_thread(tid, cpu) {
                refused.push(format!(
                    "pinning thread {tid} of process {pid} to CPU {cpu}: {e}"
                ));
            }
        }
        if let Some(priority) = fifo_priority {
            if let Err(e) = set_fifo_thread(tid, priority) {
                refused.push(format!(
                    "SCHED_FIFO priority {priority} for thread {tid} of process {pid}: {e}"
                ));
            }
        }
    }
    refused
}

/// The real-time settings of another process, as the kernel reports them.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ProcessRt {
    pub pid: i32,
    /// `Cpus_allowed_list` of `/proc/<pid>/status`, e.g. `"1"` or `"0-1"`.
    pub cpus_allowed: String,
    /// Scheduled under SCHED_FIFO.
    pub fifo: bool,
    /// Locked memory (`VmLck`) above zero.
    pub mlocked: bool,
}

impl ProcessRt {
    /// Reads the settings of `pid`.
    pub fn of(pid: i32) -> io::Result<Self> {
        let status = std::fs::read_to_string(format!("/proc/{pid}/status"))?;
        let field = |name: &str| {
            status
                .lines()
                .find_map(|l| l.strip_prefix(name))
                .map(|v| v.trim().to_owned())
        };
        let cpus_allowed = field("Cpus_allowed_list:").unwrap_or_default();
        let locked_kb: u64 = field("VmLck:")
            .and_then(|v| v.split_whitespace().next().and_then(|n| n.parse().ok()))
            .unwrap_or(0);
        // SAFETY: sched_getscheduler takes a pid and touches no memory.
        let policy = unsafe { libc::sched_getscheduler(pid) };
        if policy < 0 {
            return Err(io::Error::last_os_error());
        }
        Ok(Self {
            pid,
            cpus_allowed,
            fifo: policy == libc::SCHED_FIFO,
            mlocked: locked_kb > 0,
        })
    }

    /// The flags, `pinned` meaning "allowed on exactly `cpu`".
    pub fn flags(&self, cpu: Option<usize>) -> RtFlags {
        RtFlags {
            fifo: self.fifo,
            pinned: cpu.is_some_and(|c| self.cpus_allowed == c.to_string()),
            mlocked: self.mlocked,
        }
    }
}

/// CPU time (user + system) process `pid` has used so far, s, from `/proc/<pid>/stat`.
pub fn process_cpu_s(pid: i32) -> io::Result<f64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/stat"))?;
    // Fields after the command name, which is in parentheses and may hold spaces: state is
    // field 3, utime and stime are fields 14 and 15 (proc(5)).
    let rest = text
        .rsplit_once(')')
        .map(|(_, r)| r)
        .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidData, "no command name"))?;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| -> io::Result<f64> {
        fields
            .get(i)
            .and_then(|f| f.parse::<u64>().ok())
            .map(|v| v as f64)
            .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidData, "short stat line"))
    };
    // Indices in `fields`, which starts at field 3.
    let used = ticks(11)? + ticks(12)?;
    // SAFETY: sysconf has no preconditions.
    let per_s = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    if per_s <= 0 {
        return Err(io::Error::other("sysconf(_SC_CLK_TCK) failed"));
    }
    Ok(used / per_s as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn own_cpu_time_grows_with_work() {
        let me = std::process::id() as i32;
        let before = process_cpu_s(me).expect("own /proc/<pid>/stat");
        // Spin until the kernel has charged at least one clock tick more.
        let mut x = 0u64;
        let t0 = std::time::Instant::now();
        while process_cpu_s(me).expect("stat") <= before {
            assert!(t0.elapsed().as_secs() < 30, "CPU time did not grow");
            for i in 0..100_000u64 {
                x = x.wrapping_add(i ^ x.rotate_left(7));
            }
            std::hint::black_box(x);
        }
        assert!(before >= 0.0);
    }

    #[test]
    fn own_process_reads_back() {
        let me = ProcessRt::of(std::process::id() as i32).expect("own /proc entry");
        assert!(!me.cpus_allowed.is_empty());
        let f = me.flags(None);
        assert!(!f.pinned, "no CPU requested means not pinned");
    }

    #[test]
    fn flags_combine_conjunctively() {
        let all = RtFlags {
            fifo: true,
            pinned: true,
            mlocked: true,
        };
        let some = RtFlags {
            fifo: true,
            ..RtFlags::default()
        };
        assert_eq!(all.and(some), some);
        assert_eq!(all.and(all), all);
    }
}
