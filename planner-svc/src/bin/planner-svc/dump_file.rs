//! The QP dump's writer thread: JSON lines from the cycles the loop queued, off the real-time
//! path (see `planner_svc::qp::dump`).

use std::io::Write;
use std::path::Path;
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use planner_svc::qp::dump::{DumpReceiver, DumpSender, Take};
use planner_svc::PlannerNode;
use tracing::info;

/// Cycle copies the loop can queue ahead of the dump writer.
const DUMP_POOL: usize = 512;
/// How often the dump writer looks for queued cycles.
const DUMP_POLL: Duration = Duration::from_millis(2);

/// `--dump-qp`: the loop's queue and the writer thread behind it.
pub struct QpDump {
    sender: DumpSender,
    writer: JoinHandle<Result<u64>>,
    every: u64,
}

impl QpDump {
    /// Creates the file and starts its writer; every `every`-th cycle is dumped.
    pub fn start(node: &PlannerNode, path: &Path, every: u64) -> Result<Self> {
        let (sender, receiver) = node.dump_queue(DUMP_POOL);
        Ok(Self {
            sender,
            writer: spawn_dump_writer(path, receiver)?,
            every,
        })
    }

    /// Queues the problems of `cycle` if it is one to dump (never waits for the writer).
    pub fn capture(&mut self, node: &PlannerNode, cycle: u64) {
        if cycle.is_multiple_of(self.every) {
            self.sender
                .capture(|slot| node.copy_last_problems(cycle, slot));
        }
    }

    /// Ends the queue, waits for the writer and reports; a dump that dropped cycles because the
    /// writer fell behind is an error.
    pub fn finish(self) -> Result<()> {
        let (captured, dropped) = (self.sender.captured(), self.sender.dropped());
        drop(self.sender);
        let written = self
            .writer
            .join()
            .map_err(|_| anyhow::anyhow!("the QP dump writer panicked"))??;
        info!(
            cycles = captured,
            records = written,
            dropped,
            "QP dump written"
        );
        if dropped > 0 {
            bail!(
                "QP dump incomplete: {dropped} of {} cycles dropped because the writer fell behind",
                captured + dropped
            );
        }
        Ok(())
    }
}

/// The dump writer: JSON lines from queued cycles until the loop's sender is dropped. Returns
/// the number of records written.
fn spawn_dump_writer(path: &Path, mut queue: DumpReceiver) -> Result<JoinHandle<Result<u64>>> {
    let file = std::fs::File::create(path)
        .with_context(|| format!("creating the QP dump {}", path.display()))?;
    let shown = path.display().to_string();
    let mut out = std::io::BufWriter::new(file);
    let handle = std::thread::Builder::new()
        .name("qp-dump".into())
        .spawn(move || -> Result<u64> {
            let mut written = 0u64;
            loop {
                let take = queue.take(|cycle| -> Result<()> {
                    for record in cycle.records() {
                        writeln!(out, "{}", record.to_json_line()?)?;
                        written += 1;
                    }
                    Ok(())
                });
                match take.with_context(|| format!("writing the QP dump {shown}"))? {
                    Take::Taken => {}
                    Take::Empty => std::thread::sleep(DUMP_POLL),
                    Take::Finished => break,
                }
            }
            out.flush()
                .with_context(|| format!("writing the QP dump {shown}"))?;
            Ok(written)
        })
        .context("starting the QP dump writer")?;
    Ok(handle)
}
