//! `inlay insert` with the local-scene keys: a per-pixel albedo measured from a chessboard plate
//! (a shadow darkens dark and light squares in proportion, nothing clips to black), a ground
//! polygon clicked on the plate (pixels outside it keep the plate), and bad polygons.
//!
//! Self-contained: the plate is rendered by `inlay render` from a textured-ground scene.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use inlay_core::glam::{DVec2, DVec3};
use inlay_core::{Image, PinholeCamera, Rgb};

/// The chessboard: 16×16 squares of 0.25 m over the 4 m ground, dark and light albedo.
const SQUARES: usize = 16;
const SQUARE_M: f64 = 0.25;
const DARK: f32 = 0.05;
const LIGHT: f32 = 0.8;
/// The sphere standing on the board.
const SPHERE_R: f64 = 0.35;
/// Direction towards the sun (not unit).
const SUN: [f64; 3] = [0.8, 0.3, 1.0];

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("inlay_insert_local_{}_{name}", std::process::id()));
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

fn s(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

fn camera() -> PinholeCamera {
    PinholeCamera::look_at(320, 240, 300.0, DVec3::new(0.3, -3.0, 1.8), DVec3::new(-0.2, 0.0, 0.0), DVec3::Z)
}

/// A scene: the camera, a soft sky, a sun, the 4 m ground; `extra` adds or overrides keys.
fn write_scene(path: &Path, extra: serde_json::Value) {
    let mut scene = serde_json::json!({
        "camera": serde_json::to_value(camera()).unwrap(),
        "environment": {"radiance": [0.15, 0.15, 0.2]},
        "ground": {"size": 4.0, "albedo": [0.5, 0.5, 0.5]},
        "lights": [{"type": "distant", "direction": SUN, "solid_angle_sr": 6.8e-5,
                    "radiance": [40000.0, 40000.0, 40000.0]}],
        "render": {"spp": 32, "max_depth": 4}
    });
    for (k, v) in extra.as_object().unwrap() {
        if k == "ground" {
            for (gk, gv) in v.as_object().unwrap() {
                scene["ground"][gk] = gv.clone();
            }
        } else {
            scene[k] = v.clone();
        }
    }
    std::fs::write(path, serde_json::to_string_pretty(&scene).unwrap()).unwrap();
}

fn sphere() -> serde_json::Value {
    serde_json::json!([{"type": "sphere", "center": [0.0, 0.0, SPHERE_R], "radius": SPHERE_R,
                        "material": {"type": "diffuse", "albedo": [0.8, 0.8, 0.8]}}])
}

/// The board texture (row 0 at +Y, as the ground texture is laid out), 16 texels a square.
fn board(dir: &Path) -> PathBuf {
    let n = SQUARES * 16;
    let mut img = Image::new(n, n, Rgb::ZERO);
    for row in 0..n {
        for col in 0..n {
            let (i, j) = (col / 16, (n - 1 - row) / 16);
            *img.get_mut(col, row) = Rgb::splat(if (i + j).is_multiple_of(2) { DARK } else { LIGHT });
        }
    }
    let p = dir.join("board.exr");
    inlay_io::write_rgb(&p, &img).unwrap();
    p
}

/// Distance from the sphere's centre to the line `o + t·d` (t > 0), if it passes in front.
fn closest_approach(o: DVec3, d: DVec3) -> Option<f64> {
    let c = DVec3::new(0.0, 0.0, SPHERE_R);
    let d = d.normalize();
    let t = (c - o).dot(d);
    (t > 0.0).then(|| (o + d * t - c).length())
}

/// What a pixel sees: None for the sphere, the sky, or anywhere ambiguous (near a square edge,
/// the shadow's edge or the sphere's outline); else (dark square?, in the sun's shadow?).
fn classify(cam: &PinholeCamera, x: usize, y: usize) -> Option<(bool, bool)> {
    let c = cam.center_world();
    let d = cam.ray_direction_world(DVec2::new(x as f64, y as f64));
    if closest_approach(c, d).is_some_and(|r| r < SPHERE_R * 1.15) || d.z >= 0.0 {
        return None;
    }
    let p = c + d * (-c.z / d.z);
    let (u, v) = ((p.x + 2.0) / SQUARE_M, (p.y + 2.0) / SQUARE_M);
    if !(0.0..SQUARES as f64).contains(&u) || !(0.0..SQUARES as f64).contains(&v) {
        return None;
    }
    let edge = |a: f64| (a - a.round()).abs() < 0.2;
    if edge(u) || edge(v) {
        return None;
    }
    let dark = (u.floor() as usize + v.floor() as usize).is_multiple_of(2);
    let shadow = match closest_approach(p, DVec3::from_array(SUN)) {
        Some(r) if r < 0.8 * SPHERE_R => true,
        Some(r) if r < 1.3 * SPHERE_R => return None,
        _ => false,
    };
    Some((dark, shadow))
}

fn median(mut v: Vec<f32>) -> f32 {
    assert!(!v.is_empty());
    v.sort_by(f32::total_cmp);
    v[v.len() / 2]
}

/// Median final/plate luminance ratio over (dark, shadowed) ground pixels, and the number of
/// ground pixels the composite made black.
fn shadow_ratios(fin: &Image<Rgb>, plate: &Image<Rgb>) -> (f32, f32, f32, usize) {
    let cam = camera();
    let (mut dark, mut light, mut lit) = (Vec::new(), Vec::new(), Vec::new());
    let mut black = 0;
    for y in 0..fin.height {
        for x in 0..fin.width {
            let Some((is_dark, in_shadow)) = classify(&cam, x, y) else { continue };
            let (f, p) = (*fin.get(x, y), *plate.get(x, y));
            if f.min_element() <= 0.0 {
                black += 1;
            }
            let r = inlay_core::color::luminance(f) / inlay_core::color::luminance(p);
            match (in_shadow, is_dark) {
                (true, true) => dark.push(r),
                (true, false) => light.push(r),
                (false, _) => lit.push(r),
            }
        }
    }
    assert!(dark.len() > 20 && light.len() > 20, "{} dark, {} light shadow pixels", dark.len(), light.len());
    (median(dark), median(light), median(lit), black)
}

#[test]
fn plate_albedo_shadows_dark_and_light_squares_in_proportion() {
    let d = temp_dir("board");
    let tex = board(&d);
    // The plate: the board under sun and sky, no sphere.
    let plate_scene = d.join("plate_scene.json");
    write_scene(
        &plate_scene,
        serde_json::json!({"ground": {"texture": s(&tex)}, "render": {"spp": 64, "max_depth": 4}}),
    );
    let plate = d.join("plate.exr");
    ok(&inlay(&["render", &s(&plate_scene), "--out", &s(&plate), "--seed", "11"]));
    let plate_img = inlay_io::read_rgb(&plate).unwrap();

    let run = |name: &str, local: serde_json::Value, mode: &str| -> Image<Rgb> {
        let scene = d.join(format!("{name}.json"));
        let mut extra = serde_json::json!({"objects": sphere(), "plate": s(&plate)});
        if !local.is_null() {
            extra["local"] = local;
        }
        write_scene(&scene, extra);
        let out = d.join(format!("{name}.exr"));
        ok(&inlay(&["insert", &s(&scene), "--out", &s(&out), "--mode", mode, "--passes", &s(&d.join(name))]));
        inlay_io::read_rgb(&out).unwrap()
    };

    // Per-pixel albedo from the plate, differential compositing.
    let fin = run("plate_albedo", serde_json::json!({"albedo": "plate"}), "differential");
    assert!(d.join("plate_albedo/albedo.exr").is_file());
    let (dark, light, lit, black) = shadow_ratios(&fin, &plate_img);
    eprintln!(
        "plate albedo: shadow ratio dark {dark:.3}, light {light:.3}; lit {lit:.3}; {black} black pixels"
    );
    assert!((dark / light - 1.0).abs() < 0.2, "dark {dark} vs light {light}: not in proportion");
    assert!(dark > 0.05 && light < 0.6, "the shadow must darken both ({dark}, {light})");
    assert!((lit - 1.0).abs() < 0.05, "lit ground keeps the plate ({lit})");
    assert_eq!(black, 0, "nothing clips to black");

    // The attenuation formula with the uniform albedo is proportional too.
    let att = run("attenuation", serde_json::Value::Null, "attenuation");
    let (adark, alight, _, ablack) = shadow_ratios(&att, &plate_img);
    eprintln!("attenuation: shadow ratio dark {adark:.3}, light {alight:.3}; {ablack} black pixels");
    assert!((adark / alight - 1.0).abs() < 0.2 && ablack == 0);

    // The uniform albedo with differential compositing is what per-pixel albedo fixes: the
    // shadow's absolute darkening is too much for the dark squares.
    let uni = run("uniform", serde_json::Value::Null, "differential");
    let (udark, ulight, _, ublack) = shadow_ratios(&uni, &plate_img);
    eprintln!("uniform albedo: shadow ratio dark {udark:.3}, light {ulight:.3}; {ublack} black pixels");
    assert!(ublack > 0 && udark < 0.5 * ulight, "the test must tell the methods apart");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn clicked_polygon_limits_the_change_and_bad_polygons_name_the_key() {
    let d = temp_dir("polygon");
    let cam = camera();
    let plate_scene = d.join("plate_scene.json");
    write_scene(&plate_scene, serde_json::json!({"render": {"spp": 16, "max_depth": 4}}));
    let plate = d.join("plate.exr");
    ok(&inlay(&["render", &s(&plate_scene), "--out", &s(&plate), "--seed", "3"]));
    let plate_img = inlay_io::read_rgb(&plate).unwrap();

    // Click the corners of the world square [-0.9, 0.9]² (as a person would on the plate).
    let half = 0.9;
    let corners = [[-half, -half], [half, -half], [half, half], [-half, half]];
    let clicks: Vec<[f64; 2]> =
        corners.iter().map(|[x, y]| cam.project(DVec3::new(*x, *y, 0.0)).unwrap().to_array()).collect();
    let scene = d.join("poly.json");
    write_scene(
        &scene,
        serde_json::json!({"objects": sphere(), "plate": s(&plate), "local": {"ground_pixels": clicks},
                           "render": {"spp": 8, "max_depth": 4}}),
    );
    let out = d.join("poly.exr");
    let o = inlay(&["insert", &s(&scene), "--out", &s(&out), "--json"]);
    ok(&o);
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let poly = summary["ground_polygon"].as_array().unwrap();
    assert_eq!(poly.len(), 4);
    for p in poly {
        let (x, y) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
        assert!((x.abs() - half).abs() < 1e-6 && (y.abs() - half).abs() < 1e-6, "{p}");
    }
    let fin = inlay_io::read_rgb(&out).unwrap();
    let (mut outside, mut changed_inside) = (0, 0);
    let c = cam.center_world();
    for y in 0..fin.height {
        for x in 0..fin.width {
            // Pixels whose whole footprint sees ground outside the square (with a margin).
            let dir = cam.ray_direction_world(DVec2::new(x as f64, y as f64));
            let g = if dir.z < 0.0 { Some(c + dir * (-c.z / dir.z)) } else { None };
            let far_out = g.is_none_or(|g| g.x.abs().max(g.y.abs()) > half + 0.1);
            if far_out && closest_approach(c, dir).is_none_or(|r| r > SPHERE_R * 1.2) {
                assert_eq!(
                    fin.get(x, y),
                    plate_img.get(x, y),
                    "pixel ({x}, {y}) outside the polygon changed"
                );
                outside += 1;
            } else if fin.get(x, y) != plate_img.get(x, y) {
                changed_inside += 1;
            }
        }
    }
    assert!(outside > 1000 && changed_inside > 100, "{outside} outside, {changed_inside} changed inside");

    // The plate twice as bright as the light predicts: `--exposure auto` measures the scale
    // over the polygon's ground.
    let bright = d.join("bright.exr");
    inlay_io::write_rgb(&bright, &plate_img.map(|c| *c * 2.0)).unwrap();
    let o = inlay(&[
        "insert",
        &s(&scene),
        "--background",
        &s(&bright),
        "--out",
        &s(&out),
        "--exposure",
        "auto",
        "--json",
    ]);
    ok(&o);
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let scale = summary["exposure_scale"].as_f64().unwrap();
    eprintln!("exposure auto on a plate 2x too bright: {scale:.4}");
    assert!((scale - 2.0).abs() < 0.04, "estimated exposure {scale}");
    let o = inlay(&["insert", &s(&scene), "--out", &s(&out), "--exposure=-1"]);
    assert!(o.status.code() == Some(2) && String::from_utf8_lossy(&o.stderr).contains("`auto`"));

    // An 8-bit plate through a camera response (gamma 2.2, g(128) = 0, as `inlay hdr` writes
    // it): decoded through it, its scale measured by `--exposure auto`, the PNG encoded through it.
    let g: Vec<f64> = (0..256).map(|z| 2.2 * ((z as f64 + 0.5) / 128.5).ln()).collect();
    let resp = d.join("response.json");
    std::fs::write(&resp, serde_json::json!({"method": "debevec", "log_exposure": [g, g, g]}).to_string())
        .unwrap();
    let code = |v: f32| -> u8 {
        let lv = (v.max(1e-9) as f64).ln();
        (0..256).min_by(|a, b| (g[*a] - lv).abs().total_cmp(&(g[*b] - lv).abs())).unwrap() as u8
    };
    let plate8 = d.join("plate_resp.png");
    inlay_io::write_rgb8(&plate8, &plate_img.map(|c| [code(c.x), code(c.y), code(c.z)])).unwrap();
    let out8 = d.join("resp.exr");
    let o = inlay(&[
        "insert",
        &s(&scene),
        "--background",
        &s(&plate8),
        "--response",
        &s(&resp),
        "--exposure",
        "auto",
        "--out",
        &s(&out8),
        "--json",
    ]);
    ok(&o);
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let scale = summary["exposure_scale"].as_f64().unwrap();
    eprintln!("exposure auto through a gamma-2.2 response: {scale:.4}");
    assert!((scale - 1.0).abs() < 0.03, "{scale}");
    let lin = inlay_io::read_rgb(&out8).unwrap();
    let codes = inlay_io::read_rgb8(&out8.with_extension("png")).unwrap();
    let (mut worst, mut n) = (0.0f64, 0);
    for (c, z) in lin.data.iter().zip(&codes.data) {
        if c.x > 0.05 && c.x < 5.0 {
            // Decoding the PNG's code gives back the linear value within half a code step.
            let z = z[0] as usize;
            let half_step = 0.5 * (g[(z + 1).min(255)] - g[z]).max(g[z] - g[z.saturating_sub(1)]);
            worst = worst.max((g[z] - (c.x as f64).ln()).abs() / half_step);
            n += 1;
        }
    }
    assert!(n > 1000 && worst < 1.01, "{n} pixels, worst log error {worst} half code steps");
    let o = inlay(&["insert", &s(&scene), "--response", &s(&resp), "--out", &s(&out8)]);
    assert!(o.status.code() == Some(2) && String::from_utf8_lossy(&o.stderr).contains("already linear"));

    // Bad polygons fail before rendering, naming the key.
    let bad = |local: serde_json::Value, needles: &[&str]| {
        let p = d.join("bad.json");
        write_scene(&p, serde_json::json!({"objects": sphere(), "plate": s(&plate), "local": local}));
        let o = inlay(&["insert", &s(&p), "--out", &s(&d.join("bad.exr"))]);
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{e}");
        for n in needles {
            assert!(e.contains(n), "{n:?} not in {e:?}");
        }
    };
    bad(
        serde_json::json!({"ground_pixels": [[10.0, 200.0], [300.0, 200.0]]}),
        &["local.ground_pixels", "at least 3"],
    );
    bad(
        serde_json::json!({"ground_pixels": [[10.0, 200.0], [300.0, 200.0], [80.0, 250.0]]}),
        &["local.ground_pixels[2]", "off the 320x240 image"],
    );
    // A camera looking up at the sky.
    let sky = PinholeCamera::look_at(
        320,
        240,
        300.0,
        DVec3::new(0.3, -3.0, 1.8),
        DVec3::new(0.0, 0.0, 6.0),
        DVec3::Z,
    );
    let p = d.join("sky.json");
    write_scene(
        &p,
        serde_json::json!({"camera": serde_json::to_value(sky).unwrap(), "objects": sphere(), "plate": s(&plate),
                           "local": {"ground_pixels": [[10.0, 200.0], [300.0, 200.0], [80.0, 100.0]]}}),
    );
    let o = inlay(&["insert", &s(&p), "--out", &s(&d.join("bad.exr"))]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.code() == Some(2) && e.contains("local.ground_pixels") && e.contains("looks away"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn lens_distortion_puts_the_object_where_the_lens_sees_it() {
    // A small glowing sphere near the image corner (floating, so that the ground it lights stays
    // dim), seen through a barrel lens: in the composite it must appear at OpenCV's distorted
    // projection, not at the pinhole one, and plate pixels away from it keep their value.
    let d = temp_dir("lens");
    let mut cam = camera();
    cam.dist = inlay_core::Distortion([-0.3, 0.05, 0.0, 0.0, 0.0]);
    let c = cam.center_world();
    let dir = cam.ray_direction_world(DVec2::new(270.0, 200.0));
    let centre = c + dir * ((0.3 - c.z) / dir.z);
    let scene = d.join("lens.json");
    write_scene(
        &scene,
        serde_json::json!({
            "camera": serde_json::to_value(&cam).unwrap(),
            "objects": [{"type": "sphere", "center": centre.to_array(), "radius": 0.05,
                         "material": {"type": "emitter", "radiance": [50.0, 50.0, 50.0]}}],
            "lights": [], "render": {"spp": 8, "max_depth": 3}
        }),
    );
    let plate = d.join("plate.exr");
    let plate_img = Image::new(320, 240, Rgb::new(0.3, 0.35, 0.4));
    inlay_io::write_rgb(&plate, &plate_img).unwrap();
    let out = d.join("lens.exr");
    ok(&inlay(&["insert", &s(&scene), "--background", &s(&plate), "--out", &s(&out)]));
    let fin = inlay_io::read_rgb(&out).unwrap();
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
    for y in 0..240 {
        for x in 0..320 {
            if fin.get(x, y).x > 20.0 {
                sx += x as f64;
                sy += y as f64;
                n += 1.0;
            }
        }
    }
    assert!(n > 10.0, "{n} object pixels");
    let seen = DVec2::new(sx / n, sy / n);
    let lens = cam.project(centre).unwrap();
    let pinhole = cam.project_pinhole(centre).unwrap();
    eprintln!("object centroid {seen}, lens projection {lens}, pinhole {pinhole}");
    assert!((lens - pinhole).length() > 5.0, "the test needs visible distortion");
    assert!((seen - lens).length() < 1.0, "centroid {seen} vs lens {lens}");
    assert_eq!(fin.get(20, 20), plate_img.get(20, 20), "a far corner keeps the plate");
    let _ = std::fs::remove_dir_all(&d);
}
