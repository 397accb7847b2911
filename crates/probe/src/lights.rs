//! Extraction of bright sources from a lat-long environment as explicit distant lights.
//!
//! Steps: (1) luminance of every pixel and its solid angle `dΩ = (2π/W)(π/H) sin θ`;
//! (2) threshold `T = max(peak_fraction · peak, background_factor · median)`; (3) connected
//! regions of pixels above `T` (8-connected, wrapping in azimuth); (4) each region's *excess*
//! over the threshold, `Σ (L − L·min(1, T/Y)) dΩ` per channel, becomes a light: direction the
//! excess-weighted mean direction, solid angle the region's, radiance excess / solid angle;
//! (5) optionally the region's pixels are scaled down to luminance `T`, so map + lights keep
//! exactly the energy of the original map (energy-conserving).

use glam::{DVec3, Vec3};
use inlay_core::color::luminance;
use inlay_core::{Image, Rgb};

use crate::error::ProbeError;

/// Default [`LightOptions::peak_fraction`] (`inlay probe --lights-threshold`).
pub const DEFAULT_PEAK_FRACTION: f32 = 0.05;
/// Default [`LightOptions::max_lights`] (`inlay probe --max-lights`).
pub const DEFAULT_MAX_LIGHTS: usize = 4;
/// Largest [`LightOptions::max_lights`] accepted.
pub const MAX_LIGHTS: usize = 64;

/// Options of [`extract_lights`].
#[derive(Clone, Debug)]
pub struct LightOptions {
    /// Threshold as a fraction of the brightest pixel's luminance.
    pub peak_fraction: f32,
    /// Threshold at least this multiple of the median luminance.
    pub background_factor: f32,
    /// Regions holding less than this fraction of the map's total excess energy are ignored.
    pub min_energy_fraction: f32,
    /// At most this many lights (the most energetic).
    pub max_lights: usize,
    /// Remove the extracted energy from the map.
    pub remove: bool,
}

impl Default for LightOptions {
    fn default() -> Self {
        Self {
            peak_fraction: DEFAULT_PEAK_FRACTION,
            background_factor: 20.0,
            min_energy_fraction: 0.01,
            max_lights: DEFAULT_MAX_LIGHTS,
            remove: true,
        }
    }
}

/// A distant light, in the JSON shape of the scene's `lights` entries
/// (`{"type": "distant", "direction", "solid_angle_sr", "radiance"}`).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "type", rename = "distant")]
pub struct ExtractedLight {
    /// Unit direction from the scene towards the light (world frame of the map).
    pub direction: [f64; 3],
    /// Solid angle of the source region, steradians.
    pub solid_angle_sr: f64,
    /// Mean radiance over the solid angle (excess over the threshold), linear RGB.
    pub radiance: [f32; 3],
    /// Pixels in the region.
    #[serde(default)]
    pub pixels: usize,
}

impl ExtractedLight {
    /// Illuminance (luminance-weighted irradiance) the light gives a surface facing it:
    /// `Y(radiance) · solid_angle` (small-source approximation, cos ≈ 1 over the disc).
    pub fn illuminance(&self) -> f64 {
        luminance(Vec3::from_array(self.radiance)) as f64 * self.solid_angle_sr
    }

    /// Scales the radiance so that [`ExtractedLight::illuminance`] equals `target`, e.g. for a
    /// sun that clipped in every exposure and is known (measured) to give `target`. Errors on
    /// a non-positive target or a black light.
    pub fn rescale_to_illuminance(&mut self, target: f64) -> Result<f64, ProbeError> {
        let now = self.illuminance();
        if !(target.is_finite() && target > 0.0) {
            return Err(ProbeError::Invalid(format!("illuminance {target} must be positive")));
        }
        if now.is_nan() || now <= 0.0 {
            return Err(ProbeError::Invalid("the light is black; cannot rescale it".into()));
        }
        let k = target / now;
        self.radiance = self.radiance.map(|r| (r as f64 * k) as f32);
        Ok(k)
    }

    /// Radiant intensity integrated over the disc: `radiance · solid_angle`, per channel.
    pub fn energy(&self) -> [f64; 3] {
        self.radiance.map(|r| r as f64 * self.solid_angle_sr)
    }
}

/// Extracts bright regions of a lat-long map as lights (see the module docs). Returns the lights
/// (most energetic first) and the map with their energy removed (a copy of the input when
/// `opts.remove` is false).
pub fn extract_lights(
    env: &Image<Rgb>,
    opts: &LightOptions,
) -> Result<(Vec<ExtractedLight>, Image<Rgb>), ProbeError> {
    let (w, h) = (env.width, env.height);
    if w == 0 || h == 0 || env.data.len() != w * h {
        return Err(ProbeError::Invalid("empty environment map".into()));
    }
    let t = opts.peak_fraction;
    if !(t.is_finite() && t > 0.0 && t <= 1.0) {
        return Err(ProbeError::Invalid(format!(
            "light threshold {t} must be in (0, 1] (a fraction of the peak)"
        )));
    }
    if !(1..=MAX_LIGHTS).contains(&opts.max_lights) {
        return Err(ProbeError::Invalid(format!(
            "max lights {} must be in 1..={MAX_LIGHTS}",
            opts.max_lights
        )));
    }
    if let Some(i) = env.data.iter().position(|p| !p.is_finite()) {
        return Err(ProbeError::Invalid(format!("pixel ({}, {}) is not finite", i % w, i / w)));
    }
    let lum: Vec<f32> = env.data.iter().map(|p| luminance(*p).max(0.0)).collect();
    let peak = lum.iter().copied().fold(0.0f32, f32::max);
    let mut sorted = lum.clone();
    sorted.sort_by(f32::total_cmp);
    let median = sorted[sorted.len() / 2];
    let t = (opts.peak_fraction * peak).max(opts.background_factor * median);
    let mut out = env.clone();
    if peak <= 0.0 || t >= peak {
        return Ok((Vec::new(), out));
    }
    let d_omega = |row: usize| {
        let theta = std::f64::consts::PI * (row as f64 + 0.5) / h as f64;
        (2.0 * std::f64::consts::PI / w as f64) * (std::f64::consts::PI / h as f64) * theta.sin()
    };
    // Connected regions above T (8-neighbours, azimuth wraps).
    let mut label = vec![u32::MAX; w * h];
    let mut regions: Vec<Vec<usize>> = Vec::new();
    for start in 0..w * h {
        if lum[start] <= t || label[start] != u32::MAX {
            continue;
        }
        let id = regions.len() as u32;
        let mut stack = vec![start];
        label[start] = id;
        let mut members = Vec::new();
        while let Some(i) = stack.pop() {
            members.push(i);
            let (x, y) = ((i % w) as i64, (i / w) as i64);
            for dy in -1..=1i64 {
                for dx in -1..=1i64 {
                    let ny = y + dy;
                    if ny < 0 || ny >= h as i64 {
                        continue;
                    }
                    let nx = (x + dx).rem_euclid(w as i64);
                    let j = ny as usize * w + nx as usize;
                    if label[j] == u32::MAX && lum[j] > t {
                        label[j] = id;
                        stack.push(j);
                    }
                }
            }
        }
        regions.push(members);
    }
    // Excess energy and centroid of each region.
    let mut lights: Vec<(f64, ExtractedLight, usize)> = Vec::new();
    let mut total_excess = 0.0f64;
    for (ri, members) in regions.iter().enumerate() {
        let (mut e, mut dir, mut omega) = (DVec3::ZERO, DVec3::ZERO, 0.0f64);
        for &i in members {
            let (col, row) = (i % w, i / w);
            let dw = d_omega(row);
            let p = env.data[i];
            let keep = (t / lum[i]).min(1.0);
            let excess = (p * (1.0 - keep)).as_dvec3() * dw;
            e += excess;
            let d = inlay_core::latlong::direction_from_st_f64(
                (col as f64 + 0.5) / w as f64,
                (row as f64 + 0.5) / h as f64,
            );
            dir += d * (luminance(Vec3::new(excess.x as f32, excess.y as f32, excess.z as f32)) as f64);
            omega += dw;
        }
        let ey = luminance(Vec3::new(e.x as f32, e.y as f32, e.z as f32)) as f64;
        total_excess += ey;
        if dir.length() == 0.0 || omega <= 0.0 {
            continue;
        }
        let dir = dir.normalize();
        let rad = (e / omega).as_vec3().to_array();
        lights.push((
            ey,
            ExtractedLight {
                direction: dir.to_array(),
                solid_angle_sr: omega,
                radiance: rad,
                pixels: members.len(),
            },
            ri,
        ));
    }
    lights.sort_by(|a, b| b.0.total_cmp(&a.0));
    lights.retain(|l| l.0 >= opts.min_energy_fraction as f64 * total_excess);
    lights.truncate(opts.max_lights);
    if opts.remove {
        for (_, _, ri) in &lights {
            for &i in &regions[*ri] {
                let keep = (t / lum[i]).min(1.0);
                out.data[i] = env.data[i] * keep;
            }
        }
    }
    Ok((lights.into_iter().map(|l| l.1).collect(), out))
}
