//! Differential rendering (Debevec 1998, §4) and the attenuation variant (Karsch et al. 2011).
//!
//! With `F` = the render of local scene + objects, `L` = the local scene alone (same sample
//! streams, so `F − L` is the objects' effect and not noise), `m` = the objects' sub-pixel
//! coverage and `P` = the plate:
//!
//! * differential: `final = m·F + (1 − m)·max(0, P + F − L)`;
//! * attenuation:  `final = m·F + (1 − m)·P·(F / L)`, with `F / L` taken as 1 where `L` is
//!   (nearly) black, where the ratio says nothing.

use inlay_core::{Image, Rgb};

use crate::distort::DistortionWarp;
use crate::error::{check_same_size, CompositeError};
use crate::mode::CompositeMode;

/// Local-scene radiance below which the attenuation ratio `objects / local` is not formed (the
/// ratio is taken as 1 there: a black local scene carries no shading to transfer).
pub const LOCAL_EPSILON: f32 = 1e-6;

/// The three CG layers a differential render produces, all at the render's (ideal pinhole) size.
#[derive(Clone, Debug)]
pub struct CgLayers {
    /// Local scene plus synthetic objects (`F`).
    pub objects: Image<Rgb>,
    /// The local scene alone (`L`), rendered with the same sample streams as `objects`.
    pub local: Image<Rgb>,
    /// Sub-pixel coverage of the synthetic objects in [0, 1] (`m`).
    pub mask: Image<f32>,
}

impl CgLayers {
    /// Checks that the three layers have one size and returns it.
    pub fn size(&self) -> Result<(usize, usize), CompositeError> {
        check_same_size("local", &self.local, "objects render", &self.objects)?;
        check_same_size("mask", &self.mask, "objects render", &self.objects)?;
        if self.objects.is_empty() {
            return Err(CompositeError::Empty { what: "objects render" });
        }
        Ok((self.objects.width, self.objects.height))
    }
}

/// What the synthetic objects change in the plate: everything the composite needs, and the only
/// layers that are exposure-scaled and lens-distorted (the plate itself never is).
#[derive(Clone, Debug)]
pub struct Changes {
    /// How `change` is applied.
    pub mode: CompositeMode,
    /// Radiance of the objects where they cover the pixel (`F`, used under the mask).
    pub objects: Image<Rgb>,
    /// Coverage of the objects (`m`).
    pub mask: Image<f32>,
    /// The local scene's change: `F − L` (differential) or `F / L` (attenuation).
    pub change: Image<Rgb>,
}

impl Changes {
    /// Step 2 of the flow: forms the change layer from `F` and `L`.
    pub fn from_layers(layers: &CgLayers, mode: CompositeMode) -> Result<Self, CompositeError> {
        layers.size()?;
        let change = match mode {
            // Debevec 1998: the objects' effect on the local scene is the difference of the
            // two renders; the same sample streams make it zero wherever no path met an object.
            CompositeMode::Differential => Image {
                width: layers.objects.width,
                height: layers.objects.height,
                data: layers.objects.data.iter().zip(&layers.local.data).map(|(f, l)| *f - *l).collect(),
            },
            // Karsch et al. 2011: the ratio of the renders, a per-channel attenuation (or gain),
            // guarded where the local scene is black.
            CompositeMode::Attenuation => Image {
                width: layers.objects.width,
                height: layers.objects.height,
                data: layers
                    .objects
                    .data
                    .iter()
                    .zip(&layers.local.data)
                    .map(|(f, l)| ratio(*f, *l))
                    .collect(),
            },
        };
        let mask = layers.mask.map(|m| if m.is_finite() { m.clamp(0.0, 1.0) } else { 0.0 });
        Ok(Self { mode, objects: layers.objects.clone(), mask, change })
    }

    /// Multiplies the CG radiance by `scale` to bring it to the plate's exposure (the plate's
    /// scale is kept, CONVENTIONS.md "Exposure"). A ratio is scale-free and stays as it is.
    pub fn scale_exposure(&mut self, scale: f32) -> Result<(), CompositeError> {
        if !(scale.is_finite() && scale > 0.0) {
            return Err(CompositeError::InvalidParameter {
                name: "exposure scale",
                requirement: "finite and > 0",
                value: scale as f64,
            });
        }
        for p in &mut self.objects.data {
            *p *= scale;
        }
        if self.mode == CompositeMode::Differential {
            for p in &mut self.change.data {
                *p *= scale;
            }
        }
        Ok(())
    }

    /// Restricts the local scene's change to where the local scene is modelled: `weight` is 1
    /// on pixels that see the local ground, 0 elsewhere (fractions at its edge); the change
    /// becomes `identity + (change − identity)·weight`. The objects and their mask are kept.
    pub fn limit_change(&mut self, weight: &Image<f32>) -> Result<(), CompositeError> {
        check_same_size("local-scene weight", weight, "change layer", &self.change)?;
        let id = Rgb::splat(self.mode.identity());
        for (c, w) in self.change.data.iter_mut().zip(&weight.data) {
            let w = if w.is_finite() { w.clamp(0.0, 1.0) } else { 0.0 };
            if w < 1.0 {
                *c = id + (*c - id) * w;
            }
        }
        Ok(())
    }

    /// Step 3: resamples the layers from the ideal pinhole render to the plate's distorted
    /// lens. Pixels whose ray leaves the render's frame get "no change" (mask 0, identity change).
    pub fn distort(&self, warp: &DistortionWarp) -> Result<Self, CompositeError> {
        let id = self.mode.identity();
        Ok(Self {
            mode: self.mode,
            objects: warp.warp_rgb(&self.objects, Rgb::ZERO)?,
            mask: warp.warp_scalar(&self.mask, 0.0)?,
            change: warp.warp_rgb(&self.change, Rgb::splat(id))?,
        })
    }
}

/// `f / l` per channel; 1 where `l` is below [`LOCAL_EPSILON`] or the quotient is not finite.
fn ratio(f: Rgb, l: Rgb) -> Rgb {
    let one = |f: f32, l: f32| {
        let r = f / l;
        if l > LOCAL_EPSILON && r.is_finite() {
            r.max(0.0)
        } else {
            1.0
        }
    };
    Rgb::new(one(f.x, l.x), one(f.y, l.y), one(f.z, l.z))
}

/// Step 4: composites the changes over the plate (linear radiance, never below zero).
///
/// A pixel with mask 0 and an identity change is the plate's value, bit for bit.
pub fn composite(plate: &Image<Rgb>, changes: &Changes) -> Result<Image<Rgb>, CompositeError> {
    if plate.is_empty() {
        return Err(CompositeError::Empty { what: "plate" });
    }
    check_same_size("objects render", &changes.objects, "plate", plate)?;
    check_same_size("mask", &changes.mask, "plate", plate)?;
    check_same_size("change layer", &changes.change, "plate", plate)?;
    let id = Rgb::splat(changes.mode.identity());
    let data = plate
        .data
        .iter()
        .zip(&changes.objects.data)
        .zip(changes.mask.data.iter().zip(&changes.change.data))
        .map(|((p, f), (m, c))| {
            let m = m.clamp(0.0, 1.0);
            if m == 0.0 && *c == id {
                // Untouched by the objects: keep the photograph exactly.
                return *p;
            }
            // The plate as the objects change it (background term), clamped at zero: a render's
            // difference can exceed the plate where the local scene's albedo is too bright.
            let background = match changes.mode {
                CompositeMode::Differential => (*p + *c).max(Rgb::ZERO),
                CompositeMode::Attenuation => (*p * *c).max(Rgb::ZERO),
            };
            // Where the objects cover the pixel, their own render replaces the photo.
            let object = f.max(Rgb::ZERO);
            object * m + background * (1.0 - m)
        })
        .collect();
    Ok(Image { width: plate.width, height: plate.height, data })
}

/// Debevec 1998 in one call: `m·F + (1 − m)·max(0, P + F − L)`.
pub fn differential(plate: &Image<Rgb>, layers: &CgLayers) -> Result<Image<Rgb>, CompositeError> {
    composite(plate, &Changes::from_layers(layers, CompositeMode::Differential)?)
}

/// The attenuation variant in one call: `m·F + (1 − m)·P·F / L`.
pub fn attenuation(plate: &Image<Rgb>, layers: &CgLayers) -> Result<Image<Rgb>, CompositeError> {
    composite(plate, &Changes::from_layers(layers, CompositeMode::Attenuation)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn img(w: usize, h: usize, f: impl Fn(usize, usize) -> Rgb) -> Image<Rgb> {
        Image { width: w, height: h, data: (0..w * h).map(|i| f(i % w, i / w)).collect() }
    }

    /// A plate with texture, a local render of uniform grey, and nothing changed.
    fn unchanged() -> (Image<Rgb>, CgLayers) {
        let plate = img(8, 6, |x, y| Rgb::new(0.1 * x as f32, 0.05 * y as f32 + 0.013, 0.7));
        let local = img(8, 6, |x, _| Rgb::splat(0.3 + 0.01 * x as f32));
        let layers = CgLayers { objects: local.clone(), local, mask: Image::new(8, 6, 0.0) };
        (plate, layers)
    }

    #[test]
    fn no_objects_returns_the_plate_exactly() {
        let (plate, layers) = unchanged();
        assert_eq!(differential(&plate, &layers).unwrap(), plate);
        assert_eq!(attenuation(&plate, &layers).unwrap(), plate);
    }

    #[test]
    fn a_shadow_halving_the_local_scene() {
        // The local scene renders 0.4; where the object's shadow falls the objects render
        // halves it (0.2). Attenuation halves the plate; differential subtracts 0.2.
        let (plate, mut layers) = unchanged();
        let local = Image::new(8, 6, Rgb::splat(0.4));
        layers.objects = local.clone();
        layers.local = local;
        *layers.objects.get_mut(2, 3) = Rgb::splat(0.2);
        let att = attenuation(&plate, &layers).unwrap();
        let p = *plate.get(2, 3);
        assert!((*att.get(2, 3) - p * 0.5).abs().max_element() < 1e-7);
        let dif = differential(&plate, &layers).unwrap();
        assert!((*dif.get(2, 3) - (p - Rgb::splat(0.2)).max(Rgb::ZERO)).abs().max_element() < 1e-7);
        // When the plate matches the local render, both are the same halving.
        let plate = Image::new(8, 6, Rgb::splat(0.4));
        assert!(
            (*differential(&plate, &layers).unwrap().get(2, 3) - Rgb::splat(0.2)).abs().max_element() < 1e-7
        );
        assert!(
            (*attenuation(&plate, &layers).unwrap().get(2, 3) - Rgb::splat(0.2)).abs().max_element() < 1e-7
        );
        // Every other pixel stays the plate's.
        let out = differential(&plate, &layers).unwrap();
        assert_eq!(out.data.iter().filter(|c| **c != Rgb::splat(0.4)).count(), 1);
    }

    #[test]
    fn full_coverage_shows_the_object_and_partial_blends() {
        let (plate, mut layers) = unchanged();
        *layers.objects.get_mut(1, 1) = Rgb::new(0.9, 0.1, 0.2);
        *layers.mask.get_mut(1, 1) = 1.0;
        *layers.objects.get_mut(4, 2) = Rgb::new(0.9, 0.1, 0.2);
        *layers.mask.get_mut(4, 2) = 0.25;
        for mode in [CompositeMode::Differential, CompositeMode::Attenuation] {
            let out = composite(&plate, &Changes::from_layers(&layers, mode).unwrap()).unwrap();
            assert_eq!(*out.get(1, 1), Rgb::new(0.9, 0.1, 0.2), "{mode:?}");
            // 0.25·F + 0.75·(P + F − L) (or P·F/L): the object's colour over its own effect.
            let (f, l, p) = (*layers.objects.get(4, 2), *layers.local.get(4, 2), *plate.get(4, 2));
            let bg = match mode {
                CompositeMode::Differential => (p + f - l).max(Rgb::ZERO),
                CompositeMode::Attenuation => p * f / l,
            };
            assert!((*out.get(4, 2) - (f * 0.25 + bg * 0.75)).abs().max_element() < 1e-6, "{mode:?}");
        }
    }

    #[test]
    fn never_below_zero_and_black_local_keeps_plate() {
        let plate = Image::new(2, 1, Rgb::splat(0.1));
        let layers = CgLayers {
            objects: Image::new(2, 1, Rgb::splat(0.0)),
            local: Image::from_vec(2, 1, vec![Rgb::splat(0.5), Rgb::ZERO]).unwrap(),
            mask: Image::new(2, 1, 0.0),
        };
        let d = differential(&plate, &layers).unwrap();
        assert_eq!(d.data[0], Rgb::ZERO);
        let a = attenuation(&plate, &layers).unwrap();
        assert_eq!(a.data[0], Rgb::ZERO);
        assert_eq!(a.data[1], Rgb::splat(0.1), "a black local scene has no ratio: plate kept");
    }

    #[test]
    fn exposure_scales_difference_not_ratio() {
        let (plate, mut layers) = unchanged();
        *layers.objects.get_mut(3, 3) = *layers.local.get(3, 3) * 0.5;
        let mut c = Changes::from_layers(&layers, CompositeMode::Differential).unwrap();
        c.scale_exposure(2.0).unwrap();
        let expect = *plate.get(3, 3) - *layers.local.get(3, 3);
        assert!(
            (*composite(&plate, &c).unwrap().get(3, 3) - expect.max(Rgb::ZERO)).abs().max_element() < 1e-6
        );
        let mut a = Changes::from_layers(&layers, CompositeMode::Attenuation).unwrap();
        a.scale_exposure(2.0).unwrap();
        assert!(
            (*composite(&plate, &a).unwrap().get(3, 3) - *plate.get(3, 3) * 0.5).abs().max_element() < 1e-6
        );
        assert!(c.scale_exposure(0.0).is_err() && c.scale_exposure(f32::NAN).is_err());
    }

    #[test]
    fn limiting_the_change_keeps_the_plate_outside_the_local_scene() {
        let (plate, mut layers) = unchanged();
        for p in &mut layers.objects.data {
            *p *= 0.5;
        }
        let mut weight = Image::new(8, 6, 1.0f32);
        *weight.get_mut(0, 0) = 0.0;
        *weight.get_mut(1, 0) = 0.5;
        for mode in [CompositeMode::Differential, CompositeMode::Attenuation] {
            let mut c = Changes::from_layers(&layers, mode).unwrap();
            let full = composite(&plate, &c).unwrap();
            c.limit_change(&weight).unwrap();
            let out = composite(&plate, &c).unwrap();
            assert_eq!(*out.get(0, 0), *plate.get(0, 0), "{mode:?}");
            assert_eq!(*out.get(3, 3), *full.get(3, 3), "{mode:?}");
            let (p, f, l) = (*plate.get(1, 0), *layers.objects.get(1, 0), *layers.local.get(1, 0));
            let half = match mode {
                CompositeMode::Differential => (p + (f - l) * 0.5).max(Rgb::ZERO),
                CompositeMode::Attenuation => p * (Rgb::ONE + (f / l - Rgb::ONE) * 0.5),
            };
            assert!((*out.get(1, 0) - half).abs().max_element() < 1e-6, "{mode:?}");
        }
    }

    #[test]
    fn size_mismatches_are_named() {
        let (plate, mut layers) = unchanged();
        let small = Image::new(4, 4, Rgb::ZERO);
        let e = differential(&small, &layers).unwrap_err().to_string();
        assert!(e.contains("plate") && e.contains("4x4") && e.contains("8x6"), "{e}");
        layers.mask = Image::new(3, 3, 0.0);
        let e = differential(&plate, &layers).unwrap_err().to_string();
        assert!(e.starts_with("mask is 3x3"), "{e}");
    }
}
