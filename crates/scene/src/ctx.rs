//! What every loading step knows of the scene it loads: the file (named in errors), the folder
//! relative paths resolve against, and the video frame; plus the colour check they share.

use std::cell::RefCell;
use std::path::{Path, PathBuf};

use crate::animation::AnimationError;
use crate::error::SceneError;

/// The scene being loaded, as the loading steps see it.
pub(crate) struct LoadCtx<'a> {
    /// The scene file (or the name a scene from text goes by).
    pub file: &'a Path,
    /// The folder relative paths resolve against.
    pub base: &'a Path,
    /// The video frame, when loading one (`%04d` in mesh paths becomes it).
    pub frame: Option<i64>,
    /// Warnings found so far (a mesh's missing MTL file, …), for [`LoadedScene::notes`].
    ///
    /// [`LoadedScene::notes`]: crate::LoadedScene::notes
    pub notes: RefCell<Vec<String>>,
}

impl LoadCtx<'_> {
    /// A value at `key` that is not acceptable.
    pub fn invalid(&self, key: &str, message: String) -> SceneError {
        SceneError::Invalid { file: self.file.to_path_buf(), key: key.into(), message }
    }

    /// A file named at `key` that cannot be read.
    pub fn asset(&self, key: &str, source: inlay_io::IoError) -> SceneError {
        SceneError::Asset { file: self.file.to_path_buf(), key: key.into(), source: Box::new(source) }
    }

    /// Keyframes of the object at `key` that cannot become a motion.
    pub fn animation(&self, key: &str, e: AnimationError) -> SceneError {
        let rel = e.key();
        SceneError::Animation {
            file: self.file.to_path_buf(),
            key: if rel.is_empty() { format!("{key}.animation") } else { format!("{key}.animation.{rel}") },
            source: e,
        }
    }

    /// A mesh file's meshes; its notes are kept as warnings of the object at `key`.
    pub fn noted(&self, key: &str, file: inlay_io::MeshFile) -> Vec<inlay_io::MeshData> {
        let mut notes = self.notes.borrow_mut();
        for n in file.notes {
            let line = format!("{}: {key}: {n}", self.file.display());
            if !notes.contains(&line) {
                notes.push(line);
            }
        }
        file.meshes
    }

    /// `p` as written in the scene, made absolute against the scene's folder.
    pub fn resolve(&self, p: &str) -> PathBuf {
        let p = Path::new(p);
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.base.join(p)
        }
    }
}

/// Checks a colour: finite and non-negative, and at most 1 for a reflectance.
pub(crate) fn check_colour(c: &[f32; 3], reflectance: bool) -> Result<(), String> {
    if c.iter().any(|v| !v.is_finite() || *v < 0.0) {
        return Err(format!("{c:?} must be finite and non-negative"));
    }
    if reflectance && c.iter().any(|v| *v > 1.0) {
        return Err(format!("{c:?}: a reflectance above 1 creates energy"));
    }
    Ok(())
}
