//! Camera JSON files (a scene's `camera`, `inlay calibrate`'s `camera.json`): the one reader.

use std::path::Path;

use inlay_core::PinholeCamera;

use crate::{read_text, IoError};

/// The keys of a camera file: the camera's own, then those of the report `inlay calibrate`
/// (and `inlay camera-match`) write beside them. Any other key is refused.
pub const CAMERA_FILE_KEYS: &[&str] = &[
    "width",
    "height",
    "K",
    "R",
    "t",
    "dist",
    "rms_px",
    "std",
    "board",
    "flags",
    "reference",
    "views",
    "camera_match",
];

/// Reads and validates a camera JSON (`width`, `height`, `K`, `dist`, and `R`, `t` for a pose;
/// the calibration report's keys, [`CAMERA_FILE_KEYS`], are allowed beside them). An unknown
/// key is an error naming it and listing the valid ones.
pub fn read_camera(path: &Path) -> Result<PinholeCamera, IoError> {
    let text = read_text(path)?;
    if let Ok(serde_json::Value::Object(map)) = serde_json::from_str::<serde_json::Value>(&text) {
        if let Some(k) = map.keys().find(|k| !CAMERA_FILE_KEYS.contains(&k.as_str())) {
            return Err(IoError::invalid(
                path,
                format!("{k}: unknown key (valid: {})", CAMERA_FILE_KEYS.join(", ")),
            ));
        }
    }
    let cam: PinholeCamera = serde_json::from_str(&text)
        .map_err(|e| IoError::decode(path, format!("not a camera JSON (width, height, K, dist): {e}")))?;
    cam.validate().map_err(|e| IoError::invalid(path, format!("invalid camera: {e}")))?;
    Ok(cam)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_keys_of_a_camera_file_are_refused() {
        let d = std::env::temp_dir().join(format!("inlay_camera_keys_{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let cam = PinholeCamera::look_at(
            64,
            48,
            50.0,
            inlay_core::glam::DVec3::new(0.0, -2.0, 1.0),
            inlay_core::glam::DVec3::ZERO,
            inlay_core::glam::DVec3::Z,
        );
        let mut v = serde_json::to_value(&cam).unwrap();
        v["rms_px"] = serde_json::json!(0.1);
        let p = d.join("ok.json");
        std::fs::write(&p, v.to_string()).unwrap();
        assert_eq!(read_camera(&p).unwrap(), cam);
        v["focal"] = serde_json::json!(3);
        std::fs::write(&p, v.to_string()).unwrap();
        let e = read_camera(&p).unwrap_err().to_string();
        assert!(e.contains("focal: unknown key (valid: width, height, K"), "{e}");
        let _ = std::fs::remove_dir_all(&d);
    }
}
