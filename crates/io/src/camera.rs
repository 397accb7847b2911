//! Camera JSON files (a scene's `camera`, `inlay calibrate`'s `camera.json`): the one reader.

use std::path::Path;

use inlay_core::PinholeCamera;

use crate::{read_text, IoError};

/// Reads and validates a camera JSON (`width`, `height`, `K`, `dist`, and `R`, `t` for a pose).
pub fn read_camera(path: &Path) -> Result<PinholeCamera, IoError> {
    let text = read_text(path)?;
    let cam: PinholeCamera = serde_json::from_str(&text)
        .map_err(|e| IoError::decode(path, format!("not a camera JSON (width, height, K, dist): {e}")))?;
    cam.validate().map_err(|e| IoError::invalid(path, format!("invalid camera: {e}")))?;
    Ok(cam)
}
