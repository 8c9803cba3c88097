//! Retention: the log directory held within `log.keep_mb` by deleting the oldest complete
//! files of ours, never the file being written and never a file that is not ours.
//!
//! A file is *ours* when its name is one the daemon gives (`pendubot-YYYYMMDDTHHMMSSZ`, an
//! optional `-N` when that name was taken, an optional `.partNNN` for a rotated part, then
//! `.mcap`; see [`parse_log_name`]), it is a regular file (not a symbolic link), and it starts
//! with the MCAP magic and a header whose library is `pendubot-log …`. It is *complete* when it
//! also ends with the MCAP magic (its footer was written). Files are ordered oldest first by
//! the UTC start time in their name, then the duplicate number, then the part. Every file of
//! ours counts towards the budget; only complete ones are deleted (an incomplete one, left by a
//! crash, is evidence somebody may want).
//!
//! Called by the writer thread at its start and after each rotation; directory I/O, never on
//! the loop's thread.

use super::*;

const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Where a log file's name puts it among the others: its UTC start stamp, the `-N` suffix of a
/// taken name (0 if none) and its part (1 for the first file).
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct LogName {
    /// `YYYYMMDDTHHMMSSZ`.
    pub stamp: String,
    /// The `-N` of `pendubot-STAMP-N.mcap`, 0 without one.
    pub dup: u32,
    /// The part: 1 for the first file, N for `.partNNN`.
    pub part: u32,
}

/// The [`LogName`] of `name` if it is a name the writer gives, else `None`.
pub fn parse_log_name(name: &str) -> Option<LogName> {
    let rest = name.strip_prefix("pendubot-")?.strip_suffix(".mcap")?;
    let (head, part) = match rest.rsplit_once(".part") {
        Some((h, p)) if !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit()) => {
            (h, p.parse().ok()?)
        }
        Some(_) => return None,
        None => (rest, 1),
    };
    let (stamp, dup) = match head.split_once('-') {
        Some((s, d)) if !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()) => {
            (s, d.parse().ok()?)
        }
        Some(_) => return None,
        None => (head, 0),
    };
    let b = stamp.as_bytes();
    let digits = |r: std::ops::Range<usize>| b[r].iter().all(u8::is_ascii_digit);
    let ok = b.len() == 16 && digits(0..8) && b[8] == b'T' && digits(9..15) && b[15] == b'Z';
    ok.then(|| LogName {
        stamp: stamp.to_string(),
        dup,
        part,
    })
}

/// One file of ours in the directory.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OurFile {
    /// Its place among the others.
    pub name: LogName,
    /// The file.
    pub path: PathBuf,
    /// Its size, bytes.
    pub bytes: u64,
    /// Whether it ends with the MCAP magic (finished).
    pub complete: bool,
}

/// Whether `f` starts like a file the pendubot writer wrote: the magic, then a header record
/// whose library string starts with `pendubot-log`.
fn written_by_us(f: &mut File) -> bool {
    use std::io::Read;
    // magic, opcode, record length, profile length.
    let mut head = [0u8; 8 + 1 + 8 + 4];
    if f.read_exact(&mut head).is_err() || head[..8] != MAGIC[..] || head[8] != 0x01 {
        return false;
    }
    let profile_len = u32::from_le_bytes([head[17], head[18], head[19], head[20]]);
    if profile_len > 1024 {
        return false;
    }
    let mut rest = vec![0u8; profile_len as usize + 4 + 12];
    if f.read_exact(&mut rest).is_err() {
        return false;
    }
    let p = profile_len as usize;
    let lib_len = u32::from_le_bytes([rest[p], rest[p + 1], rest[p + 2], rest[p + 3]]);
    lib_len >= 12 && &rest[p + 4..p + 16] == b"pendubot-log"
}

/// Whether the last bytes of `f` (of `len` bytes) are the MCAP magic.
fn ends_with_magic(f: &mut File, len: u64) -> bool {
    use std::io::{Read, SeekFrom};
    let mut tail = [0u8; 8];
    len >= 16
        && f.seek(SeekFrom::Start(len - 8)).is_ok()
        && f.read_exact(&mut tail).is_ok()
        && tail == *MAGIC
}

/// The files of ours in `dir`, oldest first (see the module docs).
pub fn our_files(dir: &Path) -> io::Result<Vec<OurFile>> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        let Some(name) = entry.file_name().to_str().and_then(parse_log_name) else {
            continue;
        };
        // Not following a symbolic link: only regular files are looked at.
        let Ok(meta) = std::fs::symlink_metadata(entry.path()) else {
            continue;
        };
        if !meta.file_type().is_file() {
            continue;
        }
        let Ok(mut f) = File::open(entry.path()) else {
            continue;
        };
        if !written_by_us(&mut f) {
            continue;
        }
        let complete = ends_with_magic(&mut f, meta.len());
        out.push(OurFile {
            name,
            path: entry.path(),
            bytes: meta.len(),
            complete,
        });
    }
    out.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(out)
}

/// What [`prune`] did.
#[derive(Debug, Default)]
pub struct Pruned {
    /// The files deleted, with their sizes.
    pub deleted: Vec<(PathBuf, u64)>,
    /// The files whose deletion failed, with the error.
    pub failed: Vec<(PathBuf, io::Error)>,
}

/// Deletes the oldest complete files of ours in `dir` (never `current`) until ours total at
/// most `keep_bytes − reserve_bytes` (room for the file being written to grow into).
pub fn prune(
    dir: &Path,
    keep_bytes: u64,
    reserve_bytes: u64,
    current: &Path,
) -> io::Result<Pruned> {
    let files = our_files(dir)?;
    let budget = keep_bytes.saturating_sub(reserve_bytes);
    let mut total: u64 = files.iter().map(|f| f.bytes).sum();
    let mut deleted = Vec::new();
    let mut failed = Vec::new();
    for f in &files {
        if total <= budget {
            break;
        }
        if !f.complete || same_file(&f.path, current) {
            continue;
        }
        match std::fs::remove_file(&f.path) {
            Ok(()) => {
                total -= f.bytes;
                deleted.push((f.path.clone(), f.bytes));
            }
            Err(e) => failed.push((f.path.clone(), e)),
        }
    }
    Ok(Pruned { deleted, failed })
}

/// Whether `a` and `b` name one file (same device and inode; same path if either is missing).
fn same_file(a: &Path, b: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(x), Ok(y)) => (x.dev(), x.ino()) == (y.dev(), y.ino()),
        _ => a == b,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_names_parse_and_order_oldest_first() {
        let n = |s: &str| parse_log_name(s).unwrap();
        assert_eq!(
            n("pendubot-20261217T193000Z.mcap"),
            LogName {
                stamp: "20261217T193000Z".into(),
                dup: 0,
                part: 1
            }
        );
        assert_eq!(n("pendubot-20261217T193000Z.part002.mcap").part, 2);
        assert_eq!(n("pendubot-20261217T193000Z-3.part1000.mcap").dup, 3);
        // Part 1000 comes after part 999, which a plain sort of the names gets wrong.
        assert!(
            n("pendubot-20261217T193000Z.part999.mcap")
                < n("pendubot-20261217T193000Z.part1000.mcap")
        );
        assert!(n("pendubot-20261217T193000Z.part999.mcap") < n("pendubot-20261217T193001Z.mcap"));
        for other in [
            "pendubot-20261217T193000Z.mcap.bak",
            "notes.mcap",
            "pendubot-2026121T193000Z.mcap",
            "pendubot-20261217T193000Z.partx.mcap",
            "pendubot-20261217T193000Z-.mcap",
            "pendubot-20261217X193000Z.mcap",
            ".pendubotd.lock",
        ] {
            assert_eq!(parse_log_name(other), None, "{other}");
        }
    }
}
