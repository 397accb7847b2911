//! The studio's progressive insertion: passes of samples whose means, weighted by their
//! counts, make each refinement the insertion at the samples so far — the last one equals a
//! single insertion at the total count, up to float rounding.

use std::path::PathBuf;

use inlay_core::glam::DVec3;
use inlay_core::{Image, PinholeCamera, Rgb};
use inlay_pipeline::insert::{progressive, Exposure, InsertSettings};
use inlay_pipeline::Quiet;

#[test]
fn the_last_refinement_is_the_insertion_at_all_its_samples() {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("progressive");
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let (w, h) = (64u32, 48u32);
    let plate = Image {
        width: w as usize,
        height: h as usize,
        data: vec![Rgb::new(0.3, 0.3, 0.28); (w * h) as usize],
    };
    inlay_io::write_rgb(&d.join("plate.exr"), &plate).unwrap();
    let cam =
        PinholeCamera::look_at(w, h, 60.0, DVec3::new(0.0, -2.0, 1.2), DVec3::new(0.0, 0.0, 0.2), DVec3::Z);
    let scene = d.join("scene.json");
    std::fs::write(
        &scene,
        serde_json::json!({
            "camera": serde_json::to_value(&cam).unwrap(),
            "plate": "plate.exr",
            "environment": {"radiance": [0.5, 0.55, 0.6]},
            "ground": {"z": 0, "size": 4, "albedo": [0.5, 0.5, 0.5], "shadow_catcher": true},
            "objects": [{"type": "sphere", "center": [0, 0, 0.25], "radius": 0.25,
                         "material": {"type": "roughplastic", "albedo": [0.7, 0.3, 0.2], "alpha": 0.2}}],
            "lights": [{"type": "distant", "direction": [0.4, -0.3, 0.8], "solid_angle_sr": 6.8e-5,
                        "radiance": [2e4, 1.9e4, 1.8e4]}],
            "render": {"spp": 8, "noise": 0, "max_depth": 4, "seed": 3}
        })
        .to_string(),
    )
    .unwrap();
    let mut one = InsertSettings::new(scene.clone(), d.join("one.exr"));
    one.exposure = Exposure::Given(1.0);
    inlay_pipeline::insert::run(&one, &Quiet::default()).unwrap();
    let mut prog = one.clone();
    prog.out = d.join("p_0.exr");
    let mut seen = Vec::new();
    progressive(
        &prog,
        &[2, 2, 4],
        &|k| d.join(format!("p_{k}.exr")),
        &|_| None,
        &Quiet::default(),
        &mut |r| seen.push(r.spp),
    )
    .unwrap();
    assert_eq!(seen, [2, 4, 8]);
    let read = |n: &str| inlay_io::read_rgb(&d.join(n)).unwrap();
    let (a, b, first) = (read("one.exr"), read("p_2.exr"), read("p_0.exr"));
    let max_diff =
        a.data.iter().zip(&b.data).map(|(p, q)| (*p - *q).abs().max_element()).fold(0.0f32, f32::max);
    let first_diff =
        a.data.iter().zip(&first.data).map(|(p, q)| (*p - *q).abs().max_element()).fold(0.0f32, f32::max);
    println!("last refinement vs one render: {max_diff:e}; first (2 spp) vs it: {first_diff:e}");
    assert!(max_diff < 1e-4, "{max_diff}");
    // The first refinement, at 2 spp, is a noisier picture of the same insertion.
    assert!(first_diff > 1e-3, "{first_diff}");
}
