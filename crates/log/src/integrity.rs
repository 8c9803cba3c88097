//! The integrity of an MCAP file, checked before any message is decoded: every chunk's CRC (of
//! its uncompressed records) and the data section's CRC (of every byte before the `DataEnd`
//! record), with the byte offset of whatever does not match.
//!
//! The scan walks the record framing (opcode `u8`, length `u64` LE) itself, so it names the
//! offset of the damage and never trusts a length it read: a record running past the end of the
//! file, or a chunk claiming more than [`MAX_CHUNK_BYTES`] uncompressed, is damage, not an
//! allocation. Used by the [`reader`](crate::reader): strict reading fails on the first
//! [`Damage`]; tolerant reading drops the damaged chunks ([`without_chunks`]) and says how many
//! bytes it skipped.

use std::ops::Range;

const MAGIC_LEN: usize = 8;
const OP_CHUNK: u8 = 0x06;
const OP_DATA_END: u8 = 0x0F;
const OP_FOOTER: u8 = 0x02;

/// A chunk claiming more uncompressed bytes than this is damaged (the writer's chunks are a few
/// MiB at most).
pub const MAX_CHUNK_BYTES: u64 = 1 << 30;

/// One damaged place in a file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Damage {
    /// Byte offset of the damaged record (its opcode) in the file.
    pub offset: u64,
    /// What is wrong.
    pub what: String,
}

impl std::fmt::Display for Damage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "at byte offset {}: {}", self.offset, self.what)
    }
}

/// What the scan found.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Integrity {
    /// Chunks whose CRC does not match or that do not decompress: their byte ranges (whole
    /// records) and what is wrong.
    pub bad_chunks: Vec<(Range<usize>, Damage)>,
    /// Chunks checked in all.
    pub chunks: u64,
    /// The byte ranges of all chunks (whole records), in file order.
    pub chunk_ranges: Vec<Range<usize>>,
    /// The data-section CRC does not match (`None` when it matches, is not stored, or the file
    /// has no `DataEnd` record).
    pub bad_data_crc: Option<Damage>,
    /// Where the record framing breaks (a record running past the end or an unknown framing);
    /// a file cut short by a crash ends here.
    pub broken_at: Option<Damage>,
    /// Whether a `DataEnd` record was found.
    pub data_end: bool,
}

impl Integrity {
    /// The first damage in file order, if any (bad chunk, broken framing or data CRC).
    pub fn first(&self) -> Option<&Damage> {
        self.bad_chunks
            .first()
            .map(|(_, d)| d)
            .into_iter()
            .chain(self.broken_at.as_ref())
            .chain(self.bad_data_crc.as_ref())
            .min_by_key(|d| d.offset)
    }
}

fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?))
}

fn u64_at(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(b.get(at..at + 8)?.try_into().ok()?))
}

/// Checks one chunk record body; `Err` says what is wrong.
fn check_chunk(body: &[u8]) -> Result<(), String> {
    // message_start_time u64, message_end_time u64, uncompressed_size u64, uncompressed_crc u32,
    // compression (u32 length + bytes), records (u64 length + bytes).
    let bad = || "the chunk header is cut short".to_string();
    let size = u64_at(body, 16).ok_or_else(bad)?;
    let crc = u32_at(body, 24).ok_or_else(bad)?;
    let clen = u32_at(body, 28).ok_or_else(bad)? as usize;
    let compression = body.get(32..32 + clen).ok_or_else(bad)?;
    let at = 32 + clen;
    let rlen = u64_at(body, at).ok_or_else(bad)?;
    let records = usize::try_from(rlen)
        .ok()
        .and_then(|n| body.get(at + 8..(at + 8).checked_add(n)?))
        .ok_or_else(|| format!("the chunk's records ({rlen} bytes) run past the chunk"))?;
    if size > MAX_CHUNK_BYTES {
        return Err(format!(
            "the chunk claims {size} uncompressed bytes (more than {MAX_CHUNK_BYTES})"
        ));
    }
    let data: std::borrow::Cow<'_, [u8]> = match compression {
        b"" => records.into(),
        b"zstd" => zstd::bulk::decompress(records, size as usize)
            .map_err(|e| format!("the zstd chunk does not decompress: {e}"))?
            .into(),
        // Other compressions (lz4): left to the MCAP reader's own CRC check.
        _ => return Ok(()),
    };
    if data.len() as u64 != size {
        return Err(format!(
            "the chunk holds {} uncompressed bytes, its header says {size}",
            data.len()
        ));
    }
    if crc != 0 {
        let calculated = crc32fast::hash(&data);
        if calculated != crc {
            return Err(format!(
                "chunk CRC mismatch (stored {crc:#010x}, calculated {calculated:#010x})"
            ));
        }
    }
    Ok(())
}

/// Scans `buf` (a whole file, magic included) and checks every chunk and the data section.
pub fn check(buf: &[u8]) -> Integrity {
    let mut out = Integrity::default();
    let mut at = MAGIC_LEN;
    while at < buf.len() {
        let (Some(&op), Some(len)) = (buf.get(at), u64_at(buf, at + 1)) else {
            out.broken_at = Some(Damage {
                offset: at as u64,
                what: format!(
                    "a record header is cut short ({} bytes left)",
                    buf.len() - at
                ),
            });
            break;
        };
        let body_start = at + 9;
        let Some(end) = usize::try_from(len)
            .ok()
            .and_then(|n| body_start.checked_add(n))
            .filter(|e| *e <= buf.len())
        else {
            out.broken_at = Some(Damage {
                offset: at as u64,
                what: format!(
                    "a record (opcode {op:#04x}) of {len} bytes runs past the end of the file ({} bytes)",
                    buf.len()
                ),
            });
            break;
        };
        let body = &buf[body_start..end];
        match op {
            OP_CHUNK => {
                out.chunks += 1;
                out.chunk_ranges.push(at..end);
                if let Err(what) = check_chunk(body) {
                    out.bad_chunks.push((
                        at..end,
                        Damage {
                            offset: at as u64,
                            what,
                        },
                    ));
                }
            }
            OP_DATA_END => {
                out.data_end = true;
                if let Some(saved) = u32_at(body, 0)
                    && saved != 0
                {
                    let calculated = crc32fast::hash(&buf[..at]);
                    if calculated != saved {
                        out.bad_data_crc = Some(Damage {
                            offset: at as u64,
                            what: format!(
                                "data section CRC mismatch (stored {saved:#010x}, calculated {calculated:#010x}): damage outside the chunks"
                            ),
                        });
                    }
                }
                break;
            }
            OP_FOOTER => break,
            0 => {
                out.broken_at = Some(Damage {
                    offset: at as u64,
                    what: "opcode 0x00 is not an MCAP record".into(),
                });
                break;
            }
            _ => {}
        }
        at = end;
    }
    out
}

/// A copy of `buf` without the byte ranges `skip` (whole records), for tolerant reading.
pub fn without_chunks(buf: &[u8], skip: &[Range<usize>]) -> Vec<u8> {
    let mut out = Vec::with_capacity(buf.len());
    let mut at = 0;
    for r in skip {
        out.extend_from_slice(&buf[at..r.start]);
        at = r.end;
    }
    out.extend_from_slice(&buf[at..]);
    out
}

#[cfg(test)]
mod tests {
    use std::io::Cursor;
    use std::path::Path;
    use std::sync::Arc;
    use std::sync::atomic::AtomicU64;

    use proptest::prelude::*;

    use super::*;
    use crate::reader::{LogContents, ReadError, ReadOptions, parse};
    use crate::records::{Level, LogEvent, ModeChange, Record, StateSample};
    use crate::sink::Envelope;
    use crate::writer::{Compression, Core, WriterOptions};

    fn env(record: Record) -> Envelope {
        Envelope {
            record,
            dropped_before: 0,
        }
    }

    /// A finished log of `n` states (and a few mode changes and log lines) in small chunks.
    fn small_log(compression: Compression, n: u64) -> Vec<u8> {
        let opts = WriterOptions {
            compression,
            chunk_size: 4 * 1024,
            config_toml: "[plant]\ntheta1 = 0.0266\n".to_string(),
            ..WriterOptions::default()
        };
        let mut core = Core::new(
            Cursor::new(Vec::new()),
            Path::new("mem.mcap"),
            &opts,
            Arc::new(AtomicU64::new(0)),
        )
        .unwrap();
        for k in 0..n {
            let t = k as f64 * 5e-4;
            core.write(&env(Record::State(StateSample {
                t,
                x_hat: [t.sin(), t.cos(), k as f64, -t],
                u: (k % 37) as f64 * 0.1,
                ..StateSample::default()
            })))
            .unwrap();
            if k % 150 == 0 {
                core.write(&env(Record::Mode(ModeChange {
                    t,
                    from_q: 0,
                    to_q: 1,
                    p: 1,
                    reason: "test",
                })))
                .unwrap();
                core.write(&env(Record::Log(LogEvent {
                    t,
                    level: Level::Warn,
                    message: "test line",
                    value: k as f64,
                })))
                .unwrap();
            }
        }
        core.finish().unwrap().0.into_inner()
    }

    fn read(buf: &[u8], tolerant: bool) -> Result<LogContents, ReadError> {
        parse(buf, Path::new("mem.mcap"), ReadOptions { tolerant })
    }

    fn same_data(a: &LogContents, b: &LogContents) -> bool {
        a.states == b.states
            && a.modes == b.modes
            && a.timings == b.timings
            && a.logs == b.logs
            && a.config_toml == b.config_toml
    }

    #[test]
    fn a_flipped_bit_inside_a_chunk_fails_strict_reading_naming_the_offset() {
        // Regression (issue 13, row 6): strict `log info/export`, `plot` and `identify` read a
        // log with one flipped bit inside a chunk and exited 0 with changed values.
        for compression in [Compression::None, Compression::Zstd] {
            let good = small_log(compression, 3_000);
            let clean = read(&good, false).unwrap();
            let scan = check(&good);
            assert!(scan.chunks >= 4, "{compression:?}: {} chunks", scan.chunks);
            assert!(scan.bad_chunks.is_empty() && scan.bad_data_crc.is_none());
            let chunk = scan.chunk_ranges[1].clone();
            let mut bad = good.clone();
            bad[chunk.start + chunk.len() * 2 / 3] ^= 0x10;

            match read(&bad, false) {
                Err(ReadError::Corrupt { damage, .. }) => {
                    assert_eq!(damage.offset, chunk.start as u64, "{compression:?}");
                    let msg = read(&bad, false).unwrap_err().to_string();
                    assert!(
                        msg.contains(&format!("byte offset {}", chunk.start)),
                        "{msg}"
                    );
                }
                other => panic!("{compression:?}: expected Corrupt, got {other:?}"),
            }

            // Tolerant: that one chunk is skipped and said so; the rest is the clean data.
            let log = read(&bad, true).unwrap();
            let note = log.damage.clone().unwrap();
            assert!(note.contains("skipped 1 damaged chunk"), "{note}");
            assert!(note.contains(&format!("{} bytes", chunk.len())), "{note}");
            assert!(log.states.len() < clean.states.len());
            assert!(log.states.len() > clean.states.len() / 2);
            for s in &log.states {
                let k = s.x_hat[2] as usize;
                assert_eq!(*s, clean.states[k]);
            }
        }
    }

    #[test]
    fn damage_outside_the_chunks_fails_the_data_section_crc() {
        let good = small_log(Compression::Zstd, 1_000);
        let scan = check(&good);
        let first_chunk = scan.chunk_ranges[0].start;
        // The header record sits between the magic and the first chunk: its profile string.
        let mut bad = good.clone();
        bad[first_chunk - 1] ^= 0x01;
        let e = read(&bad, false).unwrap_err();
        assert!(
            matches!(&e, ReadError::Corrupt { damage, .. } if damage.what.contains("data section CRC")),
            "{e}"
        );
        let log = read(&bad, true).unwrap();
        assert!(log.damage.unwrap().contains("data section CRC"));
    }

    #[test]
    fn a_huge_claimed_chunk_size_is_damage_not_an_allocation() {
        let good = small_log(Compression::Zstd, 1_000);
        let chunk = check(&good).chunk_ranges[0].clone();
        let mut bad = good.clone();
        // uncompressed_size is the third u64 of the chunk body (record header is 9 bytes).
        bad[chunk.start + 9 + 16 + 7] = 0x7f;
        let scan = check(&bad);
        assert_eq!(scan.bad_chunks.len(), 1);
        assert!(scan.bad_chunks[0].1.what.contains("uncompressed bytes"));
        assert!(read(&bad, false).is_err());
        let _ = read(&bad, true);
    }

    proptest! {
        // Bounded: each case reads a 1 500-state log twice (a few ms); 48 cases per property.
        #![proptest_config(ProptestConfig::with_cases(48))]

        #[test]
        fn a_bit_flip_is_detected_or_changes_nothing(
            zstd in any::<bool>(),
            at in 0.0f64..1.0,
            bit in 0u8..8,
        ) {
            let compression = if zstd { Compression::Zstd } else { Compression::None };
            let good = small_log(compression, 1_500);
            let clean = read(&good, false).unwrap();
            let mut bad = good.clone();
            let i = ((at * bad.len() as f64) as usize).min(bad.len() - 1);
            bad[i] ^= 1 << bit;
            if let Ok(log) = read(&bad, false) {
                prop_assert!(same_data(&log, &clean), "flip at byte {} bit {} changed the data", i, bit);
            }
            // Tolerant reading never panics; what it returns is a prefix or the clean data
            // minus skipped chunks, every state equal to the clean one.
            if let Ok(log) = read(&bad, true) {
                for s in &log.states {
                    let k = s.x_hat[2] as usize;
                    prop_assert!(k < clean.states.len() && *s == clean.states[k]);
                }
            }
        }

        #[test]
        fn a_truncation_is_detected_or_changes_nothing(
            zstd in any::<bool>(),
            at in 0.0f64..1.0,
        ) {
            let compression = if zstd { Compression::Zstd } else { Compression::None };
            let good = small_log(compression, 1_500);
            let clean = read(&good, false).unwrap();
            let cut = (at * good.len() as f64) as usize;
            if let Ok(log) = read(&good[..cut], false) {
                prop_assert!(same_data(&log, &clean), "a cut at {} changed the data", cut);
            }
            if let Ok(log) = read(&good[..cut], true) {
                prop_assert!(log.states.len() <= clean.states.len());
                prop_assert!(log.states[..] == clean.states[..log.states.len()]);
            }
        }
    }
}
