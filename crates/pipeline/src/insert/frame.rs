//! One frame of an insertion: the layers rendered (objects and local scene in one fused pass,
//! the unit-albedo ground when the albedo comes from the plate), then composited into the plate.

use std::path::{Path, PathBuf};
use std::time::Instant;

use inlay_composite::{composite, contact_sheet, estimate_exposure, CgLayers, Changes, DistortionWarp};
use inlay_core::{Image, Rgb};
use inlay_render::{Passes, RenderOptions, RenderScene, Visibility};
use inlay_scene::AlbedoSource;

use super::settings::{Exposure, Settings};
use crate::{bail, Context, Observer, Result};

/// Writes an image by extension; 8-bit formats go through the plate's response when given.
fn write_output(path: &Path, img: &Image<Rgb>, response: Option<&inlay_hdr::PlateResponse>) -> Result<()> {
    let format = inlay_io::ImageFormat::from_path(path)?;
    match response {
        Some(r) if !format.is_linear() => inlay_io::write_rgb8(path, &r.encode(img)),
        _ => inlay_io::write_rgb(path, img),
    }
    .with_context(|| format!("writing {}", path.display()))
}

/// Renders one visibility of frame `frame` of the scene; [`crate::Error::Cancelled`] if the
/// observer stopped it.
#[allow(clippy::too_many_arguments)]
fn render_one(
    scene: &inlay_scene::LoadedScene,
    visibility: Visibility,
    threads: Option<usize>,
    frame: u32,
    observer: &dyn Observer,
    what: &str,
    checkpoint: Option<&Path>,
    scene_path: &Path,
) -> Result<(Passes, f64)> {
    let rs = RenderScene::build_frame(scene, visibility, frame as i64);
    let fp = match checkpoint {
        Some(_) => fingerprint(what, scene, scene_path, frame, None, None, None, None, None, 0)?,
        None => crate::checkpoint::Fingerprint::new(what),
    };
    let (passes, secs, _) = crate::checkpoint::with_checkpoint(
        checkpoint,
        &fp,
        observer,
        |checkpoint| {
            let opts = RenderOptions {
                spp: scene.file.render.spp,
                seed: scene.file.render.seed,
                threads,
                frame,
                checkpoint,
                ..Default::default()
            };
            let adaptive = scene.file.render.adaptive();
            crate::render::render_observed_sampled(&rs, opts, adaptive.as_ref(), what, observer)
        },
        |(p, _, _)| p.complete,
    )?;
    if !passes.complete {
        return Err(crate::Error::Cancelled(format!(
            "interrupted while rendering {what}{}",
            crate::checkpoint::resume_hint(checkpoint)
        )));
    }
    Ok((passes, secs))
}

/// The two layers of an insertion, with the same seed and frame (identical sample streams per
/// pixel and sample index): the whole scene (objects and local scene) and the local scene
/// alone, in one fused pass (`inlay_render::render_differential`: a path is traced again
/// without the objects only when it met one). Returns (objects, local, seconds, 0): the
/// second time is part of the first.
#[allow(clippy::too_many_arguments)]
fn render_layers(
    scene: &inlay_scene::LoadedScene,
    threads: Option<usize>,
    frame: u32,
    observer: &dyn Observer,
    region: Option<inlay_render::Region>,
    plate_light: Option<(&Image<Rgb>, f32)>,
    checkpoint: Option<&Path>,
    scene_path: &Path,
    reuse: Reuse<'_>,
) -> Result<(Passes, Passes, f64, f64)> {
    let Reuse { scene: prebuilt, pixels, local_pixels, splits, first_sample } = reuse;
    let mut ds =
        prebuilt.unwrap_or_else(|| inlay_render::DifferentialScene::build_frame(scene, frame as i64));
    if let Some((plate, scale)) = plate_light {
        ds = ds.with_plate(&scene.camera, plate, scale).map_err(|e| crate::Error::Invalid(e.to_string()))?;
    }
    let progress = |done: usize, total: usize| observer.progress("objects + local", done, total);
    let fp = match checkpoint {
        Some(_) => fingerprint(
            "insert layers",
            scene,
            scene_path,
            frame,
            region,
            plate_light,
            pixels,
            local_pixels,
            splits,
            first_sample,
        )?,
        None => crate::checkpoint::Fingerprint::new("insert layers"),
    };
    let t0 = Instant::now();
    let (full, local) = crate::checkpoint::with_checkpoint(
        checkpoint,
        &fp,
        observer,
        |checkpoint| {
            let opts = RenderOptions {
                spp: scene.file.render.spp,
                seed: scene.file.render.seed,
                threads,
                frame,
                progress: Some(&progress),
                cancel: Some(observer.cancel_flag()),
                region,
                checkpoint,
                pixels,
                local_pixels,
                splits,
                first_sample,
            };
            render_layer_passes(scene, &ds, &opts, observer)
        },
        |(full, _)| full.complete,
    )?;
    let secs = t0.elapsed().as_secs_f64();
    if !full.complete {
        return Err(crate::Error::Cancelled(format!(
            "interrupted while rendering objects + local{}",
            crate::checkpoint::resume_hint(checkpoint)
        )));
    }
    Ok((full, local, secs, 0.0))
}

/// What a frame's render (`work`: its layers, the unit-albedo ground) depends on, for its checkpoint: the scene file and the files
/// it refers to, the frame's scene and camera (keys included), the render settings, the
/// region, the pixels rendered (and those of them with the local layer), the splitting
/// factors and the first sample's index (a
/// progressive pass), and the plate when it lights proxies.
#[allow(clippy::too_many_arguments)]
fn fingerprint(
    work: &str,
    scene: &inlay_scene::LoadedScene,
    scene_path: &Path,
    frame: u32,
    region: Option<inlay_render::Region>,
    plate_light: Option<(&Image<Rgb>, f32)>,
    pixels: Option<&[bool]>,
    local_pixels: Option<&[bool]>,
    splits: Option<&inlay_render::split::SplitMap>,
    first_sample: u32,
) -> Result<crate::checkpoint::Fingerprint> {
    let r = &scene.file.render;
    let mut fp = crate::checkpoint::Fingerprint::new(work);
    let scene_bytes = inlay_io::read_bytes(scene_path, inlay_core::FileKind::Text)?;
    fp.bytes("the scene file", &scene_bytes)
        .bytes("the scene", serde_json::to_string(&scene.file)?.as_bytes())
        .referenced_files(&serde_json::to_value(&scene.file)?)
        .bytes("the camera", serde_json::to_string(&(&scene.camera, &scene.camera_keys))?.as_bytes())
        .setting("spp", r.spp)
        .setting("seed", r.seed)
        .setting("max_depth", r.max_depth)
        .setting("size", format!("{}x{}", scene.camera.width, scene.camera.height))
        .setting("frame", frame)
        .setting("region", format!("{region:?}"))
        .setting("first sample", first_sample)
        .setting("adaptive", serde_json::to_string(&r.adaptive())?)
        .bytes("the render settings", serde_json::to_string(r)?.as_bytes());
    if let Some((plate, scale)) = plate_light {
        let bytes: Vec<u8> =
            plate.data.iter().flat_map(|p| p.to_array()).flat_map(f32::to_le_bytes).collect();
        fp.bytes("the plate", &bytes).setting("plate scale", scale);
    }
    if let Some(p) = pixels {
        let bytes: Vec<u8> = p.iter().map(|&b| b as u8).collect();
        fp.bytes("the pixels rendered", &bytes);
    }
    if let Some(p) = local_pixels {
        let bytes: Vec<u8> = p.iter().map(|&b| b as u8).collect();
        fp.bytes("the pixels whose local layer is rendered", &bytes);
    }
    if let Some(m) = splits {
        // What the differential render takes from the map.
        let m = m.clone().for_layers(match r.adaptive() {
            Some(_) => inlay_render::split::SplitUse::AdaptiveDifferential,
            None => inlay_render::split::SplitUse::Differential,
        });
        fp.bytes("the splitting factors", m.factors()).bytes("the light samples", m.light_factors());
    }
    Ok(fp)
}

/// The fused render of both layers, fixed or adaptive.
fn render_layer_passes(
    scene: &inlay_scene::LoadedScene,
    ds: &inlay_render::DifferentialScene,
    opts: &RenderOptions,
    observer: &dyn Observer,
) -> Result<(Passes, Passes)> {
    Ok(match scene.file.render.adaptive() {
        None => inlay_render::render_differential(ds, opts)?,
        Some(a) => {
            let adaptive = crate::render::adaptive_options(&a);
            let (full, local, samples) = inlay_render::render_differential_adaptive(ds, opts, &adaptive)?;
            crate::render::note_adaptive(observer, &samples, &adaptive, opts.spp);
            (full, local)
        }
    })
}

/// Writes the intermediate layers, each with its picture (the rendered layers at the plate's
/// exposure `scale`), and the contact sheet into `dir`; returns the files.
fn write_pass_dir(
    dir: &Path,
    layers: &CgLayers,
    changes: &Changes,
    plate: &Image<Rgb>,
    fin: &Image<Rgb>,
    scale: f32,
) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let diff = Image {
        width: layers.objects.width,
        height: layers.objects.height,
        data: layers.objects.data.iter().zip(&layers.local.data).map(|(f, l)| *f - *l).collect(),
    };
    let mut written = Vec::new();
    for (name, layer) in [
        ("local", inlay_io::Layer::rgb("beauty", &layers.local)),
        ("objects", inlay_io::Layer::rgb("beauty", &layers.objects)),
        ("mask", inlay_io::Layer::scalar("mask", &layers.mask)),
        ("difference", inlay_io::Layer::rgb("beauty", &diff)),
        ("change", inlay_io::Layer::rgb("beauty", &changes.change)),
    ] {
        let p = dir.join(format!("{name}.exr"));
        inlay_io::exr_io::write_exr_layers(&p, std::slice::from_ref(&layer))?;
        written.push(p.clone());
        let exposure = inlay_composite::PreviewExposure::Scale(scale);
        written.extend(crate::preview::write_layers_beside(&p, &[layer.named(name)], exposure)?);
    }
    let sheet = contact_sheet(layers, plate, fin, scale)?;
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

/// Debevec 1998 §5: measures the ground's albedo from the plate (plate / render of a
/// unit-albedo ground, which is irradiance / π) and puts it on the ground as a texture, so that
/// rendering the local scene reproduces the plate. Returns the render time and the per-pixel
/// albedo (plate geometry).
fn albedo_from_plate(
    scene: &mut inlay_scene::LoadedScene,
    plate: &Image<Rgb>,
    set: &Settings,
    frame: u32,
    observer: &dyn Observer,
) -> Result<(f64, Image<Rgb>, Option<PathBuf>)> {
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
    let checkpoint =
        set.checkpoint.folder(&set.checkpoint_out, &format!("{}.unit_albedo", frame_suffix(set, frame)));
    let (u, unit_s) = render_one(
        &unit,
        Visibility::LocalOnly,
        set.threads,
        frame,
        observer,
        "unit-albedo local",
        checkpoint.as_deref(),
        &set.scene_path,
    )?;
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
        observer.note(&format!(
            "note: {clamped} pixels measured an albedo above {} (clamped): is the plate brighter than the light \
             predicts (exposure, --exposure)?",
            inlay_scene::local::MAX_ALBEDO
        ));
    }
    let half = g.size / 2.0;
    let (res, footprint) = texture_resolution(&scene.camera, g.z, half);
    let texel = 2.0 * half / res as f64;
    if texel > 2.0 * footprint {
        observer.note(&format!(
            "note: ground texels are {:.1} mm, coarser than the nearest pixel's {:.1} mm footprint: give a ground \
             polygon (local.ground_pixels) or a smaller ground.size",
            texel * 1e3,
            footprint * 1e3
        ));
    }
    let tex = inlay_scene::local::ground_texture_from_pixels(&scene.camera, &rho, g.z, half, res, fallback);
    scene.ground_texture = Some(std::sync::Arc::new(tex));
    Ok((unit_s, rho, checkpoint))
}

/// A plate read as linear radiance, checked against the camera's size.
pub(super) struct Plate {
    pub(super) image: Image<Rgb>,
    /// True for a linear (HDR) file: it does not clip.
    pub(super) linear: bool,
    /// Its relative exposure from EXIF, read when the exposure comes from it.
    pub(super) exif_exposure: Option<f32>,
}

/// Reads a plate (8-bit through sRGB or `--response`), checks its size against `camera` and its
/// pixels.
pub(super) fn read_plate(file: &Path, set: &Settings, camera: &inlay_core::PinholeCamera) -> Result<Plate> {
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
    let exif_exposure = match set.exposure {
        Exposure::Exif => {
            let missing = |why: &str| {
                crate::Error::Invalid(format!(
                    "{}: --exposure exif (the default with --response) needs the plate's exposure time in its EXIF \
                     ({why}); give --exposure H (its relative exposure t·ISO/100/N²) or --exposure auto",
                    file.display()
                ))
            };
            let e = inlay_io::exif::read_exposure(file).map_err(|e| {
                let text = e.to_string();
                missing(text.rsplit(": ").next().unwrap_or(&text))
            })?;
            let h = e.relative_exposure().ok_or_else(|| missing("no ExposureTime tag"))?;
            Some(h as f32)
        }
        _ => None,
    };
    Ok(Plate { image, linear: plate_format.is_linear(), exif_exposure })
}

/// A smaller insertion ([`super::settings::Resize`]): the camera rescaled (the field of view
/// kept, pixel centres to centres) and the plate box-averaged to its size, so every plate
/// pixel still sees what the camera's pixel sees.
pub(super) fn resize_frame(
    set: &Settings,
    camera: &mut inlay_core::PinholeCamera,
    plate: &mut Plate,
    observer: &dyn Observer,
) -> Result<()> {
    let Some(resize) = set.resize else { return Ok(()) };
    let (full_w, full_h) = (camera.width, camera.height);
    resize_camera(set, camera)?;
    if (camera.width, camera.height) != (full_w, full_h) {
        plate.image = plate.image.resample_area(camera.width as usize, camera.height as usize);
        if !set.in_sequence {
            observer.note(&format!(
                "a smaller insertion: {}x{} of the camera's {full_w}x{full_h} ({resize})",
                camera.width, camera.height
            ));
        }
    }
    Ok(())
}

/// The camera of a smaller insertion (nothing without one).
pub(super) fn resize_camera(set: &Settings, camera: &mut inlay_core::PinholeCamera) -> Result<()> {
    let Some(resize) = set.resize else { return Ok(()) };
    let (w, h) = resize.size_for(camera.width, camera.height)?;
    if (w, h) != (camera.width, camera.height) {
        crate::render::rescale_camera(camera, w, h)?;
    }
    Ok(())
}

/// The local scene's outline (Debevec 1998 §3), validated before any rendering; ground pixels
/// are back-projected through the scene's `camera`. Until the renderer's ground can be a
/// polygon, the ground square shrinks to the polygon's origin-centred bounding square and the
/// change layer is clipped to the polygon's pixels.
pub(super) fn prepare_local(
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
pub(super) fn board_exposure_scale(
    scene: &inlay_scene::LoadedScene,
    spec: &crate::board::BoardExposureSpec,
    set: &Settings,
    observer: &dyn Observer,
) -> Result<f32> {
    let ref_format = inlay_io::ImageFormat::from_path(&spec.reference)?;
    let (reference, clip) = match &set.response {
        _ if ref_format.is_linear() => (inlay_io::read_rgb(&spec.reference), f32::INFINITY),
        None => (inlay_io::read_rgb(&spec.reference), 1.0),
        Some(r) => (inlay_io::read_rgb8(&spec.reference).map(|c| r.decode(&c)), r.white()),
    };
    let reference =
        reference.with_context(|| format!("reading the reference view {}", spec.reference.display()))?;
    let est = crate::board::estimate(scene, spec, &reference, clip, set.threads, observer)?;
    let e = &est.exposure;
    let record_path = crate::board::record_path(&set.record_out);
    observer.note(&format!(
        "exposure: board scale {:.4} from {} white squares (spread {:.2} %, contrast {:.1}); recorded in {}",
        e.scale,
        e.squares,
        100.0 * e.spread,
        e.contrast,
        record_path.display()
    ));
    let record = inlay_io::to_json_pretty(&est.record(spec))?;
    crate::write_text(&record_path, &record)?;
    Ok(e.scale)
}

/// One frame's insertion: the composite and what made it.
pub(super) struct FrameResult {
    pub(super) fin: Image<Rgb>,
    pub(super) layers: CgLayers,
    pub(super) changes: Changes,
    pub(super) albedo_img: Option<Image<Rgb>>,
    pub(super) scale: f32,
    /// The ground albedo the plate implies at `scale`.
    pub(super) implied_albedo: Option<Rgb>,
    pub(super) outside: usize,
    pub(super) unit_s: f64,
    pub(super) objects_s: f64,
    pub(super) local_s: f64,
    pub(super) composite_s: f64,
    /// The renders' checkpoints, removed once the frame is written.
    pub(super) checkpoints: Vec<PathBuf>,
}

/// What an interpolated sequence hands a frame's render.
#[derive(Default)]
pub(super) struct Reuse<'a> {
    /// The frame's scene, already built (for its cheap pass).
    pub(super) scene: Option<inlay_render::DifferentialScene>,
    /// Render only these pixels.
    pub(super) pixels: Option<&'a [bool]>,
    /// Of those, render the local layer only at these (the caller has the others').
    pub(super) local_pixels: Option<&'a [bool]>,
    /// The splitting factors to use (a key's, lent to the frames after it).
    pub(super) splits: Option<&'a inlay_render::split::SplitMap>,
    /// The first sample's index (a progressive render's later pass).
    pub(super) first_sample: u32,
}

/// One frame's rendered layers (full-size; zero outside a tile's band) and what made them.
pub struct FrameLayers {
    /// Objects, local scene, mask, local coverage.
    pub layers: inlay_io::InsertionLayers,
    /// The albedo measured from the plate (`local.albedo = "plate"`).
    pub albedo_img: Option<Image<Rgb>>,
    /// Seconds of the unit-albedo render.
    pub unit_s: f64,
    /// Seconds of the objects + local render.
    pub objects_s: f64,
    /// Seconds of the local render (part of the fused render: 0).
    pub local_s: f64,
    /// The checkpoints the layers were rendered with (removed once they are written).
    pub checkpoints: Vec<PathBuf>,
}

impl FrameLayers {
    /// Writes a tile's layers as one EXR with its tag (what `--tile` writes and `inlay merge`
    /// sums).
    pub fn write_tile(&self, path: &Path, tag: &inlay_io::exr_io::TileTag) -> Result<()> {
        self.layers.write_tile(path, tag).with_context(|| format!("writing {}", path.display()))?;
        self.checkpoints.iter().try_for_each(|d| crate::checkpoint::remove(d))
    }

    /// Reads the layers of a frame merged from its tiles (`inlay merge`), checked against the
    /// camera's size.
    pub fn read(path: &Path, camera: &inlay_core::PinholeCamera) -> Result<Self> {
        // One band alone is not the frame's layers (the rest would be composited as empty).
        if let Some(t) = inlay_io::exr_io::read_tile_tag(path)? {
            bail!(
                "{}: tile {}/{} of frame {}, not a whole frame's layers: `inlay merge` the {} tiles first",
                path.display(),
                t.index,
                t.count,
                t.frame,
                t.count
            );
        }
        let layers = inlay_io::InsertionLayers::read(path, camera.width as usize, camera.height as usize)
            .with_context(|| format!("reading the layers {}", path.display()))?;
        Ok(Self {
            layers,
            albedo_img: None,
            unit_s: 0.0,
            objects_s: 0.0,
            local_s: 0.0,
            checkpoints: Vec::new(),
        })
    }
}

/// Renders one frame's layers (`region`: only a tile's band of them): with `local.albedo =
/// "plate"` first the unit-albedo local render (always whole: the ground texture it measures
/// is needed everywhere), then the objects and local layers.
pub(super) fn render_frame(
    scene: &mut inlay_scene::LoadedScene,
    plate: &Plate,
    set: &Settings,
    frame: u32,
    observer: &dyn Observer,
    region: Option<inlay_render::Region>,
    mut reuse: Reuse<'_>,
) -> Result<FrameLayers> {
    let albedo_source = scene.file.local.as_ref().map(|l| l.albedo).unwrap_or_default();
    if albedo_source == AlbedoSource::Plate {
        // The ground's texture is measured first: a scene built before it is stale.
        reuse.scene = None;
    }
    let mut unit_s = 0.0;
    let mut albedo_img = None;
    let mut checkpoints = Vec::new();
    if albedo_source == AlbedoSource::Plate {
        let (s, rho, ckpt) = albedo_from_plate(scene, &plate.image, set, frame, observer)?;
        unit_s = s;
        albedo_img = Some(rho);
        checkpoints.extend(ckpt);
    }
    // Proxies seen in the plate's colours need the plate on the light's scale now.
    let wants_plate =
        scene.file.objects.iter().any(|o| o.proxy && o.appearance == inlay_scene::Appearance::Plate);
    let plate_light = if wants_plate {
        let scale = match &set.exposure {
            Exposure::Given(s) => *s,
            Exposure::Exif => plate.exif_exposure.ok_or_else(|| crate::Error::Invalid("the plate's EXIF exposure was not read".into()))?,
            Exposure::Auto | Exposure::Board(_) => bail!(
                "{}: a proxy with \"appearance\": \"plate\" needs the plate's exposure before rendering: give --exposure N, exif or board",
                set.scene_path.display()
            ),
        };
        Some((&plate.image, scale))
    } else {
        None
    };
    // The layers' checkpoint: per frame, and per band of a tile.
    let mut suffix = frame_suffix(set, frame);
    if let Some(r) = region {
        suffix.push_str(&format!(".rows_{}-{}", r.y0, r.y1));
    }
    let checkpoint = set.checkpoint.folder(&set.checkpoint_out, &suffix);
    let (full, local, objects_s, local_s) = render_layers(
        scene,
        set.threads,
        frame,
        observer,
        region,
        plate_light,
        checkpoint.as_deref(),
        &set.scene_path,
        reuse,
    )?;
    checkpoints.extend(checkpoint);
    Ok(FrameLayers {
        layers: inlay_io::InsertionLayers {
            objects: full.beauty_image(),
            local: local.beauty_image(),
            mask: Image { width: full.width, height: full.height, data: full.mask.clone() },
            local_alpha: Image { width: local.width, height: local.height, data: local.alpha.clone() },
        },
        albedo_img,
        unit_s,
        objects_s,
        local_s,
        checkpoints,
    })
}

/// A frame's part of its checkpoints' names: `.frame_NNNN` in a sequence, none for a still.
fn frame_suffix(set: &Settings, frame: u32) -> String {
    if set.in_sequence {
        format!(".frame_{frame:04}")
    } else {
        String::new()
    }
}

/// Inserts the scene's objects into one plate: `scene` carries the frame's camera, `frame`
/// selects the sample streams. The whole per-frame work of `inlay insert`, single image or
/// sequence.
pub(super) fn insert_frame(
    mut scene: inlay_scene::LoadedScene,
    plate: &Plate,
    polygon: Option<&inlay_scene::GroundPolygon>,
    set: &Settings,
    frame: u32,
    observer: &dyn Observer,
) -> Result<FrameResult> {
    let layers = render_frame(&mut scene, plate, set, frame, observer, None, Reuse::default())?;
    composite_frame(&scene, plate, polygon, set, frame, observer, layers)
}

/// Composites one frame's layers into its plate: the change layer (smoothed, limited to the
/// local scene, exposure-scaled, distorted to the plate) applied to the plate.
pub(super) fn composite_frame(
    scene: &inlay_scene::LoadedScene,
    plate: &Plate,
    polygon: Option<&inlay_scene::GroundPolygon>,
    set: &Settings,
    frame: u32,
    observer: &dyn Observer,
    rendered: FrameLayers,
) -> Result<FrameResult> {
    let FrameLayers { layers, albedo_img, unit_s, objects_s, local_s, checkpoints } = rendered;
    let inlay_io::InsertionLayers { objects, local, mask, local_alpha } = layers;
    let plate_albedo = scene.file.local.as_ref().map(|l| l.albedo).unwrap_or_default() == AlbedoSource::Plate;
    let t_comp = Instant::now();
    let layers = CgLayers { objects, local, mask };
    let mut changes = Changes::from_layers(&layers, set.mode)?;
    // Smooth first, then clip to the local scene, so that nothing spreads out of it.
    changes.smooth_change(set.smooth)?;
    if let Some(poly) = polygon {
        changes.limit_change(&poly.pixel_coverage(&scene.camera))?;
    }
    // The local render and its ground weight at the plate's geometry, for measuring against
    // the plate; an 8-bit plate clips at its white (linear 1, or the response's value at code
    // 255), a linear plate does not clip.
    let ground_at_plate = || -> Result<(Image<Rgb>, Image<f32>)> {
        let weight = match polygon {
            Some(poly) => poly.pixel_coverage(&scene.camera),
            None => local_alpha.clone(),
        };
        let (mut l, mut w) = (layers.local.clone(), weight);
        if !scene.camera.dist.is_zero() {
            let warp = DistortionWarp::new(&scene.camera)?;
            l = warp.warp_rgb(&l, Rgb::ZERO)?;
            w = warp.warp_scalar(&w, 0.0)?;
        }
        Ok((l, w))
    };
    let clip = match &set.response {
        _ if plate.linear => f32::INFINITY,
        Some(r) => r.white(),
        None => 1.0,
    };
    let scale = match &set.exposure {
        Exposure::Given(s) => *s,
        Exposure::Board(spec) => board_exposure_scale(scene, spec, set, observer)?,
        Exposure::Exif => {
            let h = plate
                .exif_exposure
                .ok_or_else(|| crate::Error::Invalid("the plate's EXIF exposure was not read".into()))?;
            let msg = format!("exposure: the plate's EXIF relative exposure {h:.5} (t·ISO/100/N²) is the scale from the HDR's units");
            if set.in_sequence {
                observer.note(&format!("frame {frame}: {msg}"));
            } else {
                observer.note(&msg);
            }
            h
        }
        Exposure::Auto => {
            if plate_albedo {
                bail!("--exposure auto needs a known ground albedo: with local.albedo = \"plate\" the albedo absorbs the scale");
            }
            let (l, w) = ground_at_plate()?;
            let e = estimate_exposure(&plate.image, &l, &w, clip)?;
            let msg = format!(
                "exposure: estimated scale {:.4} from {} ground pixels (plate / local render)",
                e.scale, e.pixels
            );
            if set.in_sequence {
                observer.note(&format!("frame {frame}: {msg}"));
            } else {
                observer.note(&msg);
            }
            e.scale
        }
    };
    // What the plate says of the ground at this scale (Debevec 1998 §5's albedo, measured):
    // with a uniform ground albedo, the albedo that would make the local render match the
    // plate; with the albedo taken from the plate, the mean of what was measured.
    let implied_albedo = match (&albedo_img, scene.file.ground.as_ref()) {
        (Some(rho), _) => {
            let (_, w) = ground_at_plate()?;
            let (sum, n) = rho
                .data
                .iter()
                .zip(&w.data)
                .filter(|(_, w)| **w >= 0.999)
                .fold((inlay_core::glam::DVec3::ZERO, 0usize), |(s, n), (a, _)| (s + a.as_dvec3(), n + 1));
            (n > 0).then(|| (sum / n as f64).as_vec3())
        }
        (None, Some(g)) if g.texture.is_none() && scene.ground_texture.is_none() => {
            let (l, w) = ground_at_plate()?;
            inlay_composite::implied_albedo(&plate.image, &l, &w, clip, scale, Rgb::from_array(g.albedo))?
        }
        _ => None,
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
        implied_albedo,
        outside,
        unit_s,
        objects_s,
        local_s,
        composite_s,
        checkpoints,
    })
}

/// Writes a frame's final (and the PNG beside an EXR) and its passes; returns the files.
pub(super) fn write_frame(
    out: &Path,
    r: &FrameResult,
    plate: &Plate,
    passes: Option<&Path>,
    response: Option<&inlay_hdr::PlateResponse>,
) -> Result<Vec<PathBuf>> {
    let mut written = crate::Written::default();
    written.add(out, write_output(out, &r.fin, response))?;
    if inlay_io::ImageFormat::from_path(out)? == inlay_io::ImageFormat::Exr {
        let png = out.with_extension("png");
        written.add(&png, write_output(&png, &r.fin, response))?;
    }
    if let Some(dir) = passes {
        let files = write_pass_dir(dir, &r.layers, &r.changes, &plate.image, &r.fin, r.scale);
        let files = written.add(dir, files)?;
        written.0.pop();
        written.0.extend(files);
        if let Some(rho) = &r.albedo_img {
            let p = dir.join("albedo.exr");
            written.add(&p, inlay_io::write_rgb(&p, rho).map_err(Into::into))?;
            let look = crate::preview::Look::Radiance(inlay_composite::PreviewExposure::Scale(1.0));
            if let Some(png) = crate::preview::write_rgb_beside(&p, rho, look)? {
                written.0.push(png);
            }
        }
    }
    let written = written.0;
    for d in &r.checkpoints {
        crate::checkpoint::remove(d)?;
    }
    Ok(written)
}
