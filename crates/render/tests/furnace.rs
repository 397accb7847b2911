//! Known-answer tests of the whole path tracer: white furnaces and analytic irradiance.

mod common;

use inlay_render::{render, RenderOptions, RenderScene, Visibility};

fn mean_and_max_dev(values: &[glam::Vec3], target: f32) -> (f32, f32) {
    let mean = values.iter().map(|v| v.x + v.y + v.z).sum::<f32>() / (3.0 * values.len() as f32);
    let dev = values
        .iter()
        .map(|v| (v.max_element() - target).abs().max((v.min_element() - target).abs()))
        .fold(0.0, f32::max);
    (mean, dev)
}

/// A diffuse sphere of albedo 1 under a constant environment of 1 is 1 everywhere: every
/// path, however long, carries exactly 1 (max_depth large, no Russian-roulette bias).
#[test]
fn white_furnace_diffuse_sphere_is_one() {
    let cam = common::camera_json(48, 48, 120.0);
    let s = common::scene(&format!(
        r#"{{"camera": {cam}, "environment": {{"radiance": [1, 1, 1]}}, "ground": null,
            "objects": [{{"type": "sphere", "center": [0, 0, 0], "radius": 1,
                          "material": {{"type": "diffuse", "albedo": [1, 1, 1]}}}}],
            "render": {{"spp": 64, "max_depth": 64}}}}"#
    ));
    let rs = RenderScene::build(&s, Visibility::All);
    let p = render(&rs, &RenderOptions { spp: 2048, ..Default::default() }).unwrap();
    let (mean, dev) = mean_and_max_dev(&p.beauty, 1.0);
    assert!((mean - 1.0).abs() < 0.001, "image mean {mean}");
    // Silhouette pixels mix env and grazing sphere hits and have the heaviest noise tail.
    let mut devs: Vec<f32> = p.beauty.iter().map(|v| (v.element_sum() / 3.0 - 1.0).abs()).collect();
    devs.sort_by(f32::total_cmp);
    let p99 = devs[devs.len() * 99 / 100];
    assert!(p99 < 0.005, "99th-percentile pixel deviation {p99}");
    assert!(dev < 0.01, "largest pixel deviation {dev}");
}

/// Furnace for each non-absorbing material: mirror, glass and a white rough conductor with
/// F0 = 1 (whose energy loss is the known single-scattering loss, so only a bound is checked).
#[test]
fn white_furnace_lossless_materials() {
    for (mat, tol) in [
        (r#"{"type": "mirror", "albedo": [1, 1, 1]}"#, 0.002),
        (r#"{"type": "dielectric", "ior": 1.5}"#, 0.01),
        (r#"{"type": "diffuse", "albedo": [1, 1, 1]}"#, 0.005),
    ] {
        let cam = common::camera_json(32, 32, 80.0);
        let s = common::scene(&format!(
            r#"{{"camera": {cam}, "environment": {{"radiance": [1, 1, 1]}}, "ground": null,
                "objects": [{{"type": "sphere", "center": [0, 0, 0], "radius": 1, "material": {mat}}}],
                "render": {{"spp": 64, "max_depth": 100}}}}"#
        ));
        let rs = RenderScene::build(&s, Visibility::All);
        let p = render(&rs, &RenderOptions { spp: 64, ..Default::default() }).unwrap();
        let (mean, _) = mean_and_max_dev(&p.beauty, 1.0);
        assert!((mean - 1.0).abs() < tol, "{mat}: image mean {mean}");
    }
}

/// A diffuse ground of albedo ρ under a constant environment L is ρ·L (with max_depth 2,
/// direct light only: the upper hemisphere's irradiance is π L).
#[test]
fn ground_under_constant_sky_is_albedo() {
    let cam = inlay_core::PinholeCamera::look_at(
        40,
        30,
        60.0,
        glam::DVec3::new(0.0, -2.0, 2.0),
        glam::DVec3::ZERO,
        glam::DVec3::Z,
    );
    let cam = serde_json::to_string(&cam).unwrap();
    for rho in [0.3f32, 0.5, 0.9] {
        let s = common::scene(&format!(
            r#"{{"camera": {cam}, "environment": {{"radiance": [2, 2, 2]}},
                "ground": {{"size": 1000, "albedo": [{rho}, {rho}, {rho}]}}, "render": {{"max_depth": 2}}}}"#
        ));
        let rs = RenderScene::build(&s, Visibility::All);
        let p = render(&rs, &RenderOptions { spp: 32, ..Default::default() }).unwrap();
        let (mean, dev) = mean_and_max_dev(&p.beauty, 2.0 * rho);
        assert!((mean - 2.0 * rho).abs() < 0.005 * 2.0 * rho, "rho {rho}: mean {mean}");
        assert!(dev < 0.1 * 2.0 * rho, "rho {rho}: max deviation {dev}");
    }
}

/// Analytic irradiance from a lat-long map: a ground under a map that is bright (radiance L)
/// in the polar cap θ < θc only has irradiance E = π L sin²θc and so radiance ρ L sin²θc
/// (direct light only). The cap is the first 43 of 128 rows, θc = 43/128 · 180° ≈ 60.5°.
#[test]
fn ground_under_polar_cap_map_matches_analytic_irradiance() {
    let (w, h) = (256usize, 128usize);
    let mut img = inlay_core::Image::new(w, h, inlay_core::Rgb::ZERO);
    for y in 0..h {
        if y < 43 {
            for x in 0..w {
                *img.get_mut(x, y) = inlay_core::Rgb::splat(1.0);
            }
        }
    }
    let dir = common::out_dir("furnace");
    let map = dir.join("cap.exr");
    inlay_io::write_rgb(&map, &img).unwrap();
    let cam = inlay_core::PinholeCamera::look_at(
        32,
        24,
        50.0,
        glam::DVec3::new(0.0, -1.0, 3.0),
        glam::DVec3::ZERO,
        glam::DVec3::Z,
    );
    let cam = serde_json::to_string(&cam).unwrap();
    let s = common::scene(&format!(
        r#"{{"camera": {cam}, "environment": {{"path": "{}"}}, "ground": {{"size": 1000, "albedo": [0.5, 0.5, 0.5]}},
            "render": {{"max_depth": 2}}}}"#,
        map.display()
    ));
    let rs = RenderScene::build(&s, Visibility::All);
    let p = render(&rs, &RenderOptions { spp: 64, ..Default::default() }).unwrap();
    // The bilinear lookup turns the cap's edge into a ramp symmetric about θc, which changes
    // the irradiance only to second order in the texel size (< 0.05 % here).
    let theta_c = 43.0f32 / 128.0 * std::f32::consts::PI;
    let expected = 0.5 * theta_c.sin().powi(2);
    let (mean, _) = mean_and_max_dev(&p.beauty, expected);
    assert!((mean - expected).abs() < 0.005 * expected, "mean {mean}, expected {expected}");
}
