//! Reading a file (bounded, regular files only), `--set` overrides, and finding the line of a
//! key in the source.

use super::*;

/// A `--set dotted.key=VALUE` override; VALUE is parsed as a TOML value, or taken as a string
/// when it does not parse (so `--set board.kind=sim` needs no quotes).
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// The dotted key.
    pub key: Vec<String>,
    /// The value.
    pub value: toml::Value,
    /// The argument as typed.
    pub text: String,
}

impl Override {
    /// Parses `dotted.key=VALUE`.
    pub fn parse(arg: &str) -> Result<Override, ConfigError> {
        let err = |m: String| ConfigError {
            file: "--set".into(),
            key: None,
            line: None,
            message: m,
        };
        let (k, v) = arg
            .split_once('=')
            .ok_or_else(|| err(format!("`{arg}` is not of the form dotted.key=VALUE")))?;
        let key: Vec<String> = k.trim().split('.').map(|s| s.trim().to_string()).collect();
        if key.iter().any(|s| s.is_empty()) {
            return Err(err(format!("`{k}` is not a dotted key")));
        }
        let value = match toml::from_str::<toml::Table>(&format!("v = {v}")) {
            Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(v.to_string())),
            Err(_) => toml::Value::String(v.trim().to_string()),
        };
        Ok(Override {
            key,
            value,
            text: arg.to_string(),
        })
    }
}

/// One TOML file being read: its path, source text and parsed table.
pub(crate) struct Source {
    pub(crate) path: PathBuf,
    pub(crate) text: String,
    pub(crate) table: toml::Table,
    /// The overrides applied to this file (key relative to the file).
    pub(crate) overridden: Vec<(Vec<String>, String)>,
    /// What `--set` puts before this file's keys: `gains.`, `sets.`, or nothing.
    pub(crate) prefix: &'static str,
}

impl Source {
    pub(crate) fn read(path: &Path) -> Result<Source, ConfigError> {
        let err = |line: Option<usize>, message: String| ConfigError {
            file: path.display().to_string(),
            key: None,
            line,
            message,
        };
        let bytes = read_bounded(path, MAX_FILE_BYTES).map_err(|m| err(None, m))?;
        let text = String::from_utf8(bytes).map_err(|e| {
            let at = e.utf8_error().valid_up_to();
            let line = e.as_bytes()[..at].iter().filter(|b| **b == b'\n').count() + 1;
            err(Some(line), format!("not valid UTF-8 (byte {at})"))
        })?;
        let table = text.parse::<toml::Table>().map_err(|e| ConfigError {
            file: path.display().to_string(),
            key: None,
            line: e.span().map(|s| line_of_offset(&text, s.start)),
            message: format!("invalid TOML: {}", e.message()),
        })?;
        Ok(Source {
            path: path.to_path_buf(),
            text,
            table,
            overridden: Vec::new(),
            prefix: "",
        })
    }

    pub(crate) fn error(&self, key: &[String], message: String) -> ConfigError {
        let joined = key.join(".");
        if let Some((_, text)) = self
            .overridden
            .iter()
            .rev()
            .find(|(k, _)| key.starts_with(k) || k.starts_with(key))
        {
            return ConfigError {
                file: format!("{} (overridden by --set {text})", self.path.display()),
                key: Some(joined),
                line: None,
                message,
            };
        }
        ConfigError {
            file: self.path.display().to_string(),
            key: (!key.is_empty()).then_some(joined),
            line: line_of_key(&self.text, key),
            message,
        }
    }

    /// An error of two keys each in range but not together (`a` `relation` `b`): it names both
    /// keys, their values and where each came from (a `--set`, a line of this file, or the
    /// default), and is placed on the key the user gave — a `--set` before a key written in the
    /// file, a written key before a default, `a` when both came the same way; the other, if it
    /// is a default, is named as one to set too.
    pub(crate) fn relation_error(
        &self,
        a: &[&str],
        a_value: impl std::fmt::Display,
        relation: &str,
        b: &[&str],
        b_value: impl std::fmt::Display,
    ) -> ConfigError {
        let (a, b) = (key(a), key(b));
        let rank = |k: &[String]| {
            if self.overridden.iter().any(|(o, _)| o == k) {
                2
            } else {
                u8::from(self.written(k))
            }
        };
        let (blamed, other) = if rank(&b) > rank(&a) {
            (&b, &a)
        } else {
            (&a, &b)
        };
        let mut message = format!(
            "{} = {a_value} ({}) {relation} {} = {b_value} ({})",
            self.name(&a),
            self.origin(&a),
            self.name(&b),
            self.origin(&b)
        );
        if rank(other) == 0 {
            let o = self.name(other);
            message.push_str(&format!("; set {o} too, e.g. `--set {o}=…`"));
        }
        self.error(blamed, message)
    }

    /// A key of this file as `--set` names it.
    fn name(&self, k: &[String]) -> String {
        format!("{}{}", self.prefix, k.join("."))
    }

    /// Where the value of `k` comes from: the last `--set` of it, its line, or the default.
    fn origin(&self, k: &[String]) -> String {
        if let Some((_, text)) = self.overridden.iter().rev().find(|(o, _)| o == k) {
            return format!("from --set {text}");
        }
        if !self.written(k) {
            return "the default".into();
        }
        match line_of_key(&self.text, k) {
            Some(l) => format!("{}:{l}", self.path.display()),
            None => format!("in {}", self.path.display()),
        }
    }

    /// Whether the table (the file with its overrides) holds `k`.
    fn written(&self, k: &[String]) -> bool {
        let mut v: Option<&toml::Value> = None;
        for (i, part) in k.iter().enumerate() {
            v = if i == 0 {
                self.table.get(part)
            } else {
                v.and_then(|t| t.get(part.as_str()))
            };
        }
        v.is_some()
    }

    /// `e`, from a crate that knew only its key, placed in this file: the file and the line of
    /// its key added.
    pub(crate) fn locate(&self, e: ConfigError) -> ConfigError {
        self.error(&e.key_path(), e.message)
    }

    pub(crate) fn apply(
        &mut self,
        key: &[String],
        value: &toml::Value,
        text: &str,
    ) -> Result<(), ConfigError> {
        let refuse = |k: &[String], m: String| ConfigError {
            file: "--set".into(),
            key: Some(k.join(".")),
            line: None,
            message: format!("`{text}`: {m}"),
        };
        if key.is_empty() {
            return Err(refuse(
                &[text
                    .split('=')
                    .next()
                    .unwrap_or_default()
                    .trim()
                    .to_string()],
                "is a whole file; set its keys one by one (e.g. `--set sets.c_u=9000`, `--set gains.lqr.r=1`)".into(),
            ));
        }
        if value.is_table() {
            return Err(refuse(
                key,
                "a whole table cannot be set; set its keys one by one".into(),
            ));
        }
        let mut table = &mut self.table;
        for (i, k) in key.iter().enumerate() {
            if i + 1 == key.len() {
                if table.get(k).is_some_and(toml::Value::is_table) {
                    return Err(refuse(
                        key,
                        "is a table; set its keys one by one, not the table".into(),
                    ));
                }
                table.insert(k.clone(), value.clone());
                break;
            }
            let entry = table
                .entry(k.clone())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            table = match entry {
                toml::Value::Table(t) => t,
                _ => {
                    return Err(ConfigError {
                        file: "--set".into(),
                        key: Some(key[..=i].join(".")),
                        line: None,
                        message: format!("`{text}`: `{}` is not a table", key[..=i].join(".")),
                    });
                }
            };
        }
        self.overridden.push((key.to_vec(), text.to_string()));
        Ok(())
    }

    /// Rejects NaN and infinities anywhere in the file, naming the key.
    pub(crate) fn check_finite(&self) -> Result<(), ConfigError> {
        fn walk(v: &toml::Value, path: &mut Vec<String>) -> Option<(Vec<String>, f64)> {
            match v {
                toml::Value::Float(f) if !f.is_finite() => Some((path.clone(), *f)),
                toml::Value::Table(t) => t.iter().find_map(|(k, v)| {
                    path.push(k.clone());
                    let r = walk(v, path);
                    path.pop();
                    r
                }),
                toml::Value::Array(a) => a.iter().enumerate().find_map(|(i, v)| {
                    path.push(i.to_string());
                    let r = walk(v, path);
                    path.pop();
                    r
                }),
                _ => None,
            }
        }
        let root = toml::Value::Table(self.table.clone());
        match walk(&root, &mut Vec::new()) {
            Some((key, f)) => Err(self.error(&key, format!("must be a finite number, got {f}"))),
            None => Ok(()),
        }
    }

    pub(crate) fn deserialize<T: DeserializeOwned>(&self) -> Result<T, ConfigError> {
        self.deserialize_at(&[], toml::Value::Table(self.table.clone()))
    }

    /// Deserializes `value`, the table at the dotted key `at` of this source; an error names the
    /// full key (`at` and the path inside `value`) and its line.
    pub(crate) fn deserialize_at<T: DeserializeOwned>(
        &self,
        at: &[&str],
        value: toml::Value,
    ) -> Result<T, ConfigError> {
        serde_path_to_error::deserialize::<_, T>(value).map_err(|e| {
            let mut key: Vec<String> = at.iter().map(|s| s.to_string()).collect();
            key.extend(e.path().iter().map(|s| s.to_string()).filter(|s| s != "?"));
            let message = e.inner().message().to_string();
            // serde may name the unknown or missing key only in the message.
            let named = ["unknown field `", "missing field `"]
                .iter()
                .find_map(|p| message.strip_prefix(p))
                .and_then(|r| r.split('`').next());
            if let Some(name) = named
                && key.last().map(String::as_str) != Some(name)
            {
                key.push(name.to_string());
            }
            self.error(&key, message)
        })
    }
}

/// The 1-based line of a byte offset.
pub(crate) fn line_of_offset(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// The line where a dotted key (array indices as numbers) is written in the source, or the line
/// of its deepest written parent.
pub fn line_of_key(text: &str, key: &[String]) -> Option<usize> {
    let doc = toml_edit::Document::parse(text.to_string()).ok()?;
    let mut item: &toml_edit::Item = doc.as_item();
    let mut best: Option<usize> = None;
    for k in key {
        let next = if let Some(t) = item.as_table_like() {
            if let Some(span) = t.key(k).and_then(toml_edit::Key::span) {
                best = Some(span.start);
            }
            t.get(k)
        } else if let (Some(a), Ok(i)) = (item.as_array(), k.parse::<usize>()) {
            if let Some(span) = a.get(i).and_then(toml_edit::Value::span) {
                best = Some(span.start);
            }
            a.get(i).map(|_| item)
        } else {
            None
        };
        match next {
            Some(n) if std::ptr::eq(n, item) => {
                // Inside an array value: stop at the element's span.
                break;
            }
            Some(n) => item = n,
            None => break,
        }
    }
    best.map(|o| line_of_offset(text, o))
}

/// Reads a regular file of at most `limit` bytes; a FIFO, a device, a directory, a larger file
/// or a file of a kernel pseudo file system (`/proc`, `/sys`, whose "files" are generated as
/// they are read) is refused before it is opened, so nothing blocks or reads without end.
pub fn read_bounded(path: &Path, limit: u64) -> Result<Vec<u8>, String> {
    use std::io::Read;
    let meta = std::fs::metadata(path).map_err(|e| format!("cannot read: {e}"))?;
    if !meta.is_file() {
        let what = if meta.is_dir() {
            "a directory"
        } else {
            "not a regular file (a FIFO, socket or device)"
        };
        return Err(format!("cannot read: {what}"));
    }
    if let Some(fs) = pseudo_file_system(path) {
        return Err(format!(
            "cannot read: a file of {fs}, not a configuration file on disk"
        ));
    }
    if meta.len() > limit {
        return Err(format!(
            "cannot read: {} bytes is more than the {limit} bytes allowed",
            meta.len()
        ));
    }
    let f = std::fs::File::open(path).map_err(|e| format!("cannot read: {e}"))?;
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    f.take(limit + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| format!("cannot read: {e}"))?;
    if bytes.len() as u64 > limit {
        return Err(format!("cannot read: more than the {limit} bytes allowed"));
    }
    Ok(bytes)
}

/// The kernel pseudo file system `path` lives on (by the file system's magic number, which a
/// bind mount or a symlink does not hide), if it is one.
fn pseudo_file_system(path: &Path) -> Option<&'static str> {
    use nix::sys::statfs::{
        CGROUP_SUPER_MAGIC, CGROUP2_SUPER_MAGIC, DEBUGFS_MAGIC, PROC_SUPER_MAGIC, SECURITYFS_MAGIC,
        SYSFS_MAGIC, TRACEFS_MAGIC,
    };
    let kind = nix::sys::statfs::statfs(path).ok()?.filesystem_type();
    [
        (PROC_SUPER_MAGIC, "procfs (/proc)"),
        (SYSFS_MAGIC, "sysfs (/sys)"),
        (DEBUGFS_MAGIC, "debugfs"),
        (TRACEFS_MAGIC, "tracefs"),
        (SECURITYFS_MAGIC, "securityfs"),
        (CGROUP_SUPER_MAGIC, "cgroupfs"),
        (CGROUP2_SUPER_MAGIC, "cgroup2fs"),
    ]
    .into_iter()
    .find(|(magic, _)| *magic == kind)
    .map(|(_, name)| name)
}

pub(crate) fn key(path: &[&str]) -> Vec<String> {
    path.iter().map(|s| s.to_string()).collect()
}
