//! The measurement behind the recordings' encoding (docs/decisions/recording-encoding.md): the
//! payloads of a recording re-encoded as JSON (what recordings used before), as protobuf (the
//! proto3 wire format of the same fields: fixed64 doubles, varint integers, packed repeated
//! arrays, zero scalars omitted) and as CDR (what they use now), each compressed the way the
//! recorder compresses (zstd, level 3, in 1 MiB chunks), with the time to encode one message.
//!
//! ```sh
//! cargo run --release -p recorder --example encodings -- runs/…/run.mcap
//! ```

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use recorder::cdr::{self, Leaf, MessageLayout};
use recorder::{Entry, RecordingReader, Sample};
use shared_types::msg::{PlannerStatus, RobotState, Task, WholeBodyCommand};

/// The recorder's chunk size and compression level.
const CHUNK_BYTES: usize = 1 << 20;
const ZSTD_LEVEL: i32 = 3;

fn varint(mut v: u64, out: &mut Vec<u8>) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

/// The field name of a leaf path: `leg_q_rad[3]` → `leg_q_rad`, `header.seq` → `header.seq`.
fn field_of(path: &str) -> &str {
    path.split('[').next().unwrap_or(path)
}

/// The proto3 encoding of a message whose scalar fields are `leaves` (read from its CDR body):
/// one field number per distinct field, arrays as packed repeated fields, nested structs
/// flattened (their fields numbered on), zero scalars omitted as proto3 does.
fn protobuf(leaves: &[Leaf], body: &[u8], out: &mut Vec<u8>) {
    out.clear();
    let mut i = 0;
    let mut number = 0u64;
    while i < leaves.len() {
        number += 1;
        let name = field_of(&leaves[i].path);
        let j = leaves[i..]
            .iter()
            .position(|l| field_of(&l.path) != name)
            .map_or(leaves.len(), |k| i + k);
        let group = &leaves[i..j];
        let is_float = group[0].ros_type.starts_with("float");
        if group.len() == 1 && !group[0].path.contains('[') {
            let l = &group[0];
            let raw = &body[l.offset..l.offset + l.size];
            if raw.iter().any(|b| *b != 0) {
                if is_float {
                    varint(number << 3 | 1, out);
                    out.extend_from_slice(raw);
                } else {
                    varint(number << 3, out);
                    varint(l.value(body) as u64, out);
                }
            }
        } else {
            let mut packed = Vec::with_capacity(group.len() * 8);
            for l in group {
                if is_float {
                    packed.extend_from_slice(&body[l.offset..l.offset + l.size]);
                } else {
                    varint(l.value(body) as u64, &mut packed);
                }
            }
            varint(number << 3 | 2, out);
            varint(packed.len() as u64, out);
            out.extend_from_slice(&packed);
        }
        i = j;
    }
}

/// What one encoding of one channel came to.
#[derive(Default)]
struct Tally {
    messages: u64,
    raw_bytes: u64,
    compressed_bytes: u64,
    encode_ns: u128,
    chunk: Vec<u8>,
}

impl Tally {
    fn add(&mut self, bytes: &[u8], ns: u128) {
        self.messages += 1;
        self.raw_bytes += bytes.len() as u64;
        self.encode_ns += ns;
        self.chunk.extend_from_slice(bytes);
        if self.chunk.len() >= CHUNK_BYTES {
            self.flush();
        }
    }

    fn flush(&mut self) {
        if !self.chunk.is_empty() {
            let c = zstd::bulk::compress(&self.chunk, ZSTD_LEVEL).unwrap_or_default();
            self.compressed_bytes += c.len() as u64;
            self.chunk.clear();
        }
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path: PathBuf = std::env::args_os()
        .nth(1)
        .ok_or("usage: encodings FILE.mcap")?
        .into();
    let layouts: BTreeMap<&str, MessageLayout> = [
        ("robot_state", MessageLayout::of::<RobotState>()?),
        ("command", MessageLayout::of::<WholeBodyCommand>()?),
        ("planner_status", MessageLayout::of::<PlannerStatus>()?),
        ("task", MessageLayout::of::<Task>()?),
    ]
    .into_iter()
    .collect();
    let mut tallies: BTreeMap<(&str, &str), Tally> = BTreeMap::new();
    let mut reader = RecordingReader::open(&path)?;
    let (mut cdr_buf, mut pb_buf) = (Vec::new(), Vec::new());
    // Minutes of robot time (a lockstep run's log times are faster than real time).
    let mut first_s: Option<f64> = None;
    let mut last_s = 0.0;
    while let Some(m) = reader.next_message()? {
        let Entry::Sample(s) = m.entry else {
            continue;
        };
        if let Sample::State(st) = &s {
            first_s.get_or_insert(st.time_s);
            last_s = st.time_s;
        }
        let channel = match s {
            Sample::State(_) => "robot_state",
            Sample::Command(_) => "command",
            Sample::Status(_) => "planner_status",
            Sample::Task(_) => "task",
        };
        let t0 = Instant::now();
        let json = match &s {
            Sample::State(v) => serde_json::to_vec(v)?,
            Sample::Command(v) => serde_json::to_vec(v)?,
            Sample::Status(v) => serde_json::to_vec(v)?,
            Sample::Task(v) => serde_json::to_vec(v)?,
        };
        let json_ns = t0.elapsed().as_nanos();
        tallies
            .entry((channel, "JSON"))
            .or_default()
            .add(&json, json_ns);
        let t0 = Instant::now();
        match &s {
            Sample::State(v) => cdr::encode(v, &mut cdr_buf)?,
            Sample::Command(v) => cdr::encode(v, &mut cdr_buf)?,
            Sample::Status(v) => cdr::encode(v, &mut cdr_buf)?,
            Sample::Task(v) => cdr::encode(v, &mut cdr_buf)?,
        }
        let cdr_ns = t0.elapsed().as_nanos();
        tallies
            .entry((channel, "CDR"))
            .or_default()
            .add(&cdr_buf, cdr_ns);
        // Protobuf from the CDR body (its encoding time measured alone).
        let t0 = Instant::now();
        protobuf(&layouts[channel].leaves, &cdr_buf[4..], &mut pb_buf);
        let pb_ns = t0.elapsed().as_nanos();
        tallies
            .entry((channel, "protobuf"))
            .or_default()
            .add(&pb_buf, pb_ns);
    }
    let minutes = (last_s - first_s.unwrap_or(0.0)) / 60.0;
    println!(
        "{}: {:.2} min of robot time; zstd level {ZSTD_LEVEL} in {} KiB chunks\n",
        path.display(),
        minutes,
        CHUNK_BYTES / 1024
    );
    println!("| channel | encoding | bytes per message | compressed, bytes per message | ratio | encode, ns per message |");
    println!("|---|---|---|---|---|---|");
    let mut totals: BTreeMap<&str, (u64, u64)> = BTreeMap::new();
    for ((channel, encoding), t) in tallies.iter_mut() {
        t.flush();
        let n = t.messages.max(1) as f64;
        // The protobuf encoder here is a sketch of the wire format, not a tuned one: its
        // time says nothing of protobuf's.
        let encode = if *encoding == "protobuf" {
            "n/a".to_owned()
        } else {
            format!("{:.0}", t.encode_ns as f64 / n)
        };
        println!(
            "| {channel} | {encoding} | {:.0} | {:.0} | {:.2} | {encode} |",
            t.raw_bytes as f64 / n,
            t.compressed_bytes as f64 / n,
            t.raw_bytes as f64 / t.compressed_bytes.max(1) as f64,
        );
        let e = totals.entry(encoding).or_default();
        e.0 += t.raw_bytes;
        e.1 += t.compressed_bytes;
    }
    println!("\n| encoding | payload channels, MB per minute of robot time, raw | compressed |");
    println!("|---|---|---|");
    for (encoding, (raw, compressed)) in totals {
        println!(
            "| {encoding} | {:.1} | {:.1} |",
            raw as f64 / 1e6 / minutes,
            compressed as f64 / 1e6 / minutes
        );
    }
    Ok(())
}
