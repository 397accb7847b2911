//! Octree carving and the surface: the start box is cut into cubes, each classified against
//! every view by its projected footprint (the disc around the projected centre that holds the
//! projected corners) and the silhouette's signed distance at the centre: *out* when the
//! footprint lies wholly outside a silhouette in some view, *in* when it lies wholly inside
//! every silhouette (and the box), else *boundary*, split in eight down to the finest level.
//! Marching cubes then runs on the finest boundary cells over the hull's field: the least,
//! over the views and the box, of the signed distance to the silhouette outline, converted
//! from pixels to metres at the point's depth (`d_px · z / f`). Its zero is the hull's surface,
//! so the vertices sit on the silhouettes' outlines, not on cell corners.

use inlay_core::glam::{DMat3, DVec2, DVec3};
use inlay_core::PinholeCamera;
use rayon::prelude::*;
use serde::Serialize;

use crate::bounds::{cone_bounds, Aabb};
use crate::distance::SignedDistance;
use crate::march::{march, Grid};
use crate::mask::Mask;
use crate::mesh::HullMesh;
use crate::HullError;

/// The finest resolutions accepted (cells along the box's longest side).
pub const RESOLUTION_RANGE: std::ops::RangeInclusive<usize> = 8..=1024;

/// The default resolution.
pub const DEFAULT_RESOLUTION: usize = 128;

/// One calibrated view and the object's silhouette in it.
#[derive(Clone, Debug)]
pub struct View {
    /// A name for messages and the report (the photo's file name).
    pub name: String,
    /// The camera (intrinsics, distortion, pose).
    pub camera: PinholeCamera,
    /// The silhouette, the camera's size.
    pub mask: Mask,
}

/// How the hull is carved.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HullParams {
    /// Cells along the start box's longest side at the finest level.
    pub resolution: usize,
    /// The start box; `None`: the silhouette cones' intersection with Z ≥ 0.
    pub bounds: Option<Aabb>,
}

impl Default for HullParams {
    fn default() -> Self {
        Self { resolution: DEFAULT_RESOLUTION, bounds: None }
    }
}

/// The cells of one octree level.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct LevelCount {
    /// Cell side (m).
    pub cell_m: f64,
    /// Cells classified out, in and boundary.
    pub out: usize,
    /// Cells wholly inside.
    pub inside: usize,
    /// Cells on the boundary (split, or marched at the finest level).
    pub boundary: usize,
}

/// A carved visual hull.
#[derive(Clone, Debug)]
pub struct Hull {
    /// The surface (closed, outward normals).
    pub mesh: HullMesh,
    /// The box carving started from.
    pub start_box: Aabb,
    /// Whether the box was the cones' intersection (true) or given.
    pub box_from_cones: bool,
    /// The finest cell's side (m).
    pub cell_m: f64,
    /// The octree's levels, coarse to fine.
    pub levels: Vec<LevelCount>,
}

/// A view prepared for carving.
struct Prepared {
    cam: PinholeCamera,
    r: DMat3,
    t: DVec3,
    focal: f64,
    sdt: SignedDistance,
    /// Whether the lens distorts (footprints beyond the image grown by half its size are then
    /// not trusted).
    distorted: bool,
    /// Beyond this normalised radius (1.25 × the image corners') the distortion polynomial is
    /// not used (it may fold far outside the image): points project as through a pinhole, far
    /// outside the image.
    lens_radius: f64,
}

impl Prepared {
    fn project(&self, p: DVec3) -> Option<(DVec2, f64)> {
        let pc = self.r * p + self.t;
        if pc.z <= 1e-9 {
            return None;
        }
        let n = DVec2::new(pc.x / pc.z, pc.y / pc.z);
        let n = if self.distorted && n.length() <= self.lens_radius { self.cam.dist.distort(n) } else { n };
        Some((self.cam.pixel_from_normalized(n), pc.z))
    }

    fn trusted(&self, px: DVec2) -> bool {
        if !self.distorted {
            return true;
        }
        let (w, h) = (self.cam.width as f64, self.cam.height as f64);
        px.x > -0.5 * w && px.x < 1.5 * w && px.y > -0.5 * h && px.y < 1.5 * h
    }

    /// A radius (px) about the projected centre that holds the projection of the cell
    /// `[a, b]` (centre `c`, half-diagonal `hd`); `None` when it cannot be bounded (the cell
    /// reaches behind the camera, or, with a distorting lens, beyond the trusted region).
    /// Pinhole: a point at offset δ from the centre moves by `f·|δ − n·δz| / (z + δz)`
    /// ≤ `f·|δ|·(1 + |n|) / (z − |δ|)` (n: the centre's normalised coordinates).
    fn footprint_radius(&self, c: DVec3, a: DVec3, b: DVec3, hd: f64) -> Option<f64> {
        if !self.distorted {
            let pc = self.r * c + self.t;
            if pc.z <= 1.001 * hd {
                return None;
            }
            let n = DVec2::new(pc.x / pc.z, pc.y / pc.z).length();
            let f = self.cam.k[0][0].max(self.cam.k[1][1]) + self.cam.k[0][1].abs();
            return Some(f * hd * (1.0 + n) / (pc.z - hd));
        }
        // With distortion: the farthest of the projected corners.
        let (pc, _) = self.project(c)?;
        if !self.trusted(pc) {
            return None;
        }
        let mut radius: f64 = 0.0;
        for o in 0..8 {
            let p = DVec3::new([a.x, b.x][o & 1], [a.y, b.y][o >> 1 & 1], [a.z, b.z][o >> 2 & 1]);
            let (q, _) = self.project(p).filter(|(q, _)| self.trusted(*q))?;
            radius = radius.max(q.distance(pc));
        }
        Some(radius)
    }

    /// The signed distance (m, approximately) of `p` to this view's silhouette cone.
    fn field(&self, p: DVec3) -> f64 {
        match self.project(p) {
            Some((px, z)) => self.sdt.sample(px) * z / self.focal,
            None => -1.0,
        }
    }
}

/// 1.25 × the largest undistorted normalised radius of the image's corners.
fn lens_radius(cam: &PinholeCamera) -> f64 {
    let (w, h) = (cam.width as f64 - 0.5, cam.height as f64 - 0.5);
    let corners = [DVec2::new(-0.5, -0.5), DVec2::new(w, -0.5), DVec2::new(-0.5, h), DVec2::new(w, h)];
    1.25 * corners
        .iter()
        .map(|&c| {
            let d = cam.normalized_from_pixel(c);
            cam.dist.undistort(d).unwrap_or(d).length()
        })
        .fold(0.0, f64::max)
}

/// What a cell is.
#[derive(Clone, Copy, PartialEq, Debug)]
enum Class {
    Out,
    In,
    Boundary,
}

/// Checks the views and carves their visual hull.
pub fn visual_hull(views: &[View], params: &HullParams) -> Result<Hull, HullError> {
    if views.len() < 2 {
        return Err(HullError::TooFewViews(views.len()));
    }
    if !RESOLUTION_RANGE.contains(&params.resolution) {
        return Err(HullError::Invalid(format!(
            "resolution {}: must be {} to {}",
            params.resolution,
            RESOLUTION_RANGE.start(),
            RESOLUTION_RANGE.end()
        )));
    }
    for v in views {
        let (w, h) = (v.camera.width as usize, v.camera.height as usize);
        if (v.mask.width, v.mask.height) != (w, h) {
            return Err(HullError::SizeMismatch {
                view: v.name.clone(),
                what: "the mask",
                got_w: v.mask.width,
                got_h: v.mask.height,
                want_w: w,
                want_h: h,
            });
        }
        if v.mask.area() == 0 {
            return Err(HullError::EmptyMask { view: v.name.clone() });
        }
    }
    let cameras: Vec<PinholeCamera> = views.iter().map(|v| v.camera.clone()).collect();
    let masks: Vec<Mask> = views.iter().map(|v| v.mask.clone()).collect();
    let (start_box, box_from_cones) = match params.bounds {
        Some(b) => (b, false),
        None => {
            let mut b = cone_bounds(&cameras, &masks)?;
            // The cones were cut at the ground: keep the box's floor on it.
            b.min[2] = b.min[2].max(0.0);
            (b, true)
        }
    };
    let prepared: Vec<Prepared> = views
        .par_iter()
        .map(|v| Prepared {
            cam: v.camera.clone(),
            r: v.camera.camera_from_world_rotation(),
            t: v.camera.camera_from_world_translation(),
            focal: 0.5 * (v.camera.k[0][0] + v.camera.k[1][1]),
            sdt: SignedDistance::of_mask(v.mask.width, v.mask.height, &v.mask.inside),
            distorted: !v.camera.dist.is_zero(),
            lens_radius: lens_radius(&v.camera),
        })
        .collect();
    // The grid: cubic cells, one more than the box needs along each axis, centred on it, so
    // that the outermost vertices lie outside the box and the surface closes on its faces.
    let (lo, hi) = (start_box.lo(), start_box.hi());
    let extent = hi - lo;
    let h = extent.max_element() / params.resolution as f64;
    let cells: [usize; 3] = std::array::from_fn(|a| (extent[a] / h - 1e-9).ceil().max(1.0) as usize + 1);
    let n = DVec3::new(cells[0] as f64, cells[1] as f64, cells[2] as f64);
    let grid = Grid { origin: (lo + hi) * 0.5 - n * h * 0.5, h, cells };
    let depth = cells.iter().map(|&c| c.next_power_of_two().trailing_zeros()).max().unwrap_or(0) as usize;
    let field = |p: DVec3| prepared.iter().fold(start_box.inside_distance(p), |acc, v| acc.min(v.field(p)));
    // Octree, level by level (children listed in order: the result is the same at any
    // thread count).
    let mut current: Vec<[usize; 3]> = vec![[0, 0, 0]];
    let mut levels = Vec::new();
    let mut finest = Vec::new();
    let mut any_inside = false;
    for level in 0..=depth {
        let span = 1usize << (depth - level);
        let classes: Vec<Class> =
            current.par_iter().map(|c| classify(&grid, &start_box, &prepared, *c, span)).collect();
        let count = |k: Class| classes.iter().filter(|&&c| c == k).count();
        levels.push(LevelCount {
            cell_m: span as f64 * h,
            out: count(Class::Out),
            inside: count(Class::In),
            boundary: count(Class::Boundary),
        });
        any_inside |= count(Class::In) > 0;
        let boundary = current.iter().zip(&classes).filter(|(_, &k)| k == Class::Boundary).map(|(c, _)| *c);
        if level == depth {
            finest = boundary.collect();
            break;
        }
        let half = span / 2;
        current = boundary
            .flat_map(|c| {
                (0..8).filter_map(move |o| {
                    let child =
                        [c[0] + (o & 1) * half, c[1] + (o >> 1 & 1) * half, c[2] + (o >> 2 & 1) * half];
                    (0..3).all(|a| child[a] < cells[a]).then_some(child)
                })
            })
            .collect();
    }
    let mesh = march(&grid, &finest, &field);
    if mesh.triangles.is_empty() || mesh.volume() <= 0.0 {
        let why = if any_inside { " (the carved hull is empty)" } else { "" };
        return Err(HullError::NoIntersection(format!(
            "{why} inside the box {:?}..{:?}",
            start_box.min, start_box.max
        )));
    }
    Ok(Hull { mesh, start_box, box_from_cones, cell_m: h, levels })
}

/// Classifies the cell of `span` grid cells a side at grid index `c` (clipped to the grid).
fn classify(grid: &Grid, bx: &Aabb, views: &[Prepared], c: [usize; 3], span: usize) -> Class {
    let end: [usize; 3] = std::array::from_fn(|a| (c[a] + span).min(grid.cells[a]));
    let (a, b) = (grid.vertex(c), grid.vertex(end));
    let (lo, hi) = (bx.lo(), bx.hi());
    if (0..3).any(|k| b[k] < lo[k] || a[k] > hi[k]) {
        return Class::Out;
    }
    let mut all_in = (0..3).all(|k| a[k] > lo[k] && b[k] < hi[k]);
    let centre = (a + b) * 0.5;
    let half_diagonal = 0.5 * (b - a).length();
    for v in views {
        let Some(radius) = v.footprint_radius(centre, a, b, half_diagonal) else {
            all_in = false;
            continue;
        };
        let Some((pc, _)) = v.project(centre) else {
            all_in = false;
            continue;
        };
        // The signed distance at pixel centres is the distance to the other side's nearest
        // pixel centre less half a pixel: it changes by at most the distance moved plus one
        // pixel; the bilinear blend adds at most half a pixel more.
        let margin = radius + 2.0;
        let s = v.sdt.sample(pc);
        if s < -margin {
            return Class::Out;
        }
        if s <= margin {
            all_in = false;
        }
    }
    if all_in {
        Class::In
    } else {
        Class::Boundary
    }
}
