//! Camera response recovery: `g(z) = ln X(z)`, the log exposure that produces code value `z`.
//!
//! - Debevec & Malik 1997, "Recovering High Dynamic Range Radiance Maps from Photographs"
//!   (SIGGRAPH 97), §2.1: minimise eq. 3,
//!   `Σ_i Σ_j [w(Z_ij)(g(Z_ij) − ln E_i − ln Δt_j)]² + λ Σ_z [w(z) g''(z)]²`, with `g(128) = 0`
//!   and the hat weight of eq. 4, over a set of well-spread sample pixels.
//! - Robertson, Borman & Stevenson 2003, "Estimation-theoretic approach to dynamic range
//!   enhancement using multiple exposures" (J. Electronic Imaging 12(2)), §3: alternate the
//!   maximum-likelihood irradiance `x_i = Σ_j w_ij t_j I(z_ij) / Σ_j w_ij t_j²` and the response
//!   `I(m) = mean over {(i, j): z_ij = m} of t_j x_i`, normalised to `I(128) = 1`.

use inlay_core::NameTable;
use serde::{Deserialize, Serialize};

use crate::bracket::Bracket;
use crate::error::HdrError;
use crate::linalg::cholesky_solve;

/// Number of 8-bit code values.
pub const LEVELS: usize = 256;
/// The code value whose log exposure is fixed to 0 (Debevec eq. 3's gauge; Robertson's
/// normalisation `I(128) = 1`).
pub const GAUGE_CODE: usize = 128;
/// Half-width of the window of [`Response::smooth_slope`], code values.
pub const SLOPE_WINDOW: usize = 4;
/// Default smoothness λ of Debevec eq. 3. It multiplies the squared second-difference term with
/// weights scaled to [0, 1], so it compares with the data term of one sample seen once at
/// mid-grey (`gsolve.m`'s and OpenCV's `l` correspond to `λ = l²`). It is high because with
/// evenly spaced exposures the data cannot see a ripple of `g` periodic in `ln X` with the
/// exposure step (Grossberg & Nayar 2003): only the smoothness term removes it.
pub const DEFAULT_LAMBDA: f64 = 9000.0;
/// Default number of sample pixels for Debevec's solve (the paper asks for `N(P−1) > 255`;
/// more samples average the noise, and the solve stays a 256×256 system).
pub const DEFAULT_SAMPLES: usize = 1500;
/// Candidate pixels examined per sample finally chosen.
const CANDIDATES_PER_SAMPLE: usize = 40;
/// Debevec samples whose residual exceeds this multiple of the median residual are dropped
/// before the second solve.
const OUTLIER_RESIDUAL_FACTOR: f64 = 4.0;
/// Residuals (in ln units) below this are never outliers.
const MIN_OUTLIER_RESIDUAL: f64 = 0.02;
/// Pixels Robertson's iteration uses (a regular subsample of the frame).
const ROBERTSON_PIXELS: usize = 40_000;
/// Below this slope of `I(z) / I(128)` per code value a code gets no Robertson weight.
const MIN_ROBERTSON_SLOPE: f64 = 1e-6;
/// Default Robertson iteration limit.
pub const DEFAULT_ROBERTSON_ITERATIONS: usize = 30;
/// Robertson stops when no response value changes by more than this relative amount.
pub const ROBERTSON_TOLERANCE: f64 = 1e-4;

/// Response-recovery methods.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ResponseMethod {
    /// Debevec & Malik 1997 least squares with smoothness.
    Debevec,
    /// Robertson, Borman & Stevenson 2003 iteration.
    Robertson,
}

/// The one name table of [`ResponseMethod`].
pub const RESPONSE_METHOD_NAMES: NameTable<ResponseMethod> = NameTable::new(
    "response method",
    &[("debevec", ResponseMethod::Debevec), ("robertson", ResponseMethod::Robertson)],
)
.ignore_case();

impl std::str::FromStr for ResponseMethod {
    type Err = HdrError;
    fn from_str(s: &str) -> Result<Self, HdrError> {
        Ok(RESPONSE_METHOD_NAMES.lookup(s)?)
    }
}

impl ResponseMethod {
    /// The method's name in the name table.
    pub fn name(self) -> &'static str {
        RESPONSE_METHOD_NAMES.name_of(self)
    }
}

/// A camera response curve per channel (the artifact written as `response.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Response {
    /// How the curve was obtained.
    pub method: ResponseMethod,
    /// `g_c(z) = ln X` for channels R, G, B and code values 0..=255 (`g(128) = 0`).
    pub log_exposure: [Vec<f64>; 3],
    /// Debevec's λ, when that method was used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lambda: Option<f64>,
    /// Number of sample pixels (Debevec) or pixels (Robertson) used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub samples: Option<usize>,
    /// Robertson iterations run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub iterations: Option<usize>,
}

impl Response {
    /// Checks a (loaded) response: 3 channels × 256 finite values, increasing overall.
    pub fn validate(&self) -> Result<(), HdrError> {
        for (c, g) in self.log_exposure.iter().enumerate() {
            if g.len() != LEVELS {
                return Err(HdrError::Response(format!("channel {c} has {} values, need {LEVELS}", g.len())));
            }
            if let Some(z) = g.iter().position(|v| !v.is_finite()) {
                return Err(HdrError::Response(format!(
                    "channel {c}, code {z}: value {} is not finite",
                    g[z]
                )));
            }
            if g[LEVELS - 2] <= g[1] {
                return Err(HdrError::Response(format!(
                    "channel {c} is not increasing (g(1) = {}, g(254) = {})",
                    g[1],
                    g[LEVELS - 2]
                )));
            }
        }
        Ok(())
    }

    /// `g_c(z)`.
    #[inline]
    pub fn g(&self, c: usize, z: u8) -> f64 {
        self.log_exposure[c][z as usize]
    }

    /// The slope `dg/dz` at `z` over a window of ±[SLOPE_WINDOW] codes (clamped to the ends),
    /// robust to the small ripples of a recovered curve.
    pub fn smooth_slope(&self, c: usize, z: u8) -> f64 {
        let g = &self.log_exposure[c];
        let a = (z as usize).saturating_sub(SLOPE_WINDOW);
        let b = (z as usize + SLOPE_WINDOW).min(LEVELS - 1);
        (g[b] - g[a]) / (b - a) as f64
    }

    /// The slope `dg/dz` at `z` (central differences, one-sided at the ends).
    pub fn slope(&self, c: usize, z: u8) -> f64 {
        let g = &self.log_exposure[c];
        let z = z as usize;
        match z {
            0 => g[1] - g[0],
            z if z == LEVELS - 1 => g[z] - g[z - 1],
            z => 0.5 * (g[z + 1] - g[z - 1]),
        }
    }
}

/// Debevec & Malik's hat weight (eq. 4): `z` for `z ≤ 127`, `255 − z` above; 0 at 0 and 255.
#[inline]
pub fn hat_weight(z: u8) -> f64 {
    let z = z as f64;
    if z <= 127.5 {
        z
    } else {
        255.0 - z
    }
}

/// Robertson et al.'s Gaussian-like certainty weight `exp(−4 (z − 127.5)² / 127.5²)`, set to 0
/// at the clipped code values 0 and 255.
#[inline]
pub fn robertson_weight(z: u8) -> f64 {
    if z == 0 || z == 255 {
        return 0.0;
    }
    let d = (z as f64 - 127.5) / 127.5;
    (-4.0 * d * d).exp()
}

/// Options of [`recover_response`].
#[derive(Clone, Debug)]
pub struct ResponseOptions {
    /// The method.
    pub method: ResponseMethod,
    /// Debevec smoothness λ.
    pub lambda: f64,
    /// Debevec sample pixels (target; fewer when the image has fewer distinct levels).
    pub samples: usize,
    /// Robertson iteration limit.
    pub max_iterations: usize,
}

impl Default for ResponseOptions {
    fn default() -> Self {
        Self {
            method: ResponseMethod::Debevec,
            lambda: DEFAULT_LAMBDA,
            samples: DEFAULT_SAMPLES,
            max_iterations: DEFAULT_ROBERTSON_ITERATIONS,
        }
    }
}

/// Recovers the response of the camera that took `bracket`, per channel.
pub fn recover_response(bracket: &Bracket, opts: &ResponseOptions) -> Result<Response, HdrError> {
    match opts.method {
        ResponseMethod::Debevec => {
            if !(opts.lambda.is_finite() && opts.lambda >= 0.0) {
                return Err(HdrError::Response(format!("λ = {} must be finite and ≥ 0", opts.lambda)));
            }
            let samples = select_samples(bracket, opts.samples.max(1));
            let mut log_exposure: [Vec<f64>; 3] = Default::default();
            let results: Vec<Result<Vec<f64>, HdrError>> = {
                use rayon::prelude::*;
                (0..3).into_par_iter().map(|c| debevec_channel(bracket, &samples, c, opts.lambda)).collect()
            };
            for (c, r) in results.into_iter().enumerate() {
                log_exposure[c] = r?;
            }
            let resp = Response {
                method: ResponseMethod::Debevec,
                log_exposure,
                lambda: Some(opts.lambda),
                samples: Some(samples.len()),
                iterations: None,
            };
            resp.validate()?;
            Ok(resp)
        }
        ResponseMethod::Robertson => {
            // Start from Debevec's curve: with evenly spaced exposures the data leave a component
            // of the curve that is periodic in ln X undetermined (Grossberg & Nayar 2003), and
            // Robertson's iteration, having no smoothness prior, keeps whatever its start has.
            let start = recover_response(
                bracket,
                &ResponseOptions { method: ResponseMethod::Debevec, ..opts.clone() },
            )?;
            robertson(bracket, opts.max_iterations.max(1), &start)
        }
    }
}

/// Chooses sample pixels spread over the frame and over the scene's brightness range (Debevec
/// & Malik §2.1: samples "with a reasonably even distribution of pixel values", from regions of
/// low intensity variance so that small misalignments do not matter).
///
/// Steps: (1) candidates on a regular grid inside the region every frame covers; (2) each
/// candidate's brightness key `Σ_j Σ_c Z_ij,c`, which grows monotonically with scene radiance
/// across the whole bracket; (3) the key range cut into `n` bins; (4) in each bin, the
/// candidate with the smallest local contrast in the middle frame.
pub fn select_samples(bracket: &Bracket, n: usize) -> Vec<(usize, usize)> {
    let (w, h) = (bracket.width, bracket.height);
    let margin = bracket.max_offset() + 1;
    if w <= 2 * margin || h <= 2 * margin {
        return Vec::new();
    }
    let (iw, ih) = (w - 2 * margin, h - 2 * margin);
    let want = (n * CANDIDATES_PER_SAMPLE).max(1);
    let step = ((iw * ih) as f64 / want as f64).sqrt().floor().max(1.0) as usize;
    let mid = bracket.middle();
    let mut cands: Vec<(u32, u32, usize, usize)> = Vec::new(); // (key, contrast, x, y)
    for y in (margin..h - margin).step_by(step) {
        for x in (margin..w - margin).step_by(step) {
            let mut key = 0u32;
            let mut ok = true;
            for j in 0..bracket.len() {
                match bracket.code(j, x, y) {
                    Some(p) => key += p[0] as u32 + p[1] as u32 + p[2] as u32,
                    None => ok = false,
                }
            }
            let centre = bracket.code(mid, x, y);
            let mut contrast = 0u32;
            for (dx, dy) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
                let (nx, ny) = ((x as i64 + dx) as usize, (y as i64 + dy) as usize);
                match (centre, bracket.code(mid, nx, ny)) {
                    (Some(a), Some(b)) => {
                        for c in 0..3 {
                            contrast = contrast.max((a[c] as i32 - b[c] as i32).unsigned_abs());
                        }
                    }
                    _ => ok = false,
                }
            }
            if ok {
                cands.push((key, contrast, x, y));
            }
        }
    }
    let (Some(kmin), Some(kmax)) = (cands.iter().map(|c| c.0).min(), cands.iter().map(|c| c.0).max()) else {
        return Vec::new();
    };
    let span = (kmax - kmin).max(1) as f64;
    let mut best: Vec<Option<(u32, usize, usize)>> = vec![None; n];
    for &(key, contrast, x, y) in &cands {
        let b = (((key - kmin) as f64 / span) * n as f64).min(n as f64 - 1.0) as usize;
        if best[b].is_none_or(|(c, _, _)| contrast < c) {
            best[b] = Some((contrast, x, y));
        }
    }
    best.into_iter().flatten().map(|(_, x, y)| (x, y)).collect()
}

/// Debevec & Malik eq. 3 for one channel, solved through its normal equations. The unknowns are
/// `g(0..=255)` and one `ln E_i` per sample; the `ln E` block of the normal matrix is diagonal,
/// so it is eliminated exactly (Schur complement) and only a 256×256 system is factored.
fn debevec_channel(
    bracket: &Bracket,
    samples: &[(usize, usize)],
    c: usize,
    lambda: f64,
) -> Result<Vec<f64>, HdrError> {
    // Pass 1 on all samples; pass 2 without the samples whose residual is far above the
    // median (moving objects, misregistration: they contradict the single-radiance model).
    let g = debevec_solve(bracket, samples, c, lambda)?;
    let residuals: Vec<Option<f64>> =
        samples.iter().map(|&(x, y)| sample_residual(bracket, &g, c, x, y)).collect();
    let mut sorted: Vec<f64> = residuals.iter().flatten().copied().collect();
    if sorted.len() < 8 {
        return Ok(g);
    }
    sorted.sort_by(f64::total_cmp);
    let limit = (OUTLIER_RESIDUAL_FACTOR * sorted[sorted.len() / 2]).max(MIN_OUTLIER_RESIDUAL);
    let kept: Vec<(usize, usize)> = samples
        .iter()
        .zip(&residuals)
        .filter(|(_, r)| r.is_some_and(|r| r <= limit))
        .map(|(s, _)| *s)
        .collect();
    if kept.len() == samples.len() || kept.len() < 2 {
        return Ok(g);
    }
    debevec_solve(bracket, &kept, c, lambda)
}

/// Weighted RMS residual of one sample under curve `g`: `ln E` is its weighted mean of
/// `g(Z_j) − ln Δt_j`, the residual the weighted spread around it. `None` with no weight.
fn sample_residual(bracket: &Bracket, g: &[f64], c: usize, x: usize, y: usize) -> Option<f64> {
    let mut obs = Vec::with_capacity(bracket.len());
    for j in 0..bracket.len() {
        let p = bracket.code(j, x, y)?;
        let w = hat_weight(p[c]);
        if w > 0.0 {
            obs.push((w * w, g[p[c] as usize] - bracket.frames[j].ln_exposure));
        }
    }
    let sw: f64 = obs.iter().map(|o| o.0).sum();
    if sw <= 0.0 {
        return None;
    }
    let mean = obs.iter().map(|o| o.0 * o.1).sum::<f64>() / sw;
    Some((obs.iter().map(|o| o.0 * (o.1 - mean).powi(2)).sum::<f64>() / sw).sqrt())
}

fn debevec_solve(
    bracket: &Bracket,
    samples: &[(usize, usize)],
    c: usize,
    lambda: f64,
) -> Result<Vec<f64>, HdrError> {
    const N: usize = LEVELS;
    let mut s = vec![0.0f64; N * N]; // normal matrix of g (after elimination)
    let mut r = vec![0.0f64; N]; // right-hand side for g
    let mut used = 0usize;
    let mut u: Vec<(usize, f64)> = Vec::with_capacity(bracket.len());
    for &(x, y) in samples {
        // Data rows of sample i: w_ij (g(Z_ij) − ln E_i) = w_ij ln Δt_j.
        u.clear();
        let (mut d, mut be) = (0.0f64, 0.0f64);
        for j in 0..bracket.len() {
            let Some(p) = bracket.code(j, x, y) else { continue };
            let z = p[c] as usize;
            let w = hat_weight(p[c]) / 128.0;
            let w2 = w * w;
            if w2 == 0.0 {
                continue;
            }
            let lt = bracket.frames[j].ln_exposure;
            s[z * N + z] += w2;
            r[z] += w2 * lt;
            d += w2;
            be -= w2 * lt;
            match u.iter_mut().find(|(zz, _)| *zz == z) {
                Some(e) => e.1 -= w2,
                None => u.push((z, -w2)),
            }
        }
        if d == 0.0 {
            continue; // clipped or black in every frame: says nothing about g
        }
        used += 1;
        // Eliminate ln E_i: S −= u uᵀ / d, r −= u · be / d.
        for &(za, va) in &u {
            r[za] -= va * be / d;
            for &(zb, vb) in &u {
                s[za * N + zb] -= va * vb / d;
            }
        }
    }
    if used < 2 {
        return Err(HdrError::Response(format!(
            "channel {c}: only {used} usable sample pixels (is the bracket all clipped?)"
        )));
    }
    // Smoothness rows √λ w(z) (g(z−1) − 2 g(z) + g(z+1)) = 0, z = 1..=254.
    for z in 1..N - 1 {
        let w = hat_weight(z as u8) / 128.0;
        let k = lambda * w * w;
        let idx = [z - 1, z, z + 1];
        let coef = [1.0, -2.0, 1.0];
        for a in 0..3 {
            for b in 0..3 {
                s[idx[a] * N + idx[b]] += k * coef[a] * coef[b];
            }
        }
    }
    // Gauge row g(128) = 0 (any positive weight fixes the free constant exactly).
    s[GAUGE_CODE * N + GAUGE_CODE] += 1.0;
    let g = cholesky_solve(&s, &r, N).ok_or_else(|| {
        HdrError::Response(format!(
            "channel {c}: the least-squares system is singular (too few distinct levels?)"
        ))
    })?;
    let shift = g[GAUGE_CODE];
    Ok(g.into_iter().map(|v| v - shift).collect())
}

/// Robertson et al. 2003 for all three channels on a regular subsample of the frame.
fn robertson(bracket: &Bracket, max_iterations: usize, start: &Response) -> Result<Response, HdrError> {
    let (w, h) = (bracket.width, bracket.height);
    let margin = bracket.max_offset();
    if w <= 2 * margin || h <= 2 * margin {
        return Err(HdrError::Response(format!(
            "the frames ({w}x{h}) are too small for their alignment offsets (±{margin} px)"
        )));
    }
    let (iw, ih) = (w - 2 * margin, h - 2 * margin);
    let step = (((iw * ih) as f64 / ROBERTSON_PIXELS as f64).sqrt().floor() as usize).max(1);
    let pixels: Vec<(usize, usize)> = (margin..h - margin)
        .step_by(step)
        .flat_map(|y| (margin..w - margin).step_by(step).map(move |x| (x, y)))
        .collect();
    let t: Vec<f64> = bracket.frames.iter().map(|f| f.exposure.exposure).collect();
    let p = bracket.len();
    // Gather code values once: z[i * p + j] per channel.
    let mut codes = [vec![0u8; pixels.len() * p], vec![0u8; pixels.len() * p], vec![0u8; pixels.len() * p]];
    for (i, &(x, y)) in pixels.iter().enumerate() {
        for j in 0..p {
            let px = bracket.code(j, x, y).unwrap_or([0, 0, 0]);
            for c in 0..3 {
                codes[c][i * p + j] = px[c];
            }
        }
    }
    let results: Vec<Result<(Vec<f64>, usize), HdrError>> = {
        use rayon::prelude::*;
        (0..3)
            .into_par_iter()
            .map(|c| robertson_channel(&codes[c], p, &t, &start.log_exposure[c], c, max_iterations))
            .collect()
    };
    let mut log_exposure: [Vec<f64>; 3] = Default::default();
    let mut iterations_run = 0;
    for (c, r) in results.into_iter().enumerate() {
        let (g, it) = r?;
        log_exposure[c] = g;
        iterations_run = iterations_run.max(it);
    }
    let resp = Response {
        method: ResponseMethod::Robertson,
        log_exposure,
        lambda: None,
        samples: Some(pixels.len()),
        iterations: Some(iterations_run),
    };
    resp.validate()?;
    Ok(resp)
}

/// Robertson's alternation for one channel: `z` holds the code of pixel i in frame j at
/// `i * p + j`, `t` the exposures, `start_g` the starting `ln I`.
fn robertson_channel(
    z: &[u8],
    p: usize,
    t: &[f64],
    start_g: &[f64],
    c: usize,
    max_iterations: usize,
) -> Result<(Vec<f64>, usize), HdrError> {
    let n = z.len() / p.max(1);
    let mut inv: Vec<f64> = start_g.iter().map(|g| g.exp()).collect();
    let mut x = vec![0.0f64; n];
    let mut it = 0;
    loop {
        it += 1;
        let wt = robertson_weights(&inv);
        // Step 1: irradiance of each pixel given the response.
        for (i, xi) in x.iter_mut().enumerate() {
            let (mut num, mut den) = (0.0, 0.0);
            for j in 0..p {
                let zz = z[i * p + j] as usize;
                num += wt[zz] * t[j] * inv[zz];
                den += wt[zz] * t[j] * t[j];
            }
            *xi = if den > 0.0 { num / den } else { f64::NAN };
        }
        // Step 2: response given the irradiances.
        let mut sum = vec![0.0f64; LEVELS];
        let mut cnt = vec![0usize; LEVELS];
        for (i, xi) in x.iter().enumerate() {
            if !xi.is_finite() {
                continue;
            }
            for j in 0..p {
                let zz = z[i * p + j] as usize;
                sum[zz] += t[j] * xi;
                cnt[zz] += 1;
            }
        }
        let mut next: Vec<Option<f64>> =
            (0..LEVELS).map(|m| (cnt[m] > 0 && sum[m] > 0.0).then(|| sum[m] / cnt[m] as f64)).collect();
        fill_missing_log(&mut next)
            .ok_or_else(|| HdrError::Response(format!("channel {c}: no code value observed (Robertson)")))?;
        let mut next: Vec<f64> = next.into_iter().map(|v| v.unwrap_or(1.0)).collect();
        // Keep the curve monotonic outward from the gauge (a response cannot decrease), then
        // normalise I(128) = 1.
        for m in (0..GAUGE_CODE).rev() {
            next[m] = next[m].min(next[m + 1]);
        }
        for m in GAUGE_CODE + 1..LEVELS {
            next[m] = next[m].max(next[m - 1]);
        }
        let norm = next[GAUGE_CODE];
        if !(norm > 0.0 && norm.is_finite()) {
            return Err(HdrError::Response(format!("channel {c}: Robertson diverged")));
        }
        next.iter_mut().for_each(|v| *v /= norm);
        let change = next
            .iter()
            .zip(&inv)
            .enumerate()
            .filter(|(m, _)| wt[*m] > 0.0)
            .map(|(_, (a, b))| ((a - b) / b).abs())
            .fold(0.0f64, f64::max);
        inv = next;
        if change < ROBERTSON_TOLERANCE || it >= max_iterations {
            break;
        }
    }
    Ok((inv.iter().map(|v| v.max(f64::MIN_POSITIVE).ln()).collect(), it))
}

/// Per-code certainty weights for the current inverse response `inv`: Robertson's
/// Gaussian-like weight divided by the variance of `I(z)` under constant noise in code values,
/// `(dI/dz)²` — without that factor the `t_j²` of the estimator lets nearly saturated long
/// exposures, where an S-shaped response is steep, dominate. Codes outside
/// [`MERGE_MIN_CODE`, `MERGE_MAX_CODE`] get no weight.
fn robertson_weights(inv: &[f64]) -> Vec<f64> {
    use crate::codes::{MERGE_MAX_CODE, MERGE_MIN_CODE};
    let mut w = vec![0.0; LEVELS];
    let norm = inv[GAUGE_CODE].max(f64::MIN_POSITIVE);
    for (z, wz) in w.iter_mut().enumerate() {
        if !(MERGE_MIN_CODE as usize..=MERGE_MAX_CODE as usize).contains(&z) {
            continue;
        }
        let a = z.saturating_sub(SLOPE_WINDOW);
        let b = (z + SLOPE_WINDOW).min(LEVELS - 1);
        let slope = (inv[b] - inv[a]) / (b - a) as f64 / norm;
        if slope > MIN_ROBERTSON_SLOPE {
            *wz = robertson_weight(z as u8) / (slope * slope);
        }
    }
    w
}

/// Fills unobserved entries of a positive curve by interpolating its logarithm between the
/// nearest observed neighbours (constant beyond the ends). `None` when nothing was observed.
fn fill_missing_log(v: &mut [Option<f64>]) -> Option<()> {
    let known: Vec<usize> = (0..v.len()).filter(|&i| v[i].is_some()).collect();
    let (&first, &last) = (known.first()?, known.last()?);
    let vals: Vec<Option<f64>> = v.to_vec();
    let at = |i: usize| vals[i].unwrap_or(1.0).ln();
    for (i, slot) in v.iter_mut().enumerate() {
        if slot.is_some() {
            continue;
        }
        let l = if i < first {
            at(first)
        } else if i > last {
            at(last)
        } else {
            let a = known.iter().rev().find(|&&k| k < i).copied().unwrap_or(first);
            let b = known.iter().find(|&&k| k > i).copied().unwrap_or(last);
            let f = (i - a) as f64 / (b - a).max(1) as f64;
            at(a) * (1.0 - f) + at(b) * f
        };
        *slot = Some(l.exp());
    }
    Some(())
}
