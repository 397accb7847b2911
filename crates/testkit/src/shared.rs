//! The one way a test finds the shared data folder (`shared/`: photo sets, probes, meshes,
//! benchmark scenes and references).
//!
//! The folder is `$INLAY_SHARED` when that variable is set, else `shared/` beside the
//! workspace root (`<workspace>/../shared`). A test that needs it and finds it absent prints
//! `skipped: <reason>` and passes:
//!
//! ```no_run
//! # fn a_test() {
//! let Some(dir) = inlay_testkit::shared::find_or_skip("data/hdr/memorial_church") else { return };
//! # let _ = dir; }
//! ```

use std::path::{Path, PathBuf};

/// The environment variable that names the shared folder when it is not beside the workspace.
pub const SHARED_ENV: &str = "INLAY_SHARED";

/// The workspace root (two levels above this crate's manifest).
fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The shared folder, or why it cannot be used: `$INLAY_SHARED` when set (it must then be a
/// folder), else `<workspace>/../shared` when that is one.
pub fn shared_dir() -> Result<PathBuf, String> {
    let (dir, origin) = match std::env::var_os(SHARED_ENV) {
        Some(v) if !v.is_empty() => (PathBuf::from(v), format!(" (from {SHARED_ENV})")),
        _ => (workspace_root().join("../shared"), format!(" (set {SHARED_ENV} to use another folder)")),
    };
    if dir.is_dir() {
        Ok(dir)
    } else {
        Err(format!("{} is absent{origin}", dir.display()))
    }
}

/// `rel` inside the shared folder when it exists (file or folder), or why not.
pub fn shared_path(rel: impl AsRef<Path>) -> Result<PathBuf, String> {
    let p = shared_dir()?.join(rel);
    if p.exists() {
        Ok(p)
    } else {
        Err(format!("{} is absent", p.display()))
    }
}

/// [`shared_path`], printing `skipped: <reason>` and giving `None` when it fails (the caller
/// returns, so the test passes without the data).
pub fn find_or_skip(rel: impl AsRef<Path>) -> Option<PathBuf> {
    shared_path(rel).map_err(|why| println!("skipped: {why}")).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_entry_is_named_in_the_reason() {
        // Whether or not the folder is present, a name that is in no shared folder fails.
        let e = shared_path("no/such/entry.bin").unwrap_err();
        assert!(e.contains("is absent"), "{e}");
        assert!(find_or_skip("no/such/entry.bin").is_none());
    }
}
