//! Levenberg–Marquardt refinement of intrinsics, distortion and every view's pose by
//! minimising the total squared reprojection error (Zhang 2000, §3.3; Marquardt 1963 with
//! the diagonal scaling of the normal matrix).
//!
//! The projection is OpenCV's (`inlay_core::PinholeCamera::project`). Rotations are updated
//! on the left, `R ← exp([ω]×) R`, so each pose has six parameters (ω, t) about the current
//! estimate and no Rodrigues singularity. The Jacobian is analytic; its normal matrix at the
//! solution gives the parameter covariance `σ² (JᵀJ)⁻¹` with
//! `σ² = Σ r² / (m − n)` (m residuals, n free parameters), as OpenCV's
//! `calibrateCameraExtended` reports it.

use glam::{DMat3, DVec2, DVec3};
use inlay_core::Distortion;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Maximum number of Levenberg–Marquardt iterations.
const MAX_ITERATIONS: usize = 200;
/// Stop when the cost decreases by less than this fraction.
const RELATIVE_COST_TOL: f64 = 1e-12;
/// Initial damping factor λ.
const INITIAL_LAMBDA: f64 = 1e-3;
/// Give up once the damping exceeds this.
const MAX_LAMBDA: f64 = 1e12;

/// Which intrinsic parameters are held fixed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CalibrationFlags {
    /// Keep k3 at zero (OpenCV `CALIB_FIX_K3`).
    pub fix_k3: bool,
    /// Keep p1 = p2 = 0 (OpenCV `CALIB_ZERO_TANGENT_DIST`).
    pub zero_tangent: bool,
    /// Keep fx / fy at its initial ratio, 1 (OpenCV `CALIB_FIX_ASPECT_RATIO`).
    pub fix_aspect: bool,
    /// Keep every intrinsic fixed and refine poses only (used for views left out of the fit).
    #[serde(skip)]
    pub fix_intrinsics: bool,
}

/// The intrinsic parameters in the order `[fx, fy, cx, cy, k1, k2, p1, p2, k3]`.
pub type IntrinsicParams = [f64; 9];

/// Names of the entries of [`IntrinsicParams`].
pub const INTRINSIC_NAMES: [&str; 9] = ["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"];

/// One view's observations: board points (world frame, Z = 0) and their detected pixels.
#[derive(Clone, Debug)]
pub struct ViewObservations<'a> {
    /// World coordinates of the corners (metres).
    pub world: &'a [DVec3],
    /// Detected pixel positions, same order.
    pub pixels: &'a [DVec2],
}

/// A pose `camera_from_world`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Rotation.
    pub r: DMat3,
    /// Translation.
    pub t: DVec3,
}

/// The result of a refinement.
#[derive(Clone, Debug)]
pub struct Solution {
    /// Refined intrinsics.
    pub intrinsics: IntrinsicParams,
    /// Refined poses, one per view.
    pub poses: Vec<Pose>,
    /// Overall RMS reprojection error (pixels): `sqrt(Σ |r|² / points)`.
    pub rms_px: f64,
    /// RMS reprojection error of each view (pixels).
    pub view_rms_px: Vec<f64>,
    /// Standard deviation of each intrinsic; `None` for fixed ones.
    pub std: [Option<f64>; 9],
    /// Iterations taken.
    pub iterations: usize,
}

/// The free intrinsic parameters: indices into [`IntrinsicParams`]; with a fixed aspect ratio the
/// first free parameter is the common focal `f` (fx = aspect · f, fy = f), tagged `usize::MAX`.
fn free_intrinsics(flags: CalibrationFlags) -> Vec<usize> {
    if flags.fix_intrinsics {
        return Vec::new();
    }
    let mut v = Vec::new();
    if flags.fix_aspect {
        v.push(usize::MAX);
    } else {
        v.extend([0, 1]);
    }
    v.extend([2, 3, 4, 5]);
    if !flags.zero_tangent {
        v.extend([6, 7]);
    }
    if !flags.fix_k3 {
        v.push(8);
    }
    v
}

/// Output slots for the derivatives of a projection: 2×9 intrinsics, 2×6 pose.
type JacobianSlots<'a> = (&'a mut [[f64; 9]; 2], &'a mut [[f64; 6]; 2]);

/// Projects one point; returns the pixel and, if asked, the 2×9 derivative with respect to
/// the intrinsics and the 2×6 derivative with respect to the pose (ω, t).
fn project(k: &IntrinsicParams, pose: &Pose, x_world: DVec3, jac: Option<JacobianSlots>) -> Option<DVec2> {
    let a = pose.r * x_world;
    let pc = a + pose.t;
    if pc.z <= 0.0 {
        return None;
    }
    let iz = 1.0 / pc.z;
    let n = DVec2::new(pc.x * iz, pc.y * iz);
    let dist = Distortion([k[4], k[5], k[6], k[7], k[8]]);
    let d = dist.distort(n);
    let px = DVec2::new(k[0] * d.x + k[2], k[1] * d.y + k[3]);
    if let Some((ji, jp)) = jac {
        let (x, y) = (n.x, n.y);
        let r2 = x * x + y * y;
        let (r4, r6) = (r2 * r2, r2 * r2 * r2);
        let (fx, fy) = (k[0], k[1]);
        ji[0] = [
            d.x,
            0.0,
            1.0,
            0.0,
            fx * x * r2,
            fx * x * r4,
            fx * 2.0 * x * y,
            fx * (r2 + 2.0 * x * x),
            fx * x * r6,
        ];
        ji[1] = [
            0.0,
            d.y,
            0.0,
            1.0,
            fy * y * r2,
            fy * y * r4,
            fy * (r2 + 2.0 * y * y),
            fy * 2.0 * x * y,
            fy * y * r6,
        ];
        let jd = dist.jacobian(n);
        // d(u, v)/d n = diag(fx, fy) · Jd.
        let dn = [[fx * jd[0][0], fx * jd[0][1]], [fy * jd[1][0], fy * jd[1][1]]];
        // d n / d pc.
        let dpc = [[iz, 0.0, -n.x * iz], [0.0, iz, -n.y * iz]];
        let mut duv_dpc = [[0.0; 3]; 2];
        for r in 0..2 {
            for c in 0..3 {
                duv_dpc[r][c] = dn[r][0] * dpc[0][c] + dn[r][1] * dpc[1][c];
            }
        }
        // d pc / d ω = −[a]×.
        let ax = [[0.0, -a.z, a.y], [a.z, 0.0, -a.x], [-a.y, a.x, 0.0]];
        for r in 0..2 {
            for c in 0..3 {
                jp[r][c] = -(duv_dpc[r][0] * ax[0][c] + duv_dpc[r][1] * ax[1][c] + duv_dpc[r][2] * ax[2][c]);
                jp[r][3 + c] = duv_dpc[r][c];
            }
        }
    }
    Some(px)
}

/// Projects `x_world` with intrinsics `k` and pose `pose` (OpenCV's model).
pub fn project_point(k: &IntrinsicParams, pose: &Pose, x_world: DVec3) -> Option<DVec2> {
    project(k, pose, x_world, None)
}

/// Rodrigues' formula: the rotation `exp([ω]×)`.
pub fn exp_so3(w: DVec3) -> DMat3 {
    let th = w.length();
    if th < 1e-12 {
        return DMat3::IDENTITY;
    }
    DMat3::from_axis_angle(w / th, th)
}

/// Sum of squared residuals, per view, and whether every point projected.
fn costs(views: &[ViewObservations], k: &IntrinsicParams, poses: &[Pose]) -> Option<Vec<f64>> {
    views
        .iter()
        .zip(poses)
        .map(|(v, p)| {
            let mut s = 0.0;
            for (xw, px) in v.world.iter().zip(v.pixels) {
                s += (project(k, p, *xw, None)? - *px).length_squared();
            }
            Some(s)
        })
        .collect()
}

/// Builds `JᵀJ` and `Jᵀr` over the free parameters.
fn normal_equations(
    views: &[ViewObservations],
    k: &IntrinsicParams,
    poses: &[Pose],
    free: &[usize],
    aspect: f64,
) -> Option<(DMatrix<f64>, DVector<f64>)> {
    let nq = free.len();
    let n = nq + 6 * views.len();
    let mut a = DMatrix::<f64>::zeros(n, n);
    let mut g = DVector::<f64>::zeros(n);
    let mut ji = [[0.0; 9]; 2];
    let mut jp = [[0.0; 6]; 2];
    let mut row = vec![0.0f64; nq + 6];
    for (vi, (v, p)) in views.iter().zip(poses).enumerate() {
        let base = nq + 6 * vi;
        for (xw, obs) in v.world.iter().zip(v.pixels) {
            let px = project(k, p, *xw, Some((&mut ji, &mut jp)))?;
            let r = px - *obs;
            for c in 0..2 {
                for (q, &f) in free.iter().enumerate() {
                    row[q] = if f == usize::MAX { aspect * ji[c][0] + ji[c][1] } else { ji[c][f] };
                }
                row[nq..nq + 6].copy_from_slice(&jp[c]);
                let rc = if c == 0 { r.x } else { r.y };
                let idx = |l: usize| if l < nq { l } else { base + l - nq };
                for l in 0..nq + 6 {
                    let il = idx(l);
                    g[il] += row[l] * rc;
                    for m in 0..=l {
                        a[(il, idx(m))] += row[l] * row[m];
                    }
                }
            }
        }
    }
    // Mirror the lower triangle (indices are increasing within a row, so (il, im) is lower).
    for i in 0..n {
        for j in 0..i {
            a[(j, i)] = a[(i, j)];
        }
    }
    Some((a, g))
}

fn apply_step(
    k: &IntrinsicParams,
    poses: &[Pose],
    free: &[usize],
    aspect: f64,
    delta: &DVector<f64>,
) -> (IntrinsicParams, Vec<Pose>) {
    let mut k2 = *k;
    for (q, &f) in free.iter().enumerate() {
        if f == usize::MAX {
            k2[1] += delta[q];
            k2[0] = aspect * k2[1];
        } else {
            k2[f] += delta[q];
        }
    }
    let nq = free.len();
    let poses2 = poses
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let b = nq + 6 * i;
            let w = DVec3::new(delta[b], delta[b + 1], delta[b + 2]);
            let dt = DVec3::new(delta[b + 3], delta[b + 4], delta[b + 5]);
            Pose { r: exp_so3(w) * p.r, t: p.t + dt }
        })
        .collect();
    (k2, poses2)
}

/// Refines `k` and `poses` over `views`; fixed parameters keep their input values (so pass
/// zeros for distortion terms that `flags` fixes). `None` if a point falls behind a camera
/// at the start.
pub fn refine(
    views: &[ViewObservations],
    k: IntrinsicParams,
    poses: Vec<Pose>,
    flags: CalibrationFlags,
) -> Option<Solution> {
    let free = free_intrinsics(flags);
    let aspect = if k[1] != 0.0 { k[0] / k[1] } else { 1.0 };
    let mut k = k;
    let mut poses = poses;
    let mut cost: f64 = costs(views, &k, &poses)?.iter().sum();
    let mut lambda = INITIAL_LAMBDA;
    let mut iterations = 0;
    for it in 0..MAX_ITERATIONS {
        iterations = it + 1;
        let Some((a, g)) = normal_equations(views, &k, &poses, &free, aspect) else { break };
        let mut improved = false;
        while lambda < MAX_LAMBDA {
            let mut damped = a.clone();
            for i in 0..damped.nrows() {
                let d = a[(i, i)];
                damped[(i, i)] = d + lambda * d.max(1e-12);
            }
            let Some(chol) = damped.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let delta = -chol.solve(&g);
            let (k2, p2) = apply_step(&k, &poses, &free, aspect, &delta);
            match costs(views, &k2, &p2) {
                Some(c) if c.iter().sum::<f64>() < cost => {
                    let new_cost: f64 = c.iter().sum();
                    let rel = (cost - new_cost) / cost.max(1e-300);
                    k = k2;
                    poses = p2;
                    cost = new_cost;
                    lambda = (lambda / 10.0).max(1e-12);
                    improved = rel > RELATIVE_COST_TOL;
                    break;
                }
                _ => lambda *= 10.0,
            }
        }
        if !improved {
            break;
        }
    }
    // Statistics at the solution.
    let per_view = costs(views, &k, &poses)?;
    let points: usize = views.iter().map(|v| v.world.len()).sum();
    let total: f64 = per_view.iter().sum();
    let view_rms_px =
        per_view.iter().zip(views).map(|(c, v)| (c / v.world.len().max(1) as f64).sqrt()).collect();
    let mut std = [None; 9];
    if let Some((a, _)) = normal_equations(views, &k, &poses, &free, aspect) {
        let m = 2 * points;
        let n = a.nrows();
        if m > n {
            let sigma2 = total / (m - n) as f64;
            if let Some(inv) = a.cholesky().map(|c| c.inverse()) {
                for (q, &f) in free.iter().enumerate() {
                    let s = (sigma2 * inv[(q, q)]).max(0.0).sqrt();
                    if f == usize::MAX {
                        std[0] = Some(aspect * s);
                        std[1] = Some(s);
                    } else {
                        std[f] = Some(s);
                    }
                }
            }
        }
    }
    Some(Solution {
        intrinsics: k,
        poses,
        rms_px: (total / points.max(1) as f64).sqrt(),
        view_rms_px,
        std,
        iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_matches_hand_computed_opencv_formula() {
        // Identity pose, point (0.1, −0.2, 1): x = 0.1, y = −0.2, r² = 0.05.
        let k: IntrinsicParams = [800.0, 780.0, 320.0, 240.0, -0.3, 0.1, 0.001, -0.002, 0.05];
        let pose = Pose { r: DMat3::IDENTITY, t: DVec3::ZERO };
        let p = project_point(&k, &pose, DVec3::new(0.1, -0.2, 1.0)).unwrap();
        // radial = 1 − 0.3·0.05 + 0.1·0.0025 + 0.05·0.000125 = 0.98525625
        // x' = 0.1·radial + 2·0.001·0.1·(−0.2) − 0.002·(0.05 + 0.02) = 0.098345625
        // y' = −0.2·radial + 0.001·(0.05 + 0.08) + 2·(−0.002)·0.1·(−0.2) = −0.19684125
        let u = 800.0 * 0.098345625 + 320.0;
        let v = 780.0 * -0.19684125 + 240.0;
        assert!((p.x - u).abs() < 1e-9 && (p.y - v).abs() < 1e-9, "{p} vs ({u}, {v})");
        // Behind the camera: no projection.
        assert!(project_point(&k, &pose, DVec3::new(0.0, 0.0, -1.0)).is_none());
    }

    #[test]
    fn analytic_jacobian_matches_finite_differences() {
        let k: IntrinsicParams = [800.0, 790.0, 320.0, 240.0, -0.3, 0.1, 0.001, -0.002, 0.05];
        let pose = Pose { r: exp_so3(DVec3::new(0.2, -0.3, 0.1)), t: DVec3::new(0.1, -0.05, 0.8) };
        let xw = DVec3::new(0.12, -0.07, 0.0);
        let mut ji = [[0.0; 9]; 2];
        let mut jp = [[0.0; 6]; 2];
        project(&k, &pose, xw, Some((&mut ji, &mut jp))).unwrap();
        let h = 1e-6;
        for i in 0..9 {
            let (mut kp, mut km) = (k, k);
            kp[i] += h;
            km[i] -= h;
            let d =
                (project_point(&kp, &pose, xw).unwrap() - project_point(&km, &pose, xw).unwrap()) / (2.0 * h);
            assert!((d.x - ji[0][i]).abs() < 1e-4 * (1.0 + d.x.abs()), "intrinsic {i}");
            assert!((d.y - ji[1][i]).abs() < 1e-4 * (1.0 + d.y.abs()), "intrinsic {i}");
        }
        for i in 0..6 {
            let mut e = [0.0; 6];
            e[i] = h;
            let step = |s: f64| {
                let w = DVec3::new(e[0], e[1], e[2]) * s;
                let t = DVec3::new(e[3], e[4], e[5]) * s;
                Pose { r: exp_so3(w) * pose.r, t: pose.t + t }
            };
            let d = (project_point(&k, &step(1.0), xw).unwrap()
                - project_point(&k, &step(-1.0), xw).unwrap())
                / (2.0 * h);
            assert!((d.x - jp[0][i]).abs() < 1e-3 * (1.0 + d.x.abs()), "pose {i}: {} vs {}", d.x, jp[0][i]);
            assert!((d.y - jp[1][i]).abs() < 1e-3 * (1.0 + d.y.abs()), "pose {i}");
        }
    }
}
