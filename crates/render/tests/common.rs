//! Scenes built in code for the render tests.
#![allow(dead_code)]

use std::path::Path;

use inlay_scene::{load_scene_str, LoadedScene};

/// A camera 4 m from the origin looking at it from −Y, `w`×`h` pixels.
pub fn camera_json(w: u32, h: u32, fx: f64) -> String {
    let cam = inlay_core::PinholeCamera::look_at(
        w,
        h,
        fx,
        glam::DVec3::new(0.0, -4.0, 0.0),
        glam::DVec3::ZERO,
        glam::DVec3::Z,
    );
    serde_json::to_string(&cam).unwrap()
}

/// Loads a scene from JSON text, relative paths against the temp folder.
pub fn scene(json: &str) -> LoadedScene {
    load_scene_str(json, false, &std::env::temp_dir()).unwrap_or_else(|e| panic!("{e}"))
}

/// A folder under the workspace `target/` for test outputs.
pub fn out_dir(name: &str) -> std::path::PathBuf {
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/test-out").join(name);
    std::fs::create_dir_all(&d).unwrap();
    d
}
