//! inlay's pipeline as a library: the stage order, each stage as a function from validated
//! settings to a typed artifact, the project file with its stage cache, and progress and
//! cancellation through an [`Observer`]. The `inlay` binary and a studio page are shells
//! around it; so is any program that embeds inlay.
//!
//! The stages, in order ([`Stage::ORDER`]): [`calibrate`] (chessboard photos → camera),
//! [`hdr`] (brackets → radiance maps), [`probe`] (mirror balls → environment), [`stereo`] and
//! [`register`] (a real object's photos → its proxy, for a project's `[[real]]`), scene (camera,
//! environment, ground and objects → a scene file), [`insert`] (render and composite into the
//! plate); [`track`] gives a sequence's cameras. [`project::run_project`] runs them on a
//! project folder and skips a stage whose inputs did not change.
//!
//! # Conventions
//! World +Z up, metres, OpenCV cameras, lat-long maps as Blender's: `shared/docs/CONVENTIONS.md`.
#![deny(missing_docs)]

pub mod board;
pub mod calibrate;
pub mod camera_match;
pub mod checkpoint;
pub mod demo;
mod error;
pub mod farm;
pub mod hdr;
pub mod hull;
pub mod insert;
mod observer;
pub mod preview;
pub mod probe;
pub mod project;
pub mod register;
pub mod render;
pub mod settings;
mod stage;
pub mod stereo;
pub mod track;
pub mod video;

use std::path::Path;

pub use error::{error_line, Context, Error, Result};
pub use observer::{check_cancel, Observer, Quiet};
pub use stage::Stage;

/// The outputs a command has written so far, so that a failure after some of them says which
/// exist (outputs are checked writable before the work, so this is the rare case of a disk
/// that fills or a folder removed meanwhile).
#[derive(Debug, Default)]
pub struct Written(pub Vec<std::path::PathBuf>);

impl Written {
    /// Records `path` when `result` is Ok; otherwise wraps the error with what was written.
    pub fn add<T>(&mut self, path: &Path, result: Result<T>) -> Result<T> {
        match result {
            Ok(v) => {
                self.0.push(path.to_path_buf());
                Ok(v)
            }
            Err(e) if self.0.is_empty() => Err(e),
            Err(e) => {
                let list: Vec<String> = self.0.iter().map(|p| p.display().to_string()).collect();
                Err(e.context(format!("after writing {}", list.join(", "))))
            }
        }
    }
}

/// Checks every output file and folder before the work starts (an EXR with the picture written
/// beside it, [`preview::beside`]).
pub fn check_outputs<'a>(
    files: impl IntoIterator<Item = &'a Path>,
    folders: impl IntoIterator<Item = &'a Path>,
) -> Result<()> {
    for f in files {
        inlay_io::check_output_file(f)?;
        if let Some(png) = preview::beside(f) {
            inlay_io::check_output_file(&png)?;
        }
    }
    for d in folders {
        inlay_io::check_output_dir(d)?;
    }
    Ok(())
}

/// Checks that an output written as JSON is named `.json` (`flag` names it in the message).
pub fn check_json_name(path: &Path, flag: &str) -> Result<()> {
    if !path.extension().is_some_and(|e| e.eq_ignore_ascii_case("json")) {
        bail!("{flag} {}: this is written as JSON; name the file .json", path.display());
    }
    Ok(())
}

/// Writes a text file atomically (a temporary file renamed into place).
pub fn write_text(path: &Path, text: &str) -> Result<()> {
    Ok(inlay_io::write_text(path, text)?)
}

/// Writes a value as pretty JSON with a final newline, atomically.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    let text = inlay_io::to_json_pretty(value)?;
    write_text(path, &text).with_context(|| format!("writing {}", path.display()))
}
