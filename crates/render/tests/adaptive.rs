//! Adaptive sampling of a plain render against a known answer: a diffuse sphere of albedo ½
//! under a constant sky of 1 has radiance exactly ½ wherever the camera sees it (convex, so
//! every point sees the whole upper hemisphere of sky), the sky 1.

mod common;

use inlay_render::{render_adaptive, AdaptiveOptions, Region, RenderOptions, RenderScene, Visibility};

const NOISE: f32 = 0.01;
const MAX_SPP: u32 = 1024;
const MIN_SPP: u32 = 4;

fn scene() -> RenderScene {
    let cam = common::camera_json(64, 48, 70.0);
    let s = common::scene(&format!(
        r#"{{"camera": {cam}, "environment": {{"radiance": [1, 1, 1]}}, "ground": null,
            "objects": [{{"type": "sphere", "center": [0, 0, 0], "radius": 1,
                          "material": {{"type": "diffuse", "albedo": [0.5, 0.5, 0.5]}}}}],
            "render": {{"max_depth": 4}}}}"#
    ));
    RenderScene::build(&s, Visibility::All)
}

/// The noise target is met where the answer is known, the sky (no noise) stops at the first
/// pass, the sphere stops before the cap, and the result does not depend on the thread count
/// or on rendering a region alone.
#[test]
fn the_noise_target_is_met_against_the_exact_answer_and_the_sky_stops_at_once() {
    let rs = scene();
    let adaptive = AdaptiveOptions { min_spp: MIN_SPP, noise: NOISE };
    let opts = RenderOptions { spp: MAX_SPP, seed: 3, threads: Some(2), ..Default::default() };
    let (p, n) = render_adaptive(&rs, &opts, &adaptive).unwrap();
    let lum = |v: glam::Vec3| inlay_core::color::luminance(v);
    let (mut errs, mut sphere_samples, mut sky) = (Vec::new(), 0u64, 0usize);
    for (i, &ni) in n.iter().enumerate() {
        if p.alpha[i] == 1.0 {
            errs.push((lum(p.beauty[i]) - 0.5).abs() / 0.5);
            sphere_samples += ni as u64;
        } else if p.alpha[i] == 0.0 {
            // Away from the sphere (its 3×3 neighbourhood all sky): no error, no more samples.
            let (x, y, w) = ((i % p.width) as i64, (i / p.width) as i64, p.width as i64);
            let open_sky = (-1..=1).all(|dy| {
                (-1..=1).all(|dx| {
                    let (xx, yy) = (x + dx, y + dy);
                    !(0..w).contains(&xx)
                        || !(0..p.height as i64).contains(&yy)
                        || p.alpha[(yy * w + xx) as usize] == 0.0
                })
            });
            if open_sky {
                assert_eq!(ni, MIN_SPP, "sky pixel {i}");
            }
            assert!((lum(p.beauty[i]) - 1.0).abs() < 1e-5, "sky pixel {i}: {}", lum(p.beauty[i]));
            sky += 1;
        }
    }
    assert!(errs.len() > 500 && sky > 1000, "{} sphere and {sky} sky pixels", errs.len());
    let mean_err = errs.iter().sum::<f32>() / errs.len() as f32;
    errs.sort_by(f32::total_cmp);
    let p99 = errs[errs.len() * 99 / 100];
    let mean_spp = sphere_samples as f64 / errs.len() as f64;
    eprintln!(
        "noise target {NOISE}: mean relative error {mean_err:.5}, 99th percentile {p99:.5}, \
         {mean_spp:.1} samples per sphere pixel (cap {MAX_SPP})"
    );
    assert!(mean_err <= NOISE, "mean relative error {mean_err} over the target {NOISE}");
    assert!(p99 <= 3.0 * NOISE, "99th-percentile relative error {p99}");
    assert!(mean_spp < 0.5 * MAX_SPP as f64, "{mean_spp} samples per sphere pixel");
    assert!(
        mean_spp > 2.0 * MIN_SPP as f64,
        "{mean_spp} samples per sphere pixel: the target asked for none"
    );

    // One thread; a region alone.
    let one = RenderOptions { threads: Some(1), ..opts };
    let (q, m) = render_adaptive(&rs, &one, &adaptive).unwrap();
    assert_eq!((&q.beauty, &m), (&p.beauty, &n));
    let region = Region { x0: 13, y0: 7, x1: 45, y1: 30 };
    let (r, k) = render_adaptive(&rs, &RenderOptions { region: Some(region), ..opts }, &adaptive).unwrap();
    let w = p.width;
    for y in 0..p.height {
        for x in 0..w {
            let i = y * w + x;
            if (region.x0..region.x1).contains(&x) && (region.y0..region.y1).contains(&y) {
                assert_eq!((r.beauty[i], k[i]), (p.beauty[i], n[i]), "pixel ({x}, {y})");
            } else {
                assert_eq!((r.beauty[i], k[i]), (glam::Vec3::ZERO, 0), "pixel ({x}, {y}) outside");
            }
        }
    }
}

/// A tighter target spends more samples and reaches a smaller error.
#[test]
fn a_tighter_target_takes_more_samples_for_less_error() {
    let rs = scene();
    let opts = RenderOptions { spp: MAX_SPP, seed: 5, ..Default::default() };
    let run = |noise: f32| {
        let (p, n) = render_adaptive(&rs, &opts, &AdaptiveOptions { min_spp: MIN_SPP, noise }).unwrap();
        let sphere: Vec<usize> = (0..n.len()).filter(|&i| p.alpha[i] == 1.0).collect();
        let err =
            sphere.iter().map(|&i| (inlay_core::color::luminance(p.beauty[i]) - 0.5).powi(2)).sum::<f32>()
                / sphere.len() as f32;
        let spp = sphere.iter().map(|&i| n[i] as f64).sum::<f64>() / sphere.len() as f64;
        (err.sqrt(), spp)
    };
    let (loose, tight) = (run(0.04), run(0.01));
    eprintln!(
        "noise 0.04: RMSE {:.5} at {:.1} spp; 0.01: {:.5} at {:.1} spp",
        loose.0, loose.1, tight.0, tight.1
    );
    assert!(tight.1 > 2.0 * loose.1 && tight.0 < 0.6 * loose.0, "{loose:?} vs {tight:?}");
}
