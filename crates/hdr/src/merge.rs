//! The weighted merge of a bracket into a radiance map (Debevec & Malik 1997, eq. 6):
//! `ln E = Σ_j w(Z_j) (g(Z_j) − ln Δt_j) / Σ_j w(Z_j)`, per channel.
//!
//! The merge weight is the hat of eq. 4 with near-black and near-white code values excluded
//! ([`MERGE_MIN_CODE`], [`MERGE_MAX_CODE`]). A channel with no usable frame is *flagged*, not
//! guessed: saturated even in the shortest exposure → [`FLAG_CLIPPED`] and the value is the
//! lower bound the shortest exposure gives; black even in the longest → [`FLAG_DARK`] with the
//! upper bound of the longest.

use inlay_core::{Image, NameTable, Rgb};
use rayon::prelude::*;

use crate::bracket::Bracket;
use crate::error::HdrError;
use crate::response::{hat_weight, Response, LEVELS};

pub use crate::codes::{MERGE_MAX_CODE, MERGE_MIN_CODE};
/// Flag bit: some channel is clipped in every exposure.
pub const FLAG_CLIPPED: u8 = 1;
/// Flag bit: some channel is black in every exposure.
pub const FLAG_DARK: u8 = 2;
/// Flag bit: the pixel disagreed with the reference exposure and was taken from it alone.
pub const FLAG_GHOST: u8 = 4;
/// Noise assumed per code value for ghost detection (quantisation + sensor + compression), DN.
pub const DEGHOST_NOISE_DN: f64 = 2.0;
/// A frame disagrees with the reference when the log-radiance difference exceeds this many
/// standard deviations of the combined noise.
pub const DEGHOST_SIGMAS: f64 = 4.0;

/// How exposures are weighted in the merge (code values outside [`MERGE_MIN_CODE`,
/// `MERGE_MAX_CODE`] always get weight 0).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MergeWeighting {
    /// Debevec & Malik's hat (eq. 4).
    Hat,
    /// Inverse variance of `ln E` from one frame with constant noise in code values:
    /// `1 / g'(z)²` (the certainty idea of Robertson et al. 2003, in the log domain).
    #[default]
    Noise,
}

/// The one name table of [`MergeWeighting`].
pub const MERGE_WEIGHTING_NAMES: NameTable<MergeWeighting> =
    NameTable::new("merge weighting", &[("hat", MergeWeighting::Hat), ("noise", MergeWeighting::Noise)])
        .ignore_case();

impl std::str::FromStr for MergeWeighting {
    type Err = HdrError;
    fn from_str(s: &str) -> Result<Self, HdrError> {
        Ok(MERGE_WEIGHTING_NAMES.lookup(s)?)
    }
}

/// Smallest slope `g'(z)` used by the noise weighting (keeps weights finite on flat curves).
const MIN_SLOPE: f64 = 1e-4;

impl MergeWeighting {
    /// The weight of code value `z` of channel `c`.
    pub fn weight(self, response: &Response, c: usize, z: u8) -> f64 {
        if !(MERGE_MIN_CODE..=MERGE_MAX_CODE).contains(&z) {
            return 0.0;
        }
        match self {
            MergeWeighting::Hat => hat_weight(z),
            MergeWeighting::Noise => {
                // Where the curve does not increase it cannot be inverted: no weight.
                let s = response.smooth_slope(c, z);
                if s > 0.0 {
                    let s = s.max(MIN_SLOPE);
                    1.0 / (s * s)
                } else {
                    0.0
                }
            }
        }
    }
}

/// Options of [`merge`].
#[derive(Clone, Debug, Default)]
pub struct MergeOptions {
    /// Exposure weighting.
    pub weighting: MergeWeighting,
    /// Replace pixels that disagree with the reference exposure by the reference alone.
    pub deghost: bool,
    /// Reference frame for ghost removal (index in the caller's order); default: the frame
    /// with the most well-exposed pixels.
    pub reference: Option<usize>,
}

/// Counts of flagged pixels.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct MergeStats {
    /// Pixels with some channel clipped in every exposure.
    pub clipped_pixels: usize,
    /// Pixels with some channel black in every exposure.
    pub dark_pixels: usize,
    /// Pixels replaced by the reference exposure (ghost removal).
    pub ghost_pixels: usize,
    /// The reference frame used for ghost removal (caller's index), if any.
    pub reference: Option<usize>,
}

/// A merged radiance map with its per-pixel flags.
#[derive(Clone, Debug)]
pub struct RadianceMap {
    /// Linear radiance on the exposures' scale.
    pub radiance: Image<Rgb>,
    /// Per-pixel OR of [`FLAG_CLIPPED`], [`FLAG_DARK`], [`FLAG_GHOST`].
    pub flags: Image<u8>,
    /// Flag counts.
    pub stats: MergeStats,
}

/// Per-frame lookup tables: `ln X − ln Δt` and the merge weight for each code value.
struct Tables {
    /// `[frame][channel][z]`: g_c(z) − ln Δt_j.
    log_e: Vec<[[f32; LEVELS]; 3]>,
    /// `[channel][z]`: merge weight.
    w: [[f32; LEVELS]; 3],
}

/// The frame with the most pixels whose three channels all carry merge weight.
pub fn best_exposed_frame(bracket: &Bracket) -> usize {
    let merge_weight = |z: u8| if (MERGE_MIN_CODE..=MERGE_MAX_CODE).contains(&z) { 1.0 } else { 0.0 };
    let counts: Vec<usize> = bracket
        .frames
        .par_iter()
        .map(|f| f.exposure.image.data.iter().filter(|p| p.iter().all(|&z| merge_weight(z) > 0.0)).count())
        .collect();
    // First maximum; ties favour the shorter exposure.
    let mut best = 0;
    for (j, &n) in counts.iter().enumerate() {
        if n > counts[best] {
            best = j;
        }
    }
    best
}

/// Merges `bracket` with `response` (see the module docs).
pub fn merge(bracket: &Bracket, response: &Response, opts: &MergeOptions) -> Result<RadianceMap, HdrError> {
    response.validate()?;
    let p = bracket.len();
    let mut tables = Tables { log_e: vec![[[0.0; LEVELS]; 3]; p], w: [[0.0; LEVELS]; 3] };
    for c in 0..3 {
        for z in 0..LEVELS {
            tables.w[c][z] = opts.weighting.weight(response, c, z as u8) as f32;
        }
    }
    for (j, f) in bracket.frames.iter().enumerate() {
        for c in 0..3 {
            for z in 0..LEVELS {
                tables.log_e[j][c][z] = (response.log_exposure[c][z] - f.ln_exposure) as f32;
            }
        }
    }
    // Ghost removal reference (sorted index).
    let reference = if opts.deghost {
        Some(match opts.reference {
            Some(r) => bracket.frames.iter().position(|f| f.input_index == r).ok_or_else(|| {
                HdrError::Exposure(format!("reference frame {r} does not exist ({} frames)", p))
            })?,
            None => best_exposed_frame(bracket),
        })
    } else {
        None
    };
    // Per-frame, per-channel noise σ of ln E (slope × noise), for ghost detection.
    let sigma: Vec<[[f32; LEVELS]; 3]> = (0..p)
        .map(|_| {
            let mut s = [[0.0f32; LEVELS]; 3];
            for (c, sc) in s.iter_mut().enumerate() {
                for (z, v) in sc.iter_mut().enumerate() {
                    *v = (response.slope(c, z as u8).abs() * DEGHOST_NOISE_DN) as f32;
                }
            }
            s
        })
        .collect();
    // g at the merge limits, for "a clipped frame the reference says should not be clipped".
    let g_lo: [f32; 3] = std::array::from_fn(|c| response.g(c, MERGE_MIN_CODE) as f32);
    let g_hi: [f32; 3] = std::array::from_fn(|c| response.g(c, MERGE_MAX_CODE) as f32);
    let k = DEGHOST_SIGMAS as f32;

    let (w, h) = (bracket.width, bracket.height);
    let mut radiance = vec![Rgb::ZERO; w * h];
    let mut flags = vec![0u8; w * h];
    radiance.par_chunks_mut(w).zip(flags.par_chunks_mut(w)).enumerate().for_each(|(y, (row, frow))| {
        let mut codes = vec![None; p];
        for x in 0..w {
            for (j, slot) in codes.iter_mut().enumerate() {
                *slot = bracket.code(j, x, y);
            }
            let mut out = [0.0f32; 3];
            let mut flag = 0u8;
            for c in 0..3 {
                let (mut num, mut den) = (0.0f32, 0.0f32);
                for (j, code) in codes.iter().enumerate() {
                    if let Some(px) = code {
                        let z = px[c] as usize;
                        let wz = tables.w[c][z];
                        num += wz * tables.log_e[j][c][z];
                        den += wz;
                    }
                }
                out[c] = if den > 0.0 {
                    num / den
                } else {
                    // No usable frame: shortest covering frame clipped → clipped lower bound,
                    // otherwise the longest covering frame is black → dark upper bound.
                    let first = codes.iter().position(|c| c.is_some()).unwrap_or(0);
                    let last = codes.iter().rposition(|c| c.is_some()).unwrap_or(p - 1);
                    let zf = codes[first].map_or(0, |px| px[c]);
                    if zf > MERGE_MAX_CODE {
                        flag |= FLAG_CLIPPED;
                        tables.log_e[first][c][zf as usize]
                    } else {
                        flag |= FLAG_DARK;
                        let zl = codes[last].map_or(0, |px| px[c]);
                        tables.log_e[last][c][zl as usize]
                    }
                };
            }
            if let Some(r0) = reference {
                if let Some((r, rp)) = local_reference(&codes, r0, &tables) {
                    if ghost_at(&codes, r, rp, &tables, &sigma, &g_lo, &g_hi, k, bracket) {
                        flag |= FLAG_GHOST;
                        for c in 0..3 {
                            out[c] = tables.log_e[r][c][rp[c] as usize];
                        }
                    }
                }
            }
            row[x] = Rgb::new(out[0].exp(), out[1].exp(), out[2].exp());
            frow[x] = flag;
        }
    });
    let count = |bit: u8| flags.iter().filter(|&&f| f & bit != 0).count();
    let stats = MergeStats {
        clipped_pixels: count(FLAG_CLIPPED),
        dark_pixels: count(FLAG_DARK),
        ghost_pixels: count(FLAG_GHOST),
        reference: reference.map(|r| bracket.frames[r].input_index),
    };
    Ok(RadianceMap {
        radiance: Image { width: w, height: h, data: radiance },
        flags: Image { width: w, height: h, data: flags },
        stats,
    })
}

/// The frame that judges ghosts at one pixel: the reference frame `r0` when all its channels
/// are usable there; otherwise the nearest frame in the direction that cures its problem
/// (shorter exposures when some channel is clipped, longer when some channel is black) whose
/// channels are all usable. `None` when there is none (or the reference is both clipped and
/// black).
fn local_reference(codes: &[Option<[u8; 3]>], r0: usize, t: &Tables) -> Option<(usize, [u8; 3])> {
    let usable = |px: &[u8; 3]| px.iter().enumerate().all(|(c, &z)| t.w[c][z as usize] > 0.0);
    let rp = codes[r0]?;
    if usable(&rp) {
        return Some((r0, rp));
    }
    let clipped = rp.iter().any(|&z| z > MERGE_MAX_CODE);
    let dark = rp.iter().any(|&z| z < MERGE_MIN_CODE);
    match (clipped, dark) {
        (true, false) => (0..r0).rev().find_map(|j| codes[j].filter(usable).map(|p| (j, p))),
        (false, true) => (r0 + 1..codes.len()).find_map(|j| codes[j].filter(usable).map(|p| (j, p))),
        _ => None,
    }
}

/// True when some frame contradicts the reference frame `r` at this pixel beyond the noise:
/// both usable and `|ln E_j − ln E_r| > k·σ`, or frame j clipped/black where the reference
/// predicts a well-exposed value.
#[allow(clippy::too_many_arguments)]
#[inline]
fn ghost_at(
    codes: &[Option<[u8; 3]>],
    r: usize,
    rp: [u8; 3],
    t: &Tables,
    sigma: &[[[f32; LEVELS]; 3]],
    g_lo: &[f32; 3],
    g_hi: &[f32; 3],
    k: f32,
    bracket: &Bracket,
) -> bool {
    for (j, code) in codes.iter().enumerate() {
        let Some(px) = code else { continue };
        if j == r {
            continue;
        }
        let ln_j = bracket.frames[j].ln_exposure as f32;
        for c in 0..3 {
            let zr = rp[c] as usize;
            let zj = px[c] as usize;
            let le_r = t.log_e[r][c][zr];
            let sr = sigma[r][c][zr];
            if t.w[c][zj] > 0.0 {
                let d = t.log_e[j][c][zj] - le_r;
                let s2 = sigma[j][c][zj] * sigma[j][c][zj] + sr * sr;
                if d * d > k * k * s2 {
                    return true;
                }
            } else {
                // Predicted log exposure of frame j from the reference radiance.
                let pred = le_r + ln_j;
                if zj as u8 > MERGE_MAX_CODE && pred < g_hi[c] - k * sr {
                    return true;
                }
                if (zj as u8) < MERGE_MIN_CODE && pred > g_lo[c] + k * sr {
                    return true;
                }
            }
        }
    }
    false
}
