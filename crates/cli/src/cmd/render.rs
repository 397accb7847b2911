//! `inlay render`: render a scene file to an image.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use inlay_render::{PassKind, Passes, RenderOptions, RenderScene, Visibility};

/// Render a scene (JSON or TOML) with the path tracer.
///
/// The output format follows OUT's extension: `.exr` (float32; all requested passes as layers),
/// `.hdr`, `.pfm` (linear), `.png`/`.jpg` (sRGB-encoded, clipped). With a non-EXR output, extra
/// passes go to `<OUT stem>.passes.exr`. Ctrl-C stops the render and writes what is finished to
/// `<OUT stem>.partial.<ext>`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scene file (inlay's schema; the benchmark interchange files load unchanged).
    pub scene: PathBuf,
    /// Output image.
    #[arg(long)]
    pub out: PathBuf,
    /// Samples per pixel (default: the scene's `render.spp`).
    #[arg(long)]
    pub spp: Option<u32>,
    /// Seed of every sample stream (default: the scene's `render.seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Worker threads (default: all cores). The image does not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Output width; K is scaled to keep the field of view (give --height too).
    #[arg(long, requires = "height")]
    pub width: Option<u32>,
    /// Output height.
    #[arg(long, requires = "width")]
    pub height: Option<u32>,
    /// Comma-separated passes: beauty, alpha, mask, depth, normal, albedo.
    #[arg(long, default_value = "beauty")]
    pub passes: String,
    /// Frame number (video): selects the sample streams, so a frame rendered alone equals the
    /// same frame of a whole sequence; places animated objects at that frame (moving over
    /// `render.shutter` for motion blur) and fills `%04d` in mesh paths with it.
    #[arg(long, default_value_t = 0)]
    pub frame: u32,
    /// Render only tile I of N (1-based; N horizontal bands aligned to the 16-pixel tile
    /// grid) into a full-size image that is zero elsewhere; `inlay merge` sums the tiles into
    /// the frame, identical to rendering it whole.
    #[arg(long, value_name = "I/N")]
    pub tile: Option<String>,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    pub json: bool,
}

/// The band of tile `i` of `n` (1-based) of a `height`-pixel image: rows aligned to the
/// renderer's tile grid.
pub fn tile_region(spec: &str, width: usize, height: usize) -> Result<inlay_render::Region> {
    let (i, n) = spec
        .split_once('/')
        .and_then(|(i, n)| Some((i.trim().parse::<usize>().ok()?, n.trim().parse::<usize>().ok()?)))
        .ok_or_else(|| anyhow::anyhow!("--tile {spec:?}: expected I/N, e.g. 2/8"))?;
    let rows = height.div_ceil(inlay_render::TILE);
    if n == 0 || i == 0 || i > n {
        bail!("--tile {spec:?}: I must be in 1..=N and N at least 1");
    }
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
        let k = PassKind::parse(name).map_err(anyhow::Error::msg)?;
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
    let sx = width as f64 / cam.width as f64;
    let sy = height as f64 / cam.height as f64;
    cam.k[0][0] *= sx;
    cam.k[0][1] *= sx;
    cam.k[1][1] *= sy;
    cam.k[0][2] = (cam.k[0][2] + 0.5) * sx - 0.5;
    cam.k[1][2] = (cam.k[1][2] + 0.5) * sy - 0.5;
    cam.width = width;
    cam.height = height;
    Ok(())
}

/// Writes passes to `out` by its extension; returns the files written.
pub fn write_passes(out: &Path, passes: &Passes, kinds: &[PassKind]) -> Result<Vec<PathBuf>> {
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
    if fmt == inlay_io::ImageFormat::Exr {
        inlay_io::exr_io::write_exr_layers(out, &layers(kinds))?;
    } else {
        inlay_io::write_rgb(out, &passes.beauty_image())?;
        let extra: Vec<PassKind> = kinds.iter().copied().filter(|k| *k != PassKind::Beauty).collect();
        if !extra.is_empty() {
            let p = sibling(out, "passes", "exr");
            inlay_io::exr_io::write_exr_layers(&p, &layers(&extra))?;
            written.push(p);
        }
    }
    Ok(written)
}

/// `dir/stem.tag.ext` next to `path`.
pub fn sibling(path: &Path, tag: &str, ext: &str) -> PathBuf {
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
    path.with_file_name(format!("{stem}.{tag}.{ext}"))
}

/// Renders with a progress bar and Ctrl-C handling; returns the passes and seconds spent.
pub fn render_with_progress(scene: &RenderScene, opts: RenderOptions, what: &str) -> Result<(Passes, f64)> {
    let cancel = crate::util::interrupt_flag();
    let pb = crate::util::progress_bar(0, what);
    let progress = |done: usize, total: usize| {
        pb.set_length(total as u64);
        pb.set_position(done as u64);
    };
    let opts = RenderOptions { progress: Some(&progress), cancel: Some(&cancel), ..opts };
    let t0 = Instant::now();
    let passes = inlay_render::render(scene, &opts)?;
    let secs = t0.elapsed().as_secs_f64();
    pb.finish_and_clear();
    Ok((passes, secs))
}

/// Applies `--spp` and `--seed` to a loaded scene's render settings.
pub fn apply_spp_seed(
    scene: &mut inlay_scene::LoadedScene,
    spp: Option<u32>,
    seed: Option<u64>,
) -> Result<()> {
    if let Some(spp) = spp {
        if spp == 0 {
            bail!("--spp must be at least 1");
        }
        scene.file.render.spp = spp;
    }
    if let Some(seed) = seed {
        scene.file.render.seed = seed;
    }
    Ok(())
}

/// Runs `inlay render`.
pub fn run(a: Args) -> Result<()> {
    let kinds = parse_passes(&a.passes)?;
    inlay_io::ImageFormat::from_path(&a.out)?;
    let mut scene = inlay_scene::load_scene_frame(&a.scene, a.frame as i64)?;
    if let (Some(w), Some(h)) = (a.width, a.height) {
        rescale_camera(&mut scene.camera, w, h)?;
    }
    apply_spp_seed(&mut scene, a.spp, a.seed)?;
    if a.threads == Some(0) {
        bail!("--threads must be at least 1");
    }
    let t_build = Instant::now();
    let rs = RenderScene::build_frame(&scene, Visibility::All, a.frame as i64);
    let build_s = t_build.elapsed().as_secs_f64();
    let region = match &a.tile {
        Some(t) => Some(tile_region(t, scene.camera.width as usize, scene.camera.height as usize)?),
        None => None,
    };
    let opts = RenderOptions {
        spp: scene.file.render.spp,
        seed: scene.file.render.seed,
        threads: a.threads,
        frame: a.frame,
        region,
        ..Default::default()
    };
    let (passes, secs) = render_with_progress(&rs, opts, "render")?;
    let out = if passes.complete {
        a.out.clone()
    } else {
        let ext = a.out.extension().map(|e| e.to_string_lossy().into_owned()).unwrap_or_else(|| "exr".into());
        sibling(&a.out, "partial", &ext)
    };
    let written =
        write_passes(&out, &passes, &kinds).with_context(|| format!("writing {}", out.display()))?;
    let samples = (passes.width * passes.height) as f64 * passes.spp as f64;
    if a.json {
        let j = serde_json::json!({
            "scene": a.scene, "out": written, "width": passes.width, "height": passes.height,
            "spp": passes.spp, "render_s": secs, "build_s": build_s, "samples_per_s": samples / secs,
            "complete": passes.complete,
        });
        println!("{j}");
    }
    let names: Vec<String> = written.iter().map(|p| p.display().to_string()).collect();
    if passes.complete {
        eprintln!(
            "rendered {}x{} at {} spp in {:.2} s ({:.2} M samples/s): wrote {}",
            passes.width,
            passes.height,
            passes.spp,
            secs,
            samples / secs / 1e6,
            names.join(", ")
        );
        Ok(())
    } else {
        eprintln!("interrupted: wrote the finished tiles to {}", names.join(", "));
        std::process::exit(130);
    }
}
