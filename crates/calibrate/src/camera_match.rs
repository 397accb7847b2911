//! Camera match without a chessboard: a camera's pose (and, when the view allows, its focal
//! length) from a few points clicked on a photo of a floor or table.
//!
//! Two methods, both pure functions over pixel coordinates (a web studio can call them on
//! dragged points):
//! * [`solve_rectangle`]: four corners of a real rectangle of known size lying on the plane.
//!   The plane-to-image homography (normalised DLT, Hartley 1997) gives the focal length from
//!   its orthogonality constraints (Zhang 2000, eq. 3–4, with square pixels and the principal
//!   point at the image centre), the pose from `K⁻¹ H`; Levenberg–Marquardt then minimises
//!   the corners' reprojection error over the pose (and the focal length when solved).
//! * [`solve_lines`]: two pairs of lines parallel on the floor, the pairs perpendicular
//!   (fSpy's two-vanishing-point method; Guillou, Meneveaux, Maisel, Bouatouch, "Using
//!   vanishing points for camera calibration and coarse 3D reconstruction from a single
//!   image", The Visual Computer 16, 2000): the vanishing points `v1`, `v2` give
//!   `f² = −(v1 − p)·(v2 − p)` and the rotation (their directions `K⁻¹ v` are the world X and
//!   Y axes); a clicked origin fixes the translation's direction and one floor segment of
//!   known length its scale.
//!
//! [`match_rectangle`] and [`match_lines`] add the uncertainty from clicking
//! ([`ClickSigma`]: the Jacobian of the whole solution with respect to every clicked
//! coordinate, by central differences, times [`CLICK_SIGMA_PX`]) and refuse a focal length
//! that the points cannot determine.
//!
//! # Conventions
//! * Pixels: the centre of the top-left pixel is (0, 0); the principal point is the image
//!   centre `((W − 1)/2, (H − 1)/2)`; square pixels, no skew, no lens distortion (match an
//!   undistorted plate).
//! * World: the plane is Z = 0, **+Z up** (towards the camera's side), metres, right-handed,
//!   as the chessboard frame of `inlay calibrate`. Rectangle: corner 1 is the origin, X runs
//!   along the first edge (corner 1 → corner 2), `Y = Z × X`; clicked counter-clockwise on
//!   screen the rectangle lies along +Y, clicked clockwise along −Y (as the chessboard's
//!   corners, clockwise from row to column, lie at −Y). Lines: X along the first pair (the
//!   first line's direction from its first point to its second), Y along the second pair with
//!   its sign making `Z = X × Y` point to the camera's side, the origin at the clicked point.

use glam::{DMat3, DQuat, DVec2, DVec3};
use inlay_core::{Distortion, Image, PinholeCamera};
use nalgebra::{DMatrix, DVector, Matrix3};
use serde::{Deserialize, Serialize};

/// The clicking noise the reported uncertainty is for: one pixel (σ, per coordinate).
pub const CLICK_SIGMA_PX: f64 = 1.0;
/// A solved focal length whose relative σ from one pixel of clicking exceeds this is refused.
pub const MAX_FOCAL_RELATIVE_SIGMA: f64 = 0.1;
/// Points closer than this to the line through their neighbours count as collinear (pixels).
pub const MIN_CORNER_OFFSET_PX: f64 = 1.0;
/// Shortest clicked line or scale segment, pixels.
pub const MIN_SEGMENT_PX: f64 = 2.0;
/// A vanishing point farther from the image centre than this many image sizes is taken as
/// at infinity when the focal length is to be solved.
pub const MAX_VANISHING_DISTANCE: f64 = 1000.0;
/// Step of the central differences of the solution with respect to a clicked coordinate.
const CLICK_STEP_PX: f64 = 1e-3;

/// Why a camera cannot be matched.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraMatchError {
    /// A number is not finite, a size not positive, an image empty.
    #[error("{0}")]
    Input(String),
    /// The four corners do not make a usable quadrilateral.
    #[error("degenerate rectangle: {0}")]
    DegenerateRectangle(String),
    /// The lines do not give two vanishing points.
    #[error("degenerate lines: {0}")]
    DegenerateLines(String),
    /// A pair of lines is parallel in the image, so the focal length cannot be solved.
    #[error(
        "the two lines of {pair} are parallel in the image (their vanishing point is at infinity), so the focal \
         length cannot be solved from the lines; click lines that converge, or give the focal length (EXIF, or \
         --focal-mm with --sensor-mm)"
    )]
    VanishingPointAtInfinity {
        /// `x_lines` or `y_lines`.
        pair: &'static str,
    },
    /// The points do not determine the focal length.
    #[error(
        "the focal length cannot be determined from the {what}: {reason}; give it (a photo with EXIF focal \
         length, or --focal-mm with --sensor-mm)"
    )]
    FocalUndetermined {
        /// `rectangle` or `lines`.
        what: &'static str,
        /// Why.
        reason: String,
    },
    /// A point that must lie on the floor is at or above the horizon.
    #[error("{0}")]
    Horizon(String),
    /// The refinement failed.
    #[error("the camera fit did not converge: {0}")]
    NoConvergence(String),
}

type Result<T> = std::result::Result<T, CameraMatchError>;

/// The focal length: known (pixels) or to be solved from the points.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Focal {
    /// Known, in pixels.
    Known(f64),
    /// Solved from the clicked points.
    Solve,
}

/// Four clicked corners of a rectangle lying on the plane, in order round it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rectangle {
    /// The corners in pixels, in order round the rectangle (either way round).
    pub corners_px: [[f64; 2]; 4],
    /// The sides in metres: along the first edge (corner 1 → 2), then along the second (2 → 3).
    pub size_m: [f64; 2],
}

/// A floor segment of known length, fixing the scale of a lines match.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScaleSegment {
    /// One end, pixels.
    pub from_px: [f64; 2],
    /// The other end, pixels.
    pub to_px: [f64; 2],
    /// Its length on the floor, metres.
    pub length_m: f64,
}

/// Two pairs of lines parallel on the floor (the pairs perpendicular), an origin and a scale.
/// This is also the `--lines` file (JSON, unknown keys refused).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Lines {
    /// Two lines parallel to world X, each `[[x, y], [x, y]]` in pixels; the first one's
    /// direction (first point → second) is +X.
    pub x_lines: [[[f64; 2]; 2]; 2],
    /// Two lines parallel to world Y (perpendicular to the X lines on the floor).
    pub y_lines: [[[f64; 2]; 2]; 2],
    /// The world origin, a point on the floor, pixels.
    pub origin_px: [f64; 2],
    /// A floor segment of known length.
    pub scale: ScaleSegment,
}

/// A solved camera: the camera (principal point at the centre, no distortion) and the RMS
/// residual of the clicked points (rectangle: corner reprojection; lines: distance of the
/// endpoints to the lines through the camera's vanishing points), pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct Solved {
    /// The camera.
    pub camera: PinholeCamera,
    /// RMS residual, pixels.
    pub rms_px: f64,
}

/// Standard deviations of the solution caused by clicking noise of `click_px` on every
/// clicked coordinate (first-order propagation through the whole solver).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClickSigma {
    /// The clicking noise assumed (σ per coordinate), pixels.
    pub click_px: f64,
    /// σ of the focal length, pixels (`null` when the focal length was given).
    pub focal_px: Option<f64>,
    /// σ of the rotation about the camera's own x (tilt), y (pan) and z (roll) axes, degrees.
    pub rotation_deg: [f64; 3],
    /// σ of the camera position in the world, metres.
    pub position_m: [f64; 3],
}

/// A matched camera with its uncertainty.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraMatch {
    /// The camera and its residual.
    pub solved: Solved,
    /// Whether the focal length was solved from the points.
    pub focal_solved: bool,
    /// The uncertainty from clicking.
    pub sigma: ClickSigma,
}

/// The principal point of a `width`×`height` image: its centre.
pub fn principal_point(width: u32, height: u32) -> DVec2 {
    DVec2::new((width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0)
}

fn v2(p: [f64; 2]) -> DVec2 {
    DVec2::new(p[0], p[1])
}

fn check_image(width: u32, height: u32) -> Result<()> {
    if width == 0 || height == 0 {
        return Err(CameraMatchError::Input(format!("image size {width}x{height} is empty")));
    }
    Ok(())
}

fn check_focal(focal: Focal) -> Result<()> {
    if let Focal::Known(f) = focal {
        if !(f > 0.0 && f.is_finite()) {
            return Err(CameraMatchError::Input(format!("focal length {f} px: must be positive and finite")));
        }
    }
    Ok(())
}

fn check_points(points: &[f64], what: &str) -> Result<()> {
    if points.iter().any(|v| !v.is_finite()) {
        return Err(CameraMatchError::Input(format!("{what}: every coordinate must be a finite number")));
    }
    Ok(())
}

/// A camera from the focal length (pixels), the principal point and `camera_from_world`.
fn camera(width: u32, height: u32, f: f64, r: DMat3, t: DVec3) -> PinholeCamera {
    let pp = principal_point(width, height);
    PinholeCamera {
        width,
        height,
        k: [[f, 0.0, pp.x], [0.0, f, pp.y], [0.0, 0.0, 1.0]],
        r: r.transpose().to_cols_array_2d(),
        t: t.to_array(),
        dist: Distortion::default(),
    }
}

/// The nearest rotation to `m` (polar decomposition by SVD, determinant +1).
fn nearest_rotation(m: DMat3) -> DMat3 {
    let a = Matrix3::from_fn(|i, j| m.col(j)[i]);
    let svd = a.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else { return m };
    let mut r = u * vt;
    if r.determinant() < 0.0 {
        let mut u2 = u;
        u2.column_mut(2).neg_mut();
        r = u2 * vt;
    }
    DMat3::from_cols_array_2d(&[
        [r[(0, 0)], r[(1, 0)], r[(2, 0)]],
        [r[(0, 1)], r[(1, 1)], r[(2, 1)]],
        [r[(0, 2)], r[(1, 2)], r[(2, 2)]],
    ])
}

// ---------------------------------------------------------------------------------------
// Rectangle
// ---------------------------------------------------------------------------------------

/// Checks the corners: finite, a convex quadrilateral taken in order, no three collinear.
fn check_rectangle(rect: &Rectangle) -> Result<()> {
    check_points(rect.corners_px.as_flattened(), "rectangle corners")?;
    let [w, h] = rect.size_m;
    if !(w > 0.0 && w.is_finite() && h > 0.0 && h.is_finite()) {
        return Err(CameraMatchError::Input(format!(
            "rectangle size {w},{h}: both sides must be positive lengths in metres"
        )));
    }
    let c: Vec<DVec2> = rect.corners_px.iter().map(|p| v2(*p)).collect();
    let mut sign = 0.0;
    for i in 0..4 {
        let (a, b, d) = (c[i], c[(i + 1) % 4], c[(i + 2) % 4]);
        let base = (d - a).length();
        let cross = (b - a).perp_dot(d - a);
        // Distance of the middle corner from the line through its neighbours.
        let offset = if base > 0.0 { cross.abs() / base } else { 0.0 };
        if offset < MIN_CORNER_OFFSET_PX {
            return Err(CameraMatchError::DegenerateRectangle(format!(
                "corners {}, {} and {} are collinear (corner {} is {offset:.2} px from the line through the \
                 others); click the four corners of a rectangle",
                i + 1,
                (i + 1) % 4 + 1,
                (i + 2) % 4 + 1,
                (i + 1) % 4 + 1
            )));
        }
        if sign == 0.0 {
            sign = cross.signum();
        } else if cross.signum() != sign {
            return Err(CameraMatchError::DegenerateRectangle(
                "the corners do not make a convex quadrilateral: click them in order round the rectangle \
                 (clockwise or counter-clockwise)"
                    .into(),
            ));
        }
    }
    Ok(())
}

/// The focal length (in the homography's pixel units, principal point at the origin) from
/// Zhang's two constraints `h1ᵀ ω h2 = 0`, `h1ᵀ ω h1 = h2ᵀ ω h2` with `ω = diag(1/f², 1/f², 1)`,
/// solved together for `1/f²` by least squares.
fn focal_from_homography(hm: &DMat3) -> Result<f64> {
    let (h1, h2) = (hm.x_axis, hm.y_axis);
    let a1 = h1.x * h2.x + h1.y * h2.y;
    let b1 = h1.z * h2.z;
    let a2 = h1.x * h1.x + h1.y * h1.y - h2.x * h2.x - h2.y * h2.y;
    let b2 = h1.z * h1.z - h2.z * h2.z;
    let u = -(a1 * b1 + a2 * b2) / (a1 * a1 + a2 * a2);
    if !(u > 0.0 && u.is_finite()) {
        return Err(CameraMatchError::FocalUndetermined {
            what: "rectangle",
            reason: "no real focal length fits these corners as a rectangle of this size seen with square \
                     pixels and the principal point at the centre (the view is too frontal, or the corners or \
                     --size are wrong)"
                .into(),
        });
    }
    Ok(1.0 / u.sqrt())
}

/// `camera_from_world` from a plane homography with centred pixels and focal `f` (Zhang
/// 2000, eq. 2): `[r1 r2 t] = λ K⁻¹ H`, the world origin in front of the camera.
fn pose_from_homography(hm: &DMat3, f: f64) -> (DMat3, DVec3) {
    let kinv = DMat3::from_diagonal(DVec3::new(1.0 / f, 1.0 / f, 1.0));
    let m = kinv * *hm;
    let mut lambda = 2.0 / (m.x_axis.length() + m.y_axis.length());
    if m.z_axis.z < 0.0 {
        lambda = -lambda;
    }
    let (r1, r2) = (m.x_axis * lambda, m.y_axis * lambda);
    let r = nearest_rotation(DMat3::from_cols(r1, r2, r1.cross(r2)));
    (r, m.z_axis * lambda)
}

/// A small dense Levenberg–Marquardt (Marquardt 1963, diagonal scaling) over `x` with a
/// central-difference Jacobian; `residual` returns `None` where the model is undefined (a
/// point behind the camera), which rejects the step.
fn levenberg_marquardt(
    mut x: Vec<f64>,
    residual: impl Fn(&[f64]) -> Option<Vec<f64>>,
) -> std::result::Result<Vec<f64>, String> {
    const MAX_ITERATIONS: usize = 200;
    const STEP: f64 = 1e-7;
    let cost = |r: &[f64]| r.iter().map(|v| v * v).sum::<f64>();
    let mut r = residual(&x).ok_or("the initial camera sees a point behind it")?;
    let mut c = cost(&r);
    let mut lambda = 1e-3;
    let n = x.len();
    for _ in 0..MAX_ITERATIONS {
        let mut j = DMatrix::<f64>::zeros(r.len(), n);
        for k in 0..n {
            let mut xp = x.clone();
            let mut xm = x.clone();
            xp[k] += STEP;
            xm[k] -= STEP;
            let (Some(rp), Some(rm)) = (residual(&xp), residual(&xm)) else {
                return Err("the Jacobian crosses a point behind the camera".into());
            };
            for i in 0..r.len() {
                j[(i, k)] = (rp[i] - rm[i]) / (2.0 * STEP);
            }
        }
        let rv = DVector::from_column_slice(&r);
        let g = j.transpose() * &rv;
        let a = j.transpose() * &j;
        let mut improved = false;
        while lambda < 1e12 {
            let mut damped = a.clone();
            for k in 0..n {
                damped[(k, k)] += lambda * a[(k, k)].max(1e-12);
            }
            let Some(delta) = damped.cholesky().map(|ch| ch.solve(&(-&g))) else {
                lambda *= 10.0;
                continue;
            };
            let xn: Vec<f64> = x.iter().zip(delta.iter()).map(|(a, b)| a + b).collect();
            match residual(&xn) {
                Some(rn) if cost(&rn) <= c => {
                    let cn = cost(&rn);
                    let small_step = delta.norm() < 1e-13 * (1.0 + DVector::from_column_slice(&x).norm());
                    let small_gain = c - cn <= 1e-16 * c.max(1e-30);
                    x = xn;
                    r = rn;
                    c = cn;
                    lambda = (lambda * 0.1).max(1e-12);
                    improved = true;
                    if small_step || small_gain {
                        return Ok(x);
                    }
                    break;
                }
                _ => lambda *= 10.0,
            }
        }
        if !improved {
            // No step lowers the cost: at the minimum to machine precision.
            return Ok(x);
        }
    }
    Ok(x)
}

/// Solves the camera from a clicked rectangle (no uncertainty; see [`match_rectangle`]).
pub fn solve_rectangle(width: u32, height: u32, rect: &Rectangle, focal: Focal) -> Result<Solved> {
    check_image(width, height)?;
    check_focal(focal)?;
    check_rectangle(rect)?;
    let pp = principal_point(width, height);
    let image: Vec<DVec2> = rect.corners_px.iter().map(|p| v2(*p) - pp).collect();
    let [w, h] = rect.size_m;
    // The side of the plane the camera is on picks Y's sign: try +Y, mirror when the camera
    // would be under the plane.
    for s in [1.0, -1.0] {
        let world = [DVec2::ZERO, DVec2::new(w, 0.0), DVec2::new(w, s * h), DVec2::new(0.0, s * h)];
        let hm = crate::zhang::homography(&world, &image)
            .ok_or_else(|| CameraMatchError::DegenerateRectangle("no homography fits the corners".into()))?;
        let f0 = match focal {
            Focal::Known(f) => f,
            Focal::Solve => focal_from_homography(&hm)?,
        };
        let (r0, t0) = pose_from_homography(&hm, f0);
        if (-(r0.transpose() * t0)).z <= 0.0 {
            continue;
        }
        let world3: Vec<DVec3> = world.iter().map(|p| DVec3::new(p.x, p.y, 0.0)).collect();
        let solve_f = focal == Focal::Solve;
        // Parameters: rotation vector about the initial rotation (left update), t, and the
        // focal length's log-ratio to the initial one when it is solved.
        let unpack = |x: &[f64]| {
            let r = DMat3::from_quat(DQuat::from_scaled_axis(DVec3::new(x[0], x[1], x[2]))) * r0;
            let t = DVec3::new(x[3], x[4], x[5]);
            let f = if solve_f { f0 * x[6].exp() } else { f0 };
            (r, t, f)
        };
        let residual = |x: &[f64]| -> Option<Vec<f64>> {
            let (r, t, f) = unpack(x);
            let mut out = Vec::with_capacity(8);
            for (p, q) in world3.iter().zip(&image) {
                let c = r * *p + t;
                if c.z <= 0.0 {
                    return None;
                }
                out.push(f * c.x / c.z - q.x);
                out.push(f * c.y / c.z - q.y);
            }
            Some(out)
        };
        let mut x0 = vec![0.0, 0.0, 0.0, t0.x, t0.y, t0.z];
        if solve_f {
            x0.push(0.0);
        }
        let x = levenberg_marquardt(x0, residual).map_err(CameraMatchError::NoConvergence)?;
        let res = residual(&x).ok_or_else(|| CameraMatchError::NoConvergence("a corner is behind".into()))?;
        let (r, t, f) = unpack(&x);
        if !(f > 0.0 && f.is_finite()) {
            return Err(CameraMatchError::NoConvergence(format!("focal length {f}")));
        }
        let rms_px = (res.iter().map(|v| v * v).sum::<f64>() / 4.0).sqrt();
        return Ok(Solved { camera: camera(width, height, f, r, t), rms_px });
    }
    Err(CameraMatchError::DegenerateRectangle("no pose puts the camera above the rectangle's plane".into()))
}

/// [`solve_rectangle`] with the uncertainty from clicking; a solved focal length whose σ
/// exceeds [`MAX_FOCAL_RELATIVE_SIGMA`] is refused (the view is too frontal).
pub fn match_rectangle(width: u32, height: u32, rect: &Rectangle, focal: Focal) -> Result<CameraMatch> {
    let solved = solve_rectangle(width, height, rect, focal)?;
    let flat: Vec<f64> = rect.corners_px.as_flattened().to_vec();
    let sigma = click_sigma(&flat, &solved, focal == Focal::Solve, |x| {
        let mut r = *rect;
        for (k, c) in r.corners_px.iter_mut().enumerate() {
            *c = [x[2 * k], x[2 * k + 1]];
        }
        solve_rectangle(width, height, &r, focal)
    });
    let sigma = match sigma {
        Ok(s) => s,
        Err(e) if focal == Focal::Solve => {
            return Err(CameraMatchError::FocalUndetermined {
                what: "rectangle",
                reason: format!("a pixel's change in the corners breaks the solution ({e})"),
            })
        }
        Err(e) => return Err(e),
    };
    refuse_unsure_focal(&solved, &sigma, "rectangle")?;
    Ok(CameraMatch { solved, focal_solved: focal == Focal::Solve, sigma })
}

/// Refuses a solved focal length whose relative σ exceeds [`MAX_FOCAL_RELATIVE_SIGMA`].
fn refuse_unsure_focal(solved: &Solved, sigma: &ClickSigma, what: &'static str) -> Result<()> {
    let Some(sf) = sigma.focal_px else { return Ok(()) };
    let f = solved.camera.k[0][0];
    if !(sf / f <= MAX_FOCAL_RELATIVE_SIGMA) {
        let normal = solved.camera.camera_from_world_rotation() * DVec3::Z;
        let tilt = normal.z.abs().clamp(0.0, 1.0).acos().to_degrees();
        return Err(CameraMatchError::FocalUndetermined {
            what,
            reason: format!(
                "the view is too frontal (the floor is {tilt:.0}° from face-on): one pixel of clicking moves the \
                 focal length by ±{:.0} % (at most {:.0} % is accepted)",
                100.0 * sf / f,
                100.0 * MAX_FOCAL_RELATIVE_SIGMA
            ),
        });
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Lines (two vanishing points)
// ---------------------------------------------------------------------------------------

/// Solves the camera from two pairs of floor lines, an origin and a scale segment (no
/// uncertainty; see [`match_lines`]).
pub fn solve_lines(width: u32, height: u32, lines: &Lines, focal: Focal) -> Result<Solved> {
    check_image(width, height)?;
    check_focal(focal)?;
    let flat = lines_flat(lines);
    check_points(&flat, "lines")?;
    let length = lines.scale.length_m;
    if !(length > 0.0 && length.is_finite()) {
        return Err(CameraMatchError::Input(format!(
            "scale length_m {length}: must be a positive length in metres"
        )));
    }
    // Centred coordinates in image sizes, for well-conditioned cross products.
    let pp = principal_point(width, height);
    let size = width.max(height) as f64;
    let norm = |p: [f64; 2]| (v2(p) - pp) / size;
    let homog = |p: DVec2| DVec3::new(p.x, p.y, 1.0);
    let line = |seg: &[[f64; 2]; 2], name: &str, k: usize| -> Result<DVec3> {
        let (a, b) = (norm(seg[0]), norm(seg[1]));
        if (a - b).length() * size < MIN_SEGMENT_PX {
            return Err(CameraMatchError::DegenerateLines(format!(
                "{name}[{k}] is shorter than {MIN_SEGMENT_PX} px; click two distinct points on each line"
            )));
        }
        Ok(homog(a).cross(homog(b)).normalize())
    };
    let vanishing = |pair: &[[[f64; 2]; 2]; 2], name: &'static str| -> Result<DVec3> {
        let v = line(&pair[0], name, 0)?.cross(line(&pair[1], name, 1)?);
        if v.length() < 1e-12 {
            return Err(CameraMatchError::DegenerateLines(format!(
                "the two lines of {name} are the same line; click two different lines of the pair"
            )));
        }
        Ok(v.normalize())
    };
    let v1 = vanishing(&lines.x_lines, "x_lines")?;
    let v2h = vanishing(&lines.y_lines, "y_lines")?;
    let f = match focal {
        Focal::Known(fpx) => fpx / size,
        Focal::Solve => {
            for (v, name) in [(v1, "x_lines"), (v2h, "y_lines")] {
                if v.z.abs() * MAX_VANISHING_DISTANCE <= v.truncate().length() {
                    return Err(CameraMatchError::VanishingPointAtInfinity { pair: name });
                }
            }
            // Guillou et al. 2000 / fSpy: f² = −(v1 − p)·(v2 − p), p the principal point.
            let (p1, p2) = (v1.truncate() / v1.z, v2h.truncate() / v2h.z);
            let f2 = -p1.dot(p2);
            if !(f2 > 0.0) {
                return Err(CameraMatchError::FocalUndetermined {
                    what: "lines",
                    reason: "the two vanishing points are not on opposite sides of the image centre as \
                             perpendicular floor directions are ((v1 − p)·(v2 − p) ≥ 0); check that the pairs \
                             are perpendicular on the floor"
                        .into(),
                });
            }
            f2.sqrt()
        }
    };
    // The directions of the vanishing points in the camera frame, K⁻¹ v.
    let dir = |v: DVec3| DVec3::new(v.x, v.y, f * v.z).normalize();
    let (mut d1, mut d2) = (dir(v1), dir(v2h));
    // +X: the first x line's direction. A point at normalised position m moving along d moves
    // in the image along d.xy − m d.z.
    let (a, b) = (norm(lines.x_lines[0][0]), norm(lines.x_lines[0][1]));
    let m = (a + b) / (2.0 * f);
    if (d1.truncate() - m * d1.z).dot(b - a) < 0.0 {
        d1 = -d1;
    }
    // The pairs must be nearly perpendicular with this focal length; make them exactly so,
    // turning both by the same angle in their plane.
    let angle = d1.dot(d2).abs().clamp(0.0, 1.0).acos().to_degrees();
    if angle < 60.0 {
        return Err(CameraMatchError::DegenerateLines(format!(
            "with this focal length the x and y lines meet at {angle:.0}° on the floor, not 90°; the pairs must \
             be perpendicular on the floor"
        )));
    }
    let (u, w) = ((d1 + d2).normalize(), (d1 - d2).normalize());
    d1 = (u + w).normalize();
    d2 = (u - w).normalize();
    // With the focal length known the two vanishing points over-determine the rotation:
    // refine it by Levenberg–Marquardt on the endpoints' distances from the lines through
    // each segment's midpoint and the camera's vanishing point (the far, less certain
    // vanishing point then gives way more than the near one).
    let endpoint_distances = |d1: DVec3, d2: DVec3| -> Vec<f64> {
        let mut out = Vec::with_capacity(8);
        for (pair, d) in [(&lines.x_lines, d1), (&lines.y_lines, d2)] {
            let vp = DVec3::new(f * d.x, f * d.y, d.z);
            for seg in pair {
                let (a, b) = (norm(seg[0]), norm(seg[1]));
                let l = homog((a + b) / 2.0).cross(vp);
                let n = l.truncate().length();
                for p in [a, b] {
                    out.push(l.dot(homog(p)) / n * size);
                }
            }
        }
        out
    };
    if let Focal::Known(_) = focal {
        let r0 = DMat3::from_cols(d1, d2, d1.cross(d2));
        let turn = |x: &[f64]| DMat3::from_quat(DQuat::from_scaled_axis(DVec3::new(x[0], x[1], x[2]))) * r0;
        let x = levenberg_marquardt(vec![0.0; 3], |x| {
            let r = turn(x);
            Some(endpoint_distances(r.x_axis, r.y_axis))
        })
        .map_err(CameraMatchError::NoConvergence)?;
        let r = turn(&x);
        (d1, d2) = (r.x_axis, r.y_axis);
    }
    // Z = X × Y must point to the camera's side: the origin's ray must go down to the floor.
    let ray = homog(norm(lines.origin_px) / f);
    let mut nz = d1.cross(d2);
    if nz.dot(ray) > 0.0 {
        d2 = -d2;
        nz = -nz;
    }
    let c = nz.dot(ray);
    if c.abs() < 1e-9 * ray.length() {
        return Err(CameraMatchError::Horizon("the origin point is on the horizon, not on the floor".into()));
    }
    // Floor points with the origin at depth 1 (plane nz · X = c), then the scale.
    let floor = |p: [f64; 2], what: &str| -> Result<DVec3> {
        let r = homog(norm(p) / f);
        let denom = nz.dot(r);
        if !(denom / c > 1e-9) {
            return Err(CameraMatchError::Horizon(format!(
                "the scale segment's {what} point is at or above the horizon (the floor seen from this camera \
                 ends lower in the image)"
            )));
        }
        Ok(r * (c / denom))
    };
    let (fa, fb) = (floor(lines.scale.from_px, "from")?, floor(lines.scale.to_px, "to")?);
    let d = (fa - fb).length();
    if (v2(lines.scale.from_px) - v2(lines.scale.to_px)).length() < MIN_SEGMENT_PX || !(d > 0.0) {
        return Err(CameraMatchError::DegenerateLines(format!(
            "the scale segment is shorter than {MIN_SEGMENT_PX} px; click its two ends"
        )));
    }
    let t = ray * (length / d);
    let r = DMat3::from_cols(d1, d2, nz);
    let cam = camera(width, height, f * size, r, t);
    let sum: f64 = endpoint_distances(d1, d2).iter().map(|v| v * v).sum();
    Ok(Solved { camera: cam, rms_px: (sum / 8.0).sqrt() })
}

/// Every clicked coordinate of `lines`, in a fixed order (x lines, y lines, origin, scale).
fn lines_flat(lines: &Lines) -> Vec<f64> {
    let mut v: Vec<f64> = lines.x_lines.as_flattened().as_flattened().to_vec();
    v.extend_from_slice(lines.y_lines.as_flattened().as_flattened());
    v.extend_from_slice(&lines.origin_px);
    v.extend_from_slice(&lines.scale.from_px);
    v.extend_from_slice(&lines.scale.to_px);
    v
}

fn lines_from_flat(template: &Lines, x: &[f64]) -> Lines {
    let mut l = *template;
    let mut it = x.iter().copied();
    let mut next = || [it.next().unwrap_or(f64::NAN), it.next().unwrap_or(f64::NAN)];
    for pair in [&mut l.x_lines, &mut l.y_lines] {
        for seg in pair.iter_mut() {
            for p in seg.iter_mut() {
                *p = next();
            }
        }
    }
    l.origin_px = next();
    l.scale.from_px = next();
    l.scale.to_px = next();
    l
}

/// [`solve_lines`] with the uncertainty from clicking; a solved focal length whose σ exceeds
/// [`MAX_FOCAL_RELATIVE_SIGMA`] is refused.
pub fn match_lines(width: u32, height: u32, lines: &Lines, focal: Focal) -> Result<CameraMatch> {
    let solved = solve_lines(width, height, lines, focal)?;
    let sigma = click_sigma(&lines_flat(lines), &solved, focal == Focal::Solve, |x| {
        solve_lines(width, height, &lines_from_flat(lines, x), focal)
    })?;
    refuse_unsure_focal(&solved, &sigma, "lines")?;
    Ok(CameraMatch { solved, focal_solved: focal == Focal::Solve, sigma })
}

// ---------------------------------------------------------------------------------------
// Uncertainty and reporting
// ---------------------------------------------------------------------------------------

/// The solution's quantities whose σ is reported: focal (px), the rotation relative to
/// `nominal` about the camera axes (degrees), the camera centre (metres).
fn quantities(s: &Solved, nominal: &DMat3) -> [f64; 7] {
    let r = s.camera.camera_from_world_rotation();
    let delta = DQuat::from_mat3(&(r * nominal.transpose())).to_scaled_axis();
    let c = s.camera.center_world();
    let d = delta * (180.0 / std::f64::consts::PI);
    [s.camera.k[0][0], d.x, d.y, d.z, c.x, c.y, c.z]
}

/// First-order uncertainty of a solution from [`CLICK_SIGMA_PX`] of noise on every clicked
/// coordinate `x0`: the Jacobian of the solver by central differences, `σ_k = σ_click ‖J_k‖`.
pub fn click_sigma(
    x0: &[f64],
    nominal: &Solved,
    focal_solved: bool,
    solve: impl Fn(&[f64]) -> Result<Solved>,
) -> Result<ClickSigma> {
    let r0 = nominal.camera.camera_from_world_rotation();
    let mut var = [0.0f64; 7];
    for i in 0..x0.len() {
        let mut xp = x0.to_vec();
        let mut xm = x0.to_vec();
        xp[i] += CLICK_STEP_PX;
        xm[i] -= CLICK_STEP_PX;
        let (qp, qm) = (quantities(&solve(&xp)?, &r0), quantities(&solve(&xm)?, &r0));
        for k in 0..7 {
            let d = (qp[k] - qm[k]) / (2.0 * CLICK_STEP_PX);
            var[k] += d * d;
        }
    }
    let s = var.map(|v| CLICK_SIGMA_PX * v.sqrt());
    Ok(ClickSigma {
        click_px: CLICK_SIGMA_PX,
        focal_px: focal_solved.then_some(s[0]),
        rotation_deg: [s[1], s[2], s[3]],
        position_m: [s[4], s[5], s[6]],
    })
}

/// How a camera is held, in the world frame (Z up).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Attitude {
    /// Angle of the optical axis below the horizontal, degrees (positive looking down).
    pub tilt_deg: f64,
    /// Angle of the image's x axis (right) above the horizontal, degrees.
    pub roll_deg: f64,
    /// Azimuth of the optical axis from +X towards +Y, degrees.
    pub heading_deg: f64,
}

/// The tilt, roll and heading of a camera.
pub fn attitude(camera: &PinholeCamera) -> Attitude {
    let axis = camera.world_from_camera_dir(DVec3::Z);
    let right = camera.world_from_camera_dir(DVec3::X);
    Attitude {
        tilt_deg: (-axis.z).clamp(-1.0, 1.0).asin().to_degrees(),
        roll_deg: right.z.clamp(-1.0, 1.0).asin().to_degrees(),
        heading_deg: axis.y.atan2(axis.x).to_degrees(),
    }
}

/// A "nice" grid spacing (1, 2 or 5 × 10ᵏ metres) of at most half of `reference_m`.
pub fn auto_grid_spacing(reference_m: f64) -> f64 {
    let target = reference_m / 2.0;
    if !(target > 0.0 && target.is_finite()) {
        return 0.1;
    }
    let base = 10f64.powf(target.log10().floor());
    [5.0, 2.0, 1.0].into_iter().map(|m| m * base).find(|&s| s <= target * (1.0 + 1e-9)).unwrap_or(base)
}

/// What to draw on a camera-match picture besides the grid and axes.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Marks {
    /// Clicked segments (drawn cyan).
    pub segments: Vec<[DVec2; 2]>,
    /// Clicked points (cyan crosses).
    pub points: Vec<DVec2>,
    /// A closed world polygon drawn through the camera (magenta), e.g. the rectangle.
    pub outline_world: Vec<DVec3>,
}

/// Colour of the floor grid.
pub const GRID_COLOUR: [u8; 3] = [255, 220, 40];
/// Colour of clicked points and segments.
pub const CLICK_COLOUR: [u8; 3] = [0, 230, 255];
/// Colour of the reprojected outline.
pub const OUTLINE_COLOUR: [u8; 3] = [255, 0, 255];
/// The grid reaches at most this many camera heights from the camera (farther lines crowd
/// the horizon).
const GRID_REACH_HEIGHTS: f64 = 25.0;
/// … where its lines stay at least this many pixels apart …
const GRID_MIN_GAP_PX: f64 = 4.0;
/// … and at most this many grid steps.
const GRID_REACH_STEPS: f64 = 60.0;
/// Most grid lines per direction.
const MAX_GRID_LINES: f64 = 400.0;

/// Draws the floor grid (spacing `grid_m`, lines on multiples of it), the world axes (X red,
/// Y green, Z blue, `axis_m` long) and the marks on the plate, through the camera's pinhole.
pub fn draw_match(img: &mut Image<[u8; 3]>, camera: &PinholeCamera, grid_m: f64, axis_m: f64, marks: &Marks) {
    use crate::overlay::{draw_line, AXIS_COLOURS};
    let scale = (img.width.max(img.height) as f64 / 640.0).max(1.0);
    let thin = scale.round().max(1.0) as i64;
    let thick = (2.0 * scale).round() as i64;
    let centre = camera.center_world();
    // Lines running away from the camera at distance d are f·g·h/d² pixels apart: stop the
    // grid where they would crowd closer than GRID_MIN_GAP_PX.
    let crowd = (camera.k[0][0] * grid_m.max(0.0) * centre.z.abs() / GRID_MIN_GAP_PX).sqrt();
    let reach = (GRID_REACH_HEIGHTS * centre.z.abs()).min(GRID_REACH_STEPS * grid_m.max(0.0)).min(crowd);
    // The visible floor: rays through a lattice of pixels, cut at the reach.
    let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
    const N: usize = 24;
    for j in 0..=N {
        for i in 0..=N {
            let px = DVec2::new(
                (img.width as f64 - 1.0) * i as f64 / N as f64,
                (img.height as f64 - 1.0) * j as f64 / N as f64,
            );
            let d = camera.ray_direction_world(px);
            if d.z >= -1e-9 {
                continue;
            }
            let hit = centre + d * (-centre.z / d.z);
            let mut q = DVec2::new(hit.x, hit.y);
            let c2 = DVec2::new(centre.x, centre.y);
            if (q - c2).length() > reach {
                q = c2 + (q - c2).normalize() * reach;
            }
            lo = lo.min(q);
            hi = hi.max(q);
        }
    }
    let polyline = |img: &mut Image<[u8; 3]>, pts: &[DVec3], colour: [u8; 3], t: i64| {
        let proj: Vec<Option<DVec2>> = pts.iter().map(|p| camera.project_pinhole(*p)).collect();
        for w in proj.windows(2) {
            if let (Some(a), Some(b)) = (w[0], w[1]) {
                draw_line(img, a, b, colour, t);
            }
        }
    };
    if lo.x.is_finite() && grid_m > 0.0 {
        let g = grid_m;
        let (mut i0, mut i1) = ((lo.x / g).floor(), (hi.x / g).ceil());
        let (mut j0, mut j1) = ((lo.y / g).floor(), (hi.y / g).ceil());
        let clamp = |a: &mut f64, b: &mut f64| {
            if *b - *a > MAX_GRID_LINES {
                let mid = ((*a + *b) / 2.0).round();
                *a = mid - MAX_GRID_LINES / 2.0;
                *b = mid + MAX_GRID_LINES / 2.0;
            }
        };
        clamp(&mut i0, &mut i1);
        clamp(&mut j0, &mut j1);
        const STEPS: usize = 400;
        let c2 = DVec2::new(centre.x, centre.y);
        let within = |p: DVec3| (DVec2::new(p.x, p.y) - c2).length() <= reach;
        let draw = |img: &mut Image<[u8; 3]>, a: DVec3, b: DVec3| {
            let pts: Vec<DVec3> = (0..=STEPS).map(|k| a + (b - a) * (k as f64 / STEPS as f64)).collect();
            // Keep the runs inside the reach.
            let mut run = Vec::new();
            for p in pts {
                if within(p) {
                    run.push(p);
                } else if !run.is_empty() {
                    polyline(img, &run, GRID_COLOUR, thin);
                    run.clear();
                }
            }
            polyline(img, &run, GRID_COLOUR, thin);
        };
        for i in (i0 as i64)..=(i1 as i64) {
            let x = i as f64 * g;
            draw(img, DVec3::new(x, j0 * g, 0.0), DVec3::new(x, j1 * g, 0.0));
        }
        for j in (j0 as i64)..=(j1 as i64) {
            let y = j as f64 * g;
            draw(img, DVec3::new(i0 * g, y, 0.0), DVec3::new(i1 * g, y, 0.0));
        }
    }
    if marks.outline_world.len() >= 2 {
        let mut pts = Vec::new();
        let n = marks.outline_world.len();
        for k in 0..n {
            let (a, b) = (marks.outline_world[k], marks.outline_world[(k + 1) % n]);
            pts.extend((0..64).map(|s| a + (b - a) * (s as f64 / 64.0)));
        }
        pts.push(marks.outline_world[0]);
        polyline(img, &pts, OUTLINE_COLOUR, thin);
    }
    for s in &marks.segments {
        draw_line(img, s[0], s[1], CLICK_COLOUR, thin);
    }
    let arm = 6.0 * scale;
    for p in &marks.points {
        draw_line(img, *p - DVec2::new(arm, 0.0), *p + DVec2::new(arm, 0.0), CLICK_COLOUR, thin);
        draw_line(img, *p - DVec2::new(0.0, arm), *p + DVec2::new(0.0, arm), CLICK_COLOUR, thin);
    }
    // Z first, so that the floor axes stay visible where Z projects along one of them.
    for (axis, colour) in
        [(DVec3::Z, AXIS_COLOURS[2]), (DVec3::Y, AXIS_COLOURS[1]), (DVec3::X, AXIS_COLOURS[0])]
    {
        let pts: Vec<DVec3> = (0..=64).map(|k| axis * (axis_m * k as f64 / 64.0)).collect();
        polyline(img, &pts, colour, thick);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam(eye: DVec3, target: DVec3, roll_deg: f64) -> PinholeCamera {
        let mut c = PinholeCamera::look_at(1500, 1000, 1300.0, eye, target, DVec3::Z);
        // Roll about the optical axis.
        let roll = DMat3::from_rotation_z(roll_deg.to_radians());
        let r = roll * c.camera_from_world_rotation();
        let t = roll * c.camera_from_world_translation();
        c.r = r.transpose().to_cols_array_2d();
        c.t = t.to_array();
        c
    }

    fn px(c: &PinholeCamera, p: DVec3) -> [f64; 2] {
        let q = c.project(p).unwrap();
        [q.x, q.y]
    }

    #[test]
    fn exact_rectangle_recovers_the_camera() {
        let truth = cam(DVec3::new(0.4, -1.8, 1.3), DVec3::new(0.3, 0.2, 0.0), 7.0);
        let (w, h) = (0.6, 0.4);
        // Counter-clockwise on screen seen from above → +Y.
        let corners = [DVec3::ZERO, DVec3::new(w, 0.0, 0.0), DVec3::new(w, h, 0.0), DVec3::new(0.0, h, 0.0)];
        let rect = Rectangle { corners_px: corners.map(|p| px(&truth, p)), size_m: [w, h] };
        for focal in [Focal::Solve, Focal::Known(1300.0)] {
            let s = solve_rectangle(1500, 1000, &rect, focal).unwrap();
            assert!((s.camera.k[0][0] - 1300.0).abs() < 1e-6, "{:?}", s.camera.k);
            assert!((s.camera.center_world() - truth.center_world()).length() < 1e-8);
            assert!(s.rms_px < 1e-8);
        }
        // Clicked the other way round (corner 1 fixed, 2 and 4 swapped): the frame's X runs
        // along the other edge and the rectangle lies at −Y; the camera is the same.
        let rev = Rectangle {
            corners_px: [corners[0], corners[3], corners[2], corners[1]].map(|p| px(&truth, p)),
            size_m: [h, w],
        };
        let s = solve_rectangle(1500, 1000, &rev, Focal::Solve).unwrap();
        let c = s.camera.center_world();
        let tc = truth.center_world();
        // World (x, y) of the reversed frame = (y, −x) of the original, z the same.
        assert!((c - DVec3::new(tc.y, -tc.x, tc.z)).length() < 1e-8, "{c} vs {tc}");
    }

    #[test]
    fn exact_lines_recover_the_camera() {
        let truth = cam(DVec3::new(-1.5, -2.5, 1.6), DVec3::new(0.5, 0.5, 0.0), -5.0);
        let seg = |a: DVec3, b: DVec3| [px(&truth, a), px(&truth, b)];
        let lines = Lines {
            x_lines: [
                seg(DVec3::new(-0.5, 0.0, 0.0), DVec3::new(1.5, 0.0, 0.0)),
                seg(DVec3::new(-0.5, 1.5, 0.0), DVec3::new(1.5, 1.5, 0.0)),
            ],
            y_lines: [
                seg(DVec3::new(0.0, -0.3, 0.0), DVec3::new(0.0, 1.8, 0.0)),
                seg(DVec3::new(1.2, -0.3, 0.0), DVec3::new(1.2, 1.8, 0.0)),
            ],
            origin_px: px(&truth, DVec3::ZERO),
            scale: ScaleSegment {
                from_px: px(&truth, DVec3::new(0.2, 0.3, 0.0)),
                to_px: px(&truth, DVec3::new(1.0, 0.9, 0.0)),
                length_m: 1.0,
            },
        };
        let s = solve_lines(1500, 1000, &lines, Focal::Solve).unwrap();
        assert!((s.camera.k[0][0] - 1300.0).abs() < 1e-6, "{:?}", s.camera.k);
        assert!(
            (s.camera.center_world() - truth.center_world()).length() < 1e-8,
            "{} vs {}",
            s.camera.center_world(),
            truth.center_world()
        );
        let dr = s.camera.camera_from_world_rotation() - truth.camera_from_world_rotation();
        assert!(dr.to_cols_array().iter().all(|v| v.abs() < 1e-9));
    }

    #[test]
    fn grid_spacing_is_nice() {
        assert_eq!(auto_grid_spacing(0.297), 0.1);
        assert_eq!(auto_grid_spacing(1.0), 0.5);
        assert_eq!(auto_grid_spacing(0.45), 0.2);
        assert_eq!(auto_grid_spacing(3.0), 1.0);
    }
}
