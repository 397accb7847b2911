//! Writing a file all at once: readers never see half of it.

use std::io::Write;
use std::path::Path;

use crate::error::IoError;

/// Writes `bytes` produced by `fill` to `path` through a temporary file and a rename.
pub fn write_atomic(
    path: &Path,
    fill: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> Result<(), IoError>,
) -> Result<(), IoError> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| IoError::new(path, e))?;
    let name = path.file_name().ok_or_else(|| IoError::invalid(path, "not a file name"))?;
    // Unique per process and per write, so threads writing the same file never share a
    // temporary (the last rename wins, whole).
    static WRITES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = WRITES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp = dir.join(format!(".{}.{}.{n}.tmp", name.to_string_lossy(), std::process::id()));
    let result = (|| {
        let file = std::fs::File::create(&tmp).map_err(|e| IoError::new(path, e))?;
        let mut w = std::io::BufWriter::new(file);
        fill(&mut w)?;
        w.flush().map_err(|e| IoError::new(path, e))?;
        let file = w.into_inner().map_err(|e| IoError::new(path, e.into_error()))?;
        file.sync_all().map_err(|e| IoError::new(path, e))?;
        std::fs::rename(&tmp, path).map_err(|e| IoError::new(path, e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}
