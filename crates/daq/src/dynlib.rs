//! Loading a vendor library at run time: candidate paths, a clear error naming what was looked
//! for and where, and typed symbol look-up.

use crate::ErrorKind;
use crate::error::DaqError;
use libloading::Library;

/// Loads the first of `candidates` that opens. A candidate with a `/` is a path; one without is
/// looked up by the dynamic loader (`LD_LIBRARY_PATH`, the ld.so cache, the default dirs).
pub fn load(what: &str, candidates: &[String]) -> Result<Library, DaqError> {
    let mut tried = Vec::with_capacity(candidates.len());
    for c in candidates {
        // SAFETY: loading a shared library runs its initialisers; the vendor libraries this
        // crate loads are plain C libraries without unusual constructors.
        match unsafe { Library::new(c.as_str()) } {
            Ok(lib) => return Ok(lib),
            Err(e) => {
                let place = if c.contains('/') {
                    c.clone()
                } else {
                    format!("{c} (dynamic loader search path)")
                };
                tried.push(format!("{place}: {e}"));
            }
        }
    }
    Err(DaqError::new(
        ErrorKind::Config,
        format!(
            "cannot load the {what}; tried:\n  {}\n(set `library` in the board table to its path)",
            tried.join("\n  ")
        ),
    ))
}

/// The candidates: the configured one alone, else the defaults.
pub fn candidates(configured: Option<&str>, defaults: &[&str]) -> Vec<String> {
    match configured {
        Some(c) => vec![c.to_string()],
        None => defaults.iter().map(|s| s.to_string()).collect(),
    }
}

/// Looks up the function `name` of type `T` (an `unsafe extern "C" fn` pointer type).
///
/// # Safety
///
/// `T` must be the symbol's true C signature.
pub unsafe fn symbol<T: Copy>(lib: &Library, what: &str, name: &str) -> Result<T, DaqError> {
    // SAFETY: the caller guarantees the type; the pointer is copied out and used only while
    // `lib` is kept alive next to it.
    match unsafe { lib.get::<T>(name) } {
        Ok(s) => Ok(*s),
        Err(e) => Err(DaqError::new(
            ErrorKind::Config,
            format!("the {what} has no function `{name}` (is it the right library?): {e}"),
        )),
    }
}
