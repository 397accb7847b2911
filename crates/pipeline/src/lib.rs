//! inlay's pipeline as a library: the stage order, each stage as a function from validated
//! settings to a typed artifact, the project file with its stage cache, and progress and
//! cancellation through an [`Observer`]. The `inlay` binary and a studio page are shells
//! around it; so is any program that embeds inlay.
//!
//! The stages, in order ([`Stage::ORDER`]): [`calibrate`] (chessboard photos → camera),
//! [`hdr`] (brackets → radiance maps), [`probe`] (mirror balls → environment), scene (camera,
//! environment, ground and objects → a scene file), [`insert`] (render and composite into the
//! plate); [`track`] gives a sequence's cameras. [`project::run_project`] runs them on a
//! project folder and skips a stage whose inputs did not change.
//!
//! # Conventions
//! World +Z up, metres, OpenCV cameras, lat-long maps as Blender's: `shared/docs/CONVENTIONS.md`.
#![deny(missing_docs)]

pub mod board;
pub mod calibrate;
pub mod demo;
mod error;
pub mod hdr;
pub mod insert;
mod observer;
pub mod probe;
pub mod project;
pub mod render;
pub mod settings;
mod stage;
pub mod track;
pub mod video;

use std::path::Path;

pub use error::{Context, Error, Result};
pub use observer::{check_cancel, Observer, Quiet};
pub use stage::Stage;

/// Writes a text file atomically (a temporary file renamed into place).
pub fn write_text(path: &Path, text: &str) -> Result<()> {
    Ok(inlay_io::write_text(path, text)?)
}

/// Writes a value as pretty JSON with a final newline, atomically.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    let text = inlay_io::to_json_pretty(value)?;
    write_text(path, &text).with_context(|| format!("writing {}", path.display()))
}
