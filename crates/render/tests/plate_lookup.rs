//! The plate as seen by proxies (`"appearance": "plate"`): a world point takes the plate's
//! radiance where the plate's camera — lens distortion included — sees it, divided by the
//! exposure scale, and nothing where a real surface is in front of it.

mod common;

use glam::{DVec2, DVec3, Vec3};
use inlay_core::{Image, Rgb};
use inlay_render::{PlateLookup, RenderScene, Visibility};

#[test]
fn plate_radiance_follows_the_distorted_projection_and_visibility() {
    let mut cam = inlay_core::PinholeCamera::look_at(
        120,
        90,
        100.0,
        DVec3::new(0.3, -3.0, 1.2),
        DVec3::new(0.0, 0.0, 0.4),
        DVec3::Z,
    );
    cam.dist.0[0] = -0.2;
    let cam_json = serde_json::to_string(&cam).unwrap();
    let scene = common::scene(&format!(
        r#"{{"camera": {cam_json}, "environment": {{"radiance": [0.2, 0.2, 0.2]}},
            "objects": [{{"type": "sphere", "center": [0, 0, 0.4], "radius": 0.4, "proxy": true, "appearance": "plate"}}]}}"#
    ));
    let local = RenderScene::build(&scene, Visibility::LocalOnly);
    assert!(local.wants_plate());
    // A plate that encodes its own pixel coordinates: R = x, G = y.
    let plate = Image::from_vec(
        120,
        90,
        (0..120 * 90).map(|i| Rgb::new((i % 120) as f32, (i / 120) as f32, 1.0)).collect(),
    )
    .unwrap();
    let lookup = PlateLookup::new(&cam, &plate, 2.0, &local).unwrap();
    let centre = DVec3::new(0.0, 0.0, 0.4);
    let towards = (cam.center_world() - centre).normalize();
    // The sphere's point facing the camera, and points around it on the visible side.
    for (a, b) in [(0.0, 0.0), (0.5, 0.3), (-0.6, -0.2), (0.2, 0.7)] {
        let side = towards.cross(DVec3::Z).normalize();
        let up = side.cross(towards);
        let p = centre + (towards + side * a + up * b).normalize() * 0.4;
        let px: DVec2 = cam.project(p).unwrap();
        let got = lookup.radiance(p.as_vec3()).unwrap_or_else(|| panic!("({a}, {b}) hidden"));
        let want = Vec3::new(px.x as f32, px.y as f32, 1.0) / 2.0;
        assert!((got - want).abs().max_element() < 1e-3, "({a}, {b}): {got} vs {want}");
    }
    // Its far side, and the ground behind it, are hidden by the sphere itself.
    assert!(lookup.radiance((centre - towards * 0.4).as_vec3()).is_none());
    let behind = centre - towards * 1.5;
    assert!(lookup.radiance(DVec3::new(behind.x, behind.y, 0.0).as_vec3()).is_none());
    // A ground point in plain view is seen.
    assert!(lookup.radiance(Vec3::new(0.9, -0.8, 0.0)).is_some());
    // Bad plates.
    assert!(PlateLookup::new(&cam, &Image::new(10, 10, Rgb::ZERO), 2.0, &local).is_err());
    assert!(PlateLookup::new(&cam, &plate, 0.0, &local).is_err());
}
