//! A log's files described from their summaries, without reading their messages: what
//! `pendubot log info DIR` lists for a directory of rotated files.
//!
//! [`summarize`] reads a file's footer and summary section (the MCAP statistics, the metadata
//! index) and the two metadata records it points to: the run's ([`schema::RUN_METADATA`]: the
//! start time, the part) and the part's ([`schema::PART_METADATA`], written when the file was
//! finished: its state samples and the `t` of the first and the last). A file with no summary
//! (left by a crash, or written before the part metadata existed) is described by what is
//! known; the caller may read it whole.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use mcap::records::Record as McapRecord;
use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};

use crate::integrity::MAX_RECORD_BYTES;
use crate::reader::ReadError;
use crate::schema::{self, TOPIC_STATE};

/// One file of a log, from its summary.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FileSummary {
    /// The file.
    pub path: PathBuf,
    /// Its size, bytes.
    pub bytes: u64,
    /// Whether it has a readable summary section (it was finished).
    pub complete: bool,
    /// The run's start, ns since the Unix epoch.
    pub start_unix_ns: Option<u64>,
    /// Which file of the run it is (1 for the first).
    pub part: Option<u32>,
    /// `/pendubot/state` messages.
    pub states: Option<u64>,
    /// `t` of the first and the last state sample, s since the run start.
    pub state_t: Option<(f64, f64)>,
    /// Log times of the first and the last message (all topics), ns since the Unix epoch.
    pub log_time_ns: Option<(u64, u64)>,
}

/// Reads `path`'s summary (see the module docs). A file without one is `complete: false`,
/// not an error; one that cannot be opened, or is not MCAP, is.
pub fn summarize(path: impl AsRef<Path>) -> Result<FileSummary, ReadError> {
    let path = path.as_ref();
    let io = |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut file = File::open(path).map_err(io)?;
    let bytes = file.metadata().map_err(io)?.len();
    let mut magic = [0u8; 8];
    if file.read_exact(&mut magic).is_err() || &magic != b"\x89MCAP0\r\n" {
        return Err(ReadError::NotMcap {
            path: path.to_path_buf(),
        });
    }
    let mut out = FileSummary {
        path: path.to_path_buf(),
        bytes,
        ..FileSummary::default()
    };
    let Some(summary) = read_summary(&mut file, bytes) else {
        return Ok(out);
    };
    out.complete = true;
    if let Some(st) = &summary.stats {
        out.log_time_ns =
            (st.message_count > 0).then_some((st.message_start_time, st.message_end_time));
        let state_ids: Vec<u16> = summary
            .channels
            .values()
            .filter(|c| c.topic == TOPIC_STATE)
            .map(|c| c.id)
            .collect();
        out.states = Some(
            state_ids
                .iter()
                .filter_map(|id| st.channel_message_counts.get(id))
                .sum(),
        );
    }
    for index in &summary.metadata_indexes {
        let Some(meta) = read_metadata(&mut file, index.offset, index.length) else {
            continue;
        };
        let get = |k: &str| meta.get(k).map(String::as_str);
        if index.name == schema::RUN_METADATA {
            out.start_unix_ns = get("start_unix_ns").and_then(|v| v.parse().ok());
            out.part = get("part").and_then(|v| v.parse().ok());
        } else if index.name == schema::PART_METADATA {
            let t = |k| get(k).and_then(|v| v.parse::<f64>().ok());
            out.state_t = t("first_t").zip(t("last_t"));
        }
    }
    Ok(out)
}

/// The summary section of the `len` bytes of `file`, if it has a readable one.
fn read_summary(file: &mut File, len: u64) -> Option<mcap::Summary> {
    let mut reader = SummaryReader::new_with_options(
        SummaryReaderOptions::default()
            .with_file_size(len)
            .with_record_length_limit(MAX_RECORD_BYTES as usize),
    );
    while let Some(event) = reader.next_event() {
        match event.ok()? {
            SummaryReadEvent::ReadRequest(need) => {
                let n = file.read(reader.insert(need)).ok()?;
                reader.notify_read(n);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to).ok()?;
                reader.notify_seeked(pos);
            }
        }
    }
    reader.finish()
}

/// The key–value pairs of the metadata record of `length` bytes (opcode and length prefix
/// included) at `offset`.
fn read_metadata(
    file: &mut File,
    offset: u64,
    length: u64,
) -> Option<std::collections::BTreeMap<String, String>> {
    if !(9..=MAX_RECORD_BYTES).contains(&length) {
        return None;
    }
    let mut buf = vec![0u8; length as usize];
    file.seek(SeekFrom::Start(offset)).ok()?;
    file.read_exact(&mut buf).ok()?;
    match mcap::parse_record(buf[0], &buf[9..]).ok()? {
        McapRecord::Metadata(m) => Some(m.metadata),
        _ => None,
    }
}
