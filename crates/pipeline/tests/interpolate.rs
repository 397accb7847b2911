//! In-between frames by reprojection (`insert --frames --interpolate K`) on a standing scene
//! with a moving camera: the reprojected frames match full renders within their noise, and
//! render only what reprojection cannot give (the glossy ball, edges, disocclusions).

use std::path::{Path, PathBuf};

use inlay_core::glam::DVec3;
use inlay_core::{Image, PinholeCamera, Rgb};
use inlay_pipeline::insert::{Exposure, InsertSettings, SequenceSettings};
use inlay_pipeline::Quiet;
use inlay_render::{render_differential, DifferentialScene, RenderOptions};

const W: u32 = 120;
const H: u32 = 90;
const FRAMES: u32 = 5;
/// Samples of the insertions, and of the plates and truth (a photo has little noise).
const SPP: u32 = 8;
const TRUTH_SPP: u32 = 256;

fn camera_at(frame: u32) -> PinholeCamera {
    let a = (-100.0 + 4.0 * (frame as f64 - 1.0)).to_radians();
    let eye = DVec3::new(1.6 * a.cos(), 1.6 * a.sin(), 0.9);
    PinholeCamera::look_at(W, H, 110.0, eye, DVec3::new(0.0, 0.0, 0.15), DVec3::Z)
}

/// The scene: a textured table, a diffuse ball and a glossy ball standing on it, a sky and a
/// sun; the camera moves along a path; plates and truth rendered at many samples.
fn write_scene(d: &Path) -> PathBuf {
    std::fs::create_dir_all(d.join("plates")).unwrap();
    let tex = inlay_core::pattern::noise_texture(256, 7);
    inlay_io::write_rgb(&d.join("table.exr"), &tex).unwrap();
    // The camera path: its two keys, the frames between interpolated.
    let c1 = camera_at(1);
    let key = |f: u32| {
        let c = camera_at(f);
        inlay_camera_path::KeyFrame::new(
            f as i64,
            c.camera_from_world_rotation(),
            c.camera_from_world_translation(),
        )
    };
    inlay_camera_path::CameraPath::new(inlay_camera_path::Intrinsics::of(&c1), vec![key(1), key(FRAMES)])
        .unwrap()
        .write(&d.join("path.json"))
        .unwrap();
    let scene = d.join("scene.json");
    std::fs::write(
        &scene,
        serde_json::json!({
            "camera": serde_json::to_value(&c1).unwrap(),
            "environment": {"radiance": [0.5, 0.55, 0.6]},
            "ground": {"z": 0, "size": 2, "albedo": [0.5, 0.5, 0.5], "texture": "table.exr", "shadow_catcher": true},
            "objects": [
                {"type": "sphere", "center": [-0.15, 0.05, 0.12], "radius": 0.12,
                 "material": {"type": "diffuse", "albedo": [0.7, 0.35, 0.2]}},
                {"type": "sphere", "center": [0.2, -0.05, 0.08], "radius": 0.08,
                 "material": {"type": "roughplastic", "albedo": [0.2, 0.3, 0.7], "alpha": 0.1}}],
            "lights": [{"type": "distant", "direction": [0.5, -0.4, 0.75], "solid_angle_sr": 6.8e-5,
                        "radiance": [1.5e4, 1.45e4, 1.4e4]}],
            "render": {"spp": SPP, "max_depth": 3, "seed": 2},
            "sequence": {"frames": format!("1-{FRAMES}"), "plates": "plates/frame_%04d.exr", "cameras": {"path": "path.json"}}
        })
        .to_string(),
    )
    .unwrap();
    // Plates (the table alone) and truth (with the balls), from one differential render, with
    // the cameras of the path (interpolated between its keys).
    let path = inlay_camera_path::CameraPath::read(&d.join("path.json")).unwrap();
    for f in 1..=FRAMES {
        let mut s = inlay_scene::load_scene_frame(&scene, f as i64).unwrap();
        s.camera = path.camera_at(f as f64);
        let opts = RenderOptions { spp: TRUTH_SPP, seed: 99, frame: f, ..Default::default() };
        let (truth, plate) =
            render_differential(&DifferentialScene::build_frame(&s, f as i64), &opts).unwrap();
        inlay_io::write_rgb(&d.join(format!("plates/frame_{f:04}.exr")), &plate.beauty_image()).unwrap();
        inlay_io::write_rgb(&d.join(format!("truth_{f:04}.exr")), &truth.beauty_image()).unwrap();
    }
    scene
}

fn insert(scene: &Path, out: &Path, interpolate: Option<u32>, passes: Option<PathBuf>) -> serde_json::Value {
    let mut s = InsertSettings::new(scene.to_path_buf(), out.to_path_buf());
    s.exposure = Exposure::Given(1.0);
    s.passes = passes;
    s.sequence = Some(SequenceSettings {
        frames: inlay_scene::FrameRange { first: 1, last: FRAMES, step: 1 },
        fps: 24.0,
        video: false,
        tile: None,
        layers: None,
        interpolate,
    });
    inlay_pipeline::insert::run(&s, &Quiet::default()).unwrap()
}

fn rmse(a: &Image<Rgb>, b: &Image<Rgb>) -> f64 {
    let s: f64 = a.data.iter().zip(&b.data).map(|(p, q)| (*p - *q).as_dvec3().length_squared() / 3.0).sum();
    (s / a.data.len() as f64).sqrt()
}

#[test]
fn reprojected_frames_of_a_standing_scene_match_full_renders_within_noise() {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("interpolate_static");
    let _ = std::fs::remove_dir_all(&d);
    let scene = write_scene(&d);
    let full = insert(&scene, &d.join("full"), None, None);
    let interp = insert(&scene, &d.join("interp"), Some(4), Some(d.join("passes")));
    let frames = interp["frames"].as_array().unwrap();
    let read = |p: PathBuf| inlay_io::read_rgb(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    for f in 1..=FRAMES {
        let fr = frames.iter().find(|v| v["frame"] == f).unwrap();
        let share = fr["rendered_share"].as_f64().unwrap();
        let role = fr["role"].as_str().unwrap();
        let truth = read(d.join(format!("truth_{f:04}.exr")));
        let a = read(d.join(format!("full/frame_{f:04}.exr")));
        let b = read(d.join(format!("interp/frame_{f:04}.exr")));
        let (ea, eb) = (rmse(&a, &truth), rmse(&b, &truth));
        eprintln!("frame {f} ({role}): rendered {:.1} % of the pixels; final vs truth RMSE full {ea:.5}, interpolated {eb:.5}", 100.0 * share);
        if f == 1 || f == FRAMES {
            // Keys are the full renders, byte for byte.
            assert_eq!(role, "key");
            assert_eq!(a.data, b.data, "key frame {f}");
        } else {
            assert_eq!(role, "interpolated");
            // Only what reprojection cannot give: the glossy ball, edges, disocclusions.
            assert!(share > 0.005 && share < 0.25, "frame {f} rendered {share}");
            // Within noise: no worse than the full render against the truth (the keys' noise,
            // averaged over two, is no more than one render's).
            assert!(eb <= 1.1 * ea, "frame {f}: interpolated {eb} vs full {ea}");
            // And really reprojected: the images are not the full render's.
            assert!(a.data != b.data);
        }
    }
    // The full run took every pixel; the rendered map of an in-between frame is written.
    assert!(full["frames"].as_array().unwrap().iter().all(|v| v["rendered_share"] == 1.0));
    assert!(d.join("passes/frame_0003/rendered.png").is_file());
}
