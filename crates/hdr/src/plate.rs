//! An 8-bit photo's camera response as a decoder and encoder: a plate decoded to relative
//! linear radiance through the response `inlay hdr` recovered, and a composite encoded back.

use inlay_core::{Image, Rgb};

use crate::Response;

/// An 8-bit camera response: decode `X = exp(g(z))` per channel, encode by the nearest code of
/// the monotone hull of `g`.
#[derive(Clone, Debug)]
pub struct PlateResponse {
    /// `g_c(z)` made non-decreasing (a running maximum), so that encoding can search it.
    log_exposure: [Vec<f64>; 3],
}

impl PlateResponse {
    /// The response's monotone hull.
    pub fn new(r: &Response) -> Self {
        let log_exposure = r.log_exposure.clone().map(|g| {
            let mut m = f64::NEG_INFINITY;
            g.iter()
                .map(|v| {
                    m = m.max(*v);
                    m
                })
                .collect()
        });
        Self { log_exposure }
    }

    /// The smallest decoded value of code 255 over the channels (where the plate clips).
    pub fn white(&self) -> f32 {
        self.log_exposure.iter().map(|g| g[255].exp() as f32).fold(f32::INFINITY, f32::min)
    }

    /// Linear values of 8-bit codes.
    pub fn decode(&self, codes: &Image<[u8; 3]>) -> Image<Rgb> {
        codes.map(|z| {
            Rgb::new(
                self.log_exposure[0][z[0] as usize].exp() as f32,
                self.log_exposure[1][z[1] as usize].exp() as f32,
                self.log_exposure[2][z[2] as usize].exp() as f32,
            )
        })
    }

    /// 8-bit codes of linear values: the nearest code of the hull.
    pub fn encode(&self, img: &Image<Rgb>) -> Image<[u8; 3]> {
        let code = |g: &[f64], v: f32| -> u8 {
            if !(v > 0.0) {
                return 0;
            }
            let lv = (v as f64).ln();
            // First code whose g reaches ln v, or the nearer of it and its predecessor.
            let hi = g.partition_point(|x| *x < lv).min(g.len() - 1);
            let lo = hi.saturating_sub(1);
            let best = if (lv - g[lo]).abs() <= (g[hi] - lv).abs() { lo } else { hi };
            best as u8
        };
        img.map(|c| {
            [
                code(&self.log_exposure[0], c.x),
                code(&self.log_exposure[1], c.y),
                code(&self.log_exposure[2], c.z),
            ]
        })
    }
}
