//! Rendering as a library call: a scene (one frame, a tile of it) through the path tracer with
//! progress and cancellation from an [`Observer`], and the passes written by extension.

use std::path::{Path, PathBuf};
use std::time::Instant;

use inlay_render::{PassKind, Passes, RenderOptions, RenderScene, Visibility};

use crate::{bail, Context, Observer, Result};

/// The index and count of a tile spec `I/N`, 1 ≤ I ≤ N.
pub fn tile_index(spec: &str) -> Result<(u32, u32)> {
    let (i, n) = spec
        .split_once('/')
        .and_then(|(i, n)| Some((i.trim().parse::<u32>().ok()?, n.trim().parse::<u32>().ok()?)))
        .ok_or_else(|| crate::invalid!("--tile {spec:?}: expected I/N, e.g. 2/8"))?;
    if n == 0 || i == 0 || i > n {
        bail!("--tile {spec:?}: I must be in 1..=N and N at least 1");
    }
    Ok((i, n))
}

/// The band of tile `I/N` (1-based) of a `height`-pixel image: rows aligned to the
/// renderer's tile grid.
pub fn tile_region(spec: &str, width: usize, height: usize) -> Result<inlay_render::Region> {
    let (i, n) = tile_index(spec)?;
    let (i, n) = (i as usize, n as usize);
    let rows = height.div_ceil(inlay_render::TILE);
    if n > rows {
        bail!("--tile {spec:?}: the image has only {rows} tile rows");
    }
    let (r0, r1) = ((i - 1) * rows / n, i * rows / n);
    Ok(inlay_render::Region {
        x0: 0,
        y0: r0 * inlay_render::TILE,
        x1: width,
        y1: (r1 * inlay_render::TILE).min(height),
    })
}

/// Parses a `--passes` list (beauty is always included first).
pub fn parse_passes(list: &str) -> Result<Vec<PassKind>> {
    let mut out = vec![PassKind::Beauty];
    for name in list.split(',').filter(|s| !s.trim().is_empty()) {
        let k = PassKind::parse(name).map_err(|e| crate::Error::Invalid(e.to_string()))?;
        if !out.contains(&k) {
            out.push(k);
        }
    }
    Ok(out)
}

/// Scales K for a new image size, keeping the field of view (pixel centres stay centres).
pub fn rescale_camera(cam: &mut inlay_core::PinholeCamera, width: u32, height: u32) -> Result<()> {
    if width == 0 || height == 0 {
        bail!("--width and --height must be positive");
    }
    inlay_core::limits::current()
        .check_image(width as u64, height as u64, inlay_render::Passes::BYTES_PER_PIXEL)
        .map_err(|e| crate::Error::Invalid(format!("--width {width} --height {height}: {e}")))?;
    *cam = cam.rescaled(width, height);
    Ok(())
}

/// Writes passes to `out` by its extension, with the picture beside each EXR
/// ([`crate::preview`]); returns the files written. A tile (`tag`) is written as EXR only,
/// with its tag in the header.
pub fn write_passes(
    out: &Path,
    passes: &Passes,
    kinds: &[PassKind],
    tag: Option<&inlay_io::exr_io::TileTag>,
) -> Result<Vec<PathBuf>> {
    let fmt = inlay_io::ImageFormat::from_path(out)?;
    let layers = |kinds: &[PassKind]| -> Vec<inlay_io::Layer> {
        kinds
            .iter()
            .map(|k| {
                let (ch, data) = passes.channels(*k);
                inlay_io::Layer {
                    name: k.name().to_string(),
                    channels: ch.iter().map(|c| c.to_string()).collect(),
                    width: passes.width,
                    height: passes.height,
                    data,
                }
            })
            .collect()
    };
    let mut written = vec![out.to_path_buf()];
    // The picture beside an EXR shows its first layer (the beauty when written) at exposure 1.
    let mut picture = |exr: &Path, layers: &[inlay_io::Layer]| -> Result<()> {
        let exposure = inlay_composite::PreviewExposure::Scale(1.0);
        written.extend(crate::preview::write_layers_beside(exr, layers, exposure)?);
        Ok(())
    };
    if let Some(tag) = tag {
        if fmt != inlay_io::ImageFormat::Exr {
            bail!("{}: a tile is written as EXR (what `inlay merge` reads)", out.display());
        }
        let l = layers(kinds);
        inlay_io::exr_io::write_exr_tile(out, &l, tag)?;
        picture(out, &l)?;
    } else if fmt == inlay_io::ImageFormat::Exr {
        let l = layers(kinds);
        inlay_io::exr_io::write_exr_layers(out, &l)?;
        picture(out, &l)?;
    } else {
        inlay_io::write_rgb(out, &passes.beauty_image())?;
        let extra: Vec<PassKind> = kinds.iter().copied().filter(|k| *k != PassKind::Beauty).collect();
        if !extra.is_empty() {
            let p = sibling(out, "passes", "exr");
            let l = layers(&extra);
            inlay_io::exr_io::write_exr_layers(&p, &l)?;
            picture(&p, &l)?;
            written.insert(1, p);
        }
    }
    Ok(written)
}

/// `dir/stem.tag.ext` next to `path`.
pub fn sibling(path: &Path, tag: &str, ext: &str) -> PathBuf {
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
    path.with_file_name(format!("{stem}.{tag}.{ext}"))
}

/// Renders with the observer's progress and cancellation; returns the passes (their
/// `complete` is false when cancelled) and the seconds spent.
pub fn render_observed(
    scene: &RenderScene,
    opts: RenderOptions,
    what: &str,
    observer: &dyn Observer,
) -> Result<(Passes, f64)> {
    render_observed_sampled(scene, opts, None, what, observer).map(|(passes, secs, _)| (passes, secs))
}

/// [`render_observed`] with the sampling of `adaptive` (None: every pixel takes `opts.spp`);
/// also returns the samples taken in all.
pub fn render_observed_sampled(
    scene: &RenderScene,
    opts: RenderOptions,
    adaptive: Option<&inlay_scene::AdaptiveSpec>,
    what: &str,
    observer: &dyn Observer,
) -> Result<(Passes, f64, u64)> {
    let progress = |done: usize, total: usize| observer.progress(what, done, total);
    let opts = RenderOptions { progress: Some(&progress), cancel: Some(observer.cancel_flag()), ..opts };
    let t0 = Instant::now();
    let Some(a) = adaptive else {
        let passes = inlay_render::render(scene, &opts)?;
        let (w, h) = (scene.camera.width as usize, scene.camera.height as usize);
        let samples = opts.spp as u64 * region_pixels(opts.region, w, h) as u64;
        return Ok((passes, t0.elapsed().as_secs_f64(), samples));
    };
    let adaptive = adaptive_options(a);
    let (passes, samples) = inlay_render::render_adaptive(scene, &opts, &adaptive)?;
    let secs = t0.elapsed().as_secs_f64();
    note_adaptive(observer, &samples, &adaptive, opts.spp);
    Ok((passes, secs, samples.iter().map(|&n| n as u64).sum()))
}

/// The pixels of `region` of a `w`×`h` image (all of them without one).
fn region_pixels(region: Option<inlay_render::Region>, w: usize, h: usize) -> usize {
    region.map_or(w * h, |r| (r.x1 - r.x0) * (r.y1 - r.y0))
}

/// The renderer's adaptive options for validated settings.
pub(crate) fn adaptive_options(a: &inlay_scene::AdaptiveSpec) -> inlay_render::AdaptiveOptions {
    inlay_render::AdaptiveOptions { min_spp: a.min_spp, noise: a.noise as f32 }
}

/// Tells how an adaptive render spent its samples (`samples`: per pixel, 0 outside the work).
pub(crate) fn note_adaptive(
    observer: &dyn Observer,
    samples: &[u32],
    adaptive: &inlay_render::AdaptiveOptions,
    max_spp: u32,
) {
    let taken: Vec<u32> = samples.iter().copied().filter(|&n| n > 0).collect();
    let mean = taken.iter().map(|&n| n as f64).sum::<f64>() / taken.len().max(1) as f64;
    let at_max = taken.iter().filter(|&&n| n == max_spp).count();
    observer.note(&format!(
        "adaptive sampling to {:.1} % noise: {mean:.1} samples per pixel on average ({} to {max_spp}; \
         {at_max} of {} pixels at the maximum)",
        100.0 * adaptive.noise,
        adaptive.min_spp.clamp(2, max_spp.max(2)),
        taken.len()
    ));
}

/// What `inlay render` needs, validated.
#[derive(Clone, Debug)]
pub struct RenderSettings {
    /// The scene file.
    pub scene: PathBuf,
    /// The output (format by extension).
    pub out: PathBuf,
    /// The passes to write (beauty first).
    pub passes: Vec<PassKind>,
    /// Overrides of the scene's render settings.
    pub overrides: crate::settings::Overrides,
    /// A new image size (K scaled, the field of view kept).
    pub size: Option<(u32, u32)>,
    /// The frame (animation, camera path, sample streams).
    pub frame: u32,
    /// Only band I of N (`I/N`).
    pub tile: Option<String>,
    /// Where finished tiles are kept as they go, for a rerun to resume.
    pub checkpoint: crate::checkpoint::Checkpointing,
}

/// What a render made.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RenderReport {
    /// The files written.
    pub out: Vec<PathBuf>,
    /// Image width.
    pub width: usize,
    /// Image height.
    pub height: usize,
    /// Samples per pixel: the count, or under a noise target the most a pixel took.
    pub spp: u32,
    /// Samples per pixel on average (below `spp` when the noise target stopped pixels early).
    pub mean_spp: f64,
    /// Render seconds.
    pub render_s: f64,
    /// Scene build seconds.
    pub build_s: f64,
    /// Samples per second.
    pub samples_per_s: f64,
    /// False when cancelled: the finished tiles went to `<out>.partial.<ext>`.
    pub complete: bool,
    /// The checkpoint a cancelled render left (a rerun resumes from it).
    pub checkpoint: Option<PathBuf>,
}

/// Renders a scene file and writes its passes; when cancelled, the finished tiles go to
/// `<out>.partial.<ext>` and the report says `complete: false`.
pub fn render_file(s: &RenderSettings, observer: &dyn Observer) -> Result<RenderReport> {
    let fmt = inlay_io::ImageFormat::from_path(&s.out)?;
    crate::check_outputs([s.out.as_path()], None)?;
    if s.tile.is_some() && fmt != inlay_io::ImageFormat::Exr {
        bail!(
            "--tile: {} must be an .exr (a tile carries its index in the EXR header for `inlay merge`)",
            s.out.display()
        );
    }
    let mut scene = inlay_scene::load_scene_frame(&s.scene, s.frame as i64)?;
    scene.notes.iter().for_each(|n| observer.note(&format!("warning: {n}")));
    if let Some((w, h)) = s.size {
        rescale_camera(&mut scene.camera, w, h)?;
    }
    let render = s.overrides.apply(&scene.file.render)?;
    let t_build = Instant::now();
    let rs = RenderScene::build_frame(&scene, Visibility::All, s.frame as i64);
    let build_s = t_build.elapsed().as_secs_f64();
    let (width, height) = (scene.camera.width as usize, scene.camera.height as usize);
    let tile = match &s.tile {
        Some(t) => {
            let region = tile_region(t, width, height)?;
            let (index, count) = tile_index(t)?;
            let scene_bytes = inlay_io::read_bytes(&s.scene, inlay_core::FileKind::Text)?;
            let names: Vec<&str> = s.passes.iter().map(|k| k.name()).collect();
            let settings = serde_json::to_string(&render)?;
            let fingerprint = inlay_io::exr_io::TileTag::fingerprint(
                &[&scene_bytes[..], settings.as_bytes(), names.join(",").as_bytes()].concat(),
            );
            let render =
                format!("render scene+settings {fingerprint} spp {} seed {}", render.spp, render.seed);
            let tag = inlay_io::exr_io::TileTag { index, count, frame: s.frame, width, height, render };
            Some((region, tag))
        }
        None => None,
    };
    let region = tile.as_ref().map(|(r, _)| *r);
    // The checkpoint: its fingerprint covers everything the pixels depend on.
    let ckpt_dir = s.checkpoint.folder(&s.out, "");
    let mut fp = crate::checkpoint::Fingerprint::new("render");
    if ckpt_dir.is_some() {
        let scene_bytes = inlay_io::read_bytes(&s.scene, inlay_core::FileKind::Text)?;
        fp.bytes("the scene file", &scene_bytes)
            .bytes("the scene", serde_json::to_string(&scene.file)?.as_bytes())
            .referenced_files(&serde_json::to_value(&scene.file)?)
            .bytes("the camera", serde_json::to_string(&scene.camera)?.as_bytes())
            .setting("spp", render.spp)
            .setting("seed", render.seed)
            .setting("max_depth", render.max_depth)
            .setting("size", format!("{width}x{height}"))
            .setting("frame", s.frame)
            .setting("region", format!("{region:?}"))
            .bytes("the render settings", serde_json::to_string(&render)?.as_bytes());
    }
    let (passes, secs, samples) = crate::checkpoint::with_checkpoint(
        ckpt_dir.as_deref(),
        &fp,
        observer,
        |checkpoint| {
            let opts = RenderOptions {
                spp: render.spp,
                seed: render.seed,
                threads: s.overrides.threads,
                frame: s.frame,
                region,
                checkpoint,
                ..Default::default()
            };
            render_observed_sampled(&rs, opts, render.adaptive().as_ref(), "render", observer)
        },
        |(p, _, _)| p.complete,
    )?;
    let out = if passes.complete {
        s.out.clone()
    } else {
        let ext = s.out.extension().map(|e| e.to_string_lossy().into_owned()).unwrap_or_else(|| "exr".into());
        sibling(&s.out, "partial", &ext)
    };
    // A cancelled tile is partial: written untagged, so `inlay merge` refuses it.
    let tag = tile.as_ref().filter(|_| passes.complete).map(|(_, t)| t);
    let written =
        write_passes(&out, &passes, &s.passes, tag).with_context(|| format!("writing {}", out.display()))?;
    if let (true, Some(d)) = (passes.complete, &ckpt_dir) {
        crate::checkpoint::remove(d)?;
    }
    let pixels = region_pixels(region, width, height);
    Ok(RenderReport {
        out: written,
        width: passes.width,
        height: passes.height,
        spp: passes.spp,
        mean_spp: samples as f64 / pixels.max(1) as f64,
        render_s: secs,
        build_s,
        samples_per_s: samples as f64 / secs,
        complete: passes.complete,
        checkpoint: ckpt_dir.filter(|_| !passes.complete),
    })
}
