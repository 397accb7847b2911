//! The OpenCV pinhole camera with Brown–Conrady distortion, in f64.
//!
//! `X_cam = R · X_world + t` (`camera_from_world`); camera axes x right, y down, z forward;
//! the centre of the top-left pixel is (0, 0). Distortion `[k1, k2, p1, p2, k3]` acts on
//! normalised coordinates exactly as OpenCV's `projectPoints`.

use glam::{DMat3, DVec2, DVec3};
use serde::{Deserialize, Serialize};

/// Brown–Conrady lens distortion coefficients `[k1, k2, p1, p2, k3]` (OpenCV order).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Distortion(pub [f64; 5]);

impl Distortion {
    /// True when every coefficient is zero.
    pub fn is_zero(&self) -> bool {
        self.0.iter().all(|&c| c == 0.0)
    }

    /// Distorts normalised coordinates (x, y) = (X/Z, Y/Z) as OpenCV does.
    pub fn distort(&self, p: DVec2) -> DVec2 {
        let [k1, k2, p1, p2, k3] = self.0;
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        DVec2::new(
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }

    /// Inverts [`Distortion::distort`] by Newton's method on the 2×2 Jacobian (falls back to
    /// fixed-point steps where the Jacobian is singular). Returns `None` if it fails to converge.
    pub fn undistort(&self, distorted: DVec2) -> Option<DVec2> {
        if self.is_zero() {
            return Some(distorted);
        }
        const MAX_ITERATIONS: usize = 50;
        const TOLERANCE: f64 = 1e-14;
        let mut p = distorted;
        for _ in 0..MAX_ITERATIONS {
            let f = self.distort(p) - distorted;
            if f.length_squared() < TOLERANCE * TOLERANCE {
                return Some(p);
            }
            let j = self.jacobian(p);
            let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
            let step = if det.abs() > 1e-12 {
                DVec2::new((j[1][1] * f.x - j[0][1] * f.y) / det, (-j[1][0] * f.x + j[0][0] * f.y) / det)
            } else {
                f
            };
            p -= step;
            if !p.is_finite() {
                return None;
            }
        }
        ((self.distort(p) - distorted).length() < 1e-9).then_some(p)
    }

    /// The radial part's distorted radius `ρ(r) = r (1 + k1 r² + k2 r⁴ + k3 r⁶)`.
    pub fn radial_radius(&self, r: f64) -> f64 {
        let [k1, k2, _, _, k3] = self.0;
        let r2 = r * r;
        r * (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3)))
    }

    /// `dρ/dr` as a function of `s = r²`: `1 + 3 k1 s + 5 k2 s² + 7 k3 s³`.
    fn radial_slope(&self, s: f64) -> f64 {
        let [k1, k2, _, _, k3] = self.0;
        1.0 + s * (3.0 * k1 + s * (5.0 * k2 + s * 7.0 * k3))
    }

    /// The smallest `s = r²` in `[0, s_max]` where the radial slope is not positive (the model
    /// folds back there), if any. Exact: the slope is a cubic in `s`, so its minimum over the
    /// interval is at an end or a root of its derivative `3 k1 + 10 k2 s + 21 k3 s²`.
    fn first_fold(&self, s_max: f64) -> Option<f64> {
        let [k1, k2, _, _, k3] = self.0;
        let (a, b, c) = (21.0 * k3, 10.0 * k2, 3.0 * k1);
        let mut candidates = vec![s_max];
        if a != 0.0 {
            let disc = b * b - 4.0 * a * c;
            if disc >= 0.0 {
                candidates.push((-b - disc.sqrt()) / (2.0 * a));
                candidates.push((-b + disc.sqrt()) / (2.0 * a));
            }
        } else if b != 0.0 {
            candidates.push(-c / b);
        }
        let low = candidates
            .into_iter()
            .filter(|s| (0.0..=s_max).contains(s))
            .min_by(|x, y| self.radial_slope(*x).total_cmp(&self.radial_slope(*y)))?;
        if self.radial_slope(low) > 0.0 {
            return None;
        }
        // The slope is 1 at s = 0: bisect for a zero below `low`.
        let (mut lo, mut hi) = (0.0, low);
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if self.radial_slope(mid) > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Some(hi)
    }

    /// Jacobian `d distort / d (x, y)` as rows `[[dx'/dx, dx'/dy], [dy'/dx, dy'/dy]]`.
    pub fn jacobian(&self, p: DVec2) -> [[f64; 2]; 2] {
        let [k1, k2, p1, p2, k3] = self.0;
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let dradial_dr2 = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2);
        let dxx = radial + x * dradial_dr2 * 2.0 * x + 2.0 * p1 * y + p2 * 6.0 * x;
        let dxy = x * dradial_dr2 * 2.0 * y + 2.0 * p1 * x + p2 * 2.0 * y;
        let dyx = y * dradial_dr2 * 2.0 * x + p1 * 2.0 * x + 2.0 * p2 * y;
        let dyy = radial + y * dradial_dr2 * 2.0 * y + p1 * 6.0 * y + 2.0 * p2 * x;
        [[dxx, dxy], [dyx, dyy]]
    }
}

/// The most a lens model may scale a radius, either way, inside the image: beyond this a
/// Brown–Conrady fit is not a lens (the whole plate would see a few pixels of the render).
pub const MAX_DISTORTION_SCALE: f64 = 10.0;

/// Pixel samples per image side of the invertibility check.
const DISTORTION_CHECK_SAMPLES: usize = 32;

/// Checks that the distortion of a `width`×`height` image with intrinsics `k` is monotonic and
/// invertible over the image: the radial distorted radius strictly increases from the centre
/// to the farthest corner's undistorted radius, radii are scaled by at most
/// [`MAX_DISTORTION_SCALE`], and on a grid of pixels (borders included) the undistortion
/// converges to a round trip where the model's Jacobian is positive.
fn check_distortion(width: u32, height: u32, k: &[[f64; 3]; 3], dist: &Distortion) -> Result<(), String> {
    if dist.is_zero() {
        return Ok(());
    }
    let coefficients = format!("dist {:?}", dist.0);
    let normalized = |px: DVec2| {
        let y = (px.y - k[1][2]) / k[1][1];
        DVec2::new((px.x - k[0][2] - k[0][1] * y) / k[0][0], y)
    };
    let (w, h) = (width as f64 - 1.0, height as f64 - 1.0);
    let corners = [DVec2::ZERO, DVec2::new(w, 0.0), DVec2::new(0.0, h), DVec2::new(w, h)];
    let r_d = corners.iter().map(|c| normalized(*c).length()).fold(0.0, f64::max);
    let px = |r: f64| r * k[0][0].min(k[1][1]);
    let in_scale = |scale: f64| (1.0 / MAX_DISTORTION_SCALE..=MAX_DISTORTION_SCALE).contains(&scale);
    let times = |scale: f64| {
        if (1e-3..1e3).contains(&scale) {
            format!("{scale:.3}x")
        } else {
            format!("{scale:.2e}x")
        }
    };
    if r_d > 0.0 {
        // The undistorted radius of the farthest corner, marching out to the largest radius
        // the scale limit allows; then the fold check over [0, r_u] is exact.
        let r_max = MAX_DISTORTION_SCALE * r_d;
        const STEPS: usize = 4096;
        let mut r_u = None;
        let mut prev = 0.0;
        for i in 1..=STEPS {
            let r = r_max * i as f64 / STEPS as f64;
            let rho = dist.radial_radius(r);
            if !(rho > prev) {
                break;
            }
            if rho >= r_d {
                let (mut lo, mut hi) = (r_max * (i - 1) as f64 / STEPS as f64, r);
                for _ in 0..60 {
                    let mid = 0.5 * (lo + hi);
                    if dist.radial_radius(mid) < r_d {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                r_u = Some(hi);
                break;
            }
            prev = rho;
        }
        if let Some(s) = dist.first_fold(r_u.unwrap_or(r_max).powi(2)) {
            return Err(format!(
                "{coefficients}: the lens model folds back {:.0} px from the principal point, inside the \
                 image (its farthest corner is {:.0} px out): it is not monotonic, so not invertible there",
                px(dist.radial_radius(s.sqrt())),
                px(r_d)
            ));
        }
        let Some(r_u) = r_u else {
            return Err(format!(
                "{coefficients}: the lens model shrinks the image's radius more than {MAX_DISTORTION_SCALE}x \
                 (the farthest corner, {:.0} px out, would see beyond {:.0} px of the pinhole image)",
                px(r_d),
                px(r_max)
            ));
        };
        // The corner first (the clearest message), then every radius inside it.
        for r in std::iter::once(r_u).chain((1..STEPS).map(|i| r_u * i as f64 / STEPS as f64)) {
            let scale = dist.radial_radius(r) / r;
            if !in_scale(scale) {
                return Err(format!(
                    "{coefficients}: the lens model scales the radius {:.1} px from the principal point by {} \
                     (it would see {:.2} px of the pinhole image; a lens scales radii by at most \
                     {MAX_DISTORTION_SCALE}x either way)",
                    px(dist.radial_radius(r)),
                    times(scale),
                    px(r)
                ));
            }
        }
    }
    // The whole model (tangential terms too) on a grid of pixels.
    let n = DISTORTION_CHECK_SAMPLES;
    for j in 0..=n {
        for i in 0..=n {
            let pixel = DVec2::new(w * i as f64 / n as f64, h * j as f64 / n as f64);
            let nd = normalized(pixel);
            let at = format!("pixel ({:.0}, {:.0})", pixel.x, pixel.y);
            let Some(p) = dist.undistort(nd) else {
                return Err(format!("{coefficients}: the lens model cannot be inverted at {at}"));
            };
            let jac = dist.jacobian(p);
            if !(jac[0][0] * jac[1][1] - jac[0][1] * jac[1][0] > 0.0) {
                return Err(format!("{coefficients}: the lens model folds over at {at} (not invertible)"));
            }
            if p.length() > 1e-6 {
                let scale = nd.length() / p.length();
                if !in_scale(scale) {
                    return Err(format!(
                        "{coefficients}: the lens model scales the radius at {at} by {} (a lens scales radii \
                         by at most {MAX_DISTORTION_SCALE}x either way)",
                        times(scale)
                    ));
                }
            }
        }
    }
    Ok(())
}

/// An OpenCV pinhole camera: intrinsics `K`, distortion, and the `camera_from_world` pose.
///
/// Serialises with the interchange schema's keys: `width`, `height`, `K`, `R`, `t`, `dist`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PinholeCamera {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Intrinsic matrix `[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`, rows.
    #[serde(rename = "K")]
    pub k: [[f64; 3]; 3],
    /// Rotation of `camera_from_world`, rows.
    #[serde(rename = "R")]
    pub r: [[f64; 3]; 3],
    /// Translation of `camera_from_world`.
    pub t: [f64; 3],
    /// Distortion `[k1, k2, p1, p2, k3]`.
    #[serde(default)]
    pub dist: Distortion,
}

impl PinholeCamera {
    /// A camera at `eye` looking at `target`, world `up` appearing up in the image (−y_cam).
    pub fn look_at(width: u32, height: u32, fx: f64, eye: DVec3, target: DVec3, up: DVec3) -> Self {
        let z = (target - eye).normalize();
        let x = z.cross(up).normalize();
        let y = z.cross(x);
        let r = DMat3::from_cols(x, y, z).transpose();
        let t = -(r * eye);
        Self {
            width,
            height,
            k: [
                [fx, 0.0, (width as f64 - 1.0) / 2.0],
                [0.0, fx, (height as f64 - 1.0) / 2.0],
                [0.0, 0.0, 1.0],
            ],
            r: r.transpose().to_cols_array_2d(),
            t: t.to_array(),
            dist: Distortion::default(),
        }
    }

    /// The same view at `width` × `height` pixels: K scaled per axis, the field of view kept
    /// (pixel centres stay centres: c' = (c + ½)·s − ½).
    pub fn rescaled(&self, width: u32, height: u32) -> Self {
        let (sx, sy) = (width as f64 / self.width as f64, height as f64 / self.height as f64);
        let mut c = self.clone();
        c.k[0][0] *= sx;
        c.k[0][1] *= sx;
        c.k[1][1] *= sy;
        c.k[0][2] = (c.k[0][2] + 0.5) * sx - 0.5;
        c.k[1][2] = (c.k[1][2] + 0.5) * sy - 0.5;
        c.width = width;
        c.height = height;
        c
    }

    /// Focal lengths (fx, fy) in pixels.
    pub fn focal(&self) -> DVec2 {
        DVec2::new(self.k[0][0], self.k[1][1])
    }

    /// Principal point (cx, cy) in pixels.
    pub fn principal_point(&self) -> DVec2 {
        DVec2::new(self.k[0][2], self.k[1][2])
    }

    /// Skew `K[0][1]`.
    pub fn skew(&self) -> f64 {
        self.k[0][1]
    }

    /// The rotation part of `camera_from_world`.
    pub fn camera_from_world_rotation(&self) -> DMat3 {
        DMat3::from_cols_array_2d(&self.r).transpose()
    }

    /// The translation part of `camera_from_world`.
    pub fn camera_from_world_translation(&self) -> DVec3 {
        DVec3::from_array(self.t)
    }

    /// Camera centre in world coordinates, `−Rᵀ t`.
    pub fn center_world(&self) -> DVec3 {
        -(self.camera_from_world_rotation().transpose() * self.camera_from_world_translation())
    }

    /// A world point in camera coordinates.
    pub fn camera_from_world(&self, p_world: DVec3) -> DVec3 {
        self.camera_from_world_rotation() * p_world + self.camera_from_world_translation()
    }

    /// A camera-frame direction in world coordinates.
    pub fn world_from_camera_dir(&self, d_cam: DVec3) -> DVec3 {
        self.camera_from_world_rotation().transpose() * d_cam
    }

    /// Normalised image coordinates to pixels (no distortion).
    pub fn pixel_from_normalized(&self, n: DVec2) -> DVec2 {
        DVec2::new(self.k[0][0] * n.x + self.k[0][1] * n.y + self.k[0][2], self.k[1][1] * n.y + self.k[1][2])
    }

    /// Pixels to normalised image coordinates (no distortion).
    pub fn normalized_from_pixel(&self, px: DVec2) -> DVec2 {
        let y = (px.y - self.k[1][2]) / self.k[1][1];
        let x = (px.x - self.k[0][2] - self.k[0][1] * y) / self.k[0][0];
        DVec2::new(x, y)
    }

    /// Projects a world point to pixels with distortion, as OpenCV's `projectPoints`.
    /// `None` for points at or behind the camera plane.
    pub fn project(&self, p_world: DVec3) -> Option<DVec2> {
        let pc = self.camera_from_world(p_world);
        if pc.z <= 0.0 {
            return None;
        }
        let n = DVec2::new(pc.x / pc.z, pc.y / pc.z);
        Some(self.pixel_from_normalized(self.dist.distort(n)))
    }

    /// Projects a world point with the ideal pinhole (distortion ignored).
    pub fn project_pinhole(&self, p_world: DVec3) -> Option<DVec2> {
        let pc = self.camera_from_world(p_world);
        (pc.z > 0.0).then(|| self.pixel_from_normalized(DVec2::new(pc.x / pc.z, pc.y / pc.z)))
    }

    /// World-space ray direction (unit) through continuous pixel coordinates of the ideal
    /// pinhole image (pixel centres at integers).
    pub fn ray_direction_world(&self, px: DVec2) -> DVec3 {
        let n = self.normalized_from_pixel(px);
        self.world_from_camera_dir(DVec3::new(n.x, n.y, 1.0)).normalize()
    }

    /// Checks that `R` is a rotation, the intrinsics are finite and positive, and the
    /// distortion is monotonic and invertible over the image ([`Intrinsics::check_distortion`]).
    pub fn validate(&self) -> Result<(), String> {
        if self.width == 0 || self.height == 0 {
            return Err(format!("image size {}x{} is empty", self.width, self.height));
        }
        let finite = self.k.iter().flatten().chain(self.r.iter().flatten()).chain(self.t.iter());
        if finite.clone().any(|v| !v.is_finite()) || self.dist.0.iter().any(|v| !v.is_finite()) {
            return Err("K, R, t and dist must be finite numbers".into());
        }
        if self.k[0][0] <= 0.0 || self.k[1][1] <= 0.0 {
            return Err(format!("focal lengths must be positive (fx {}, fy {})", self.k[0][0], self.k[1][1]));
        }
        if self.k[1][0] != 0.0 || self.k[2] != [0.0, 0.0, 1.0] {
            return Err("K must be upper triangular with last row [0, 0, 1]".into());
        }
        let r = self.camera_from_world_rotation();
        let det = r.determinant();
        let ortho =
            (r * r.transpose() - DMat3::IDENTITY).to_cols_array().iter().map(|v| v.abs()).fold(0.0, f64::max);
        if (det - 1.0).abs() > 1e-4 || ortho > 1e-4 {
            return Err(format!("R is not a rotation (det {det:.6})"));
        }
        check_distortion(self.width, self.height, &self.k, &self.dist)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distortion_matches_hand_computed_opencv_formula() {
        // x = 0.1, y = -0.2: r2 = 0.05; radial = 1 + 0.05 k1 + 0.0025 k2 + 0.000125 k3.
        let d = Distortion([-0.3, 0.1, 0.001, -0.002, 0.05]);
        let p = d.distort(DVec2::new(0.1, -0.2));
        let radial = 1.0 + 0.05 * -0.3 + 0.0025 * 0.1 + 0.000125 * 0.05;
        let x = 0.1 * radial + 2.0 * 0.001 * 0.1 * -0.2 + -0.002 * (0.05 + 2.0 * 0.01);
        let y = -0.2 * radial + 0.001 * (0.05 + 2.0 * 0.04) + 2.0 * -0.002 * 0.1 * -0.2;
        assert!((p.x - x).abs() < 1e-15 && (p.y - y).abs() < 1e-15);
    }

    #[test]
    fn undistort_inverts_distort() {
        let d = Distortion([-0.28, 0.07, 0.0012, -0.0007, 0.02]);
        for i in 0..20 {
            for j in 0..20 {
                let p = DVec2::new(-0.6 + 0.06 * i as f64, -0.45 + 0.045 * j as f64);
                let q = d.undistort(d.distort(p)).expect("converges");
                assert!((p - q).length() < 1e-10, "{p} -> {q}");
            }
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let d = Distortion([-0.28, 0.07, 0.0012, -0.0007, 0.02]);
        let p = DVec2::new(0.3, -0.2);
        let j = d.jacobian(p);
        let h = 1e-6;
        let dx = (d.distort(p + DVec2::X * h) - d.distort(p - DVec2::X * h)) / (2.0 * h);
        let dy = (d.distort(p + DVec2::Y * h) - d.distort(p - DVec2::Y * h)) / (2.0 * h);
        assert!((j[0][0] - dx.x).abs() < 1e-8 && (j[1][0] - dx.y).abs() < 1e-8);
        assert!((j[0][1] - dy.x).abs() < 1e-8 && (j[1][1] - dy.y).abs() < 1e-8);
    }

    fn lens(width: u32, height: u32, f: f64, dist: [f64; 5]) -> Intrinsics {
        let mut i =
            Intrinsics::pinhole(width, height, f, f, (width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0);
        i.dist = Distortion(dist);
        i
    }

    #[test]
    fn real_lenses_pass_the_distortion_check() {
        for dist in [
            [-0.28, 0.07, 0.0012, -0.0007, 0.02],
            [-0.3, 0.05, 0.0, 0.0, 0.0],
            [-0.25, 0.08, 0.0008, -0.0005, 0.01],
            [0.3, 0.0, 0.0, 0.0, 0.0],
            [-0.1, 0.02, 0.0, 0.0, 0.0],
        ] {
            // A 640×480 image at f = 500 (corners 0.8 out) and a wider 1920×1080 at f = 1000.
            for (w, h, f) in [(640, 480, 500.0), (1920, 1080, 1000.0)] {
                lens(w, h, f, dist).check_distortion().unwrap_or_else(|e| panic!("{dist:?} {w}x{h}: {e}"));
            }
        }
    }

    #[test]
    fn folding_and_absurd_lenses_are_refused_by_validate() {
        let cases = [
            // k1 = -5: the radius stops growing well inside the image.
            ([-5.0, 0.0, 0.0, 0.0, 0.0], "folds back"),
            // k1 = -0.5: the radius peaks at 0.54 (r = 0.82), short of the corners at 0.8.
            ([-0.5, 0.0, 0.0, 0.0, 0.0], "folds back"),
            // Monotonic but absurd: the whole image would see 0.04 pixel of the render.
            ([1e10, 0.0, 0.0, 0.0, 0.0], "scales the radius"),
            // A k3 that turns the radius back before the corner.
            ([-0.1, 0.02, 0.0, 0.0, -2.0], "folds back"),
            // Tangential terms that fold the image.
            ([0.0, 0.0, 3.0, 0.0, 0.0], "lens model"),
        ];
        for (dist, what) in cases {
            let i = lens(640, 480, 500.0, dist);
            let e = i.validate().unwrap_err();
            assert!(e.contains(what) && e.contains("dist ["), "{dist:?}: {e}");
            let cam = i.camera(DMat3::IDENTITY, DVec3::ZERO);
            assert_eq!(cam.validate().unwrap_err(), e);
        }
    }

    #[test]
    fn an_accepted_lens_inverts_over_the_whole_image() {
        // k1 = -0.5 on a narrower view (corners 0.5 out, the peak is 0.54): accepted, and
        // every pixel round-trips.
        let i = lens(640, 480, 800.0, [-0.5, 0.0, 0.0, 0.0, 0.0]);
        i.check_distortion().unwrap();
        let cam = i.camera(DMat3::IDENTITY, DVec3::ZERO);
        for (x, y) in [(0.0, 0.0), (639.0, 479.0), (320.0, 0.0), (0.0, 240.0)] {
            let n = cam.normalized_from_pixel(DVec2::new(x, y));
            let p = i.dist.undistort(n).expect("inverts");
            assert!((i.dist.distort(p) - n).length() < 1e-9);
        }
    }

    #[test]
    fn look_at_projects_target_to_principal_point() {
        let cam = PinholeCamera::look_at(
            640,
            480,
            600.0,
            DVec3::new(0.0, -4.0, 1.6),
            DVec3::new(0.0, 0.0, 0.5),
            DVec3::Z,
        );
        cam.validate().unwrap();
        let px = cam.project(DVec3::new(0.0, 0.0, 0.5)).unwrap();
        assert!((px - DVec2::new(319.5, 239.5)).length() < 1e-9);
        // World up appears up in the image (smaller row).
        let above = cam.project(DVec3::new(0.0, 0.0, 1.0)).unwrap();
        assert!(above.y < px.y);
        // Ray through a pixel hits the projected point.
        let p = DVec3::new(0.3, 0.2, 0.1);
        let d = cam.ray_direction_world(cam.project(p).unwrap());
        let to_p = (p - cam.center_world()).normalize();
        assert!((d - to_p).length() < 1e-12);
    }
}

/// A camera's intrinsics (size, K, lens distortion) without a pose: what every frame of a
/// camera path shares, what a ball photo's perspective model needs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intrinsics {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// `[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`, rows, pixels.
    #[serde(rename = "K")]
    pub k: [[f64; 3]; 3],
    /// `[k1, k2, p1, p2, k3]`.
    #[serde(default)]
    pub dist: Distortion,
}

impl Intrinsics {
    /// The intrinsics of a camera.
    pub fn of(camera: &PinholeCamera) -> Self {
        Self { width: camera.width, height: camera.height, k: camera.k, dist: camera.dist }
    }

    /// A distortion-free pinhole of focal lengths (fx, fy) and principal point (cx, cy), pixels.
    pub fn pinhole(width: u32, height: u32, fx: f64, fy: f64, cx: f64, cy: f64) -> Self {
        Self {
            width,
            height,
            k: [[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]],
            dist: Distortion::default(),
        }
    }

    /// Focal lengths (fx, fy), pixels.
    pub fn focal(&self) -> glam::DVec2 {
        glam::DVec2::new(self.k[0][0], self.k[1][1])
    }

    /// Principal point (cx, cy), pixels.
    pub fn principal_point(&self) -> glam::DVec2 {
        glam::DVec2::new(self.k[0][2], self.k[1][2])
    }

    /// A camera with these intrinsics and the pose `camera_from_world` = (r, t).
    pub fn camera(&self, r: glam::DMat3, t: glam::DVec3) -> PinholeCamera {
        PinholeCamera {
            width: self.width,
            height: self.height,
            k: self.k,
            r: r.transpose().to_cols_array_2d(),
            t: t.to_array(),
            dist: self.dist,
        }
    }

    /// Checks the intrinsics as [`PinholeCamera::validate`] does.
    pub fn validate(&self) -> Result<(), String> {
        self.camera(glam::DMat3::IDENTITY, glam::DVec3::ZERO).validate()
    }

    /// Checks that the distortion is monotonic and invertible over the image: the radial
    /// distorted radius strictly increases from the principal point out to the farthest
    /// corner's undistorted radius, no radius is scaled by more than
    /// [`MAX_DISTORTION_SCALE`] either way, and on a grid of pixels (borders included) the
    /// undistortion converges to a round trip where the model's Jacobian is positive. Part of
    /// [`Intrinsics::validate`] and [`PinholeCamera::validate`]: every camera read passes it.
    pub fn check_distortion(&self) -> Result<(), String> {
        check_distortion(self.width, self.height, &self.k, &self.dist)
    }
}
