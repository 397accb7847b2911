//! `inlay demo`: a built-in scene rendered with no input files.

use std::path::PathBuf;

use anyhow::{Context, Result};
use inlay_core::{Image, Rgb};
use inlay_render::{PassKind, RenderOptions, RenderScene, Visibility};

/// Render a built-in scene — a procedural sun and sky, a ground, a few objects of different
/// materials — into DIR as EXR (with passes) and PNG. Needs no input files: it writes its own
/// sky map and mesh first.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output folder.
    #[arg(long, default_value = "demo")]
    pub out: PathBuf,
    /// Samples per pixel.
    #[arg(long, default_value_t = 64)]
    pub spp: u32,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// Sun direction of the demo sky (towards the sun).
const SUN_DIR: [f32; 3] = [0.45, -0.55, 0.70];
/// Angular radius of the sun disk (larger than the real 0.27°: fewer caustic fireflies).
const SUN_RADIUS_DEG: f32 = 4.0;
/// Radiance of the sun disk.
const SUN_RADIANCE: f32 = 150.0;

/// A procedural lat-long sky: a zenith-to-horizon gradient, a darker ground hemisphere and a
/// sun disk, 512×256.
pub fn procedural_sky() -> Image<Rgb> {
    let (w, h) = (512, 256);
    let sun = glam::Vec3::from_array(SUN_DIR).normalize();
    let cos_sun = SUN_RADIUS_DEG.to_radians().cos();
    let mut img = Image::new(w, h, Rgb::ZERO);
    for y in 0..h {
        for x in 0..w {
            let d = inlay_core::latlong::direction_from_st(
                (x as f32 + 0.5) / w as f32,
                (y as f32 + 0.5) / h as f32,
            );
            let c = if d.z >= 0.0 {
                let t = d.z.sqrt();
                Rgb::new(0.85, 0.9, 1.0) * (1.0 - t) + Rgb::new(0.25, 0.45, 0.9) * t
            } else {
                Rgb::new(0.3, 0.27, 0.25)
            };
            let glow = (d.dot(sun).max(0.0)).powf(64.0) * 2.0;
            let disk = if d.dot(sun) >= cos_sun { SUN_RADIANCE } else { 0.0 };
            *img.get_mut(x, y) = c + Rgb::new(1.0, 0.9, 0.75) * (glow + disk);
        }
    }
    img
}

/// A unit cube as OBJ text (centred on the origin, edge 1).
pub fn cube_obj() -> String {
    let mut s = String::from("# inlay demo cube\n");
    for z in [-0.5, 0.5] {
        for y in [-0.5, 0.5] {
            for x in [-0.5, 0.5] {
                s.push_str(&format!("v {x} {y} {z}\n"));
            }
        }
    }
    // Faces (1-based), counter-clockwise seen from outside.
    for f in ["1 3 4 2", "5 6 8 7", "1 2 6 5", "3 7 8 4", "1 5 7 3", "2 4 8 6"] {
        s.push_str(&format!("f {f}\n"));
    }
    s
}

/// The demo scene file (JSON), referring to `sky.exr` and `cube.obj` beside it.
pub fn demo_scene_json(spp: u32) -> serde_json::Value {
    let cam = inlay_core::PinholeCamera::look_at(
        640,
        480,
        700.0,
        glam::DVec3::new(0.2, -3.2, 1.3),
        glam::DVec3::new(0.0, 0.0, 0.35),
        glam::DVec3::Z,
    );
    serde_json::json!({
        "version": 1,
        "camera": cam,
        "environment": {"path": "sky.exr", "rotation_deg": 0.0, "intensity": 1.0},
        "ground": {"z": 0.0, "size": 40.0, "albedo": [0.6, 0.55, 0.5], "shadow_catcher": true},
        "objects": [
            {"type": "sphere", "center": [-0.9, 0.1, 0.35], "radius": 0.35,
             "material": {"type": "roughplastic", "albedo": [0.8, 0.2, 0.15], "alpha": 0.08, "ior": 1.5}},
            {"type": "sphere", "center": [0.0, 0.3, 0.4], "radius": 0.4,
             "material": {"type": "mirror", "albedo": [0.95, 0.95, 0.95]}},
            {"type": "sphere", "center": [0.85, -0.1, 0.3], "radius": 0.3,
             "material": {"type": "dielectric", "ior": 1.5}},
            {"type": "mesh", "path": "cube.obj", "face_normals": true,
             "transform": {"translate": [0.2, -0.75, 0.2], "rotate_deg": [0.0, 0.0, 30.0], "scale": 0.4},
             "material": {"type": "diffuse", "albedo": [0.2, 0.5, 0.8]}},
            {"type": "sphere", "center": [-0.3, -0.8, 0.12], "radius": 0.12,
             "material": {"type": "conductor", "albedo": [0.95, 0.7, 0.3], "alpha": 0.2}}
        ],
        "render": {"spp": spp, "max_depth": 8, "seed": 0, "filter": "box"}
    })
}

/// Runs `inlay demo`.
pub fn run(a: Args) -> Result<()> {
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let sky = a.out.join("sky.exr");
    inlay_io::write_rgb(&sky, &procedural_sky())?;
    let cube = a.out.join("cube.obj");
    inlay_io::write_atomic(&cube, |w| {
        std::io::Write::write_all(w, cube_obj().as_bytes()).map_err(|e| inlay_io::IoError::new(&cube, e))
    })?;
    let scene_path = a.out.join("scene.json");
    let text = serde_json::to_string_pretty(&demo_scene_json(a.spp))?;
    inlay_io::write_atomic(&scene_path, |w| {
        std::io::Write::write_all(w, text.as_bytes()).map_err(|e| inlay_io::IoError::new(&scene_path, e))
    })?;
    let scene = inlay_scene::load_scene(&scene_path)?;
    let rs = RenderScene::build(&scene, Visibility::All);
    let opts = RenderOptions { spp: a.spp, seed: 0, threads: a.threads, ..Default::default() };
    let (passes, secs) = super::render::render_with_progress(&rs, opts, "demo")?;
    if !passes.complete {
        anyhow::bail!("interrupted: nothing written besides the inputs in {}", a.out.display());
    }
    let exr = a.out.join("render.exr");
    let kinds = [
        PassKind::Beauty,
        PassKind::Alpha,
        PassKind::Mask,
        PassKind::Depth,
        PassKind::Normal,
        PassKind::Albedo,
    ];
    super::render::write_passes(&exr, &passes, &kinds)?;
    let png = a.out.join("render.png");
    inlay_io::write_rgb(&png, &passes.beauty_image())?;
    eprintln!(
        "demo: rendered {}x{} at {} spp in {:.2} s; wrote {}, {} (inputs: {}, {}, {})",
        passes.width,
        passes.height,
        passes.spp,
        secs,
        exr.display(),
        png.display(),
        scene_path.display(),
        sky.display(),
        cube.display()
    );
    Ok(())
}
