//! Key-frame camera paths and the camera-path file.
//!
//! Between key frames the camera **centre** `c = −Rᵀ t` moves linearly (or, on request, along
//! a Catmull–Rom spline: [`Interpolation`]) and the rotation is
//! slerped (Shoemake, "Animating rotation with quaternion curves", SIGGRAPH 1985), then
//! `t = −R c`. Interpolating `t` itself would mix the rotation into the path (`t` is the world
//! origin seen from the camera), so a camera turning in place would wander.
//!
//! The file (JSON):
//! ```json
//! { "intrinsics": { "width": 640, "height": 480,
//!                   "K": [[600, 0, 319.5], [0, 600, 239.5], [0, 0, 1]],
//!                   "dist": [0, 0, 0, 0, 0] },
//!   "keyframes": [ { "frame": 1, "R": [[1, 0, 0], [0, -1, 0], [0, 0, -1]], "t": [0, 0, 3] } ] }
//! ```
//! An optional `"interpolation": "linear" | "catmull_rom"` selects the centre curve.
//! `R` (rows) and `t` are `camera_from_world`; frames are integers, strictly increasing after
//! sorting (duplicates are an error).

use std::path::{Path, PathBuf};

use glam::{DMat3, DQuat, DVec3};
pub use inlay_core::Intrinsics;
use inlay_core::PinholeCamera;
use serde::{Deserialize, Serialize};

/// A rotation matrix is accepted when `‖RᵀR − I‖_max` and `|det R − 1|` are below this.
pub const ROTATION_TOLERANCE: f64 = 1e-6;

/// A key frame: the `camera_from_world` pose at an integer frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KeyFrame {
    /// Frame number.
    pub frame: i64,
    /// Rotation of `camera_from_world`, rows.
    #[serde(rename = "R")]
    pub r: [[f64; 3]; 3],
    /// Translation of `camera_from_world`, metres.
    pub t: [f64; 3],
}

impl KeyFrame {
    /// A key frame from a `camera_from_world` rotation and translation.
    pub fn new(frame: i64, r: DMat3, t: DVec3) -> Self {
        Self { frame, r: r.transpose().to_cols_array_2d(), t: t.to_array() }
    }

    /// The rotation of `camera_from_world`.
    pub fn rotation(&self) -> DMat3 {
        DMat3::from_cols_array_2d(&self.r).transpose()
    }

    /// The translation of `camera_from_world`.
    pub fn translation(&self) -> DVec3 {
        DVec3::from_array(self.t)
    }

    /// The camera centre in the world, `−Rᵀ t`.
    pub fn center_world(&self) -> DVec3 {
        -(self.rotation().transpose() * self.translation())
    }
}

/// Errors of camera paths and their files.
#[derive(Debug, thiserror::Error)]
pub enum CameraPathError {
    /// A path needs at least one key frame.
    #[error("camera path has no key frames")]
    Empty,
    /// Two key frames share a frame number.
    #[error("key frame {frame} appears twice")]
    DuplicateFrame {
        /// The repeated frame.
        frame: i64,
    },
    /// A key frame's `R` is not a rotation or a value is not finite.
    #[error("key frame {frame}: {reason}")]
    BadPose {
        /// The frame.
        frame: i64,
        /// What is wrong.
        reason: String,
    },
    /// The intrinsics are invalid.
    #[error("intrinsics: {0}")]
    Intrinsics(String),
    /// Reading or parsing a path file failed.
    #[error("{}: {reason}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// What went wrong (the JSON error names line and column).
        reason: String,
    },
    /// Writing a path file failed.
    #[error(transparent)]
    Write(#[from] inlay_io::IoError),
}

/// How camera centres move between key frames (rotations are always slerped).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Interpolation {
    /// Straight lines between key-frame centres (the default).
    #[default]
    Linear,
    /// A C¹ cubic Hermite spline through the centres with Catmull–Rom tangents
    /// `m_i = (c_{i+1} − c_{i−1}) / (f_{i+1} − f_{i−1})` (one-sided at the ends), for
    /// non-uniformly spaced key frames too (Catmull and Rom 1974).
    CatmullRom,
}

/// A camera path: shared intrinsics and key frames sorted by frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraPath {
    /// Intrinsics of every frame.
    pub intrinsics: Intrinsics,
    /// Key frames, sorted by frame number.
    pub keyframes: Vec<KeyFrame>,
    /// How the centres are interpolated.
    #[serde(default)]
    pub interpolation: Interpolation,
}

/// Checks that `r` is a rotation within [`ROTATION_TOLERANCE`].
pub fn check_rotation(r: &DMat3) -> Result<(), String> {
    if !r.is_finite() {
        return Err("R is not finite".into());
    }
    let ortho =
        (r.transpose() * *r - DMat3::IDENTITY).to_cols_array().iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let det = r.determinant();
    if ortho > ROTATION_TOLERANCE || (det - 1.0).abs() > ROTATION_TOLERANCE {
        return Err(format!("R is not a rotation (max |RᵀR − I| {ortho:.2e}, det {det:.6})"));
    }
    Ok(())
}

impl CameraPath {
    /// A path from key frames in any order; checks intrinsics, rotations and uniqueness.
    pub fn new(intrinsics: Intrinsics, mut keyframes: Vec<KeyFrame>) -> Result<Self, CameraPathError> {
        intrinsics.validate().map_err(CameraPathError::Intrinsics)?;
        if keyframes.is_empty() {
            return Err(CameraPathError::Empty);
        }
        keyframes.sort_by_key(|k| k.frame);
        for w in keyframes.windows(2) {
            if w[0].frame == w[1].frame {
                return Err(CameraPathError::DuplicateFrame { frame: w[0].frame });
            }
        }
        for k in &keyframes {
            check_rotation(&k.rotation())
                .map_err(|reason| CameraPathError::BadPose { frame: k.frame, reason })?;
            if !k.translation().is_finite() {
                return Err(CameraPathError::BadPose { frame: k.frame, reason: "t is not finite".into() });
            }
        }
        Ok(Self { intrinsics, keyframes, interpolation: Interpolation::Linear })
    }

    /// The same path with another centre interpolation.
    pub fn with_interpolation(mut self, interpolation: Interpolation) -> Self {
        self.interpolation = interpolation;
        self
    }

    /// A path with a key frame at every solved frame (e.g. from [`crate::solve_pnp`]).
    pub fn from_solutions(
        intrinsics: Intrinsics,
        solutions: &[(i64, crate::PnpSolution)],
    ) -> Result<Self, CameraPathError> {
        Self::new(intrinsics, solutions.iter().map(|(f, s)| KeyFrame::new(*f, s.r, s.t)).collect())
    }

    /// The Catmull–Rom tangent (m/frame) of the centres at key frame `i`.
    fn tangent(&self, i: usize) -> DVec3 {
        let keys = &self.keyframes;
        let lo = i.saturating_sub(1);
        let hi = (i + 1).min(keys.len() - 1);
        let span = (keys[hi].frame - keys[lo].frame) as f64;
        if span > 0.0 {
            (keys[hi].center_world() - keys[lo].center_world()) / span
        } else {
            DVec3::ZERO
        }
    }

    /// Parses and validates a path from JSON text; `path` names the source in errors.
    pub fn from_json(text: &str, path: &Path) -> Result<Self, CameraPathError> {
        let raw: CameraPath = serde_json::from_str(text)
            .map_err(|e| CameraPathError::File { path: path.to_path_buf(), reason: e.to_string() })?;
        let interpolation = raw.interpolation;
        Self::new(raw.intrinsics, raw.keyframes).map(|p| p.with_interpolation(interpolation)).map_err(|e| {
            match e {
                CameraPathError::File { .. } | CameraPathError::Write(_) => e,
                other => CameraPathError::File { path: path.to_path_buf(), reason: other.to_string() },
            }
        })
    }

    /// Reads and validates a path file.
    pub fn read(path: &Path) -> Result<Self, CameraPathError> {
        let text = inlay_io::read_text(path)
            .map_err(|e| CameraPathError::File { path: path.to_path_buf(), reason: e.kind.to_string() })?;
        Self::from_json(&text, path)
    }

    /// The path as pretty JSON.
    pub fn to_json(&self) -> String {
        // Plain data (numbers, arrays, structs): serialisation cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Writes the path file atomically.
    pub fn write(&self, path: &Path) -> Result<(), CameraPathError> {
        // A non-finite pose is refused with its key rather than written as `null`.
        let text = inlay_io::to_json_pretty(self).map_err(|e| inlay_io::IoError::invalid(path, e))?;
        inlay_io::write_text(path, &text)?;
        Ok(())
    }

    /// The `camera_from_world` pose (R, t) at time `time` (frames, may be fractional):
    /// linear camera centre and slerped rotation between the surrounding key frames; held at
    /// the first / last key frame outside their range.
    pub fn pose_at(&self, time: f64) -> (DMat3, DVec3) {
        let keys = &self.keyframes;
        // `new` guarantees at least one key frame; an empty path (built by hand) gives the
        // identity pose.
        let (Some(first), Some(last)) = (keys.first(), keys.last()) else {
            return (DMat3::IDENTITY, DVec3::ZERO);
        };
        if !(time > first.frame as f64) {
            return (first.rotation(), first.translation());
        }
        if time >= last.frame as f64 {
            return (last.rotation(), last.translation());
        }
        // The last key frame at or before `time`.
        let i = keys.partition_point(|k| k.frame as f64 <= time).saturating_sub(1);
        let (a, b) = (&keys[i], &keys[(i + 1).min(keys.len() - 1)]);
        let span = (b.frame - a.frame) as f64;
        let s = if span > 0.0 { (time - a.frame as f64) / span } else { 0.0 };
        let qa = DQuat::from_mat3(&a.rotation()).normalize();
        let mut qb = DQuat::from_mat3(&b.rotation()).normalize();
        // Shoemake 1985: q and −q are the same rotation; take the shorter arc.
        if qa.dot(qb) < 0.0 {
            qb = -qb;
        }
        let r = DMat3::from_quat(slerp(qa, qb, s));
        let c = match self.interpolation {
            Interpolation::Linear => a.center_world().lerp(b.center_world(), s),
            Interpolation::CatmullRom => {
                // Cubic Hermite basis on [0, 1], tangents scaled to the interval's length.
                let (ma, mb) = (self.tangent(i) * span, self.tangent(i + 1) * span);
                let (s2, s3) = (s * s, s * s * s);
                a.center_world() * (2.0 * s3 - 3.0 * s2 + 1.0)
                    + ma * (s3 - 2.0 * s2 + s)
                    + b.center_world() * (-2.0 * s3 + 3.0 * s2)
                    + mb * (s3 - s2)
            }
        };
        (r, -(r * c))
    }

    /// The camera at time `time` (frames).
    pub fn camera_at(&self, time: f64) -> PinholeCamera {
        let (r, t) = self.pose_at(time);
        self.intrinsics.camera(r, t)
    }
}

/// Quaternions closer than this (1 − dot) are blended linearly, where slerp's sin θ
/// division loses precision.
const SLERP_LINEAR_THRESHOLD: f64 = 1e-10;

/// Spherical linear interpolation (Shoemake 1985, eq. for `Slerp(q1, q2; u)`):
/// `q(s) = sin((1 − s)θ)/sin θ · a + sin(sθ)/sin θ · b`, `cos θ = a·b ≥ 0`.
pub fn slerp(a: DQuat, b: DQuat, s: f64) -> DQuat {
    let d = a.dot(b).clamp(-1.0, 1.0);
    if 1.0 - d < SLERP_LINEAR_THRESHOLD {
        return (a * (1.0 - s) + b * s).normalize();
    }
    let theta = d.acos();
    let sin = theta.sin();
    (a * (((1.0 - s) * theta).sin() / sin) + b * ((s * theta).sin() / sin)).normalize()
}
