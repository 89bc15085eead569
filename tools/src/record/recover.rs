//! `tita recover FILE.mcap`: a complete recording (summary, indexes, footer) of one whose
//! recorder was killed, holding everything up to the first damaged or missing piece.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;

#[derive(Debug, Args)]
pub struct RecoverArgs {
    /// The recording to recover (left as it is).
    #[arg(value_name = "FILE.mcap")]
    file: PathBuf,
    /// The complete recording to write (default: FILE with the extension `.recovered.mcap`).
    #[arg(long, value_name = "OUT.mcap")]
    out: Option<PathBuf>,
    /// Overwrite `--out` if it exists.
    #[arg(long)]
    force: bool,
}

pub fn recover(args: &RecoverArgs) -> Result<()> {
    let src = &args.file;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| src.with_extension("recovered.mcap"));
    let same = match (src.canonicalize(), out.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    if same {
        bail!(
            "--out {} is the recording itself: choose another file",
            out.display()
        );
    }
    if out.exists() && !args.force {
        bail!(
            "--out {} exists: choose another file, or pass --force to overwrite it",
            out.display()
        );
    }
    let got = recorder::recover::recover(src, &out)
        .with_context(|| format!("recovering {}", src.display()))?;
    if got.messages == 0 {
        std::fs::remove_file(&out).ok();
        bail!(
            "{} holds no complete message: nothing to recover",
            src.display()
        );
    }
    println!(
        "{} messages on {} channels of {} written to {}",
        got.messages,
        got.channels,
        src.display(),
        out.display()
    );
    if got.truncated {
        println!(
            "  {} ended before its footer or at a damaged record: what followed the last \
             complete chunk is lost",
            src.display()
        );
    } else {
        println!("  {} was complete: copied whole", src.display());
    }
    Ok(())
}
