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
//!    When no grid has the board's size, the largest one is classified: larger than the board
//!    → another board ([`DetectError::WrongSize`]); a complete rectangle with room for its
//!    next lattice line inside the image all round and no corners there → a whole board of
//!    another size (also `WrongSize`); otherwise (cut by the frame, ragged, with holes) a
//!    **partial board** ([`BoardCorners::partial`]; at least [`MIN_PARTIAL_CORNERS`] corners
//!    spanning [`MIN_PARTIAL_SPAN`] rows and columns), labelled relative to an unknown offset.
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
/// Fewest corners of a partly visible board ([`BoardCorners::partial`]) …
pub const MIN_PARTIAL_CORNERS: usize = 9;
/// … which must span at least this many columns and rows of the board's lattice.
pub const MIN_PARTIAL_SPAN: usize = 3;
/// A grid of another size is a whole board (reported as [`DetectError::WrongSize`]) when the
/// next lattice line beyond each side is at least this many pixels inside the image, plus
/// [`GROW_TOLERANCE`] of the spacing (corner candidates are only searched this far in).
const WHOLE_MARGIN_PX: f64 = 8.0;

pub use inlay_core::BoardSize;

/// A detected board: corner pixels with their board indices.
#[derive(Clone, Debug, PartialEq)]
pub struct BoardCorners {
    /// Corner positions in pixels (centre of the top-left pixel at (0, 0)).
    pub pixels: Vec<DVec2>,
    /// Board index `j · cols + i` of each corner (corner (i, j) is at world `(i·s, −j·s, 0)`).
    pub ids: Vec<usize>,
    /// Only part of the board was seen (it leaves the frame, or something hides it). The rule:
    /// a partial board must show at least [`MIN_PARTIAL_CORNERS`] corners in one connected
    /// grid spanning at least [`MIN_PARTIAL_SPAN`] columns and rows, and no more columns and
    /// rows than the board has. Its `ids` are relative: the true corner of index (i, j) is
    /// (i + a, j + b) for one unknown offset (a, b) (and, on a board of equal sides or whose
    /// colouring is symmetric under a half turn, one unknown turn), so such a view constrains
    /// the intrinsics and the distortion, never the world frame.
    pub partial: bool,
}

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
    /// No whole board, and too few corners in one grid for a partial one.
    #[error(
        "no usable {expected} board: the largest grid of corners found has {found} (a partly visible board \
         needs at least {MIN_PARTIAL_CORNERS} corners spanning {MIN_PARTIAL_SPAN} rows and {MIN_PARTIAL_SPAN} \
         columns)"
    )]
    TooFewCorners {
        /// Expected board size.
        expected: BoardSize,
        /// Corners in the largest grid found.
        found: usize,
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

/// Detects the inner corners of a `size` chessboard in an 8-bit grey image, the whole board
/// only.
///
/// Returns `cols × rows` corners in pixels (centre of the top-left pixel at (0, 0)), row by
/// row, in the order described in the module docs. A board seen only in part is
/// [`DetectError::Incomplete`]; [`detect_board`] returns its corners.
pub fn detect_chessboard(img: &Image<u8>, size: BoardSize) -> Result<Vec<DVec2>, DetectError> {
    let b = detect_board(img, size)?;
    if b.partial {
        return Err(DetectError::Incomplete {
            expected: size,
            found: b.pixels.len(),
            total: size.cols * size.rows,
        });
    }
    Ok(b.pixels)
}

/// Detects a `size` chessboard, whole or in part (leaving the frame, partly hidden).
///
/// A whole board gives every corner row by row (`ids` = 0, 1, …). A partly visible one
/// (see [`BoardCorners::partial`] for the rule) gives the corners found, each with a board
/// index consistent with the lattice: neighbours on the board are neighbours in the indices,
/// the turn from rows to columns is clockwise as on a whole board, and where squares are
/// visible the square at even `i + j` is dark; the offset of the indices from the true board
/// corners is unknown. A grid of another size that lies whole in the image with room for its
/// outer squares all round is [`DetectError::WrongSize`], not a partial board.
pub fn detect_board(img: &Image<u8>, size: BoardSize) -> Result<BoardCorners, DetectError> {
    if size.cols < 3 || size.rows < 3 {
        return Err(DetectError::BoardTooSmall(size));
    }
    if img.width < 16 || img.height < 16 {
        return Err(DetectError::ImageTooSmall { width: img.width, height: img.height });
    }
    let g = gray::to_f32(img);
    // Large photos are searched on a half-resolution pyramid level first (faster, and fewer
    // texture candidates); the full resolution is searched when that fails or finds only part
    // of the board.
    let mut levels = vec![];
    let mut coarse = g.clone();
    while coarse.width.max(coarse.height) > PYRAMID_MAX_DIM {
        coarse = gray::downsample2(&coarse);
        levels.push(coarse.clone());
    }
    let mut found: Option<Grid> = None;
    for (k, level) in levels.iter().enumerate().rev() {
        if let Ok(mut grid) = find_grid(level, size) {
            // Pixel centre (x, y) of level k is (s·x + (s − 1)/2, …) at full resolution, s = 2^(k+1).
            let s = (1u64 << (k + 1)) as f64;
            for p in &mut grid.corners {
                *p = *p * s + DVec2::splat((s - 1.0) / 2.0);
            }
            let whole = !grid.partial;
            if found.as_ref().is_none_or(|f| grid.corners.len() > f.corners.len()) {
                found = Some(grid);
            }
            if whole {
                break;
            }
        }
    }
    let grid = match found {
        Some(f) if !f.partial => f,
        coarse => match (find_grid(&g, size), coarse) {
            (Ok(fine), Some(c)) if fine.partial && fine.corners.len() < c.corners.len() => c,
            (Ok(fine), _) => fine,
            (Err(_), Some(c)) => c,
            (Err(e), None) => return Err(e),
        },
    };
    let refined = refine_all(&grid.corners, &grid.cells, &g);
    let mut out = BoardCorners { pixels: Vec::new(), ids: Vec::new(), partial: grid.partial };
    for (k, (p, &(i, j))) in refined.iter().zip(&grid.cells).enumerate() {
        match p {
            Some(p) => {
                out.pixels.push(*p);
                out.ids.push(j * size.cols + i);
            }
            // A whole board needs every corner; a partial one drops those that cannot be refined
            // (at the image border) and must still meet the minimum.
            None if !grid.partial => return Err(DetectError::Refinement(k)),
            None => {}
        }
    }
    if out.partial && !partial_is_enough(&grid.cells, &refined) {
        return Err(DetectError::TooFewCorners { expected: size, found: out.pixels.len() });
    }
    Ok(out)
}

/// Whether the refined corners of a partial grid still meet the rule of
/// [`BoardCorners::partial`].
fn partial_is_enough(cells: &[(usize, usize)], refined: &[Option<DVec2>]) -> bool {
    let kept: Vec<(usize, usize)> =
        cells.iter().zip(refined).filter(|(_, p)| p.is_some()).map(|(c, _)| *c).collect();
    let span = |f: fn(&(usize, usize)) -> usize| {
        let lo = kept.iter().map(f).min().unwrap_or(0);
        let hi = kept.iter().map(f).max().unwrap_or(0);
        hi + 1 - lo
    };
    kept.len() >= MIN_PARTIAL_CORNERS
        && span(|c| c.0) >= MIN_PARTIAL_SPAN
        && span(|c| c.1) >= MIN_PARTIAL_SPAN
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

/// A grid found on one image (pyramid level): corners (not yet refined) with their board
/// cells (i, j), row by row; a whole board has all `cols × rows` of them.
struct Grid {
    corners: Vec<DVec2>,
    cells: Vec<(usize, usize)>,
    partial: bool,
}

/// Steps 1–5 on one image (pyramid level): the ordered, not yet refined, corners.
fn find_grid(g: &Gray, size: BoardSize) -> Result<Grid, DetectError> {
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
    let (grid, partial) = assemble_grid(&mut cands, size, &verify, (g.width, g.height))?;
    let ordered = order_grid(&grid, &cands, size, &smooth);
    if ordered.is_empty() || (!partial && ordered.len() != size.cols * size.rows) {
        return Err(DetectError::NoCorners);
    }
    let (cells, corners) = ordered.into_iter().unzip();
    Ok(Grid { corners, cells, partial })
}

/// Refines every corner with a window scaled to its distance to the nearest grid neighbour;
/// `None` where the refinement fails. `cells` are the corners' board cells (any subset of the
/// board for a partial grid).
fn refine_all(corners: &[DVec2], cells: &[(usize, usize)], g: &Gray) -> Vec<Option<DVec2>> {
    let index: HashMap<(usize, usize), usize> = cells.iter().enumerate().map(|(k, c)| (*c, k)).collect();
    let at = |i: i64, j: i64| -> Option<DVec2> {
        (i >= 0 && j >= 0).then(|| index.get(&(i as usize, j as usize)).map(|&k| corners[k])).flatten()
    };
    // The run of consecutive corners through (i, j) along a grid line, and (i, j)'s place in it.
    let run = |i: i64, j: i64, di: i64, dj: i64| -> (Vec<DVec2>, usize) {
        let mut lo = 0;
        while at(i - (lo + 1) * di, j - (lo + 1) * dj).is_some() {
            lo += 1;
        }
        let mut v = Vec::new();
        let mut k = -lo;
        while let Some(p) = at(i + k * di, j + k * dj) {
            v.push(p);
            k += 1;
        }
        (v, lo as usize)
    };
    let tangent = |(p, m): (Vec<DVec2>, usize)| match p.len() {
        0 | 1 => None,
        2 => Some(p[1] - p[0]),
        _ => Some(line_tangent(&p, m)),
    };
    cells
        .iter()
        .enumerate()
        .map(|(k, &(i, j))| {
            let (i, j) = (i as i64, j as i64);
            let mut spacing = f64::INFINITY;
            let mut boundary = false;
            for (di, dj) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
                match at(i + di, j + dj) {
                    Some(n) => spacing = spacing.min((n - corners[k]).length()),
                    None => boundary = true,
                }
            }
            if !spacing.is_finite() {
                return None;
            }
            let half =
                ((spacing * SUBPIX_WINDOW_FRACTION).round() as usize).clamp(SUBPIX_HALF_MIN, SUBPIX_HALF_MAX);
            // An inner corner's window stays within its four squares. A corner on the edge of
            // the grid (the board's outer ring, or the edge of the visible part) sees beyond the
            // outer squares, whose extent in the image is unknown (a foreshortened outer row,
            // the board's outline, a rim, whatever hides the rest): there only pixels on the
            // two grid lines through the corner count. (Gating the inner corners too costs
            // accuracy on clean views; see BENCHMARKS.md.)
            let gate = if boundary {
                tangent(run(i, j, 1, 0)).zip(tangent(run(i, j, 0, 1))).map(|(a, b)| [a, b])
            } else {
                None
            };
            // Narrower windows are tried when a wide one fails (blur, a nearby edge of the board).
            (SUBPIX_HALF_MIN..=half).rev().find_map(|hw| refine_local(g, corners[k], hw, gate))
        })
        .collect()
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

/// Checks a predicted corner: its refined position, or `None` if there is no corner there.
type Verify<'a> = &'a dyn Fn(DVec2, f64) -> Option<DVec2>;

/// Step 4: grows grids from seeds and returns the first with the board's size; failing that,
/// the largest grid as a partial board (`true`) when it can be one (see [`classify`]).
fn assemble_grid(
    cands: &mut Vec<Candidate>,
    size: BoardSize,
    verify: Verify,
    image: (usize, usize),
) -> Result<(HashMap<Cell, usize>, bool), DetectError> {
    let mut order: Vec<usize> = (0..cands.len()).collect();
    order.sort_by(|&a, &b| cands[b].response.total_cmp(&cands[a].response));
    let mut visited = vec![false; cands.len()];
    let mut best: Option<HashMap<Cell, usize>> = None;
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
        if let Some(board) = full_window(&grid, size) {
            return Ok((board, false));
        }
        if let Some(board) = fill_holes(&grid, cands, size, verify) {
            return Ok((board, false));
        }
        if best.as_ref().is_none_or(|b| grid.len() > b.len()) {
            best = Some(grid);
        }
    }
    match best {
        Some(grid) => classify(grid, cands, size, verify, image).map(|g| (g, true)),
        None => Err(DetectError::NoCorners),
    }
}

/// Decides what the largest grid, not a whole `size` board, is:
/// * larger than the board in either orientation: a board of another size ([`DetectError::WrongSize`]);
/// * a complete rectangle of corners (at least 3×3) whose next lattice line beyond every side
///   lies well inside the image (more than [`WHOLE_MARGIN_PX`] + [`GROW_TOLERANCE`] spacings
///   from the border) and shows no corners there: the board ends there, so it is a whole
///   smaller board, [`DetectError::WrongSize`] too (a board hidden exactly along a grid line
///   reads the same way);
/// * otherwise (it touches the image border, has missing corners or a ragged outline) a part
///   of the board, usable when it meets the rule of [`BoardCorners::partial`].
fn classify(
    grid: HashMap<Cell, usize>,
    cands: &[Candidate],
    size: BoardSize,
    verify: Verify,
    image: (usize, usize),
) -> Result<HashMap<Cell, usize>, DetectError> {
    let (w, h) = bbox(&grid);
    let n = grid.len();
    // Report the grid in the user's orientation when it is transposed.
    let (fc, fr) = if (w < h) == (size.cols < size.rows) { (w, h) } else { (h, w) };
    let wrong = DetectError::WrongSize { expected: size, found_cols: fc, found_rows: fr, found: n };
    let fits = (w <= size.cols && h <= size.rows) || (w <= size.rows && h <= size.cols);
    if !fits || (n == w * h && w >= 3 && h >= 3 && ends_inside(&grid, cands, verify, image)) {
        return Err(wrong);
    }
    if n < MIN_PARTIAL_CORNERS || w.min(h) < MIN_PARTIAL_SPAN {
        return Err(DetectError::TooFewCorners { expected: size, found: n });
    }
    Ok(grid)
}

/// Whether a complete rectangular grid ends inside the image: every cell of the next lattice
/// line beyond each side (predicted as in the growth) is well inside the image, and fewer than
/// a quarter of them pass the corner test (more would mean the board goes on and the growth
/// stalled).
fn ends_inside(
    grid: &HashMap<Cell, usize>,
    cands: &[Candidate],
    verify: Verify,
    (iw, ih): (usize, usize),
) -> bool {
    let i0 = grid.keys().map(|c| c.0).min().unwrap_or(0);
    let j0 = grid.keys().map(|c| c.1).min().unwrap_or(0);
    let (w, h) = bbox(grid);
    let (w, h) = (w as i64, h as i64);
    let mut beyond: Vec<Cell> = Vec::new();
    for i in 0..w {
        beyond.push((i0 + i, j0 - 1));
        beyond.push((i0 + i, j0 + h));
    }
    for j in 0..h {
        beyond.push((i0 - 1, j0 + j));
        beyond.push((i0 + w, j0 + j));
    }
    let mut corners = 0;
    for &c in &beyond {
        let Some((p, spacing)) = predict(grid, cands, c) else { return false };
        let m = WHOLE_MARGIN_PX + GROW_TOLERANCE * spacing;
        if !(p.x >= m && p.y >= m && p.x <= iw as f64 - 1.0 - m && p.y <= ih as f64 - 1.0 - m) {
            return false;
        }
        if verify(p, spacing).is_some_and(|q| (q - p).length() < GROW_TOLERANCE * spacing) {
            corners += 1;
        }
    }
    4 * corners < beyond.len()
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

/// Step 5: labels the grid's cells (i, j) following the crate's convention and returns the
/// corners row by row. For a whole board that is every cell; a partial grid is placed in the
/// board's index range with its bounding box at (0, 0) (or one place further along, to put a
/// dark square there), with the same rules where they apply (clockwise from rows to columns;
/// the square at even `i + j` dark when squares are visible).
fn order_grid(
    grid: &HashMap<Cell, usize>,
    cands: &[Candidate],
    size: BoardSize,
    l: &Gray,
) -> Vec<((usize, usize), DVec2)> {
    let i0 = grid.keys().map(|c| c.0).min().unwrap_or(0);
    let j0 = grid.keys().map(|c| c.1).min().unwrap_or(0);
    let (w, h) = bbox(grid);
    let at = |i: i64, j: i64| grid.get(&(i0 + i, j0 + j)).map(|&k| cands[k].p);
    // Handedness of the grown grid: the image turn from its i to its j direction, voted over
    // every corner with a neighbour along each.
    let mut turn = 0.0;
    // Mean brightness of the squares (all four corners found) at even and at odd i + j.
    let (mut even, mut odd) = ((0.0, 0), (0.0, 0));
    for j in 0..h as i64 {
        for i in 0..w as i64 {
            let Some(p) = at(i, j) else { continue };
            for (di, dj) in [(1, 1), (1, -1), (-1, 1), (-1, -1)] {
                if let (Some(a), Some(b)) = (at(i + di, j), at(i, j + dj)) {
                    let (u, v) = (a - p, b - p);
                    turn += (u.x * v.y - u.y * v.x).signum() * (di * dj) as f64;
                }
            }
            if let (Some(a), Some(b), Some(c)) = (at(i + 1, j), at(i, j + 1), at(i + 1, j + 1)) {
                let m = (p + a + b + c) * 0.25;
                let v = gray::sample(l, m.x as f32, m.y as f32) as f64;
                let s = if (i + j) % 2 == 0 { &mut even } else { &mut odd };
                s.0 += v;
                s.1 += 1;
            }
        }
    }
    let even_dark = (even.1 > 0 && odd.1 > 0).then(|| (even.0 / even.1 as f64) < odd.0 / odd.1 as f64);
    // The eight symmetries of the index rectangle; keep those that fit the board, turn
    // clockwise and (where colour tells) put a dark square first.
    let mut options: Vec<Vec<((usize, usize), DVec2)>> = Vec::new();
    let mut dark_options = Vec::new();
    for transpose in [false, true] {
        let (gw, gh) = if transpose { (h, w) } else { (w, h) };
        if gw > size.cols || gh > size.rows {
            continue;
        }
        for flip_i in [false, true] {
            for flip_j in [false, true] {
                // Each of transpose, flip_i, flip_j mirrors the labelling.
                let mirrors = transpose as u8 + flip_i as u8 + flip_j as u8;
                if (turn > 0.0) != mirrors.is_multiple_of(2) {
                    continue;
                }
                // Square (0, 0) of the new labelling has raw parity gw·flip_i + gh·flip_j.
                let shift = if flip_i { gw } else { 0 } + if flip_j { gh } else { 0 };
                let mut dark_first = even_dark.is_some_and(|e| e == shift.is_multiple_of(2));
                // A grid smaller than the board may sit one place further along instead, which
                // brings a dark square to (0, 0).
                let mut at0 = (0, 0);
                if even_dark.is_some() && !dark_first && (gw < size.cols || gh < size.rows) {
                    at0 = if gw < size.cols { (1, 0) } else { (0, 1) };
                    dark_first = true;
                }
                let mut v = Vec::with_capacity(grid.len());
                for jj in 0..gh {
                    for ii in 0..gw {
                        let a = if flip_i { gw - 1 - ii } else { ii };
                        let b = if flip_j { gh - 1 - jj } else { jj };
                        let (ri, rj) = if transpose { (b, a) } else { (a, b) };
                        if let Some(p) = at(ri as i64, rj as i64) {
                            v.push(((ii + at0.0, jj + at0.1), p));
                        }
                    }
                }
                dark_options.push(dark_first);
                options.push(v);
            }
        }
    }
    if dark_options.iter().any(|&d| d) {
        options = options.into_iter().zip(&dark_options).filter(|(_, &d)| d).map(|(v, _)| v).collect();
    }
    // Ties (symmetric colouring): the first corner nearest the image's top-left.
    let first = |v: &[((usize, usize), DVec2)]| v.first().map(|c| c.1.x + c.1.y).unwrap_or(f64::INFINITY);
    options.into_iter().min_by(|a, b| first(a).total_cmp(&first(b))).unwrap_or_default()
}
