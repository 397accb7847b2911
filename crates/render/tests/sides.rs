//! One- and two-sided materials: an object's back faces absorb, as Mitsuba's BSDFs do,
//! unless the object is `two_sided` (Mitsuba's `twosided`); proxies are two-sided unless told.

mod common;

use inlay_render::{render, RenderOptions, RenderScene, Visibility};

/// The centre pixel's value of a 1×1 m diffuse quad (albedo 0.5) that turns its back on the
/// camera, under a constant sky of 1.
fn centre_of_back_facing_quad(extra: &str) -> f32 {
    let dir = common::out_dir("sides");
    let obj = dir.join("quad.obj");
    // Wound so that its normal points +Y, away from the camera at −Y.
    std::fs::write(&obj, "v -1 0 -1\nv 1 0 -1\nv 1 0 1\nv -1 0 1\nf 1 4 3\nf 1 3 2\n").unwrap();
    let cam = common::camera_json(16, 16, 40.0);
    let s = common::scene(&format!(
        r#"{{"camera": {cam}, "environment": {{"radiance": [1, 1, 1]}}, "ground": null,
            "objects": [{{"type": "mesh", "path": "{}", "material": {{"type": "diffuse", "albedo": [0.5, 0.5, 0.5]}} {extra}}}],
            "render": {{"max_depth": 8}}}}"#,
        obj.display()
    ));
    let p =
        render(&RenderScene::build(&s, Visibility::All), &RenderOptions { spp: 64, ..Default::default() })
            .unwrap();
    p.beauty[8 * 16 + 8].element_sum() / 3.0
}

#[test]
fn back_faces_absorb_unless_two_sided() {
    let one = centre_of_back_facing_quad("");
    assert_eq!(one, 0.0, "one-sided back face");
    // Two-sided: the quad's lit side, a diffuse surface under a sky of 1 (half of it seen).
    let two = centre_of_back_facing_quad(r#", "two_sided": true"#);
    assert!((two - 0.5).abs() < 0.02, "two-sided back face {two}");
    let proxy = centre_of_back_facing_quad(r#", "proxy": true"#);
    assert!((proxy - 0.5).abs() < 0.02, "proxy back face {proxy}");
    let proxy_one = centre_of_back_facing_quad(r#", "proxy": true, "two_sided": false"#);
    assert_eq!(proxy_one, 0.0, "one-sided proxy back face");
}
