//! Writing a file all at once: readers never see half of it.
//!
//! The bytes go to a temporary file beside the target, `.NAME.PID.N.tmp` (NAME shortened so
//! the whole stays within the file system's 255-byte names), which is renamed into place. The
//! temporary is removed on every error path (a panic in the filler included), and temporaries
//! of the same target left by a killed process are removed by the next write.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::IoError;

/// The longest file name most file systems take (bytes).
const NAME_MAX: usize = 255;

/// Writes `bytes` produced by `fill` to `path` through a temporary file and a rename.
pub fn write_atomic(
    path: &Path,
    fill: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> Result<(), IoError>,
) -> Result<(), IoError> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| create_dir_error(path, dir, e))?;
    let name = path.file_name().ok_or_else(|| IoError::invalid(path, "not a file name"))?;
    if path.is_dir() {
        return Err(IoError::invalid(path, "is a directory"));
    }
    let prefix = temp_prefix(&name.to_string_lossy());
    remove_stale(dir, &prefix);
    // Unique per process and per write, so threads writing the same file never share a
    // temporary (the last rename wins, whole).
    static WRITES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = WRITES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp = Temp(dir.join(format!("{prefix}{}.{n}.tmp", std::process::id())));
    let file = std::fs::File::create(&tmp.0).map_err(|e| IoError::new(path, e))?;
    let mut w = std::io::BufWriter::new(file);
    fill(&mut w)?;
    w.flush().map_err(|e| IoError::new(path, e))?;
    let file = w.into_inner().map_err(|e| IoError::new(path, e.into_error()))?;
    file.sync_all().map_err(|e| IoError::new(path, e))?;
    std::fs::rename(&tmp.0, path).map_err(|e| IoError::new(path, e))?;
    std::mem::forget(tmp);
    Ok(())
}

/// A temporary file, removed when dropped (that is, unless it was renamed into place).
struct Temp(PathBuf);

impl Drop for Temp {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// "File exists" for `a.json/x.png` means a parent is a file: say so.
fn create_dir_error(path: &Path, dir: &Path, e: std::io::Error) -> IoError {
    let file_parent = dir.ancestors().find(|a| a.is_file());
    match file_parent {
        Some(f) => IoError::invalid(path, format!("cannot make folder {}: it is a file", f.display())),
        None => IoError::new(path, e),
    }
}

/// `.NAME.` with NAME cut (at a character boundary) so that a temporary's name, with the
/// longest PID and counter, fits in [`NAME_MAX`] bytes.
fn temp_prefix(name: &str) -> String {
    // ".", ".", up to 10 PID digits, ".", up to 20 counter digits, ".tmp"
    let room = NAME_MAX - (2 + 10 + 1 + 20 + 4);
    let mut end = name.len().min(room);
    while !name.is_char_boundary(end) {
        end -= 1;
    }
    format!(".{}.", &name[..end])
}

/// Removes temporaries `PREFIX PID.N.tmp` of processes that are no longer running.
fn remove_stale(dir: &Path, prefix: &str) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    let me = std::process::id();
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(rest) =
            name.to_str().and_then(|n| n.strip_prefix(prefix)).and_then(|r| r.strip_suffix(".tmp"))
        else {
            continue;
        };
        let Some((pid, n)) = rest.split_once('.') else { continue };
        let (Ok(pid), true) = (pid.parse::<u32>(), n.bytes().all(|b| b.is_ascii_digit()) && !n.is_empty())
        else {
            continue;
        };
        if pid != me && !process_alive(pid) {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// True when a process with this id runs (Linux: `/proc/PID` exists). Without `/proc` every
/// process is taken as running, so nothing is removed.
fn process_alive(pid: u32) -> bool {
    if Path::new("/proc/self").exists() {
        return Path::new(&format!("/proc/{pid}")).exists();
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("inlay_atomic_{tag}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn names(d: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn a_long_name_fits_and_errors_and_panics_leave_nothing() {
        let d = dir("long");
        let long = format!("{}.exr", "n".repeat(250));
        write_atomic(&d.join(&long), |w| w.write_all(b"x").map_err(|e| IoError::new(Path::new("x"), e)))
            .unwrap();
        assert_eq!(names(&d), vec![long.clone()]);
        let e = write_atomic(&d.join("b.json"), |_| Err(IoError::invalid(Path::new("b"), "no")));
        assert!(e.is_err());
        let r = std::panic::catch_unwind(|| {
            let _ = write_atomic(&d.join("c.json"), |_| panic!("filler panicked"));
        });
        assert!(r.is_err());
        assert_eq!(names(&d), vec![long], "no temporaries left");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn stale_temporaries_of_dead_processes_are_removed_and_live_ones_kept() {
        if !Path::new("/proc/self").exists() {
            eprintln!("skipped: needs /proc to tell live processes");
            return;
        }
        let d = dir("stale");
        // A process id that does not run: a child that has exited and been reaped.
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        let stale = format!(".a.json.{dead}.7.tmp");
        let live = format!(".a.json.{}.99.tmp", std::process::id());
        let other = format!(".b.json.{dead}.7.tmp");
        for n in [&stale, &live, &other] {
            std::fs::write(d.join(n), b"partial").unwrap();
        }
        write_atomic(&d.join("a.json"), |w| w.write_all(b"{}").map_err(|e| IoError::new(Path::new("a"), e)))
            .unwrap();
        assert_eq!(names(&d), vec![live, other, "a.json".to_string()]);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_file_where_a_folder_is_needed_is_said_plainly() {
        let d = dir("parent");
        std::fs::write(d.join("file.json"), b"{}").unwrap();
        let e = write_atomic(&d.join("file.json/x.png"), |_| Ok(())).unwrap_err().to_string();
        assert!(e.contains("it is a file"), "{e}");
        let e = write_atomic(&d, |_| Ok(())).unwrap_err().to_string();
        assert!(e.contains("is a directory"), "{e}");
        let _ = std::fs::remove_dir_all(&d);
    }
}
