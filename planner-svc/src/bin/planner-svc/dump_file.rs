//! The QP dump's writer thread: JSON lines from the cycles the loop queued, off the real-time
//! path (see `planner_svc::qp::dump`).

use std::io::Write;
use std::path::Path;
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::{Context, Result};
use planner_svc::qp::dump::{DumpReceiver, Take};

/// Cycle copies the loop can queue ahead of the dump writer.
pub const DUMP_POOL: usize = 512;
/// How often the dump writer looks for queued cycles.
const DUMP_POLL: Duration = Duration::from_millis(2);

/// The dump writer: JSON lines from queued cycles until the loop's sender is dropped. Returns
/// the number of records written.
pub fn spawn_dump_writer(path: &Path, mut queue: DumpReceiver) -> Result<JoinHandle<Result<u64>>> {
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
