//! Smoothing of the change layer: a small Gaussian over the pixels the objects do not cover.
//!
//! At equal samples, most of a differential composite's error outside the objects is the Monte
//! Carlo noise of `objects − local` in the shadows; a Gaussian of σ ≈ 0.7 px (about a pixel
//! reconstruction filter, like Mitsuba's default σ = 0.5 px Gaussian) averages about six
//! pixels' worth of it. Only pixels at least [`OBJECT_MARGIN_PX`] + 1 px from any object
//! coverage are filtered and only they contribute, so the object's own radiance never leaks into
//! the ground around it, and the object's edge pixels and their neighbours keep their change. The filter is normalised over the contributing pixels (image
//! borders and the object's outline included), so a region without change stays exactly without
//! change: plate pixels farther than the kernel's reach from any change stay bit-identical.

use inlay_core::Rgb;

use crate::differential::Changes;
use crate::error::CompositeError;

/// The kernel is cut at this many standard deviations.
const TRUNCATE_SIGMAS: f32 = 3.0;
/// The default σ of `inlay insert`, in pixels (chosen on `insert_bunny`: it minimises the
/// non-object and shadow RMSE; see BENCHMARKS.md).
pub const DEFAULT_CHANGE_SIGMA_PX: f32 = 0.7;
/// Pixels this close (Chebyshev distance) to any object coverage are neither smoothed nor used:
/// the change next to an object's outline (contact shadow, its reflection in the ground) has the
/// steepest gradients, which a blur would flatten.
pub const OBJECT_MARGIN_PX: usize = 1;
/// The largest σ accepted (a wider filter visibly blurs contact shadows).
pub const MAX_CHANGE_SIGMA_PX: f32 = 8.0;

impl Changes {
    /// Smooths the change layer with a Gaussian of `sigma_px` pixels over the pixels away from
    /// the objects (see the module docs); `0` leaves it as it is.
    pub fn smooth_change(&mut self, sigma_px: f32) -> Result<(), CompositeError> {
        if !(sigma_px.is_finite() && (0.0..=MAX_CHANGE_SIGMA_PX).contains(&sigma_px)) {
            return Err(CompositeError::InvalidParameter {
                name: "change smoothing σ (pixels)",
                requirement: "between 0 and 8",
                value: sigma_px as f64,
            });
        }
        if sigma_px == 0.0 {
            return Ok(());
        }
        let (w, h) = (self.change.width, self.change.height);
        let id = Rgb::splat(self.mode.identity());
        let radius = (TRUNCATE_SIGMAS * sigma_px).ceil() as usize;
        let kernel: Vec<f32> = (0..=radius).map(|i| (-0.5 * (i as f32 / sigma_px).powi(2)).exp()).collect();
        // Weighted values (change − identity)·weight and the weights, of the free pixels.
        let free = free_pixels(&self.mask.data, w, h);
        let num: Vec<Rgb> = self.change.data.iter().zip(&free).map(|(c, f)| (*c - id) * *f).collect();
        // Separable passes: rows, then columns, on numerator and denominator alike.
        let (num, den) = blur_pass(&num, &free, w, h, &kernel, true);
        let (num, den) = blur_pass(&num, &den, w, h, &kernel, false);
        for (i, c) in self.change.data.iter_mut().enumerate() {
            if free[i] > 0.0 && den[i] > 0.0 {
                *c = id + num[i] / den[i];
            }
        }
        Ok(())
    }
}

/// 1 for pixels with no object coverage within [`OBJECT_MARGIN_PX`] (8-neighbourhood), else 0.
fn free_pixels(mask: &[f32], w: usize, h: usize) -> Vec<f32> {
    let r = OBJECT_MARGIN_PX;
    let mut free = vec![1.0f32; mask.len()];
    for y in 0..h {
        for x in 0..w {
            if mask[y * w + x] == 0.0 {
                continue;
            }
            for yy in y.saturating_sub(r)..=(y + r).min(h - 1) {
                for xx in x.saturating_sub(r)..=(x + r).min(w - 1) {
                    free[yy * w + xx] = 0.0;
                }
            }
        }
    }
    free
}

/// One 1-D Gaussian pass along rows (`horizontal`) or columns; kernel is one-sided.
fn blur_pass(
    num: &[Rgb],
    den: &[f32],
    w: usize,
    h: usize,
    kernel: &[f32],
    horizontal: bool,
) -> (Vec<Rgb>, Vec<f32>) {
    let r = kernel.len() - 1;
    let mut out_n = vec![Rgb::ZERO; num.len()];
    let mut out_d = vec![0.0f32; den.len()];
    let (len, lines) = if horizontal { (w, h) } else { (h, w) };
    let at = |line: usize, k: usize| if horizontal { line * w + k } else { k * w + line };
    for line in 0..lines {
        for k in 0..len {
            let (lo, hi) = (k.saturating_sub(r), (k + r).min(len - 1));
            let (mut sn, mut sd) = (Rgb::ZERO, 0.0f32);
            for j in lo..=hi {
                let wk = kernel[k.abs_diff(j)];
                let i = at(line, j);
                if den[i] != 0.0 {
                    sn += num[i] * wk;
                    sd += den[i] * wk;
                }
            }
            let o = at(line, k);
            out_n[o] = sn;
            out_d[o] = sd;
        }
    }
    (out_n, out_d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::differential::CgLayers;
    use crate::mode::CompositeMode;
    use inlay_core::Image;

    fn changes(mode: CompositeMode) -> Changes {
        let (w, h) = (40, 30);
        let local = Image::new(w, h, Rgb::splat(0.5));
        let mut objects = local.clone();
        let mut mask = Image::new(w, h, 0.0f32);
        // A noisy shadow square and a bright object beside it.
        for y in 5..15 {
            for x in 5..15 {
                *objects.get_mut(x, y) = Rgb::splat(if (x + y) % 2 == 0 { 0.1 } else { 0.3 });
            }
        }
        for y in 5..15 {
            for x in 20..25 {
                *objects.get_mut(x, y) = Rgb::splat(10.0);
                *mask.get_mut(x, y) = 1.0;
            }
        }
        Changes::from_layers(&CgLayers { objects, local, mask }, mode).unwrap()
    }

    #[test]
    fn smoothing_averages_noise_keeps_objects_out_and_far_pixels_exact() {
        for mode in [CompositeMode::Differential, CompositeMode::Attenuation] {
            let raw = changes(mode);
            let mut c = raw.clone();
            c.smooth_change(DEFAULT_CHANGE_SIGMA_PX).unwrap();
            let id = mode.identity();
            // Inside the checkered shadow the change is now close to its mean.
            let mean = match mode {
                CompositeMode::Differential => -0.3,
                CompositeMode::Attenuation => 0.4,
            };
            assert!((c.change.get(10, 10).x - mean).abs() < 0.03, "{mode:?} {}", c.change.get(10, 10));
            // The object's pixels keep their change, and it does not leak beside them.
            assert_eq!(c.change.get(22, 10), raw.change.get(22, 10));
            assert_eq!(c.change.get(18, 10).x, id, "{mode:?}: object leaked");
            assert_eq!(c.change.get(19, 10), raw.change.get(19, 10), "the object's neighbours are kept");
            // Far from any change, exactly no change.
            assert_eq!(c.change.get(35, 25).x, id);
            assert_eq!(c.change.get(5, 20).x, id);
            c.smooth_change(0.0).unwrap();
            assert!(c.smooth_change(-1.0).is_err() && c.smooth_change(f32::NAN).is_err());
        }
    }
}
