//! Registration of a known model to measured points (Besl & McKay 1992's rigid displacement,
//! as in the real-object stage of Debevec-style insertion): the model's surface is sampled by
//! area, a global start is found without a prior by FPFH features and RANSAC (Rusu et al.
//! 2009) or, for an object standing on the ground, by a search over position and yaw, and the
//! pose is refined by robust trimmed point-to-plane ICP (Chen & Medioni 1992). The result
//! carries the RMS residual, the inlier fraction and the pose's covariance; a registration
//! that does not explain the points is an error that says why (wrong units, no overlap),
//! never a silent wrong pose.
//!
//! # Conventions
//! World +Z up, metres (`shared/docs/CONVENTIONS.md`); the ground is Z = 0. Poses are
//! `world_from_model`, for a model already scaled to metres.
#![deny(missing_docs)]

pub mod cloud;
pub mod global;
pub mod icp;
pub mod kdtree;
pub mod model;
pub mod raster;
pub mod rng;

use std::path::Path;

use glam::{DMat3, DVec2, DVec3};
use inlay_core::NameTable;
use inlay_io::IoError;
use rayon::prelude::*;
use serde::Serialize;

pub use cloud::PointCloud;
pub use model::{Model, Pose, Samples};

use icp::{Dof, IcpOptions, ModelIndex};

/// The length unit of a model file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Units {
    /// Metres.
    M,
    /// Centimetres.
    Cm,
    /// Millimetres.
    Mm,
}

/// The one name table of [`Units`].
pub const UNITS_NAMES: NameTable<Units> =
    NameTable::new("unit", &[("m", Units::M), ("cm", Units::Cm), ("mm", Units::Mm)]);

impl Units {
    /// Metres per unit.
    pub fn metres(self) -> f64 {
        match self {
            Units::M => 1.0,
            Units::Cm => 0.01,
            Units::Mm => 0.001,
        }
    }
}

/// Loads every triangle of a mesh file (OBJ, PLY, glTF, through inlay_io) into one model,
/// scaled from `units` to metres.
pub fn load_model(path: &Path, units: Units) -> Result<Model, IoError> {
    let file = inlay_io::load_mesh(path)?;
    let s = units.metres();
    let mut m = Model { positions: Vec::new(), triangles: Vec::new() };
    for mesh in &file.meshes {
        let base = m.positions.len() as u32;
        m.positions
            .extend(mesh.positions.iter().map(|p| DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64) * s));
        m.triangles.extend(mesh.indices.iter().map(|t| t.map(|i| i + base)));
    }
    Ok(m)
}

/// Registration settings, validated.
#[derive(Clone, Debug)]
pub struct RegisterSettings {
    /// Only points within the model's size of this ground position (x, y in metres) count.
    pub near_xy: Option<DVec2>,
    /// The object stands on Z = 0 (its lowest point on the plane): search and refine only its
    /// position and yaw (it stays upright).
    pub resting: bool,
    /// Seed of every random choice.
    pub seed: u64,
    /// Fraction of the matched points ICP keeps (the best ones).
    pub keep: f64,
    /// Surface samples of the model.
    pub model_samples: usize,
    /// Most points ICP iterates on (an even subsample of the points near the model).
    pub icp_points: usize,
}

impl Default for RegisterSettings {
    fn default() -> Self {
        Self { near_xy: None, resting: false, seed: 0, keep: 0.9, model_samples: 40_000, icp_points: 12_000 }
    }
}

/// One model sample in this many indexes the search among starts.
const COARSE_STEP: usize = 4;

/// Fewest measured points registration accepts.
pub const MIN_POINTS: usize = 200;
/// Fewest inlier fraction of the points near the placed model for a registration to stand.
pub const MIN_INLIER_FRACTION: f64 = 0.3;

/// Largest robust σ of the residuals, as a fraction of the model's size, for a registration
/// to stand.
pub const MAX_SIGMA_OF_SIZE: f64 = 0.03;

/// Why a registration was refused.
#[derive(Debug, thiserror::Error)]
pub enum RegisterError {
    /// Not enough points to register anything.
    #[error("{0}")]
    TooFewPoints(String),
    /// The model's size does not match the points.
    #[error("{0}")]
    Units(String),
    /// The points do not show the model.
    #[error("{0}")]
    NoOverlap(String),
}

/// A registration that stands.
#[derive(Clone, Debug, Serialize)]
pub struct Registration {
    /// `world_from_model` (model in metres), row-major 4×4.
    #[serde(skip)]
    pub pose: Pose,
    /// How the start was found: `fpfh-ransac` or `resting-search`.
    pub start: &'static str,
    /// RMS point-to-plane residual of the inliers (m).
    pub rms_m: f64,
    /// Robust σ of the residuals (1.4826 · MAD, m).
    pub sigma_m: f64,
    /// Inliers over the points near the placed model (inside its bounds grown by 10 %).
    pub inlier_fraction: f64,
    /// Points within 3 σ of the model's surface.
    pub inliers: usize,
    /// Points near the placed model.
    pub points_near: usize,
    /// Points given.
    pub points_total: usize,
    /// Covariance of the pose in the world frame, order (tx, ty, tz) in m (the model origin's
    /// position), (rx, ry, rz) in rad (a small world-frame rotation): σ² (JᵀJ)⁻¹ of the
    /// Gauss–Newton normal matrix over the inliers, σ² their residual variance. It assumes
    /// independent residuals, so it is optimistic for correlated (stereo) noise.
    /// `None` when the points leave a direction unconstrained (a singular normal matrix).
    pub covariance: Option<[[f64; 6]; 6]>,
    /// σ of the translation per axis (mm).
    pub sigma_translation_mm: Option<[f64; 3]>,
    /// σ of the rotation about each world axis (deg).
    pub sigma_rotation_deg: Option<[f64; 3]>,
    /// ICP iterations of the kept hypothesis.
    pub iterations: usize,
    /// The model's size: its bounds' diagonal (m).
    pub model_size_m: f64,
    /// The points' size: the diagonal of their 1st–99th percentile bounds (m).
    pub points_size_m: f64,
    /// Wall time of each step (name, seconds), in order.
    #[serde(skip)]
    pub timings: Vec<(&'static str, f64)>,
}

impl Registration {
    /// The row-major 4×4 `world_from_model` for a model in `units` (the unit scale included),
    /// as a scene's `to_world`.
    pub fn to_world(&self, units: Units) -> [[f64; 4]; 4] {
        let s = units.metres();
        let r = self.pose.r;
        let t = self.pose.t;
        [
            [r.x_axis.x * s, r.y_axis.x * s, r.z_axis.x * s, t.x],
            [r.x_axis.y * s, r.y_axis.y * s, r.z_axis.y * s, t.y],
            [r.x_axis.z * s, r.y_axis.z * s, r.z_axis.z * s, t.z],
            [0.0, 0.0, 0.0, 1.0],
        ]
    }
}

/// The diagonal of the 1st–99th percentile bounds of points (m): their size, robust to a few
/// stray points.
pub fn robust_size(points: &[DVec3]) -> f64 {
    if points.is_empty() {
        return 0.0;
    }
    let d: Vec<f64> = (0..3)
        .into_par_iter()
        .map(|axis| {
            let mut v: Vec<f64> = points.iter().map(|p| p[axis]).collect();
            let lo = (v.len() as f64 * 0.01) as usize;
            let hi = ((v.len() as f64 * 0.99) as usize).min(v.len() - 1);
            let a = *v.select_nth_unstable_by(lo, f64::total_cmp).1;
            let b = *v.select_nth_unstable_by(hi, f64::total_cmp).1;
            b - a
        })
        .collect();
    DVec3::new(d[0], d[1], d[2]).length()
}

fn mm(v: f64) -> String {
    format!("{:.1} mm", v * 1000.0)
}

/// A size with two significant digits: 156 m, 2.1 m, 0.12 m, 0.0016 m.
fn across(v: f64) -> String {
    if !(v > 0.0 && v.is_finite()) {
        return format!("{v} m");
    }
    let decimals = (1.0 - v.log10().floor()).max(0.0) as usize;
    format!("{v:.decimals$} m")
}

/// Places `model` on `cloud`: see the crate documentation for the steps.
pub fn register(
    model: &Model,
    cloud: &PointCloud,
    s: &RegisterSettings,
) -> Result<Registration, RegisterError> {
    let mut clock = Clock::new();
    let total = cloud.points.len();
    if total < MIN_POINTS {
        return Err(RegisterError::TooFewPoints(format!(
            "too few points: {total} given, registration needs at least {MIN_POINTS}"
        )));
    }
    let size_m = model.diameter();
    let (lo, hi) = model.bounds();
    if !(size_m > 0.0 && size_m.is_finite()) || model.area() <= 0.0 {
        return Err(RegisterError::Units(
            "the model has no extent (all its triangles are degenerate)".into(),
        ));
    }
    // 1. The points that may belong to the object: near the given ground position, above the
    //    ground for a resting object.
    let plane_eps = if s.resting { ground_band(&cloud.points, hi.z - lo.z) } else { 0.0 };
    let mut sel: Vec<usize> = (0..total)
        .into_par_iter()
        .filter(|&i| {
            let p = cloud.points[i];
            s.near_xy.is_none_or(|c| (DVec2::new(p.x, p.y) - c).length() <= size_m)
                && (!s.resting || p.z > plane_eps)
        })
        .collect();
    let all_size = robust_size(&cloud.points);
    if sel.len() < MIN_POINTS {
        let where_ = match (s.near_xy, s.resting) {
            (Some(c), _) => format!("within {} of --near {:.3},{:.3}", across(size_m), c.x, c.y),
            (None, true) => "above the ground".to_string(),
            (None, false) => "".to_string(),
        };
        return Err(RegisterError::NoOverlap(format!(
            "no overlap: only {} of the {total} points lie {where_}; registration needs at least {MIN_POINTS}",
            sel.len()
        )));
    }
    let points: Vec<DVec3> = sel.iter().map(|&i| cloud.points[i]).collect();
    let normals: Option<Vec<DVec3>> = cloud.normals.as_ref().map(|ns| sel.iter().map(|&i| ns[i]).collect());
    sel.clear();
    let points_size = robust_size(&points);
    clock.lap("select");
    // 2. Units: a model much larger than all the points, or smaller than their spacing.
    let units_msg = |note: String| {
        format!(
            "the model's size ({} across{note}) does not match the points ({} across): are --units right?",
            across(size_m),
            across(points_size)
        )
    };
    if size_m > 2.0 * points_size.max(all_size.min(points_size * 4.0)) {
        return Err(RegisterError::Units(units_msg(String::new())));
    }
    // 3. The model's surface: area-weighted samples with normals (drawn while the points'
    //    spacing is measured).
    let (spacing, (samples, index, coarse)) = rayon::join(
        || median_spacing(&points),
        || {
            let samples = model.sample_surface(s.model_samples, s.seed ^ 0x5A17);
            let index = ModelIndex::new(&samples, model.area());
            // A quarter of the samples (every 4th: still area-weighted) for the searches
            // among starts, where far-off poses make every query's search ball large.
            let coarse = ModelIndex::new(
                &Samples {
                    points: samples.points.iter().step_by(COARSE_STEP).copied().collect(),
                    normals: samples.normals.iter().step_by(COARSE_STEP).copied().collect(),
                },
                model.area(),
            );
            (samples, index, coarse)
        },
    );
    if size_m < 8.0 * spacing {
        return Err(RegisterError::Units(units_msg(format!(
            ", less than 8 point spacings of {}",
            mm(spacing)
        ))));
    }
    clock.lap("spacing, samples, index");
    let min_gate = (3.0 * index.spacing).max(2.0 * spacing);
    let stride = points.len().div_ceil(s.icp_points.max(100));
    let icp_pts: Vec<DVec3> = points.iter().step_by(stride).copied().collect();
    // 4. Global start.
    let (starts, start_kind, gate0) = if s.resting {
        (resting_search(model, &coarse, &points, min_gate, s), "resting-search", size_m / 8.0)
    } else {
        let voxel = size_m / 25.0;
        (
            global_start(&samples, &points, normals.as_deref(), voxel, s, &mut clock),
            "fpfh-ransac",
            3.0 * voxel,
        )
    };
    if starts.is_empty() {
        return Err(RegisterError::NoOverlap(format!(
            "no overlap: no placement of the model matches the points{}",
            hint_units(size_m, points_size)
        )));
    }
    clock.lap("global start");
    // 5. Robust trimmed point-to-plane ICP from each start; the best explained points win.
    let opt = IcpOptions {
        max_iter: 30,
        keep: s.keep,
        gate_m: gate0,
        min_gate_m: min_gate,
        // A resting object stays upright on the plane: ICP moves it in x, y and yaw only.
        dof: if s.resting { Dof::Planar } else { Dof::Full },
        tukey: false,
    };
    let small: Vec<DVec3> = icp_pts.iter().step_by(icp_pts.len().div_ceil(3000)).copied().collect();
    let starts =
        if s.resting { starts } else { principal_restarts(&samples, &coarse, &small, &starts, &opt) };
    clock.lap("principal restarts");
    let tau = 2.0 * min_gate;
    // (The starts run in parallel; the first of the best scores wins, as in order.)
    let runs: Vec<(f64, icp::IcpResult)> = starts
        .par_iter()
        .map(|start| {
            let res = icp::icp(&coarse, &small, *start, &IcpOptions { max_iter: 20, ..opt });
            (icp::score(&coarse, &small, &res.pose, tau), res)
        })
        .collect();
    let mut best: Option<(f64, icp::IcpResult)> = None;
    for (sc, res) in runs {
        if best.as_ref().is_none_or(|b| sc > b.0) {
            best = Some((sc, res));
        }
    }
    let (_, first) = best.expect("at least one start");
    clock.lap("icp starts");
    let res = icp::icp(
        &index,
        &icp_pts,
        first.pose,
        &IcpOptions { gate_m: 2.0 * first.gate_m, tukey: true, ..opt },
    );
    clock.lap("icp");
    // A last few Tukey-weighted steps on up to 4 times as many points (the subsample's own
    // scatter is then no longer the limit).
    let polish_pts: Vec<DVec3> =
        points.iter().step_by(points.len().div_ceil(4 * s.icp_points.max(100))).copied().collect();
    let polish = if polish_pts.len() > icp_pts.len() {
        icp::icp(
            &index,
            &polish_pts,
            res.pose,
            &IcpOptions { gate_m: res.gate_m, tukey: true, max_iter: 4, ..opt },
        )
    } else {
        icp::IcpResult { iterations: 0, ..res }
    };
    let res = icp::IcpResult { iterations: first.iterations + res.iterations + polish.iterations, ..polish };
    clock.lap("polish");
    // 6. The result on every point near the object, and whether it stands.
    let fit = icp::evaluate(&index, &points, &res.pose, res.gate_m, 0.25 * index.spacing);
    clock.lap("evaluate");
    let g = res.pose.inverse();
    let margin = DVec3::splat(0.1 * size_m);
    let near = points
        .par_iter()
        .filter(|&&p| {
            let q = g.apply(p);
            q.cmpge(lo - margin).all() && q.cmple(hi + margin).all()
        })
        .count();
    let fraction = if near > 0 { (fit.inliers as f64 / near as f64).min(1.0) } else { 0.0 };
    let cover = (fit.inlier_bounds.1 - fit.inlier_bounds.0).length();
    if fit.inliers < MIN_POINTS / 2 || !(cover >= 0.3 * size_m) {
        return Err(RegisterError::NoOverlap(format!(
            "no overlap: at the best placement only {} points lie on the model, spanning {} of its {}{}",
            fit.inliers,
            across(if cover.is_finite() { cover } else { 0.0 }),
            across(size_m),
            hint_units(size_m, points_size)
        )));
    }
    if !(fit.sigma_m <= MAX_SIGMA_OF_SIZE * size_m) {
        return Err(RegisterError::NoOverlap(format!(
            "registration failed: the residuals (σ {}) are too large for a model {} across{}",
            mm(fit.sigma_m),
            across(size_m),
            hint_units(size_m, points_size)
        )));
    }
    if fraction < MIN_INLIER_FRACTION {
        return Err(RegisterError::NoOverlap(format!(
            "registration failed: only {:.0} % of the {near} points near the placed model lie on it (RMS {}){}",
            fraction * 100.0,
            mm(fit.rms_m),
            hint_units(size_m, points_size)
        )));
    }
    let cov = world_covariance(&fit.twist_cov, res.pose.r);
    clock.lap("near+covariance");
    Ok(Registration {
        pose: res.pose,
        start: start_kind,
        rms_m: fit.rms_m,
        sigma_m: fit.sigma_m,
        inlier_fraction: fraction,
        inliers: fit.inliers,
        points_near: near,
        points_total: total,
        covariance: cov.map(|c| c.0),
        sigma_translation_mm: cov.map(|c| c.1),
        sigma_rotation_deg: cov.map(|c| c.2),
        iterations: res.iterations,
        model_size_m: size_m,
        points_size_m: points_size,
        timings: clock.laps,
    })
}

/// Wall time per step.
struct Clock {
    last: std::time::Instant,
    laps: Vec<(&'static str, f64)>,
}

impl Clock {
    fn new() -> Self {
        Self { last: std::time::Instant::now(), laps: Vec::new() }
    }

    fn lap(&mut self, name: &'static str) {
        let now = std::time::Instant::now();
        self.laps.push((name, (now - self.last).as_secs_f64()));
        self.last = now;
    }
}

/// Feature matches on nearly flat or symmetric parts often give a pose that is right up to a
/// swap of the object's principal axes. So the two best starts are also tried turned by each
/// of the 24 rotations of the model's principal frame (PCA of its surface) about its centroid;
/// a short ICP on ~1500 points scores each, and the best four distinct poses go on.
fn principal_restarts(
    samples: &Samples,
    index: &ModelIndex,
    small: &[DVec3],
    starts: &[Pose],
    opt: &IcpOptions,
) -> Vec<Pose> {
    let n = samples.points.len() as f64;
    let c = samples.points.iter().copied().sum::<DVec3>() / n;
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    for p in &samples.points {
        let d = *p - c;
        let v = nalgebra::Vector3::new(d.x, d.y, d.z);
        m += v * v.transpose();
    }
    let e = m.symmetric_eigen();
    let col = |i: usize| DVec3::new(e.eigenvectors[(0, i)], e.eigenvectors[(1, i)], e.eigenvectors[(2, i)]);
    let pa = DMat3::from_cols(col(0), col(1), col(2));
    let pa = if pa.determinant() < 0.0 { DMat3::from_cols(col(0), col(1), -col(2)) } else { pa };
    // The 24 signed permutation matrices of determinant +1.
    let mut group = Vec::new();
    for perm in [[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]] {
        for signs in 0..8 {
            let mut cols = [DVec3::ZERO; 3];
            for (j, &pj) in perm.iter().enumerate() {
                let mut v = DVec3::ZERO;
                v[pj] = if signs >> j & 1 == 1 { -1.0 } else { 1.0 };
                cols[j] = v;
            }
            let q = DMat3::from_cols(cols[0], cols[1], cols[2]);
            if q.determinant() > 0.0 {
                group.push(pa * q * pa.transpose());
            }
        }
    }
    let tiny: Vec<DVec3> = small.iter().step_by(small.len().div_ceil(800)).copied().collect();
    let quick = IcpOptions { max_iter: 8, ..*opt };
    let cands: Vec<Pose> = starts
        .iter()
        .take(1)
        .flat_map(|h| group.iter().map(move |q| h.compose(&Pose::new(*q, c - *q * c))))
        .collect();
    // Successive halving (Jamieson & Talwalkar 2016): every candidate gets 3 iterations, the
    // best 8 of them the other 5.
    let tau = 2.0 * opt.min_gate_m;
    let sc = |p: &Pose| (icp::score(index, &tiny, p, tau) * 1000.0) as usize;
    let mut first: Vec<(usize, usize, icp::IcpResult)> = cands
        .par_iter()
        .enumerate()
        .map(|(k, p)| {
            let r = icp::icp(index, &tiny, *p, &IcpOptions { max_iter: 3, ..quick });
            (sc(&r.pose), k, r)
        })
        .collect();
    first.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
    first.truncate(8);
    let mut scored: Vec<(usize, usize, Pose)> = first
        .par_iter()
        .map(|&(s0, k, r)| {
            if r.converged {
                return (s0, k, r.pose);
            }
            let r = icp::icp(
                index,
                &tiny,
                r.pose,
                &IcpOptions { max_iter: quick.max_iter - 3, gate_m: r.gate_m, ..quick },
            );
            (sc(&r.pose), k, r.pose)
        })
        .collect();
    scored.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
    let mut out: Vec<Pose> = Vec::new();
    for (_, _, p) in scored.into_iter().chain(starts.iter().map(|p| (0, 0, *p))) {
        if out.iter().all(|q| {
            let (deg, dt) = q.distance(&p);
            deg > 5.0 || dt > opt.min_gate_m
        }) {
            out.push(p);
        }
        if out.len() >= 4 {
            break;
        }
    }
    out
}

/// The height below which points are taken for the ground when an object rests on it:
/// 3.5 robust σ of the heights of the points near Z = 0 (within a fifth of the object's
/// height, at least 1 cm), at least 2 mm and 5 % of the object's height.
fn ground_band(points: &[DVec3], height: f64) -> f64 {
    let band = (0.2 * height).max(0.01);
    let mut z: Vec<f64> = points.iter().filter(|p| p.z.abs() < band).map(|p| p.z.abs()).collect();
    let sigma = if z.len() >= 20 {
        let m = z.len() / 2;
        1.4826 * *z.select_nth_unstable_by(m, f64::total_cmp).1
    } else {
        0.0
    };
    (3.5 * sigma).max(0.002).max(0.05 * height)
}

/// The units hint of a failure: the sizes, when the model is off by a factor of ten or more.
fn hint_units(size_m: f64, points_size: f64) -> String {
    if size_m < 0.1 * points_size || size_m > 2.0 * points_size {
        format!(
            "; the model's size ({} across) does not match the points ({} across): are --units right?",
            across(size_m),
            across(points_size)
        )
    } else {
        String::new()
    }
}

/// The median nearest-neighbour distance of every `step`-th point (about 500 of them) among
/// all the points. Rather than a tree over all the points, one pass gathers the points that
/// fall in the cells of a grid around those ~500 (cells of side h = the bounds' largest
/// extent over ∛n, wider than the spacing of a scanned surface); a neighbour found within h
/// is then the nearest, and a query without one is answered by brute force.
fn median_spacing(points: &[DVec3]) -> f64 {
    let step = (points.len() / 500).max(1);
    let queries: Vec<usize> = (0..points.len()).step_by(step).collect();
    let (lo, hi) =
        points.iter().fold((DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)), |(a, b), &p| {
            (a.min(p), b.max(p))
        });
    let h = (hi - lo).max_element() / (points.len() as f64).cbrt();
    if !(h > 0.0 && h.is_finite()) {
        return 0.0;
    }
    // A dense grid of at most (∛n + 1)³ cells over the bounds.
    let dims = ((hi - lo) / h).floor().as_i64vec3() + 1;
    let cell = |p: DVec3| ((p - lo) / h).floor().as_i64vec3().min(dims - 1);
    let linear = |c: glam::I64Vec3| ((c.z * dims.y + c.y) * dims.x + c.x) as usize;
    let around = move |c: glam::I64Vec3| {
        (-1..=1)
            .flat_map(move |dz| {
                (-1..=1).flat_map(move |dy| (-1..=1).map(move |dx| c + glam::I64Vec3::new(dx, dy, dz)))
            })
            .filter(move |k| k.cmpge(glam::I64Vec3::ZERO).all() && k.cmplt(dims).all())
    };
    // The cells around the queries, then the points in them (in point order).
    let mut slot = vec![u32::MAX; (dims.x * dims.y * dims.z) as usize];
    let mut cells: Vec<Vec<u32>> = Vec::new();
    for &q in &queries {
        for k in around(cell(points[q])) {
            let s = &mut slot[linear(k)];
            if *s == u32::MAX {
                *s = cells.len() as u32;
                cells.push(Vec::new());
            }
        }
    }
    let hits: Vec<(u32, u32)> = points
        .par_iter()
        .enumerate()
        .filter_map(|(i, &p)| {
            let s = slot[linear(cell(p))];
            (s != u32::MAX).then_some((s, i as u32))
        })
        .collect();
    for (s, i) in hits {
        cells[s as usize].push(i);
    }
    let mut d: Vec<f64> = queries
        .par_iter()
        .map(|&qi| {
            let q = points[qi];
            // The two smallest squared distances, the query's own 0 among them.
            let two_nearest = |it: &mut dyn Iterator<Item = DVec3>| {
                let mut two = [f64::INFINITY; 2];
                for p in it {
                    let d2 = (p - q).length_squared();
                    if d2 < two[0] {
                        two = [d2, two[0]];
                    } else if d2 < two[1] {
                        two[1] = d2;
                    }
                }
                two[1]
            };
            let mut near = around(cell(q))
                .flat_map(|k| cells[slot[linear(k)] as usize].iter().map(|&i| points[i as usize]));
            let mut d2 = two_nearest(&mut near);
            if !(d2.sqrt() <= 0.999 * h) {
                d2 = two_nearest(&mut points.iter().copied());
            }
            if d2.is_finite() {
                d2.sqrt()
            } else {
                0.0
            }
        })
        .collect();
    let m = d.len() / 2;
    *d.select_nth_unstable_by(m, f64::total_cmp).1
}

/// A world-frame covariance (t, θ) with the σ of translation (mm) and rotation (deg).
type WorldCovariance = ([[f64; 6]; 6], [f64; 3], [f64; 3]);

/// The twist covariance (model frame, left perturbation of `model_from_world`) as the
/// covariance of `world_from_model` in the world frame: δt = −R v, δθ = −R ω; returned in the
/// order (t, θ) with the per-axis σ in mm and degrees.
fn world_covariance(twist: &Option<nalgebra::Matrix6<f64>>, r: DMat3) -> Option<WorldCovariance> {
    let c = twist.as_ref()?;
    let rm = nalgebra::Matrix3::from_fn(|i, j| -r.col(j)[i]);
    // a maps (ω, v) to (δt, δθ).
    let mut a = nalgebra::Matrix6::<f64>::zeros();
    a.fixed_view_mut::<3, 3>(0, 3).copy_from(&rm);
    a.fixed_view_mut::<3, 3>(3, 0).copy_from(&rm);
    let w = a * c * a.transpose();
    let mut out = [[0.0; 6]; 6];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = w[(i, j)];
        }
    }
    let st = [0, 1, 2].map(|i| w[(i, i)].max(0.0).sqrt() * 1000.0);
    let sr = [3, 4, 5].map(|i| w[(i, i)].max(0.0).sqrt().to_degrees());
    Some((out, st, sr))
}

/// FPFH + RANSAC: key points on a voxel grid (dense cells only, so isolated outliers drop
/// out), normals measured or fitted, features of radius 5 voxels, RANSAC with inliers within
/// 1.5 voxels. Returns the best distinct hypotheses.
fn global_start(
    samples: &Samples,
    points: &[DVec3],
    normals: Option<&[DVec3]>,
    voxel: f64,
    s: &RegisterSettings,
    clock: &mut Clock,
) -> Vec<Pose> {
    // Scene key points: cells holding at least 15 % of the typical (point-weighted median)
    // cell's count, at least 2.
    let (kp, kn, counts) = cloud::voxel_downsample(points, normals, voxel, 1);
    clock.lap("gs voxel");
    // The point-weighted median cell count: the count of the cell a typical point falls in.
    let mut sorted = counts.clone();
    sorted.sort_unstable();
    let half = sorted.iter().sum::<usize>() / 2;
    let mut acc = 0;
    let typical = sorted.iter().copied().find(|&c| {
        acc += c;
        acc >= half
    });
    let typical = typical.unwrap_or(1);
    let min_count = ((typical as f64 * 0.15).ceil() as usize).max(2).min(typical.max(1));
    let mut sp = Vec::new();
    let mut sn: Vec<Option<DVec3>> = Vec::new();
    for ((p, n), c) in kp.into_iter().zip(kn).zip(counts) {
        if c >= min_count {
            sp.push(p);
            sn.push(n);
        }
    }
    if sp.len() < 10 {
        return Vec::new();
    }
    let tree = kdtree::KdTree::new(&sp);
    let centroid = sp.iter().copied().sum::<DVec3>() / sp.len() as f64;
    // Fitted normals where none was measured, turned up (+Z: cameras look down on a table)
    // or, failing that, away from the points' centroid.
    let fitted = cloud::estimate_normals(&sp, &tree, 12, |p| {
        let away = p - centroid;
        DVec3::Z + away.normalize_or_zero() * 0.5
    });
    let sn: Vec<DVec3> = sn.iter().zip(&fitted).map(|(m, f)| m.unwrap_or(*f)).collect();
    clock.lap("gs normals");
    // Model key points on the same grid.
    let (mp, mn, _) = cloud::voxel_downsample(&samples.points, Some(&samples.normals), voxel, 1);
    let mn: Vec<DVec3> = mn.iter().map(|n| n.unwrap_or(DVec3::Z)).collect();
    let radius = 5.0 * voxel;
    let fm = global::fpfh(&mp, &mn, radius);
    let fs = global::fpfh(&sp, &sn, radius);
    clock.lap("gs fpfh");
    let corr = global::correspondences(&fm, &fs);
    clock.lap("gs corr");
    let hyps = global::ransac(&fm.points, &fs.points, &corr, 1.5 * voxel, 3.0 * voxel, 50_000, 0.999, s.seed);
    clock.lap("gs ransac");
    // Re-score the best hypotheses by their fitness over all key points (scene key points
    // within 1.5 voxels of a model key point), not only over the correspondences.
    let mtree = kdtree::KdTree::new(&fm.points);
    let d2 = (1.5 * voxel).powi(2);
    let mut scored: Vec<(usize, usize, Pose)> = hyps
        .iter()
        .enumerate()
        .map(|(k, h)| {
            let g = h.pose.inverse();
            let n = fs.points.iter().filter(|&&p| mtree.nearest(g.apply(p), d2).is_some()).count();
            (n, k, h.pose)
        })
        .collect();
    scored.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
    scored.into_iter().take(4).map(|h| h.2).collect()
}

/// The resting search: the model stands on Z = 0 (its lowest point on the plane) at a yaw
/// every 15° and at the points' median ground position; ICP on yaw and x, y alone from each,
/// the best four (most points within the gate) kept as starts.
fn resting_search(
    model: &Model,
    index: &ModelIndex,
    points: &[DVec3],
    min_gate: f64,
    s: &RegisterSettings,
) -> Vec<Pose> {
    let (lo, hi) = model.bounds();
    let size_m = (hi - lo).length();
    let mut xs: Vec<f64> = points.iter().map(|p| p.x).collect();
    let mut ys: Vec<f64> = points.iter().map(|p| p.y).collect();
    let m = xs.len() / 2;
    let centre = DVec2::new(
        *xs.select_nth_unstable_by(m, f64::total_cmp).1,
        *ys.select_nth_unstable_by(m, f64::total_cmp).1,
    );
    let centre = s.near_xy.map_or(centre, |c| (c + centre) * 0.5);
    let c_model = DVec3::new((lo.x + hi.x) / 2.0, (lo.y + hi.y) / 2.0, lo.z);
    let stride = points.len().div_ceil(1200);
    let sub: Vec<DVec3> = points.iter().step_by(stride).copied().collect();
    let opt = IcpOptions {
        max_iter: 10,
        keep: 0.8,
        gate_m: size_m / 4.0,
        min_gate_m: min_gate,
        dof: Dof::Planar,
        tukey: false,
    };
    let mut scored: Vec<(usize, usize, Pose)> = (0..24)
        .map(|k| {
            let r = DMat3::from_rotation_z((k as f64 * 15.0).to_radians());
            let t = DVec3::new(centre.x, centre.y, 0.0) - r * c_model;
            let res = icp::icp(index, &sub, Pose::new(r, t), &opt);
            ((icp::score(index, &sub, &res.pose, 2.0 * min_gate) * 1000.0) as usize, k, res.pose)
        })
        .collect();
    scored.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
    let mut out: Vec<Pose> = Vec::new();
    for (_, _, p) in scored {
        if out.iter().all(|q| {
            let (deg, dt) = q.distance(&p);
            deg > 5.0 || dt > min_gate
        }) {
            out.push(p);
        }
        if out.len() >= 4 {
            break;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_median_spacing_is_that_of_a_tree_search() {
        let mut rng = rng::Rng::new(9);
        // A noisy plane with a few far points, and a cloud that fills a cube.
        for cube in [false, true] {
            let pts: Vec<DVec3> = (0..20_000)
                .map(|i| {
                    let z = if cube {
                        rng.f64()
                    } else if i % 50 == 0 {
                        3.0 * rng.f64()
                    } else {
                        0.001 * rng.normal()
                    };
                    DVec3::new(rng.f64(), rng.f64(), z)
                })
                .collect();
            let tree = kdtree::KdTree::new(&pts);
            let mut nn = Vec::new();
            let mut d: Vec<f64> = pts
                .iter()
                .step_by(40)
                .map(|&p| {
                    tree.knn(p, 2, &mut nn);
                    nn[1].0.sqrt()
                })
                .collect();
            let m = d.len() / 2;
            let want = *d.select_nth_unstable_by(m, f64::total_cmp).1;
            assert_eq!(median_spacing(&pts), want, "cube {cube}");
        }
    }
}
