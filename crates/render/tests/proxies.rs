//! Proxies of real objects belong to the local scene: they hide synthetic objects behind them
//! (the object mask excludes exactly the pixels they cover) and receive their shadows.

mod common;

use inlay_render::{render, RenderOptions, RenderScene, Visibility};

fn scene(with_proxy: bool) -> inlay_scene::LoadedScene {
    let dir = common::out_dir("proxies");
    let cube = dir.join("box.obj");
    // Written atomically: the tests run in parallel and each rewrites the same file.
    inlay_io::write_text(
        &cube,
        "v -0.5 -0.5 -0.5\nv 0.5 -0.5 -0.5\nv -0.5 0.5 -0.5\nv 0.5 0.5 -0.5\nv -0.5 -0.5 0.5\nv 0.5 -0.5 0.5\nv -0.5 0.5 0.5\nv 0.5 0.5 0.5\n\
         f 1 3 4 2\nf 5 6 8 7\nf 1 2 6 5\nf 3 7 8 4\nf 1 5 7 3\nf 2 4 8 6\n",
    )
    .unwrap();
    let cam = inlay_core::PinholeCamera::look_at(
        96,
        72,
        110.0,
        glam::DVec3::new(0.0, -4.0, 1.6),
        glam::DVec3::new(0.0, 0.0, 0.6),
        glam::DVec3::Z,
    );
    let cam = serde_json::to_string(&cam).unwrap();
    let proxy = if with_proxy {
        format!(
            r#", {{"type": "mesh", "path": "{}", "proxy": true, "face_normals": true,
                 "transform": {{"translate": [0, -0.6, 0.5], "scale": 1.0}},
                 "material": {{"type": "diffuse", "albedo": [0.6, 0.6, 0.6]}}}}"#,
            cube.display()
        )
    } else {
        String::new()
    };
    common::scene(&format!(
        r#"{{"camera": {cam}, "environment": {{"radiance": [0.2, 0.2, 0.2]}},
            "lights": [{{"type": "distant", "direction": [0, 0.9, 0.3], "solid_angle_sr": 0.0005, "radiance": [4000, 4000, 4000]}}],
            "objects": [{{"type": "sphere", "center": [0, 0.6, 0.9], "radius": 0.5,
                          "material": {{"type": "diffuse", "albedo": [0.8, 0.3, 0.2]}}}}{proxy}],
            "render": {{"max_depth": 4, "split": 2}}}}"#
    ))
}

#[test]
fn proxy_hides_exactly_the_object_pixels_it_covers_and_catches_its_shadow() {
    let opts = RenderOptions { spp: 16, seed: 2, ..Default::default() };
    let with = scene(true);
    let without = scene(false);
    let p_with = render(&RenderScene::build(&with, Visibility::All), &opts).unwrap();
    let p_without = render(&RenderScene::build(&without, Visibility::All), &opts).unwrap();
    // The proxy alone, as the local scene sees it (ground + proxy): its coverage is where the
    // local render's first hit is nearer than the ground would be. Use the depth pass of the
    // local renders with and without the proxy.
    let local_with = render(&RenderScene::build(&with, Visibility::LocalOnly), &opts).unwrap();
    let local_without = render(&RenderScene::build(&without, Visibility::LocalOnly), &opts).unwrap();
    let mut hidden = 0;
    let mut checked = 0;
    for i in 0..p_with.mask.len() {
        let proxy_cover = (local_without.depth[i] - local_with.depth[i]).abs() > 1e-4
            || (local_without.alpha[i] < local_with.alpha[i]);
        let fully_covered = proxy_cover && local_with.alpha[i] == 1.0 && p_with.alpha[i] == 1.0;
        if p_without.mask[i] > 0.0 && fully_covered && p_with.mask[i] == 0.0 {
            hidden += 1;
        }
        if !proxy_cover {
            // Away from the proxy the object's coverage is unchanged, sample for sample.
            assert_eq!(p_with.mask[i], p_without.mask[i], "pixel {i}: mask changed away from the proxy");
            checked += 1;
        }
    }
    let cover = (0..p_with.mask.len())
        .filter(|&i| (local_without.depth[i] - local_with.depth[i]).abs() > 1e-4)
        .count();
    println!(
        "object px without proxy {}, with {}, proxy cover {cover}, hidden {hidden}",
        p_without.mask.iter().filter(|&&m| m > 0.0).count(),
        p_with.mask.iter().filter(|&&m| m > 0.0).count()
    );
    inlay_io::write_rgb(&common::out_dir("proxies").join("with.png"), &p_with.beauty_image()).unwrap();
    assert!(hidden > 50, "the proxy should hide part of the sphere ({hidden} pixels hidden)");
    assert!(checked > 1000);
    // Nowhere does the mask count the proxy itself.
    assert!(
        p_with.mask.iter().zip(&p_without.mask).all(|(a, b)| a <= b),
        "the proxy must not enter the mask"
    );
    // The sphere's shadow falls on the proxy's top: pixels of the proxy that are darker in
    // the full render than in the local render.
    let mut shadowed = 0;
    for i in 0..p_with.mask.len() {
        let on_proxy = (local_without.depth[i] - local_with.depth[i]).abs() > 1e-3 && p_with.mask[i] == 0.0;
        if on_proxy && p_with.beauty[i].x < 0.5 * local_with.beauty[i].x {
            shadowed += 1;
        }
    }
    assert!(shadowed > 20, "the sphere's shadow should darken the proxy ({shadowed} pixels)");
}

/// A mirror proxy shows the synthetic object in the full render and not in the local one: the
/// difference (objects − local) that the composite adds to the plate carries the reflection.
#[test]
fn reflective_proxy_shows_the_object() {
    let cam = inlay_core::PinholeCamera::look_at(
        64,
        48,
        70.0,
        glam::DVec3::new(0.0, -4.0, 1.0),
        glam::DVec3::new(0.0, 0.0, 0.5),
        glam::DVec3::Z,
    );
    let cam = serde_json::to_string(&cam).unwrap();
    // A mirror sphere proxy at the centre; the synthetic red sphere stands behind the camera's
    // line of sight to the left, so it is seen only in the mirror.
    let s = common::scene(&format!(
        r#"{{"camera": {cam}, "environment": {{"radiance": [0.5, 0.5, 0.5]}},
            "objects": [
              {{"type": "sphere", "center": [0, 0, 0.5], "radius": 0.5, "proxy": true,
                "material": {{"type": "mirror", "albedo": [0.9, 0.9, 0.9]}}}},
              {{"type": "sphere", "center": [-1.6, -2.5, 0.5], "radius": 0.4,
                "material": {{"type": "emitter", "radiance": [5, 0.5, 0.5]}}}}]}}"#
    ));
    let opts = RenderOptions { spp: 8, ..Default::default() };
    let full = render(&RenderScene::build(&s, Visibility::All), &opts).unwrap();
    let local = render(&RenderScene::build(&s, Visibility::LocalOnly), &opts).unwrap();
    let reflected = (0..full.mask.len())
        .filter(|&i| full.mask[i] == 0.0 && (full.beauty[i].x - local.beauty[i].x) > 0.5)
        .count();
    assert!(reflected > 5, "the object should appear in the mirror proxy ({reflected} pixels)");
    assert!(full.mask.iter().all(|&m| m == 0.0), "the object itself is out of view");
}

/// The fused differential render gives, pixel for pixel, the two renders it replaces: the full
/// scene and the local scene (ground + proxy) traced separately with the same seed.
#[test]
fn fused_differential_render_equals_the_two_separate_renders() {
    let scene = scene(true);
    let d = inlay_render::DifferentialScene::build(&scene);
    let opts = RenderOptions { spp: 8, seed: 5, ..Default::default() };
    let (full, local) = inlay_render::render_differential(&d, &opts).unwrap();
    let full_alone = render(&d.full, &opts).unwrap();
    let local_alone = render(&d.local, &opts).unwrap();
    assert_eq!(full.beauty, full_alone.beauty);
    assert_eq!(full.mask, full_alone.mask);
    let n = local.beauty.len();
    let same = (0..n).filter(|&i| local.beauty[i] == local_alone.beauty[i]).count();
    // Equal but for ties between equally close local surfaces (none in this scene).
    assert_eq!(same, n, "{} of {n} local pixels differ", n - same);
    assert_eq!(local.alpha, local_alone.alpha);
    assert!(local.mask.iter().all(|&m| m == 0.0));
    // The objects changed something: the two layers are not the same image.
    let changed = (0..n).filter(|&i| (full.beauty[i] - local.beauty[i]).abs().max_element() > 1e-3).count();
    assert!(changed > n / 20, "only {changed} of {n} pixels changed");
}

/// Adaptive differential sampling: pixels whose paths never meet the object stop at the first
/// pass, the object's pixels take every sample (at a loose target, at least
/// `MIN_OBJECT_SPP`); a pixel that takes every sample equals the
/// fixed-count render bit for bit (its samples are the same sequence); the result is the same
/// at 1 and 2 threads, and a region equals that region of the whole image.
#[test]
fn adaptive_differential_sampling_spends_samples_where_the_change_is() {
    let scene = scene(true);
    let d = inlay_render::DifferentialScene::build(&scene);
    let opts = RenderOptions { spp: 32, seed: 4, ..Default::default() };
    let adaptive = inlay_render::AdaptiveOptions { min_spp: 4, noise: 1e-6 };
    let (full, local, n) = inlay_render::render_differential_adaptive(&d, &opts, &adaptive).unwrap();
    let (full_fixed, local_fixed) = inlay_render::render_differential(&d, &opts).unwrap();
    let px = n.len();
    let at_max = (0..px).filter(|&i| n[i] == 32).count();
    let at_min = (0..px).filter(|&i| n[i] == 4).count();
    assert!(at_max > px / 10 && at_min > px / 10, "{at_max} at 32 spp, {at_min} at 4 of {px}");
    for (i, &ni) in n.iter().enumerate() {
        if full.mask[i] > 0.0 {
            assert_eq!(ni, 32, "object pixel {i} stopped at {ni}");
        }
        if ni == 32 {
            assert_eq!(full.beauty[i], full_fixed.beauty[i], "pixel {i}");
            // The local layer too, unless the pixel was covered (every first-pass sample of its
            // 3×3 neighbourhood on the object: its local layer keeps those samples). A
            // neighbour the object never covers rules that out.
            let (x, y, w, h) = (i % full.width, i / full.width, full.width, full.height);
            let open = (y.saturating_sub(1)..(y + 2).min(h))
                .any(|yy| (x.saturating_sub(1)..(x + 2).min(w)).any(|xx| full.mask[yy * w + xx] == 0.0));
            if open {
                assert_eq!(local.beauty[i], local_fixed.beauty[i], "pixel {i}");
            }
            assert!(local.beauty[i].is_finite(), "pixel {i}");
        } else {
            // Stopped early: no sample saw a change, so the two layers agree.
            assert_eq!(full.beauty[i], local.beauty[i], "pixel {i}");
        }
    }
    // At a loose target most pixels stop at the first pass, but not the object's own: they
    // take at least MIN_OBJECT_SPP.
    let loose = inlay_render::AdaptiveOptions { min_spp: 4, noise: 0.5 };
    let (lf, _, ln) = inlay_render::render_differential_adaptive(&d, &opts, &loose).unwrap();
    let object: Vec<usize> = (0..px).filter(|&i| lf.mask[i] > 0.0).collect();
    assert!(object.len() > 100, "{} object pixels of {px}", object.len());
    let short = object.iter().filter(|&&i| ln[i] < inlay_render::MIN_OBJECT_SPP).count();
    assert_eq!(short, 0, "{short} object pixels stopped before {}", inlay_render::MIN_OBJECT_SPP);
    let stopped = ln.iter().filter(|&&n| n == 4).count();
    assert!(stopped > px / 4, "{stopped} of {px} pixels stopped at 4");
    let one = RenderOptions { threads: Some(1), ..RenderOptions { spp: 32, seed: 4, ..Default::default() } };
    let adaptive = inlay_render::AdaptiveOptions { min_spp: 4, noise: 0.02 };
    let (a, _, na) = inlay_render::render_differential_adaptive(&d, &one, &adaptive).unwrap();
    let two = RenderOptions { threads: Some(2), ..RenderOptions { spp: 32, seed: 4, ..Default::default() } };
    let (b, _, nb) = inlay_render::render_differential_adaptive(&d, &two, &adaptive).unwrap();
    assert_eq!(a.beauty, b.beauty);
    assert_eq!(na, nb);
    let region = inlay_render::Region { x0: 17, y0: 9, x1: 61, y1: 40 };
    let part =
        RenderOptions { region: Some(region), ..RenderOptions { spp: 32, seed: 4, ..Default::default() } };
    let (c, _, nc) = inlay_render::render_differential_adaptive(&d, &part, &adaptive).unwrap();
    let w = a.width;
    for y in region.y0..region.y1 {
        for x in region.x0..region.x1 {
            assert_eq!(c.beauty[y * w + x], a.beauty[y * w + x]);
            assert_eq!(nc[y * w + x], na[y * w + x]);
        }
    }
}

/// An animated proxy under motion blur: the box slides during the shutter. The local scene
/// moves with it (a moving instance in both layers), so the fused render still equals the two
/// separate renders, and the blurred proxy differs from the one standing still.
#[test]
fn a_moving_proxy_blurs_in_both_layers() {
    let still = scene(true);
    let mut text = serde_json::to_value(&still.file).unwrap();
    let proxy = &mut text["objects"][1];
    proxy.as_object_mut().unwrap().remove("transform");
    proxy["animation"] = serde_json::json!({"keys": [
        {"frame": 0, "translate": [-0.4, -0.6, 0.5]},
        {"frame": 1, "translate": [0.4, -0.6, 0.5]}]});
    text["render"]["shutter"] = serde_json::json!(1.0);
    let moving = common::scene(&text.to_string());
    assert!(moving.meshes.iter().any(|m| m.proxy && m.motion.is_some()));
    let d = inlay_render::DifferentialScene::build(&moving);
    let opts = RenderOptions { spp: 8, seed: 5, ..Default::default() };
    let (full, local) = inlay_render::render_differential(&d, &opts).unwrap();
    assert_eq!(full.beauty, render(&d.full, &opts).unwrap().beauty);
    assert_eq!(local.beauty, render(&d.local, &opts).unwrap().beauty);
    // The box sweeps a wider band than it covers standing still: pixels whose mean first-hit
    // depth moved (part of the shutter on the box, part on the ground behind it).
    let d_still = inlay_render::DifferentialScene::build(&still);
    let (_, local_still) = inlay_render::render_differential(&d_still, &opts).unwrap();
    let moved = local.depth.iter().zip(&local_still.depth).filter(|(a, b)| (**a - **b).abs() > 0.05).count();
    assert!(moved > 50, "only {moved} pixels changed by the proxy's motion");
}
