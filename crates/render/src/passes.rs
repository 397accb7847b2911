//! Render passes: beauty (linear radiance), alpha (geometry coverage), mask (synthetic-object
//! coverage), depth (camera z in metres), normal (world shading normal), albedo.

use glam::Vec3;
use inlay_core::{NameTable, UnknownName};
use serde::{Deserialize, Serialize};

/// The passes a render can write (the one name table of `--passes`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PassKind {
    /// Linear radiance.
    Beauty,
    /// Fraction of samples that hit geometry.
    Alpha,
    /// Fraction of samples that hit a synthetic object (not the ground).
    Mask,
    /// Camera-space depth of the first hit, metres.
    Depth,
    /// World-space shading normal of the first hit.
    Normal,
    /// Albedo of the first hit.
    Albedo,
}

/// Names of the passes.
pub const PASS_NAMES: NameTable<PassKind> = NameTable::new(
    "pass",
    &[
        ("beauty", PassKind::Beauty),
        ("alpha", PassKind::Alpha),
        ("mask", PassKind::Mask),
        ("depth", PassKind::Depth),
        ("normal", PassKind::Normal),
        ("albedo", PassKind::Albedo),
    ],
);

impl PassKind {
    /// Parses a pass name; the error lists the valid ones.
    pub fn parse(name: &str) -> Result<Self, UnknownName> {
        PASS_NAMES.lookup(name)
    }

    /// The pass's name.
    pub fn name(self) -> &'static str {
        PASS_NAMES.name_of(self)
    }
}

/// Every pass of one render.
#[derive(Clone, Debug)]
pub struct Passes {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Samples per pixel.
    pub spp: u32,
    /// False when the render was interrupted (missing tiles are zero).
    pub complete: bool,
    /// Linear radiance.
    pub beauty: Vec<Vec3>,
    /// Geometry coverage.
    pub alpha: Vec<f32>,
    /// Synthetic-object coverage.
    pub mask: Vec<f32>,
    /// Camera-space depth.
    pub depth: Vec<f32>,
    /// World shading normal.
    pub normal: Vec<Vec3>,
    /// Albedo.
    pub albedo: Vec<Vec3>,
}

impl Passes {
    /// Bytes a pixel of every pass takes, with room for the render's own per-pixel state (for
    /// the memory limit).
    pub const BYTES_PER_PIXEL: u64 = 64;

    /// Passes of `width`×`height`, all zero.
    pub fn new(width: usize, height: usize, spp: u32) -> Self {
        let n = width * height;
        Self {
            width,
            height,
            spp,
            complete: true,
            beauty: vec![Vec3::ZERO; n],
            alpha: vec![0.0; n],
            mask: vec![0.0; n],
            depth: vec![0.0; n],
            normal: vec![Vec3::ZERO; n],
            albedo: vec![Vec3::ZERO; n],
        }
    }

    /// Copies `src` into this image with its top-left corner at (x0, y0).
    pub fn blit(&mut self, src: &Passes, x0: usize, y0: usize) {
        for y in 0..src.height {
            let d = (y0 + y) * self.width + x0;
            let s = y * src.width;
            let n = src.width;
            self.beauty[d..d + n].copy_from_slice(&src.beauty[s..s + n]);
            self.alpha[d..d + n].copy_from_slice(&src.alpha[s..s + n]);
            self.mask[d..d + n].copy_from_slice(&src.mask[s..s + n]);
            self.depth[d..d + n].copy_from_slice(&src.depth[s..s + n]);
            self.normal[d..d + n].copy_from_slice(&src.normal[s..s + n]);
            self.albedo[d..d + n].copy_from_slice(&src.albedo[s..s + n]);
        }
    }

    /// The beauty pass as an image.
    pub fn beauty_image(&self) -> inlay_core::Image<inlay_core::Rgb> {
        inlay_core::Image { width: self.width, height: self.height, data: self.beauty.clone() }
    }

    /// One pass as (channel names, pixel-interleaved samples).
    pub fn channels(&self, kind: PassKind) -> (Vec<&'static str>, Vec<f32>) {
        let v3 = |v: &[Vec3]| v.iter().flat_map(|p| p.to_array()).collect::<Vec<f32>>();
        match kind {
            PassKind::Beauty => (vec!["R", "G", "B"], v3(&self.beauty)),
            PassKind::Alpha => (vec!["A"], self.alpha.clone()),
            PassKind::Mask => (vec!["Y"], self.mask.clone()),
            PassKind::Depth => (vec!["Z"], self.depth.clone()),
            PassKind::Normal => (vec!["X", "Y", "Z"], v3(&self.normal)),
            PassKind::Albedo => (vec!["R", "G", "B"], v3(&self.albedo)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pass_names_round_trip_and_unknown_lists_valid() {
        for (n, k) in PASS_NAMES {
            assert_eq!(PassKind::parse(&format!(" {n} ")).unwrap(), *k);
            assert_eq!(k.name(), *n);
        }
        let e = PassKind::parse("Beauty").unwrap_err().to_string();
        assert_eq!(e, "unknown pass \"Beauty\" (valid: beauty, alpha, mask, depth, normal, albedo)");
    }
}
