//! The insert stage: a scene's synthetic objects put into its plate by differential rendering
//! (Debevec 1998) or its attenuation variant (Karsch et al. 2011), one image or every frame of
//! a sequence.

mod frame;
mod sequence;

use std::path::PathBuf;
use std::time::Instant;

use inlay_composite::CompositeMode;

use crate::{bail, Observer, Result};
pub use frame::FrameLayers;
use frame::{insert_frame, prepare_local, read_plate, write_frame};

/// The radiance scale from the probe's light to the plate.
#[derive(Clone, Debug, PartialEq)]
pub enum Exposure {
    /// A given scale.
    Given(f32),
    /// Estimated from the plate and the local render over the ground (known albedo).
    Auto,
    /// Measured on the chessboard's white squares in the reference view.
    Board(crate::board::BoardSpec),
}

impl Exposure {
    /// Parses a number, `auto` or `board` (`board` then takes `board`, which says where the
    /// chessboard is); `key` names the setting in messages.
    pub fn parse(
        text: &str,
        board: impl FnOnce() -> Result<crate::board::BoardSpec>,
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
    scene_path: PathBuf,
    mode: CompositeMode,
    exposure: Exposure,
    smooth: f32,
    threads: Option<usize>,
    response: Option<inlay_hdr::PlateResponse>,
    /// The output whose `<stem>.exposure.json` records a board exposure measurement.
    record_out: PathBuf,
    /// Notes name the frame.
    in_sequence: bool,
}

/// Where the plate comes from, for messages.
fn plate_path(a: &InsertSettings, scene: &inlay_scene::LoadedScene) -> Result<PathBuf> {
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
fn settings(a: &InsertSettings) -> Result<Settings> {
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
fn apply_overrides(scene: &mut inlay_scene::LoadedScene, a: &InsertSettings) -> Result<()> {
    scene.file.render = a.overrides.apply(&scene.file.render)?;
    Ok(())
}

/// Inserts the objects: one plate, or every frame of `s.sequence`. Returns the summary (what
/// `--json` prints). A cancelled run returns [`crate::Error::Cancelled`] saying what was kept.
pub fn run(s: &InsertSettings, observer: &dyn Observer) -> Result<serde_json::Value> {
    match &s.sequence {
        Some(seq) => sequence::run_sequence(s, seq, observer),
        None => run_single(s, observer),
    }
}

/// `inlay insert` of one plate.
fn run_single(a: &InsertSettings, observer: &dyn Observer) -> Result<serde_json::Value> {
    let t_start = Instant::now();
    inlay_io::ImageFormat::from_path(&a.out)?;
    let set = settings(a)?;
    let mut scene = inlay_scene::load_scene(&a.scene)?;
    apply_overrides(&mut scene, a)?;

    // The plate: linear radiance at the camera's size.
    let plate_file = plate_path(a, &scene)?;
    let plate = read_plate(&plate_file, &set, &scene.camera)?;
    let (cw, ch) = (scene.camera.width as usize, scene.camera.height as usize);
    let polygon = prepare_local(&mut scene, &set)?;
    let (spp, seed) = (scene.file.render.spp, scene.file.render.seed);
    let r = insert_frame(scene, &plate, polygon.as_ref(), &set, 0, observer).map_err(|e| {
        if e.is_cancelled() {
            crate::Error::Cancelled(format!("{e}: nothing written"))
        } else {
            e
        }
    })?;

    // Outputs.
    let written = write_frame(&a.out, &r, &plate, a.passes.as_deref(), set.response.as_ref())?;
    let total_s = t_start.elapsed().as_secs_f64();
    let pipeline_s = r.unit_s + r.objects_s + r.local_s + r.composite_s;
    let j = serde_json::json!({
        "scene": a.scene, "plate": plate_file, "mode": set.mode.name(), "out": written,
        "width": cw, "height": ch, "spp": spp, "seed": seed,
        "objects_render_s": r.objects_s, "local_render_s": r.local_s, "composite_s": r.composite_s,
        "unit_albedo_render_s": r.unit_s, "exposure_scale": r.scale, "smooth_sigma_px": a.smooth, "albedo": if r.albedo_img.is_some() { "plate" } else { "uniform" },
        "ground_polygon": polygon.as_ref().map(|p| p.world_points().iter().map(|v| v.to_array()).collect::<Vec<_>>()),
        "render_and_composite_s": pipeline_s, "total_s": total_s,
        "distortion_outside_px": r.outside,
    });
    let names: Vec<String> = written.iter().map(|p| p.display().to_string()).collect();
    observer.note(&format!(
        "inserted ({} mode, {}x{}, {} spp): {}objects {:.2} s + local {:.2} s + composite {:.2} s = {:.2} s \
         ({:.2} s with loading); wrote {}",
        set.mode.name(),
        cw,
        ch,
        spp,
        if r.albedo_img.is_some() {
            format!("unit-albedo local {:.2} s + ", r.unit_s)
        } else {
            String::new()
        },
        r.objects_s,
        r.local_s,
        r.composite_s,
        pipeline_s,
        total_s,
        names.join(", ")
    ));
    if r.outside > 0 {
        observer.note(&format!(
            "note: {} plate pixels see beyond the rendered frame through the lens; they keep the plate",
            r.outside
        ));
    }
    Ok(j)
}
