//! Motion blur: a grey sphere crossing the frame during the shutter leaves the analytic
//! smear. Under a constant sky of radiance 1 with direct light only, the sphere (albedo ρ,
//! convex, unoccluded) has radiance ρ and the sky 1, so each pixel's value is
//! 1 − (1 − ρ)·f, f the fraction of (pixel area × shutter time) in which its ray meets the
//! sphere. The same holds for a moving mesh instance and for a deforming mesh sequence
//! (one OBJ per frame, vertices interpolated over the shutter).

mod common;

use glam::{DVec2, DVec3};
use inlay_render::{render, RenderOptions, RenderScene, Visibility};

const W: u32 = 96;
const H: u32 = 48;
const FX: f64 = 60.0;
const RADIUS: f64 = 0.3;
const ALBEDO: f64 = 0.5;

/// The sphere moves from x = −1 at frame 0 to x = +1 at frame 1; frame f is exposed over
/// [f, f + shutter).
fn scene(shutter: f64, interpolation: &str) -> inlay_scene::LoadedScene {
    common::scene(&format!(
        r#"{{"camera": {cam}, "ground": null, "environment": {{"radiance": [1, 1, 1]}},
            "objects": [{{"type": "sphere", "center": [0, 0, 0], "radius": {RADIUS},
                "material": {{"type": "diffuse", "albedo": [{ALBEDO}, {ALBEDO}, {ALBEDO}]}},
                "animation": {{"interpolation": "{interpolation}", "keys": [
                    {{"frame": 0, "translate": [-1, 0, 0]}},
                    {{"frame": 1, "translate": [1, 0, 0]}}]}}}}],
            "render": {{"max_depth": 2, "shutter": {shutter}}}}}"#,
        cam = common::camera_json(W, H, FX)
    ))
}

/// The same motion for a unit UV-sphere mesh scaled to the radius (a moving instance with its
/// own BVH instead of an analytic sphere).
fn mesh_scene(shutter: f64) -> inlay_scene::LoadedScene {
    let (nu, nv) = (96, 48);
    let mut obj = String::new();
    for j in 0..=nv {
        let theta = std::f64::consts::PI * j as f64 / nv as f64;
        for i in 0..nu {
            let phi = std::f64::consts::TAU * i as f64 / nu as f64;
            obj += &format!("v {} {} {}\n", theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos());
        }
    }
    let v = |i: usize, j: usize| j * nu + (i % nu) + 1;
    for j in 0..nv {
        for i in 0..nu {
            obj += &format!("f {} {} {} {}\n", v(i, j), v(i, j + 1), v(i + 1, j + 1), v(i + 1, j));
        }
    }
    let path = common::out_dir("motion_blur").join("uv_sphere.obj");
    std::fs::write(&path, obj).unwrap();
    common::scene(&format!(
        r#"{{"camera": {cam}, "ground": null, "environment": {{"radiance": [1, 1, 1]}},
            "objects": [{{"type": "mesh", "path": "{path}",
                "material": {{"type": "diffuse", "albedo": [{ALBEDO}, {ALBEDO}, {ALBEDO}]}},
                "animation": {{"keys": [
                    {{"frame": 0, "translate": [-1, 0, 0], "scale": {RADIUS}}},
                    {{"frame": 1, "translate": [1, 0, 0], "scale": {RADIUS}}}]}}}}],
            "render": {{"max_depth": 2, "shutter": {shutter}}}}}"#,
        cam = common::camera_json(W, H, FX),
        path = path.display()
    ))
}

/// The same motion as a deforming mesh sequence: `ball_0000.obj` at x = −1 and
/// `ball_0001.obj` at x = +1 (frame 0 loaded; the renderer interpolates the vertices).
fn sequence_scene(shutter: f64) -> inlay_scene::LoadedScene {
    let dir = common::out_dir("motion_blur_sequence");
    let unit = std::fs::read_to_string(common::out_dir("motion_blur").join("uv_sphere.obj")).unwrap();
    for (frame, dx) in [(0, -1.0), (1, 1.0)] {
        let moved: String = unit
            .lines()
            .map(|l| match l.strip_prefix("v ") {
                Some(v) => {
                    let c: Vec<f64> = v.split_whitespace().map(|x| x.parse().unwrap()).collect();
                    format!("v {} {} {}\n", c[0] * RADIUS + dx, c[1] * RADIUS, c[2] * RADIUS)
                }
                None => format!("{l}\n"),
            })
            .collect();
        std::fs::write(dir.join(format!("ball_{frame:04}.obj")), moved).unwrap();
    }
    let scene = dir.join("scene.json");
    std::fs::write(
        &scene,
        format!(
            r#"{{"camera": {cam}, "ground": null, "environment": {{"radiance": [1, 1, 1]}},
                "objects": [{{"type": "mesh", "path": "ball_%04d.obj",
                    "material": {{"type": "diffuse", "albedo": [{ALBEDO}, {ALBEDO}, {ALBEDO}]}}}}],
                "render": {{"max_depth": 2, "shutter": {shutter}}}}}"#,
            cam = common::camera_json(W, H, FX)
        ),
    )
    .unwrap();
    inlay_scene::load_scene_frame(&scene, 0).unwrap_or_else(|e| panic!("{e}"))
}

/// Fraction of [t0, t1] during which the ray o + s·d (unit d) meets the sphere of radius r
/// centred at c0 + v·t: the squared distance from the centre to the line is quadratic in t.
fn hit_fraction(o: DVec3, d: DVec3, c0: DVec3, v: DVec3, r: f64, t0: f64, t1: f64) -> f64 {
    let w0 = c0 - o;
    let a = v.length_squared() - v.dot(d).powi(2);
    let b = 2.0 * (w0.dot(v) - w0.dot(d) * v.dot(d));
    let c = w0.length_squared() - w0.dot(d).powi(2) - r * r;
    let disc = b * b - 4.0 * a * c;
    if a <= 0.0 || disc <= 0.0 {
        return if c <= 0.0 { 1.0 } else { 0.0 };
    }
    let q = disc.sqrt();
    let (lo, hi) = ((-b - q) / (2.0 * a), (-b + q) / (2.0 * a));
    ((hi.min(t1) - lo.max(t0)).max(0.0)) / (t1 - t0)
}

/// The analytic coverage f per pixel for the exposure [t0, t1) of the frame-0 motion
/// (16×16 sub-pixel grid).
fn analytic(t0: f64, t1: f64) -> Vec<f64> {
    let cam = inlay_core::PinholeCamera::look_at(W, H, FX, DVec3::new(0.0, -4.0, 0.0), DVec3::ZERO, DVec3::Z);
    let world_from_camera = cam.camera_from_world_rotation().transpose();
    let o = cam.center_world();
    let (c0, v) = (DVec3::new(-1.0, 0.0, 0.0), DVec3::new(2.0, 0.0, 0.0));
    let n = 16;
    let mut out = Vec::with_capacity((W * H) as usize);
    for y in 0..H {
        for x in 0..W {
            let mut sum = 0.0;
            for j in 0..n {
                for i in 0..n {
                    let px = x as f64 - 0.5 + (i as f64 + 0.5) / n as f64;
                    let py = y as f64 - 0.5 + (j as f64 + 0.5) / n as f64;
                    let q = cam.normalized_from_pixel(DVec2::new(px, py));
                    let d = (world_from_camera * DVec3::new(q.x, q.y, 1.0)).normalize();
                    sum += hit_fraction(o, d, c0, v, RADIUS, t0, t1);
                }
            }
            out.push(sum / (n * n) as f64);
        }
    }
    out
}

/// The pixel value of coverage f.
fn value(f: f64) -> f64 {
    1.0 - (1.0 - ALBEDO) * f
}

/// Pixels whose rendered value is inconsistent with coverage `f`: beyond 5σ of the noise of
/// `spp` samples — the hit/miss choice (binomial) plus the sphere's direct-light estimate
/// (variance below 0.5 per sample; both upper bounds, the samples are stratified) — plus the
/// sub-pixel grid's quadrature error.
fn outliers(img: &[f32], f: &[f64], spp: u32) -> usize {
    img.iter()
        .zip(f)
        .filter(|(g, f)| {
            let p = f.clamp(0.0, 1.0);
            let var = (1.0 - ALBEDO).powi(2) * p * (1.0 - p) + 0.5 * p;
            let sigma = (var / spp as f64).sqrt();
            (**g as f64 - value(p)).abs() > 5.0 * sigma + 0.01
        })
        .count()
}

/// Columns whose summed darkening is inconsistent with the analytic profile of coverage `f`
/// (the smear's shape along the motion), with the per-pixel noise bound of [`outliers`].
fn column_outliers(img: &[f32], f: &[f64], spp: u32) -> usize {
    (0..W as usize)
        .filter(|&x| {
            let (mut got, mut want, mut var) = (0.0, 0.0, 0.0);
            for y in 0..H as usize {
                let i = y * W as usize + x;
                let p = f[i].clamp(0.0, 1.0);
                got += img[i] as f64;
                want += value(p);
                var += ((1.0 - ALBEDO).powi(2) * p * (1.0 - p) + 0.5 * p) / spp as f64;
            }
            (got - want).abs() > 5.0 * var.sqrt() + 0.02
        })
        .count()
}

#[test]
fn a_sphere_crossing_the_frame_leaves_the_analytic_smear() {
    let spp = 128;
    for (shutter, kind) in [(1.0, 0), (0.5, 0), (1.0, 1), (1.0, 2), (0.5, 2)] {
        let s = match kind {
            0 => scene(shutter, "linear"),
            1 => mesh_scene(shutter),
            _ => sequence_scene(shutter),
        };
        let rs = RenderScene::build(&s, Visibility::All);
        let p = render(&rs, &RenderOptions { spp, seed: 3, ..Default::default() }).unwrap();
        let img: Vec<f32> = p.beauty.iter().map(|c| c.x).collect();
        let want = analytic(0.0, shutter);
        let bad = outliers(&img, &want, spp);
        // The darkening, summed over the image: (1 − ρ)·Σf.
        let dark_got: f64 = img.iter().map(|v| 1.0 - *v as f64).sum();
        let dark_want: f64 = (1.0 - ALBEDO) * want.iter().sum::<f64>();
        assert!(dark_want > 10.0, "the smear must be visible");
        assert!(
            (dark_got / dark_want - 1.0).abs() < 0.01,
            "shutter {shutter}: darkening {dark_got:.3} vs analytic {dark_want:.3}"
        );
        assert_eq!(bad, 0, "shutter {shutter}: {bad} pixels off the analytic smear");
        let bad_columns = column_outliers(&img, &want, spp);
        assert_eq!(bad_columns, 0, "shutter {shutter}: {bad_columns} columns off the analytic profile");
        // The mask pass (object coverage) is the same fraction.
        let mask_sum: f64 = p.mask.iter().map(|v| *v as f64).sum();
        let cover: f64 = want.iter().sum();
        assert!((mask_sum / cover - 1.0).abs() < 0.01, "mask {mask_sum:.3} vs {cover:.3}");
    }
    // The same test tells a sharp sphere (no shutter) from the smear.
    let sharp = render(
        &RenderScene::build(&scene(0.0, "linear"), Visibility::All),
        &RenderOptions { spp, seed: 3, ..Default::default() },
    )
    .unwrap();
    let img: Vec<f32> = sharp.beauty.iter().map(|c| c.x).collect();
    let bad_columns = column_outliers(&img, &analytic(0.0, 1.0), spp);
    assert!(bad_columns > 30, "a sharp sphere passed as the smear ({bad_columns} columns off)");
    // Without shutter the sphere stands where it is at the frame's start, x = −1.
    assert_eq!(outliers(&img, &analytic(0.0, 1e-9), spp), 0);
}

#[test]
fn motion_blur_is_deterministic_across_threads_and_frames_differ() {
    let s = scene(1.0, "bezier");
    let rs = RenderScene::build(&s, Visibility::All);
    let a = render(&rs, &RenderOptions { spp: 8, seed: 1, threads: Some(1), ..Default::default() }).unwrap();
    let b = render(&rs, &RenderOptions { spp: 8, seed: 1, threads: Some(2), ..Default::default() }).unwrap();
    assert_eq!(a.beauty, b.beauty);
    // Frame 1 starts where the motion ends: the sphere rests at x = +1 (keys clamp).
    let f1 = RenderScene::build_frame(&s, Visibility::All, 1);
    let c = render(&f1, &RenderOptions { spp: 8, seed: 1, frame: 1, ..Default::default() }).unwrap();
    let mask_at = |x: usize| -> f32 { (0..H as usize).map(|y| c.mask[y * W as usize + x]).sum() };
    let (left, right) = (mask_at(48 - 15), mask_at(48 + 15));
    assert!(left == 0.0 && right > 1.0, "left {left}, right {right}");
}
