//! Text files (JSON, TOML, times files): read with a size limit, written atomically.

use std::path::Path;

use crate::{write_atomic, IoError};

/// Reads a UTF-8 text file: a regular file within the `text` size limit.
pub fn read_text(path: &Path) -> Result<String, IoError> {
    let bytes = crate::input::read_bytes(path, inlay_core::FileKind::Text)?;
    String::from_utf8(bytes).map_err(|e| IoError::decode(path, format!("not UTF-8 text ({e})")))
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
        assert!(e.contains("a directory"), "{e}");
        #[cfg(unix)]
        {
            let e = read_text(Path::new("/dev/zero")).unwrap_err().to_string();
            assert!(e.contains("not a regular file"), "{e}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
