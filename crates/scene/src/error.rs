use std::path::PathBuf;

/// A problem with a scene: the file, the key (e.g. `objects[1].material.type`) and what is wrong.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The scene text does not parse or does not fit the schema.
    #[error("{}: {}{message}", file.display(), key_prefix(key))]
    Schema {
        /// The scene file.
        file: PathBuf,
        /// The key path of the offending value (empty for syntax errors).
        key: String,
        /// What is wrong.
        message: String,
    },
    /// A value is present and well-typed but not acceptable.
    #[error("{}: {key}: {message}", file.display())]
    Invalid {
        /// The scene file.
        file: PathBuf,
        /// The key path.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// A render setting out of range, not tied to a file (flags, a project or a caller's
    /// overrides); the key is as written at its [`crate::SettingOrigin`].
    #[error("{key}: {message}")]
    Setting {
        /// The key as the user wrote it (`--spp`, `render.spp`, `scene.spp`).
        key: String,
        /// What is wrong.
        message: String,
    },
    /// An object's keyframes cannot become a motion.
    #[error("{}: {key}: {source}", file.display())]
    Animation {
        /// The scene file.
        file: PathBuf,
        /// The key path (e.g. `objects[1].animation.keys[2].frame`).
        key: String,
        /// What is wrong.
        #[source]
        source: crate::animation::AnimationError,
    },
    /// A file the scene refers to (or the scene file itself, with an empty key) cannot be read.
    #[error("{}", asset_message(file, key, source))]
    Asset {
        /// The scene file.
        file: PathBuf,
        /// The key that names the asset (empty when the scene file itself cannot be read).
        key: String,
        /// The underlying I/O or decoding error (names the asset file); boxed, as it is large.
        #[source]
        source: Box<inlay_io::IoError>,
    },
}

fn key_prefix(key: &str) -> String {
    if key.is_empty() || key == "." {
        String::new()
    } else {
        format!("{key}: ")
    }
}

/// `scene: key: asset error`, or just the asset error (which names its file) when the scene
/// file itself is what cannot be read.
fn asset_message(file: &std::path::Path, key: &str, source: &inlay_io::IoError) -> String {
    if key.is_empty() {
        source.to_string()
    } else {
        format!("{}: {key}: {source}", file.display())
    }
}
