//! The insertion's settings: what a caller gives ([`InsertSettings`]), checked once into what
//! every frame of a run shares.

use std::path::PathBuf;

use inlay_composite::CompositeMode;

use crate::{bail, Result};

/// The radiance scale from the probe's light to the plate.
#[derive(Clone, Debug, PartialEq)]
pub enum Exposure {
    /// A given scale.
    Given(f32),
    /// Estimated from the plate and the local render over the ground (known albedo).
    Auto,
    /// Measured on the chessboard's white squares in the reference view.
    Board(crate::board::BoardExposureSpec),
}

impl Exposure {
    /// Parses a number, `auto` or `board` (`board` then takes `board`, which says where the
    /// chessboard is); `key` names the setting in messages.
    pub fn parse(
        text: &str,
        board: impl FnOnce() -> Result<crate::board::BoardExposureSpec>,
        key: &str,
    ) -> Result<Self> {
        let t = text.trim();
        if t.eq_ignore_ascii_case("auto") {
            return Ok(Self::Auto);
        }
        if t.eq_ignore_ascii_case("board") {
            return Ok(Self::Board(board()?));
        }
        match t.parse::<f32>() {
            Ok(v) if v.is_finite() && v > 0.0 => Ok(Self::Given(v)),
            _ => bail!("{key} must be a finite number > 0, `auto` or `board`, got {text:?}"),
        }
    }
}

/// The sequence part of an insertion (`--frames`).
#[derive(Clone, Debug)]
pub struct SequenceSettings {
    /// The frames.
    pub frames: inlay_scene::FrameRange,
    /// Frames per second of `final.mp4`.
    pub fps: f64,
    /// Encode `final.mp4` (when ffmpeg is installed and the run has several frames).
    pub video: bool,
    /// Render only band `I/N` of the one frame's layers.
    pub tile: Option<String>,
    /// Composite these merged layers instead of rendering.
    pub layers: Option<PathBuf>,
}

/// What an insertion needs, validated.
#[derive(Clone, Debug)]
pub struct InsertSettings {
    /// The scene file (local scene, objects, camera).
    pub scene: PathBuf,
    /// The plate (default: the scene's `plate`; with a sequence, its plates).
    pub background: Option<PathBuf>,
    /// The composite, or with a sequence a directory or `%04d` pattern.
    pub out: PathBuf,
    /// Overrides of the scene's render settings.
    pub overrides: crate::settings::Overrides,
    /// Also write the layers and a contact sheet here.
    pub passes: Option<PathBuf>,
    /// Differential or attenuation.
    pub mode: CompositeMode,
    /// The radiance scale.
    pub exposure: Exposure,
    /// σ in pixels of the change layer's smoothing away from the objects (0 = off).
    pub smooth: f32,
    /// The camera response of an 8-bit plate.
    pub response: Option<inlay_hdr::PlateResponse>,
    /// The sequence, if any.
    pub sequence: Option<SequenceSettings>,
}

impl InsertSettings {
    /// An insertion of `scene` into `out` with every other setting at its default: the
    /// scene's plate, differential mode, exposure 1, the default smoothing.
    pub fn new(scene: PathBuf, out: PathBuf) -> Self {
        Self {
            scene,
            background: None,
            out,
            overrides: Default::default(),
            passes: None,
            mode: CompositeMode::Differential,
            exposure: Exposure::Given(1.0),
            smooth: inlay_composite::DEFAULT_CHANGE_SIGMA_PX,
            response: None,
            sequence: None,
        }
    }
}

/// What every frame of a run shares: the compositing settings and the plate decoding.
pub(crate) struct Settings {
    /// The scene file, for messages.
    pub(super) scene_path: PathBuf,
    pub(super) mode: CompositeMode,
    pub(super) exposure: Exposure,
    pub(super) smooth: f32,
    pub(super) threads: Option<usize>,
    pub(super) response: Option<inlay_hdr::PlateResponse>,
    /// The output whose `<stem>.exposure.json` records a board exposure measurement.
    pub(super) record_out: PathBuf,
    /// Notes name the frame.
    pub(super) in_sequence: bool,
}

/// Where the plate comes from, for messages.
pub(super) fn plate_path(a: &InsertSettings, scene: &inlay_scene::LoadedScene) -> Result<PathBuf> {
    if let Some(p) = &a.background {
        return Ok(p.clone());
    }
    match &scene.file.plate {
        Some(p) => Ok(PathBuf::from(p)),
        None if scene.file.sequence.is_some() => bail!(
            "{}: the scene is a sequence (its `sequence` key): give --frames A-B, or --background PLATE for one image",
            a.scene.display()
        ),
        None => {
            bail!("{}: no plate: give --background PLATE or set the scene's `plate` key", a.scene.display())
        }
    }
}

/// The run's shared settings.
pub(super) fn settings(a: &InsertSettings) -> Result<Settings> {
    a.overrides.validate()?;
    if !(a.smooth.is_finite() && a.smooth >= 0.0) {
        bail!("--smooth must be a finite σ ≥ 0 in pixels, got {}", a.smooth);
    }
    Ok(Settings {
        scene_path: a.scene.clone(),
        mode: a.mode,
        exposure: a.exposure.clone(),
        smooth: a.smooth,
        threads: a.overrides.threads,
        response: a.response.clone(),
        record_out: a.out.clone(),
        in_sequence: a.sequence.is_some(),
    })
}

/// Applies the overrides to a loaded scene's render settings.
pub(super) fn apply_overrides(scene: &mut inlay_scene::LoadedScene, a: &InsertSettings) -> Result<()> {
    scene.file.render = a.overrides.apply(&scene.file.render)?;
    Ok(())
}
