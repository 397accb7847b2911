//! `inlay insert`: put a scene's synthetic objects into its background photo by differential
//! rendering (Debevec 1998) or its attenuation variant (Karsch et al. 2011).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use inlay_composite::{
    composite, contact_sheet, estimate_exposure, CgLayers, Changes, CompositeMode, DistortionWarp,
    DEFAULT_CHANGE_SIGMA_PX,
};
use inlay_core::{Image, Rgb};
use inlay_render::{Passes, RenderOptions, RenderScene, Visibility};
use inlay_scene::AlbedoSource;

use super::track::TrackedFrame;

use super::render::render_with_progress;

/// Insert the scene's synthetic objects into a photograph of the real scene (the plate).
///
/// Renders the local scene alone (`local`: the ground, no objects) and with the objects
/// (`objects`) using the same sample streams, so their difference is the objects' effect and not
/// noise, plus the objects' sub-pixel coverage (`mask`), then composites in linear radiance:
/// `differential`: `mask·objects + (1 − mask)·max(0, plate + objects − local)`;
/// `attenuation`: `mask·objects + (1 − mask)·plate·objects/local`. With a lens distortion in the
/// camera the CG layers (never the plate) are distorted to the plate, so plate pixels the objects
/// do not change stay as they were.
///
/// The change layer's Monte Carlo noise is smoothed away from the objects (`--smooth`, σ in
/// pixels). The scene's `local` key may give the ground as a polygon clicked on the plate
/// (`ground_pixels`, back-projected to the ground plane; the change is limited to it) and
/// `"albedo": "plate"` for a per-pixel ground albedo measured from the plate (one more render, of
/// a unit-albedo ground), so that shadows darken a textured ground in proportion.
///
/// The plate is `--background` or the scene's `plate` key (relative to the scene file); 8-bit
/// plates are sRGB-decoded (or through `--response`). It must have the camera's size. FINAL's
/// extension picks the format; an EXR final also gets a PNG beside it (sRGB, or through the
/// plate's response).
///
/// Sequences: `--frames A-B[:STEP]` runs the same insertion for every frame of the range, each
/// with its own plate, camera and sample streams (the frame number selects them), so a frame
/// rendered alone (`--frames 7-7`) is identical to frame 7 of a whole run. The plates, cameras
/// and frame range come from the scene's `sequence` key (README: plates as `frame_%04d.png` or a
/// video through `ffmpeg`; cameras from a camera-path file, e.g. `inlay track`'s, or from the
/// chessboard in each plate), or `--background` with `%04d`. OUT is then a directory: finals are
/// `OUT/frame_0001.exr` and `.png` (or OUT is a pattern such as `out/shot_%04d.png`), with
/// `final.mp4` (H.264, yuv420p) when the run has several frames and `ffmpeg` is installed, and
/// the per-frame camera report `cameras_A-B.json` (reprojection RMS of board-tracked frames,
/// jitter). Finished frames stay written when Ctrl-C stops the run.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scene file with the local scene (ground), the objects and the camera.
    pub scene: PathBuf,
    /// Background plate (default: the scene's `plate`). With --frames it replaces the scene's
    /// `sequence.plates`: a pattern with %04d, a video (through ffmpeg), or one image for all.
    #[arg(long)]
    pub background: Option<PathBuf>,
    /// The composite (.exr linear, also written as .png beside it; or .png/.jpg/.tif/.hdr/.pfm).
    /// With --frames: a directory, DIR/frame_0001.exr + .png per frame, DIR/final.mp4 (with
    /// ffmpeg, several frames) and the camera report DIR/cameras_A-B.json; or a pattern with
    /// %04d such as out/shot_%04d.png.
    #[arg(long)]
    pub out: PathBuf,
    /// Samples per pixel (default: the scene's `render.spp`).
    #[arg(long)]
    pub spp: Option<u32>,
    /// Seed of every sample stream, shared by both renders (default: the scene's `render.seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Adaptive sampling (default: the scene's `render.adaptive`, else off): every pixel takes
    /// `--min-spp` samples, then more (doubling, up to `--spp`) until the composite's standard
    /// error (luminance, linear radiance) is at most this. Pixels whose paths never meet an
    /// object have no change to estimate and stop early; the object and its shadow take all.
    #[arg(long, value_name = "STDERR")]
    pub adaptive: Option<f64>,
    /// First-pass samples of `--adaptive`.
    #[arg(long, default_value_t = 16, requires = "adaptive")]
    pub min_spp: u32,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Also write local.exr, objects.exr, mask.exr, difference.exr (objects − local), change.exr
    /// (the change layer as composited: smoothed, limited, scaled, distorted) and
    /// contact_sheet.png here.
    #[arg(long, value_name = "DIR")]
    pub passes: Option<PathBuf>,
    /// Compositing: differential or attenuation.
    #[arg(long, default_value = "differential")]
    pub mode: String,
    /// Multiplies the rendered radiance to match the plate's exposure: a number, `auto` to
    /// estimate it from the plate and the local render over the ground (known albedo), or
    /// `board` to measure it on the chessboard's white squares in the reference view
    /// (`--reference`, `--board`, `--square`, `--reflectance`; recorded in FINAL.exposure.json).
    #[arg(long, default_value = "1")]
    pub exposure: String,
    /// The flags of `--exposure board`.
    #[command(flatten)]
    pub board_exposure: super::board_exposure::BoardExposureArgs,
    /// σ in pixels of the Gaussian that smooths the change layer's noise over the pixels the
    /// objects do not cover (0 = off).
    #[arg(long, default_value_t = DEFAULT_CHANGE_SIGMA_PX)]
    pub smooth: f32,
    /// The camera response of an 8-bit plate (the `response.json` of `inlay hdr`): the plate is
    /// decoded through it instead of sRGB (relative radiance, so pair it with `--exposure auto`
    /// or a measured scale), and the 8-bit outputs are encoded through it.
    #[arg(long)]
    pub response: Option<PathBuf>,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    pub json: bool,
    /// Sequence flags (`--frames`, `--fps`, `--no-video`).
    #[command(flatten)]
    pub sequence: SequenceArgs,
}

/// The flags of `inlay insert --frames`.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct SequenceArgs {
    /// Render the frames A to B (every STEP-th; e.g. 1-24, 5-5, 1-24:2) of a sequence; OUT is a
    /// directory (or a `%04d` pattern).
    #[arg(long, value_name = "A-B[:STEP]")]
    pub frames: Option<String>,
    /// Frames per second of `final.mp4` (default 24).
    #[arg(long)]
    pub fps: Option<f64>,
    /// Do not encode `final.mp4` even when ffmpeg is installed.
    #[arg(long)]
    pub no_video: bool,
    /// With one frame (`--frames F-F`): render only band I of N of its layers (objects, local,
    /// mask) into `OUT/frame_000F.tileI.exr`, zero elsewhere; `inlay merge` sums the N tiles
    /// into the frame's layers and `--layers` composites them, identical to the whole frame.
    #[arg(long, value_name = "I/N", conflicts_with = "layers")]
    pub tile: Option<String>,
    /// With one frame (`--frames F-F`): composite these layers (the merged tiles of `--tile`)
    /// instead of rendering.
    #[arg(long, value_name = "LAYERS.exr")]
    pub layers: Option<PathBuf>,
}

/// An 8-bit camera response: decode `X = exp(g(z))` per channel, encode by the nearest code of
/// the monotone hull of `g`.
struct PlateResponse {
    /// `g_c(z)` made non-decreasing (a running maximum), so that encoding can search it.
    log_exposure: [Vec<f64>; 3],
}

impl PlateResponse {
    fn load(path: &Path) -> Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
        let r: inlay_hdr::Response = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a response JSON", path.display()))?;
        r.validate().with_context(|| path.display().to_string())?;
        let log_exposure = r.log_exposure.map(|g| {
            let mut m = f64::NEG_INFINITY;
            g.iter()
                .map(|v| {
                    m = m.max(*v);
                    m
                })
                .collect()
        });
        Ok(Self { log_exposure })
    }

    /// The smallest decoded value of code 255 over the channels (where the plate clips).
    fn white(&self) -> f32 {
        self.log_exposure.iter().map(|g| g[255].exp() as f32).fold(f32::INFINITY, f32::min)
    }

    fn decode(&self, codes: &Image<[u8; 3]>) -> Image<Rgb> {
        codes.map(|z| {
            Rgb::new(
                self.log_exposure[0][z[0] as usize].exp() as f32,
                self.log_exposure[1][z[1] as usize].exp() as f32,
                self.log_exposure[2][z[2] as usize].exp() as f32,
            )
        })
    }

    fn encode(&self, img: &Image<Rgb>) -> Image<[u8; 3]> {
        let code = |g: &[f64], v: f32| -> u8 {
            if !(v > 0.0) {
                return 0;
            }
            let lv = (v as f64).ln();
            // First code whose g reaches ln v, or the nearer of it and its predecessor.
            let hi = g.partition_point(|x| *x < lv).min(g.len() - 1);
            let lo = hi.saturating_sub(1);
            let best = if (lv - g[lo]).abs() <= (g[hi] - lv).abs() { lo } else { hi };
            best as u8
        };
        img.map(|c| {
            [
                code(&self.log_exposure[0], c.x),
                code(&self.log_exposure[1], c.y),
                code(&self.log_exposure[2], c.z),
            ]
        })
    }
}

/// Writes an image by extension; 8-bit formats go through the plate's response when given.
fn write_output(path: &Path, img: &Image<Rgb>, response: Option<&PlateResponse>) -> Result<()> {
    let format = inlay_io::ImageFormat::from_path(path)?;
    match response {
        Some(r) if !format.is_linear() => inlay_io::write_rgb8(path, &r.encode(img)),
        _ => inlay_io::write_rgb(path, img),
    }
    .with_context(|| format!("writing {}", path.display()))
}

/// The `--exposure` setting.
#[derive(Clone, Debug, PartialEq)]
enum Exposure {
    /// A given scale.
    Given(f32),
    /// Estimated from the plate and the local render.
    Auto,
    /// Measured on the chessboard of the reference view.
    Board(super::board_exposure::BoardSpec),
}

fn parse_exposure(text: &str, board: &super::board_exposure::BoardExposureArgs) -> Result<Exposure> {
    if text.trim().eq_ignore_ascii_case("auto") {
        return Ok(Exposure::Auto);
    }
    if text.trim().eq_ignore_ascii_case("board") {
        return Ok(Exposure::Board(board.spec()?));
    }
    match text.trim().parse::<f32>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(Exposure::Given(v)),
        _ => bail!("--exposure must be a finite number > 0, `auto` or `board`, got {text:?}"),
    }
}

/// Where the plate comes from, for messages.
fn plate_path(a: &Args, scene: &inlay_scene::LoadedScene) -> Result<PathBuf> {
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

fn rgb_layer(name: &str, img: &Image<Rgb>) -> inlay_io::Layer {
    inlay_io::Layer {
        name: name.to_string(),
        channels: vec!["R".into(), "G".into(), "B".into()],
        width: img.width,
        height: img.height,
        data: img.data.iter().flat_map(|p| p.to_array()).collect(),
    }
}

fn mask_layer(name: &str, img: &Image<f32>) -> inlay_io::Layer {
    inlay_io::Layer {
        name: name.to_string(),
        channels: vec!["Y".into()],
        width: img.width,
        height: img.height,
        data: img.data.clone(),
    }
}

/// A render stopped by Ctrl-C (`run` prints it and exits with status 130).
#[derive(Debug)]
struct Interrupted(String);

impl std::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Interrupted {}

/// Renders one visibility of frame `frame` of the scene; an [`Interrupted`] error if the user
/// stopped it. With `bar` (a sequence's bar over frames) the progress goes to its message;
/// otherwise to a bar of its own.
fn render_one(
    scene: &inlay_scene::LoadedScene,
    visibility: Visibility,
    threads: Option<usize>,
    frame: u32,
    bar: Option<&indicatif::ProgressBar>,
    what: &str,
) -> Result<(Passes, f64)> {
    let rs = RenderScene::build_frame(scene, visibility, frame as i64);
    let opts = RenderOptions {
        spp: scene.file.render.spp,
        seed: scene.file.render.seed,
        threads,
        frame,
        ..Default::default()
    };
    let (passes, secs) = match bar {
        None => render_with_progress(&rs, opts, what)?,
        Some(pb) => {
            let cancel = crate::util::interrupt_flag();
            let progress = |done: usize, total: usize| {
                pb.set_message(format!("frame {frame}: {what} {}%", 100 * done / total.max(1)));
            };
            let opts = RenderOptions { progress: Some(&progress), cancel: Some(&cancel), ..opts };
            let t0 = Instant::now();
            let passes = inlay_render::render(&rs, &opts)?;
            (passes, t0.elapsed().as_secs_f64())
        }
    };
    if !passes.complete {
        return Err(Interrupted(format!("interrupted while rendering {what}")).into());
    }
    Ok((passes, secs))
}

/// The two layers of an insertion, with the same seed and frame (identical sample streams per
/// pixel and sample index): the whole scene (objects and local scene) and the local scene
/// alone, in one fused pass (`inlay_render::render_differential`: a path is traced again
/// without the objects only when it met one). Returns (objects, local, seconds, 0): the
/// second time is part of the first.
fn render_layers(
    scene: &inlay_scene::LoadedScene,
    threads: Option<usize>,
    frame: u32,
    bar: Option<&indicatif::ProgressBar>,
    region: Option<inlay_render::Region>,
) -> Result<(Passes, Passes, f64, f64)> {
    let ds = inlay_render::DifferentialScene::build_frame(scene, frame as i64);
    let cancel = crate::util::interrupt_flag();
    let own_bar = bar.is_none().then(|| crate::util::progress_bar(0, "objects + local"));
    let progress = |done: usize, total: usize| match (bar, &own_bar) {
        (Some(pb), _) => {
            pb.set_message(format!("frame {frame}: objects + local {}%", 100 * done / total.max(1)))
        }
        (None, Some(pb)) => {
            pb.set_length(total as u64);
            pb.set_position(done as u64);
        }
        (None, None) => {}
    };
    let opts = RenderOptions {
        spp: scene.file.render.spp,
        seed: scene.file.render.seed,
        threads,
        frame,
        progress: Some(&progress),
        cancel: Some(&cancel),
        region,
    };
    let t0 = Instant::now();
    let (full, local) = match &scene.file.render.adaptive {
        None => inlay_render::render_differential(&ds, &opts)?,
        Some(a) => {
            let adaptive =
                inlay_render::AdaptiveOptions { min_spp: a.min_spp, threshold: a.threshold as f32 };
            let (full, local, samples) = inlay_render::render_differential_adaptive(&ds, &opts, &adaptive)?;
            let taken: Vec<u32> = samples.into_iter().filter(|&n| n > 0).collect();
            let mean = taken.iter().map(|&n| n as f64).sum::<f64>() / taken.len().max(1) as f64;
            let full_spp = taken.iter().filter(|&&n| n == opts.spp).count();
            eprintln!(
                "adaptive sampling: {mean:.1} samples per pixel on average ({} to {}; {full_spp} of {} pixels at the maximum)",
                adaptive.min_spp.min(opts.spp),
                opts.spp,
                taken.len()
            );
            (full, local)
        }
    };
    let secs = t0.elapsed().as_secs_f64();
    if let Some(pb) = &own_bar {
        pb.finish_and_clear();
    }
    if !full.complete {
        return Err(Interrupted("interrupted while rendering objects + local".into()).into());
    }
    Ok((full, local, secs, 0.0))
}

/// Writes the intermediate layers and the contact sheet into `dir`; returns the files.
fn write_pass_dir(
    dir: &Path,
    layers: &CgLayers,
    changes: &Changes,
    plate: &Image<Rgb>,
    fin: &Image<Rgb>,
) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let diff = Image {
        width: layers.objects.width,
        height: layers.objects.height,
        data: layers.objects.data.iter().zip(&layers.local.data).map(|(f, l)| *f - *l).collect(),
    };
    let mut written = Vec::new();
    for (name, layer) in [
        ("local", rgb_layer("beauty", &layers.local)),
        ("objects", rgb_layer("beauty", &layers.objects)),
        ("mask", mask_layer("mask", &layers.mask)),
        ("difference", rgb_layer("beauty", &diff)),
        ("change", rgb_layer("beauty", &changes.change)),
    ] {
        let p = dir.join(format!("{name}.exr"));
        inlay_io::exr_io::write_exr_layers(&p, &[layer])?;
        written.push(p);
    }
    let sheet = contact_sheet(layers, plate, fin)?;
    let p = dir.join("contact_sheet.png");
    inlay_io::write_rgb8(&p, &sheet)?;
    written.push(p);
    Ok(written)
}

/// Ground texels per side: at most this many (memory: 12 bytes a texel).
const MAX_TEXTURE_RES: usize = 2048;
/// Ground texels per side: at least this many.
const MIN_TEXTURE_RES: usize = 256;

/// The texture resolution that gives the ground's nearest visible point (the bottom row of the
/// image) about one texel per pixel footprint, within [MIN_TEXTURE_RES, MAX_TEXTURE_RES].
fn texture_resolution(camera: &inlay_core::PinholeCamera, z: f64, half: f64) -> (usize, f64) {
    let c = camera.center_world();
    let fx = camera.focal().x;
    let row = camera.height as f64 - 1.0;
    let footprint = (0..=8)
        .map(|i| {
            let d = camera.ray_direction_world(inlay_core::glam::DVec2::new(
                i as f64 / 8.0 * (camera.width as f64 - 1.0),
                row,
            ));
            let t = (z - c.z) / d.z;
            if d.z < 0.0 && t > 0.0 {
                t / fx
            } else {
                f64::INFINITY
            }
        })
        .fold(f64::INFINITY, f64::min);
    let want = (2.0 * half / footprint).ceil();
    let res = if want.is_finite() {
        (want as usize).clamp(MIN_TEXTURE_RES, MAX_TEXTURE_RES)
    } else {
        MIN_TEXTURE_RES
    };
    (res, footprint)
}

/// What every frame of a run shares: the compositing settings and the plate decoding.
struct Settings {
    /// The scene file, for messages.
    scene_path: PathBuf,
    mode: CompositeMode,
    exposure: Exposure,
    smooth: f32,
    threads: Option<usize>,
    response: Option<PlateResponse>,
    /// The output whose `<stem>.exposure.json` records a board exposure measurement.
    record_out: PathBuf,
}

/// Debevec 1998 §5: measures the ground's albedo from the plate (plate / render of a
/// unit-albedo ground, which is irradiance / π) and puts it on the ground as a texture, so that
/// rendering the local scene reproduces the plate. Returns the render time and the per-pixel
/// albedo (plate geometry).
fn albedo_from_plate(
    scene: &mut inlay_scene::LoadedScene,
    plate: &Image<Rgb>,
    set: &Settings,
    frame: u32,
    bar: Option<&indicatif::ProgressBar>,
) -> Result<(f64, Image<Rgb>)> {
    let Some(g) = scene.file.ground.clone() else {
        bail!(
            "{}: local.albedo = \"plate\" needs the scene's ground (`ground` is null)",
            set.scene_path.display()
        );
    };
    let mut unit = scene.clone();
    if let Some(ug) = unit.file.ground.as_mut() {
        ug.albedo = [1.0; 3];
        ug.texture = None;
    }
    unit.ground_texture = None;
    let (u, unit_s) = render_one(&unit, Visibility::LocalOnly, set.threads, frame, bar, "unit-albedo local")?;
    let mut u_img = u.beauty_image();
    let mut coverage = Image { width: u.width, height: u.height, data: u.alpha.clone() };
    if !scene.camera.dist.is_zero() {
        // The plate is the distorted image: bring the render to it before dividing.
        let warp = DistortionWarp::new(&scene.camera)?;
        u_img = warp.warp_rgb(&u_img, Rgb::ZERO)?;
        coverage = warp.warp_scalar(&coverage, 0.0)?;
    }
    let fallback = Rgb::from_array(g.albedo);
    let (rho, clamped) =
        inlay_scene::local::albedo_from_plate(plate, &u_img, &coverage, fallback, &set.scene_path)?;
    if clamped > 0 {
        eprintln!(
            "note: {clamped} pixels measured an albedo above {} (clamped): is the plate brighter than the light \
             predicts (exposure, --exposure)?",
            inlay_scene::local::MAX_ALBEDO
        );
    }
    let half = g.size / 2.0;
    let (res, footprint) = texture_resolution(&scene.camera, g.z, half);
    let texel = 2.0 * half / res as f64;
    if texel > 2.0 * footprint {
        eprintln!(
            "note: ground texels are {:.1} mm, coarser than the nearest pixel's {:.1} mm footprint: give a ground \
             polygon (local.ground_pixels) or a smaller ground.size",
            texel * 1e3,
            footprint * 1e3
        );
    }
    let tex = inlay_scene::local::ground_texture_from_pixels(&scene.camera, &rho, g.z, half, res, fallback);
    scene.ground_texture = Some(std::sync::Arc::new(tex));
    Ok((unit_s, rho))
}

/// A plate read as linear radiance, checked against the camera's size.
struct Plate {
    image: Image<Rgb>,
    /// True for a linear (HDR) file: it does not clip.
    linear: bool,
}

/// Reads a plate (8-bit through sRGB or `--response`), checks its size against `camera` and its
/// pixels.
fn read_plate(file: &Path, set: &Settings, camera: &inlay_core::PinholeCamera) -> Result<Plate> {
    let plate_format = inlay_io::ImageFormat::from_path(file)?;
    let image = match &set.response {
        None => inlay_io::read_rgb(file),
        Some(_) if plate_format.is_linear() => {
            bail!("--response decodes 8-bit plates, but {} is already linear radiance", file.display())
        }
        Some(r) => inlay_io::read_rgb8(file).map(|codes| r.decode(&codes)),
    }
    .with_context(|| format!("reading the plate {}", file.display()))?;
    let (cw, ch) = (camera.width as usize, camera.height as usize);
    if (image.width, image.height) != (cw, ch) {
        bail!(
            "the plate {} is {}x{} but the camera of {} is {}x{}: they must match",
            file.display(),
            image.width,
            image.height,
            set.scene_path.display(),
            cw,
            ch
        );
    }
    if image.data.iter().any(|c| !c.is_finite()) {
        bail!("the plate {} has non-finite pixels", file.display());
    }
    Ok(Plate { image, linear: plate_format.is_linear() })
}

/// The local scene's outline (Debevec 1998 §3), validated before any rendering; ground pixels
/// are back-projected through the scene's `camera`. Until the renderer's ground can be a
/// polygon, the ground square shrinks to the polygon's origin-centred bounding square and the
/// change layer is clipped to the polygon's pixels.
fn prepare_local(
    scene: &mut inlay_scene::LoadedScene,
    set: &Settings,
) -> Result<Option<inlay_scene::GroundPolygon>> {
    let polygon = inlay_scene::resolve_local_ground(scene)?;
    if let Some(poly) = &polygon {
        let Some(g) = scene.file.ground.as_mut() else {
            bail!(
                "{}: local: a ground polygon needs the scene's ground (`ground` is null)",
                set.scene_path.display()
            );
        };
        g.size = 2.0 * poly.centred_half_extent();
    }
    Ok(polygon)
}

/// `--exposure board`: the scale measured on the chessboard's white squares of the reference
/// view, recorded in `<out stem>.exposure.json`.
fn board_exposure_scale(
    scene: &inlay_scene::LoadedScene,
    spec: &super::board_exposure::BoardSpec,
    set: &Settings,
) -> Result<f32> {
    let ref_format = inlay_io::ImageFormat::from_path(&spec.reference)?;
    let (reference, clip) = match &set.response {
        _ if ref_format.is_linear() => (inlay_io::read_rgb(&spec.reference), f32::INFINITY),
        None => (inlay_io::read_rgb(&spec.reference), 1.0),
        Some(r) => (inlay_io::read_rgb8(&spec.reference).map(|c| r.decode(&c)), r.white()),
    };
    let reference =
        reference.with_context(|| format!("reading the reference view {}", spec.reference.display()))?;
    let est = super::board_exposure::estimate(scene, spec, &reference, clip, set.threads)?;
    let e = &est.exposure;
    let record_path = super::board_exposure::record_path(&set.record_out);
    eprintln!(
        "exposure: board scale {:.4} from {} white squares (spread {:.2} %, contrast {:.1}); recorded in {}",
        e.scale,
        e.squares,
        100.0 * e.spread,
        e.contrast,
        record_path.display()
    );
    let record = serde_json::to_string_pretty(&est.record(spec))? + "\n";
    super::run::write_text(&record_path, &record)?;
    Ok(e.scale)
}

/// One frame's insertion: the composite and what made it.
struct FrameResult {
    fin: Image<Rgb>,
    layers: CgLayers,
    changes: Changes,
    albedo_img: Option<Image<Rgb>>,
    scale: f32,
    outside: usize,
    unit_s: f64,
    objects_s: f64,
    local_s: f64,
    composite_s: f64,
}

/// One frame's rendered layers (full-size; zero outside a tile's band).
struct FrameLayers {
    /// Objects and local scene.
    objects: Image<Rgb>,
    /// The local scene alone.
    local: Image<Rgb>,
    /// The objects' coverage.
    mask: Image<f32>,
    /// The local scene's coverage (the `--exposure auto` weight).
    local_alpha: Image<f32>,
    /// The albedo measured from the plate (`local.albedo = "plate"`).
    albedo_img: Option<Image<Rgb>>,
    unit_s: f64,
    objects_s: f64,
    local_s: f64,
}

/// Names of the layers of a tile or merged-layers EXR (`--tile`, `--layers`).
const LAYER_NAMES: [&str; 4] = ["objects", "local", "mask", "local_alpha"];

impl FrameLayers {
    /// Writes the layers as one EXR (what `--tile` writes and `inlay merge` sums).
    fn write(&self, path: &Path) -> Result<()> {
        let layers = [
            rgb_layer(LAYER_NAMES[0], &self.objects),
            rgb_layer(LAYER_NAMES[1], &self.local),
            mask_layer(LAYER_NAMES[2], &self.mask),
            mask_layer(LAYER_NAMES[3], &self.local_alpha),
        ];
        inlay_io::exr_io::write_exr_layers(path, &layers)
            .with_context(|| format!("writing {}", path.display()))
    }

    /// Reads the layers of a frame merged from its tiles (`inlay merge`), checked against the
    /// camera's size.
    fn read(path: &Path, camera: &inlay_core::PinholeCamera) -> Result<Self> {
        let (w, h, channels) = inlay_io::exr_io::read_exr_channels(path)
            .with_context(|| format!("reading the layers {}", path.display()))?;
        if (w, h) != (camera.width as usize, camera.height as usize) {
            bail!("{}: {w}x{h} layers, but the camera is {}x{}", path.display(), camera.width, camera.height);
        }
        let channel = |name: String| -> Result<&Vec<f32>> {
            channels.iter().find(|(n, _)| *n == name).map(|(_, v)| v).with_context(|| {
                format!(
                    "{}: no channel {name} (not the layers of `inlay insert --tile` merged by `inlay merge`)",
                    path.display()
                )
            })
        };
        let rgb = |layer: &str| -> Result<Image<Rgb>> {
            let (r, g, b) = (
                channel(format!("{layer}.R"))?,
                channel(format!("{layer}.G"))?,
                channel(format!("{layer}.B"))?,
            );
            Ok(Image { width: w, height: h, data: (0..w * h).map(|i| Rgb::new(r[i], g[i], b[i])).collect() })
        };
        let scalar = |layer: &str| -> Result<Image<f32>> {
            Ok(Image { width: w, height: h, data: channel(format!("{layer}.Y"))?.clone() })
        };
        Ok(Self {
            objects: rgb(LAYER_NAMES[0])?,
            local: rgb(LAYER_NAMES[1])?,
            mask: scalar(LAYER_NAMES[2])?,
            local_alpha: scalar(LAYER_NAMES[3])?,
            albedo_img: None,
            unit_s: 0.0,
            objects_s: 0.0,
            local_s: 0.0,
        })
    }
}

/// Renders one frame's layers (`region`: only a tile's band of them): with `local.albedo =
/// "plate"` first the unit-albedo local render (always whole: the ground texture it measures
/// is needed everywhere), then the objects and local layers.
fn render_frame(
    scene: &mut inlay_scene::LoadedScene,
    plate: &Plate,
    set: &Settings,
    frame: u32,
    bar: Option<&indicatif::ProgressBar>,
    region: Option<inlay_render::Region>,
) -> Result<FrameLayers> {
    let albedo_source = scene.file.local.as_ref().map(|l| l.albedo).unwrap_or_default();
    let mut unit_s = 0.0;
    let mut albedo_img = None;
    if albedo_source == AlbedoSource::Plate {
        let (s, rho) = albedo_from_plate(scene, &plate.image, set, frame, bar)?;
        unit_s = s;
        albedo_img = Some(rho);
    }
    let (full, local, objects_s, local_s) = render_layers(scene, set.threads, frame, bar, region)?;
    Ok(FrameLayers {
        objects: full.beauty_image(),
        local: local.beauty_image(),
        mask: Image { width: full.width, height: full.height, data: full.mask.clone() },
        local_alpha: Image { width: local.width, height: local.height, data: local.alpha.clone() },
        albedo_img,
        unit_s,
        objects_s,
        local_s,
    })
}

/// Inserts the scene's objects into one plate: `scene` carries the frame's camera, `frame`
/// selects the sample streams. The whole per-frame work of `inlay insert`, single image or
/// sequence.
fn insert_frame(
    mut scene: inlay_scene::LoadedScene,
    plate: &Plate,
    polygon: Option<&inlay_scene::GroundPolygon>,
    set: &Settings,
    frame: u32,
    bar: Option<&indicatif::ProgressBar>,
) -> Result<FrameResult> {
    let layers = render_frame(&mut scene, plate, set, frame, bar, None)?;
    composite_frame(&scene, plate, polygon, set, frame, bar, layers)
}

/// Composites one frame's layers into its plate: the change layer (smoothed, limited to the
/// local scene, exposure-scaled, distorted to the plate) applied to the plate.
fn composite_frame(
    scene: &inlay_scene::LoadedScene,
    plate: &Plate,
    polygon: Option<&inlay_scene::GroundPolygon>,
    set: &Settings,
    frame: u32,
    bar: Option<&indicatif::ProgressBar>,
    rendered: FrameLayers,
) -> Result<FrameResult> {
    let FrameLayers { objects, local, mask, local_alpha, albedo_img, unit_s, objects_s, local_s } = rendered;
    let plate_albedo = scene.file.local.as_ref().map(|l| l.albedo).unwrap_or_default() == AlbedoSource::Plate;
    let t_comp = Instant::now();
    let layers = CgLayers { objects, local, mask };
    let mut changes = Changes::from_layers(&layers, set.mode)?;
    // Smooth first, then clip to the local scene, so that nothing spreads out of it.
    changes.smooth_change(set.smooth)?;
    if let Some(poly) = polygon {
        changes.limit_change(&poly.pixel_coverage(&scene.camera))?;
    }
    let scale = match &set.exposure {
        Exposure::Given(s) => *s,
        Exposure::Board(spec) => board_exposure_scale(scene, spec, set)?,
        Exposure::Auto => {
            if plate_albedo {
                bail!("--exposure auto needs a known ground albedo: with local.albedo = \"plate\" the albedo absorbs the scale");
            }
            let weight = match polygon {
                Some(poly) => poly.pixel_coverage(&scene.camera),
                None => local_alpha,
            };
            let (mut l, mut w) = (layers.local.clone(), weight);
            if !scene.camera.dist.is_zero() {
                let warp = DistortionWarp::new(&scene.camera)?;
                l = warp.warp_rgb(&l, Rgb::ZERO)?;
                w = warp.warp_scalar(&w, 0.0)?;
            }
            // An 8-bit plate clips at its white (linear 1, or the response's value at code 255);
            // a linear plate does not clip.
            let clip = match &set.response {
                _ if plate.linear => f32::INFINITY,
                Some(r) => r.white(),
                None => 1.0,
            };
            let e = estimate_exposure(&plate.image, &l, &w, clip)?;
            let msg = format!(
                "exposure: estimated scale {:.4} from {} ground pixels (plate / local render)",
                e.scale, e.pixels
            );
            match bar {
                Some(pb) => pb.suspend(|| eprintln!("frame {frame}: {msg}")),
                None => eprintln!("{msg}"),
            }
            e.scale
        }
    };
    if scale != 1.0 {
        changes.scale_exposure(scale)?;
    }
    let mut outside = 0;
    if !scene.camera.dist.is_zero() {
        let warp = DistortionWarp::new(&scene.camera)?;
        outside = warp.outside_pixels();
        changes = changes.distort(&warp)?;
    }
    let fin = composite(&plate.image, &changes)?;
    let composite_s = t_comp.elapsed().as_secs_f64();
    Ok(FrameResult {
        fin,
        layers,
        changes,
        albedo_img,
        scale,
        outside,
        unit_s,
        objects_s,
        local_s,
        composite_s,
    })
}

/// Writes a frame's final (and the PNG beside an EXR) and its passes; returns the files.
fn write_frame(
    out: &Path,
    r: &FrameResult,
    plate: &Plate,
    passes: Option<&Path>,
    response: Option<&PlateResponse>,
) -> Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    write_output(out, &r.fin, response)?;
    written.push(out.to_path_buf());
    if inlay_io::ImageFormat::from_path(out)? == inlay_io::ImageFormat::Exr {
        let png = out.with_extension("png");
        write_output(&png, &r.fin, response)?;
        written.push(png);
    }
    if let Some(dir) = passes {
        written.extend(write_pass_dir(dir, &r.layers, &r.changes, &plate.image, &r.fin)?);
        if let Some(rho) = &r.albedo_img {
            let p = dir.join("albedo.exr");
            inlay_io::write_rgb(&p, rho)?;
            written.push(p);
        }
    }
    Ok(written)
}

/// Common checks of the flags; the run's settings.
fn settings(a: &Args) -> Result<Settings> {
    let mode = CompositeMode::parse(&a.mode)?;
    if a.threads == Some(0) {
        bail!("--threads must be at least 1");
    }
    let exposure = parse_exposure(&a.exposure, &a.board_exposure)?;
    let response = a.response.as_deref().map(PlateResponse::load).transpose()?;
    Ok(Settings {
        scene_path: a.scene.clone(),
        mode,
        exposure,
        smooth: a.smooth,
        threads: a.threads,
        response,
        record_out: a.out.clone(),
    })
}

/// Applies `--spp`, `--seed` and `--adaptive` to a loaded scene.
fn apply_overrides(scene: &mut inlay_scene::LoadedScene, a: &Args) -> Result<()> {
    super::render::apply_spp_seed(scene, a.spp, a.seed)?;
    if let Some(threshold) = a.adaptive {
        if !(threshold.is_finite() && threshold > 0.0) || a.min_spp == 0 {
            bail!("--adaptive needs a positive standard error and --min-spp at least 1");
        }
        scene.file.render.adaptive = Some(inlay_scene::AdaptiveSpec { min_spp: a.min_spp, threshold });
    }
    Ok(())
}

/// Runs `inlay insert`.
pub fn run(a: Args) -> Result<()> {
    let result = if a.sequence.frames.is_some() { run_sequence(a) } else { run_single(a) };
    if let Err(e) = &result {
        if let Some(i) = e.downcast_ref::<Interrupted>() {
            eprintln!("{i}");
            std::process::exit(130);
        }
    }
    result
}

/// `inlay insert` of one plate.
fn run_single(a: Args) -> Result<()> {
    let t_start = Instant::now();
    inlay_io::ImageFormat::from_path(&a.out)?;
    let set = settings(&a)?;
    let mut scene = inlay_scene::load_scene(&a.scene)?;
    apply_overrides(&mut scene, &a)?;

    // The plate: linear radiance at the camera's size.
    let plate_file = plate_path(&a, &scene)?;
    let plate = read_plate(&plate_file, &set, &scene.camera)?;
    let (cw, ch) = (scene.camera.width as usize, scene.camera.height as usize);
    let polygon = prepare_local(&mut scene, &set)?;
    let (spp, seed) = (scene.file.render.spp, scene.file.render.seed);
    let r = insert_frame(scene, &plate, polygon.as_ref(), &set, 0, None).map_err(|e| {
        if e.is::<Interrupted>() {
            anyhow::Error::new(Interrupted(format!("{e}: nothing written")))
        } else {
            e
        }
    })?;

    // Outputs.
    let written = write_frame(&a.out, &r, &plate, a.passes.as_deref(), set.response.as_ref())?;
    let total_s = t_start.elapsed().as_secs_f64();
    let pipeline_s = r.unit_s + r.objects_s + r.local_s + r.composite_s;
    if a.json {
        let j = serde_json::json!({
            "scene": a.scene, "plate": plate_file, "mode": set.mode.name(), "out": written,
            "width": cw, "height": ch, "spp": spp, "seed": seed,
            "objects_render_s": r.objects_s, "local_render_s": r.local_s, "composite_s": r.composite_s,
            "unit_albedo_render_s": r.unit_s, "exposure_scale": r.scale, "smooth_sigma_px": a.smooth, "albedo": if r.albedo_img.is_some() { "plate" } else { "uniform" },
            "ground_polygon": polygon.as_ref().map(|p| p.world_points().iter().map(|v| v.to_array()).collect::<Vec<_>>()),
            "render_and_composite_s": pipeline_s, "total_s": total_s,
            "distortion_outside_px": r.outside,
        });
        println!("{j}");
    }
    let names: Vec<String> = written.iter().map(|p| p.display().to_string()).collect();
    eprintln!(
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
    );
    if r.outside > 0 {
        eprintln!(
            "note: {} plate pixels see beyond the rendered frame through the lens; they keep the plate",
            r.outside
        );
    }
    Ok(())
}

/// Where a sequence's plates come from.
enum Plates {
    /// One image per frame: the path with its frame field.
    Pattern(String),
    /// The same image for every frame.
    Single(PathBuf),
    /// Frames of a video.
    Video(super::video::VideoFrames, PathBuf),
}

impl Plates {
    /// The image of `frame`; a missing file is an error naming it.
    fn path(&self, frame: u32) -> Result<PathBuf> {
        let p = match self {
            Self::Pattern(p) => PathBuf::from(inlay_scene::sequence::frame_path(p, frame)),
            Self::Single(p) => p.clone(),
            Self::Video(v, _) => return v.frame(frame),
        };
        if !p.is_file() {
            bail!("frame {frame}: the plate {} does not exist", p.display());
        }
        Ok(p)
    }

    /// The plate of `frame` as named in reports (a video frame as `shot.mp4#12`).
    fn name(&self, frame: u32) -> PathBuf {
        match self {
            Self::Pattern(p) => PathBuf::from(inlay_scene::sequence::frame_path(p, frame)),
            Self::Single(p) => p.clone(),
            Self::Video(_, v) => PathBuf::from(format!("{}#{frame}", v.display())),
        }
    }
}

fn open_plates(path: &Path, first_frame: u32) -> Result<Plates> {
    let text = path.to_string_lossy().into_owned();
    if inlay_scene::sequence::is_video(path) {
        Ok(Plates::Video(super::video::VideoFrames::open(path, first_frame)?, path.to_path_buf()))
    } else if inlay_scene::sequence::has_frame_field(&text) {
        Ok(Plates::Pattern(text))
    } else {
        Ok(Plates::Single(path.to_path_buf()))
    }
}

/// Camera keys over a shutter interval (its start, middle and end).
const SHUTTER_KEYS: usize = 3;

/// Where a sequence's cameras come from.
enum Cameras<'a> {
    /// The scene's camera in every frame.
    Scene(inlay_core::PinholeCamera),
    /// A camera-path file.
    Path(inlay_camera_path::CameraPath),
    /// The chessboard in each plate.
    Board(super::track::BoardTracker<'a>),
}

impl Cameras<'_> {
    /// The camera of time `time` (frames; fractional inside the shutter) and, at integer
    /// frames, how it was obtained.
    fn camera(&mut self, frame: u32, plate: PathBuf) -> Result<(inlay_core::PinholeCamera, TrackedFrame)> {
        match self {
            Self::Scene(c) => {
                let mut tf = TrackedFrame::new(frame, plate, c, None);
                tf.status = "scene";
                Ok((c.clone(), tf))
            }
            Self::Path(p) => {
                let c = p.camera_at(frame as f64);
                let mut tf = TrackedFrame::new(frame, plate, &c, None);
                tf.status = "path";
                Ok((c, tf))
            }
            Self::Board(t) => t.camera(frame, plate),
        }
    }

    /// The camera at [`SHUTTER_KEYS`] times over the shutter `[frame, frame + shutter]`, for
    /// the renderer's motion blur (`camera` is the frame's own). A board-tracked pose is the
    /// pose at mid-exposure; between tracked frames the camera moves linearly (centre) and by
    /// slerp (rotation); past the first and last frame of the sequence it stands still.
    fn keys(
        &mut self,
        frame: u32,
        shutter: f64,
        camera: &inlay_core::PinholeCamera,
        plates: &Plates,
    ) -> Result<Vec<(f64, inlay_core::PinholeCamera)>> {
        let times = (0..SHUTTER_KEYS).map(|i| frame as f64 + shutter * i as f64 / (SHUTTER_KEYS - 1) as f64);
        match self {
            Self::Scene(_) => Ok(Vec::new()),
            Self::Path(p) => Ok(times.map(|t| (t, p.camera_at(t))).collect()),
            Self::Board(tracker) => {
                // A board seen in a blurred plate gives the pose at mid-exposure, f + shutter/2:
                // the keys are the tracked poses of this frame and its neighbours, placed at
                // their mid-exposure times (the path holds still past the sequence's ends).
                let (first, last) = tracker.span();
                let mut keys = Vec::with_capacity(3);
                let key = |f: u32, c: &inlay_core::PinholeCamera| {
                    inlay_camera_path::KeyFrame::new(
                        f as i64,
                        c.camera_from_world_rotation(),
                        c.camera_from_world_translation(),
                    )
                };
                if frame > first {
                    keys.push(key(frame - 1, &tracker.camera(frame - 1, plates.name(frame - 1))?.0));
                }
                keys.push(key(frame, camera));
                if frame < last {
                    keys.push(key(frame + 1, &tracker.camera(frame + 1, plates.name(frame + 1))?.0));
                }
                if keys.len() < 2 {
                    return Ok(times.map(|t| (t, camera.clone())).collect());
                }
                let path =
                    inlay_camera_path::CameraPath::new(inlay_camera_path::Intrinsics::of(camera), keys)?;
                Ok(times.map(|t| (t, path.camera_at(t - 0.5 * shutter))).collect())
            }
        }
    }

    /// The pose for the jitter report.
    fn frame_pose(&self, frame: u32, camera: &inlay_core::PinholeCamera) -> inlay_camera_path::FramePose {
        if let Self::Board(t) = self {
            if let Some(p) = t.frame_pose(frame) {
                return p;
            }
        }
        inlay_camera_path::FramePose {
            frame: frame as i64,
            r: camera.camera_from_world_rotation(),
            t: camera.camera_from_world_translation(),
            reprojection_px: None,
        }
    }
}

/// One rendered frame of a sequence, for the summary.
#[derive(serde::Serialize)]
struct FrameSummary {
    frame: u32,
    plate: PathBuf,
    out: Vec<PathBuf>,
    camera: &'static str,
    objects_render_s: f64,
    local_render_s: f64,
    unit_albedo_render_s: f64,
    composite_s: f64,
    exposure_scale: f32,
}

/// True unless the scene file's objects certainly name no per-frame mesh (`%04d` in a mesh
/// `path`): then one load serves every frame (maps and textures are read once).
fn has_per_frame_meshes(scene: &Path) -> bool {
    let Ok(text) = std::fs::read_to_string(scene) else { return true };
    let is_toml = scene.extension().is_some_and(|e| e.eq_ignore_ascii_case("toml"));
    let value: Option<serde_json::Value> = if is_toml {
        toml::from_str::<toml::Value>(&text).ok().and_then(|v| serde_json::to_value(v).ok())
    } else {
        serde_json::from_str(&text).ok()
    };
    let Some(value) = value else { return true };
    match value.get("objects") {
        None => false,
        Some(serde_json::Value::Array(objects)) => objects.iter().any(|o| match o.get("path") {
            None => false,
            Some(serde_json::Value::String(p)) => p.contains("%04d"),
            Some(_) => true,
        }),
        Some(_) => true,
    }
}

/// `inlay insert --frames`: every frame of the range through [`insert_frame`].
fn run_sequence(a: Args) -> Result<()> {
    let t_start = Instant::now();
    let frames_arg = a.sequence.frames.clone().unwrap_or_default();
    let fps = a.sequence.fps.unwrap_or(24.0);
    let range = inlay_scene::FrameRange::parse(&frames_arg).map_err(|e| anyhow::anyhow!("--frames {e}"))?;
    let mut set = settings(&a)?;
    if (a.sequence.tile.is_some() || a.sequence.layers.is_some()) && range.first != range.last {
        bail!("--tile and --layers work on one frame: give --frames F-F (got {range})");
    }
    if !(fps.is_finite() && fps > 0.0) {
        bail!("--fps must be a positive number, got {fps}");
    }
    // Finals: OUT/frame_%04d.exr, or OUT itself when it is a pattern.
    let out_text = a.out.to_string_lossy().into_owned();
    let pattern = if inlay_scene::sequence::has_frame_field(&out_text) {
        out_text
    } else if inlay_io::ImageFormat::from_path(&a.out).is_ok() {
        bail!(
            "--out {}: with --frames, OUT is a directory (finals DIR/frame_0001.exr …) or a pattern with %04d",
            a.out.display()
        );
    } else {
        a.out.join("frame_%04d.exr").to_string_lossy().into_owned()
    };
    let out_of = |f: u32| PathBuf::from(inlay_scene::sequence::frame_path(&pattern, f));
    inlay_io::ImageFormat::from_path(&out_of(range.first))?;
    let out_dir = out_of(range.first).parent().map(Path::to_path_buf).unwrap_or_default();

    let mut scene = inlay_scene::load_scene_frame(&a.scene, range.first as i64)?;
    apply_overrides(&mut scene, &a)?;
    let per_frame_meshes = has_per_frame_meshes(&a.scene);
    let sequence = scene.file.sequence.as_ref().map(|s| s.resolve(&a.scene)).transpose()?;
    if let Some(seq) = &sequence {
        if !(seq.frames.spans(range.first) && seq.frames.spans(range.last)) {
            bail!(
                "--frames {range}: outside the scene's sequence.frames {} ({})",
                seq.frames,
                a.scene.display()
            );
        }
    }
    // Plates: --background, the sequence's, or the scene's single plate.
    let plates = match (&a.background, &sequence) {
        (Some(b), _) => open_plates(b, scene.file.sequence.as_ref().map_or(1, |s| s.first_frame))?,
        (None, Some(seq)) => match &seq.plates {
            inlay_scene::sequence::PlateSource::Images(p) => {
                Plates::Pattern(p.to_string_lossy().into_owned())
            }
            inlay_scene::sequence::PlateSource::Video { path, first_frame } => {
                Plates::Video(super::video::VideoFrames::open(path, *first_frame)?, path.clone())
            }
        },
        (None, None) => Plates::Single(plate_path(&a, &scene)?),
    };
    let polygon = prepare_local(&mut scene, &set)?;
    // A board exposure is measured once, on the reference view, for every frame.
    if let (Exposure::Board(spec), None) = (&set.exposure, &a.sequence.tile) {
        set.record_out = out_dir.join("sequence.exr");
        let scale = board_exposure_scale(&scene, spec, &set)?;
        set.exposure = Exposure::Given(scale);
    }
    let span = sequence.as_ref().map_or((range.first, range.last), |s| (s.frames.first, s.frames.last));
    let read_for_tracking = |f: u32| -> Result<(PathBuf, Image<Rgb>)> {
        let p = plates.path(f)?;
        let img = inlay_io::read_rgb(&p).with_context(|| format!("reading the plate {}", p.display()))?;
        Ok((plates.name(f), img))
    };
    let mut cameras = match sequence.as_ref().map(|s| &s.cameras) {
        None | Some(inlay_scene::sequence::CameraSource::Scene) => Cameras::Scene(scene.camera.clone()),
        Some(inlay_scene::sequence::CameraSource::Path(p)) => {
            let path = inlay_camera_path::CameraPath::read(p)?;
            Cameras::Path(path)
        }
        Some(inlay_scene::sequence::CameraSource::Board(b)) => {
            let intrinsics = inlay_camera_path::Intrinsics::of(&scene.camera);
            Cameras::Board(super::track::BoardTracker::new(*b, intrinsics, span, read_for_tracking))
        }
    };

    let frames = range.frames();
    // Every plate of an image sequence must be there before anything is rendered.
    if let Plates::Pattern(_) = &plates {
        for &f in &frames {
            plates.path(f)?;
        }
    }
    let cancel = crate::util::interrupt_flag();
    let pb = indicatif::ProgressBar::new(frames.len() as u64);
    pb.set_style(
        indicatif::ProgressStyle::with_template(
            "insert [{elapsed_precise}] {wide_bar} {pos}/{len} frames ({eta}) {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let (spp, seed) = (scene.file.render.spp, scene.file.render.seed);
    let mut summaries: Vec<FrameSummary> = Vec::new();
    let mut reports: Vec<TrackedFrame> = Vec::new();
    let mut poses = Vec::new();
    let mut pngs = Vec::new();
    let mut interrupted = None;
    for &f in &frames {
        if cancel.load(std::sync::atomic::Ordering::SeqCst) {
            interrupted = Some(format!("interrupted before frame {f}"));
            break;
        }
        pb.set_message(format!("frame {f}"));
        let plate_file = plates.path(f)?;
        let (camera, tracked) = cameras.camera(f, plates.name(f))?;
        let plate = read_plate(&plate_file, &set, &camera)?;
        // The scene of this frame (`%04d` in mesh paths: a mesh per frame, e.g. a cloth).
        let (mut frame_scene, frame_polygon) = if f == range.first || !per_frame_meshes {
            (scene.clone(), polygon.clone())
        } else {
            let mut fs = inlay_scene::load_scene_frame(&a.scene, f as i64)?;
            apply_overrides(&mut fs, &a)?;
            let poly = prepare_local(&mut fs, &set)?;
            (fs, poly)
        };
        frame_scene.camera = camera.clone();
        // Motion blur: the camera over the shutter [f, f + shutter).
        let shutter = frame_scene.file.render.shutter;
        if shutter > 0.0 {
            frame_scene.camera_keys = cameras.keys(f, shutter, &camera, &plates)?;
        }
        let passes_dir = a.passes.as_ref().map(|d| d.join(format!("frame_{f:04}")));
        let result = if let Some(spec) = &a.sequence.tile {
            // One band of the frame's layers: written for `inlay merge`, nothing composited.
            let region = super::render::tile_region(spec, camera.width as usize, camera.height as usize)?;
            let index = spec.split('/').next().unwrap_or_default().trim();
            let tile_out = super::render::sibling(&out_of(f), &format!("tile{index}"), "exr");
            match render_frame(&mut frame_scene, &plate, &set, f, Some(&pb), Some(region)) {
                Ok(layers) => {
                    layers.write(&tile_out)?;
                    pb.finish_and_clear();
                    eprintln!(
                        "rendered tile {spec} (rows {}..{}) of frame {f} in {:.2} s: wrote {} (`inlay merge` the \
                         tiles, then `inlay insert --frames {f}-{f} --layers MERGED.exr`)",
                        region.y0,
                        region.y1,
                        layers.unit_s + layers.objects_s + layers.local_s,
                        tile_out.display()
                    );
                    return Ok(());
                }
                Err(e) => Err(e),
            }
        } else if let Some(lp) = &a.sequence.layers {
            FrameLayers::read(lp, &camera).and_then(|layers| {
                composite_frame(&frame_scene, &plate, frame_polygon.as_ref(), &set, f, Some(&pb), layers)
            })
        } else {
            insert_frame(frame_scene, &plate, frame_polygon.as_ref(), &set, f, Some(&pb))
        };
        let r = match result {
            Ok(r) => r,
            Err(e) if e.is::<Interrupted>() => {
                interrupted = Some(format!("{e} in frame {f}"));
                break;
            }
            Err(e) => return Err(e.context(format!("frame {f}"))),
        };
        let out = out_of(f);
        let written = write_frame(&out, &r, &plate, passes_dir.as_deref(), set.response.as_ref())?;
        // The 8-bit final for the video: the final itself, or the PNG beside an EXR.
        if let Some(png) =
            written.iter().take(2).find(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")))
        {
            pngs.push(png.clone());
        }
        poses.push(cameras.frame_pose(f, &camera));
        summaries.push(FrameSummary {
            frame: f,
            plate: plates.name(f),
            out: written,
            camera: tracked.status,
            objects_render_s: r.objects_s,
            local_render_s: r.local_s,
            unit_albedo_render_s: r.unit_s,
            composite_s: r.composite_s,
            exposure_scale: r.scale,
        });
        reports.push(tracked);
        pb.inc(1);
    }
    pb.finish_and_clear();
    if summaries.is_empty() {
        if let Some(msg) = interrupted {
            return Err(Interrupted(format!("{msg}: nothing written")).into());
        }
    }

    // The camera report of the frames written.
    let (first_done, last_done) = (
        summaries.first().map_or(range.first, |s| s.frame),
        summaries.last().map_or(range.first, |s| s.frame),
    );
    let report_path = out_dir.join(format!("cameras_{first_done:04}-{last_done:04}.json"));
    let report = super::track::TrackReport {
        tracked: reports.iter().filter(|r| r.status == "tracked").count(),
        missing: reports
            .iter()
            .filter(|r| r.status == "interpolated" || r.status == "held")
            .map(|r| r.frame)
            .collect(),
        path: inlay_camera_path::path_report(&poses),
        frames: reports,
    };
    super::track::write_json(&report_path, &report)?;
    if matches!(cameras, Cameras::Board(_)) {
        pb.suspend(|| super::track::print_report(&report));
    }

    // The video of the frames written.
    let mut mp4 = None;
    if interrupted.is_none() && summaries.len() > 1 && !a.sequence.no_video {
        if pngs.len() != summaries.len() {
            eprintln!("note: no final.mp4: the finals are not PNG (give --out DIR or a .png/.exr pattern)");
        } else if super::video::ffmpeg_available() {
            let p = out_dir.join("final.mp4");
            super::video::encode_mp4(&pngs, fps, &p)?;
            mp4 = Some(p);
        } else {
            eprintln!(
                "note: ffmpeg is not installed: no final.mp4 (the frames are {}); install ffmpeg for the video",
                pattern.replace("%04d", "NNNN")
            );
        }
    }

    let total_s = t_start.elapsed().as_secs_f64();
    let render_s: f64 =
        summaries.iter().map(|s| s.objects_render_s + s.local_render_s + s.unit_albedo_render_s).sum();
    let composite_s: f64 = summaries.iter().map(|s| s.composite_s).sum();
    if a.json {
        let j = serde_json::json!({
            "scene": a.scene, "frames": summaries, "mode": set.mode.name(),
            "width": scene.camera.width, "height": scene.camera.height, "spp": spp, "seed": seed,
            "camera_report": report_path, "mp4": mp4, "render_s": render_s, "composite_s": composite_s,
            "total_s": total_s, "complete": interrupted.is_none(),
        });
        println!("{j}");
    }
    let done = summaries.len();
    let finals = match (summaries.first(), summaries.last()) {
        (Some(a), Some(b)) if done > 1 => {
            format!("{} … {}", a.out[0].display(), b.out[0].display())
        }
        (Some(a), _) => a.out[0].display().to_string(),
        _ => String::new(),
    };
    let exr_finals = inlay_io::ImageFormat::from_path(&out_of(first_done))? == inlay_io::ImageFormat::Exr;
    eprintln!(
        "inserted {done} frame(s) {first_done}-{last_done} ({} mode, {} spp): render {render_s:.2} s + composite \
         {composite_s:.2} s ({total_s:.2} s in all); wrote {finals}{}, {}{}",
        set.mode.name(),
        spp,
        if exr_finals { " (+ .png)" } else { "" },
        report_path.display(),
        mp4.as_ref().map(|p| format!(", {}", p.display())).unwrap_or_default()
    );
    if let Some(msg) = interrupted {
        return Err(Interrupted(format!("{msg}: frames {first_done}-{last_done} were written")).into());
    }
    Ok(())
}
