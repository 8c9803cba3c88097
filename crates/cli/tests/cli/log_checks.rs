//! Regression tests of issue 23, rows 5 and 15, through `pendubot log info`: the summary
//! section's CRC, and a multi-GiB sparse file (its memory is measured by `pendubot-log`'s
//! `a_sparse_multi_gib_file_is_read_in_bounded_memory`; here, what the user is told).

use crate::common::{pendubot, short_log, stderr};

#[test]
fn a_flipped_bit_in_the_summary_fails_log_info_naming_the_offset_and_tolerant_reads_the_chunks() {
    // Row 5: a bit flipped in a ChunkIndex of the summary gave "complete (summary present)".
    let dir = tempfile::tempdir().unwrap();
    let log = short_log(dir.path());
    let mut bytes = std::fs::read(&log).unwrap();
    let start = pendubot_log::integrity::check(&bytes)
        .summary_start
        .unwrap();
    // The Statistics record (opcode 0x0B) of the summary (the summary has no chunk indexes
    // since issue 21).
    let mut at = start as usize;
    while bytes[at] != 0x0B {
        at += 9 + u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
    }
    bytes[at + 9 + 2] ^= 0x01;
    std::fs::write(&log, &bytes).unwrap();
    let p = log.to_str().unwrap();

    let o = pendubot(&["log", "info", p]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains(&format!("byte offset {start}")) && err.contains("summary section CRC"),
        "{err}"
    );
    let o = pendubot(&["log", "info", "--tolerant", p]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!out.contains("summary present"), "{out}");
    assert!(out.contains("summary was ignored"), "{out}");
}

#[test]
fn a_sparse_4_gib_file_with_the_mcap_magic_is_refused_clearly() {
    // Row 15: a 2 GiB sparse file with the magic was read whole (2 GB of RSS) before the check.
    let dir = tempfile::tempdir().unwrap();
    let big = dir.path().join("big.mcap");
    let f = std::fs::File::create(&big).unwrap();
    std::io::Write::write_all(&mut &f, b"\x89MCAP0\r\n").unwrap();
    f.set_len(4 << 30).unwrap();
    let p = big.to_str().unwrap();
    let o = pendubot(&["log", "info", p]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("at byte offset 8: opcode 0x00 is not an MCAP record"),
        "{err}"
    );
    let o = pendubot(&["log", "info", "--tolerant", p]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("not a pendubot log"), "{err}");
}

/// A run of `n` periods of 0.5 ms rotated every second into `dir`, as the daemon writes it.
fn rotated_log(dir: &std::path::Path, n: u64) -> std::path::PathBuf {
    use pendubot_log::{Record, StateSample, WriterOptions, spawn_writer};
    let first = dir.join("pendubot-20261217T120000Z.mcap");
    let opts = WriterOptions {
        queue_capacity: n as usize + 16,
        rotate_after: Some(std::time::Duration::from_secs(1)),
        config_toml: "[log]\nrotate_s = 1\n".into(),
        ..WriterOptions::default()
    };
    let (handle, mut sink) = spawn_writer(&first, opts).unwrap();
    for k in 0..n {
        let s = StateSample {
            t: k as f64 * 5e-4,
            ..StateSample::default()
        };
        sink.push_blocking(&Record::State(s)).unwrap();
    }
    drop(sink);
    assert_eq!(handle.join().unwrap().files, n.div_ceil(2_000) as u32);
    first
}

#[test]
fn log_info_of_a_directory_lists_the_parts_with_their_times_and_names_a_gap() {
    // Issue 21, item 5: `pendubot log info DIR` lists the files and their time ranges.
    let dir = tempfile::tempdir().unwrap();
    let first = rotated_log(dir.path(), 6_000);
    std::fs::write(dir.path().join("notes.txt"), "not a log").unwrap();
    let d = dir.path().to_str().unwrap();
    let out = String::from_utf8(pendubot(&["log", "info", d]).stdout).unwrap();
    assert!(out.contains("3 files"), "{out}");
    assert!(out.contains("6000 state samples"), "{out}");
    for (name, range) in [
        ("pendubot-20261217T120000Z.mcap", "0.0000 .. 0.9995"),
        ("pendubot-20261217T120000Z.part002.mcap", "1.0000 .. 1.9995"),
        ("pendubot-20261217T120000Z.part003.mcap", "2.0000 .. 2.9995"),
    ] {
        let line = out
            .lines()
            .find(|l| l.trim_start().starts_with(&format!("{name} ")))
            .unwrap_or_else(|| panic!("{name} not listed: {out}"));
        assert!(line.contains(range) && line.contains(" 2000 "), "{line}");
        assert!(
            line.ends_with("complete") && !line.contains("INCOMPLETE"),
            "{line}"
        );
    }
    assert!(
        out.contains("boundaries between a run's parts: 2, 0 not one period apart"),
        "{out}"
    );
    assert!(!out.contains("notes.txt"), "{out}");

    // The middle part gone: the boundary from the first to the third is named.
    std::fs::remove_file(pendubot_log::part_path(&first, 2)).unwrap();
    let out = String::from_utf8(pendubot(&["log", "info", d]).stdout).unwrap();
    assert!(out.contains("2 files"), "{out}");
    assert!(out.contains("2000 periods missing"), "{out}");
    assert!(
        out.contains("boundaries between a run's parts: 1, 1 not one period apart"),
        "{out}"
    );

    // A crash's file (no summary) is listed, read whole, as incomplete.
    let bytes = std::fs::read(pendubot_log::part_path(&first, 3)).unwrap();
    std::fs::write(
        dir.path().join("pendubot-20261217T130000Z.mcap"),
        &bytes[..bytes.len() / 2],
    )
    .unwrap();
    let out = String::from_utf8(pendubot(&["log", "info", d]).stdout).unwrap();
    let line = out
        .lines()
        .find(|l| l.contains("pendubot-20261217T130000Z.mcap"))
        .unwrap_or_else(|| panic!("{out}"));
    assert!(line.contains("INCOMPLETE"), "{line}");
}
