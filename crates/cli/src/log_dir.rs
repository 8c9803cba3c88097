//! `pendubot log info DIR`: the files of a log directory (a daemon's rotated parts, every
//! run's), oldest first, each with its part, its time range, its state samples and whether it
//! is complete, and the boundaries between a run's parts checked for gaps and duplicates.
//!
//! Read from each file's summary ([`pendubot_log::parts::summarize`]), not its messages, so a
//! directory of many gigabytes is listed in moments; a file without a summary (a crash) is read
//! tolerantly, whole.

use anyhow::{Context, Result, bail};
use pendubot_log::parts::{FileSummary, summarize};
use pendubot_log::{LogName, ReadOptions, read_log_with};
use std::path::Path;
use std::time::{Duration, UNIX_EPOCH};

/// `YYYY-MM-DDTHH:MM:SSZ` of `ns` since the Unix epoch.
fn utc(ns: u64) -> String {
    let name = pendubot_log::log_file_name(UNIX_EPOCH + Duration::from_nanos(ns));
    let s = name
        .trim_start_matches("pendubot-")
        .trim_end_matches(".mcap");
    format!(
        "{}-{}-{}T{}:{}:{}Z",
        &s[0..4],
        &s[4..6],
        &s[6..8],
        &s[9..11],
        &s[11..13],
        &s[13..15]
    )
}

/// The summary of a file, completed by a tolerant read of its messages when it has none.
fn describe(path: &Path) -> Result<FileSummary> {
    let mut f = summarize(path).with_context(|| format!("reading log {}", path.display()))?;
    if f.complete && f.state_t.is_some() {
        return Ok(f);
    }
    // No summary (a crash), or a file from before the part metadata: read it.
    let log = read_log_with(path, ReadOptions { tolerant: true })
        .with_context(|| format!("reading log {}", path.display()))?;
    f.states = Some(log.states.len() as u64);
    f.state_t = log
        .states
        .first()
        .zip(log.states.last())
        .map(|(a, b)| (a.t, b.t));
    f.start_unix_ns = f.start_unix_ns.or(log.start_unix_ns);
    Ok(f)
}

pub fn info_dir(dir: &Path) -> Result<()> {
    let ours = pendubot_log::our_files(dir)
        .with_context(|| format!("listing the log directory {}", dir.display()))?;
    if ours.is_empty() {
        bail!(
            "{} holds no pendubot log (files named pendubot-YYYYMMDDTHHMMSSZ….mcap written by pendubot)",
            dir.display()
        );
    }
    let files: Vec<(LogName, FileSummary)> = ours
        .iter()
        .map(|o| Ok((o.name.clone(), describe(&o.path)?)))
        .collect::<Result<_>>()?;
    let bytes: u64 = files.iter().map(|(_, f)| f.bytes).sum();
    let states: u64 = files.iter().filter_map(|(_, f)| f.states).sum();
    outln!("log directory {}", dir.display());
    outln!(
        "  {} files, {bytes} bytes, {states} state samples{}",
        files.len(),
        if states > 0 {
            format!(
                ", {:.1} bytes per state sample",
                bytes as f64 / states as f64
            )
        } else {
            String::new()
        }
    );
    outln!(
        "  {:<42} {:>4} {:>21} {:>10}  {:>22}  {:>10}  file",
        "name",
        "part",
        "start (UTC)",
        "states",
        "run time (s)",
        "bytes"
    );
    let mut prev: Option<&(LogName, FileSummary)> = None;
    let mut boundaries = (0u32, 0u32);
    for entry in &files {
        let (name, f) = entry;
        // A run's next part: the boundary must be one period.
        if let Some((pn, pf)) = prev
            && (pn.stamp.as_str(), pn.dup) == (name.stamp.as_str(), name.dup)
            && let (Some((a0, a1)), Some((b0, _)), Some(n)) = (pf.state_t, f.state_t, pf.states)
            && n > 1
        {
            let period = (a1 - a0) / (n - 1) as f64;
            let steps = ((b0 - a1) / period).round() as i64;
            boundaries.0 += 1;
            if steps != 1 {
                boundaries.1 += 1;
                outln!(
                    "    boundary {:.4} s -> {b0:.4} s: {} (not one period)",
                    a1,
                    if steps < 1 {
                        "overlap".to_string()
                    } else {
                        format!("{} periods missing", steps - 1)
                    }
                );
            }
        }
        let start = f
            .log_time_ns
            .map(|(a, _)| a)
            .or(f.start_unix_ns)
            .map_or("?".to_string(), utc);
        let range = f
            .state_t
            .map_or("no state".to_string(), |(a, b)| format!("{a:.4} .. {b:.4}"));
        outln!(
            "  {:<42} {:>4} {start:>21} {:>10}  {range:>22}  {:>10}  {}",
            f.path
                .file_name()
                .map_or(String::new(), |n| n.to_string_lossy().into_owned()),
            f.part.map_or("?".to_string(), |p| p.to_string()),
            f.states.map_or("?".to_string(), |n| n.to_string()),
            f.bytes,
            if f.complete {
                "complete"
            } else {
                "INCOMPLETE (no summary)"
            }
        );
        prev = Some(entry);
    }
    outln!(
        "  boundaries between a run's parts: {}, {} not one period apart",
        boundaries.0,
        boundaries.1
    );
    Ok(())
}
