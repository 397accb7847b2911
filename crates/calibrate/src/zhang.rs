//! Closed-form initialisation: plane homographies and Zhang's intrinsics.
//!
//! Z. Zhang, "A flexible new technique for camera calibration", IEEE TPAMI 22(11), 2000:
//! each view's board-to-image homography `H = λ K [r1 r2 t]` gives two linear constraints on
//! the image of the absolute conic `B = K⁻ᵀ K⁻¹` (eq. 3–4, 8–9); `K` follows from `B` in
//! closed form (Appendix B), and each pose from `K⁻¹ H` (eq. 2).

use glam::{DMat3, DVec2, DVec3};
use nalgebra::{DMatrix, Matrix3, SymmetricEigen};

/// The plane homography `H` (row-major 3×3) mapping board (X, Y, 1) to pixels, by the
/// normalised direct linear transform (Hartley 1997, "In defense of the eight-point
/// algorithm"). `None` for degenerate input.
pub fn homography(board: &[DVec2], image: &[DVec2]) -> Option<DMat3> {
    let n = board.len();
    if n < 4 || image.len() != n {
        return None;
    }
    let norm = |pts: &[DVec2]| {
        let mean = pts.iter().copied().sum::<DVec2>() / n as f64;
        let spread = pts.iter().map(|p| (*p - mean).length()).sum::<f64>() / n as f64;
        let s = if spread > 0.0 { std::f64::consts::SQRT_2 / spread } else { 1.0 };
        // T maps p to s (p − mean).
        DMat3::from_cols(
            DVec3::new(s, 0.0, 0.0),
            DVec3::new(0.0, s, 0.0),
            DVec3::new(-s * mean.x, -s * mean.y, 1.0),
        )
    };
    let tb = norm(board);
    let ti = norm(image);
    // AᵀA accumulated directly (9×9), smallest eigenvector = h.
    let mut ata = nalgebra::SMatrix::<f64, 9, 9>::zeros();
    for (b, i) in board.iter().zip(image) {
        let pb = tb * DVec3::new(b.x, b.y, 1.0);
        let pi = ti * DVec3::new(i.x, i.y, 1.0);
        let (x, y) = (pb.x, pb.y);
        let (u, v) = (pi.x, pi.y);
        let r1 = [x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u];
        let r2 = [0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y, -v];
        for r in [r1, r2] {
            for a in 0..9 {
                for c in 0..9 {
                    ata[(a, c)] += r[a] * r[c];
                }
            }
        }
    }
    let eig = SymmetricEigen::new(ata);
    let (k, _) = eig.eigenvalues.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
    let h = eig.eigenvectors.column(k);
    let hn = DMat3::from_cols(
        DVec3::new(h[0], h[3], h[6]),
        DVec3::new(h[1], h[4], h[7]),
        DVec3::new(h[2], h[5], h[8]),
    );
    // Denormalise: H = Ti⁻¹ Hn Tb.
    let hm = ti.inverse() * hn * tb;
    let scale = hm.z_axis.z;
    if !hm.is_finite() || scale.abs() < 1e-300 {
        return None;
    }
    Some(hm * (1.0 / scale))
}

/// Intrinsics `[fx, fy, cx, cy]` from homographies by Zhang's closed form with zero skew
/// imposed (an extra row `B12 = 0`). `None` when the conic is not positive definite or the
/// principal point lies outside the image (too few or too similar views).
pub fn zhang_intrinsics(hs: &[DMat3], width: f64, height: f64) -> Option<[f64; 4]> {
    if hs.len() < 2 {
        return None;
    }
    // Scale pixels to ~unit range for conditioning: K' = S K with S = diag(1/s, 1/s, 1).
    let s = width.max(height);
    let sm = DMat3::from_diagonal(DVec3::new(1.0 / s, 1.0 / s, 1.0));
    // v_ij of Zhang eq. 7 (indices 0-based columns of H).
    let v = |h: &DMat3, i: usize, j: usize| {
        let hi = h.col(i);
        let hj = h.col(j);
        [
            hi.x * hj.x,
            hi.x * hj.y + hi.y * hj.x,
            hi.y * hj.y,
            hi.z * hj.x + hi.x * hj.z,
            hi.z * hj.y + hi.y * hj.z,
            hi.z * hj.z,
        ]
    };
    let rows = 2 * hs.len() + 1;
    let mut a = DMatrix::<f64>::zeros(rows, 6);
    for (k, h) in hs.iter().enumerate() {
        let h = sm * *h;
        let v12 = v(&h, 0, 1);
        let v11 = v(&h, 0, 0);
        let v22 = v(&h, 1, 1);
        for c in 0..6 {
            a[(2 * k, c)] = v12[c];
            a[(2 * k + 1, c)] = v11[c] - v22[c];
        }
    }
    // Zero skew: B12 = 0, weighted like a typical row.
    a[(rows - 1, 1)] = 1.0;
    let ata = a.transpose() * &a;
    let eig = SymmetricEigen::new(ata);
    let (k, _) = eig.eigenvalues.iter().enumerate().min_by(|x, y| x.1.total_cmp(y.1))?;
    let b = eig.eigenvectors.column(k);
    let (b11, b12, b22, b13, b23, b33) = (b[0], b[1], b[2], b[3], b[4], b[5]);
    // Zhang Appendix B.
    let den = b11 * b22 - b12 * b12;
    if den.abs() < 1e-300 || b11.abs() < 1e-300 {
        return None;
    }
    let v0 = (b12 * b13 - b11 * b23) / den;
    let lambda = b33 - (b13 * b13 + v0 * (b12 * b13 - b11 * b23)) / b11;
    let alpha = (lambda / b11).sqrt();
    let beta = (lambda * b11 / den).sqrt();
    let gamma = -b12 * alpha * alpha * beta / lambda;
    let u0 = gamma * v0 / beta - b13 * alpha * alpha / lambda;
    let k = [alpha * s, beta * s, u0 * s, v0 * s];
    let ok = k.iter().all(|x| x.is_finite())
        && k[0] > 0.0
        && k[1] > 0.0
        && k[2] > 0.0
        && k[2] < width
        && k[3] > 0.0
        && k[3] < height;
    ok.then_some(k)
}

/// Focal lengths with the principal point fixed at `c`, from the orthogonality and equal norm
/// of the homographies' first two columns (the vanishing-point form of Zhang's constraints,
/// as OpenCV's `initIntrinsicParams2D`). With `same_focal`, fx = fy. Used when
/// [`zhang_intrinsics`] fails.
pub fn focal_with_principal_point(hs: &[DMat3], c: DVec2, same_focal: bool) -> Option<[f64; 2]> {
    let t = DMat3::from_cols(DVec3::X, DVec3::Y, DVec3::new(-c.x, -c.y, 1.0));
    let mut rows: Vec<([f64; 2], f64)> = Vec::new();
    for h in hs {
        let h = t * *h;
        let (h1, h2) = (h.col(0), h.col(1));
        // h1ᵀ ω h2 = 0 and h1ᵀ ω h1 = h2ᵀ ω h2 with ω = diag(a, b, 1), a = 1/fx², b = 1/fy².
        rows.push(([h1.x * h2.x, h1.y * h2.y], -h1.z * h2.z));
        rows.push(([h1.x * h1.x - h2.x * h2.x, h1.y * h1.y - h2.y * h2.y], -(h1.z * h1.z - h2.z * h2.z)));
    }
    let (a, b) = if same_focal {
        let (mut num, mut den) = (0.0, 0.0);
        for (r, y) in &rows {
            let x = r[0] + r[1];
            num += x * y;
            den += x * x;
        }
        let a = num / den;
        (a, a)
    } else {
        let (mut m11, mut m12, mut m22, mut r1, mut r2) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (r, y) in &rows {
            m11 += r[0] * r[0];
            m12 += r[0] * r[1];
            m22 += r[1] * r[1];
            r1 += r[0] * y;
            r2 += r[1] * y;
        }
        let det = m11 * m22 - m12 * m12;
        ((m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det)
    };
    (a > 0.0 && b > 0.0 && a.is_finite() && b.is_finite()).then(|| [1.0 / a.sqrt(), 1.0 / b.sqrt()])
}

/// The board pose `camera_from_board` (R, t) from a homography and `K` (Zhang eq. 2), with
/// `R` projected onto the nearest rotation by SVD and the board in front of the camera.
pub fn pose_from_homography(h: &DMat3, k: &DMat3) -> Option<(DMat3, DVec3)> {
    let m = k.inverse() * *h;
    let (c1, c2, c3) = (m.col(0), m.col(1), m.col(2));
    let mut lambda = 2.0 / (c1.length() + c2.length());
    if c3.z * lambda < 0.0 {
        lambda = -lambda;
    }
    let r1 = c1 * lambda;
    let r2 = c2 * lambda;
    let r3 = r1.cross(r2);
    let t = c3 * lambda;
    let r = nearest_rotation(&DMat3::from_cols(r1, r2, r3))?;
    (r.is_finite() && t.is_finite()).then_some((r, t))
}

/// The rotation closest to `m` in the Frobenius norm (`U Vᵀ` of its SVD, det fixed to +1).
pub fn nearest_rotation(m: &DMat3) -> Option<DMat3> {
    let a = Matrix3::from_fn(|i, j| m.col(j)[i]);
    let svd = a.svd(true, true);
    let u = svd.u?;
    let vt = svd.v_t?;
    let mut r = u * vt;
    if r.determinant() < 0.0 {
        let mut u2 = u;
        u2.column_mut(2).neg_mut();
        r = u2 * vt;
    }
    Some(DMat3::from_cols(
        DVec3::new(r[(0, 0)], r[(1, 0)], r[(2, 0)]),
        DVec3::new(r[(0, 1)], r[(1, 1)], r[(2, 1)]),
        DVec3::new(r[(0, 2)], r[(1, 2)], r[(2, 2)]),
    ))
}
