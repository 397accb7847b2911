//! The same seed gives the same image at any thread count; a region rendered alone equals
//! that region of a full render; different seeds differ.

mod common;

use inlay_render::{render, Region, RenderOptions, RenderScene, Visibility};

fn scene() -> RenderScene {
    let cam = inlay_core::PinholeCamera::look_at(
        72,
        40,
        60.0,
        glam::DVec3::new(0.5, -3.0, 1.2),
        glam::DVec3::new(0.0, 0.0, 0.4),
        glam::DVec3::Z,
    );
    let cam = serde_json::to_string(&cam).unwrap();
    let s = common::scene(&format!(
        r#"{{"camera": {cam}, "environment": {{"radiance": [0.8, 0.9, 1.0]}},
            "objects": [
              {{"type": "sphere", "center": [0, 0, 0.4], "radius": 0.4,
                "material": {{"type": "roughplastic", "albedo": [0.7, 0.3, 0.2], "alpha": 0.2}}}},
              {{"type": "sphere", "center": [0.8, 0.3, 0.3], "radius": 0.3, "material": {{"type": "dielectric"}}}}],
            "lights": [{{"type": "distant", "direction": [0.3, -0.4, 0.8], "solid_angle_sr": 0.001, "radiance": [500, 480, 450]}}]}}"#
    ));
    RenderScene::build(&s, Visibility::All)
}

#[test]
fn one_and_two_threads_give_identical_images() {
    let rs = scene();
    let a = render(&rs, &RenderOptions { spp: 16, seed: 3, threads: Some(1), ..Default::default() }).unwrap();
    let b = render(&rs, &RenderOptions { spp: 16, seed: 3, threads: Some(2), ..Default::default() }).unwrap();
    assert!(a.beauty.iter().zip(&b.beauty).all(|(x, y)| x.to_array() == y.to_array()));
    assert_eq!(a.alpha, b.alpha);
    assert_eq!(a.depth, b.depth);
    let c = render(&rs, &RenderOptions { spp: 16, seed: 4, threads: Some(2), ..Default::default() }).unwrap();
    assert!(a.beauty.iter().zip(&c.beauty).any(|(x, y)| x != y), "another seed must change the noise");
}

#[test]
fn a_region_alone_equals_the_same_region_of_a_full_render() {
    let rs = scene();
    let full = render(&rs, &RenderOptions { spp: 8, seed: 1, ..Default::default() }).unwrap();
    let region = Region { x0: 13, y0: 7, x1: 50, y1: 33 };
    let part =
        render(&rs, &RenderOptions { spp: 8, seed: 1, region: Some(region), ..Default::default() }).unwrap();
    for y in 0..full.height {
        for x in 0..full.width {
            let i = y * full.width + x;
            let inside = (region.x0..region.x1).contains(&x) && (region.y0..region.y1).contains(&y);
            if inside {
                assert_eq!(part.beauty[i].to_array(), full.beauty[i].to_array(), "pixel ({x}, {y})");
            } else {
                assert_eq!(part.beauty[i], glam::Vec3::ZERO);
            }
        }
    }
}
