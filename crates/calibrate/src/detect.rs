//! Chessboard inner-corner detection.
//!
//! Steps:
//! 1. **Saddle response.** The image is smoothed with a Gaussian (σ = [`DETECT_SIGMA`]) and
//!    the negative Hessian determinant `L_xy² − L_xx L_yy` is computed; it peaks at
//!    X-junctions (saddle points of the intensity surface) at any square size, because an
//!    X-junction is locally scale invariant (the saddle detector of Lucchese & Mitra 2002,
//!    also used by Geiger et al. 2012 "Automatic camera and range sensor calibration
//!    using a single shot").
//! 2. **Candidates** are local maxima above an absolute and a relative threshold, placed to
//!    sub-pixel precision by a parabola through the response.
//! 3. **Ring test.** The smoothed image is sampled on a circle around each candidate: an
//!    X-junction shows exactly four dark/bright transitions, in two pairs 180° apart (the two
//!    board lines through the corner stay straight under perspective). The pair angles give
//!    the two local grid directions.
//! 4. **Grid growth.** From a seed corner and its nearest neighbours along the two
//!    directions, corners are added breadth-first: each new grid cell's position is
//!    predicted by quadratic or linear extrapolation along a grid line, or by completing a
//!    parallelogram, and the nearest candidate within a fraction of the local spacing is
//!    taken. This follows the board through strong lens distortion and perspective.
//! 5. **Ordering** (see the crate's `# Conventions`): rows of `cols` corners; the image-space
//!    turn from the row direction to the column direction is clockwise (x right, y down);
//!    the square between corners (0,0), (1,0), (0,1), (1,1) is dark. This reproduces
//!    OpenCV's `findChessboardCorners` order on boards with one odd and one even dimension;
//!    on boards where colour cannot break the tie, corner (0,0) is the one nearest the
//!    image's top-left.
//! 6. **Sub-pixel refinement** of every corner by gradient orthogonality
//!    ([`crate::subpix`]) with a window scaled to the local square size. On the board's outer
//!    ring of corners only pixels on the two grid lines through the corner count (their
//!    directions from the neighbouring corners), so edges beyond a foreshortened outer row of
//!    squares (the board's outline, a clipboard rim) do not pull the corner.
//!
//! Steps 1–5 run on a half-resolution pyramid level first for images larger than
//! 2000 px (`PYRAMID_MAX_DIM`; falling back to full resolution); step 6 always runs at full resolution.

use std::collections::{HashMap, VecDeque};

use glam::DVec2;
use inlay_core::Image;

use crate::gray::{self, Gray};
use crate::subpix;

/// Images whose longer side exceeds this (pixels) are first searched at half resolution.
const PYRAMID_MAX_DIM: usize = 2000;
/// Gaussian σ (pixels) of the smoothing before the saddle response and the ring test.
pub const DETECT_SIGMA: f32 = 1.5;
/// Absolute minimum saddle response (≈ a 0.03 contrast X-junction at σ = 1.5).
const RESPONSE_ABS_MIN: f32 = 2e-5;
/// Minimum saddle response relative to the image's strongest one.
const RESPONSE_REL_MIN: f32 = 0.005;
/// Non-maximum suppression radius (pixels).
const NMS_RADIUS: usize = 3;
/// At most this many candidates (strongest first) go through the ring test.
const MAX_CANDIDATES: usize = 6000;
/// Ring radii (pixels) tried in order for the ring test.
const RING_RADII: [f32; 3] = [5.0, 3.5, 2.5];
/// Samples on the ring.
const RING_SAMPLES: usize = 48;
/// Minimum brightness difference between the ring's bright and dark sectors (image in [0, 1]).
const RING_MIN_CONTRAST: f32 = 0.04;
/// Largest deviation (radians) of a pair of transitions from being opposite.
const RING_OPPOSITE_TOL: f32 = 0.45;
/// Smallest sector (radians) between consecutive transitions.
const RING_MIN_SECTOR: f32 = 0.3;
/// Maximum angle (radians) between a seed's grid direction and the vector to a neighbour.
const SEED_ANGLE_TOL: f64 = 0.35;
/// Neighbours of a seed closer than this (pixels) are ignored.
const MIN_CORNER_SPACING_PX: f64 = 4.0;
/// A predicted corner is accepted within this fraction of the local grid spacing.
const GROW_TOLERANCE: f64 = 0.3;
/// Missing corners a grid of the board's extent may have and still be completed.
const MAX_FILLED_CORNERS: usize = 2;
/// Seeds tried before giving up.
const MAX_SEEDS: usize = 40;
/// Sub-pixel window half-width as a fraction of the smallest distance to a grid neighbour.
const SUBPIX_WINDOW_FRACTION: f64 = 0.4;
/// Sub-pixel window half-width limits (pixels).
const SUBPIX_HALF_MIN: usize = 2;
/// Upper limit of the sub-pixel window half-width (pixels).
const SUBPIX_HALF_MAX: usize = 12;
/// Gaussian σ (pixels) of the smoothing before the sub-pixel gradients.
pub const SUBPIX_SIGMA: f32 = 1.0;

pub use inlay_core::BoardSize;

/// Why a board was not found in an image.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DetectError {
    /// The board needs at least 3×3 inner corners.
    #[error("board {0} is too small: need at least 3x3 inner corners")]
    BoardTooSmall(BoardSize),
    /// The image is too small to hold the board.
    #[error("image {width}x{height} is too small")]
    ImageTooSmall {
        /// Image width.
        width: usize,
        /// Image height.
        height: usize,
    },
    /// No X-junctions were found at all.
    #[error("no chessboard corners found")]
    NoCorners,
    /// The board's grid was found with gaps (partly hidden, glare, or out of frame).
    #[error("board incomplete: found {found} of the {expected} board's {total} corners (partly hidden or out of frame?)")]
    Incomplete {
        /// Expected board size.
        expected: BoardSize,
        /// Corners found.
        found: usize,
        /// Corners of a complete board.
        total: usize,
    },
    /// A grid was found but not of the expected size.
    #[error("found a {found_cols}x{found_rows} grid of corners ({found} corners), expected {expected} (check --board)")]
    WrongSize {
        /// Expected board size.
        expected: BoardSize,
        /// Columns of the largest grid found.
        found_cols: usize,
        /// Rows of the largest grid found.
        found_rows: usize,
        /// Corners of the largest grid found.
        found: usize,
    },
    /// Sub-pixel refinement failed on some corner.
    #[error("corner {0} could not be refined (at the image border or not a clean corner)")]
    Refinement(usize),
}

/// An X-junction candidate: sub-pixel position, the two local line angles, response.
#[derive(Clone, Copy, Debug)]
struct Candidate {
    p: DVec2,
    /// Line directions (radians, modulo π).
    dirs: [f64; 2],
    response: f32,
}

/// Detects the inner corners of a `size` chessboard in an 8-bit grey image.
///
/// Returns `cols × rows` corners in pixels (centre of the top-left pixel at (0, 0)), row by
/// row, in the order described in the module docs.
pub fn detect_chessboard(img: &Image<u8>, size: BoardSize) -> Result<Vec<DVec2>, DetectError> {
    if size.cols < 3 || size.rows < 3 {
        return Err(DetectError::BoardTooSmall(size));
    }
    if img.width < 16 || img.height < 16 {
        return Err(DetectError::ImageTooSmall { width: img.width, height: img.height });
    }
    let g = gray::to_f32(img);
    // Large photos are searched on a half-resolution pyramid level first (faster, and fewer
    // texture candidates); the full resolution is searched when that fails.
    let mut levels = vec![];
    let mut coarse = g.clone();
    while coarse.width.max(coarse.height) > PYRAMID_MAX_DIM {
        coarse = gray::downsample2(&coarse);
        levels.push(coarse.clone());
    }
    let mut found = None;
    for (k, level) in levels.iter().enumerate().rev() {
        if let Ok(c) = find_grid(level, size) {
            // Pixel centre (x, y) of level k is (s·x + (s − 1)/2, …) at full resolution, s = 2^(k+1).
            let s = (1u64 << (k + 1)) as f64;
            found = Some(c.iter().map(|p| *p * s + DVec2::splat((s - 1.0) / 2.0)).collect::<Vec<_>>());
            break;
        }
    }
    let mut corners = match found {
        Some(c) => c,
        None => find_grid(&g, size)?,
    };
    refine_all(&mut corners, size, &g)?;
    Ok(corners)
}

/// Sub-pixel refinement of `p` in `g` on a local patch: smoothing (σ = [`SUBPIX_SIGMA`]) and
/// gradients are computed only around the corner. The patch reaches 3σ + 3 px beyond anywhere
/// the window may move (the refinement stops if it drifts more than `half`), so the result is
/// the same as with whole-image gradients.
/// With `dirs` (the two board lines' image directions at the corner) the refinement counts only
/// pixels on those lines ([`subpix::refine_corner_on_lines`]).
fn refine_local(g: &Gray, p: DVec2, half: usize, dirs: Option<[DVec2; 2]>) -> Option<DVec2> {
    if !p.is_finite() {
        return None;
    }
    let r = (2 * half) as i64 + (3.0 * SUBPIX_SIGMA).ceil() as i64 + 3;
    let (cx, cy) = (p.x.round() as i64, p.y.round() as i64);
    let x0 = (cx - r).clamp(0, g.width as i64 - 1) as usize;
    let x1 = (cx + r).clamp(0, g.width as i64 - 1) as usize;
    let y0 = (cy - r).clamp(0, g.height as i64 - 1) as usize;
    let y1 = (cy + r).clamp(0, g.height as i64 - 1) as usize;
    if x1 <= x0 + 2 || y1 <= y0 + 2 {
        return None;
    }
    let (pw, ph) = (x1 - x0 + 1, y1 - y0 + 1);
    let mut data = Vec::with_capacity(pw * ph);
    for y in y0..=y1 {
        data.extend_from_slice(&g.data[y * g.width + x0..=y * g.width + x1]);
    }
    let patch = Image { width: pw, height: ph, data };
    let (gx, gy) = gray::gradients(&gray::gaussian_blur(&patch, SUBPIX_SIGMA));
    let origin = DVec2::new(x0 as f64, y0 as f64);
    // A window that would leave a patch cut by the image border leaves the image too.
    match dirs {
        Some(d) => subpix::refine_corner_on_lines(&gx, &gy, p - origin, half, d),
        None => subpix::refine_corner(&gx, &gy, p - origin, half),
    }
    .map(|q| q + origin)
}

/// Steps 1–5 on one image (pyramid level): the ordered, not yet refined, corners.
fn find_grid(g: &Gray, size: BoardSize) -> Result<Vec<DVec2>, DetectError> {
    let smooth = gray::gaussian_blur(g, DETECT_SIGMA);
    let cands = find_candidates(&smooth);
    if cands.is_empty() {
        return Err(DetectError::NoCorners);
    }
    // A corner filled into a hole must refine to a point that passes the ring test.
    let verify = |p: DVec2, spacing: f64| {
        let half =
            ((spacing * SUBPIX_WINDOW_FRACTION).round() as usize).clamp(SUBPIX_HALF_MIN, SUBPIX_HALF_MAX);
        let q = refine_local(g, p, half, None)?;
        RING_RADII.iter().find_map(|&r| ring_test(&smooth, q, r)).map(|_| q)
    };
    let mut cands = cands;
    let grid = assemble_grid(&mut cands, size, &verify)?;
    let corners = order_grid(&grid, &cands, size, &smooth);
    if corners.len() != size.cols * size.rows {
        return Err(DetectError::NoCorners);
    }
    Ok(corners)
}

/// Refines every corner with a window scaled to its distance to the nearest grid neighbour.
fn refine_all(corners: &mut [DVec2], size: BoardSize, g: &Gray) -> Result<(), DetectError> {
    let original = corners.to_vec();
    for j in 0..size.rows {
        for i in 0..size.cols {
            let k = j * size.cols + i;
            let mut spacing = f64::INFINITY;
            for (di, dj) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
                let (ni, nj) = (i as i64 + di, j as i64 + dj);
                if ni >= 0 && nj >= 0 && (ni as usize) < size.cols && (nj as usize) < size.rows {
                    let n = nj as usize * size.cols + ni as usize;
                    spacing = spacing.min((original[n] - original[k]).length());
                }
            }
            let half =
                ((spacing * SUBPIX_WINDOW_FRACTION).round() as usize).clamp(SUBPIX_HALF_MIN, SUBPIX_HALF_MAX);
            // An inner corner's window stays within its four squares. A corner of the outer
            // ring sees beyond the outer squares, whose extent in the image is unknown (a
            // foreshortened outer row, the board's outline, a rim): there only pixels on the
            // two grid lines through the corner count. (Gating the inner corners too costs
            // accuracy on clean views; see BENCHMARKS.md.)
            let boundary = i == 0 || j == 0 || i + 1 == size.cols || j + 1 == size.rows;
            let gate = boundary.then(|| {
                let row: Vec<DVec2> = (0..size.cols).map(|ii| original[j * size.cols + ii]).collect();
                let col: Vec<DVec2> = (0..size.rows).map(|jj| original[jj * size.cols + i]).collect();
                [line_tangent(&row, i), line_tangent(&col, j)]
            });
            // Narrower windows are tried when a wide one fails (blur, a nearby edge of the board).
            corners[k] = (SUBPIX_HALF_MIN..=half)
                .rev()
                .find_map(|hw| refine_local(g, original[k], hw, gate))
                .ok_or(DetectError::Refinement(k))?;
        }
    }
    Ok(())
}

/// Direction of the (lens-curved) grid line through `p[m]`, from a parabola through three
/// consecutive corners: central at inner corners, one-sided second order at the ends.
fn line_tangent(p: &[DVec2], m: usize) -> DVec2 {
    let n = p.len();
    if m == 0 {
        -3.0 * p[0] + 4.0 * p[1] - p[2]
    } else if m == n - 1 {
        3.0 * p[m] - 4.0 * p[m - 1] + p[m - 2]
    } else {
        p[m + 1] - p[m - 1]
    }
}

/// Steps 1–3: saddle response, non-maximum suppression, ring test.
fn find_candidates(l: &Gray) -> Vec<Candidate> {
    let (w, h) = (l.width, l.height);
    let d = &l.data;
    let mut resp = vec![0.0f32; w * h];
    let mut max_resp = 0.0f32;
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let i = y * w + x;
            let lxx = d[i + 1] - 2.0 * d[i] + d[i - 1];
            let lyy = d[i + w] - 2.0 * d[i] + d[i - w];
            let lxy = (d[i + w + 1] - d[i + w - 1] - d[i - w + 1] + d[i - w - 1]) * 0.25;
            let r = lxy * lxy - lxx * lyy;
            if r > 0.0 {
                resp[i] = r;
                max_resp = max_resp.max(r);
            }
        }
    }
    let thresh = RESPONSE_ABS_MIN.max(RESPONSE_REL_MIN * max_resp);
    let margin = (RING_RADII[0].ceil() as usize + 2).max(NMS_RADIUS + 1);
    let mut peaks: Vec<(usize, usize, f32)> = Vec::new();
    if w > 2 * margin && h > 2 * margin {
        for y in margin..h - margin {
            for x in margin..w - margin {
                let r = resp[y * w + x];
                if r < thresh {
                    continue;
                }
                // Cheap 3×3 test first; most pixels above the threshold fail it.
                let i = y * w + x;
                if resp[i - 1] > r || resp[i + 1] > r || resp[i - w] > r || resp[i + w] > r {
                    continue;
                }
                let mut is_max = true;
                'n: for yy in y - NMS_RADIUS..=y + NMS_RADIUS {
                    for xx in x - NMS_RADIUS..=x + NMS_RADIUS {
                        let o = resp[yy * w + xx];
                        // Ties are broken by position so a plateau yields one peak.
                        if o > r || (o == r && (yy * w + xx) < (y * w + x)) {
                            is_max = false;
                            break 'n;
                        }
                    }
                }
                if is_max {
                    peaks.push((x, y, r));
                }
            }
        }
    }
    peaks.sort_by(|a, b| b.2.total_cmp(&a.2));
    peaks.truncate(MAX_CANDIDATES);
    let mut out = Vec::new();
    for (x, y, r) in peaks {
        let i = y * w + x;
        // Parabola through the response in x and y for a sub-pixel start.
        let fit = |a: f32, b: f32, c: f32| {
            let den = a - 2.0 * b + c;
            if den.abs() > 1e-12 {
                (0.5 * (a - c) / den).clamp(-0.5, 0.5)
            } else {
                0.0
            }
        };
        let ox = fit(resp[i - 1], r, resp[i + 1]);
        let oy = fit(resp[i - w], r, resp[i + w]);
        let p = DVec2::new(x as f64 + ox as f64, y as f64 + oy as f64);
        if let Some(dirs) = RING_RADII.iter().find_map(|&rad| ring_test(l, p, rad)) {
            out.push(Candidate { p, dirs, response: r });
        }
    }
    out
}

/// Step 3: four transitions in two opposite pairs; returns the two line angles (mod π).
fn ring_test(l: &Gray, p: DVec2, radius: f32) -> Option<[f64; 2]> {
    let n = RING_SAMPLES;
    let dtheta = std::f32::consts::TAU / n as f32;
    static UNIT_CIRCLE: std::sync::OnceLock<[(f32, f32); RING_SAMPLES]> = std::sync::OnceLock::new();
    let circle = UNIT_CIRCLE.get_or_init(|| {
        let mut c = [(0.0, 0.0); RING_SAMPLES];
        for (k, v) in c.iter_mut().enumerate() {
            let th = k as f32 * std::f32::consts::TAU / RING_SAMPLES as f32;
            *v = (th.cos(), th.sin());
        }
        c
    });
    let mut s = [0.0f32; RING_SAMPLES];
    let (px, py) = (p.x as f32, p.y as f32);
    for (v, &(c, sn)) in s.iter_mut().zip(circle) {
        *v = gray::sample_fast(l, px + radius * c, py + radius * sn);
    }
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    for &v in &s {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if hi - lo < RING_MIN_CONTRAST {
        return None;
    }
    let m = 0.5 * (lo + hi);
    let mut trans = [0.0f32; 4];
    let mut count = 0;
    for k in 0..n {
        let a = s[k] - m;
        let b = s[(k + 1) % n] - m;
        if (a > 0.0) != (b > 0.0) {
            if count == 4 {
                return None;
            }
            trans[count] = (k as f32 + a / (a - b)) * dtheta;
            count += 1;
        }
    }
    if count != 4 {
        return None;
    }
    let pi = std::f32::consts::PI;
    for k in 0..4 {
        let next = if k == 3 { trans[0] + std::f32::consts::TAU } else { trans[k + 1] };
        if next - trans[k] < RING_MIN_SECTOR {
            return None;
        }
    }
    if (trans[2] - trans[0] - pi).abs() > RING_OPPOSITE_TOL
        || (trans[3] - trans[1] - pi).abs() > RING_OPPOSITE_TOL
    {
        return None;
    }
    // Sector means must alternate with enough contrast.
    let mut sums = [0.0f32; 4];
    let mut cnt = [0usize; 4];
    for (k, &v) in s.iter().enumerate() {
        let th = k as f32 * dtheta;
        let sector = trans.iter().filter(|&&t| t <= th).count() % 4;
        sums[sector] += v;
        cnt[sector] += 1;
    }
    let mean = |i: usize| if cnt[i] > 0 { sums[i] / cnt[i] as f32 } else { m };
    let (a, b, c, d) = (mean(0), mean(1), mean(2), mean(3));
    let alt = ((a - b) > RING_MIN_CONTRAST * 0.5
        && (c - b) > RING_MIN_CONTRAST * 0.5
        && (a - d) > RING_MIN_CONTRAST * 0.5
        && (c - d) > RING_MIN_CONTRAST * 0.5)
        || ((b - a) > RING_MIN_CONTRAST * 0.5
            && (b - c) > RING_MIN_CONTRAST * 0.5
            && (d - a) > RING_MIN_CONTRAST * 0.5
            && (d - c) > RING_MIN_CONTRAST * 0.5);
    if !alt {
        return None;
    }
    let d0 = 0.5 * (trans[0] + trans[2] - pi);
    let d1 = 0.5 * (trans[1] + trans[3] - pi);
    Some([d0 as f64, d1 as f64])
}

/// Angle between a vector and an (unoriented) line direction, in [0, π/2].
fn line_angle(v: DVec2, dir: f64) -> f64 {
    let d = DVec2::new(dir.cos(), dir.sin());
    let c = (v.dot(d) / v.length()).abs().min(1.0);
    c.acos()
}

type Cell = (i64, i64);

/// Step 4: grows grids from seeds and returns the first with the board's size.
/// Checks a predicted corner: its refined position, or `None` if there is no corner there.
type Verify<'a> = &'a dyn Fn(DVec2, f64) -> Option<DVec2>;

fn assemble_grid(
    cands: &mut Vec<Candidate>,
    size: BoardSize,
    verify: Verify,
) -> Result<HashMap<Cell, usize>, DetectError> {
    let mut order: Vec<usize> = (0..cands.len()).collect();
    order.sort_by(|&a, &b| cands[b].response.total_cmp(&cands[a].response));
    let mut visited = vec![false; cands.len()];
    let mut best: Option<(usize, usize, usize)> = None;
    let mut tried = 0;
    for &seed in &order {
        if visited[seed] {
            continue;
        }
        if tried >= MAX_SEEDS {
            break;
        }
        let Some(grid) = grow_from(cands, seed) else { continue };
        tried += 1;
        for &c in grid.values() {
            visited[c] = true;
        }
        let (w, h) = bbox(&grid);
        if let Some(board) = full_window(&grid, size) {
            return Ok(board);
        }
        if let Some(board) = fill_holes(&grid, cands, size, verify) {
            return Ok(board);
        }
        if best.is_none_or(|b| grid.len() > b.2) {
            best = Some((w, h, grid.len()));
        }
    }
    match best {
        Some((w, h, n)) => {
            // Report the grid in the user's orientation when it is transposed.
            let (fc, fr) = if (w < h) == (size.cols < size.rows) { (w, h) } else { (h, w) };
            if (fc, fr) == (size.cols, size.rows) {
                return Err(DetectError::Incomplete {
                    expected: size,
                    found: n,
                    total: size.cols * size.rows,
                });
            }
            Err(DetectError::WrongSize { expected: size, found_cols: fc, found_rows: fr, found: n })
        }
        None => Err(DetectError::NoCorners),
    }
}

/// Completes a grid with the board's extent and at most [`MAX_FILLED_CORNERS`] missing
/// corners (a speck of dirt or glare on one corner that failed the ring test at the
/// candidate's position) by predicting each from its neighbours, refining it and requiring
/// the ring test to pass there.
fn fill_holes(
    grid: &HashMap<Cell, usize>,
    cands: &mut Vec<Candidate>,
    size: BoardSize,
    verify: Verify,
) -> Option<HashMap<Cell, usize>> {
    let (w, h) = bbox(grid);
    if (w, h) != (size.cols, size.rows) && (w, h) != (size.rows, size.cols) {
        return None;
    }
    let missing = w * h - grid.len();
    if missing == 0 || missing > MAX_FILLED_CORNERS {
        return None;
    }
    let i0 = grid.keys().map(|c| c.0).min()?;
    let j0 = grid.keys().map(|c| c.1).min()?;
    let mut g = grid.clone();
    let holes: Vec<Cell> = (0..h as i64)
        .flat_map(|j| (0..w as i64).map(move |i| (i0 + i, j0 + j)))
        .filter(|c| !grid.contains_key(c))
        .collect();
    for _ in 0..missing {
        for &c in &holes {
            if g.contains_key(&c) {
                continue;
            }
            if let Some((pred, spacing)) = predict(&g, cands, c) {
                let p = verify(pred, spacing).filter(|q| (*q - pred).length() < GROW_TOLERANCE * spacing)?;
                cands.push(Candidate { p, dirs: [0.0, 0.0], response: 0.0 });
                g.insert(c, cands.len() - 1);
            }
        }
    }
    (g.len() == w * h).then_some(g)
}

/// The unique completely filled `cols × rows` (or transposed) window of a grown grid, with
/// any stray corners outside it dropped. `None` when there is none or more than one.
fn full_window(grid: &HashMap<Cell, usize>, size: BoardSize) -> Option<HashMap<Cell, usize>> {
    let i0 = grid.keys().map(|c| c.0).min()?;
    let j0 = grid.keys().map(|c| c.1).min()?;
    let (w, h) = bbox(grid);
    let mut found: Option<HashMap<Cell, usize>> = None;
    let mut dims = vec![(size.cols, size.rows)];
    if size.cols != size.rows {
        dims.push((size.rows, size.cols));
    }
    for (ww, hh) in dims {
        if ww > w || hh > h {
            continue;
        }
        for oj in 0..=(h - hh) {
            for oi in 0..=(w - ww) {
                let cells: Option<HashMap<Cell, usize>> = (0..hh)
                    .flat_map(|j| (0..ww).map(move |i| (i0 + (oi + i) as i64, j0 + (oj + j) as i64)))
                    .map(|c| grid.get(&c).map(|&k| (c, k)))
                    .collect();
                if let Some(cells) = cells {
                    if found.is_some() {
                        return None;
                    }
                    found = Some(cells);
                }
            }
        }
    }
    found
}

fn bbox(grid: &HashMap<Cell, usize>) -> (usize, usize) {
    let (mut i0, mut i1, mut j0, mut j1) = (i64::MAX, i64::MIN, i64::MAX, i64::MIN);
    for &(i, j) in grid.keys() {
        i0 = i0.min(i);
        i1 = i1.max(i);
        j0 = j0.min(j);
        j1 = j1.max(j);
    }
    ((i1 - i0 + 1) as usize, (j1 - j0 + 1) as usize)
}

/// Nearest candidate to `p` within `radius`, excluding used ones.
fn nearest(cands: &[Candidate], used: &[bool], p: DVec2, radius: f64) -> Option<usize> {
    let mut best = None;
    let mut best_d = radius * radius;
    for (k, c) in cands.iter().enumerate() {
        if used[k] {
            continue;
        }
        let d = (c.p - p).length_squared();
        if d < best_d {
            best_d = d;
            best = Some(k);
        }
    }
    best
}

/// Grows one grid breadth-first from `seed`; `None` if the seed has no four neighbours.
fn grow_from(cands: &[Candidate], seed: usize) -> Option<HashMap<Cell, usize>> {
    let s = cands[seed];
    let mut used = vec![false; cands.len()];
    used[seed] = true;
    let mut grid: HashMap<Cell, usize> = HashMap::new();
    grid.insert((0, 0), seed);
    // Seed neighbours: nearest candidate along ±each line direction.
    for (axis, &dir) in s.dirs.iter().enumerate() {
        for sign in [1.0, -1.0] {
            let d = DVec2::new(dir.cos(), dir.sin()) * sign;
            let mut best: Option<(usize, f64)> = None;
            for (k, c) in cands.iter().enumerate() {
                if used[k] {
                    continue;
                }
                let v = c.p - s.p;
                let len = v.length();
                if len < MIN_CORNER_SPACING_PX || v.dot(d) <= 0.0 || line_angle(v, dir) > SEED_ANGLE_TOL {
                    continue;
                }
                // The neighbour must see the connecting line as one of its own directions.
                if line_angle(v, c.dirs[0]).min(line_angle(v, c.dirs[1])) > SEED_ANGLE_TOL {
                    continue;
                }
                if best.is_none_or(|b| len < b.1) {
                    best = Some((k, len));
                }
            }
            let (k, _) = best?;
            used[k] = true;
            let cell = if axis == 0 { (sign as i64, 0) } else { (0, sign as i64) };
            grid.insert(cell, k);
        }
    }
    // Reject seeds whose opposite neighbours are at very different distances.
    for (a, b) in [((1, 0), (-1, 0)), ((0, 1), (0, -1))] {
        let la = (cands[grid[&a]].p - s.p).length();
        let lb = (cands[grid[&b]].p - s.p).length();
        if la > 2.0 * lb || lb > 2.0 * la {
            return None;
        }
    }
    let mut queue: VecDeque<Cell> = grid.keys().copied().collect();
    let steps: [Cell; 4] = [(1, 0), (-1, 0), (0, 1), (0, -1)];
    while let Some(c) = queue.pop_front() {
        for st in steps {
            let n = (c.0 + st.0, c.1 + st.1);
            if grid.contains_key(&n) {
                continue;
            }
            let Some((pred, spacing)) = predict(&grid, cands, n) else { continue };
            if let Some(k) = nearest(cands, &used, pred, GROW_TOLERANCE * spacing) {
                // The link to the new corner must run along one of its own line directions.
                let v = cands[k].p - cands[grid[&c]].p;
                let q = &cands[k];
                if line_angle(v, q.dirs[0]).min(line_angle(v, q.dirs[1])) > SEED_ANGLE_TOL {
                    continue;
                }
                used[k] = true;
                grid.insert(n, k);
                queue.push_back(n);
            }
        }
    }
    Some(grid)
}

/// Predicts the image position of grid cell `n` from assigned cells, and the local spacing.
fn predict(grid: &HashMap<Cell, usize>, cands: &[Candidate], n: Cell) -> Option<(DVec2, f64)> {
    let at = |c: Cell| grid.get(&c).map(|&k| cands[k].p);
    let steps: [Cell; 4] = [(1, 0), (-1, 0), (0, 1), (0, -1)];
    let mut best_line: Option<(DVec2, f64)> = None;
    let mut sum = DVec2::ZERO;
    let mut count = 0.0;
    let mut spacing = f64::INFINITY;
    for s in steps {
        let back = |k: i64| at((n.0 - k * s.0, n.1 - k * s.1));
        if let (Some(p1), Some(p2)) = (back(1), back(2)) {
            spacing = spacing.min((p1 - p2).length());
            // Quadratic extrapolation follows the curvature of distorted lines.
            let est = match back(3) {
                Some(p3) => 3.0 * p1 - 3.0 * p2 + p3,
                None => 2.0 * p1 - p2,
            };
            if back(3).is_some() {
                best_line = Some((est, (p1 - p2).length()));
            }
            sum += est;
            count += 1.0;
        }
    }
    for (a, b) in [((1, 0), (0, 1)), ((1, 0), (0, -1)), ((-1, 0), (0, 1)), ((-1, 0), (0, -1))] {
        let pa = at((n.0 - a.0, n.1 - a.1));
        let pb = at((n.0 - b.0, n.1 - b.1));
        let pab = at((n.0 - a.0 - b.0, n.1 - a.1 - b.1));
        if let (Some(pa), Some(pb), Some(pab)) = (pa, pb, pab) {
            spacing = spacing.min((pa - pab).length()).min((pb - pab).length());
            sum += pa + pb - pab;
            count += 1.0;
        }
    }
    if let Some((est, _)) = best_line {
        return Some((est, spacing));
    }
    (count > 0.0).then(|| (sum / count, spacing))
}

/// Step 5: orders the grid into rows of `cols` corners following the crate's convention.
fn order_grid(grid: &HashMap<Cell, usize>, cands: &[Candidate], size: BoardSize, l: &Gray) -> Vec<DVec2> {
    let i0 = grid.keys().map(|c| c.0).min().unwrap_or(0);
    let j0 = grid.keys().map(|c| c.1).min().unwrap_or(0);
    let (w, h) = bbox(grid);
    let at = |i: usize, j: usize| {
        grid.get(&(i0 + i as i64, j0 + j as i64)).map(|&k| cands[k].p).unwrap_or(DVec2::ZERO)
    };
    // The eight symmetries of the index rectangle; keep those giving cols × rows.
    let mut options: Vec<Vec<DVec2>> = Vec::new();
    for transpose in [false, true] {
        let (gw, gh) = if transpose { (h, w) } else { (w, h) };
        if gw != size.cols || gh != size.rows {
            continue;
        }
        for flip_i in [false, true] {
            for flip_j in [false, true] {
                let mut v = Vec::with_capacity(gw * gh);
                for j in 0..gh {
                    for i in 0..gw {
                        let ii = if flip_i { gw - 1 - i } else { i };
                        let jj = if flip_j { gh - 1 - j } else { j };
                        let (si, sj) = if transpose { (jj, ii) } else { (ii, jj) };
                        v.push(at(si, sj));
                    }
                }
                options.push(v);
            }
        }
    }
    let cols = size.cols;
    let cross = |v: &[DVec2]| {
        let a = v[1] - v[0];
        let b = v[cols] - v[0];
        a.x * b.y - a.y * b.x
    };
    let square_mean = |v: &[DVec2], i: usize| {
        let c = (v[i] + v[i + 1] + v[cols + i] + v[cols + i + 1]) * 0.25;
        gray::sample(l, c.x as f32, c.y as f32)
    };
    let dark_first = |v: &[DVec2]| square_mean(v, 0) < square_mean(v, 1);
    options.retain(|v| cross(v) > 0.0);
    if options.iter().any(|v| dark_first(v)) {
        options.retain(|v| dark_first(v));
    }
    options.into_iter().min_by(|a, b| (a[0].x + a[0].y).total_cmp(&(b[0].x + b[0].y))).unwrap_or_default()
}
