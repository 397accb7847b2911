//! Test-only helpers for inlay: the chi-square harness for samplers, statistical image
//! comparison, and synthetic fixtures with known ground truth.
//!
//! # Conventions
//! Fixtures follow `shared/docs/CONVENTIONS.md` (frames, camera model, lat-long mapping).
#![deny(missing_docs)]

pub mod chessboard;
pub mod chi2;
pub mod compare;
