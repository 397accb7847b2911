//! `inlay probe` through the built binary: conversions, ball unwrap, light extraction and bad
//! input (exit status 2 with a one-line error).

use std::path::PathBuf;
use std::process::{Command, Output};

use inlay_core::{Image, Rgb};

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("inlay_probe_cli_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn inlay(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_inlay")).args(args).output().expect("run inlay")
}

fn fails_with(o: &Output, needle: &str) {
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.starts_with("error:") && e.contains(needle), "{needle:?} not in {e:?}");
}

#[test]
fn converts_unwraps_and_extracts_lights() {
    let d = temp_dir("ok");
    // A lat-long sky with a small bright sun at the image centre (+X, horizon).
    let (w, h) = (128, 64);
    let mut env = Image::new(w, h, Rgb::new(0.3, 0.4, 0.6));
    for y in 31..33 {
        for x in 63..65 {
            *env.get_mut(x, y) = Rgb::splat(5000.0);
        }
    }
    let src = d.join("sky.exr");
    inlay_io::write_rgb(&src, &env).unwrap();
    let s = |p: &PathBuf| p.to_string_lossy().to_string();
    let ang = d.join("ang.exr");
    let lights = d.join("lights.json");
    let o = inlay(&[
        "probe",
        &s(&src),
        "--out",
        &s(&ang),
        "--format",
        "angular",
        "--width",
        "128",
        "--lights",
        &s(&lights),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(summary["format"], "angular");
    let l: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&lights).unwrap()).unwrap();
    let dir = &l[0]["direction"];
    assert!(dir[0].as_f64().unwrap() > 0.999, "sun should be at +X: {dir}");
    // Treat the angular map's centre region as a "ball photo" circle and unwrap it back.
    let ball = d.join("ball.exr");
    let o = inlay(&["probe", &s(&src), "--out", &s(&ball), "--format", "mirrorball", "--width", "96"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = inlay(&[
        "probe",
        &s(&ball),
        "--circle",
        "47.5,47.5,47.5",
        "--out",
        &s(&d.join("un.hdr")),
        "--width",
        "128",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let un = inlay_io::read_rgb(&d.join("un.hdr")).unwrap();
    assert_eq!((un.width, un.height), (128, 64));
    let sky = un.get(100, 10).y;
    assert!((sky - 0.4).abs() < 0.05, "{sky}");
}

#[test]
fn bad_input_is_a_clear_error() {
    let d = temp_dir("bad");
    let img = d.join("a.exr");
    inlay_io::write_rgb(&img, &Image::new(40, 30, Rgb::ONE)).unwrap();
    let a = img.to_string_lossy().to_string();
    let out = d.join("o.exr").to_string_lossy().to_string();
    fails_with(&inlay(&["probe", &a, "--out", "x.png"]), ".exr, .hdr or .pfm");
    fails_with(
        &inlay(&["probe", &a, "--out", &out, "--format", "sphere"]),
        "latlong, angular, mirrorball, cube",
    );
    fails_with(&inlay(&["probe", &a, "--out", &out, "--from", "angular"]), "square");
    fails_with(&inlay(&["probe", &a, "--out", &out, "--circle", "20,15,40"]), "does not fit");
    fails_with(&inlay(&["probe", &a, "--out", &out, "--circle", "20,15"]), "CX,CY,R");
    fails_with(&inlay(&["probe", "/nonexistent/b.exr", "--out", &out]), "/nonexistent/b.exr");
    fails_with(&inlay(&["probe", &a, "--out", &out, "--sun-illuminance", "5"]), "needs --lights");
    fails_with(
        &inlay(&["probe", &a, "--out", &out, "--circle", "20,15,10", "--focal-px=-5"]),
        "--focal-px -5: must be a positive number",
    );
}

#[test]
fn output_width_beyond_the_image_limit_is_refused() {
    // `--width 4000000000` panicked ("capacity overflow"), `--width 200000` aborted.
    let d = temp_dir("width");
    let img = d.join("map.exr");
    inlay_io::write_rgb(&img, &Image::new(16, 8, Rgb::ONE)).unwrap();
    let a = img.to_string_lossy().to_string();
    let out = d.join("o.exr");
    let o = out.to_string_lossy().to_string();
    for w in ["4000000000", "200000"] {
        fails_with(
            &inlay(&["probe", &a, "--out", &o, "--width", w]),
            &format!("--width: image width {w} exceeds"),
        );
    }
    fails_with(
        &inlay(&["probe", &a, "--out", &o, "--width", "40000", "--format", "angular"]),
        "INLAY_LIMITS=image-side=N",
    );
    assert!(!out.exists());
}

#[test]
fn a_map_holding_nan_is_refused_naming_the_file() {
    // A PFM with one NaN pixel: the map was refused, but `--lights` failed without a file name.
    let d = temp_dir("nan");
    let (w, h) = (16usize, 8usize);
    let mut bytes = format!("PF\n{w} {h}\n-1.0\n").into_bytes();
    for i in 0..w * h * 3 {
        bytes.extend(if i == 30 { f32::NAN } else { 0.5f32 }.to_le_bytes());
    }
    let map = d.join("nan.pfm");
    std::fs::write(&map, bytes).unwrap();
    let a = map.to_string_lossy().to_string();
    let out = d.join("o.exr");
    let o = out.to_string_lossy().to_string();
    let lights = d.join("l.json").to_string_lossy().to_string();
    fails_with(&inlay(&["probe", &a, "--out", &o]), "nan.pfm: pixel (10, ");
    fails_with(&inlay(&["probe", &a, "--out", &o, "--lights", &lights]), "nan.pfm: pixel (10, ");
    assert!(!out.exists() && !d.join("l.json").exists());
}

#[test]
fn non_finite_or_absurd_numbers_are_refused_naming_the_flag() {
    let d = temp_dir("numbers");
    let img = d.join("ball.exr");
    inlay_io::write_rgb(&img, &Image::new(40, 30, Rgb::ONE)).unwrap();
    let a = img.to_string_lossy().to_string();
    let out = d.join("o.exr");
    let o = out.to_string_lossy().to_string();
    let ball = ["--circle", "20,15,10"];
    for (extra, needle) in [
        (&["--rotate", "nan"][..], "--rotate NaN"),
        (&["--rotate", "inf"], "--rotate inf"),
        (&["--rotate", "1e308"], "--rotate 1e308"),
        (&["--second", &a, "--second-angle", "nan"], "--second-angle NaN"),
        (&["--second", &a, "--second-angle=-1e300"], "--second-angle -1e300"),
        (&["--second", &a, "--second-circle", "20,15,nan"], "--second-circle 20,15,NaN"),
        (&["--focal-px", "nan"], "--focal-px NaN"),
        (&["--focal-px", "inf"], "--focal-px inf"),
        (&["--supersample", "0"], "--supersample 0"),
        (&["--lights", "l.json", "--sun-illuminance", "nan"], "--sun-illuminance NaN"),
    ] {
        let mut args = vec!["probe", &a, "--out", &o];
        args.extend(ball);
        args.extend(extra);
        fails_with(&inlay(&args), needle);
    }
    for circle in ["nan,15,10", "20,inf,10", "20,15,-3"] {
        fails_with(
            &inlay(&["probe", &a, "--out", &o, "--circle", circle]),
            &format!("--circle {}", circle.replace("nan", "NaN")),
        );
    }
    assert!(!out.exists());
}

#[test]
fn two_views_merge_through_the_cli() {
    use inlay_probe::ball::{render_ball_photo, BallCircle};
    use inlay_probe::Mapping;
    let d = temp_dir("two");
    let truth = |v: glam::Vec3| Rgb::new(1.0 + 0.5 * v.x, 1.0 + 0.3 * v.y, 1.0 + 0.4 * v.z);
    let env_for = |angle: f32| {
        let (s, c) = (angle.to_radians().sin(), angle.to_radians().cos());
        let mut img = Image::new(256, 128, Rgb::ZERO);
        for row in 0..128 {
            for col in 0..256 {
                let v = Mapping::LatLong.direction(col as f32 + 0.5, row as f32 + 0.5, 256, 128).unwrap();
                *img.get_mut(col, row) = truth(inlay_core::latlong::world_from_map(v, c, s));
            }
        }
        img
    };
    let circle = BallCircle { cx: 63.5, cy: 63.5, radius: 60.0 };
    let (p1, p2) = (d.join("b1.exr"), d.join("b2.exr"));
    inlay_io::write_rgb(&p1, &render_ball_photo(&env_for(0.0), circle, 128, 128, 2)).unwrap();
    inlay_io::write_rgb(&p2, &render_ball_photo(&env_for(90.0), circle, 128, 128, 2)).unwrap();
    let s = |p: &PathBuf| p.to_string_lossy().to_string();
    let out = d.join("env.exr");
    let o = inlay(&[
        "probe",
        &s(&p1),
        "--circle",
        "63.5,63.5,60",
        "--second",
        &s(&p2),
        "--out",
        &s(&out),
        "--width",
        "256",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let residual = summary["two_view_registration"]["residual_deg"].as_f64().unwrap();
    assert!(residual.abs() <= 360.0 / 256.0 + 1e-9, "{residual}");
    // View 1's blind spot (−X) is filled from view 2.
    let env = inlay_io::read_rgb(&out).unwrap();
    let v = *env.get(0, 64);
    let want = truth(-glam::Vec3::X);
    assert!(((v - want).abs() / want).max_element() < 0.03, "{v} vs {want}");
    fails_with(
        &inlay(&["probe", &s(&p1), "--second", &s(&p2), "--out", &s(&out)]),
        "--second needs --circle",
    );
}

#[test]
fn camera_json_selects_the_perspective_model() {
    use inlay_core::PinholeCamera;
    use inlay_probe::ball::{render_ball_photo, BallCircle};
    let d = temp_dir("cam");
    let env = Image::new(64, 32, Rgb::new(0.5, 0.6, 0.7));
    let photo = render_ball_photo(&env, BallCircle { cx: 79.5, cy: 59.5, radius: 40.0 }, 160, 120, 2);
    let p = d.join("ball.exr");
    inlay_io::write_rgb(&p, &photo).unwrap();
    let cam = PinholeCamera::look_at(
        160,
        120,
        400.0,
        glam::DVec3::new(1.0, 0.0, 0.2),
        glam::DVec3::ZERO,
        glam::DVec3::Z,
    );
    let cam_path = d.join("cam.json");
    std::fs::write(&cam_path, serde_json::to_string(&cam).unwrap()).unwrap();
    let s = |p: &PathBuf| p.to_string_lossy().to_string();
    let out = d.join("env.exr");
    // A ball under a uniform sky on black shows nothing of a mirror: `auto` refuses it (and
    // still draws its best guess), so the circle is given.
    fails_with(
        &inlay(&["probe", &s(&p), "--circle", "auto", "--out", &s(&out)]),
        "give the ball's circle with --circle CX,CY,R",
    );
    assert!(d.join("circle.png").exists());
    let o = inlay(&[
        "probe",
        &s(&p),
        "--circle",
        "79.5,59.5,40",
        "--camera",
        &s(&cam_path),
        "--out",
        &s(&out),
        "--width",
        "128",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let env = inlay_io::read_rgb(&out).unwrap();
    assert!((env.get(64, 20).y - 0.6).abs() < 0.02, "{}", env.get(64, 20));
    // A camera of another size is refused.
    let small = PinholeCamera::look_at(80, 60, 200.0, glam::DVec3::X, glam::DVec3::ZERO, glam::DVec3::Z);
    std::fs::write(&cam_path, serde_json::to_string(&small).unwrap()).unwrap();
    fails_with(
        &inlay(&["probe", &s(&p), "--circle", "79.5,59.5,40", "--camera", &s(&cam_path), "--out", &s(&out)]),
        "80x60",
    );
}

/// The round trip through inlay's own renderer: a mirror sphere rendered under a known
/// environment by `inlay render`, then unwrapped by `inlay probe --circle auto --camera`.
#[test]
fn renderer_mirror_ball_unwraps_to_its_environment() {
    use glam::{DVec3, Vec3};
    use inlay_core::PinholeCamera;
    use inlay_probe::Mapping;
    let d = temp_dir("render");
    let env_fn = |v: Vec3| {
        let stripes = 1.0 + 0.3 * (6.0 * v.z).sin() * (4.0 * v.y.atan2(v.x)).cos();
        Rgb::new(1.0 + 0.5 * v.x, 1.0 + 0.4 * v.y * v.z, 0.6 + 0.4 * v.z * v.z) * stripes
    };
    let (w, h) = (512, 256);
    let mut env = Image::new(w, h, Rgb::ZERO);
    for row in 0..h {
        for col in 0..w {
            *env.get_mut(col, row) =
                env_fn(Mapping::LatLong.direction(col as f32 + 0.5, row as f32 + 0.5, w, h).unwrap());
        }
    }
    inlay_io::write_rgb(&d.join("env.exr"), &env).unwrap();
    let (eye, centre) = (DVec3::new(1.0, -0.7, 0.45), DVec3::new(0.0, 0.0, 0.1));
    let cam = PinholeCamera::look_at(400, 300, 700.0, eye, centre, DVec3::Z);
    std::fs::write(d.join("cam.json"), serde_json::to_string(&cam).unwrap()).unwrap();
    let scene = serde_json::json!({
        "version": 1,
        "camera": cam,
        "environment": {"path": "env.exr"},
        "ground": null,
        "objects": [{"type": "sphere", "center": [0.0, 0.0, 0.1], "radius": 0.15, "material": {"type": "mirror"}}],
        "render": {"spp": 16, "max_depth": 4, "seed": 1}
    });
    std::fs::write(d.join("scene.json"), scene.to_string()).unwrap();
    let s = |n: &str| d.join(n).to_string_lossy().to_string();
    let o = inlay(&["render", &s("scene.json"), "--out", &s("ball.exr")]);
    if !o.status.success() {
        panic!("inlay render failed: {}", String::from_utf8_lossy(&o.stderr));
    }
    // The ball's outline: it is centred (the camera looks at it), angular radius asin(ρ/dist).
    let radius = 700.0 * (0.15 / (eye - centre).length()).asin().tan();
    let circle = format!("199.5,149.5,{radius}");
    let o = inlay(&[
        "probe",
        &s("ball.exr"),
        "--circle",
        &circle,
        "--camera",
        &s("cam.json"),
        "--out",
        &s("back.exr"),
        "--width",
        "512",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Automatic detection lands within a pixel (at grazing angles a mirror ball reflects the
    // very background it stands against, so its outline has little contrast here).
    let o = inlay(&[
        "probe",
        &s("ball.exr"),
        "--circle",
        "auto",
        "--out",
        &s("auto.exr"),
        "--width",
        "64",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let found: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let c = &found["circle"];
    let (fx, fy, fr) = (c["cx"].as_f64().unwrap(), c["cy"].as_f64().unwrap(), c["radius"].as_f64().unwrap());
    assert!(
        (fx - 199.5).abs() < 1.0 && (fy - 149.5).abs() < 1.0 && (fr - radius).abs() < 1.0,
        "({fx}, {fy}, {fr}) vs r {radius}"
    );
    let back = inlay_io::read_rgb(&d.join("back.exr")).unwrap();
    let to_cam = (eye - centre).normalize().as_vec3();
    let mut e = Vec::new();
    for row in 0..h {
        for col in 0..w {
            let v = Mapping::LatLong.direction(col as f32 + 0.5, row as f32 + 0.5, w, h).unwrap();
            if v.dot(to_cam) < -0.5 {
                continue; // the blind spot behind the ball
            }
            e.push(((*back.get(col, row) - env_fn(v)).abs() / env_fn(v)).max_element());
        }
    }
    e.sort_by(f32::total_cmp);
    let (med, p95) = (e[e.len() / 2], e[e.len() * 95 / 100]);
    println!(
        "rendered mirror ball unwrapped: median {med:.4}, p95 {p95:.4} (outside a 120° blind-spot cone)"
    );
    assert!(med < 0.005 && p95 < 0.03, "median {med}, p95 {p95}");
}

/// The sun test: a render lit by the extracted sun + the remaining map matches a render
/// lit by the full Poly Haven sunset map in mean within 1 %.
#[test]
fn extracted_sun_renders_like_the_full_map() {
    use glam::DVec3;
    use inlay_core::PinholeCamera;
    let Some(venice) = inlay_testkit::shared::find_or_skip("data/probes/polyhaven_1k/venice_sunset_1k.hdr")
    else {
        return;
    };
    let d = temp_dir("sun");
    let s = |n: &str| d.join(n).to_string_lossy().to_string();
    let o = inlay(&[
        "probe",
        &venice.to_string_lossy(),
        "--out",
        &s("rest.exr"),
        "--width",
        "1024",
        "--lights",
        &s("lights.json"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let lights: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("lights.json")).unwrap()).unwrap();
    assert_eq!(lights.as_array().map(|l| l.len()), Some(1));
    let cam = PinholeCamera::look_at(
        200,
        150,
        200.0,
        DVec3::new(2.0, -2.0, 1.0),
        DVec3::new(0.0, 0.0, 0.3),
        DVec3::Z,
    );
    let scene = |env: &str, lights: &serde_json::Value| {
        serde_json::json!({
            "version": 1,
            "camera": cam,
            "environment": {"path": env},
            "ground": {"size": 10.0, "albedo": [0.5, 0.5, 0.5]},
            "objects": [{"type": "sphere", "center": [0.0, 0.0, 0.3], "radius": 0.3,
                         "material": {"type": "diffuse", "albedo": [0.7, 0.7, 0.7]}}],
            "lights": lights,
            "render": {"spp": 64, "noise": 0, "max_depth": 3, "seed": 3}
        })
    };
    std::fs::write(d.join("full.json"), scene(&venice.to_string_lossy(), &serde_json::json!([])).to_string())
        .unwrap();
    std::fs::write(d.join("split.json"), scene(&s("rest.exr"), &lights).to_string()).unwrap();
    std::fs::write(d.join("nosun.json"), scene(&s("rest.exr"), &serde_json::json!([])).to_string()).unwrap();
    let mut means = Vec::new();
    for name in ["full", "split", "nosun"] {
        let o = inlay(&["render", &s(&format!("{name}.json")), "--out", &s(&format!("{name}.exr"))]);
        assert!(o.status.success(), "inlay render: {}", String::from_utf8_lossy(&o.stderr));
        let img = inlay_io::read_rgb(&d.join(format!("{name}.exr"))).unwrap();
        means.push(img.mean());
    }
    let rel = ((means[1] - means[0]) / means[0]).abs().max_element();
    println!("mean full {} vs sun + rest {}: {:.4} %", means[0], means[1], 100.0 * rel);
    assert!(rel < 0.01, "{rel}");
    // The sun matters: without it the render is darker, by far more than the mismatch.
    let drop = ((means[0] - means[2]) / means[0]).max_element();
    println!("without the extracted sun the mean drops by {:.1} %", 100.0 * drop);
    assert!(drop > 0.01 && rel < 0.1 * drop, "drop {drop}, mismatch {rel}");
}

/// A room (striped walls, a lamp) as a lat-long map, and a 320×240 photo of it taken towards
/// −X with furniture (boxes) and, when `ball` is set, a chrome ball (60 % reflectance) in it.
fn room_photo(ball: Option<inlay_probe::BallCircle>) -> Image<Rgb> {
    use glam::Vec3;
    use inlay_probe::ball::render_ball_photo;
    use inlay_probe::{sample, Mapping};
    let (ew, eh) = (256, 128);
    let lamp = Vec3::new(0.4, 0.3, 0.85).normalize();
    let mut env = Image::new(ew, eh, Rgb::ZERO);
    for row in 0..eh {
        for col in 0..ew {
            let d = Mapping::LatLong.direction(col as f32 + 0.5, row as f32 + 0.5, ew, eh).unwrap();
            let az = d.y.atan2(d.x);
            let stripe = if ((az * 10.0 / std::f32::consts::PI + 0.37).floor() as i32).rem_euclid(2) == 0 {
                0.7
            } else {
                0.3
            };
            let mut v = if d.z > 0.6 { Rgb::splat(0.9) } else { Rgb::new(0.8, 0.7, 0.55) * stripe };
            if d.dot(lamp) > 0.08f32.cos() {
                v = Rgb::splat(60.0);
            }
            *env.get_mut(col, row) = v;
        }
    }
    let (w, h) = (320usize, 240usize);
    let mut img = Image::new(w, h, Rgb::ZERO);
    for y in 0..h {
        for x in 0..w {
            let d = Vec3::new(-(w as f32), x as f32 - 159.5, 119.5 - y as f32).normalize();
            *img.get_mut(x, y) = sample(&env, Mapping::LatLong, d).unwrap();
        }
    }
    let mut rng = inlay_core::rng::Pcg32::new(5, 1);
    for _ in 0..12 {
        let (x0, y0) = (rng.next_below(w as u32) as usize, rng.next_below(h as u32) as usize);
        let (bw, bh) = (5 + rng.next_below(40) as usize, 5 + rng.next_below(40) as usize);
        let v = Rgb::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 0.7 + Rgb::splat(0.05);
        for y in y0..(y0 + bh).min(h) {
            for x in x0..(x0 + bw).min(w) {
                *img.get_mut(x, y) = v;
            }
        }
    }
    if let Some(c) = ball {
        // The renderer's ball is already weighted by its coverage of each pixel.
        let shot = render_ball_photo(&env, c, w, h, 4);
        for y in 0..h {
            for x in 0..w {
                let r = (x as f64 - c.cx).hypot(y as f64 - c.cy);
                let cover = (c.radius + 0.5 - r).clamp(0.0, 1.0) as f32;
                *img.get_mut(x, y) = *img.get(x, y) * (1.0 - cover) + *shot.get(x, y) * 0.6;
            }
        }
    }
    img
}

#[test]
fn circle_png_is_written_the_ball_found_and_a_photo_is_not_a_map() {
    use inlay_probe::BallCircle;
    let d = temp_dir("circle");
    let s = |p: &PathBuf| p.to_string_lossy().to_string();
    let truth = BallCircle { cx: 190.3, cy: 130.6, radius: 55.2 };
    let photo = d.join("ball.exr");
    inlay_io::write_rgb(&photo, &room_photo(Some(truth))).unwrap();
    let out = d.join("env.exr");
    let pic = d.join("circle.png");
    let o = inlay(&["probe", &s(&photo), "--circle", "auto", "--out", &s(&out), "--width", "64", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let (cx, cy, r) = (
        j["circle"]["cx"].as_f64().unwrap(),
        j["circle"]["cy"].as_f64().unwrap(),
        j["circle"]["radius"].as_f64().unwrap(),
    );
    let conf = j["ball"]["stats"]["confidence"].as_f64().unwrap();
    println!("found ({cx:.2}, {cy:.2}, r {r:.2}) vs {truth:?}, confidence {conf:.3}");
    assert!((cx - truth.cx).hypot(cy - truth.cy) < 1.0 && (r - truth.radius).abs() < 1.0);
    assert!(conf >= 0.5 && j["ball"]["found"] == true, "{j}");
    assert_eq!(j["circle_pictures"][0].as_str().map(PathBuf::from), Some(pic.clone()));
    // The picture: the photo (tone-mapped) with the found circle drawn in green.
    let png = inlay_io::read_rgb8(&pic).unwrap();
    assert_eq!((png.width, png.height), (320, 240));
    let on_rim = *png.get((cx + r).round() as usize, cy.round() as usize);
    assert_eq!(on_rim, [0, 255, 64], "{on_rim:?}");
    // The printed line names the ball, its confidence and the picture.
    std::fs::remove_file(&pic).unwrap();
    let o = inlay(&["probe", &s(&photo), "--circle", "190.3,130.6,55.2", "--out", &s(&out), "--width", "64"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let line = String::from_utf8_lossy(&o.stdout);
    println!("{line}");
    assert!(
        line.contains("ball given (190.3, 130.6) r 55.2, mirror confidence") && line.contains("circle.png")
    );
    assert!(pic.exists(), "circle.png is written for a given circle too");
    // Without a ball the frame is refused (not a wrong circle), and circle.png still shows it.
    std::fs::remove_file(&pic).unwrap();
    let empty = d.join("room.exr");
    inlay_io::write_rgb(&empty, &room_photo(None)).unwrap();
    fails_with(
        &inlay(&["probe", &s(&empty), "--circle", "auto", "--out", &s(&out)]),
        "give the ball's circle with --circle CX,CY,R",
    );
    assert!(pic.exists());
    // A 4:3 photo without --circle is not read as a lat-long map.
    fails_with(
        &inlay(&["probe", &s(&photo), "--out", &s(&out)]),
        "a 320x240 image is not a latlong map (--from latlong, the default, needs a 2:1 image",
    );
    fails_with(&inlay(&["probe", &s(&photo), "--out", &s(&out)]), "give --circle CX,CY,R");
    fails_with(&inlay(&["probe", &s(&photo), "--out", &s(&out), "--from", "cube"]), "6:1 strip");
    fails_with(&inlay(&["probe", &s(&photo), "--out", &s(&out), "--from", "mirrorball"]), "square");
}

/// Four suns of known radiance on a sky of 1: which become lights follows the threshold
/// (a fraction of the brightest) and the count. The map is kept at its size (`--width 256
/// --supersample 1`: an exact copy), so each light holds its sun's radiance above the threshold.
#[test]
fn lights_threshold_and_max_lights_choose_the_lights() {
    use inlay_probe::Mapping;
    let d = temp_dir("lights");
    let s = |p: &PathBuf| p.to_string_lossy().to_string();
    let (w, h) = (256usize, 128usize);
    let suns = [(40usize, 30usize, 1.0e4f32), (100, 50, 5.0e3), (160, 40, 2.0e3), (220, 60, 1.0e3)];
    let mut env = Image::new(w, h, Rgb::ONE);
    for &(x, y, l) in &suns {
        for dy in 0..2 {
            for dx in 0..2 {
                *env.get_mut(x + dx, y + dy) = Rgb::splat(l);
            }
        }
    }
    let map = d.join("suns.exr");
    inlay_io::write_rgb(&map, &env).unwrap();
    let lights = d.join("l.json");
    let run = |extra: &[&str]| -> Vec<serde_json::Value> {
        let mut args = vec![
            "probe".to_string(),
            s(&map),
            "--out".into(),
            s(&d.join("rest.exr")),
            "--lights".into(),
            s(&lights),
            "--width".into(),
            "256".into(),
            "--supersample".into(),
            "1".into(),
        ];
        args.extend(extra.iter().map(|a| a.to_string()));
        let o = Command::new(env!("CARGO_BIN_EXE_inlay")).args(&args).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&lights).unwrap()).unwrap();
        v.as_array().unwrap().clone()
    };
    let radiance = |l: &serde_json::Value| l["radiance"][0].as_f64().unwrap();
    // Default threshold 0.05 × 1e4 = 500: all four, each holding its radiance above 500.
    let all = run(&[]);
    let got: Vec<f64> = all.iter().map(radiance).collect();
    println!("default: {got:?}");
    assert_eq!(got.len(), 4);
    for (g, want) in got.iter().zip([9500.0, 4500.0, 1500.0, 500.0]) {
        assert!((g - want).abs() < 1e-3 * want, "{got:?}");
    }
    // 0.15 × 1e4 = 1500: the 1000 sun is below it and the others hold less.
    let three: Vec<f64> = run(&["--lights-threshold", "0.15"]).iter().map(radiance).collect();
    println!("--lights-threshold 0.15: {three:?}");
    assert_eq!(three.len(), 3);
    for (g, want) in three.iter().zip([8500.0, 3500.0, 500.0]) {
        assert!((g - want).abs() < 1e-3 * want, "{three:?}");
    }
    // At most two: the two most energetic, in order.
    let two = run(&["--max-lights", "2"]);
    assert_eq!(two.len(), 2);
    let dir = |l: &serde_json::Value| {
        glam::Vec3::new(
            l["direction"][0].as_f64().unwrap() as f32,
            l["direction"][1].as_f64().unwrap() as f32,
            l["direction"][2].as_f64().unwrap() as f32,
        )
    };
    for (l, &(x, y, _)) in two.iter().zip(&suns) {
        let want = Mapping::LatLong.direction(x as f32 + 1.0, y as f32 + 1.0, w, h).unwrap();
        assert!(dir(l).dot(want) > 0.9999, "{l} vs {want}");
    }
    let o = d.join("o.exr");
    let (m, l) = (s(&map), s(&lights));
    fails_with(
        &inlay(&["probe", &m, "--out", &s(&o), "--lights", &l, "--lights-threshold", "0"]),
        "--lights-threshold 0: must be in (0, 1]",
    );
    fails_with(
        &inlay(&["probe", &m, "--out", &s(&o), "--lights", &l, "--lights-threshold", "1.5"]),
        "--lights-threshold 1.5",
    );
    fails_with(
        &inlay(&["probe", &m, "--out", &s(&o), "--lights", &l, "--max-lights", "0"]),
        "--max-lights 0: must be in 1..=64",
    );
    fails_with(&inlay(&["probe", &m, "--out", &s(&o), "--max-lights", "2"]), "--lights");
}
