//! Cancellation through the observer: an insertion stopped mid-render returns a cancellation,
//! writes nothing, and the same call uncancelled writes the final.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use inlay_core::{Image, Rgb};
use inlay_pipeline::insert::InsertSettings;
use inlay_pipeline::{Observer, Quiet};

/// Cancels once `after` progress reports have arrived.
struct CancelAfter {
    after: usize,
    seen: AtomicUsize,
    flag: AtomicBool,
}

impl Observer for CancelAfter {
    fn progress(&self, _what: &str, _done: usize, _total: usize) {
        if self.seen.fetch_add(1, Ordering::SeqCst) + 1 >= self.after {
            self.flag.store(true, Ordering::SeqCst);
        }
    }
    fn note(&self, _line: &str) {}
    fn cancel_flag(&self) -> &AtomicBool {
        &self.flag
    }
}

fn project(name: &str) -> (PathBuf, PathBuf) {
    let dir = std::env::temp_dir().join(format!("inlay_pipeline_{name}_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let plate = Image::new(96, 64, Rgb::new(0.3, 0.3, 0.3));
    inlay_io::write_rgb(&dir.join("plate.exr"), &plate).unwrap();
    let scene = r#"{
      "camera": {"width": 96, "height": 64, "K": [[80,0,47.5],[0,80,31.5],[0,0,1]],
                 "R": [[1,0,0],[0,0,-1],[0,1,0]], "t": [0,0.5,3], "dist": [0,0,0,0,0]},
      "plate": "plate.exr",
      "environment": {"radiance": [1, 1, 1]},
      "ground": {"z": 0, "size": 10, "albedo": [0.3, 0.3, 0.3], "shadow_catcher": true},
      "objects": [{"type": "sphere", "center": [0, 0, 0.5], "radius": 0.5,
                   "material": {"type": "diffuse", "albedo": [0.8, 0.2, 0.2]}}],
      "render": {"spp": 64, "max_depth": 3, "seed": 0}
    }"#;
    let path = dir.join("scene.json");
    std::fs::write(&path, scene).unwrap();
    (dir, path)
}

#[test]
fn insert_cancelled_mid_render_writes_nothing() {
    let (dir, scene) = project("cancel_mid");
    let out = dir.join("final.exr");
    let settings = InsertSettings::new(scene, out.clone());
    let observer = CancelAfter { after: 1, seen: AtomicUsize::new(0), flag: AtomicBool::new(false) };
    let err = inlay_pipeline::insert::run(&settings, &observer).unwrap_err();
    assert!(err.is_cancelled(), "{err}");
    assert!(observer.seen.load(Ordering::SeqCst) >= 1, "the render reported no progress");
    assert!(!out.exists() && !out.with_extension("png").exists(), "a cancelled insertion wrote its final");
    let names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(!names.iter().any(|n| n.ends_with(".tmp")), "temporary files left: {names:?}");

    // The same settings, not cancelled, write the final and its PNG.
    let summary = inlay_pipeline::insert::run(&settings, &Quiet::default()).unwrap();
    assert!(out.is_file() && out.with_extension("png").is_file());
    assert_eq!(summary["spp"], 64);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_cancelled_observer_stops_before_any_work() {
    let (dir, scene) = project("cancel_before");
    let out = dir.join("never.exr");
    let settings = InsertSettings::new(scene, out.clone());
    let observer = Quiet::default();
    observer.cancel.store(true, Ordering::SeqCst);
    let err = inlay_pipeline::insert::run(&settings, &observer).unwrap_err();
    assert!(err.is_cancelled(), "{err}");
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&dir);
}
