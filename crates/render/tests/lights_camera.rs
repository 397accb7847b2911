//! Known answers for area and distant lights, the pinhole camera model (off-centre principal
//! point, fx ≠ fy) and textured meshes.

mod common;

use inlay_render::{render, RenderOptions, RenderScene, Visibility};

fn mean(v: &[glam::Vec3]) -> f32 {
    v.iter().map(|c| c.element_sum() / 3.0).sum::<f32>() / v.len() as f32
}

/// Camera looking straight down at the origin from height `h`.
fn top_camera(w: u32, hpx: u32, f: f64, height: f64) -> String {
    let cam = inlay_core::PinholeCamera::look_at(
        w,
        hpx,
        f,
        glam::DVec3::new(0.0, 0.0, height),
        glam::DVec3::ZERO,
        glam::DVec3::Y,
    );
    serde_json::to_string(&cam).unwrap()
}

/// A spherical emitter of radius r and radiance L at height d above a diffuse ground:
/// the irradiance directly below is π L (r/d)², so the ground there has radiance ρ L (r/d)².
#[test]
fn sphere_area_light_matches_analytic_irradiance() {
    let cam = top_camera(16, 16, 2000.0, 0.5);
    let (r, d, l, rho) = (0.1f32, 1.0f32, 20.0f32, 0.5f32);
    let s = common::scene(&format!(
        r#"{{"camera": {cam}, "ground": {{"size": 100, "albedo": [{rho}, {rho}, {rho}]}},
            "objects": [{{"type": "sphere", "center": [0, 0, {d}], "radius": {r},
                          "material": {{"type": "emitter", "radiance": [{l}, {l}, {l}]}}}}],
            "render": {{"max_depth": 2}}}}"#
    ));
    let rs = RenderScene::build(&s, Visibility::All);
    let p = render(&rs, &RenderOptions { spp: 256, ..Default::default() }).unwrap();
    let expected = rho * l * (r / d) * (r / d);
    let m = mean(&p.beauty);
    assert!((m - expected).abs() < 0.01 * expected, "ground below the light {m}, expected {expected}");
}

/// A distant disk light of radiance L and solid angle Ω at elevation 60° gives a diffuse
/// ground the radiance ρ/π · L Ω cos 30°.
#[test]
fn distant_light_matches_analytic_irradiance() {
    let cam = top_camera(16, 16, 200.0, 2.0);
    let (l, omega, rho) = (1.0e4f32, 6.8e-5f32, 0.6f32);
    let elev = 60f32.to_radians();
    let s = common::scene(&format!(
        r#"{{"camera": {cam}, "ground": {{"size": 100, "albedo": [{rho}, {rho}, {rho}]}},
            "lights": [{{"type": "distant", "direction": [{}, 0, {}], "solid_angle_sr": {omega}, "radiance": [{l}, {l}, {l}]}}],
            "render": {{"max_depth": 2}}}}"#,
        elev.cos(),
        elev.sin()
    ));
    let rs = RenderScene::build(&s, Visibility::All);
    let p = render(&rs, &RenderOptions { spp: 16, ..Default::default() }).unwrap();
    let expected = rho / std::f32::consts::PI * l * omega * elev.sin();
    let m = mean(&p.beauty);
    assert!((m - expected).abs() < 0.005 * expected, "ground {m}, expected {expected}");
}

/// The image of a small sphere lands where K projects its centre, with an off-centre
/// principal point and fx ≠ fy; its extent scales with fx and fy separately.
#[test]
fn pinhole_camera_with_off_centre_principal_point_and_unequal_focal_lengths() {
    let (w, h) = (120u32, 90u32);
    let mut cam = inlay_core::PinholeCamera::look_at(
        w,
        h,
        100.0,
        glam::DVec3::new(0.0, -5.0, 0.0),
        glam::DVec3::ZERO,
        glam::DVec3::Z,
    );
    cam.k[0][0] = 150.0;
    cam.k[1][1] = 100.0;
    cam.k[0][2] = 40.0;
    cam.k[1][2] = 50.0;
    let centre = glam::DVec3::new(0.6, 0.0, -0.3);
    let px = cam.project(centre).unwrap();
    let cam_json = serde_json::to_string(&cam).unwrap();
    let s = common::scene(&format!(
        r#"{{"camera": {cam_json}, "ground": null,
            "objects": [{{"type": "sphere", "center": [{}, {}, {}], "radius": 0.2}}]}}"#,
        centre.x, centre.y, centre.z
    ));
    let rs = RenderScene::build(&s, Visibility::All);
    let p = render(&rs, &RenderOptions { spp: 16, ..Default::default() }).unwrap();
    let (mut sx, mut sy, mut n) = (0.0f64, 0.0f64, 0.0f64);
    for y in 0..h as usize {
        for x in 0..w as usize {
            let a = p.mask[y * w as usize + x] as f64;
            sx += a * x as f64;
            sy += a * y as f64;
            n += a;
        }
    }
    let (cx, cy) = (sx / n, sy / n);
    assert!((cx - px.x).abs() < 0.3 && (cy - px.y).abs() < 0.3, "centroid ({cx}, {cy}) vs projection {px}");
    // Second moments of the coverage: the ellipse's axes scale as fx and fy (ratio 1.5).
    let (mut vx, mut vy) = (0.0f64, 0.0f64);
    for y in 0..h as usize {
        for x in 0..w as usize {
            let a = p.mask[y * w as usize + x] as f64;
            vx += a * (x as f64 - cx).powi(2);
            vy += a * (y as f64 - cy).powi(2);
        }
    }
    let aspect = (vx / vy).sqrt();
    assert!((aspect - 1.5).abs() < 0.05, "aspect {aspect}");
}

/// A textured OBJ quad: the albedo pass shows the texture through its UVs (v = 0 at the
/// bottom of the image, as OBJ defines), and MTL colours reach untextured meshes.
#[test]
fn obj_texture_and_mtl_colour_reach_the_albedo_pass() {
    let dir = common::out_dir("texture");
    // 2x2 texture: top row red, green; bottom row blue, white.
    let tex = inlay_core::Image {
        width: 2,
        height: 2,
        data: vec![
            inlay_core::Rgb::new(1.0, 0.0, 0.0),
            inlay_core::Rgb::new(0.0, 1.0, 0.0),
            inlay_core::Rgb::new(0.0, 0.0, 1.0),
            inlay_core::Rgb::new(1.0, 1.0, 1.0),
        ],
    };
    inlay_io::write_rgb(&dir.join("tex.exr"), &tex).unwrap();
    std::fs::write(
        dir.join("quad.mtl"),
        "newmtl m\nKd 1 1 1\nmap_Kd tex.exr\nnewmtl plain\nKd 0.2 0.4 0.6\n",
    )
    .unwrap();
    std::fs::write(
        dir.join("quad.obj"),
        "mtllib quad.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\nusemtl m\nf 1/1/1 2/2/1 3/3/1 4/4/1\n",
    )
    .unwrap();
    std::fs::write(
        dir.join("plain.obj"),
        "mtllib quad.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nusemtl plain\nf 1 2 3\n",
    )
    .unwrap();
    let cam = top_camera(64, 64, 40.0, 4.0);
    for (obj, check) in [("quad.obj", true), ("plain.obj", false)] {
        let s = common::scene(&format!(
            r#"{{"camera": {cam}, "ground": null, "environment": {{"radiance": [1, 1, 1]}},
                "objects": [{{"type": "mesh", "path": "{}"}}]}}"#,
            dir.join(obj).display()
        ));
        let rs = RenderScene::build(&s, Visibility::All);
        let p = render(&rs, &RenderOptions { spp: 4, ..Default::default() }).unwrap();
        let at = |x: usize, y: usize| p.albedo[y * 64 + x];
        if check {
            // The camera looks down with +Y up in the image: image top-left is (−X, +Y), where
            // v = 1 (the texture's top row) and u = 0 (its left column).
            let tl = at(26, 26);
            let br = at(38, 38);
            assert!(tl.x > 0.5 && tl.y < 0.5 && tl.z < 0.5, "top-left {tl}");
            assert!(br.min_element() > 0.5, "bottom-right {br}");
        } else {
            let c = at(40, 40);
            assert!((c - glam::Vec3::new(0.2, 0.4, 0.6)).abs().max_element() < 1e-3, "MTL Kd {c}");
        }
    }
}
