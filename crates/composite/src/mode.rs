//! The compositing modes (a closed set with one name table).

use inlay_core::NameTable;

use crate::error::CompositeError;

/// How the local scene's change is carried onto the plate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum CompositeMode {
    /// Debevec 1998: add the change in radiance, `plate + objects − local`.
    #[default]
    Differential,
    /// Karsch et al. 2011 (the RES formula): multiply by the change, `plate · objects / local`.
    /// Right for textured ground rendered with a uniform albedo: shadows darken dark and light
    /// texels in proportion and never clip to black.
    Attenuation,
}

/// The one name table of [`CompositeMode`].
pub const MODE_NAMES: NameTable<CompositeMode> = NameTable::new(
    "compositing mode",
    &[("differential", CompositeMode::Differential), ("attenuation", CompositeMode::Attenuation)],
)
.ignore_case();

impl CompositeMode {
    /// The mode called `name` (case-insensitive); the error lists the valid names.
    pub fn parse(name: &str) -> Result<Self, CompositeError> {
        Ok(MODE_NAMES.lookup(name)?)
    }

    /// The mode's name in the table.
    pub fn name(self) -> &'static str {
        MODE_NAMES.name_of(self)
    }

    /// The change value that leaves the plate as it is (0 for a difference, 1 for a ratio).
    pub fn identity(self) -> f32 {
        match self {
            CompositeMode::Differential => 0.0,
            CompositeMode::Attenuation => 1.0,
        }
    }
}

impl std::str::FromStr for CompositeMode {
    type Err = CompositeError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::parse(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_lists_valid() {
        for (n, m) in MODE_NAMES {
            assert_eq!(CompositeMode::parse(n).unwrap(), *m);
            assert_eq!(m.name(), *n);
        }
        let e = CompositeMode::parse("ratio").unwrap_err().to_string();
        assert!(e.contains("differential, attenuation"), "{e}");
    }
}
