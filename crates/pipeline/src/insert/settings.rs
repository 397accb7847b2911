//! The insertion's settings: what a caller gives ([`InsertSettings`]), checked once into what
//! every frame of a run shares.

use std::path::{Path, PathBuf};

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
    /// The plate's relative exposure from its EXIF (`t · ISO/100 / N²`): the scale from the
    /// units of an HDR merged by `inlay hdr` (code value per unit exposure, through the same
    /// response) to a plate decoded through `--response`. The default with `--response`.
    Exif,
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
        if t.eq_ignore_ascii_case("exif") {
            return Ok(Self::Exif);
        }
        match t.parse::<f32>() {
            Ok(v) if v.is_finite() && v > 0.0 => Ok(Self::Given(v)),
            _ => bail!("{key} must be a finite number > 0, `auto`, `board` or `exif`, got {text:?}"),
        }
    }

    /// The default: with a plate response (`--response`), the plate's EXIF exposure
    /// ([`Exposure::Exif`]): the plate decoded through the response the HDR was merged with
    /// is then on the HDR's scale times that exposure; without one, 1.
    pub fn default_for(response: bool) -> Self {
        if response {
            Self::Exif
        } else {
            Self::Given(1.0)
        }
    }

    /// The name of how the scale is found, for summaries.
    pub fn source(&self) -> &'static str {
        match self {
            Self::Given(_) => "given",
            Self::Auto => "auto",
            Self::Board(_) => "board",
            Self::Exif => "exif",
        }
    }
}

/// A smaller insertion for a quick try (`--width`, `--height`, `--scale`): the camera, the
/// plate and the reference view are scaled together; what is given in plate pixels (the
/// ground polygon) is resolved at the full size first, so it stays where it was clicked.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Resize {
    /// Width and/or height in pixels; a missing one follows the camera's aspect.
    Size {
        /// Width in pixels.
        width: Option<u32>,
        /// Height in pixels.
        height: Option<u32>,
    },
    /// A factor in (0, 1] of both sides.
    Scale(f64),
}

impl Resize {
    /// Checks the flags: `--scale` or `--width`/`--height`, not both; `None` for none.
    pub fn new(width: Option<u32>, height: Option<u32>, scale: Option<f64>) -> Result<Option<Self>> {
        match (width, height, scale) {
            (None, None, None) => Ok(None),
            (_, _, Some(_)) if width.is_some() || height.is_some() => {
                bail!("give --scale or --width/--height, not both")
            }
            (_, _, Some(f)) => {
                if !(f.is_finite() && f > 0.0 && f <= 1.0) {
                    bail!("--scale must be in (0, 1] (a smaller insertion), got {f}");
                }
                Ok(Some(Self::Scale(f)))
            }
            (w, h, None) => {
                if w == Some(0) || h == Some(0) {
                    bail!("--width and --height must be at least 1 pixel");
                }
                Ok(Some(Self::Size { width: w, height: h }))
            }
        }
    }

    /// The size for a camera of `width × height`: at most that size, at least 1 pixel a side.
    pub fn size_for(self, width: u32, height: u32) -> Result<(u32, u32)> {
        let aspect = height as f64 / width as f64;
        let (w, h) = match self {
            Self::Scale(f) => ((width as f64 * f).round(), (height as f64 * f).round()),
            Self::Size { width: Some(w), height: Some(h) } => (w as f64, h as f64),
            Self::Size { width: Some(w), height: None } => (w as f64, (w as f64 * aspect).round()),
            Self::Size { width: None, height: Some(h) } => ((h as f64 / aspect).round(), h as f64),
            Self::Size { width: None, height: None } => (width as f64, height as f64),
        };
        let (w, h) = (w.max(1.0) as u32, h.max(1.0) as u32);
        if w > width || h > height {
            bail!(
                "--width/--height {w}x{h} is larger than the camera's {width}x{height}: a quick try renders smaller"
            );
        }
        Ok((w, h))
    }
}

impl std::fmt::Display for Resize {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Scale(s) => write!(f, "--scale {s}"),
            Self::Size { width, height } => {
                let w = width.map(|w| format!("--width {w}"));
                let h = height.map(|h| format!("--height {h}"));
                write!(f, "{}", [w, h].into_iter().flatten().collect::<Vec<_>>().join(" "))
            }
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
    /// Render every K-th frame in full and reproject the frames between (`--interpolate K`;
    /// None or 1: every frame in full).
    pub interpolate: Option<u32>,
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
    /// A smaller insertion (camera, plate and reference scaled together).
    pub resize: Option<Resize>,
    /// Where the rendered layers are kept as they go (per frame), for a rerun to resume.
    pub checkpoint: crate::checkpoint::Checkpointing,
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
            resize: None,
            checkpoint: Default::default(),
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
    /// A smaller insertion.
    pub(super) resize: Option<Resize>,
    /// Where the layers' checkpoints go.
    pub(super) checkpoint: crate::checkpoint::Checkpointing,
    /// The output that names them: the final (`OUT.checkpoint/`), or a sequence's
    /// `DIR/insert` (`DIR/insert.frame_NNNN.checkpoint/`).
    pub(super) checkpoint_out: PathBuf,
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
    let checkpoint_out = match &a.sequence {
        Some(_) => {
            let pattern = PathBuf::from(super::sequence::finals_pattern(&a.out)?);
            pattern.parent().map(Path::to_path_buf).unwrap_or_default().join("insert")
        }
        None => a.out.clone(),
    };
    Ok(Settings {
        checkpoint: a.checkpoint.clone(),
        checkpoint_out,
        scene_path: a.scene.clone(),
        mode: a.mode,
        exposure: a.exposure.clone(),
        smooth: a.smooth,
        threads: a.overrides.threads,
        response: a.response.clone(),
        record_out: a.out.clone(),
        in_sequence: a.sequence.is_some(),
        resize: a.resize,
    })
}

/// Applies the overrides to a loaded scene's render settings.
pub(super) fn apply_overrides(scene: &mut inlay_scene::LoadedScene, a: &InsertSettings) -> Result<()> {
    scene.file.render = a.overrides.apply(&scene.file.render)?;
    Ok(())
}
