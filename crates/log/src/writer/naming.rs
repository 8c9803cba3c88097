//! Naming and preparing: log file names, the log directory, the parts of a rotated log.

use super::*;

/// `pendubot-YYYYMMDDTHHMMSSZ.mcap` for the UTC time `t`.
pub fn log_file_name(t: SystemTime) -> String {
    let secs = t
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let (y, mo, d) = civil_from_days((secs / 86_400) as i64);
    let s = secs % 86_400;
    format!(
        "pendubot-{y:04}{mo:02}{d:02}T{:02}{:02}{:02}Z.mcap",
        s / 3600,
        (s / 60) % 60,
        s % 60
    )
}

/// Year, month, day of the proleptic Gregorian calendar for days since 1970-01-01
/// (H. Hinnant's `civil_from_days`).
pub(crate) fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

/// Creates `dir` if it is missing (with its parents; the new folders get mode 0750), then
/// checks that a file can be created, written and synced in it.
pub fn prepare_log_dir(dir: impl AsRef<Path>) -> Result<(), WriterError> {
    use std::os::unix::fs::DirBuilderExt;
    let dir = dir.as_ref();
    if !dir.is_dir() {
        std::fs::DirBuilder::new()
            .recursive(true)
            .mode(0o750)
            .create(dir)
            .map_err(|source| WriterError::DirCreate {
                path: dir.to_path_buf(),
                source,
            })?;
    }
    check_dir_writable(dir)
}

/// Checks that `dir` exists and a file can be created, written and synced in it.
pub fn check_dir_writable(dir: impl AsRef<Path>) -> Result<(), WriterError> {
    let dir = dir.as_ref();
    let err = |source| WriterError::DirNotWritable {
        path: dir.to_path_buf(),
        source,
    };
    let probe = dir.join(format!(
        ".pendubot-write-test-{}-{}",
        std::process::id(),
        unix_ns(SystemTime::now())
    ));
    let mut f = OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
        .map_err(err)?;
    let r = f.write_all(b"ok").and_then(|()| f.sync_all());
    drop(f);
    let removed = std::fs::remove_file(&probe);
    r.map_err(err)?;
    removed.map_err(err)
}

/// The name of part `part` (1, 2, …) of a log whose first file is `first`: the first part is
/// `first` itself, later ones `STEM.partNNN.mcap` beside it (so `ls` lists them in order).
pub fn part_path(first: &Path, part: u32) -> PathBuf {
    if part <= 1 {
        return first.to_path_buf();
    }
    let stem = first
        .file_name()
        .map(|n| n.to_string_lossy().trim_end_matches(".mcap").to_string())
        .unwrap_or_default();
    first.with_file_name(format!("{stem}.part{part:03}.mcap"))
}
