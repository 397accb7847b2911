//! Statistical comparison of renders with a reference (after Mitsuba's `test_renders.py`):
//! image means, RMSE, and an RMSE bound derived from the variances of both images; failing
//! images are written under `target/` for a person to look at.

use inlay_core::{Image, Rgb};

/// Summary of a comparison.
#[derive(Clone, Debug)]
pub struct Comparison {
    /// RMSE over all pixels and channels.
    pub rmse: f64,
    /// Mean of the image (RGB).
    pub mean: [f64; 3],
    /// Mean of the reference (RGB).
    pub mean_ref: [f64; 3],
    /// Relative difference of the luminance-like channel sum.
    pub mean_rel_diff: f64,
    /// Mean per-pixel variance assumed for the image (of one render).
    pub var: f64,
    /// Mean per-pixel variance of the reference.
    pub var_ref: f64,
    /// 99.9th percentile of per-pixel absolute error (averaged over channels).
    pub p999_abs_err: f64,
}

/// Compares `img` (variance `var` per pixel-channel mean, may be empty) with `reference`
/// (variance image `var_ref`, may be empty).
pub fn compare(
    img: &Image<Rgb>,
    reference: &Image<Rgb>,
    var: f64,
    var_ref: Option<&Image<Rgb>>,
) -> Comparison {
    assert_eq!((img.width, img.height), (reference.width, reference.height), "image sizes differ");
    let n = img.data.len() as f64;
    let mut se = 0.0;
    let mut m = [0.0f64; 3];
    let mut mr = [0.0f64; 3];
    let mut errs: Vec<f64> = Vec::with_capacity(img.data.len());
    for (a, b) in img.data.iter().zip(&reference.data) {
        let d = (*a - *b).as_dvec3();
        se += d.length_squared();
        errs.push((d.x.abs() + d.y.abs() + d.z.abs()) / 3.0);
        for c in 0..3 {
            m[c] += a[c] as f64;
            mr[c] += b[c] as f64;
        }
    }
    errs.sort_by(f64::total_cmp);
    let p999 = errs[((errs.len() as f64 * 0.999) as usize).min(errs.len() - 1)];
    let mean = m.map(|v| v / n);
    let mean_ref = mr.map(|v| v / n);
    let s: f64 = mean.iter().sum();
    let sr: f64 = mean_ref.iter().sum();
    let var_ref = var_ref
        .map(|v| v.data.iter().map(|p| p.as_dvec3().element_sum() / 3.0).sum::<f64>() / n)
        .unwrap_or(0.0);
    Comparison {
        rmse: (se / (3.0 * n)).sqrt(),
        mean,
        mean_ref,
        mean_rel_diff: (s - sr) / sr,
        var,
        var_ref,
        p999_abs_err: p999,
    }
}

/// Mean per-pixel, per-channel variance of one render estimated from two independent renders
/// `a` and `b` of the same scene: E[(a − b)²] / 2.
pub fn variance_from_pair(a: &Image<Rgb>, b: &Image<Rgb>) -> f64 {
    let n = a.data.len() as f64 * 3.0;
    a.data.iter().zip(&b.data).map(|(x, y)| (*x - *y).as_dvec3().length_squared()).sum::<f64>() / n / 2.0
}

/// The folder for images of failed comparisons: `target/test-failures/` of the workspace.
pub fn failure_dir() -> std::path::PathBuf {
    let ws = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    ws.join("target").join("test-failures")
}

/// The shared-folder finder, also at its first home here.
pub use crate::shared::shared_dir;
