//! The integrity of an MCAP file, checked before any message is decoded: the record framing,
//! every chunk's CRC (of its uncompressed records) and the framing of the records inside it, the
//! data section's CRC (every byte before the `DataEnd` record) and the summary section's CRC (the
//! footer's `summary_crc`, which Foxglove's indexed reader relies on), each with the byte offset
//! of whatever does not match.
//!
//! [`check_stream`] streams a file once through fixed buffers ([`check`] scans a buffer), so its
//! memory does not grow with the file: a chunk is decompressed and hashed piece by piece, a
//! length is never trusted (a record running past the end of the file, a chunk claiming more
//! than [`MAX_CHUNK_BYTES`] or a record longer than [`MAX_RECORD_BYTES`] is damage, not an
//! allocation), and a file that is a hole of zeros after its magic stops the scan at its ninth
//! byte. Used by the
//! [`reader`](crate::reader): strict reading fails on the first [`Damage`]; tolerant reading
//! reads the file through [`Spliced`], without the damaged chunks and the damaged summary, up to
//! where the framing breaks.

use std::io::{self, Read, Seek, SeekFrom};
use std::ops::Range;

const MAGIC_LEN: u64 = 8;
/// Opcode and length of a record.
const RECORD_HEADER: usize = 9;
const OP_FOOTER: u8 = 0x02;
const OP_MESSAGE: u8 = 0x05;
const OP_CHUNK: u8 = 0x06;
const OP_DATA_END: u8 = 0x0F;
/// Bytes read (and decompressed) at a time.
const BLOCK: usize = 64 * 1024;
/// The footer's body: `summary_start` u64, `summary_offset_start` u64, `summary_crc` u32.
const FOOTER_BODY: u64 = 20;

/// A chunk claiming more uncompressed (or compressed) bytes than this is damaged (the writer's
/// chunks are a few MiB at most).
pub const MAX_CHUNK_BYTES: u64 = 1 << 30;

/// A record longer than this, outside a chunk or inside one, is damaged: the writer's largest
/// are the configuration's attachment and metadata (a few KiB; a configuration file is at most
/// 16 MiB). The reader holds at most one such record at a time.
pub const MAX_RECORD_BYTES: u64 = 16 << 20;

/// zstd's window at most (2^24 = 16 MiB; the writer's level uses 2 MiB): a frame asking for a
/// larger one is damage, not an allocation.
const ZSTD_WINDOW_LOG_MAX: u32 = 24;

/// One damaged place in a file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Damage {
    /// Byte offset of the damaged record (its opcode) or section in the file.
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
    /// Chunks whose CRC does not match, that do not decompress or whose records are not framed:
    /// their byte ranges (whole records) and what is wrong.
    pub bad_chunks: Vec<(Range<usize>, Damage)>,
    /// Chunks checked in all.
    pub chunks: u64,
    /// The byte ranges of all chunks (whole records), in file order.
    pub chunk_ranges: Vec<Range<usize>>,
    /// The data-section CRC does not match (`None` when it matches, is not stored, or the file
    /// has no `DataEnd` record).
    pub bad_data_crc: Option<Damage>,
    /// The summary section does not match the footer's `summary_crc`, or the footer's
    /// `summary_start` does not point at it (`None` when it matches or is not stored).
    pub bad_summary: Option<Damage>,
    /// Where the record framing breaks (a record running past the end, one longer than it may
    /// be, opcode 0) or the file ends without its footer; a file cut short by a crash ends here.
    pub broken_at: Option<Damage>,
    /// Whether a `DataEnd` record was found.
    pub data_end: bool,
    /// Where the summary section begins (the byte after the `DataEnd` record), if there is one.
    pub summary_start: Option<u64>,
    /// Whether the footer was reached and names a summary section that matches its CRC.
    pub summary_present: bool,
    /// Message records before `broken_at`, outside chunks and in the good chunks.
    pub messages: u64,
}

impl Integrity {
    /// The first damage in file order, if any (bad chunk, broken framing, data or summary CRC).
    pub fn first(&self) -> Option<&Damage> {
        self.bad_chunks
            .first()
            .map(|(_, d)| d)
            .into_iter()
            .chain(self.broken_at.as_ref())
            .chain(self.bad_data_crc.as_ref())
            .chain(self.bad_summary.as_ref())
            .min_by_key(|d| d.offset)
    }
}

fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?))
}

fn u64_at(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(b.get(at..at + 8)?.try_into().ok()?))
}

/// The file being scanned: its position, length and the running CRCs of the data section and
/// the summary section.
struct Scan<R> {
    r: R,
    at: u64,
    len: u64,
    data: Option<crc32fast::Hasher>,
    summary: Option<crc32fast::Hasher>,
    buf: Vec<u8>,
}

impl<R: Read> Scan<R> {
    fn hash(&mut self, b: &[u8]) {
        for h in [&mut self.data, &mut self.summary].into_iter().flatten() {
            h.update(b);
        }
    }

    /// Reads `out.len()` bytes (the caller checked they are in the file) into the running CRCs.
    fn read(&mut self, out: &mut [u8]) -> io::Result<()> {
        self.r.read_exact(out)?;
        self.hash(out);
        self.at += out.len() as u64;
        Ok(())
    }

    /// Streams the next `n` bytes through the CRCs and `f`, a block at a time.
    fn stream(&mut self, mut n: u64, mut f: impl FnMut(&[u8])) -> io::Result<()> {
        let mut buf = std::mem::take(&mut self.buf);
        buf.resize(BLOCK, 0);
        while n > 0 {
            let k = n.min(BLOCK as u64) as usize;
            self.read(&mut buf[..k])?;
            f(&buf[..k]);
            n -= k as u64;
        }
        self.buf = buf;
        Ok(())
    }
}

/// The framing of the records inside a chunk (opcode `u8`, length `u64` LE, body), followed
/// across the pieces the chunk is decompressed in.
#[derive(Default)]
struct Framing {
    header: [u8; RECORD_HEADER],
    have: usize,
    skip: u64,
    /// Bytes of records seen.
    at: u64,
    messages: u64,
    error: Option<String>,
}

impl Framing {
    fn feed(&mut self, mut b: &[u8]) {
        while !b.is_empty() && self.error.is_none() {
            if self.skip > 0 {
                let k = self.skip.min(b.len() as u64) as usize;
                self.skip -= k as u64;
                self.at += k as u64;
                b = &b[k..];
                continue;
            }
            let k = (RECORD_HEADER - self.have).min(b.len());
            self.header[self.have..self.have + k].copy_from_slice(&b[..k]);
            self.have += k;
            self.at += k as u64;
            b = &b[k..];
            if self.have < RECORD_HEADER {
                continue;
            }
            self.have = 0;
            let op = self.header[0];
            let len = u64_at(&self.header, 1).unwrap_or(u64::MAX);
            let start = self.at - RECORD_HEADER as u64;
            if op == 0 {
                self.error = Some(format!(
                    "the record at byte {start} of the chunk's records has opcode 0x00"
                ));
            } else if len > MAX_RECORD_BYTES {
                self.error = Some(format!(
                    "the record at byte {start} of the chunk's records claims {len} bytes (more than {MAX_RECORD_BYTES})"
                ));
            } else {
                self.messages += u64::from(op == OP_MESSAGE);
                self.skip = len;
            }
        }
    }

    fn finish(self) -> Result<u64, String> {
        match self.error {
            Some(e) => Err(e),
            None if self.have != 0 || self.skip != 0 => {
                Err("the chunk's last record is cut short".into())
            }
            None => Ok(self.messages),
        }
    }
}

/// The uncompressed records of a chunk, as they are decompressed: their CRC, size and framing.
struct Records {
    hasher: crc32fast::Hasher,
    size: u64,
    claimed: u64,
    framing: Framing,
}

impl Records {
    fn feed(&mut self, b: &[u8]) {
        self.size += b.len() as u64;
        if self.size <= self.claimed {
            self.hasher.update(b);
            self.framing.feed(b);
        }
    }
}

/// A zstd stream decompressed a piece at a time into [`Records`].
struct Zstd {
    decoder: zstd::stream::raw::Decoder<'static>,
    out: Vec<u8>,
    /// The decoder's hint after the last call: 0 when a frame has just ended.
    hint: usize,
}

impl Zstd {
    fn new() -> io::Result<Zstd> {
        let mut decoder = zstd::stream::raw::Decoder::new()?;
        decoder.set_parameter(zstd::stream::raw::DParameter::WindowLogMax(
            ZSTD_WINDOW_LOG_MAX,
        ))?;
        Ok(Zstd {
            decoder,
            out: vec![0; BLOCK],
            hint: 0,
        })
    }

    /// Decompresses `piece` (empty: flushes what the decoder holds) into `records`.
    fn feed(&mut self, piece: &[u8], records: &mut Records) -> io::Result<()> {
        use zstd::stream::raw::{InBuffer, Operation, OutBuffer};
        let mut input = InBuffer::around(piece);
        loop {
            let mut output = OutBuffer::around(&mut self.out[..]);
            let read = input.pos();
            let hint = self.decoder.run(&mut input, &mut output)?;
            let wrote = output.pos();
            if input.pos() > read || wrote > 0 {
                // A call that did nothing (a flush at a frame's end) says nothing of the frame.
                self.hint = hint;
            }
            records.feed(&self.out[..wrote]);
            if records.size > records.claimed {
                return Ok(());
            }
            if input.pos() == piece.len() && wrote < self.out.len() {
                return Ok(());
            }
        }
    }
}

/// Checks one chunk record whose body (`len` bytes) is next in `scan`, reading all of it;
/// returns the message records it holds, or what is wrong.
fn check_chunk<R: Read>(scan: &mut Scan<R>, len: u64) -> io::Result<Result<u64, String>> {
    // message_start_time u64, message_end_time u64, uncompressed_size u64, uncompressed_crc u32,
    // compression (u32 length + bytes), records (u64 length + bytes), padding.
    let end = scan.at + len;
    let drain = |scan: &mut Scan<R>, e: String| -> io::Result<Result<u64, String>> {
        scan.stream(end - scan.at, |_| {})?;
        Ok(Err(e))
    };
    let mut head = [0u8; 32];
    if len < head.len() as u64 {
        return drain(scan, "the chunk header is cut short".into());
    }
    scan.read(&mut head)?;
    let size = u64_at(&head, 16).unwrap_or(u64::MAX);
    let crc = u32_at(&head, 24).unwrap_or(0);
    let clen = u64::from(u32_at(&head, 28).unwrap_or(u32::MAX));
    if clen > 64 || end - scan.at < clen + 8 {
        return drain(
            scan,
            format!("the chunk's compression name ({clen} bytes) is cut short or not a name"),
        );
    }
    let mut compression = vec![0u8; clen as usize + 8];
    scan.read(&mut compression)?;
    let rlen = u64_at(&compression, clen as usize).unwrap_or(u64::MAX);
    compression.truncate(clen as usize);
    if rlen > end - scan.at {
        return drain(
            scan,
            format!("the chunk's records ({rlen} bytes) run past the chunk"),
        );
    }
    if size > MAX_CHUNK_BYTES || rlen > MAX_CHUNK_BYTES {
        return drain(
            scan,
            format!(
                "the chunk claims {size} uncompressed bytes in {rlen} (more than {MAX_CHUNK_BYTES})"
            ),
        );
    }
    let mut records = Records {
        hasher: crc32fast::Hasher::new(),
        size: 0,
        claimed: size,
        framing: Framing::default(),
    };
    let outcome = match compression.as_slice() {
        b"" | b"zstd" if rlen == 0 => None,
        b"" => {
            scan.stream(rlen, |b| records.feed(b))?;
            None
        }
        b"zstd" => {
            let mut z = Zstd::new()?;
            let mut error = None;
            scan.stream(rlen, |b| {
                if error.is_none()
                    && let Err(e) = z.feed(b, &mut records)
                {
                    error = Some(format!("the zstd chunk does not decompress: {e}"));
                }
            })?;
            if error.is_none() {
                match z.feed(&[], &mut records) {
                    Err(e) => error = Some(format!("the zstd chunk does not decompress: {e}")),
                    Ok(()) if z.hint != 0 && records.size <= size => {
                        error = Some("the zstd chunk ends inside a frame".into());
                    }
                    Ok(()) => {}
                }
            }
            error
        }
        // Other compressions (lz4): left to the MCAP reader's own CRC check.
        _ => {
            scan.stream(end - scan.at, |_| {})?;
            return Ok(Ok(0));
        }
    };
    scan.stream(end - scan.at, |_| {})?;
    if let Some(e) = outcome {
        return Ok(Err(e));
    }
    if records.size != size {
        return Ok(Err(if records.size > size {
            format!("the chunk holds more than the {size} uncompressed bytes its header says")
        } else {
            format!(
                "the chunk holds {} uncompressed bytes, its header says {size}",
                records.size
            )
        }));
    }
    let calculated = records.hasher.finalize();
    if crc != 0 && calculated != crc {
        return Ok(Err(format!(
            "chunk CRC mismatch (stored {crc:#010x}, calculated {calculated:#010x})"
        )));
    }
    Ok(records.framing.finish())
}

/// `a..b` as byte indices (a file larger than the address space cannot be indexed anyway).
fn span(a: u64, b: u64) -> Range<usize> {
    let at = |v: u64| usize::try_from(v).unwrap_or(usize::MAX);
    at(a)..at(b)
}

/// [`check_stream`] of a whole file in memory.
pub fn check(buf: &[u8]) -> Integrity {
    check_stream(buf, buf.len() as u64).unwrap_or_else(|e| Integrity {
        // Reading a slice of the length given does not fail; if it did, nothing is trusted.
        broken_at: Some(Damage {
            offset: 0,
            what: e.to_string(),
        }),
        ..Integrity::default()
    })
}

/// Scans a file of `len` bytes from its start (magic included, checked by the caller) and
/// checks its framing, every chunk, the data section and the summary section, streaming. Only
/// I/O errors are `Err`; damage is in the [`Integrity`].
pub fn check_stream<R: Read>(r: R, len: u64) -> io::Result<Integrity> {
    let mut out = Integrity::default();
    let mut scan = Scan {
        r,
        at: 0,
        len,
        data: Some(crc32fast::Hasher::new()),
        summary: None,
        buf: Vec::new(),
    };
    if len < MAGIC_LEN {
        out.broken_at = Some(Damage {
            offset: 0,
            what: "the file is shorter than the MCAP magic".into(),
        });
        return Ok(out);
    }
    let mut magic = [0u8; MAGIC_LEN as usize];
    scan.read(&mut magic)?;
    let broken = |offset: u64, what: String| Some(Damage { offset, what });
    loop {
        let at = scan.at;
        let left = scan.len - at;
        if left == 0 {
            out.broken_at = broken(
                at,
                "the file ends without its footer (cut short, as by a crash)".into(),
            );
            break;
        }
        if left < RECORD_HEADER as u64 {
            out.broken_at = broken(
                at,
                format!("a record header is cut short ({left} bytes left)"),
            );
            break;
        }
        let mut header = [0u8; RECORD_HEADER];
        scan.r.read_exact(&mut header)?;
        scan.at += RECORD_HEADER as u64;
        let op = header[0];
        let len = u64_at(&header, 1).unwrap_or(u64::MAX);
        if len > left - RECORD_HEADER as u64 {
            out.broken_at = broken(
                at,
                format!(
                    "a record (opcode {op:#04x}) of {len} bytes runs past the end of the file ({} bytes)",
                    scan.len
                ),
            );
            break;
        }
        if op == 0 {
            out.broken_at = broken(at, "opcode 0x00 is not an MCAP record".into());
            break;
        }
        if op != OP_CHUNK && len > MAX_RECORD_BYTES {
            out.broken_at = broken(
                at,
                format!(
                    "a record (opcode {op:#04x}) of {len} bytes is longer than the {MAX_RECORD_BYTES} a pendubot log's records may have"
                ),
            );
            break;
        }
        let end = at + RECORD_HEADER as u64 + len;
        match op {
            OP_CHUNK => {
                scan.hash(&header);
                out.chunks += 1;
                let range = span(at, end);
                out.chunk_ranges.push(range.clone());
                match check_chunk(&mut scan, len)? {
                    Ok(messages) => out.messages += messages,
                    Err(what) => out.bad_chunks.push((range, Damage { offset: at, what })),
                }
            }
            OP_DATA_END => {
                out.data_end = true;
                let calculated = scan.data.take().map(crc32fast::Hasher::finalize);
                let mut body = vec![0u8; len as usize];
                scan.read(&mut body)?;
                if let (Some(saved), Some(calculated)) = (u32_at(&body, 0), calculated)
                    && saved != 0
                    && calculated != saved
                {
                    out.bad_data_crc = broken(
                        at,
                        format!(
                            "data section CRC mismatch (stored {saved:#010x}, calculated {calculated:#010x}): damage outside the chunks"
                        ),
                    );
                }
                out.summary_start = Some(end);
                scan.summary = Some(crc32fast::Hasher::new());
            }
            OP_FOOTER => {
                scan.hash(&header);
                if len < FOOTER_BODY {
                    out.broken_at = broken(at, format!("the footer has {len} bytes, not 20"));
                    break;
                }
                let mut body = [0u8; FOOTER_BODY as usize];
                scan.read(&mut body[..16])?;
                // The CRC covers the summary and the footer up to summary_offset_start.
                let calculated = scan.summary.take().map(crc32fast::Hasher::finalize);
                scan.r.read_exact(&mut body[16..])?;
                scan.at += 4;
                scan.stream(len - FOOTER_BODY, |_| {})?;
                out.bad_summary = summary_damage(out.summary_start, &body, at, calculated);
                out.summary_present =
                    u64_at(&body, 0).unwrap_or(0) != 0 && out.bad_summary.is_none();
                break;
            }
            _ => {
                scan.hash(&header);
                out.messages += u64::from(op == OP_MESSAGE);
                scan.stream(len, |_| {})?;
            }
        }
    }
    Ok(out)
}

/// What is wrong with the summary section that begins at `start` (after `DataEnd`, if there
/// is one) and ends at the footer at `footer` (whose body is `body`; `calculated` is the CRC
/// of the bytes its `summary_crc` covers), if anything.
fn summary_damage(
    start: Option<u64>,
    body: &[u8; FOOTER_BODY as usize],
    footer: u64,
    calculated: Option<u32>,
) -> Option<Damage> {
    let start = start?;
    let summary_start = u64_at(body, 0).unwrap_or(0);
    if summary_start != 0 && summary_start != start {
        return Some(Damage {
            offset: footer,
            what: format!(
                "the footer's summary_start ({summary_start}) is not where the summary section begins ({start})"
            ),
        });
    }
    let saved = u32_at(body, 16).unwrap_or(0);
    let calculated = calculated?;
    (saved != 0 && saved != calculated).then(|| Damage {
        offset: start,
        what: format!(
            "summary section CRC mismatch over bytes {start}..{} (stored {saved:#010x} in the footer at byte offset {footer}, calculated {calculated:#010x}): the index that Foxglove's indexed reader uses is damaged",
            footer + RECORD_HEADER as u64 + 16
        ),
    })
}

/// The bytes `0..end` of a file without the byte ranges `skip` (whole records, sorted): what
/// tolerant reading reads, streamed.
pub struct Spliced<R> {
    r: R,
    pos: u64,
    end: u64,
    skip: Vec<Range<u64>>,
    next: usize,
}

impl<R: Read + Seek> Spliced<R> {
    /// `r` from its start, without `skip` and ending at `end`.
    pub fn new(mut r: R, end: u64, skip: Vec<Range<u64>>) -> io::Result<Spliced<R>> {
        r.seek(SeekFrom::Start(0))?;
        Ok(Spliced {
            r,
            pos: 0,
            end,
            skip,
            next: 0,
        })
    }
}

impl<R: Read + Seek> Read for Spliced<R> {
    fn read(&mut self, out: &mut [u8]) -> io::Result<usize> {
        while let Some(r) = self.skip.get(self.next).filter(|r| r.start <= self.pos) {
            if r.end > self.pos {
                self.pos = r.end;
                self.r.seek(SeekFrom::Start(self.pos))?;
            }
            self.next += 1;
        }
        let limit = self
            .skip
            .get(self.next)
            .map_or(self.end, |r| r.start.min(self.end));
        if self.pos >= limit {
            return Ok(0);
        }
        let n = usize::try_from(limit - self.pos)
            .unwrap_or(usize::MAX)
            .min(out.len());
        let k = self.r.read(&mut out[..n])?;
        self.pos += k as u64;
        Ok(k)
    }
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

    const MAGIC_BYTES: &[u8] = b"\x89MCAP0\r\n";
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

    fn scan(buf: &[u8]) -> Integrity {
        check(buf)
    }

    fn bytes(r: &Range<usize>) -> Range<usize> {
        r.clone()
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
            let integrity = scan(&good);
            assert!(
                integrity.chunks >= 4,
                "{compression:?}: {} chunks",
                integrity.chunks
            );
            assert_eq!(integrity.first(), None);
            assert!(integrity.summary_present);
            let chunk = bytes(&integrity.chunk_ranges[1]);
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
        let first_chunk = scan(&good).chunk_ranges[0].start;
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
        let chunk = bytes(&scan(&good).chunk_ranges[0]);
        let mut bad = good.clone();
        // uncompressed_size is the third u64 of the chunk body (record header is 9 bytes).
        bad[chunk.start + 9 + 16 + 7] = 0x7f;
        let integrity = scan(&bad);
        assert_eq!(integrity.bad_chunks.len(), 1);
        assert!(
            integrity.bad_chunks[0]
                .1
                .what
                .contains("uncompressed bytes")
        );
        assert!(read(&bad, false).is_err());
        let _ = read(&bad, true);
    }

    /// The top-level records of `buf` from `at` on: (opcode, offset).
    fn records_from(buf: &[u8], mut at: usize) -> Vec<(u8, usize)> {
        let mut out = Vec::new();
        while at + 9 <= buf.len() {
            let len = u64::from_le_bytes(buf[at + 1..at + 9].try_into().unwrap()) as usize;
            out.push((buf[at], at));
            at += 9 + len;
        }
        out
    }

    #[test]
    fn a_flipped_bit_in_the_summary_fails_strict_reading_and_tolerant_reading_ignores_it() {
        // Regression (issue 23, row 5): a bit flipped in a Schema or ChunkIndex record of the
        // summary gave "complete (summary present)", while Foxglove's reader uses it. Since
        // issue 21 the summary has no chunk indexes; its Statistics record stands in.
        const SCHEMA: u8 = 0x03;
        const STATISTICS: u8 = 0x0B;
        for compression in [Compression::None, Compression::Zstd] {
            let good = small_log(compression, 2_000);
            let clean = read(&good, false).unwrap();
            assert!(clean.summary_present && clean.damage.is_none());
            let start = scan(&good).summary_start.unwrap() as usize;
            let summary = records_from(&good, start);
            for op in [SCHEMA, STATISTICS] {
                let &(_, at) = summary
                    .iter()
                    .find(|(o, _)| *o == op)
                    .unwrap_or_else(|| panic!("no record {op:#04x} in the summary"));
                let mut bad = good.clone();
                bad[at + 9 + 3] ^= 0x04;
                match read(&bad, false) {
                    Err(ReadError::Corrupt { damage, .. }) => {
                        assert_eq!(damage.offset, start as u64, "{compression:?} {op}");
                        assert!(damage.what.contains("summary section CRC"), "{damage}");
                        let msg = read(&bad, false).unwrap_err().to_string();
                        assert!(msg.contains(&format!("byte offset {start}")), "{msg}");
                    }
                    other => panic!("{compression:?} {op:#04x}: expected Corrupt, got {other:?}"),
                }
                let log = read(&bad, true).unwrap();
                assert!(same_data(&log, &clean), "{compression:?} {op:#04x}");
                assert_eq!(log.states.len(), clean.states.len());
                assert!(!log.summary_present);
                let note = log.damage.unwrap();
                assert!(note.contains("summary was ignored"), "{note}");
            }
        }
    }

    #[test]
    fn every_bit_flip_in_the_summary_or_footer_fails_strict_reading() {
        let good = small_log(Compression::Zstd, 1_000);
        let start = scan(&good).summary_start.unwrap() as usize;
        // About 400 positions, the footer and the end magic among them.
        let step = ((good.len() - start) / 400).max(1);
        let positions = (start..good.len())
            .step_by(step)
            .chain(good.len() - 40..good.len());
        for i in positions {
            let mut bad = good.clone();
            bad[i] ^= 1 << (i % 8);
            assert!(
                read(&bad, false).is_err(),
                "a flip at byte {i} (summary from {start}) was not detected"
            );
        }
    }

    #[test]
    fn a_file_of_zeros_after_its_magic_is_broken_at_byte_8() {
        let mut buf = MAGIC_BYTES.to_vec();
        buf.resize(1 << 20, 0);
        let integrity = scan(&buf);
        assert_eq!(integrity.broken_at.as_ref().map(|d| d.offset), Some(8));
        match read(&buf, false) {
            Err(ReadError::Damaged {
                messages, reason, ..
            }) => {
                assert_eq!(messages, 0);
                assert!(
                    reason.contains("byte offset 8") && reason.contains("0x00"),
                    "{reason}"
                );
            }
            other => panic!("expected Damaged, got {other:?}"),
        }
        // A chunk whose records are zeros and whose CRC is not stored: records of opcode 0,
        // damage, not thousands of empty records.
        let good = small_log(Compression::None, 500);
        let chunk = bytes(&scan(&good).chunk_ranges[0]);
        let mut bad = good.clone();
        bad[chunk.start + 9 + 24..chunk.start + 9 + 28].fill(0);
        bad[chunk.start + 9 + 32 + 8..chunk.end].fill(0);
        let integrity = scan(&bad);
        assert_eq!(integrity.bad_chunks.len(), 1);
        assert!(
            integrity.bad_chunks[0].1.what.contains("opcode 0x00"),
            "{:?}",
            integrity.bad_chunks
        );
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
