//! Per-frame cameras for video inserts: key-frame interpolation of `camera_from_world` poses
//! (linear camera centre, slerped rotation; Shoemake 1985), the camera-path file, PnP (pose
//! of a calibrated camera from 3D–2D correspondences: a homography or DLT initialisation,
//! then Levenberg–Marquardt on the reprojection error) and a report of per-frame
//! reprojection error and jitter.
//!
//! The pipeline: per frame, [`solve_pnp`] on the board corners seen in it (or key frames
//! from a file) → [`CameraPath`] → [`CameraPath::camera_at`] for any (fractional) frame time
//! → [`PathReport`].
//!
//! # Conventions
//! Everything follows `shared/docs/CONVENTIONS.md`: right-handed world, +Z up, metres;
//! `X_cam = R · X_world + t` (`R`, `t` = `camera_from_world`, camera x right, y down, z
//! forward), OpenCV's pinhole with `dist = [k1, k2, p1, p2, k3]`, the centre of the top-left
//! pixel at (0, 0). Time is measured in frames; frame f is exposed over [f, f + shutter), so a
//! renderer sampling the shutter asks [`CameraPath::camera_at`] for times in that interval.
#![deny(missing_docs)]

pub mod path;
pub mod pnp;
pub mod report;

pub use path::{CameraPath, CameraPathError, Interpolation, Intrinsics, KeyFrame};
pub use pnp::{solve_pnp, PnpError, PnpInit, PnpSolution};
pub use report::{path_report, FramePose, FrameReport, PathReport};
