//! Render settings a caller may override on top of a scene's `render` block (flags of the
//! CLI, `project.toml`, a studio's controls). The values are checked by the scene's one
//! checker ([`inlay_scene::RenderSpec::with_overrides`]), which names the key as the caller
//! wrote it; the worker-thread count, which no scene holds, is checked here.

use inlay_scene::{RenderOverrides, RenderSpec, SettingOrigin};

use crate::{bail, Result};

/// Overrides of a scene's render settings; `None` keeps the scene's value.
#[derive(Clone, Debug)]
pub struct Overrides {
    /// The render settings overridden (spp, seed, adaptive sampling, split, …).
    pub render: RenderOverrides,
    /// Worker threads (`--threads`; None: all cores).
    pub threads: Option<usize>,
    /// Where the values came from, for the keys in messages.
    pub origin: SettingOrigin,
}

impl Default for Overrides {
    fn default() -> Self {
        Self { render: RenderOverrides::default(), threads: None, origin: SettingOrigin::Flags }
    }
}

impl Overrides {
    /// Overrides given as command-line flags.
    pub fn flags(render: RenderOverrides, threads: Option<usize>) -> Self {
        Self { render, threads, origin: SettingOrigin::Flags }
    }

    /// Checks every value given, once, before any work.
    pub fn validate(&self) -> Result<()> {
        if let Some(t) = self.threads {
            let max = inlay_core::limits::current().threads;
            if t == 0 || t as u64 > max {
                bail!("--threads must be in 1..={max} (the `threads` limit), got {t}");
            }
        }
        RenderSpec::default().with_overrides(&self.render, self.origin)?;
        Ok(())
    }

    /// The scene's render settings with these applied.
    pub fn apply(&self, render: &RenderSpec) -> Result<RenderSpec> {
        Ok(render.with_overrides(&self.render, self.origin)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_bad_value_is_refused_with_its_key() {
        let bad = |render: RenderOverrides, threads, origin| {
            Overrides { render, threads, origin }.validate().unwrap_err().to_string()
        };
        let spp0 = RenderOverrides { spp: Some(0), ..Default::default() };
        assert!(bad(spp0.clone(), None, SettingOrigin::Flags).starts_with("--spp"));
        assert!(bad(spp0, None, SettingOrigin::Project).starts_with("scene.spp"));
        let e = bad(RenderOverrides::default(), Some(0), SettingOrigin::Flags);
        assert!(e.contains("--threads"), "{e}");
        let e = bad(
            RenderOverrides::default(),
            Some(inlay_core::limits::current().threads as usize + 1),
            SettingOrigin::Flags,
        );
        assert!(e.contains("--threads"), "{e}");
        let ok =
            Overrides::flags(RenderOverrides { spp: Some(4), seed: Some(9), ..Default::default() }, Some(2));
        let r = ok.apply(&RenderSpec::default()).unwrap();
        assert_eq!((r.spp, r.seed), (4, 9));
    }
}
