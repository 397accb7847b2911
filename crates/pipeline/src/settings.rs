//! Render settings a caller may override on top of a scene's `render` block (flags of the
//! CLI, `project.toml`, a studio's controls), validated once, here.

use inlay_scene::{AdaptiveSpec, RenderSpec};

use crate::{bail, Result};

/// The most worker threads a render may ask for.
pub const MAX_THREADS: usize = 1024;

/// Overrides of a scene's render settings; `None` keeps the scene's value.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Overrides {
    /// Samples per pixel (`--spp`).
    pub spp: Option<u32>,
    /// Seed of every sample stream (`--seed`).
    pub seed: Option<u64>,
    /// Adaptive sampling (`--adaptive STDERR --min-spp N`).
    pub adaptive: Option<AdaptiveSpec>,
    /// Worker threads (`--threads`; None: all cores).
    pub threads: Option<usize>,
}

impl Overrides {
    /// Checks every value given.
    pub fn validate(&self) -> Result<()> {
        if self.spp == Some(0) {
            bail!("--spp must be at least 1");
        }
        if let Some(t) = self.threads {
            if t == 0 || t > MAX_THREADS {
                bail!("--threads must be in 1..={MAX_THREADS}, got {t}");
            }
        }
        if let Some(a) = &self.adaptive {
            if !(a.threshold.is_finite() && a.threshold > 0.0) || a.min_spp == 0 {
                bail!("--adaptive needs a positive standard error and --min-spp at least 1");
            }
        }
        Ok(())
    }

    /// The scene's render settings with these applied.
    pub fn apply(&self, render: &RenderSpec) -> Result<RenderSpec> {
        self.validate()?;
        let mut r = render.clone();
        if let Some(spp) = self.spp {
            r.spp = spp;
        }
        if let Some(seed) = self.seed {
            r.seed = seed;
        }
        if let Some(a) = self.adaptive {
            r.adaptive = Some(a);
        }
        Ok(r)
    }
}
