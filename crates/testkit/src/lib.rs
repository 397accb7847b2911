//! Test-only helpers for inlay: the chi-square harness for samplers, statistical image
//! comparison, synthetic fixtures with known ground truth, and the finder of the shared data
//! folder ([`shared::shared_dir`]).
//!
//! # Conventions
//! Fixtures follow `shared/docs/CONVENTIONS.md` (frames, camera model, lat-long mapping).
#![deny(missing_docs)]

pub mod chessboard;
pub mod chi2;
pub mod compare;
pub mod shared;
