//! Opening inputs safely: a regular file (never a device, directory or FIFO where a file is
//! expected), read no further than its kind's size limit ([`inlay_core::limits`]).

use std::io::Read;
use std::path::Path;

use inlay_core::{limits, FileKind};

use crate::error::{IoError, IoErrorKind};

/// Opens `path` as an input of `kind`: refuses anything but a regular file and a file larger
/// than the limit; returns the file and its length.
pub fn open_input(path: &Path, kind: FileKind) -> Result<(std::fs::File, u64), IoError> {
    // Metadata first, so a FIFO is refused without blocking in `open`.
    let meta = std::fs::metadata(path).map_err(|e| IoError::new(path, e))?;
    if !meta.is_file() {
        let what = if meta.is_dir() { "a directory" } else { "not a regular file" };
        return Err(IoError::invalid(path, format!("{what}; expected a file")));
    }
    limits::current().check_file(kind, meta.len()).map_err(|e| IoError::new(path, e))?;
    let file = std::fs::File::open(path).map_err(|e| IoError::new(path, e))?;
    Ok((file, meta.len()))
}

/// Reads a whole input of `kind`, stopping at its size limit (a file that grows while it is
/// read is refused too).
pub fn read_bytes(path: &Path, kind: FileKind) -> Result<Vec<u8>, IoError> {
    let (file, len) = open_input(path, kind)?;
    let limit = limits::current().file_limit(kind);
    let mut bytes = Vec::with_capacity(len.min(limit) as usize);
    file.take(limit + 1).read_to_end(&mut bytes).map_err(|e| IoError::new(path, e))?;
    limits::current().check_file(kind, bytes.len() as u64).map_err(|e| IoError::new(path, e))?;
    Ok(bytes)
}

/// Checks an image size read from `path`'s header before its pixels are allocated.
pub fn check_image_size(path: &Path, width: u64, height: u64, bytes_per_pixel: u64) -> Result<(), IoError> {
    limits::current()
        .check_image(width, height, bytes_per_pixel)
        .map_err(|e| IoError::new(path, IoErrorKind::from(e)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn devices_directories_and_fifos_are_refused_at_once() {
        let dir = std::env::temp_dir().join(format!("inlay_input_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let e = read_bytes(&dir, FileKind::Image).unwrap_err().to_string();
        assert!(e.contains("a directory"), "{e}");
        #[cfg(unix)]
        {
            let e = read_bytes(Path::new("/dev/zero"), FileKind::Mesh).unwrap_err().to_string();
            assert!(e.contains("not a regular file"), "{e}");
            let fifo = dir.join("pipe");
            let ok = std::process::Command::new("mkfifo").arg(&fifo).status().is_ok_and(|s| s.success());
            if ok {
                let e = read_bytes(&fifo, FileKind::Text).unwrap_err().to_string();
                assert!(e.contains("not a regular file"), "{e}");
            }
        }
        let f = dir.join("a.bin");
        std::fs::write(&f, b"abc").unwrap();
        assert_eq!(read_bytes(&f, FileKind::Text).unwrap(), b"abc");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_sparse_file_over_the_limit_is_refused_from_its_length() {
        let dir = std::env::temp_dir().join(format!("inlay_input_big_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("big.json");
        let file = std::fs::File::create(&f).unwrap();
        file.set_len(2 << 30).unwrap(); // 2 GiB declared, no blocks written
        let e = read_bytes(&f, FileKind::Text).unwrap_err().to_string();
        assert!(e.contains("exceeds the limit") && e.contains("INLAY_LIMITS=text=N"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
