//! The environment light: a lat-long radiance map (CONVENTIONS.md) looked up bilinearly, turned
//! about +Z and scaled, importance-sampled by a piecewise-constant 2-D distribution over its
//! bilinear patches that includes the sin θ of the mapping (and, for upward-facing surfaces,
//! the cosine to +Z; for surfaces facing elsewhere, a bound on the cosine per cell of a coarse
//! grid); or a constant radiance sampled uniformly over the sphere.

use std::f32::consts::PI;
use std::sync::Arc;

use glam::{Vec2, Vec3};
use inlay_core::latlong::{direction_from_st, map_from_world, st_from_direction, world_from_map};
use inlay_core::{Image, Rgb};

use crate::mem::{huge_page_copy, prefetch};
use crate::sampling::{uniform_sphere, UNIFORM_SPHERE_PDF};

/// A sampled direction towards the environment.
#[derive(Clone, Copy, Debug)]
pub struct EnvSample {
    /// World direction (unit).
    pub dir: Vec3,
    /// Radiance arriving from it.
    pub radiance: Vec3,
    /// Density in solid angle.
    pub pdf: f32,
}

/// The distant light at infinity.
#[derive(Clone, Debug)]
pub enum EnvLight {
    /// A lat-long map (shared: the two scenes of a differential render use one).
    Map(Arc<MapLight>),
    /// Constant radiance.
    Constant(Vec3),
}

/// A lat-long map with its sampling distribution.
///
/// The map is sampled in proportion to its bilinear interpolant (as Mitsuba's `envmap`
/// does), so that radiance / density is nearly constant even across a sun a few texels wide:
/// a patch between four texel centres is chosen with probability ∝ its mean weight (the
/// RGB norm, see [`sampling_weight`]) × its
/// (s, q) area × sin θ at its centre, then a point inside it from the bilinear density
/// (marginal in q, conditional in s, each linear; PBR 4th ed. §A.5.3).
#[derive(Clone, Debug)]
pub struct MapLight {
    /// The map's texels (row-major, in memory backed by huge pages where the OS offers them:
    /// lookups are random over a map of up to ~100 MB, where 4 KiB pages cost a TLB miss each).
    texels: Vec<Rgb>,
    /// True when the texels outgrow a core's L2 cache (4 MiB here): then lookups are
    /// prefetched.
    large: bool,
    width: usize,
    height: usize,
    /// Sampling weights on the sampling grid (the map's own texels', or box-downsampled for
    /// wide maps).
    grid_weight: Vec<f32>,
    /// Size of the sampling grid.
    grid_w: usize,
    grid_h: usize,
    scale: f32,
    cos_rot: f32,
    sin_rot: f32,
    /// Conditional CDFs of the H + 1 patch rows (half-height rows at the poles), W + 1 values
    /// each, in one flat array.
    row_cdf: Vec<f32>,
    /// Guide tables (Chen & Asau 1974), W buckets per row: `guide[b]` is the cell where
    /// u = b / W falls, so finding a cell is a lookup plus a short forward scan — monotone in
    /// u (stratification survives) and without the dozen dependent loads of a binary search.
    guide: Vec<u32>,
    /// The choice of patch row for directions over the whole sphere, by weight.
    sphere: Marginal,
    /// The choice of patch row for an upward-facing surface, by weight × cos θ.
    up: Marginal,
    /// Distributions for surfaces facing other directions (see [`MapLight::sample_facing`]).
    facing: Facing,
    /// Mean luminance over the sphere (texel centres at q = (y + ½) / H, weighted by sin θ).
    mean_luminance: f32,
}

/// A distribution over the patch rows of a [`MapLight`]: row `j` is chosen with probability
/// ∝ Σ patch means × its (s, q) area × `row_factor[j]`, then a point in it from the row's
/// bilinear density, so the density in (s, q) is the bilinear weight × `row_factor[j]` / total.
#[derive(Clone, Debug)]
struct Marginal {
    /// CDF over patch rows (H + 2 values).
    cdf: Vec<f32>,
    /// Guide table of `cdf`, H + 1 buckets.
    guide: Vec<u32>,
    /// The factor of each patch row's density (sin θ at its centre for the sphere).
    row_factor: Vec<f32>,
    /// 1 / the sum of all patch weights (0 for a black map).
    inv_total: f32,
}

impl Marginal {
    /// The marginal of rows whose weight sums are `row_weight` (Σ patch means × dq / W)
    /// weighted by `row_factor`.
    fn new(row_weight: &[f32], row_factor: Vec<f32>) -> Self {
        let weights: Vec<f32> = row_weight.iter().zip(&row_factor).map(|(l, f)| l * f).collect();
        let mut cdf = Vec::with_capacity(weights.len() + 1);
        let total = build_cdf(&weights, &mut cdf);
        let mut guide = Vec::with_capacity(weights.len());
        build_guide(&cdf, weights.len(), &mut guide);
        Self { cdf, guide, row_factor, inv_total: if total > 0.0 { (1.0 / total) as f32 } else { 0.0 } }
    }
}

/// Cube-map cells per face edge of the normal directions [`Facing`] keeps a distribution for
/// (6 · 8² = 384 directions, each within 7.1° of the normals it serves).
const FACING_FACE_CELLS: usize = 8;
/// The coarse grid (columns × rows of cells of patches) whose cells [`Facing`] weights.
const FACING_COLS: usize = 32;
const FACING_ROWS: usize = 16;

/// Distributions over the map for surfaces facing a given way: the map's own distribution
/// restricted to the cells of a coarse grid over its patches, each cell reweighted by a bound
/// on the cosine that a normal of one cube-map cell of directions makes with it — the most that
/// cos(ω, n) reaches over ω in the cell and n in the cube cell — so that directions well below
/// a normal's horizon are not drawn, and none above it is left out. (A tabulated form of
/// product sampling with the cosine, cf. Clarberg et al. 2005; the cells' own densities are the
/// map's, so a density is the map's times one ratio per cell.)
#[derive(Clone, Debug)]
struct Facing {
    /// Coarse grid size.
    cols: usize,
    rows: usize,
    /// The first patch column of each grid column (`cols` + 1 bounds).
    col_start: Vec<u32>,
    /// The first patch row of each grid row (`rows` + 1 bounds).
    row_start: Vec<u32>,
    /// Grid column of each patch column, grid row of each patch row.
    col_cell: Vec<u16>,
    row_cell: Vec<u16>,
    /// Per grid column, per grid row: the CDF over the cell's patch rows of their weight in
    /// the cell (entries from `c · (H + 1 + rows) + row_start[r] + r`).
    cell_rows: Vec<f32>,
    /// Per normal direction: the CDF over the grid's rows (`rows` + 1 values), then per grid
    /// row the conditional CDF over its cells (`cols` + 1 values each): a cell is drawn with
    /// one uniform per axis, as the map's own distribution draws a patch, so neither loses
    /// more than a few of its 24 bits to the cell's choice.
    cdf: Vec<f32>,
    /// Per normal direction and cell: its probability / the map distribution's (0 where
    /// neither draws).
    ratio: Vec<f32>,
}

/// The cube-map cell of direction `n` (need not be unit): its face (major axis and sign) and
/// the gnomonic coordinates of the other two components, in the order [`facing_axes`] gives.
#[inline]
fn facing_cell(n: Vec3) -> usize {
    let a = n.abs();
    let (face, major, u, v) = if a.x >= a.y && a.x >= a.z {
        (0, n.x, n.y, n.z)
    } else if a.y >= a.z {
        (2, n.y, n.z, n.x)
    } else {
        (4, n.z, n.x, n.y)
    };
    let face = face + (major < 0.0) as usize;
    let inv = if major != 0.0 { 1.0 / major.abs() } else { 0.0 };
    let cell =
        |x: f32| (((x * inv + 1.0) * 0.5 * FACING_FACE_CELLS as f32) as usize).min(FACING_FACE_CELLS - 1);
    (face * FACING_FACE_CELLS + cell(v)) * FACING_FACE_CELLS + cell(u)
}

/// The direction of face `face` at gnomonic coordinates (u, v): the inverse of [`facing_cell`].
fn facing_direction(face: usize, u: f64, v: f64) -> glam::DVec3 {
    let sign = if face % 2 == 1 { -1.0 } else { 1.0 };
    let d = match face / 2 {
        0 => glam::DVec3::new(sign, u, v),
        1 => glam::DVec3::new(v, sign, u),
        _ => glam::DVec3::new(u, v, sign),
    };
    d.normalize()
}

impl Facing {
    /// The tables of a map whose patch rows have weight sums `row_weight` (see [`Marginal`]),
    /// sin θ factors `row_sin`, conditional CDFs `row_cdf` (W + 1 values a row) and total
    /// inverse `inv_total`.
    fn new(w: usize, h: usize, row_weight: &[f32], row_sin: &[f32], row_cdf: &[f32], inv_total: f32) -> Self {
        use glam::DVec3;
        let (cols, rows) = (FACING_COLS.min(w), FACING_ROWS.min(h + 1));
        let col_start: Vec<u32> = (0..=cols).map(|c| (c * w / cols) as u32).collect();
        let row_start: Vec<u32> = (0..=rows).map(|r| (r * (h + 1) / rows) as u32).collect();
        let mut col_cell = vec![0u16; w];
        let mut row_cell = vec![0u16; h + 1];
        for c in 0..cols {
            col_cell[col_start[c] as usize..col_start[c + 1] as usize].fill(c as u16);
        }
        for r in 0..rows {
            row_cell[row_start[r] as usize..row_start[r + 1] as usize].fill(r as u16);
        }
        // Each cell's patch-row CDF and its share of the map distribution.
        let cells = cols * rows;
        let mut mass = vec![0.0f64; cells];
        let mut cell_rows = Vec::with_capacity(cols * (h + 1 + rows));
        let mut weights = Vec::new();
        for c in 0..cols {
            let (a, b) = (col_start[c] as usize, col_start[c + 1] as usize);
            for r in 0..rows {
                weights.clear();
                for j in row_start[r] as usize..row_start[r + 1] as usize {
                    let cdf = &row_cdf[j * (w + 1)..(j + 1) * (w + 1)];
                    weights.push(row_weight[j] * row_sin[j] * (cdf[b] - cdf[a]));
                }
                mass[r * cols + c] = build_cdf(&weights, &mut cell_rows) * inv_total as f64;
            }
        }
        // The cells' centres and angular radii (in the map's frame), from their corners and
        // edge midpoints (a lat-long cell is farthest from its centre there), with a margin.
        let (wf, hf) = (w as f64, h as f64);
        let s_at = |i: u32| (i as f64 + 0.5) / wf;
        let q_at = |j: u32| {
            if j == 0 {
                0.0
            } else if j as usize == h + 1 {
                1.0
            } else {
                ((j as f64 - 0.5) / hf).min(1.0)
            }
        };
        let dir = |s: f64, q: f64| {
            let (phi, theta) = (std::f64::consts::PI * (1.0 - 2.0 * s), std::f64::consts::PI * q);
            DVec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos())
        };
        let mut centre = Vec::with_capacity(cells);
        let mut radius = Vec::with_capacity(cells);
        for r in 0..rows {
            let (q0, q1) = (q_at(row_start[r]), q_at(row_start[r + 1]));
            for c in 0..cols {
                let (s0, s1) = (s_at(col_start[c]), s_at(col_start[c + 1]));
                let m = dir(0.5 * (s0 + s1), 0.5 * (q0 + q1));
                let mut rad = 0.0f64;
                for (s, q) in [
                    (s0, q0),
                    (s1, q0),
                    (s0, q1),
                    (s1, q1),
                    (0.5 * (s0 + s1), q0),
                    (0.5 * (s0 + s1), q1),
                    (s0, 0.5 * (q0 + q1)),
                    (s1, 0.5 * (q0 + q1)),
                ] {
                    rad = rad.max(m.dot(dir(s, q)).clamp(-1.0, 1.0).acos());
                }
                centre.push(m);
                radius.push(rad + 1e-3);
            }
        }
        // Per cube cell of normals: its centre direction and angular radius, then the cells'
        // probabilities ∝ mass × the cosine bound.
        let n = FACING_FACE_CELLS;
        let mut cdf = Vec::with_capacity(6 * n * n * (rows + 1 + rows * (cols + 1)));
        let mut ratio = Vec::with_capacity(6 * n * n * cells);
        let mut weight = vec![0.0f32; cells];
        let at = |k: usize| -1.0 + 2.0 * k as f64 / n as f64;
        for face in 0..6 {
            for iv in 0..n {
                for iu in 0..n {
                    let d = facing_direction(face, 0.5 * (at(iu) + at(iu + 1)), 0.5 * (at(iv) + at(iv + 1)));
                    let mut spread = 0.0f64;
                    for (u, v) in [(iu, iv), (iu + 1, iv), (iu, iv + 1), (iu + 1, iv + 1)] {
                        spread =
                            spread.max(d.dot(facing_direction(face, at(u), at(v))).clamp(-1.0, 1.0).acos());
                    }
                    spread += 1e-3;
                    for (k, wt) in weight.iter_mut().enumerate() {
                        let angle = d.dot(centre[k]).clamp(-1.0, 1.0).acos() - radius[k] - spread;
                        let bound = if angle <= 0.0 { 1.0 } else { angle.cos().max(0.0) };
                        *wt = (mass[k] * bound) as f32;
                    }
                    let start = cdf.len();
                    let row_sums: Vec<f32> = weight
                        .chunks(cols)
                        .map(|r| r.iter().map(|&x| x as f64).sum::<f64>() as f32)
                        .collect();
                    let total = build_cdf(&row_sums, &mut cdf);
                    for r in 0..rows {
                        let p_row = (cdf[start + r + 1] - cdf[start + r]) as f64;
                        let row_start = cdf.len();
                        build_cdf(&weight[r * cols..(r + 1) * cols], &mut cdf);
                        for c in 0..cols {
                            let k = r * cols + c;
                            let p = p_row * (cdf[row_start + c + 1] - cdf[row_start + c]) as f64;
                            ratio.push(if total > 0.0 && mass[k] > 0.0 && weight[k] > 0.0 {
                                (p / mass[k]) as f32
                            } else {
                                0.0
                            });
                        }
                    }
                    if total <= 0.0 {
                        // Nothing above this normal's horizon: no cell may be drawn.
                        cdf[start..].fill(0.0);
                    }
                }
            }
        }
        Self { cols, rows, col_start, row_start, col_cell, row_cell, cell_rows, cdf, ratio }
    }
}

/// Surfaces whose shading normal is within this angle of +Z may use [`MapLight::sample_up`]:
/// its density stays positive down to this angle below the horizon.
const UP_TOLERANCE_RAD: f32 = 1e-3;

/// cos [`UP_TOLERANCE_RAD`]: the least `n.z` of a normal that counts as upward-facing.
pub const UP_MIN_COS: f32 = 0.999_999_5;

/// The mean over θ = πq, q in [q0, q1], of sin θ · max(cos θ + sin(tolerance), 0): the
/// cosine-weighted row factor of an upward-facing surface, positive for every row that
/// reaches above the tolerance band below the horizon. In closed form, as
/// ∫ sin θ (cos θ + m) dθ = −(cos θ + m)² / 2.
fn up_row_factor(q0: f32, q1: f32) -> f32 {
    let margin = (UP_TOLERANCE_RAD as f64).sin();
    let (t0, t1) = (std::f64::consts::PI * q0 as f64, std::f64::consts::PI * q1 as f64);
    if t1 <= t0 {
        return 0.0;
    }
    let clamp = |t: f64| (t.cos() + margin).max(0.0);
    ((clamp(t0).powi(2) - clamp(t1).powi(2)) / (2.0 * (t1 - t0))) as f32
}

/// Samples x in [0, 1) with density ∝ lerp(x, a, b).
#[inline]
fn sample_linear(u: f32, a: f32, b: f32) -> f32 {
    if u == 0.0 && a == 0.0 {
        return 0.0;
    }
    let x = u * (a + b) / (a + (a * a * (1.0 - u) + b * b * u).sqrt());
    x.min(crate::ONE_MINUS_EPSILON)
}

/// Branch-free binary search of a CDF (`cdf[0] = 0`, `cdf[n] = 1`): the cell `i` with
/// `cdf[i] <= u < cdf[i + 1]` (the last such for empty cells), the offset of u in it and its
/// probability. The reference for [`search_guided`].
#[cfg(test)]
fn search_cdf(cdf: &[f32], u: f32) -> (usize, f32, f32) {
    search_range(cdf, u)
}

/// [`search_cdf`] over any stretch of a CDF with `cdf[0] <= u`: the cell, the offset of u in
/// it and its width.
#[inline]
fn search_range(cdf: &[f32], u: f32) -> (usize, f32, f32) {
    let n = cdf.len() - 1;
    let mut lo = 0usize;
    let mut size = n;
    while size > 1 {
        let half = size / 2;
        let mid = lo + half;
        lo = if cdf[mid] <= u { mid } else { lo };
        size -= half;
    }
    let width = cdf[lo + 1] - cdf[lo];
    let off = if width > 0.0 { ((u - cdf[lo]) / width).clamp(0.0, crate::ONE_MINUS_EPSILON) } else { 0.5 };
    (lo, off, width)
}

/// The scalar a texel is importance-sampled by: the Euclidean norm of its RGB radiance. For
/// a density ∝ s, the summed variance of the three channels' estimates, Σc ∫ Lc² / s, is
/// least when s ∝ (Σc Lc²)^½ (Cauchy–Schwarz); luminance would weight green and leave the
/// blue of a sky against a white sun noisy.
#[inline]
fn sampling_weight(c: Rgb) -> f32 {
    let (r, g, b) = (c.x.max(0.0), c.y.max(0.0), c.z.max(0.0));
    (r * r + g * g + b * b).sqrt()
}

/// Maps wider than this are importance-sampled on a box-downsampled weight grid (the
/// density stays exact for what is sampled; only radiance / density varies a little more
/// inside a grid cell). Keeps the sampling tables in cache for 4K maps.
const MAX_SAMPLING_WIDTH: usize = 1024;

/// The cell of a CDF containing `u` found through its guide table (see [`MapLight`]), with
/// the offset of u in the cell and its probability.
#[inline]
fn search_guided(cdf: &[f32], guide: &[u32], u: f32) -> (usize, f32, f32) {
    let n = cdf.len() - 1;
    let b = ((u * guide.len() as f32) as usize).min(guide.len() - 1);
    // The cell lies between this bucket's first cell and the next bucket's (the CDF is
    // monotone): a binary search there, the forward scan's answer without its long runs
    // over cells of little weight.
    let (mut i, mut last) = (guide[b] as usize, guide.get(b + 1).map_or(n - 1, |&g| g as usize));
    while i < last {
        let mid = (i + last) / 2;
        if cdf[mid + 1] <= u {
            i = mid + 1;
        } else {
            last = mid;
        }
    }
    let width = cdf[i + 1] - cdf[i];
    let off = if width > 0.0 { ((u - cdf[i]) / width).clamp(0.0, crate::ONE_MINUS_EPSILON) } else { 0.5 };
    (i, off, width)
}

/// Appends the guide table of `cdf` with `buckets` buckets.
fn build_guide(cdf: &[f32], buckets: usize, out: &mut Vec<u32>) {
    let n = cdf.len() - 1;
    let mut i = 0usize;
    for b in 0..buckets {
        let u = b as f32 / buckets as f32;
        while i + 1 < n && cdf[i + 1] <= u {
            i += 1;
        }
        out.push(i as u32);
    }
}

/// A normalised CDF of non-negative weights (uniform when they sum to zero).
fn build_cdf(weights: &[f32], out: &mut Vec<f32>) -> f64 {
    let total: f64 = weights.iter().map(|&w| w as f64).sum();
    let start = out.len();
    out.push(0.0);
    let mut acc = 0.0f64;
    for (i, &w) in weights.iter().enumerate() {
        acc += w as f64;
        out.push(if total > 0.0 { (acc / total) as f32 } else { (i + 1) as f32 / weights.len() as f32 });
    }
    if let Some(last) = out.last_mut() {
        *last = 1.0;
    }
    debug_assert_eq!(out.len() - start, weights.len() + 1);
    total
}

impl MapLight {
    /// Prepares a map turned by `rotation_deg` about +Z and scaled by `intensity`.
    pub fn new(image: Arc<Image<Rgb>>, rotation_deg: f64, intensity: f64) -> Self {
        let (fw, fh) = (image.width, image.height);
        let factor = fw.div_ceil(MAX_SAMPLING_WIDTH).max(1);
        let (w, h) = (fw.div_ceil(factor), fh.div_ceil(factor));
        let mut grid_weight = vec![0.0f32; w * h];
        for (y, row) in grid_weight.chunks_mut(w).enumerate() {
            for (x, v) in row.iter_mut().enumerate() {
                let (mut acc, mut n) = (0.0f64, 0usize);
                for fy in y * factor..((y + 1) * factor).min(fh) {
                    for fx in x * factor..((x + 1) * factor).min(fw) {
                        acc += sampling_weight(image.data[fy * fw + fx]) as f64;
                        n += 1;
                    }
                }
                *v = (acc / n.max(1) as f64) as f32;
            }
        }
        let mut guide = Vec::with_capacity((h + 1) * w);
        let mut row_cdf = Vec::with_capacity((h + 1) * (w + 1));
        let mut row_weight = Vec::with_capacity(h + 1);
        let mut row_sin = Vec::with_capacity(h + 1);
        let mut row_up = Vec::with_capacity(h + 1);
        let mut weights = vec![0.0f32; w];
        for j in 0..=h {
            let (q0, q1) = Self::patch_rows(j, h);
            let (r0, r1) = (j.saturating_sub(1), j.min(h - 1));
            let dq = q1 - q0;
            let sin_c = (PI * 0.5 * (q0 + q1)).sin();
            for (i, wt) in weights.iter_mut().enumerate() {
                let i1 = if i + 1 == w { 0 } else { i + 1 };
                let m = 0.25
                    * (grid_weight[r0 * w + i]
                        + grid_weight[r0 * w + i1]
                        + grid_weight[r1 * w + i]
                        + grid_weight[r1 * w + i1]);
                *wt = m * dq / w as f32;
            }
            row_weight.push(build_cdf(&weights, &mut row_cdf) as f32);
            build_guide(&row_cdf[j * (w + 1)..(j + 1) * (w + 1)], w, &mut guide);
            row_sin.push(sin_c);
            row_up.push(up_row_factor(q0, q1));
        }
        let sphere = Marginal::new(&row_weight, row_sin.clone());
        let (s, c) = (rotation_deg.to_radians() as f32).sin_cos();
        let (mut lum, mut solid) = (0.0f64, 0.0f64);
        for (y, row) in image.data.chunks(fw.max(1)).enumerate() {
            let sin_t = (std::f64::consts::PI * (y as f64 + 0.5) / fh as f64).sin();
            lum += sin_t * row.iter().map(|t| inlay_core::color::luminance(*t) as f64).sum::<f64>();
            solid += sin_t * fw as f64;
        }
        Self {
            mean_luminance: (intensity * lum / solid.max(f64::MIN_POSITIVE)) as f32,
            texels: huge_page_copy(&image.data),
            large: std::mem::size_of_val(image.data.as_slice()) > 4 << 20,
            width: image.width,
            height: image.height,
            grid_weight,
            row_cdf: huge_page_copy(&row_cdf),
            guide: huge_page_copy(&guide),
            grid_w: w,
            grid_h: h,
            scale: intensity as f32,
            cos_rot: c,
            sin_rot: s,
            facing: Facing::new(w, h, &row_weight, &row_sin, &row_cdf, sphere.inv_total),
            sphere,
            up: Marginal::new(&row_weight, row_up),
        }
    }

    /// The q-extent of patch row `j` (0..=H): half rows at the poles, where the lookup clamps.
    #[inline]
    fn patch_rows(j: usize, h: usize) -> (f32, f32) {
        let hf = h as f32;
        let q0 = if j == 0 { 0.0 } else { (j as f32 - 0.5) / hf };
        let q1 = if j == h { 1.0 } else { (j as f32 + 0.5) / hf };
        (q0, q1)
    }

    /// Patch (column, row) containing lat-long point `st` and the local coordinates in it.
    #[inline]
    fn locate(&self, st: Vec2) -> (usize, usize, f32, f32) {
        let (w, h) = (self.grid_w, self.grid_h);
        let x = st.x * w as f32 - 0.5;
        let xf = x.floor();
        let i = if xf < 0.0 { w - 1 } else { (xf as usize).min(w - 1) };
        let fu = x - xf;
        let y = st.y * h as f32 + 0.5;
        let j = (y.floor().max(0.0) as usize).min(h);
        let (q0, q1) = Self::patch_rows(j, h);
        let fv = if q1 > q0 { ((st.y - q0) / (q1 - q0)).clamp(0.0, 1.0) } else { 0.0 };
        (i, j, fu, fv)
    }

    /// The four texel indices of patch (i, j): top-left, top-right, bottom-left, bottom-right.
    #[inline]
    fn patch_texels(&self, i: usize, j: usize) -> [usize; 4] {
        let (w, h) = (self.grid_w, self.grid_h);
        let i1 = if i + 1 == w { 0 } else { i + 1 };
        let (r0, r1) = (j.saturating_sub(1), j.min(h - 1));
        [r0 * w + i, r0 * w + i1, r1 * w + i, r1 * w + i1]
    }

    /// Bilinear sampling weight of the sampling grid inside patch (i, j) at local (fu, fv).
    #[inline]
    fn patch_weight(&self, i: usize, j: usize, fu: f32, fv: f32) -> f32 {
        let t = self.patch_texels(i, j);
        let l = &self.grid_weight;
        let top = l[t[0]] * (1.0 - fu) + l[t[1]] * fu;
        let bottom = l[t[2]] * (1.0 - fu) + l[t[3]] * fu;
        top * (1.0 - fv) + bottom * fv
    }

    /// Bilinear lookup of the map at lat-long coordinates (texel centres at (i + 0.5)/W,
    /// wrapping in s, clamped in q), scaled.
    #[inline]
    fn lookup(&self, st: Vec2) -> Vec3 {
        let (w, h) = (self.width, self.height);
        let x = st.x * w as f32 - 0.5;
        let y = (st.y * h as f32 - 0.5).clamp(0.0, (h - 1) as f32);
        let x0f = x.floor();
        let fx = x - x0f;
        let x0 = if x0f < 0.0 { w - 1 } else { (x0f as usize).min(w - 1) };
        let x1 = if x0 + 1 == w { 0 } else { x0 + 1 };
        let y0 = y as usize;
        let y1 = (y0 + 1).min(h - 1);
        let fy = y - y0 as f32;
        let d = &self.texels;
        let a = d[y0 * w + x0] * (1.0 - fx) + d[y0 * w + x1] * fx;
        let b = d[y1 * w + x0] * (1.0 - fx) + d[y1 * w + x1] * fx;
        (a * (1.0 - fy) + b * fy) * self.scale
    }

    /// Radiance from world direction `dir`.
    #[inline]
    pub fn eval(&self, dir: Vec3) -> Vec3 {
        self.lookup(st_from_direction(map_from_world(dir, self.cos_rot, self.sin_rot)))
    }

    /// Radiance and density of [`MapLight::sample`] for one direction, sharing the lookup.
    #[inline]
    pub fn eval_pdf(&self, dir: Vec3) -> (Vec3, f32) {
        self.eval_pdf_with(&self.sphere, dir)
    }

    #[inline]
    fn eval_pdf_with(&self, marginal: &Marginal, dir: Vec3) -> (Vec3, f32) {
        let d = map_from_world(dir, self.cos_rot, self.sin_rot);
        let st = st_from_direction(d);
        let (i, j, fu, fv) = self.locate(st);
        let (c, weight) = (self.lookup(st), self.patch_weight(i, j, fu, fv));
        let sin_theta = (1.0 - (d.z / d.length()).powi(2)).max(0.0).sqrt();
        if sin_theta <= 0.0 {
            return (c, 0.0);
        }
        // Density in (s, q): P(patch) × bilinear / (mean × area) = bilinear weight × factor / total.
        (c, weight * marginal.row_factor[j] * marginal.inv_total / (2.0 * PI * PI * sin_theta))
    }

    /// Density of [`MapLight::sample`] in solid angle.
    #[inline]
    pub fn pdf(&self, dir: Vec3) -> f32 {
        self.eval_pdf(dir).1
    }

    /// Density of [`MapLight::sample_up`] in solid angle.
    #[inline]
    pub fn pdf_up(&self, dir: Vec3) -> f32 {
        self.eval_pdf_with(&self.up, dir).1
    }

    /// Samples a direction with density ∝ the bilinear map's sampling weight.
    #[inline]
    pub fn sample(&self, u: Vec2) -> Option<EnvSample> {
        let (dir, pdf, st) = self.sample_direction(u)?;
        Some(EnvSample { dir, radiance: self.radiance_at(st), pdf })
    }

    /// Starts loading the texels that [`MapLight::radiance_at`] will read at `st`, for maps
    /// too large for the caches (others are read from cache anyway).
    #[inline(always)]
    pub fn prefetch(&self, st: Vec2) {
        if !self.large {
            return;
        }
        let (w, h) = (self.width, self.height);
        let x = ((st.x * w as f32 - 0.5).max(0.0) as usize).min(w - 1);
        let y = ((st.y * h as f32 - 0.5).clamp(0.0, (h - 1) as f32) as usize).min(h - 1);
        let y1 = (y + 1).min(h - 1);
        let x1 = (x + 1).min(w - 1);
        for k in [y * w + x, y * w + x1, y1 * w + x, y1 * w + x1] {
            prefetch(&self.texels[k]);
        }
    }

    /// Radiance at lat-long coordinates of the map (from [`MapLight::sample_direction`]).
    #[inline]
    pub fn radiance_at(&self, st: Vec2) -> Vec3 {
        self.lookup(st)
    }

    /// [`MapLight::sample`] without the radiance lookup: (direction, density, map coordinates).
    #[inline(always)]
    pub fn sample_direction(&self, u: Vec2) -> Option<(Vec3, f32, Vec2)> {
        self.sample_with(&self.sphere, u)
    }

    /// Samples a direction with density ∝ the bilinear map's weight × cos θ above the
    /// horizon: the product with the cosine of an upward-facing surface (the ground, a
    /// table top), exact up to the variation of cos θ and sin θ within a patch row. For a
    /// normal within [`UP_MIN_COS`] of +Z, radiance × cos / density is then nearly constant
    /// wherever the sky is visible, where sampling by weight alone would spend a quarter
    /// or more of its samples below the horizon and weight the rest by a varying cosine.
    /// (The special case of product sampling, cf. Clarberg et al. 2005, where the cosine
    /// depends on the row only; the rows' conditionals are shared with [`MapLight::sample`].)
    #[inline(always)]
    pub fn sample_up(&self, u: Vec2) -> Option<(Vec3, f32, Vec2)> {
        self.sample_with(&self.up, u)
    }

    /// Samples a direction for a surface whose (shading) normal is `n`, reflecting only: with
    /// density ∝ the map's weight × a bound on the cosine to normals near `n` (see
    /// [`Facing`]), positive over the whole hemisphere about `n` and zero well below it. A
    /// point turned away from the map's brightest light then spends its samples on what it
    /// sees; sampling by weight alone would send most of them below its horizon.
    #[inline(always)]
    pub fn sample_facing(&self, n: Vec3, u: Vec2) -> Option<(Vec3, f32, Vec2)> {
        let f = &self.facing;
        let (w, h) = (self.grid_w, self.grid_h);
        let k = facing_cell(map_from_world(n, self.cos_rot, self.sin_rot));
        let (cols, rows) = (f.cols, f.rows);
        // The cell (its grid row, then its column in that row), then a patch row in it, then a
        // patch in that row (the map's own conditional restricted to the cell's columns), then
        // a point in the patch.
        let tables = &f.cdf[k * (rows + 1 + rows * (cols + 1))..(k + 1) * (rows + 1 + rows * (cols + 1))];
        let (r, uy, p_row) = search_range(&tables[..rows + 1], u.y);
        let cond = &tables[rows + 1 + r * (cols + 1)..rows + 1 + (r + 1) * (cols + 1)];
        let (c, ux, p_col) = search_range(cond, u.x);
        if p_row <= 0.0 || p_col <= 0.0 {
            return None;
        }
        let cell = r * cols + c;
        let (j0, j1) = (f.row_start[r] as usize, f.row_start[r + 1] as usize);
        let base = c * (h + 1 + rows) + j0 + r;
        let (dj, uy, pj) = search_range(&f.cell_rows[base..=base + (j1 - j0)], uy);
        let j = j0 + dj;
        let (a, b) = (f.col_start[c] as usize, f.col_start[c + 1] as usize);
        let row = &self.row_cdf[j * (w + 1)..(j + 1) * (w + 1)];
        let ux = row[a] + ux * (row[b] - row[a]);
        let (di, ux, pi) = search_range(&row[a..=b], ux);
        if pj <= 0.0 || pi <= 0.0 {
            return None;
        }
        let i = a + di;
        let (dir, pdf, st) =
            self.sample_in_patch(i, j, ux, uy, self.sphere.row_factor[j] * self.sphere.inv_total)?;
        // A point rounded onto its patch's edge belongs to the patch beyond it (as `locate`
        // sees it), perhaps in another cell: its density is then the one `pdf_facing` gives
        // (none where that cell is never drawn), so that a sample's density is always the one
        // its direction has.
        let (i1, j1, _, _) = self.locate(st);
        let pdf =
            if (i1, j1) == (i, j) { pdf * f.ratio[k * cols * rows + cell] } else { self.pdf_facing(n, dir) };
        (pdf > 0.0).then_some((dir, pdf, st))
    }

    /// Density of [`MapLight::sample_facing`] for normal `n` in solid angle.
    #[inline]
    pub fn pdf_facing(&self, n: Vec3, dir: Vec3) -> f32 {
        let f = &self.facing;
        let d = map_from_world(dir, self.cos_rot, self.sin_rot);
        let (i, j, fu, fv) = self.locate(st_from_direction(d));
        // sin θ from the horizontal part: exact near the poles, where 1 − cos² θ cancels.
        let sin_theta = (d.x * d.x + d.y * d.y).sqrt() / d.length();
        if !(sin_theta > 0.0) {
            return 0.0;
        }
        let k = facing_cell(map_from_world(n, self.cos_rot, self.sin_rot));
        let cell = f.row_cell[j] as usize * f.cols + f.col_cell[i] as usize;
        let pdf_st = self.patch_weight(i, j, fu, fv) * self.sphere.row_factor[j] * self.sphere.inv_total;
        pdf_st * f.ratio[k * f.cols * f.rows + cell] / (2.0 * PI * PI * sin_theta)
    }

    /// A point of patch (i, j) from its bilinear density with (`ux`, `uy`), as direction,
    /// density in solid angle (the patch drawn with probability ∝ its weight × `factor`, the
    /// distribution's density in (s, q) being the bilinear weight × `factor`) and (s, q).
    #[inline(always)]
    fn sample_in_patch(
        &self,
        i: usize,
        j: usize,
        ux: f32,
        uy: f32,
        factor: f32,
    ) -> Option<(Vec3, f32, Vec2)> {
        let (w, h) = (self.grid_w, self.grid_h);
        let t = self.patch_texels(i, j);
        let c = t.map(|k| self.grid_weight[k]);
        // Marginal in v, then conditional in u, both linear.
        let fv = sample_linear(uy, c[0] + c[1], c[2] + c[3]);
        let fu = sample_linear(ux, c[0] * (1.0 - fv) + c[2] * fv, c[1] * (1.0 - fv) + c[3] * fv);
        let (q0, q1) = Self::patch_rows(j, h);
        let mut s = (i as f32 + 0.5 + fu) / w as f32;
        if s >= 1.0 {
            s -= 1.0;
        }
        let q = q0 + fv * (q1 - q0);
        let sin_theta = (PI * q).sin();
        let pdf_st = self.patch_weight(i, j, fu, fv) * factor;
        if !(pdf_st > 0.0) || sin_theta <= 0.0 {
            return None;
        }
        let dir = world_from_map(direction_from_st(s, q), self.cos_rot, self.sin_rot);
        Some((dir, pdf_st / (2.0 * PI * PI * sin_theta), Vec2::new(s, q)))
    }

    #[inline(always)]
    fn sample_with(&self, marginal: &Marginal, u: Vec2) -> Option<(Vec3, f32, Vec2)> {
        let w = self.grid_w;
        let (j, uy, pj) = search_guided(&marginal.cdf, &marginal.guide, u.y);
        let row = &self.row_cdf[j * (w + 1)..(j + 1) * (w + 1)];
        let (i, ux, pi) = search_guided(row, &self.guide[j * w..(j + 1) * w], u.x);
        if pj <= 0.0 || pi <= 0.0 {
            return None;
        }
        self.sample_in_patch(i, j, ux, uy, marginal.row_factor[j] * marginal.inv_total)
    }
}

impl EnvLight {
    /// Mean luminance over the sphere of directions.
    pub fn mean_luminance(&self) -> f32 {
        match self {
            EnvLight::Map(m) => m.mean_luminance,
            EnvLight::Constant(c) => inlay_core::color::luminance(*c),
        }
    }

    /// Radiance from direction `dir`.
    #[inline]
    pub fn eval(&self, dir: Vec3) -> Vec3 {
        match self {
            EnvLight::Map(m) => m.eval(dir),
            EnvLight::Constant(c) => *c,
        }
    }

    /// True when diffuse reflection of this light is best estimated by light sampling alone
    /// (a map, sampled by its radiance); a constant environment is better served by MIS with
    /// the cosine lobe.
    #[inline]
    pub fn light_sampling_only_for_diffuse(&self) -> bool {
        matches!(self, EnvLight::Map(_))
    }

    /// Radiance and density together.
    #[inline]
    pub fn eval_pdf(&self, dir: Vec3) -> (Vec3, f32) {
        match self {
            EnvLight::Map(m) => m.eval_pdf(dir),
            EnvLight::Constant(c) => (*c, UNIFORM_SPHERE_PDF),
        }
    }

    /// Density of [`EnvLight::sample`].
    #[inline]
    pub fn pdf(&self, dir: Vec3) -> f32 {
        match self {
            EnvLight::Map(m) => m.pdf(dir),
            EnvLight::Constant(_) => UNIFORM_SPHERE_PDF,
        }
    }

    /// Samples a direction.
    #[inline]
    pub fn sample(&self, u: Vec2) -> Option<EnvSample> {
        match self {
            EnvLight::Map(m) => m.sample(u),
            EnvLight::Constant(c) => {
                Some(EnvSample { dir: uniform_sphere(u), radiance: *c, pdf: UNIFORM_SPHERE_PDF })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The guided search finds the cell the binary search finds, empty cells included.
    #[test]
    fn guided_search_equals_binary_search() {
        let mut rng = inlay_core::rng::Pcg32::new(3, 7);
        for n in [1usize, 2, 5, 64, 129, 1000] {
            let weights: Vec<f32> = (0..n)
                .map(|i| {
                    if i % 7 == 3 {
                        0.0
                    } else {
                        rng.next_f32().powi(4) * if i == n / 2 { 1e4 } else { 1.0 }
                    }
                })
                .collect();
            let mut cdf = Vec::new();
            build_cdf(&weights, &mut cdf);
            let mut guide = Vec::new();
            build_guide(&cdf, n, &mut guide);
            for k in 0..20_000 {
                let u = if k < 1000 { k as f32 / 1000.0 } else { rng.next_f32() };
                assert_eq!(search_guided(&cdf, &guide, u), search_cdf(&cdf, u), "n {n} u {u}");
            }
        }
    }

    #[test]
    fn up_min_cos_is_the_cosine_of_the_tolerance() {
        assert!((UP_TOLERANCE_RAD.cos() - UP_MIN_COS).abs() <= f32::EPSILON, "{}", UP_TOLERANCE_RAD.cos());
    }
}
