//! Reprojection of a rendered frame's layers into another frame's camera (reverse
//! reprojection, Nehab et al. 2007, "Accelerating Real-Time Shading with Reverse Reprojection
//! Caching"): each pixel of the target looks up where its surface point lies in the source
//! frame and takes the source's pixels there, bilinearly, from those that saw the same
//! surface. A pixel whose surface the source did not see (a disocclusion), saw at a
//! discontinuity, or may not be reused has no footprint and must be rendered.

use inlay_core::glam::{DMat3, DVec3, Vec3};
use inlay_core::{Image, PinholeCamera};
use rayon::prelude::*;

/// A frame's surfaces as its camera saw them at the middle of the exposure.
#[derive(Clone, Copy, Debug)]
pub struct SurfaceView<'a> {
    /// The camera the positions project through (ideal pinhole).
    pub camera: &'a PinholeCamera,
    /// Per pixel: the world position of the surface at the pixel's centre, or for a pixel
    /// that sees the environment the unit direction of its ray.
    pub position: &'a [Vec3],
    /// Per pixel: the surface's normal facing the camera, zero for the environment.
    pub normal: &'a [Vec3],
}

impl SurfaceView<'_> {
    fn width(&self) -> usize {
        self.camera.width as usize
    }

    fn height(&self) -> usize {
        self.camera.height as usize
    }

    fn hit(&self, i: usize) -> bool {
        self.normal[i] != Vec3::ZERO
    }

    /// The camera centre and the smaller focal length, for [`Self::footprint`].
    fn optics(&self) -> (DVec3, f64) {
        (self.camera.center_world(), self.camera.focal().x.min(self.camera.focal().y))
    }

    /// World length of a pixel's side at surface point `i` (its distance over the focal
    /// length), the camera's `optics` given.
    fn footprint(&self, i: usize, (c, f): (DVec3, f64)) -> f64 {
        (self.position[i].as_dvec3() - c).length() / f
    }

    /// Whether surface point `q` lies on pixel `i`'s surface: within `tol` of its tangent
    /// plane with a normal within ~37°, or both the environment.
    fn same_surface(&self, i: usize, q: Vec3, nq: Vec3, tol: f64) -> bool {
        match (self.hit(i), nq != Vec3::ZERO) {
            (false, false) => true,
            (true, true) => {
                let n = self.normal[i].as_dvec3();
                n.dot(nq.as_dvec3()) > 0.8 && n.dot(q.as_dvec3() - self.position[i].as_dvec3()).abs() <= tol
            }
            _ => false,
        }
    }
}

/// Pixels tolerated off a surface's tangent plane, in pixel footprints.
const PLANE_TOLERANCE_PX: f64 = 2.0;

/// Pixels whose 3×3 neighbourhood holds another surface (an edge, a crease, the rim of the
/// environment): their value mixes surfaces over the pixel, which another view mixes
/// differently.
pub fn discontinuities(view: &SurfaceView) -> Vec<bool> {
    let (w, h) = (view.width(), view.height());
    let (c, f) = view.optics();
    let (c, f) = (c.as_vec3(), f as f32);
    (0..w * h)
        .into_par_iter()
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let (pi, ni) = (view.position[i], view.normal[i]);
            let hit = ni != Vec3::ZERO;
            let tol = PLANE_TOLERANCE_PX as f32 * (pi - c).length() / f;
            (y.saturating_sub(1)..(y + 2).min(h)).any(|yy| {
                (x.saturating_sub(1)..(x + 2).min(w)).any(|xx| {
                    let j = yy * w + xx;
                    let nj = view.normal[j];
                    match (hit, nj != Vec3::ZERO) {
                        (false, false) => false,
                        (true, true) => ni.dot(nj) <= 0.8 || ni.dot(view.position[j] - pi).abs() > tol,
                        _ => true,
                    }
                })
            })
        })
        .collect()
}

/// Where a target pixel's value lies in the source: up to four source pixels and their
/// weights (summing to one).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Footprint {
    /// Source pixel indices (row-major).
    pub pixels: [u32; 4],
    /// Their weights; unused entries weigh zero.
    pub weights: [f32; 4],
}

impl Footprint {
    /// The footprint's value in a source image.
    pub fn sample<T>(&self, img: &Image<T>) -> T
    where
        T: Copy + std::ops::Mul<f32, Output = T> + std::ops::Add<Output = T>,
    {
        let mut v = img.data[self.pixels[0] as usize] * self.weights[0];
        for k in 1..4 {
            v = v + img.data[self.pixels[k] as usize] * self.weights[k];
        }
        v
    }
}

/// Least share of the bilinear weight that must come from source pixels on the same surface.
const MIN_ACCEPTED_WEIGHT: f32 = 0.5;

/// The reprojection of a target view's pixels into a source view (its pixels' footprints,
/// [`Reprojection::footprint`]), the source's projection taken apart once.
pub struct Reprojection<'a> {
    target: &'a SurfaceView<'a>,
    source: &'a SurfaceView<'a>,
    usable: &'a [bool],
    /// The source's camera_from_world rotation and translation.
    source_r: DMat3,
    source_t: DVec3,
    /// The source's intrinsics.
    k: [[f64; 3]; 3],
    target_optics: (DVec3, f64),
    source_optics: (DVec3, f64),
}

impl<'a> Reprojection<'a> {
    /// The reprojection of `target`'s pixels into `source`, which may lend the pixels `usable`
    /// selects.
    pub fn new(target: &'a SurfaceView<'a>, source: &'a SurfaceView<'a>, usable: &'a [bool]) -> Self {
        Self {
            target,
            source,
            usable,
            source_r: source.camera.camera_from_world_rotation(),
            source_t: source.camera.camera_from_world_translation(),
            k: source.camera.k,
            target_optics: target.optics(),
            source_optics: source.optics(),
        }
    }

    /// Pixel coordinates of a camera-frame point or direction, in front of the camera.
    #[inline]
    fn pixel(&self, d: DVec3) -> Option<(f64, f64)> {
        let k = &self.k;
        (d.z > 0.0).then(|| {
            let (nx, ny) = (d.x / d.z, d.y / d.z);
            (k[0][0] * nx + k[0][1] * ny + k[0][2], k[1][1] * ny + k[1][2])
        })
    }

    /// Target pixel `i`'s footprint: the bilinear neighbours of its surface point's projection
    /// that saw the same surface (within [`PLANE_TOLERANCE_PX`] footprints of its tangent
    /// plane) and are usable, renormalised, or `None` when fewer than half the weight did (the
    /// point was hidden, outside the source's image, or seen only at unusable pixels).
    /// Environment pixels reproject by direction.
    pub fn footprint(&self, i: usize) -> Option<Footprint> {
        let (target, source) = (self.target, self.source);
        let (sw, sh) = (source.width(), source.height());
        let p = target.position[i].as_dvec3();
        // A direction reprojects by the rotation alone (translation does not matter).
        let (qx, qy) = if target.hit(i) {
            self.pixel(self.source_r * p + self.source_t)?
        } else {
            self.pixel(self.source_r * p)?
        };
        if !(qx >= 0.0 && qy >= 0.0 && qx <= (sw - 1) as f64 && qy <= (sh - 1) as f64) {
            return None;
        }
        let (x0, y0) = ((qx.floor() as usize).min(sw - 1), (qy.floor() as usize).min(sh - 1));
        let (x1, y1) = ((x0 + 1).min(sw - 1), (y0 + 1).min(sh - 1));
        let (fx, fy) = ((qx - x0 as f64) as f32, (qy - y0 as f64) as f32);
        let corners = [
            (y0 * sw + x0, (1.0 - fx) * (1.0 - fy)),
            (y0 * sw + x1, fx * (1.0 - fy)),
            (y1 * sw + x0, (1.0 - fx) * fy),
            (y1 * sw + x1, fx * fy),
        ];
        let tol = if target.hit(i) {
            let (sc, sf) = self.source_optics;
            PLANE_TOLERANCE_PX * target.footprint(i, self.target_optics).max((p - sc).length() / sf)
        } else {
            0.0
        };
        let mut fp = Footprint { pixels: [corners[0].0 as u32; 4], weights: [0.0; 4] };
        let mut sum = 0.0;
        for (k, &(j, wgt)) in corners.iter().enumerate() {
            fp.pixels[k] = j as u32;
            if wgt > 0.0
                && self.usable[j]
                && target.same_surface(i, source.position[j], source.normal[j], tol)
            {
                fp.weights[k] = wgt;
                sum += wgt;
            }
        }
        if sum < MIN_ACCEPTED_WEIGHT {
            return None;
        }
        fp.weights.iter_mut().for_each(|v| *v /= sum);
        Some(fp)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use inlay_core::glam::{DVec2, DVec3};

    /// The first hit of the ray `c + t·d` in a table (Z = 0) with a block (a 0.2 m cube at
    /// the origin) on it: distance and normal (facing the ray), known exactly.
    fn first_hit(c: DVec3, d: DVec3) -> Option<(f64, DVec3)> {
        // Slab test against the block [-0.1, 0.1]² × [0, 0.2].
        let (lo, hi) = (DVec3::new(-0.1, -0.1, 0.0), DVec3::new(0.1, 0.1, 0.2));
        let (mut t0, mut t1, mut axis) = (0.0f64, f64::INFINITY, 0);
        for a in 0..3 {
            let (ta, tb) = ((lo[a] - c[a]) / d[a], (hi[a] - c[a]) / d[a]);
            let (near, far) = (ta.min(tb), ta.max(tb));
            if near > t0 {
                t0 = near;
                axis = a;
            }
            t1 = t1.min(far);
        }
        let block = (t0 <= t1).then_some(t0);
        let ground = (d.z < 0.0).then(|| -c.z / d.z);
        match (block, ground) {
            (Some(t), _) if ground.is_none_or(|g| t <= g) => {
                let mut n = DVec3::ZERO;
                n[axis] = -d[axis].signum();
                Some((t, n))
            }
            (_, Some(t)) => Some((t, DVec3::Z)),
            _ => None,
        }
    }

    /// Positions and normals through `camera`'s pixel centres.
    fn cast(camera: &PinholeCamera) -> (Vec<Vec3>, Vec<Vec3>) {
        let (w, h) = (camera.width as usize, camera.height as usize);
        let c = camera.center_world();
        (0..w * h)
            .map(|i| {
                let d = camera.ray_direction_world(DVec2::new((i % w) as f64, (i / w) as f64));
                match first_hit(c, d) {
                    Some((t, n)) => ((c + d * t).as_vec3(), n.as_vec3()),
                    None => (d.as_vec3(), Vec3::ZERO),
                }
            })
            .unzip()
    }

    fn camera(azimuth_deg: f64) -> PinholeCamera {
        let a = azimuth_deg.to_radians();
        let eye = DVec3::new(1.2 * a.cos(), 1.2 * a.sin(), 0.7);
        PinholeCamera::look_at(120, 90, 110.0, eye, DVec3::new(0.0, 0.0, 0.05), DVec3::Z)
    }

    /// Reprojected positions land on the target's own surface points; points the block hides
    /// from the source, and the block's edges, have no footprint.
    #[test]
    fn footprints_find_the_same_surface_and_refuse_disocclusions() {
        let (ct, cs) = (camera(-90.0), camera(-70.0));
        let (pt, nt) = cast(&ct);
        let (ps, ns) = cast(&cs);
        let target = SurfaceView { camera: &ct, position: &pt, normal: &nt };
        let source = SurfaceView { camera: &cs, position: &ps, normal: &ns };
        let usable: Vec<bool> = discontinuities(&source).iter().map(|d| !d).collect();
        let r = Reprojection::new(&target, &source, &usable);
        let fps: Vec<Option<Footprint>> = (0..pt.len()).map(|i| r.footprint(i)).collect();
        let img = Image { width: 120, height: 90, data: ps.clone() };
        let (mut found, mut hidden, mut wrong) = (0, 0, 0);
        for (i, fp) in fps.iter().enumerate() {
            let p = pt[i].as_dvec3();
            // Seen from the source: its ray towards the point meets nothing before it.
            let visible_in_source = {
                let c = cs.center_world();
                let dist = (p - c).length();
                first_hit(c, (p - c) / dist).is_some_and(|(t, _)| t >= dist * (1.0 - 1e-6))
                    && cs
                        .project_pinhole(p)
                        .is_some_and(|q| q.x >= 0.0 && q.y >= 0.0 && q.x <= 119.0 && q.y <= 89.0)
            };
            match fp {
                Some(fp) if nt[i] != Vec3::ZERO => {
                    found += 1;
                    // The footprint's position is the target's point, within a source pixel
                    // (bilinear interpolation, renormalised at edges).
                    let q = fp.sample(&img).as_dvec3();
                    let err = match (cs.project_pinhole(q), cs.project_pinhole(p)) {
                        (Some(a), Some(b)) => (a - b).length(),
                        _ => f64::INFINITY,
                    };
                    if err > 1.0 || !visible_in_source {
                        wrong += 1;
                    }
                }
                None if nt[i] != Vec3::ZERO && !visible_in_source => hidden += 1,
                _ => {}
            }
        }
        assert!(found > 6000, "footprints found {found}");
        assert!(hidden > 50, "disoccluded pixels refused {hidden}");
        assert_eq!(wrong, 0, "footprints off their surface");
        // The block's edges in the target are discontinuities.
        let edges = discontinuities(&target).iter().filter(|&&d| d).count();
        assert!((100..2000).contains(&edges), "edge pixels {edges}");
    }
}
