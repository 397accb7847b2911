//! Per-frame reprojection error and pose jitter.
//!
//! Jitter is the part of the motion a smooth path does not explain: for every frame, a
//! quadratic in time is fitted by least squares to the camera centres (and to the rotation
//! vectors relative to the window's middle frame) of the [`JITTER_WINDOW`] nearest frames,
//! and the frame's residual from that fit is divided by `sqrt(1 − h)` (h = the fit's leverage
//! at that frame), so that for independent per-frame noise whose 3D offsets (or rotation
//! vectors) have RMS length σ, the reported jitter has RMS ≈ σ. Frame-to-frame steps (translation, rotation angle) are reported as well.

use glam::{DMat3, DQuat, DVec3};
use serde::{Deserialize, Serialize};

/// Frames in the local quadratic fit (odd; at least 4 are needed for a residual).
pub const JITTER_WINDOW: usize = 7;

/// One frame's pose and, if it was solved from correspondences, its reprojection errors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FramePose {
    /// Frame number.
    pub frame: i64,
    /// Rotation of `camera_from_world`.
    pub r: DMat3,
    /// Translation of `camera_from_world`, metres.
    pub t: DVec3,
    /// RMS and max reprojection error (pixels), when known.
    pub reprojection_px: Option<(f64, f64)>,
}

impl FramePose {
    /// A frame's pose and reprojection errors from a PnP solution.
    pub fn from_solution(frame: i64, s: &crate::PnpSolution) -> Self {
        Self { frame, r: s.r, t: s.t, reprojection_px: Some((s.rms_px, s.max_px)) }
    }
}

/// The report of one frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameReport {
    /// Frame number.
    pub frame: i64,
    /// RMS reprojection error, pixels.
    pub rms_px: Option<f64>,
    /// Largest reprojection error, pixels.
    pub max_px: Option<f64>,
    /// Distance the camera centre moved since the previous frame, metres.
    pub step_translation_m: Option<f64>,
    /// Rotation angle since the previous frame, degrees.
    pub step_rotation_deg: Option<f64>,
    /// Camera-centre deviation from the local smooth fit, metres.
    pub jitter_translation_m: Option<f64>,
    /// Rotation deviation from the local smooth fit, degrees.
    pub jitter_rotation_deg: Option<f64>,
}

/// The report of a path.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PathReport {
    /// Per frame, sorted by frame number.
    pub frames: Vec<FrameReport>,
    /// RMS over frames of the RMS reprojection errors, pixels.
    pub rms_px: Option<f64>,
    /// RMS translation jitter, metres.
    pub rms_jitter_translation_m: Option<f64>,
    /// RMS rotation jitter, degrees.
    pub rms_jitter_rotation_deg: Option<f64>,
    /// Largest translation jitter, metres.
    pub max_jitter_translation_m: Option<f64>,
    /// Largest rotation jitter, degrees.
    pub max_jitter_rotation_deg: Option<f64>,
}

/// The rotation vector (axis · angle) of a unit quaternion.
fn log_quat(q: DQuat) -> DVec3 {
    let q = if q.w < 0.0 { -q } else { q };
    let v = DVec3::new(q.x, q.y, q.z);
    let s = v.length();
    if s < 1e-15 {
        return 2.0 * v;
    }
    v * (2.0 * s.atan2(q.w) / s)
}

/// Residual of the value at `centre` from the least-squares quadratic through `(x, y)` and
/// that point's leverage `h`. `None` if the fit is singular or has no residual freedom.
fn quadratic_residual(x: &[f64], y: &[DVec3], centre: usize) -> Option<(DVec3, f64)> {
    if x.len() < 4 {
        return None;
    }
    let x0 = x[centre];
    // Normal equations of [1, u, u²] with u = x − x0 (so the fit at the centre is coefficient 0).
    let mut a = nalgebra::Matrix3::<f64>::zeros();
    let mut b = [nalgebra::Vector3::<f64>::zeros(); 3];
    for (xi, yi) in x.iter().zip(y) {
        let u = xi - x0;
        let basis = nalgebra::Vector3::new(1.0, u, u * u);
        a += basis * basis.transpose();
        for c in 0..3 {
            b[c] += basis * yi[c];
        }
    }
    let inv = a.try_inverse()?;
    let fit = DVec3::new((inv * b[0])[0], (inv * b[1])[0], (inv * b[2])[0]);
    // Leverage of the centre: e0ᵀ (AᵀA)⁻¹ e0 with basis (1, 0, 0) there.
    let h = inv[(0, 0)];
    (h < 1.0).then(|| (y[centre] - fit, h))
}

fn rms(values: impl Iterator<Item = f64>) -> Option<f64> {
    let (mut s, mut n) = (0.0, 0usize);
    for v in values {
        s += v * v;
        n += 1;
    }
    (n > 0).then(|| (s / n as f64).sqrt())
}

/// The report for `poses` (any order; sorted by frame here).
pub fn path_report(poses: &[FramePose]) -> PathReport {
    let mut poses = poses.to_vec();
    poses.sort_by_key(|p| p.frame);
    let centres: Vec<DVec3> = poses.iter().map(|p| -(p.r.transpose() * p.t)).collect();
    let quats: Vec<DQuat> = poses.iter().map(|p| DQuat::from_mat3(&p.r).normalize()).collect();
    let times: Vec<f64> = poses.iter().map(|p| p.frame as f64).collect();
    let n = poses.len();
    let mut frames = Vec::with_capacity(n);
    for i in 0..n {
        let (step_t, step_r) = if i > 0 {
            let dq = quats[i - 1].inverse() * quats[i];
            (Some((centres[i] - centres[i - 1]).length()), Some(log_quat(dq).length().to_degrees()))
        } else {
            (None, None)
        };
        // The JITTER_WINDOW nearest frames by index (shifted inside at the ends).
        let w = JITTER_WINDOW.min(n);
        let lo = i.saturating_sub(w / 2).min(n - w);
        let range = lo..lo + w;
        let x = &times[range.clone()];
        let jitter_t = quadratic_residual(x, &centres[range.clone()], i - lo)
            .map(|(r, h)| r.length() / (1.0 - h).sqrt());
        let reference = quats[i];
        let rotvecs: Vec<DVec3> = quats[range].iter().map(|q| log_quat(reference.inverse() * *q)).collect();
        let jitter_r = quadratic_residual(x, &rotvecs, i - lo)
            .map(|(r, h)| (r.length() / (1.0 - h).sqrt()).to_degrees());
        frames.push(FrameReport {
            frame: poses[i].frame,
            rms_px: poses[i].reprojection_px.map(|r| r.0),
            max_px: poses[i].reprojection_px.map(|r| r.1),
            step_translation_m: step_t,
            step_rotation_deg: step_r,
            jitter_translation_m: jitter_t,
            jitter_rotation_deg: jitter_r,
        });
    }
    let max = |f: &dyn Fn(&FrameReport) -> Option<f64>| frames.iter().filter_map(f).reduce(f64::max);
    PathReport {
        rms_px: rms(frames.iter().filter_map(|f| f.rms_px)),
        rms_jitter_translation_m: rms(frames.iter().filter_map(|f| f.jitter_translation_m)),
        rms_jitter_rotation_deg: rms(frames.iter().filter_map(|f| f.jitter_rotation_deg)),
        max_jitter_translation_m: max(&|f| f.jitter_translation_m),
        max_jitter_rotation_deg: max(&|f| f.jitter_rotation_deg),
        frames,
    }
}
