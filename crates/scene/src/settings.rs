//! Render settings validated once: the one checker of [`RenderSpec`], whose errors name the
//! key the user wrote (a flag, a scene-file key or a project-file key), and overrides of a
//! scene's settings.

use crate::error::SceneError;
use crate::schema::RenderSpec;

/// Most continuations `render.split` may ask for.
pub const MAX_SPLIT: u32 = 8;

/// Where a setting came from, so an error names the key the user wrote.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SettingOrigin {
    /// Command-line flags: `--spp`, `--seed`, `--max-depth`, `--noise`, `--min-spp`,
    /// `--split`, `--shutter`, `--fps`.
    Flags,
    /// A scene file: `render.spp`, `render.noise`, … as in the file.
    Scene,
    /// A project file: `scene.spp`, `scene.max_depth`, `scene.seed`, others `scene.<name>`.
    Project,
}

/// The render settings that have a range to check (the seed has none).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Setting {
    Spp,
    MaxDepth,
    MinSpp,
    Noise,
    Split,
    Shutter,
    Fps,
}

impl SettingOrigin {
    /// The key of `setting` as written at this origin.
    fn key(self, setting: Setting) -> &'static str {
        use Setting::*;
        match (self, setting) {
            (SettingOrigin::Flags, Spp) => "--spp",
            (SettingOrigin::Flags, MaxDepth) => "--max-depth",
            (SettingOrigin::Flags, MinSpp) => "--min-spp",
            (SettingOrigin::Flags, Noise) => "--noise",
            (SettingOrigin::Flags, Split) => "--split",
            (SettingOrigin::Flags, Shutter) => "--shutter",
            (SettingOrigin::Flags, Fps) => "--fps",
            (SettingOrigin::Scene, Spp) => "render.spp",
            (SettingOrigin::Scene, MaxDepth) => "render.max_depth",
            (SettingOrigin::Scene, MinSpp) => "render.min_spp",
            (SettingOrigin::Scene, Noise) => "render.noise",
            (SettingOrigin::Scene, Split) => "render.split",
            (SettingOrigin::Scene, Shutter) => "render.shutter",
            (SettingOrigin::Scene, Fps) => "render.fps",
            (SettingOrigin::Project, Spp) => "scene.spp",
            (SettingOrigin::Project, MaxDepth) => "scene.max_depth",
            (SettingOrigin::Project, MinSpp) => "scene.min_spp",
            (SettingOrigin::Project, Noise) => "scene.noise",
            (SettingOrigin::Project, Split) => "scene.split",
            (SettingOrigin::Project, Shutter) => "scene.shutter",
            (SettingOrigin::Project, Fps) => "scene.fps",
        }
    }

    /// The error for `setting` at this origin.
    fn invalid(self, setting: Setting, message: String) -> SceneError {
        SceneError::Setting { key: self.key(setting).to_string(), message }
    }
}

/// Overrides of a scene's render settings (from flags, a project file or a caller).
#[derive(Clone, Debug, Default)]
pub struct RenderOverrides {
    /// Samples per pixel: alone, a fixed count (the noise target off); with `noise`, the most
    /// a pixel takes.
    pub spp: Option<u32>,
    /// Seed of every sample stream.
    pub seed: Option<u64>,
    /// Longest path in segments.
    pub max_depth: Option<u32>,
    /// Noise target of adaptive sampling (0 = off).
    pub noise: Option<f64>,
    /// Samples every pixel takes before the noise target is measured.
    pub min_spp: Option<u32>,
    /// Continuations of path splitting.
    pub split: Option<u32>,
    /// Shutter interval in frame units.
    pub shutter: Option<f64>,
}

fn check_spp(spp: u32, origin: SettingOrigin) -> Result<(), SceneError> {
    if spp == 0 {
        return Err(origin.invalid(Setting::Spp, "must be at least 1".into()));
    }
    Ok(())
}

fn check_max_depth(max_depth: u32, origin: SettingOrigin) -> Result<(), SceneError> {
    if max_depth == 0 {
        return Err(origin.invalid(Setting::MaxDepth, "must be at least 1 (1 = emitters only)".into()));
    }
    Ok(())
}

fn check_shutter(shutter: f64, origin: SettingOrigin) -> Result<(), SceneError> {
    if !(shutter.is_finite() && (0.0..=1.0).contains(&shutter)) {
        return Err(origin.invalid(
            Setting::Shutter,
            format!("must be in [0, 1] frames (0 = no motion blur), got {shutter}"),
        ));
    }
    Ok(())
}

fn check_fps(fps: f64, origin: SettingOrigin) -> Result<(), SceneError> {
    if !(fps.is_finite() && fps > 0.0) {
        return Err(origin.invalid(Setting::Fps, format!("must be a positive number, got {fps}")));
    }
    Ok(())
}

fn check_split(split: Option<u32>, origin: SettingOrigin) -> Result<(), SceneError> {
    match split {
        Some(n) if !(1..=MAX_SPLIT).contains(&n) => Err(origin.invalid(
            Setting::Split,
            format!("must be 1 to {MAX_SPLIT} continuations (absent = chosen per block), got {n}"),
        )),
        _ => Ok(()),
    }
}

fn check_min_spp(min_spp: u32, origin: SettingOrigin) -> Result<(), SceneError> {
    if min_spp == 0 {
        return Err(origin.invalid(Setting::MinSpp, "must be at least 1".into()));
    }
    Ok(())
}

fn check_noise(noise: f64, origin: SettingOrigin) -> Result<(), SceneError> {
    if !(noise.is_finite() && (0.0..1.0).contains(&noise)) {
        return Err(origin.invalid(
            Setting::Noise,
            format!("must be a relative error in [0, 1) (0 = every pixel takes spp), got {noise}"),
        ));
    }
    Ok(())
}

impl RenderSpec {
    /// Checks every value; the error names the key as written at `origin`.
    pub fn validate(&self, origin: SettingOrigin) -> Result<(), SceneError> {
        check_spp(self.spp, origin)?;
        check_max_depth(self.max_depth, origin)?;
        check_shutter(self.shutter, origin)?;
        check_fps(self.fps, origin)?;
        check_split(self.split, origin)?;
        check_min_spp(self.min_spp, origin)?;
        check_noise(self.noise, origin)
    }

    /// A copy with the overrides applied, each overridden value validated and named as at
    /// `origin`.
    pub fn with_overrides(
        &self,
        o: &RenderOverrides,
        origin: SettingOrigin,
    ) -> Result<RenderSpec, SceneError> {
        let mut spec = self.clone();
        if let Some(spp) = o.spp {
            check_spp(spp, origin)?;
            spec.spp = spp;
            // A sample count alone is a fixed count (`--spp N`).
            if o.noise.is_none() {
                spec.noise = 0.0;
            }
        }
        if let Some(noise) = o.noise {
            check_noise(noise, origin)?;
            spec.noise = noise;
        }
        if let Some(min_spp) = o.min_spp {
            check_min_spp(min_spp, origin)?;
            spec.min_spp = min_spp;
        }
        if let Some(seed) = o.seed {
            spec.seed = seed;
        }
        if let Some(max_depth) = o.max_depth {
            check_max_depth(max_depth, origin)?;
            spec.max_depth = max_depth;
        }
        if let Some(split) = o.split {
            check_split(Some(split), origin)?;
            spec.split = Some(split);
        }
        if let Some(shutter) = o.shutter {
            check_shutter(shutter, origin)?;
            spec.shutter = shutter;
        }
        Ok(spec)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ORIGINS: [SettingOrigin; 3] = [SettingOrigin::Flags, SettingOrigin::Scene, SettingOrigin::Project];

    /// The overrides holding one invalid value each, with the setting named.
    fn invalid_overrides() -> Vec<(Setting, RenderOverrides)> {
        let o = RenderOverrides::default;
        vec![
            (Setting::Spp, RenderOverrides { spp: Some(0), ..o() }),
            (Setting::MaxDepth, RenderOverrides { max_depth: Some(0), ..o() }),
            (Setting::MinSpp, RenderOverrides { min_spp: Some(0), ..o() }),
            (Setting::Noise, RenderOverrides { noise: Some(1.0), ..o() }),
            (Setting::Noise, RenderOverrides { noise: Some(-0.01), ..o() }),
            (Setting::Noise, RenderOverrides { noise: Some(f64::NAN), ..o() }),
            (Setting::Split, RenderOverrides { split: Some(0), ..o() }),
            (Setting::Split, RenderOverrides { split: Some(MAX_SPLIT + 1), ..o() }),
            (Setting::Shutter, RenderOverrides { shutter: Some(-0.1), ..o() }),
            (Setting::Shutter, RenderOverrides { shutter: Some(1.5), ..o() }),
            (Setting::Shutter, RenderOverrides { shutter: Some(f64::NAN), ..o() }),
        ]
    }

    #[test]
    fn each_invalid_value_is_refused_with_its_key_at_each_origin() {
        let base = RenderSpec::default();
        for origin in ORIGINS {
            for (setting, o) in invalid_overrides() {
                let key = origin.key(setting);
                let e = base.with_overrides(&o, origin).unwrap_err().to_string();
                assert!(e.starts_with(&format!("{key}: ")), "{origin:?} {o:?}: {e}");
                // The same value in the settings themselves: validate names the same key.
                let spec = base.clone();
                let applied = RenderSpec {
                    spp: o.spp.unwrap_or(spec.spp),
                    max_depth: o.max_depth.unwrap_or(spec.max_depth),
                    noise: o.noise.unwrap_or(spec.noise),
                    min_spp: o.min_spp.unwrap_or(spec.min_spp),
                    split: o.split.or(spec.split),
                    shutter: o.shutter.unwrap_or(spec.shutter),
                    ..spec
                };
                let e = applied.validate(origin).unwrap_err().to_string();
                assert!(e.starts_with(&format!("{key}: ")), "{origin:?} {o:?}: {e}");
            }
        }
    }

    #[test]
    fn keys_are_as_written_at_each_origin() {
        assert_eq!(SettingOrigin::Flags.key(Setting::Spp), "--spp");
        assert_eq!(SettingOrigin::Flags.key(Setting::MaxDepth), "--max-depth");
        assert_eq!(SettingOrigin::Scene.key(Setting::MinSpp), "render.min_spp");
        assert_eq!(SettingOrigin::Flags.key(Setting::Noise), "--noise");
        assert_eq!(SettingOrigin::Project.key(Setting::MaxDepth), "scene.max_depth");
        let bad_fps = RenderSpec { fps: 0.0, ..RenderSpec::default() };
        assert!(bad_fps.validate(SettingOrigin::Scene).unwrap_err().to_string().starts_with("render.fps: "));
    }

    #[test]
    fn valid_overrides_apply_and_others_stay() {
        let base = RenderSpec::default();
        let o = RenderOverrides {
            spp: Some(4),
            seed: Some(9),
            split: Some(MAX_SPLIT),
            shutter: Some(0.5),
            ..RenderOverrides::default()
        };
        let s = base.with_overrides(&o, SettingOrigin::Flags).unwrap();
        assert_eq!((s.spp, s.seed, s.split, s.shutter), (4, 9, Some(MAX_SPLIT), 0.5));
        // A sample count alone turns the noise target off.
        assert_eq!((s.max_depth, s.adaptive()), (base.max_depth, None));
        assert!(s.validate(SettingOrigin::Flags).is_ok());
    }

    /// The default is the noise target; `--spp N` alone is a fixed count, with `--noise` the
    /// most a pixel takes; `--noise 0` is fixed at the scene's count.
    #[test]
    fn sample_flags_choose_fixed_or_target() {
        let base = RenderSpec::default();
        let d = crate::AdaptiveSpec { min_spp: 4, noise: crate::DEFAULT_NOISE };
        assert_eq!(base.adaptive(), Some(d));
        let with = |o: RenderOverrides| base.with_overrides(&o, SettingOrigin::Flags).unwrap();
        let o = RenderOverrides::default;
        let fixed = with(RenderOverrides { spp: Some(8), ..o() });
        assert_eq!((fixed.spp, fixed.adaptive()), (8, None));
        let capped = with(RenderOverrides { spp: Some(256), noise: Some(0.01), ..o() });
        assert_eq!((capped.spp, capped.adaptive()), (256, Some(crate::AdaptiveSpec { noise: 0.01, ..d })));
        let off = with(RenderOverrides { noise: Some(0.0), ..o() });
        assert_eq!((off.spp, off.adaptive()), (base.spp, None));
        let min = with(RenderOverrides { min_spp: Some(8), ..o() });
        assert_eq!(min.adaptive(), Some(crate::AdaptiveSpec { min_spp: 8, ..d }));
    }
}
