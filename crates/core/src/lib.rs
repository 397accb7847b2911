//! Shared foundations of inlay: vectors and named-frame transforms, the OpenCV camera model,
//! colour encodings, images, the lat-long direction mapping, seeded sampling and the name
//! tables of closed enums.
//!
//! This crate does no I/O and depends on none of inlay's other crates.
//!
//! # Conventions
//! Frames, units, the camera model, the lat-long mapping and colour handling follow
//! `shared/docs/CONVENTIONS.md`: right-handed world, +Z up, metres; `X_cam = R·X_world + t`
//! (`camera_from_world`); the centre of the top-left pixel is (0, 0); linear Rec. 709 RGB.
#![deny(missing_docs)]

pub mod board;
pub mod camera;
pub mod color;
pub mod draw;
pub mod image;
pub mod latlong;
pub mod limits;
pub mod names;
pub mod pattern;
pub mod rng;
pub mod sobol;
pub mod transform;

pub use board::{BoardSize, Chessboard};
pub use camera::{Distortion, Intrinsics, PinholeCamera, MAX_DISTORTION_SCALE};
pub use color::Rgb;
pub use image::Image;
pub use limits::{FileKind, LimitExceeded, Limits};
pub use names::{NameTable, UnknownName};
pub use transform::ObjectTransform;

pub use glam;
