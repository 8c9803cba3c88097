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
