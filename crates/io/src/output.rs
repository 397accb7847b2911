//! Checking outputs before the work: every file and folder a command will write is checked
//! writable first, so a long run never ends with its first output written and its second
//! refused.

use std::path::{Path, PathBuf};

use crate::error::IoError;

/// Checks that `path` can be written as a file: not a folder, and its folder exists (or can be
/// made) and takes a new file. Nothing is left behind.
pub fn check_output_file(path: &Path) -> Result<(), IoError> {
    if path.file_name().is_none() {
        return Err(IoError::invalid(path, "not a file name"));
    }
    if path.is_dir() {
        return Err(IoError::invalid(path, "is a folder; expected a file name"));
    }
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    check_folder(path, dir)
}

/// Checks that `dir` is (or can be made) a folder that takes new files.
pub fn check_output_dir(dir: &Path) -> Result<(), IoError> {
    check_folder(dir, dir)
}

/// `dir`, or its nearest existing ancestor, must be a folder in which a file can be created.
fn check_folder(path: &Path, dir: &Path) -> Result<(), IoError> {
    let existing = dir.ancestors().find(|a| a.as_os_str().is_empty() || a.exists());
    let existing = match existing {
        Some(a) if a.as_os_str().is_empty() => Path::new("."),
        Some(a) => a,
        None => Path::new("/"),
    };
    if !existing.is_dir() {
        return Err(IoError::invalid(
            path,
            format!("cannot make folder {}: it is a file", existing.display()),
        ));
    }
    // Creating a file is the only portable test of permission (read-only mounts, ACLs).
    let probe: PathBuf = existing.join(format!(".inlay-write-check.{}", std::process::id()));
    match std::fs::OpenOptions::new().write(true).create_new(true).open(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(()),
        Err(e) => Err(IoError::new(
            path,
            std::io::Error::new(e.kind(), format!("cannot write in {}: {e}", existing.display())),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn folders_files_and_missing_parents() {
        let d = std::env::temp_dir().join(format!("inlay_output_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        assert!(check_output_file(&d.join("new/deeper/out.exr")).is_ok());
        assert!(!d.join("new").exists(), "the check makes nothing");
        assert!(check_output_dir(&d.join("overlays")).is_ok());
        std::fs::write(d.join("file.json"), b"{}").unwrap();
        let e = check_output_file(&d.join("file.json/x.png")).unwrap_err().to_string();
        assert!(e.contains("it is a file"), "{e}");
        let e = check_output_dir(&d.join("file.json")).unwrap_err().to_string();
        assert!(e.contains("it is a file"), "{e}");
        let e = check_output_file(&d).unwrap_err().to_string();
        assert!(e.contains("is a folder"), "{e}");
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let ro = d.join("ro");
            std::fs::create_dir_all(&ro).unwrap();
            std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
            // Root writes anywhere; the refusal is only checked where permissions hold.
            let writable_anyway = std::fs::write(ro.join("t"), b"").is_ok();
            if !writable_anyway {
                let e = check_output_file(&ro.join("out.exr")).unwrap_err().to_string();
                assert!(e.contains("cannot write in"), "{e}");
            }
            std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o755)).unwrap();
        }
        let _ = std::fs::remove_dir_all(&d);
    }
}
