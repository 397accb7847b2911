//! A picture of every artifact (`inlay view`, the PNG beside every EXR a command writes, the
//! contact sheet on the plate's scale), quick tries at a smaller size (`insert --width`,
//! `--scale`) and the exposure explained (the scale used and the ground albedo it implies;
//! `--exposure exif` on a real photo's EXIF).
//!
//! Self-contained (scenes and plates made here) except the EXIF test, which reads the real
//! living-room photo in `../shared/data` and skips with a reason without it.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use inlay_core::color::{linear_to_srgb8, luminance};
use inlay_core::glam::DVec3;
use inlay_core::{Image, PinholeCamera, Rgb};

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("inlay_artifacts_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn inlay(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_inlay")).args(args).output().expect("run inlay")
}

fn ok(o: &Output) {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn fails(o: &Output, needles: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().filter(|l| l.starts_with("error:")).count(), 1, "{err}");
    for n in needles {
        assert!(err.contains(n), "{n:?} not in {err}");
    }
}

fn s(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

fn png(p: &Path) -> Image<[u8; 3]> {
    inlay_io::read_rgb8(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn camera(w: u32, h: u32) -> PinholeCamera {
    let f = 300.0 * w as f64 / 320.0;
    PinholeCamera::look_at(w, h, f, DVec3::new(0.3, -3.0, 1.8), DVec3::new(-0.2, 0.0, 0.3), DVec3::Z)
}

/// A scene in light units 50× the plate's: a soft sky, a sun, the ground, a sphere.
fn write_scene(path: &Path, cam: &PinholeCamera, with_sphere: bool, extra: serde_json::Value) {
    let objects = if with_sphere {
        serde_json::json!([{"type": "sphere", "center": [0.0, 0.0, 0.35], "radius": 0.35,
                            "material": {"type": "diffuse", "albedo": [0.8, 0.3, 0.2]}}])
    } else {
        serde_json::json!([])
    };
    let mut scene = serde_json::json!({
        "camera": serde_json::to_value(cam).unwrap(),
        "environment": {"radiance": [7.5, 7.5, 10.0]},
        "ground": {"size": 6.0, "albedo": [0.5, 0.5, 0.5]},
        "lights": [{"type": "distant", "direction": [0.8, 0.3, 1.0], "solid_angle_sr": 6.8e-5,
                    "radiance": [2.0e6, 2.0e6, 2.0e6]}],
        "objects": objects,
        "render": {"spp": 8, "max_depth": 3}
    });
    for (k, v) in extra.as_object().unwrap() {
        scene[k] = v.clone();
    }
    std::fs::write(path, serde_json::to_string_pretty(&scene).unwrap()).unwrap();
}

/// The plate: the empty scene rendered and brought to the plate's scale (÷ 50).
const LIGHT_TO_PLATE: f32 = 0.02;

fn make_plate(d: &Path, cam: &PinholeCamera) -> PathBuf {
    let empty = d.join("empty.json");
    write_scene(&empty, cam, false, serde_json::json!({"render": {"spp": 64, "max_depth": 3}}));
    let raw = d.join("empty.exr");
    ok(&inlay(&["render", &s(&empty), "--out", &s(&raw)]));
    let img = inlay_io::read_rgb(&raw).unwrap();
    let plate = d.join("plate.exr");
    inlay_io::write_rgb(&plate, &img.map(|c| *c * LIGHT_TO_PLATE)).unwrap();
    plate
}

#[test]
fn view_draws_each_layer_as_asked() {
    let d = temp_dir("view");
    // A two-layer EXR: radiance 0.1 … 0.4 across, and a mask half covered.
    let (w, h) = (8, 4);
    let radiance =
        Image::from_vec(w, h, (0..w * h).map(|i| Rgb::splat(0.1 + 0.1 * (i % 4) as f32)).collect()).unwrap();
    let mask =
        Image::from_vec(w, h, (0..w * h).map(|i| if i % w < 4 { 1.0 } else { 0.0 }).collect()).unwrap();
    let exr = d.join("layers.exr");
    inlay_io::exr_io::write_exr_layers(
        &exr,
        &[inlay_io::Layer::rgb("beauty", &radiance), inlay_io::Layer::scalar("mask", &mask)],
    )
    .unwrap();
    let out = d.join("v.png");
    let o = inlay(&["view", &s(&exr), "--out", &s(&out), "--exposure", "2"]);
    ok(&o);
    let line = String::from_utf8_lossy(&o.stdout);
    assert!(line.contains("layer beauty") && line.contains("mask (Y)"), "{line}");
    let v = png(&out);
    for (p, c) in v.data.iter().zip(&radiance.data) {
        assert_eq!(p[0], linear_to_srgb8(2.0 * c.x));
    }
    // Automatic exposure: the log-average luminance lands on middle grey.
    ok(&inlay(&["view", &s(&exr), "--out", &s(&out), "--json"]));
    let log_avg =
        (radiance.data.iter().map(|c| (luminance(*c) as f64).ln()).sum::<f64>() / (w * h) as f64).exp();
    let auto = png(&out);
    let want = linear_to_srgb8((0.18 / log_avg) as f32 * 0.2);
    assert!(auto.data.iter().zip(&radiance.data).any(|(p, c)| (c.x - 0.2).abs() < 1e-6 && p[0] == want));
    // The mask layer is grey: white where covered.
    ok(&inlay(&["view", &s(&exr), "--out", &s(&out), "--layer", "mask"]));
    let m = png(&out);
    assert_eq!(*m.get(0, 0), [255; 3]);
    assert_eq!(*m.get(7, 3), [0; 3]);
    // Bad input: an unknown layer lists the file's; a non-EXR; a linear picture; a bad exposure.
    fails(
        &inlay(&["view", &s(&exr), "--out", &s(&out), "--layer", "depth"]),
        &["no layer \"depth\"", "beauty, mask"],
    );
    fails(&inlay(&["view", &s(&out), "--out", &s(&d.join("x.png"))]), &["reads an EXR"]);
    fails(&inlay(&["view", &s(&exr), "--out", &s(&d.join("x.exr"))]), &["8-bit"]);
    fails(&inlay(&["view", &s(&exr), "--out", &s(&out), "--exposure=-1"]), &["--exposure", "auto"]);
}

#[test]
fn every_exr_gets_its_picture_and_the_sheet_is_on_the_plates_scale() {
    let d = temp_dir("pictures");
    let cam = camera(96, 72);
    let plate = make_plate(&d, &cam);
    // The render wrote empty.png beside empty.exr, at exposure 1.
    let render_png = png(&d.join("empty.png"));
    let render = inlay_io::read_rgb(&d.join("empty.exr")).unwrap();
    assert_eq!(render_png.data[0][0], linear_to_srgb8(render.data[0].x));
    let scene = d.join("scene.json");
    write_scene(&scene, &cam, true, serde_json::json!({}));
    let out = d.join("final.exr");
    let passes = d.join("passes");
    let scale = LIGHT_TO_PLATE.to_string();
    let o = inlay(&[
        "insert",
        &s(&scene),
        "--background",
        &s(&plate),
        "--out",
        &s(&out),
        "--passes",
        &s(&passes),
        "--exposure",
        &scale,
        "--json",
    ]);
    ok(&o);
    for name in ["local", "objects", "mask", "difference", "change"] {
        assert!(passes.join(format!("{name}.png")).is_file(), "{name}.png");
    }
    // The rendered layers' pictures are on the plate's scale: the local scene's picture
    // matches the plate's sRGB within noise over the ground (not white).
    let local = png(&passes.join("local.png"));
    let plate_img = inlay_io::read_rgb(&plate).unwrap();
    let diffs: Vec<f64> = local
        .data
        .iter()
        .zip(&plate_img.data)
        .map(|(l, p)| (l[1] as f64 - linear_to_srgb8(p.y) as f64).abs())
        .collect();
    let mean = diffs.iter().sum::<f64>() / diffs.len() as f64;
    assert!(mean < 6.0, "local picture vs plate: mean |Δcode| {mean:.2}");
    assert!(
        local.data.iter().filter(|p| p[0] == 255).count() < local.len() / 20,
        "the local picture is white"
    );
    // The contact sheet's LOCAL tile likewise (top-left tile; 4 px gap and the label band).
    let sheet = png(&passes.join("contact_sheet.png"));
    let band = 7 * 2 + 6;
    let (tx, ty) = (4 + 48, 4 + band + 60);
    let tile = sheet.get(tx, ty);
    let want = linear_to_srgb8(plate_img.get(48, 60).y);
    assert!((tile[1] as i32 - want as i32).abs() < 12, "sheet LOCAL {tile:?} vs plate {want}");
    // The summary reports the exposure and the albedo it implies: the plate's ground is the
    // scene's 0.5 at this scale.
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["exposure_source"], "given");
    let a = j["implied_ground_albedo"].as_array().expect("implied albedo");
    for c in a {
        assert!((c.as_f64().unwrap() - 0.5).abs() < 0.02, "{a:?}");
    }
    // Wrong by 4× (by 2× the implied albedo would be 1.0, on the line): the implied albedo says so.
    let o2 = inlay(&[
        "insert",
        &s(&scene),
        "--background",
        &s(&plate),
        "--out",
        &s(&d.join("f2.png")),
        "--exposure",
        "0.005",
    ]);
    ok(&o2);
    let err = String::from_utf8_lossy(&o2.stderr);
    let implied = err
        .split("ground albedo of [")
        .nth(1)
        .and_then(|t| t.split(',').next())
        .and_then(|v| v.trim().parse::<f64>().ok());
    assert!(implied.is_some_and(|v| (v - 2.0).abs() < 0.04) && err.contains("above 1"), "{err}");
    // merge and undistort --stmap pictures.
    let t1 = d.join("t1.exr");
    let t2 = d.join("t2.exr");
    let empty = d.join("empty.json");
    ok(&inlay(&["render", &s(&empty), "--out", &s(&t1), "--tile", "1/2", "--spp", "2"]));
    ok(&inlay(&["render", &s(&empty), "--out", &s(&t2), "--tile", "2/2", "--spp", "2"]));
    assert!(d.join("t1.png").is_file());
    let merged = d.join("merged.exr");
    ok(&inlay(&["merge", &s(&t1), &s(&t2), "--out", &s(&merged)]));
    assert!(d.join("merged.png").is_file());
    let cam_path = d.join("camera.json");
    let mut lens = cam.clone();
    lens.dist.0[0] = -0.1;
    std::fs::write(&cam_path, serde_json::to_string(&lens).unwrap()).unwrap();
    let st = d.join("lens.exr");
    ok(&inlay(&["undistort", &s(&d.join("empty.png")), "--camera", &s(&cam_path), "--stmap", &s(&st)]));
    let stp = png(&d.join("lens.png"));
    // s (red) grows left to right, t (green) runs top to bottom.
    assert!(stp.get(95, 36)[0] > 200 && stp.get(0, 36)[0] < 60, "an ST map's picture: s red");
    assert!(
        (stp.get(48, 0)[1] as i32 - stp.get(48, 71)[1] as i32).abs() > 150,
        "an ST map's picture: t green"
    );
}

#[test]
fn a_smaller_insertion_scales_camera_plate_and_polygon_together() {
    let d = temp_dir("smaller");
    let cam = camera(128, 96);
    let plate = make_plate(&d, &cam);
    // A ground polygon clicked at the full size, around the sphere.
    let poly =
        serde_json::json!({"ground_pixels": [[20.0, 40.0], [110.0, 40.0], [120.0, 92.0], [10.0, 92.0]]});
    let scene = d.join("scene.json");
    write_scene(&scene, &cam, true, serde_json::json!({"local": poly}));
    let scale = LIGHT_TO_PLATE.to_string();
    let run = |extra: &[&str], out: &Path| {
        let mut args: Vec<String> =
            ["insert", &s(&scene), "--background", &s(&plate), "--out", &s(out), "--exposure", &scale]
                .iter()
                .map(|a| a.to_string())
                .collect();
        args.extend(extra.iter().map(|a| a.to_string()));
        args.push("--json".into());
        let all: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = inlay(&all);
        ok(&o);
        serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()
    };
    let half = d.join("half.exr");
    let j = run(&["--scale", "0.5", "--passes", &s(&d.join("hp"))], &half);
    assert_eq!((j["width"].as_u64(), j["height"].as_u64()), (Some(64), Some(48)));
    let j = run(&["--width", "48"], &d.join("w48.exr"));
    assert_eq!((j["width"].as_u64(), j["height"].as_u64()), (Some(48), Some(36)));
    let full = d.join("full.exr");
    run(&["--passes", &s(&d.join("fp"))], &full);
    // Outside the polygon the smaller final is exactly the box-averaged plate.
    let small = inlay_io::read_rgb(&half).unwrap();
    let want = inlay_io::read_rgb(&plate).unwrap().resample_area(64, 48);
    for (x, y) in [(2, 2), (60, 5), (3, 46), (62, 46)] {
        assert!((*small.get(x, y) - *want.get(x, y)).abs().max_element() < 1e-6, "({x}, {y})");
    }
    // The object stands where it stood: the mask's centroid maps by u' = (u + 0.5)/2 − 0.5.
    let centroid = |p: &Path| {
        let (w, _, ch) = inlay_io::exr_io::read_exr_channels(p).unwrap();
        let m = &ch.iter().find(|(n, _)| n.ends_with('Y')).expect("mask channel").1;
        let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
        for (i, v) in m.iter().enumerate() {
            sx += (i % w) as f64 * *v as f64;
            sy += (i / w) as f64 * *v as f64;
            sw += *v as f64;
        }
        (sx / sw, sy / sw)
    };
    let (fx, fy) = centroid(&d.join("fp/mask.exr"));
    let (hx, hy) = centroid(&d.join("hp/mask.exr"));
    assert!(
        ((fx + 0.5) / 2.0 - 0.5 - hx).abs() < 0.15 && ((fy + 0.5) / 2.0 - 0.5 - hy).abs() < 0.15,
        "full ({fx:.2}, {fy:.2}) half ({hx:.2}, {hy:.2})"
    );
    // The shadow is limited to the polygon as clicked: its top edge (row 40 at full size, 20 at
    // half) bounds the change.
    let change = inlay_io::read_rgb(&d.join("hp/change.exr")).unwrap();
    assert!((0..64).all(|x| change.get(x, 18).abs().max_element() == 0.0), "change above the polygon");
    // Bad sizes.
    let out = s(&d.join("bad.exr"));
    let base = ["insert", &s(&scene), "--background", &s(&plate), "--out", &out];
    let with = |extra: &[&str]| {
        let mut a: Vec<String> = base.iter().map(|x| x.to_string()).collect();
        a.extend(extra.iter().map(|x| x.to_string()));
        let r: Vec<&str> = a.iter().map(String::as_str).collect();
        inlay(&r)
    };
    fails(&with(&["--scale", "2"]), &["--scale", "(0, 1]"]);
    fails(&with(&["--scale", "0.5", "--width", "10"]), &["not both"]);
    fails(&with(&["--width", "500"]), &["larger than the camera's 128x96"]);
    fails(&with(&["--width", "0"]), &["at least 1"]);
}

#[test]
fn exposure_from_a_real_plates_exif() {
    let Some(raw0) = inlay_testkit::shared::find_or_skip("data/scenes/pietka_livingroom_mirrorball/raw0.jpg")
    else {
        return;
    };
    let d = temp_dir("exif");
    // The living-room plate is 1500×1000; a camera of that size (19.8 mm on a 23.5 mm APS-C
    // sensor), tried at 150 px wide.
    let f_px = 19.8 / 23.5 * 1500.0;
    let cam = PinholeCamera::look_at(1500, 1000, f_px, DVec3::new(0.0, -2.0, 1.0), DVec3::ZERO, DVec3::Z);
    let scene = d.join("scene.json");
    write_scene(&scene, &cam, true, serde_json::json!({}));
    let out = d.join("final.png");
    let o = inlay(&[
        "insert",
        &s(&scene),
        "--background",
        &s(&raw0),
        "--out",
        &s(&out),
        "--exposure",
        "exif",
        "--width",
        "150",
        "--json",
    ]);
    ok(&o);
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    // ExposureTime 1/40 s, f/5.6, ISO 1600: H = 0.025 · 16 / 5.6².
    let want = 0.025 * 16.0 / (5.6 * 5.6);
    let got = j["exposure_scale"].as_f64().unwrap();
    assert!((got / want - 1.0).abs() < 1e-5, "{got} vs {want}");
    assert_eq!(j["exposure_source"], "exif");
    assert_eq!((j["width"].as_u64(), j["height"].as_u64()), (Some(150), Some(100)));
    // A plate without EXIF: --exposure exif says what to give instead.
    let plain = d.join("plain.png");
    inlay_io::write_rgb8(&plain, &Image::new(1500, 1000, [128u8; 3])).unwrap();
    fails(
        &inlay(&["insert", &s(&scene), "--background", &s(&plain), "--out", &s(&out), "--exposure", "exif"]),
        &["plain.png", "EXIF", "--exposure H"],
    );
}
