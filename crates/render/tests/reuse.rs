//! What in-between frames take from their keys: a render of selected pixels equals those
//! pixels of a whole render (fixed and adaptive), the surfaces pass agrees with the render's
//! first hits, and the moving objects' influence is 1 where they are seen, high in their
//! shadow and zero far from them.

mod common;

use inlay_render::reuse::{local_surfaces, moving_influence, surfaces, InfluenceOptions, NO_SURFACE};
use inlay_render::{
    render, render_differential, render_differential_adaptive, AdaptiveOptions, DifferentialScene,
    RenderOptions, RenderScene, Visibility,
};

/// A ground with a diffuse ball (object 0, standing) and a small ball in the air (object 1),
/// under a sky and a sun from +X high up.
fn loaded() -> inlay_scene::LoadedScene {
    let cam = inlay_core::PinholeCamera::look_at(
        80,
        60,
        70.0,
        glam::DVec3::new(0.0, -3.0, 2.0),
        glam::DVec3::new(0.0, 0.0, 0.2),
        glam::DVec3::Z,
    );
    let cam = serde_json::to_string(&cam).unwrap();
    common::scene(&format!(
        r#"{{"camera": {cam}, "environment": {{"radiance": [0.3, 0.35, 0.4]}},
            "ground": {{"z": 0, "size": 6, "albedo": [0.5, 0.5, 0.5], "shadow_catcher": true}},
            "objects": [
              {{"type": "sphere", "center": [-0.6, 0, 0.3], "radius": 0.3,
                "material": {{"type": "diffuse", "albedo": [0.7, 0.3, 0.2]}}}},
              {{"type": "sphere", "center": [0.5, 0.2, 0.5], "radius": 0.15,
                "material": {{"type": "roughplastic", "albedo": [0.2, 0.3, 0.7], "alpha": 0.1}}}}],
            "lights": [{{"type": "distant", "direction": [0.6, 0.0, 0.8], "solid_angle_sr": 0.002, "radiance": [800, 780, 760]}}]}}"#
    ))
}

/// Every third pixel of a checkered pattern, and a block.
fn selection(w: usize, h: usize) -> Vec<bool> {
    (0..w * h)
        .map(|i| {
            (i.is_multiple_of(3) && (i / w).is_multiple_of(2))
                || ((20..30).contains(&(i % w)) && (10..25).contains(&(i / w)))
        })
        .collect()
}

#[test]
fn selected_pixels_equal_a_whole_render_and_the_rest_stay_zero() {
    let s = loaded();
    let (w, h) = (80, 60);
    let pixels = selection(w, h);
    let rs = RenderScene::build(&s, Visibility::All);
    let whole = render(&rs, &RenderOptions { spp: 8, seed: 5, ..Default::default() }).unwrap();
    let part =
        render(&rs, &RenderOptions { spp: 8, seed: 5, pixels: Some(&pixels), ..Default::default() }).unwrap();
    let ds = DifferentialScene::build(&s);
    let (wf, wl) =
        render_differential(&ds, &RenderOptions { spp: 8, seed: 5, ..Default::default() }).unwrap();
    let (pf, pl) = render_differential(
        &ds,
        &RenderOptions { spp: 8, seed: 5, pixels: Some(&pixels), ..Default::default() },
    )
    .unwrap();
    let adaptive = AdaptiveOptions { min_spp: 4, noise: 0.01 };
    let (af, al, an) = render_differential_adaptive(
        &ds,
        &RenderOptions { spp: 16, seed: 5, ..Default::default() },
        &adaptive,
    )
    .unwrap();
    let (bf, bl, bn) = render_differential_adaptive(
        &ds,
        &RenderOptions { spp: 16, seed: 5, pixels: Some(&pixels), ..Default::default() },
        &adaptive,
    )
    .unwrap();
    // The local layer left out where the caller has it: the full layer is unchanged, the local
    // passes are empty there.
    let with_local: Vec<bool> = (0..w * h).map(|i| pixels[i] && (i % w) < 25).collect();
    let (qf, ql) = render_differential(
        &ds,
        &RenderOptions {
            spp: 8,
            seed: 5,
            pixels: Some(&pixels),
            local_pixels: Some(&with_local),
            ..Default::default()
        },
    )
    .unwrap();
    let mut left_out = 0;
    for i in (0..w * h).filter(|&i| pixels[i]) {
        assert_eq!(qf.beauty[i].to_array(), wf.beauty[i].to_array(), "full layer, pixel {i}");
        assert_eq!(qf.mask[i], wf.mask[i]);
        if with_local[i] {
            assert_eq!(ql.beauty[i].to_array(), wl.beauty[i].to_array(), "local layer, pixel {i}");
        } else {
            assert_eq!((ql.beauty[i], ql.alpha[i]), (glam::Vec3::ZERO, 0.0), "local left out, pixel {i}");
            left_out += (wl.beauty[i] != glam::Vec3::ZERO) as usize;
        }
    }
    assert!(left_out > 100, "pixels whose local layer was left out: {left_out}");
    // Adaptive, with the local layer left out: there it measures the full layer's noise alone.
    // Its local passes are empty there, and a pixel that took as many samples as in the
    // adaptive render of both layers has its full layer bit for bit.
    let (cf, cl, cn) = render_differential_adaptive(
        &ds,
        &RenderOptions {
            spp: 16,
            seed: 5,
            pixels: Some(&pixels),
            local_pixels: Some(&with_local),
            ..Default::default()
        },
        &adaptive,
    )
    .unwrap();
    let mut same_count = 0;
    for i in (0..w * h).filter(|&i| pixels[i]) {
        assert!(cn[i] >= 4, "pixel {i}: {} samples", cn[i]);
        if !with_local[i] {
            assert_eq!(
                (cl.beauty[i], cl.alpha[i]),
                (glam::Vec3::ZERO, 0.0),
                "adaptive, local left out, pixel {i}"
            );
        }
        if cn[i] == bn[i] {
            same_count += 1;
            assert_eq!(cf.beauty[i].to_array(), bf.beauty[i].to_array(), "adaptive full layer, pixel {i}");
        }
    }
    assert!(same_count > 100, "pixels with the same count: {same_count}");
    let mut nonzero = 0;
    for i in 0..w * h {
        let pairs = [
            (part.beauty[i], whole.beauty[i]),
            (pf.beauty[i], wf.beauty[i]),
            (pl.beauty[i], wl.beauty[i]),
            (bf.beauty[i], af.beauty[i]),
            (bl.beauty[i], al.beauty[i]),
        ];
        for (k, (a, b)) in pairs.iter().enumerate() {
            if pixels[i] {
                assert_eq!(a.to_array(), b.to_array(), "pair {k}, pixel {i}");
            } else {
                assert_eq!(*a, glam::Vec3::ZERO, "pair {k}, unselected pixel {i}");
            }
        }
        if pixels[i] {
            assert_eq!(bn[i], an[i], "adaptive sample count, pixel {i}");
            nonzero += (whole.beauty[i] != glam::Vec3::ZERO) as usize;
        } else {
            assert_eq!(bn[i], 0);
        }
    }
    assert!(nonzero > 500, "the selection rendered something ({nonzero} pixels)");
    // A selection of the wrong size is refused.
    let short = vec![true; 10];
    assert!(render(&rs, &RenderOptions { pixels: Some(&short), ..Default::default() }).is_err());
}

#[test]
fn surfaces_and_the_moving_objects_influence_know_the_answer() {
    let s = loaded();
    let rs = RenderScene::build(&s, Visibility::All);
    let at = surfaces(&rs, None).unwrap();
    let (w, h) = (80usize, 60usize);
    // Against the render's own first hits (depth pass at 1 spp centre-ish: compare the hit mask).
    let p = render(&rs, &RenderOptions { spp: 4, seed: 0, ..Default::default() }).unwrap();
    let agree = (0..w * h).filter(|&i| at.hit(i) == (p.alpha[i] > 0.5)).count();
    assert!(agree as f64 > 0.97 * (w * h) as f64, "hit masks agree on {agree} of {}", w * h);
    // The ground's points lie on Z = 0 with normal +Z; the roughplastic ball is view-dependent.
    let ground = (0..w * h).filter(|&i| at.hit(i) && at.object[i] == -1).collect::<Vec<_>>();
    assert!(ground.iter().all(|&i| at.position[i].z.abs() < 1e-4 && (at.normal[i].z - 1.0).abs() < 1e-5));
    assert!((0..w * h).any(|i| at.object[i] == 1 && at.view_dependent[i]));
    assert!((0..w * h).all(|i| at.object[i] != 0 || !at.view_dependent[i]));
    // Without the synthetic objects: where they were seen the ground behind them (or the sky),
    // elsewhere the same surfaces.
    let ds = DifferentialScene::build(&s);
    let on_object: Vec<bool> = at.object.iter().map(|&o| o >= 0).collect();
    let local = local_surfaces(&ds.local, &at, &on_object, None).unwrap();
    let behind = (0..w * h).filter(|&i| on_object[i]).collect::<Vec<_>>();
    assert!(behind.len() > 100, "object pixels {}", behind.len());
    for &i in &behind {
        assert!(local.object[i] == NO_SURFACE || local.object[i] == -1, "pixel {i}: {}", local.object[i]);
        assert!(local.distance[i] > at.distance[i], "pixel {i}: the ground lies behind the object");
        if local.hit(i) {
            assert!(local.position[i].z.abs() < 1e-4 && !local.view_dependent[i]);
        }
    }
    for i in (0..w * h).filter(|&i| !on_object[i]) {
        assert_eq!((local.position[i], local.object[i]), (at.position[i], at.object[i]));
    }

    // Object 1 moves (as far as the estimate is told).
    let moving = [false, true];
    let inf = moving_influence(&rs, &moving, &at, &InfluenceOptions::default(), None, None).unwrap().unwrap();
    let cam = &at.camera;
    let px = |p: glam::DVec3| {
        let q = cam.project_pinhole(p).unwrap();
        q.y.round() as usize * w + q.x.round() as usize
    };
    // Seen: 1. In the sun's shadow on the ground (the sun's direction from the ball's centre
    // down to Z = 0): most of the light blocked. Far away on the ground: 0. On the standing
    // ball's far side: 0.
    assert_eq!(inf[px(glam::DVec3::new(0.5, 0.2, 0.5))], 1.0);
    let sun = glam::DVec3::new(0.6, 0.0, 0.8).normalize();
    let shadow = glam::DVec3::new(0.5, 0.2, 0.5) - sun * (0.5 / sun.z);
    assert!(inf[px(shadow)] > 0.5, "in the shadow: {}", inf[px(shadow)]);
    assert_eq!(inf[px(glam::DVec3::new(-1.5, 1.5, 0.0))], 0.0);
    assert_eq!(inf[px(glam::DVec3::new(-1.2, -1.0, 0.0))], 0.0);
    // Told nothing moves, nothing is influenced.
    let none = moving_influence(&rs, &[false, false], &at, &InfluenceOptions::default(), None, None)
        .unwrap()
        .unwrap();
    assert!(none.iter().all(|&v| v == 0.0));
}
