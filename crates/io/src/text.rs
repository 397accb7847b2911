//! Text files (JSON, TOML, times files): read with a size limit, written atomically.

use std::io::Read;
use std::path::Path;

use crate::{write_atomic, IoError};

/// The largest text file read (settings, cameras, times): 64 MiB. A larger file, or a device
/// such as `/dev/zero`, is refused instead of read without end.
pub const MAX_TEXT_BYTES: u64 = 64 << 20;

/// Reads a UTF-8 text file of at most [`MAX_TEXT_BYTES`] that is a regular file.
pub fn read_text(path: &Path) -> Result<String, IoError> {
    let file = std::fs::File::open(path).map_err(|e| IoError::new(path, e))?;
    let meta = file.metadata().map_err(|e| IoError::new(path, e))?;
    if !meta.is_file() {
        return Err(IoError::invalid(path, "not a regular file"));
    }
    let mut text = String::new();
    file.take(MAX_TEXT_BYTES + 1).read_to_string(&mut text).map_err(|e| IoError::new(path, e))?;
    if text.len() as u64 > MAX_TEXT_BYTES {
        return Err(IoError::invalid(path, format!("larger than {} MiB", MAX_TEXT_BYTES >> 20)));
    }
    Ok(text)
}

/// Writes `text` to `path` through a temporary file and a rename.
pub fn write_text(path: &Path, text: &str) -> Result<(), IoError> {
    write_atomic(path, |w| std::io::Write::write_all(w, text.as_bytes()).map_err(|e| IoError::new(path, e)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_refusals() {
        let dir = std::env::temp_dir().join(format!("inlay_text_{}", std::process::id()));
        let p = dir.join("a.json");
        write_text(&p, "{\"a\": 1}\n").unwrap();
        assert_eq!(read_text(&p).unwrap(), "{\"a\": 1}\n");
        let e = read_text(&dir).unwrap_err().to_string();
        assert!(e.contains("not a regular file"), "{e}");
        #[cfg(unix)]
        {
            let e = read_text(Path::new("/dev/zero")).unwrap_err().to_string();
            assert!(e.contains("not a regular file"), "{e}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
