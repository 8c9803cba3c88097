//! Writing back: the `--write` options of the design tools change keys in place, atomically.

use super::*;

/// Sets dotted keys in a TOML file, keeping everything else in it (comments, order, other
/// keys) as it was. Used by the `--write` options of the design tools.
pub fn update_file(path: &Path, updates: &[(&str, toml_edit::Item)]) -> Result<(), ConfigError> {
    let err = |key: Option<String>, m: String| ConfigError {
        file: path.display().to_string(),
        key,
        line: None,
        message: m,
    };
    let bytes = read_bounded(path, MAX_FILE_BYTES).map_err(|m| err(None, m))?;
    let text = String::from_utf8(bytes).map_err(|_| err(None, "not valid UTF-8".into()))?;
    let mut doc = text
        .parse::<toml_edit::DocumentMut>()
        .map_err(|e| err(None, format!("invalid TOML: {e}")))?;
    for (dotted, item) in updates {
        let parts: Vec<&str> = dotted.split('.').collect();
        let mut table: &mut dyn toml_edit::TableLike = doc.as_table_mut();
        for p in &parts[..parts.len() - 1] {
            if !table.contains_key(p) {
                table.insert(p, toml_edit::Item::Table(toml_edit::Table::new()));
            }
            table = table
                .get_mut(p)
                .and_then(toml_edit::Item::as_table_like_mut)
                .ok_or_else(|| err(Some(dotted.to_string()), format!("`{p}` is not a table")))?;
        }
        let last = parts[parts.len() - 1];
        match table.get_mut(last) {
            // Keep the key's decoration (comments around it) when replacing a value.
            Some(existing) if existing.is_value() && item.is_value() => {
                let decor = existing.as_value().map(|v| v.decor().clone());
                *existing = item.clone();
                if let (Some(d), Some(v)) = (decor, existing.as_value_mut()) {
                    *v.decor_mut() = d;
                }
            }
            _ => {
                table.insert(last, item.clone());
            }
        }
    }
    write_atomically(path, doc.to_string().as_bytes())
        .map_err(|e| err(None, format!("cannot write: {e}")))
}

/// Writes a file through a temporary sibling and a rename, so a crash never leaves half a file.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = path.with_extension("tmp-write");
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
}

/// A TOML array of floats, as a `toml_edit` item.
pub fn float_array(v: &[f64]) -> toml_edit::Item {
    let mut a = toml_edit::Array::new();
    for x in v {
        a.push(*x);
    }
    toml_edit::Item::Value(toml_edit::Value::Array(a))
}

/// A TOML array of float rows (a matrix), one row per line.
pub fn float_matrix<const C: usize>(rows: &[[f64; C]]) -> toml_edit::Item {
    let mut a = toml_edit::Array::new();
    for r in rows {
        let mut row = toml_edit::Array::new();
        for x in r {
            row.push(*x);
        }
        let mut v = toml_edit::Value::Array(row);
        v.decor_mut().set_prefix("\n  ");
        a.push_formatted(v);
    }
    a.set_trailing("\n");
    a.set_trailing_comma(true);
    toml_edit::Item::Value(toml_edit::Value::Array(a))
}
