//! Camera calibration from chessboard photographs: inlay's own chessboard detector with
//! sub-pixel corners, Zhang's closed-form initialisation, Levenberg–Marquardt refinement of
//! intrinsics, Brown–Conrady distortion and every view's pose, parameter standard
//! deviations, undistortion and ST maps. OpenCV is not a dependency; it was used only as an
//! oracle in benchmarks.
//!
//! The pipeline: [`detect_chessboard`] per image → [`ViewInput`] → [`calibrate`] →
//! [`Calibration`] (serialises as `camera.json`, usable as a scene `camera`).
//!
//! # Conventions
//! Everything follows `shared/docs/CONVENTIONS.md`:
//! * Pixels: the centre of the top-left pixel is (0, 0).
//! * Camera: OpenCV's pinhole with `dist = [k1, k2, p1, p2, k3]`; `X_cam = R · X_world + t`
//!   (`camera_from_world`), camera x right, y down, z forward.
//! * **Corner order**: rows of `cols` inner corners (OpenCV's pattern width), `rows` of them.
//!   In the image, turning from the row direction (corner 0 → 1) to the column direction
//!   (corner 0 → `cols`) is clockwise, and the square bounded by corners 0, 1, `cols`,
//!   `cols + 1` is dark. This is the order OpenCV's `findChessboardCorners` reported on every
//!   view of the 9×6 test sets; on boards whose colouring is symmetric under a half turn
//!   (both dimensions odd or both even) corner 0 is the candidate nearest the image's top-left.
//! * **World frame** (per view; the reference view's defines the scene): origin at corner 0,
//!   X along the rows (towards corner 1), Z out of the board towards the camera, Y = Z × X,
//!   which points from row 1 back towards row 0: corner (i, j) is at `(i·s, −j·s, 0)`. This is
//!   OpenCV's board frame `(i·s, j·s, 0)` (whose Z points into the board, away from the
//!   camera) turned 180° about X; see [`Board::world_points`].
//! * Units: metres for the board and `t`, pixels for `K` and errors.
#![deny(missing_docs)]

pub mod calibration;
pub mod camera_match;
pub mod detect;
pub mod gray;
pub mod lm;
pub mod overlay;
pub mod subpix;
pub mod undistort;
pub mod zhang;

pub use calibration::{
    calibrate, Calibration, CalibrationError, Chessboard, IntrinsicsStd, ViewInput, ViewReport,
    SIZE_TOLERANCE_PX,
};
pub use detect::{detect_board, detect_chessboard, BoardCorners, BoardSize, DetectError};
pub use lm::CalibrationFlags;
