//! The stages of the pipeline and their order, written once.

/// A stage of the pipeline.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Stage {
    /// Chessboard photos → the camera (intrinsics, distortion, the reference pose).
    Calibrate,
    /// Each mirror-ball view's bracket → a radiance map.
    Hdr,
    /// The radiance maps of the ball → an environment map in the world frame.
    Probe,
    /// Each real object's stereo pair → a point cloud in the world frame.
    Stereo,
    /// Each real object's known model registered to its points → its proxy.
    Register,
    /// Each real object with no model: its silhouettes → a visual hull as its proxy.
    Hull,
    /// Camera, environment, ground and objects → the scene file.
    Scene,
    /// The scene rendered and composited into the plate.
    Insert,
    /// The cameras of a sequence from the chessboard in its plates.
    Track,
}

/// The one name table of [`Stage`].
pub const STAGE_NAMES: inlay_core::NameTable<Stage> = inlay_core::NameTable::new(
    "stage",
    &[
        ("calibrate", Stage::Calibrate),
        ("hdr", Stage::Hdr),
        ("probe", Stage::Probe),
        ("stereo", Stage::Stereo),
        ("register", Stage::Register),
        ("hull", Stage::Hull),
        ("scene", Stage::Scene),
        ("insert", Stage::Insert),
        ("track", Stage::Track),
    ],
)
.ignore_case();

impl Stage {
    /// The order in which a project runs its stages (track runs for sequences, on its own).
    pub const ORDER: [Stage; 8] = [
        Stage::Calibrate,
        Stage::Hdr,
        Stage::Probe,
        Stage::Stereo,
        Stage::Register,
        Stage::Hull,
        Stage::Scene,
        Stage::Insert,
    ];

    /// The stage's name.
    pub fn name(self) -> &'static str {
        STAGE_NAMES.name_of(self)
    }

    /// The stage called `name`; an unknown name lists the valid ones.
    pub fn parse(name: &str) -> crate::Result<Self> {
        STAGE_NAMES.lookup(name).map_err(|e| crate::Error::Invalid(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_order() {
        for (n, s) in STAGE_NAMES.iter() {
            assert_eq!(Stage::parse(n).unwrap(), *s);
            assert_eq!(s.name(), *n);
        }
        let e = Stage::parse("calibrat").unwrap_err().to_string();
        assert!(
            e.contains("valid: calibrate, hdr, probe, stereo, register, hull, scene, insert, track"),
            "{e}"
        );
        assert_eq!(Stage::ORDER[0], Stage::Calibrate);
    }
}
