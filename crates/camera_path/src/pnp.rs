//! PnP: the `camera_from_world` pose of a calibrated camera from 3D–2D correspondences.
//!
//! # Steps
//! 1. **Normalise**: pixels → normalised image coordinates through `K⁻¹` and the inverse of
//!    the lens distortion (Newton on OpenCV's model).
//! 2. **Classify the points** by the eigenvalues λ1 ≥ λ2 ≥ λ3 of their scatter matrix:
//!    collinear (or coincident) points fix no pose and are rejected; planar points
//!    (λ3 ≪ λ1, e.g. a chessboard) use the plane's homography; others use the DLT.
//! 3. **Initialise**, closed form:
//!    * planar: the homography from plane coordinates to normalised coordinates (normalised
//!      DLT), decomposed as `H ∝ [r1 r2 t]` (Zhang 2000, eq. 2; the same decomposition the
//!      calibration uses), `R` projected onto SO(3) by SVD;
//!    * general: the direct linear transform of the 3×4 projection `P ∝ [R | t]` on
//!      normalised coordinates (Hartley and Zisserman 2004, §7.1; the linear stage that
//!      EPnP, Lepetit et al. 2009, improves on), `R` again the nearest rotation.
//! 4. **Refine** the six pose parameters (rotation as a left-multiplied axis-angle update,
//!    translation) by Levenberg–Marquardt on the pixel reprojection error with the full
//!    distortion model, intrinsics fixed (`inlay_calibrate::lm::refine`).

use glam::{DMat3, DVec2, DVec3};
use inlay_calibrate::lm::{self, CalibrationFlags, Pose, ViewObservations};
use inlay_calibrate::zhang;
use nalgebra::{Matrix3, SMatrix, SymmetricEigen};
use serde::{Deserialize, Serialize};

use crate::path::Intrinsics;

/// Fewest correspondences for a planar target.
pub const MIN_POINTS_PLANAR: usize = 4;
/// Fewest correspondences for a non-planar point set (the DLT has 11 degrees of freedom).
pub const MIN_POINTS_GENERAL: usize = 6;
/// Points whose second scatter eigenvalue is below this fraction of the first are collinear.
pub const COLLINEAR_RATIO: f64 = 1e-8;
/// Points whose third scatter eigenvalue is below this fraction of the first are planar.
pub const PLANAR_RATIO: f64 = 1e-8;

/// Which closed-form initialisation was used.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PnpInit {
    /// Plane homography decomposition.
    Homography,
    /// Direct linear transform of the projection matrix.
    Dlt,
}

/// A solved pose.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PnpSolution {
    /// Rotation of `camera_from_world`.
    pub r: DMat3,
    /// Translation of `camera_from_world`, metres.
    pub t: DVec3,
    /// RMS reprojection error, pixels.
    pub rms_px: f64,
    /// Largest reprojection error, pixels.
    pub max_px: f64,
    /// The initialisation used.
    pub init: PnpInit,
    /// Levenberg–Marquardt iterations.
    pub iterations: usize,
}

/// Errors of [`solve_pnp`].
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PnpError {
    /// Not enough correspondences.
    #[error("{found} correspondences; at least {needed} are needed ({kind})")]
    TooFewPoints {
        /// Points given.
        found: usize,
        /// Points needed.
        needed: usize,
        /// "planar" or "non-planar".
        kind: &'static str,
    },
    /// World and pixel lists differ in length.
    #[error("{world} world points but {pixels} pixels")]
    LengthMismatch {
        /// World points.
        world: usize,
        /// Pixels.
        pixels: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("correspondence {index} is not finite")]
    NonFinite {
        /// Index of the point.
        index: usize,
    },
    /// The world points are (nearly) collinear or coincident: the pose is not determined.
    #[error("world points are collinear (scatter eigenvalues {eigenvalues:?}): the pose is undetermined")]
    Collinear {
        /// λ1 ≥ λ2 ≥ λ3 of the scatter matrix, m².
        eigenvalues: [f64; 3],
    },
    /// The intrinsics are invalid, or use skew (the refinement's model has none).
    #[error("intrinsics: {0}")]
    Intrinsics(String),
    /// A pixel lies outside the distortion model's invertible range.
    #[error("pixel {index} cannot be undistorted")]
    Undistort {
        /// Index of the point.
        index: usize,
    },
    /// The image points are (nearly) collinear or coincident.
    #[error("image points are collinear: the pose is undetermined")]
    ImageCollinear,
    /// The closed-form stage failed (degenerate configuration).
    #[error("closed-form initialisation failed: {0}")]
    Initialisation(&'static str),
    /// The refinement failed (a point behind the camera).
    #[error("refinement failed: a point is behind the camera")]
    Refinement,
}

/// Solves for the `camera_from_world` pose of a camera with intrinsics `intrinsics` that sees
/// `world[i]` at pixel `pixels[i]` (pixel centres at integers, distorted as photographed).
pub fn solve_pnp(
    world: &[DVec3],
    pixels: &[DVec2],
    intrinsics: &Intrinsics,
) -> Result<PnpSolution, PnpError> {
    if world.len() != pixels.len() {
        return Err(PnpError::LengthMismatch { world: world.len(), pixels: pixels.len() });
    }
    if world.len() < MIN_POINTS_PLANAR {
        return Err(PnpError::TooFewPoints { found: world.len(), needed: MIN_POINTS_PLANAR, kind: "planar" });
    }
    if let Some(index) = (0..world.len()).find(|&i| !world[i].is_finite() || !pixels[i].is_finite()) {
        return Err(PnpError::NonFinite { index });
    }
    intrinsics.validate().map_err(|e| PnpError::Intrinsics(e.to_string()))?;
    if intrinsics.k[0][1] != 0.0 {
        return Err(PnpError::Intrinsics("non-zero skew is not supported".into()));
    }
    let probe = intrinsics.camera(DMat3::IDENTITY, DVec3::ZERO);

    // 1. Normalised, undistorted image coordinates.
    let mut normalised = Vec::with_capacity(pixels.len());
    for (index, p) in pixels.iter().enumerate() {
        let n = probe.normalized_from_pixel(*p);
        normalised.push(intrinsics.dist.undistort(n).ok_or(PnpError::Undistort { index })?);
    }

    // Image points on one line leave the pose undetermined.
    {
        let m = normalised.iter().copied().sum::<DVec2>() / normalised.len() as f64;
        let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
        for p in &normalised {
            let d = *p - m;
            sxx += d.x * d.x;
            sxy += d.x * d.y;
            syy += d.y * d.y;
        }
        let tr = sxx + syy;
        let det = sxx * syy - sxy * sxy;
        let disc = (tr * tr / 4.0 - det).max(0.0).sqrt();
        let (l1, l2) = (tr / 2.0 + disc, tr / 2.0 - disc);
        if !(l1 > 0.0) || l2 <= COLLINEAR_RATIO * l1 {
            return Err(PnpError::ImageCollinear);
        }
    }

    // 2. Scatter of the world points.
    let n = world.len() as f64;
    let centroid = world.iter().copied().sum::<DVec3>() / n;
    let mut scatter = Matrix3::<f64>::zeros();
    for p in world {
        let d = *p - centroid;
        let v = nalgebra::Vector3::new(d.x, d.y, d.z);
        scatter += v * v.transpose();
    }
    scatter /= n;
    let eig = SymmetricEigen::new(scatter);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let lambda = order.map(|i| eig.eigenvalues[i].max(0.0));
    let axis = |k: usize| {
        let c = eig.eigenvectors.column(order[k]);
        DVec3::new(c[0], c[1], c[2])
    };
    if !(lambda[0] > 0.0) || lambda[1] <= COLLINEAR_RATIO * lambda[0] {
        return Err(PnpError::Collinear { eigenvalues: lambda });
    }
    let planar = lambda[2] <= PLANAR_RATIO * lambda[0];

    // 3. Closed-form initialisation.
    let (r0, t0, init) = if planar {
        // Plane frame B = [e1 e2 e3] (right-handed), plane coordinates (u, v) = Bᵀ(X − c).
        let e1 = axis(0);
        let e2 = axis(1);
        let e3 = e1.cross(e2);
        let b = DMat3::from_cols(e1, e2, e3);
        let plane: Vec<DVec2> = world
            .iter()
            .map(|p| {
                let q = b.transpose() * (*p - centroid);
                DVec2::new(q.x, q.y)
            })
            .collect();
        let h = zhang::homography(&plane, &normalised).ok_or(PnpError::Initialisation("homography"))?;
        let (rp, tp) = zhang::pose_from_homography(&h, &DMat3::IDENTITY)
            .ok_or(PnpError::Initialisation("homography pose"))?;
        // X_cam = Rp Bᵀ (X − c) + tp.
        let r = rp * b.transpose();
        (r, tp - r * centroid, PnpInit::Homography)
    } else {
        if world.len() < MIN_POINTS_GENERAL {
            return Err(PnpError::TooFewPoints {
                found: world.len(),
                needed: MIN_POINTS_GENERAL,
                kind: "non-planar",
            });
        }
        let (r, t) = dlt(world, &normalised, centroid, lambda[0].sqrt())?;
        (r, t, PnpInit::Dlt)
    };

    // 4. Levenberg–Marquardt over the six pose parameters, intrinsics fixed.
    let k = intrinsics.k;
    let d = intrinsics.dist.0;
    let params: lm::IntrinsicParams = [k[0][0], k[1][1], k[0][2], k[1][2], d[0], d[1], d[2], d[3], d[4]];
    let flags = CalibrationFlags { fix_intrinsics: true, ..CalibrationFlags::default() };
    let views = [ViewObservations { world, pixels }];
    let sol = lm::refine(&views, params, vec![Pose { r: r0, t: t0 }], flags).ok_or(PnpError::Refinement)?;
    let pose = sol.poses.first().copied().ok_or(PnpError::Refinement)?;
    let camera = intrinsics.camera(pose.r, pose.t);
    let mut max_px = 0.0f64;
    let mut sum2 = 0.0;
    for (x, p) in world.iter().zip(pixels) {
        let e = (camera.project(*x).ok_or(PnpError::Refinement)? - *p).length();
        max_px = max_px.max(e);
        sum2 += e * e;
    }
    Ok(PnpSolution {
        r: pose.r,
        t: pose.t,
        rms_px: (sum2 / n).sqrt(),
        max_px,
        init,
        iterations: sol.iterations,
    })
}

/// The DLT of `x ∝ P X` on normalised coordinates, world points centred and scaled
/// (Hartley's normalisation), decomposed into the nearest `[R | t]`.
fn dlt(world: &[DVec3], image: &[DVec2], centroid: DVec3, scale: f64) -> Result<(DMat3, DVec3), PnpError> {
    let s = if scale > 0.0 { scale } else { 1.0 };
    let mut ata = SMatrix::<f64, 12, 12>::zeros();
    for (xw, xi) in world.iter().zip(image) {
        let q = (*xw - centroid) / s;
        let h = [q.x, q.y, q.z, 1.0];
        let mut r1 = [0.0; 12];
        let mut r2 = [0.0; 12];
        for c in 0..4 {
            r1[c] = h[c];
            r1[8 + c] = -xi.x * h[c];
            r2[4 + c] = h[c];
            r2[8 + c] = -xi.y * h[c];
        }
        for row in [r1, r2] {
            for a in 0..12 {
                for b in 0..12 {
                    ata[(a, b)] += row[a] * row[b];
                }
            }
        }
    }
    let eig = SymmetricEigen::new(ata);
    let (k, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .ok_or(PnpError::Initialisation("DLT"))?;
    let p = eig.eigenvectors.column(k);
    let m = DMat3::from_cols(
        DVec3::new(p[0], p[4], p[8]),
        DVec3::new(p[1], p[5], p[9]),
        DVec3::new(p[2], p[6], p[10]),
    );
    let p4 = DVec3::new(p[3], p[7], p[11]);
    // M = λ R: det M = λ³, so the sign of the determinant fixes the sign of P (points in
    // front of the camera).
    let det = m.determinant();
    if !(det.abs() > 0.0) || !det.is_finite() {
        return Err(PnpError::Initialisation("DLT: singular projection"));
    }
    let lambda = det.signum() * det.abs().cbrt();
    let r = zhang::nearest_rotation(&(m * (1.0 / lambda))).ok_or(PnpError::Initialisation("DLT rotation"))?;
    // x ∝ R (X − c)/s + t'  ⇒  t = s t' − R c.
    let t_scaled = p4 / lambda;
    Ok((r, t_scaled * s - r * centroid))
}
