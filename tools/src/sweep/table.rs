//! A sweep's files: what it was asked (its spec), the rows as they finish (the journal a
//! `--resume` continues from), and the finished table (`sweep.csv`, `sweep.json`).
//!
//! The finished files hold the rows in index order and nothing of the run's wall clock or
//! layout, so a sweep gives the same bytes whatever its workers, and the merge of its shards
//! the same bytes as the sweep run whole.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

use super::row::{csv_header, Row};
use super::study::Study;

/// What a sweep was asked: two sweeps (or shards) with the same spec run the same rows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Spec {
    /// The targets as given: `--grid x=...,y=...,z=...` or `--targets NAME`.
    pub targets: String,
    pub target_count: u64,
    /// The targets of a `--targets` file (a grid is its text), m.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub target_list: Option<Vec<[f64; 3]>>,
    /// The parameter study, if any.
    pub study: Option<Study>,
    /// `--duration`, s; `None`: each target's reach duration + the steady-state window + 1 s.
    pub duration_s: Option<f64>,
    /// The `--config` overlay's text, if any.
    pub config: Option<String>,
    /// Rows of the whole sweep (targets × values).
    pub rows: u64,
}

/// One of `count` shards: the rows whose index is `index` modulo `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

impl Shard {
    pub fn holds(&self, row: u64) -> bool {
        row % self.count == self.index
    }
}

/// `sweep.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepFile {
    pub spec: Spec,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub shard: Option<Shard>,
    pub rows: Vec<Row>,
}

pub const CSV: &str = "sweep.csv";
pub const JSON: &str = "sweep.json";
const JOURNAL: &str = "sweep.partial.csv";
const JOURNAL_SPEC: &str = "sweep.partial.json";

/// What a journal's spec file holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Started {
    spec: Spec,
    shard: Option<Shard>,
}

/// The rows of an unfinished sweep, appended (and flushed) as each one finishes. The folder is
/// locked while a sweep runs in it: a second sweep (a replacement pod while the first one
/// still ends) is refused instead of writing over its rows.
pub struct Journal {
    file: File,
    dir: PathBuf,
    _lock: File,
}

const LOCK: &str = "sweep.lock";

/// Takes the folder's lock, or says who holds it.
fn lock(dir: &Path) -> Result<File> {
    let path = dir.join(LOCK);
    let file = OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .with_context(|| format!("--out {}: not writable", dir.display()))?;
    // A lock just released can still be held for a moment: a child forked by another thread
    // of the process that held it keeps a copy of the descriptor until it execs.
    for attempt in 0..=LOCK_RETRIES {
        match file.try_lock() {
            Ok(()) => return Ok(file),
            Err(std::fs::TryLockError::WouldBlock) if attempt < LOCK_RETRIES => {
                std::thread::sleep(LOCK_RETRY_WAIT);
            }
            Err(std::fs::TryLockError::WouldBlock) => break,
            Err(std::fs::TryLockError::Error(e)) => {
                return Err(e).with_context(|| format!("--out {}: locking {LOCK}", dir.display()))
            }
        }
    }
    bail!(
        "--out {}: another sweep is running in this folder (it holds {LOCK})",
        dir.display()
    )
}

/// How often, and how long apart, a busy lock is tried again before the folder is declared busy.
const LOCK_RETRIES: usize = 10;
const LOCK_RETRY_WAIT: std::time::Duration = std::time::Duration::from_millis(20);

/// Writes `text` to `path` whole or not at all (a temporary file renamed over it).
fn replace(path: &Path, text: &[u8]) -> Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

impl Spec {
    /// The first thing in which `other` differs from this spec, by its argument's name.
    fn difference(&self, other: &Spec) -> Option<&'static str> {
        if self.targets != other.targets || self.target_count != other.target_count {
            Some("the targets (--grid or --targets)")
        } else if self.target_list != other.target_list {
            Some("the targets in the --targets file")
        } else if self.study != other.study {
            Some("--set")
        } else if self.duration_s != other.duration_s {
            Some("--duration")
        } else if self.config != other.config {
            Some("the --config overlay")
        } else if self.rows != other.rows {
            Some("the number of runs")
        } else {
            None
        }
    }
}

impl Journal {
    /// A new journal in `dir` (created), refusing a folder that holds a sweep (finished or
    /// not) unless `force`.
    pub fn create(dir: &Path, spec: &Spec, shard: Option<Shard>, force: bool) -> Result<Self> {
        if !force {
            if dir.join(JOURNAL).exists() {
                bail!(
                    "--out {} holds an unfinished sweep: --resume continues it, --force starts \
                     it over",
                    dir.display()
                );
            }
            if dir.join(CSV).exists() {
                bail!(
                    "--out {} holds a sweep already ({CSV}): choose another folder, or pass \
                     --force to overwrite it",
                    dir.display()
                );
            }
        }
        std::fs::create_dir_all(dir).with_context(|| format!("--out {}", dir.display()))?;
        let lock = lock(dir)?;
        // What an earlier sweep left here goes (its maps may be of other values).
        if let Ok(entries) = std::fs::read_dir(dir) {
            for e in entries.flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                if name == CSV
                    || name == JSON
                    || (name.starts_with("map-") && name.ends_with(".png"))
                {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
        let _ = std::fs::remove_dir_all(dir.join("logs"));
        let started = Started {
            spec: spec.clone(),
            shard,
        };
        replace(
            &dir.join(JOURNAL_SPEC),
            serde_json::to_string_pretty(&started)?.as_bytes(),
        )?;
        replace(&dir.join(JOURNAL), csv_header().as_bytes())?;
        let file = OpenOptions::new()
            .append(true)
            .open(dir.join(JOURNAL))
            .with_context(|| format!("--out {}: not writable", dir.display()))?;
        Ok(Self {
            file,
            dir: dir.to_owned(),
            _lock: lock,
        })
    }

    /// The journal of the unfinished sweep in `dir`, and its rows; refused unless it was
    /// started with the same spec and shard. A row cut short by a kill is dropped.
    pub fn resume(dir: &Path, spec: &Spec, shard: Option<Shard>) -> Result<(Self, Vec<Row>)> {
        let spec_path = dir.join(JOURNAL_SPEC);
        let text = match std::fs::read_to_string(&spec_path) {
            Ok(t) => t,
            Err(_) if dir.join(CSV).exists() => {
                bail!("--resume: the sweep in {} is finished", dir.display())
            }
            Err(_) => bail!("--resume: no unfinished sweep in {}", dir.display()),
        };
        let started: Started = serde_json::from_str(&text)
            .with_context(|| format!("--resume: {}", spec_path.display()))?;
        if let Some(what) = started.spec.difference(spec) {
            bail!(
                "--resume: the sweep in {} was started with other arguments ({what} differs); \
                 give the same ones, or --force to start over",
                dir.display()
            );
        }
        if started.shard != shard {
            bail!(
                "--resume: the sweep in {} was started as shard {:?}, not {:?}",
                dir.display(),
                started.shard,
                shard
            );
        }
        let lock = lock(dir)?;
        let path = dir.join(JOURNAL);
        let bytes =
            std::fs::read(&path).with_context(|| format!("--resume: {}", path.display()))?;
        // Whole lines only: a kill may have cut the last one short (no newline), and anything
        // after an unreadable line is dropped with it.
        let mut rows = Vec::new();
        let mut lines = bytes.split_inclusive(|b| *b == b'\n').skip(1);
        for line in lines.by_ref() {
            let Some(text) = line
                .strip_suffix(b"\n")
                .and_then(|l| std::str::from_utf8(l).ok())
            else {
                break;
            };
            match Row::from_csv_line(text) {
                Ok(r) => rows.push(r),
                Err(_) => break,
            }
        }
        let mut kept = csv_header();
        for r in &rows {
            kept.push_str(&r.to_csv_line()?);
        }
        replace(&path, kept.as_bytes())?;
        let file = OpenOptions::new().append(true).open(&path)?;
        Ok((
            Self {
                file,
                dir: dir.to_owned(),
                _lock: lock,
            },
            rows,
        ))
    }

    pub fn append(&mut self, row: &Row) -> Result<()> {
        self.file.write_all(row.to_csv_line()?.as_bytes())?;
        self.file.flush()?;
        Ok(())
    }

    /// The sweep is finished: the journal goes.
    pub fn finish(self) -> Result<()> {
        drop(self.file);
        // The spec first: a kill between the two leaves a finished sweep, not a journal
        // without its spec.
        std::fs::remove_file(self.dir.join(JOURNAL_SPEC))?;
        std::fs::remove_file(self.dir.join(JOURNAL))?;
        let _ = std::fs::remove_file(self.dir.join(LOCK));
        Ok(())
    }
}

/// Writes `sweep.csv` and `sweep.json` in `dir`, the rows in index order.
pub fn write(dir: &Path, file: &SweepFile) -> Result<()> {
    let mut rows = file.rows.clone();
    rows.sort_by_key(|r| r.index);
    let mut csv = csv_header();
    for r in &rows {
        csv.push_str(&r.to_csv_line()?);
    }
    std::fs::write(dir.join(CSV), csv).with_context(|| format!("writing {}", dir.display()))?;
    let sorted = SweepFile {
        rows,
        ..file.clone()
    };
    let mut json = serde_json::to_string_pretty(&sorted)?;
    json.push('\n');
    std::fs::write(dir.join(JSON), json)?;
    Ok(())
}

/// The rows of a table written by [`write`] (or any CSV with its header).
pub fn read_rows(path: &Path) -> Result<Vec<Row>> {
    let mut reader =
        csv::Reader::from_path(path).with_context(|| format!("reading {}", path.display()))?;
    let mut rows = Vec::new();
    for (i, r) in reader.deserialize().enumerate() {
        rows.push(r.with_context(|| format!("{}: row {}", path.display(), i + 1))?);
    }
    Ok(rows)
}

/// The spec and shard of a finished sweep's folder, and its rows (read from its CSV, as
/// written).
pub fn read_dir(dir: &Path) -> Result<SweepFile> {
    let json = dir.join(JSON);
    let text = std::fs::read_to_string(&json).with_context(|| {
        if dir.join(JOURNAL).exists() {
            format!(
                "{}: the sweep there is unfinished (--resume it first)",
                dir.display()
            )
        } else {
            format!("{}: no finished sweep ({JSON})", dir.display())
        }
    })?;
    #[derive(Deserialize)]
    struct Head {
        spec: Spec,
        #[serde(default)]
        shard: Option<Shard>,
    }
    let head: Head =
        serde_json::from_str(&text).with_context(|| format!("reading {}", json.display()))?;
    Ok(SweepFile {
        spec: head.spec,
        shard: head.shard,
        rows: read_rows(&dir.join(CSV))?,
    })
}

/// The shards' files as one: the same spec, every shard of the layout once, every row once.
pub fn merge(parts: Vec<SweepFile>) -> Result<SweepFile> {
    let Some(first) = parts.first() else {
        bail!("merge: no sweep folders given");
    };
    let spec = first.spec.clone();
    let mut seen_shards = Vec::new();
    let mut rows: Vec<Row> = Vec::new();
    for (k, p) in parts.iter().enumerate() {
        if let Some(what) = spec.difference(&p.spec) {
            bail!(
                "merge: folder {} was swept with other arguments than folder 1 ({what} differs)",
                k + 1
            );
        }
        match p.shard {
            Some(s) => {
                if seen_shards.contains(&s) {
                    bail!("merge: shard {}/{} given twice", s.index, s.count);
                }
                if let Some(r) = p
                    .rows
                    .iter()
                    .find(|r| !s.holds(r.index) || r.index >= spec.rows)
                {
                    bail!(
                        "merge: folder {} (shard {}/{}) holds run {}, not one of its own",
                        k + 1,
                        s.index,
                        s.count,
                        r.index
                    );
                }
                seen_shards.push(s);
            }
            None => bail!("merge: folder {} holds a whole sweep, not a shard", k + 1),
        }
        rows.extend(p.rows.iter().cloned());
    }
    let count = seen_shards[0].count;
    if let Some(s) = seen_shards.iter().find(|s| s.count != count) {
        bail!(
            "merge: shard {}/{} is of another layout than {count} shards",
            s.index,
            s.count
        );
    }
    let missing: Vec<u64> = (0..count)
        .filter(|i| !seen_shards.iter().any(|s| s.index == *i))
        .collect();
    if !missing.is_empty() {
        bail!("merge: shards {missing:?} of {count} are missing");
    }
    rows.sort_by_key(|r| r.index);
    rows.dedup_by_key(|r| r.index);
    if rows.len() as u64 != spec.rows {
        bail!(
            "merge: {} rows of the sweep's {} are there",
            rows.len(),
            spec.rows
        );
    }
    Ok(SweepFile {
        spec,
        shard: None,
        rows,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::job::Job;

    fn part(spec: &Spec, shard: Option<Shard>) -> SweepFile {
        let rows = (0..spec.rows)
            .filter(|i| shard.is_none_or(|s| s.holds(*i)))
            .map(|index| {
                let job = Job {
                    index,
                    value: String::new(),
                    target_m: [index as f64, 0.0, 0.8],
                    duration_s: 4.0,
                };
                Row::failed(&job, "")
            })
            .collect();
        SweepFile {
            spec: spec.clone(),
            shard,
            rows,
        }
    }

    /// A sweep of five targets, one run each.
    fn five_runs() -> Spec {
        Spec {
            targets: "--grid x=0:4:1,y=0,z=0.8".into(),
            target_count: 5,
            target_list: None,
            study: None,
            duration_s: Some(4.0),
            config: None,
            rows: 5,
        }
    }

    #[test]
    fn a_merge_takes_every_shard_of_one_layout_once() {
        let spec = five_runs();
        let shard = |index| Some(Shard { index, count: 2 });
        let merged = merge(vec![part(&spec, shard(1)), part(&spec, shard(0))]).expect("merge");
        assert_eq!(merged.shard, None);
        let indexes: Vec<u64> = merged.rows.iter().map(|r| r.index).collect();
        assert_eq!(indexes, [0, 1, 2, 3, 4]);
        let err = |parts| merge(parts).expect_err("refused").to_string();
        assert!(err(vec![part(&spec, shard(0)), part(&spec, shard(0))]).contains("twice"));
        assert!(err(vec![part(&spec, shard(0))]).contains("shards [1] of 2 are missing"));
        assert!(err(vec![part(&spec, None)]).contains("a whole sweep"));
        let other = Spec {
            duration_s: Some(5.0),
            ..spec.clone()
        };
        assert!(err(vec![part(&spec, shard(0)), part(&other, shard(1))])
            .contains("other arguments than folder 1 (--duration differs)"));
        let three = Some(Shard { index: 2, count: 3 });
        assert!(err(vec![part(&spec, shard(0)), part(&spec, three)]).contains("another layout"));
    }

    #[test]
    fn a_resumed_journal_keeps_whole_rows_and_a_running_sweep_locks_its_folder() {
        let dir = std::env::temp_dir().join(format!("tita-journal-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let spec = five_runs();
        let rows = part(&spec, None).rows;
        let mut journal = Journal::create(&dir, &spec, None, false).expect("journal");
        journal.append(&rows[0]).expect("row");
        journal.append(&rows[1]).expect("row");
        let busy = Journal::create(&dir, &spec, None, true)
            .err()
            .expect("locked");
        assert!(
            busy.to_string().contains("another sweep is running"),
            "{busy}"
        );
        drop(journal);
        // A kill in the middle of the third row.
        let cut = rows[2].to_csv_line().expect("line");
        let mut f = OpenOptions::new()
            .append(true)
            .open(dir.join(JOURNAL))
            .expect("open");
        f.write_all(&cut.as_bytes()[..cut.len() / 2]).expect("cut");
        drop(f);
        let other = Spec {
            config: Some("[planner]\nee_kp = 100.0\n".into()),
            ..spec.clone()
        };
        let e = Journal::resume(&dir, &other, None)
            .err()
            .expect("other spec");
        assert!(
            e.to_string().contains("the --config overlay differs"),
            "{e}"
        );
        let (mut journal, kept) = Journal::resume(&dir, &spec, None).expect("resume");
        assert_eq!(kept.iter().map(|r| r.index).collect::<Vec<_>>(), [0, 1]);
        journal.append(&rows[2]).expect("row");
        drop(journal);
        let (journal, kept) = Journal::resume(&dir, &spec, None).expect("resume");
        assert_eq!(kept.iter().map(|r| r.index).collect::<Vec<_>>(), [0, 1, 2]);
        journal.finish().expect("finish");
        let e = Journal::resume(&dir, &spec, None).err().expect("finished");
        assert!(e.to_string().contains("no unfinished sweep"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
