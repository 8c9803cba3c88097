//! Where the commands write: a file, or stdout for `-`. The clap value parsers here check an
//! output path when the command line is parsed, so a bad one is clap's usage error (exit 2,
//! the flag and the path named) before any run starts: its folder must exist, it must not be
//! a folder, a PNG must be named `.png`, and `-` is refused where a stream makes no sense (a
//! PNG, an MCAP log, which its writer finishes by seeking back). Writing then names the file
//! once and the cause once (`writing x.csv: No space left on device (os error 28)`); a reader
//! of stdout that went away (`| head`) is a quiet end in `main`.

use crate::common::StdoutError;
use anyhow::{Context, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// An output: a file, or stdout (`-`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Output {
    /// `-`.
    Stdout,
    /// A file, created or truncated.
    File(PathBuf),
}

impl Output {
    /// Whether this is stdout (`-`).
    pub fn is_stdout(&self) -> bool {
        matches!(self, Output::Stdout)
    }

    /// The output's name in a message: the path, or `stdout`.
    pub fn name(&self) -> String {
        match self {
            Output::Stdout => "stdout".into(),
            Output::File(p) => p.display().to_string(),
        }
    }

    /// Whether this output is the existing file `input` (by device and inode, so through any
    /// link): writing it would truncate what is to be read.
    pub fn is_file(&self, input: &Path) -> bool {
        use std::os::unix::fs::MetadataExt;
        let Output::File(p) = self else { return false };
        match (std::fs::metadata(p), std::fs::metadata(input)) {
            (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
            _ => false,
        }
    }

    /// Writes `bytes` as the whole output.
    pub fn write_all(&self, bytes: &[u8]) -> Result<()> {
        let mut w = self.create()?;
        w.write(bytes)?;
        w.finish()
    }

    /// Opens the output for writing (a file is created or truncated).
    pub fn create(&self) -> Result<OutWriter> {
        let inner: Box<dyn Write> = match self {
            Output::Stdout => Box::new(std::io::stdout()),
            Output::File(p) => Box::new(
                std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?,
            ),
        };
        Ok(OutWriter {
            out: self.clone(),
            w: std::io::BufWriter::new(inner),
        })
    }
}

/// A buffered writer to an [`Output`] whose errors name it (stdout's are a
/// [`StdoutError`], which `main` ends quietly on a broken pipe).
pub struct OutWriter {
    out: Output,
    w: std::io::BufWriter<Box<dyn Write>>,
}

impl OutWriter {
    fn named(&self, e: std::io::Error) -> anyhow::Error {
        match &self.out {
            Output::Stdout => anyhow::Error::new(StdoutError(e)),
            Output::File(p) => anyhow::Error::new(e).context(format!("writing {}", p.display())),
        }
    }

    /// Writes `bytes`.
    pub fn write(&mut self, bytes: &[u8]) -> Result<()> {
        self.w.write_all(bytes).map_err(|e| self.named(e))
    }

    /// Writes `line` and a newline.
    pub fn line(&mut self, line: &str) -> Result<()> {
        self.write(line.as_bytes())?;
        self.write(b"\n")
    }

    /// Flushes what is buffered: the output is complete when this returns `Ok`.
    pub fn finish(mut self) -> Result<()> {
        self.w.flush().map_err(|e| self.named(e))
    }
}

/// Checks a file path to write: not empty, not a folder, in a folder that exists.
fn file_path(s: &str) -> Result<PathBuf, String> {
    if s.is_empty() {
        return Err("an empty file name".into());
    }
    let p = PathBuf::from(s);
    if p.is_dir() || s.ends_with('/') {
        return Err("is a directory; give the file to write".into());
    }
    if let Some(d) = p.parent().filter(|d| !d.as_os_str().is_empty())
        && !d.is_dir()
    {
        return Err(format!("folder {} does not exist", d.display()));
    }
    Ok(p)
}

/// A file, or `-` for stdout (`sim --summary`, `bench --json`, `log export --csv`).
pub fn file_or_stdout(s: &str) -> Result<Output, String> {
    if s == "-" {
        Ok(Output::Stdout)
    } else {
        file_path(s).map(Output::File)
    }
}

/// Whether `p` is named `….png` (any case).
fn is_png_name(p: &Path) -> bool {
    p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png"))
}

/// A PNG file to write (`plot -o`, `bench --plot`); not `-`.
pub fn png_file(s: &str) -> Result<PathBuf, String> {
    if s == "-" {
        return Err("a plot is written to a file, not to stdout: give FILE.png".into());
    }
    let p = file_path(s)?;
    if !is_png_name(&p) {
        return Err("the plot is a PNG: name it FILE.png".into());
    }
    Ok(p)
}

/// Whether `p` names a CSV log (`….csv`, any case) rather than an MCAP one.
pub fn is_csv_name(p: &Path) -> bool {
    p.extension().is_some_and(|e| e.eq_ignore_ascii_case("csv"))
}

/// `sim --log`: an MCAP file that does not exist yet, or a CSV file; not `-` (the MCAP
/// writer finishes a log by seeking back to write its summary, which a stream cannot do).
pub fn log_file(s: &str) -> Result<PathBuf, String> {
    if s == "-" {
        return Err(
            "a log is written to a file, not to stdout (an MCAP log is finished by seeking back \
             into it); give FILE.mcap or FILE.csv, or export a log's states to stdout with \
             `pendubot log export LOG --csv -`"
                .into(),
        );
    }
    let p = file_path(s)?;
    if !is_csv_name(&p) && p.symlink_metadata().is_ok() {
        return Err("the file exists; not overwriting a log".into());
    }
    Ok(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dash_is_stdout_where_a_stream_makes_sense_and_refused_where_not() {
        assert_eq!(file_or_stdout("-"), Ok(Output::Stdout));
        assert!(png_file("-").unwrap_err().contains("not to stdout"));
        assert!(log_file("-").unwrap_err().contains("seeking"));
    }

    #[test]
    fn a_path_is_checked_before_anything_is_written() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path().to_str().unwrap();
        assert!(file_or_stdout(d).unwrap_err().contains("is a directory"));
        assert!(file_or_stdout(&format!("{d}/x/")).is_err());
        let missing = format!("{d}/no/such/r.json");
        assert!(
            file_or_stdout(&missing)
                .unwrap_err()
                .contains("does not exist")
        );
        let fine = format!("{d}/r.json");
        assert_eq!(file_or_stdout(&fine), Ok(Output::File(fine.clone().into())));
        assert!(file_or_stdout("").is_err());
        for bad in ["x.jpg", "noext", "png"] {
            assert!(png_file(bad).unwrap_err().contains("PNG"), "{bad}");
        }
        assert!(png_file("f.PNG").is_ok());
        std::fs::write(&fine, "").unwrap();
        assert!(log_file(&fine).unwrap_err().contains("exists"));
        let csv = format!("{d}/r.csv");
        std::fs::write(&csv, "").unwrap();
        assert!(log_file(&csv).is_ok(), "a CSV log may be rewritten");
    }

    #[test]
    fn a_write_error_names_the_file_once_and_the_cause_once() {
        let out = Output::File("/dev/full".into());
        let e = out.write_all(&[b'x'; 100_000]).unwrap_err();
        let text = format!("{e:#}");
        assert_eq!(text.matches("/dev/full").count(), 1, "{text}");
        assert_eq!(text.matches("No space left").count(), 1, "{text}");
    }
}
