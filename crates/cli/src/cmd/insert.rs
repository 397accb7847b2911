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
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scene file with the local scene (ground), the objects and the camera.
    pub scene: PathBuf,
    /// Background plate (default: the scene's `plate`).
    #[arg(long)]
    pub background: Option<PathBuf>,
    /// The composite (.exr linear, also written as .png beside it; or .png/.jpg/.tif/.hdr/.pfm).
    #[arg(long)]
    pub out: PathBuf,
    /// Samples per pixel (default: the scene's `render.spp`).
    #[arg(long)]
    pub spp: Option<u32>,
    /// Seed of every sample stream, shared by both renders (default: the scene's `render.seed`).
    #[arg(long)]
    pub seed: Option<u64>,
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

/// Renders one visibility of the scene; bails if the user interrupted it.
fn render_one(
    scene: &inlay_scene::LoadedScene,
    visibility: Visibility,
    threads: Option<usize>,
    what: &str,
) -> Result<(Passes, f64)> {
    let rs = RenderScene::build(scene, visibility);
    let opts = RenderOptions {
        spp: scene.file.render.spp,
        seed: scene.file.render.seed,
        threads,
        ..Default::default()
    };
    let (passes, secs) = render_with_progress(&rs, opts, what)?;
    if !passes.complete {
        eprintln!("interrupted while rendering {what}: nothing written");
        std::process::exit(130);
    }
    Ok((passes, secs))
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

/// Debevec 1998 §5: measures the ground's albedo from the plate (plate / render of a
/// unit-albedo ground, which is irradiance / π) and puts it on the ground as a texture, so that
/// rendering the local scene reproduces the plate. Returns the render time and the per-pixel
/// albedo (plate geometry).
fn albedo_from_plate(
    scene: &mut inlay_scene::LoadedScene,
    plate: &Image<Rgb>,
    a: &Args,
) -> Result<(f64, Image<Rgb>)> {
    let Some(g) = scene.file.ground.clone() else {
        bail!("{}: local.albedo = \"plate\" needs the scene's ground (`ground` is null)", a.scene.display());
    };
    let mut unit = scene.clone();
    if let Some(ug) = unit.file.ground.as_mut() {
        ug.albedo = [1.0; 3];
        ug.texture = None;
    }
    unit.ground_texture = None;
    let (u, unit_s) = render_one(&unit, Visibility::LocalOnly, a.threads, "unit-albedo local")?;
    let mut u_img = u.beauty_image();
    let mut coverage = Image { width: u.width, height: u.height, data: u.alpha.clone() };
    if !scene.camera.dist.is_zero() {
        // The plate is the distorted image: bring the render to it before dividing.
        let warp = DistortionWarp::new(&scene.camera)?;
        u_img = warp.warp_rgb(&u_img, Rgb::ZERO)?;
        coverage = warp.warp_scalar(&coverage, 0.0)?;
    }
    let fallback = Rgb::from_array(g.albedo);
    let (rho, clamped) = inlay_scene::local::albedo_from_plate(plate, &u_img, &coverage, fallback, &a.scene)?;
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

/// Runs `inlay insert`.
pub fn run(a: Args) -> Result<()> {
    let t_start = Instant::now();
    let mode = CompositeMode::parse(&a.mode)?;
    let out_format = inlay_io::ImageFormat::from_path(&a.out)?;
    if a.threads == Some(0) {
        bail!("--threads must be at least 1");
    }
    let exposure = parse_exposure(&a.exposure, &a.board_exposure)?;
    let mut scene = inlay_scene::load_scene(&a.scene)?;
    if let Some(spp) = a.spp {
        if spp == 0 {
            bail!("--spp must be at least 1");
        }
        scene.file.render.spp = spp;
    }
    if let Some(seed) = a.seed {
        scene.file.render.seed = seed;
    }

    // The plate: linear radiance at the camera's size.
    let plate_file = plate_path(&a, &scene)?;
    let plate_format = inlay_io::ImageFormat::from_path(&plate_file)?;
    let response = a.response.as_deref().map(PlateResponse::load).transpose()?;
    let plate = match &response {
        None => inlay_io::read_rgb(&plate_file),
        Some(_) if plate_format.is_linear() => {
            bail!("--response decodes 8-bit plates, but {} is already linear radiance", plate_file.display())
        }
        Some(r) => inlay_io::read_rgb8(&plate_file).map(|codes| r.decode(&codes)),
    }
    .with_context(|| format!("reading the plate {}", plate_file.display()))?;
    let (cw, ch) = (scene.camera.width as usize, scene.camera.height as usize);
    if (plate.width, plate.height) != (cw, ch) {
        bail!(
            "the plate {} is {}x{} but the camera of {} is {}x{}: they must match",
            plate_file.display(),
            plate.width,
            plate.height,
            a.scene.display(),
            cw,
            ch
        );
    }
    if plate.data.iter().any(|c| !c.is_finite()) {
        bail!("the plate {} has non-finite pixels", plate_file.display());
    }

    // The local scene (Debevec 1998 §3): its outline, validated here so that a bad polygon
    // fails before any rendering. Until the renderer's ground can be a polygon, the ground
    // square shrinks to the polygon's origin-centred bounding square and the change layer is
    // clipped to the polygon's pixels.
    let polygon = inlay_scene::resolve_local_ground(&scene)?;
    if let Some(poly) = &polygon {
        let Some(g) = scene.file.ground.as_mut() else {
            bail!(
                "{}: local: a ground polygon needs the scene's ground (`ground` is null)",
                a.scene.display()
            );
        };
        g.size = 2.0 * poly.centred_half_extent();
    }
    let albedo_source = scene.file.local.as_ref().map(|l| l.albedo).unwrap_or_default();
    let mut unit_s = 0.0;
    let mut albedo_img = None;
    if albedo_source == AlbedoSource::Plate {
        let (s, rho) = albedo_from_plate(&mut scene, &plate, &a)?;
        unit_s = s;
        albedo_img = Some(rho);
    }

    // Both renders with the same seed: identical sample streams per pixel and sample index.
    let (spp, seed) = (scene.file.render.spp, scene.file.render.seed);
    let (full, objects_s) = render_one(&scene, Visibility::All, a.threads, "objects")?;
    let (local, local_s) = render_one(&scene, Visibility::LocalOnly, a.threads, "local")?;

    let t_comp = Instant::now();
    let layers = CgLayers {
        objects: full.beauty_image(),
        local: local.beauty_image(),
        mask: Image { width: full.width, height: full.height, data: full.mask.clone() },
    };
    let mut changes = Changes::from_layers(&layers, mode)?;
    // Smooth first, then clip to the local scene, so that nothing spreads out of it.
    changes.smooth_change(a.smooth)?;
    if let Some(poly) = &polygon {
        changes.limit_change(&poly.pixel_coverage(&scene.camera))?;
    }
    let scale = match &exposure {
        Exposure::Given(s) => *s,
        Exposure::Board(spec) => {
            let ref_format = inlay_io::ImageFormat::from_path(&spec.reference)?;
            let (reference, clip) = match &response {
                _ if ref_format.is_linear() => (inlay_io::read_rgb(&spec.reference), f32::INFINITY),
                None => (inlay_io::read_rgb(&spec.reference), 1.0),
                Some(r) => (inlay_io::read_rgb8(&spec.reference).map(|c| r.decode(&c)), r.white()),
            };
            let reference = reference
                .with_context(|| format!("reading the reference view {}", spec.reference.display()))?;
            let est = super::board_exposure::estimate(&scene, spec, &reference, clip, a.threads)?;
            let e = &est.exposure;
            eprintln!(
                "exposure: board scale {:.4} from {} white squares (spread {:.2} %, contrast {:.1}); recorded in {}",
                e.scale, e.squares, 100.0 * e.spread, e.contrast, super::board_exposure::record_path(&a.out).display()
            );
            let record = serde_json::to_string_pretty(&est.record(spec))? + "\n";
            super::run::write_text(&super::board_exposure::record_path(&a.out), &record)?;
            e.scale
        }
        Exposure::Auto => {
            if albedo_img.is_some() {
                bail!("--exposure auto needs a known ground albedo: with local.albedo = \"plate\" the albedo absorbs the scale");
            }
            let weight = match &polygon {
                Some(poly) => poly.pixel_coverage(&scene.camera),
                None => Image { width: local.width, height: local.height, data: local.alpha.clone() },
            };
            let (mut l, mut w) = (layers.local.clone(), weight);
            if !scene.camera.dist.is_zero() {
                let warp = DistortionWarp::new(&scene.camera)?;
                l = warp.warp_rgb(&l, Rgb::ZERO)?;
                w = warp.warp_scalar(&w, 0.0)?;
            }
            // An 8-bit plate clips at its white (linear 1, or the response's value at code 255);
            // a linear plate does not clip.
            let clip = match &response {
                _ if plate_format.is_linear() => f32::INFINITY,
                Some(r) => r.white(),
                None => 1.0,
            };
            let e = estimate_exposure(&plate, &l, &w, clip)?;
            eprintln!(
                "exposure: estimated scale {:.4} from {} ground pixels (plate / local render)",
                e.scale, e.pixels
            );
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
    let fin = composite(&plate, &changes)?;
    let composite_s = t_comp.elapsed().as_secs_f64();

    // Outputs.
    let mut written = Vec::new();
    write_output(&a.out, &fin, response.as_ref())?;
    written.push(a.out.clone());
    if out_format == inlay_io::ImageFormat::Exr {
        let png = a.out.with_extension("png");
        write_output(&png, &fin, response.as_ref())?;
        written.push(png);
    }
    if let Some(dir) = &a.passes {
        written.extend(write_pass_dir(dir, &layers, &changes, &plate, &fin)?);
        if let Some(rho) = &albedo_img {
            let p = dir.join("albedo.exr");
            inlay_io::write_rgb(&p, rho)?;
            written.push(p);
        }
    }
    let total_s = t_start.elapsed().as_secs_f64();
    let pipeline_s = unit_s + objects_s + local_s + composite_s;
    if a.json {
        let j = serde_json::json!({
            "scene": a.scene, "plate": plate_file, "mode": mode.name(), "out": written,
            "width": cw, "height": ch, "spp": spp, "seed": seed,
            "objects_render_s": objects_s, "local_render_s": local_s, "composite_s": composite_s,
            "unit_albedo_render_s": unit_s, "exposure_scale": scale, "smooth_sigma_px": a.smooth, "albedo": if albedo_img.is_some() { "plate" } else { "uniform" },
            "ground_polygon": polygon.as_ref().map(|p| p.world_points().iter().map(|v| v.to_array()).collect::<Vec<_>>()),
            "render_and_composite_s": pipeline_s, "total_s": total_s,
            "distortion_outside_px": outside,
        });
        println!("{j}");
    }
    let names: Vec<String> = written.iter().map(|p| p.display().to_string()).collect();
    eprintln!(
        "inserted ({} mode, {}x{}, {} spp): {}objects {:.2} s + local {:.2} s + composite {:.2} s = {:.2} s \
         ({:.2} s with loading); wrote {}",
        mode.name(),
        cw,
        ch,
        spp,
        if albedo_img.is_some() { format!("unit-albedo local {unit_s:.2} s + ") } else { String::new() },
        objects_s,
        local_s,
        composite_s,
        pipeline_s,
        total_s,
        names.join(", ")
    );
    if outside > 0 {
        eprintln!("note: {outside} plate pixels see beyond the rendered frame through the lens; they keep the plate");
    }
    Ok(())
}
