//! Camera calibration from chessboard photographs.
//!
//! # Conventions
//! Follows `shared/docs/CONVENTIONS.md`.
#![deny(missing_docs)]

pub mod calibration;
pub mod detect;
pub mod gray;
pub mod lm;
pub mod subpix;
pub mod zhang;

pub use calibration::{calibrate, Board, Calibration, CalibrationError, ViewInput};
pub use detect::{detect_chessboard, BoardSize, DetectError};
pub use lm::CalibrationFlags;
