//! Recovering a recording whose recorder was killed: every record up to the first damaged or
//! missing piece is copied into a complete MCAP file (summary, indexes and footer written), which
//! any reader then opens like a finished recording.

use std::fs::File;
use std::io::{BufWriter, Read};
use std::path::Path;

use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};

use crate::RecorderError;

/// What [`recover`] copied.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Recovered {
    /// Messages copied.
    pub messages: u64,
    /// Channels copied.
    pub channels: u64,
    /// Whether the source ended before its footer or at a damaged record (what followed was
    /// lost); `false` for a complete source, copied whole.
    pub truncated: bool,
}

/// Bytes asked of the source at a time at most.
const READ_SIZE_MAX: usize = 1 << 20;

/// Copies what `src` holds into a complete recording at `dst` (created or truncated). `src` must
/// start as an MCAP file does; it may end anywhere.
pub fn recover(src: &Path, dst: &Path) -> Result<Recovered, RecorderError> {
    let path = src.display().to_string();
    let read_err = |source| RecorderError::Read {
        path: path.clone(),
        source,
    };
    let mut input = File::open(src).map_err(read_err)?;
    crate::reader::check_magic(&path, &mut input)?;
    let out = File::create(dst).map_err(|source| RecorderError::Create {
        path: dst.display().to_string(),
        source,
    })?;
    let mut writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("ros2")
        .create(BufWriter::new(out))?;
    let mut linear =
        LinearReader::new_with_options(LinearReaderOptions::default().with_skip_end_magic(true));
    let mut got = Recovered::default();
    let mut footer = false;
    while let Some(event) = linear.next_event() {
        let (opcode, data) = match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let buf = linear.insert(need.clamp(1, READ_SIZE_MAX));
                let n = input.read(buf).map_err(read_err)?;
                linear.notify_read(n);
                continue;
            }
            Ok(LinearReadEvent::Record { opcode, data }) => (opcode, data),
            Err(_) => break,
        };
        let Ok(record) = mcap::parse_record(opcode, data) else {
            break;
        };
        match record {
            // Id 0 is "no schema" (never written as a record by a valid writer).
            Record::Schema { header, data } if header.id != 0 => {
                writer.add_schema_with_id(header.id, &header.name, &header.encoding, &data)?;
            }
            Record::Channel(c) => {
                writer.add_channel_with_id(
                    c.id,
                    c.schema_id,
                    &c.topic,
                    &c.message_encoding,
                    &c.metadata,
                )?;
                got.channels += 1;
            }
            Record::Message { header, data } => {
                writer.write_to_known_channel(&header, &data)?;
                got.messages += 1;
            }
            Record::Metadata(m) => writer.write_metadata(&m)?,
            Record::Footer(_) => {
                footer = true;
                break;
            }
            _ => {}
        }
    }
    writer.finish()?;
    got.truncated = !footer;
    Ok(got)
}
