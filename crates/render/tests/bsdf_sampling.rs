//! Chi-square tests of every sampler (each BSDF at several incident angles, the environment
//! map) through the one harness in testkit, plus `eval / pdf == weight` consistency.

use std::sync::Arc;

use glam::{Vec2, Vec3};
use inlay_render::bsdf::Material;
use inlay_render::envlight::{EnvLight, MapLight};
use inlay_scene::MaterialSpec;
use inlay_testkit::chi2::{chi2_test, sidak};

/// Every non-delta material, as the scene schema names them. A new material goes here.
fn materials() -> Vec<(&'static str, Material)> {
    let spec = |json: &str| -> MaterialSpec { serde_json::from_str(json).unwrap() };
    vec![
        ("diffuse", Material::from_spec(&spec(r#"{"type": "diffuse", "albedo": [0.7, 0.5, 0.3]}"#), None)),
        (
            "roughplastic a=0.15",
            Material::from_spec(
                &spec(r#"{"type": "roughplastic", "albedo": [0.75, 0.62, 0.45], "alpha": 0.15, "ior": 1.5}"#),
                None,
            ),
        ),
        (
            "roughplastic a=0.5",
            Material::from_spec(
                &spec(r#"{"type": "roughplastic", "albedo": [0.2, 0.2, 0.9], "alpha": 0.5, "ior": 1.33}"#),
                None,
            ),
        ),
        (
            "conductor a=0.3",
            Material::from_spec(
                &spec(r#"{"type": "conductor", "albedo": [0.9, 0.6, 0.3], "alpha": 0.3}"#),
                None,
            ),
        ),
        (
            "conductor a=0.05",
            Material::from_spec(
                &spec(r#"{"type": "conductor", "albedo": [0.9, 0.9, 0.9], "alpha": 0.05}"#),
                None,
            ),
        ),
    ]
}

fn incident(theta_deg: f32) -> Vec3 {
    let t = theta_deg.to_radians();
    Vec3::new(t.sin() * 0.8, t.sin() * 0.6, t.cos())
}

const ANGLES: [f32; 3] = [10.0, 45.0, 80.0];
const SAMPLES: usize = 400_000;

#[test]
fn every_bsdf_sampler_passes_chi_square() {
    let mats = materials();
    let tests = mats.len() * ANGLES.len() + 2;
    let alpha = sidak(0.01, tests);
    for (name, m) in &mats {
        let albedo = m.albedo();
        for &theta in &ANGLES {
            let wi = incident(theta);
            let r = chi2_test(
                SAMPLES,
                theta as u64,
                &|u| m.sample(albedo, wi, u[0], Vec2::new(u[1], u[2])).map(|s| s.wo),
                &|wo| m.pdf(wi, wo) as f64,
            );
            assert!(r.p_value > alpha, "{name} at {theta}°: {r:?}");
            assert!(
                (r.pdf_integral - r.accepted).abs() < 0.01,
                "{name} at {theta}°: pdf integrates to {} but {} accepted",
                r.pdf_integral,
                r.accepted
            );
        }
    }
}

#[test]
fn sample_weight_equals_eval_over_pdf() {
    let mut rng = inlay_core::rng::Pcg32::new(3, 3);
    for (name, m) in &materials() {
        let albedo = m.albedo();
        for &theta in &ANGLES {
            let wi = incident(theta);
            for _ in 0..2000 {
                let u = [rng.next_f32(), rng.next_f32(), rng.next_f32()];
                let Some(s) = m.sample(albedo, wi, u[0], Vec2::new(u[1], u[2])) else { continue };
                let pdf = m.pdf(wi, s.wo);
                let expected = m.eval(albedo, wi, s.wo) / pdf;
                assert!(
                    (s.pdf - pdf).abs() <= 1e-3 * pdf.max(1.0),
                    "{name}: sample pdf {} vs pdf() {pdf}",
                    s.pdf
                );
                let err = ((s.weight - expected).abs() / expected.max(Vec3::splat(1e-6))).max_element();
                assert!(err < 1e-3, "{name}: weight {} vs eval/pdf {expected}", s.weight);
            }
        }
    }
}

#[test]
fn delta_lobes_go_where_optics_says() {
    let wi = incident(30.0);
    let mirror = Material::Mirror { albedo: Vec3::splat(0.9) };
    let s = mirror.sample(Vec3::splat(0.9), wi, 0.5, Vec2::splat(0.5)).unwrap();
    assert!((s.wo - Vec3::new(-wi.x, -wi.y, wi.z)).length() < 1e-6 && s.delta);
    assert!((s.weight - Vec3::splat(0.9)).length() < 1e-6);
    // Glass: reflection with probability F, refraction obeying Snell's law otherwise.
    let glass = Material::Dielectric { ior: 1.5, tint: Vec3::ONE };
    let refl = glass.sample(Vec3::ONE, wi, 0.0, Vec2::ZERO).unwrap();
    assert!(refl.wo.z > 0.0);
    let refr = glass.sample(Vec3::ONE, wi, 0.999, Vec2::ZERO).unwrap();
    let sin_i = (1.0 - wi.z * wi.z).sqrt();
    let sin_t = (1.0 - refr.wo.z * refr.wo.z).sqrt();
    assert!(refr.wo.z < 0.0 && (sin_i - 1.5 * sin_t).abs() < 1e-5);
    assert!((refr.weight.x - 1.0 / 2.25).abs() < 1e-5, "radiance scales by 1/eta^2");
}

/// A small synthetic map: a gradient sky, a dark ground and a bright sun a few texels wide.
fn test_map() -> Arc<inlay_core::Image<inlay_core::Rgb>> {
    test_map_sized(64, 32)
}

/// The same kind of map at any size (wide ones exercise the coarse CDF index of each row).
fn test_map_sized(w: usize, h: usize) -> Arc<inlay_core::Image<inlay_core::Rgb>> {
    let mut img = inlay_core::Image::new(w, h, inlay_core::Rgb::ZERO);
    for y in 0..h {
        for x in 0..w {
            let d = inlay_core::latlong::direction_from_st(
                (x as f32 + 0.5) / w as f32,
                (y as f32 + 0.5) / h as f32,
            );
            let sky = if d.z > 0.0 { 0.5 + d.z } else { 0.05 };
            let (sx, sy) = (w as i32 * 20 / 64, h as i32 * 9 / 32);
            let r = (w as i32 / 64).max(1);
            let sun = if (x as i32 - sx).abs() <= r && (y as i32 - sy).abs() <= r { 200.0 } else { 0.0 };
            *img.get_mut(x, y) = inlay_core::Rgb::new(sky + sun, 0.8 * sky + sun, 0.6 * sky + 0.9 * sun);
        }
    }
    Arc::new(img)
}

#[test]
fn environment_sampling_passes_chi_square() {
    for (rot, w, h) in [(0.0, 64, 32), (150.0, 64, 32), (-60.0, 300, 150), (30.0, 2100, 1050)] {
        let env = EnvLight::Map(std::sync::Arc::new(MapLight::new(test_map_sized(w, h), rot, 0.7)));
        let r = chi2_test(SAMPLES, 7, &|u| env.sample(Vec2::new(u[1], u[2])).map(|s| s.dir), &|d| {
            env.pdf(d) as f64
        });
        assert!(r.p_value > sidak(0.01, 4), "{w}x{h} rotation {rot}: {r:?}");
        assert!((r.pdf_integral - 1.0).abs() < 0.01, "pdf integrates to {}", r.pdf_integral);
    }
}

#[test]
fn environment_samples_carry_the_map_radiance() {
    let env = EnvLight::Map(std::sync::Arc::new(MapLight::new(test_map(), 30.0, 0.7)));
    let mut rng = inlay_core::rng::Pcg32::new(1, 2);
    for _ in 0..5000 {
        let s = env.sample(Vec2::new(rng.next_f32(), rng.next_f32())).unwrap();
        assert!(
            (s.radiance - env.eval(s.dir)).abs().max_element() <= 1e-3 * s.radiance.max_element().max(1.0)
        );
        assert!((s.pdf - env.pdf(s.dir)).abs() <= 2e-3 * s.pdf, "{} vs {}", s.pdf, env.pdf(s.dir));
    }
    // Radiance / pdf is nearly constant over the sun: the bilinear interpolant (of the RGB
    // norm) is sampled.
    let ratio: Vec<f32> = (0..2000)
        .filter_map(|_| env.sample(Vec2::new(rng.next_f32(), rng.next_f32())))
        .filter(|s| s.radiance.x > 50.0)
        .map(|s| s.radiance.length() / s.pdf)
        .collect();
    let (lo, hi) = ratio.iter().fold((f32::MAX, 0.0f32), |(a, b), &r| (a.min(r), b.max(r)));
    assert!(!ratio.is_empty() && hi / lo < 1.5, "sun radiance/pdf spans {lo}..{hi}");
}

#[test]
fn upward_environment_sampling_passes_chi_square() {
    for (rot, w, h) in [(0.0, 64, 32), (-60.0, 301, 151), (30.0, 2100, 1050)] {
        let m = MapLight::new(test_map_sized(w, h), rot, 0.7);
        let r = chi2_test(SAMPLES, 7, &|u| m.sample_up(Vec2::new(u[1], u[2])).map(|s| s.0), &|d| {
            m.pdf_up(d) as f64
        });
        assert!(r.p_value > sidak(0.01, 3), "{w}x{h} rotation {rot}: {r:?}");
        assert!((r.pdf_integral - 1.0).abs() < 0.01, "pdf integrates to {}", r.pdf_integral);
    }
}

/// The upward distribution covers the whole upper hemisphere (and a sliver below it, so
/// that normals within `UP_MIN_COS` of +Z are covered too) and nothing further down; its
/// samples' density is what `pdf_up` says.
#[test]
fn upward_environment_sampling_covers_the_upper_hemisphere() {
    use inlay_render::envlight::UP_MIN_COS;
    let m = MapLight::new(test_map_sized(64, 33), 40.0, 1.0);
    let mut rng = inlay_core::rng::Pcg32::new(5, 9);
    let tilt = (1.0 - UP_MIN_COS * UP_MIN_COS).sqrt();
    for _ in 0..20_000 {
        // Every direction above the tolerance band has a positive density.
        let d = inlay_render::sampling::uniform_sphere(Vec2::new(rng.next_f32(), rng.next_f32()));
        if d.z > -tilt {
            assert!(m.pdf_up(d) > 0.0, "no density at {d:?}");
        }
        let (dir, pdf, _) = m.sample_up(Vec2::new(rng.next_f32(), rng.next_f32())).unwrap();
        assert!(dir.z > -0.1, "sampled {dir:?}, far below the horizon");
        assert!((pdf - m.pdf_up(dir)).abs() <= 2e-3 * pdf, "{pdf} vs {}", m.pdf_up(dir));
    }
}

/// Irradiance of an upward-facing plane under a map: the estimate from the cosine-weighted
/// distribution agrees with the one from the plain distribution (and with a fine numerical
/// quadrature of the map), with a fraction of its variance.
#[test]
fn upward_sampling_estimates_irradiance_with_less_variance() {
    let m = MapLight::new(test_map_sized(128, 64), 75.0, 1.0);
    let (v_plain, v_up) = irradiance_variances(&m, Vec3::Z, &|u| m.sample_up(u));
    assert!(v_up < 0.25 * v_plain, "variance {v_up} (upward) vs {v_plain} (plain)");
}

/// Irradiance at a surface of normal `n` under map `m`, estimated from the map's plain
/// distribution and from `sample`: both agree with a fine midpoint quadrature over the
/// hemisphere (within four standard errors); returns their variances (plain, `sample`).
fn irradiance_variances(
    m: &MapLight,
    n: Vec3,
    sample: &dyn Fn(Vec2) -> Option<(Vec3, f32, Vec2)>,
) -> (f32, f32) {
    let frame = inlay_render::math::Frame::from_normal(n);
    let (nt, np) = (1024usize, 2048usize);
    let mut acc = glam::DVec3::ZERO;
    for i in 0..nt {
        let th = (i as f64 + 0.5) / nt as f64 * std::f64::consts::FRAC_PI_2;
        let mut row = glam::DVec3::ZERO;
        for k in 0..np {
            let ph = (k as f64 + 0.5) / np as f64 * std::f64::consts::TAU;
            let d = glam::DVec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()).as_vec3();
            row += m.eval(frame.to_world(d)).as_dvec3();
        }
        acc += row * th.cos() * th.sin();
    }
    let quad =
        (acc * (std::f64::consts::FRAC_PI_2 / nt as f64 * std::f64::consts::TAU / np as f64)).as_vec3();
    let mut rng = inlay_core::rng::Pcg32::new(11, 3);
    let count = 200_000;
    let mut stats = [(Vec3::ZERO, Vec3::ZERO); 2];
    for _ in 0..count {
        let u = Vec2::new(rng.next_f32(), rng.next_f32());
        for (k, s) in [m.sample_direction(u), sample(u)].into_iter().enumerate() {
            let x = s.map_or(Vec3::ZERO, |(d, pdf, _)| m.eval(d) * d.dot(n).max(0.0) / pdf);
            stats[k].0 += x;
            stats[k].1 += x * x;
        }
    }
    let var = |(s, s2): (Vec3, Vec3)| (s2 / count as f32 - (s / count as f32).powf(2.0)).element_sum();
    for (k, st) in stats.iter().enumerate() {
        let mean = st.0 / count as f32;
        let se = (var(*st) / count as f32).sqrt();
        eprintln!("estimator {k}: {mean} ± {se} vs quadrature {quad}");
        assert!(
            (mean - quad).abs().max_element() < 4.0 * se + 3e-4 * quad.max_element(),
            "{k}: {mean} vs {quad}"
        );
    }
    (var(stats[0]), var(stats[1]))
}

/// Normals of every kind: the poles, the horizon, cube-face edges and corners, generic.
fn facing_normals() -> Vec<Vec3> {
    vec![
        Vec3::Z,
        -Vec3::Z,
        Vec3::new(0.3, -0.8, 0.1).normalize(),
        Vec3::new(1.0, 1.0, 1.0).normalize(),
        Vec3::new(-0.7, 0.2, -0.5).normalize(),
        Vec3::new(0.0, 1.0, 1e-4).normalize(),
    ]
}

/// The facing densities step at the edges of their coarse cells (to nothing, beyond a
/// normal's horizon); the harness integrates each bin at 10 × 10 midpoints, which misses a
/// step a hair's breadth inside a bin (a 2100 × 1050 map puts one 0.0005 in cos θ inside a
/// bin edge, where 70 of 400,000 samples fall). The sizes here keep their cell edges at least
/// 0.003 in cos θ from a bin edge, or on one.
#[test]
fn facing_environment_sampling_passes_chi_square() {
    let cases = [(0.0, 64, 32), (-60.0, 301, 151), (30.0, 2000, 1000)];
    let normals = facing_normals();
    for (rot, w, h) in cases {
        let m = MapLight::new(test_map_sized(w, h), rot, 0.7);
        for &n in &normals {
            let r =
                chi2_test(SAMPLES, 7, &|u| m.sample_facing(n, Vec2::new(u[1], u[2])).map(|s| s.0), &|d| {
                    m.pdf_facing(n, d) as f64
                });
            assert!(
                r.p_value > sidak(0.01, cases.len() * normals.len()),
                "{w}x{h} rotation {rot} n {n}: {r:?}"
            );
            assert!((r.pdf_integral - 1.0).abs() < 0.01, "n {n}: pdf integrates to {}", r.pdf_integral);
        }
    }
}

/// Every direction above a normal's horizon has a positive density for it (normals drawn over
/// the whole sphere, so every cube cell's bound is tried), directions far below it have none,
/// and each sample's density is what `pdf_facing` says.
#[test]
fn facing_environment_sampling_covers_the_hemisphere() {
    let m = MapLight::new(test_map_sized(64, 33), 40.0, 1.0);
    let mut rng = inlay_core::rng::Pcg32::new(5, 19);
    let mut below = 0usize;
    for _ in 0..4000 {
        let n = inlay_render::sampling::uniform_sphere(Vec2::new(rng.next_f32(), rng.next_f32()));
        for _ in 0..20 {
            let d = inlay_render::sampling::uniform_sphere(Vec2::new(rng.next_f32(), rng.next_f32()));
            if d.dot(n) > 0.0 {
                assert!(m.pdf_facing(n, d) > 0.0, "n {n}: no density at {d:?}");
            }
            let Some((dir, pdf, _)) = m.sample_facing(n, Vec2::new(rng.next_f32(), rng.next_f32())) else {
                panic!("n {n}: no sample")
            };
            assert!(dir.dot(n) > -0.75, "n {n}: sampled {dir:?}, far below the horizon");
            below += (dir.dot(n) < 0.0) as usize;
            assert!((pdf - m.pdf_facing(n, dir)).abs() <= 2e-3 * pdf, "{pdf} vs {}", m.pdf_facing(n, dir));
        }
    }
    eprintln!("{below} of 80000 samples below their normal's horizon");
}

/// Irradiance of a surface facing away from the sun: the estimate from the facing distribution
/// agrees with the plain one (and with a fine quadrature of the map over the hemisphere) with
/// a fraction of its variance.
#[test]
fn facing_sampling_estimates_irradiance_with_less_variance() {
    let m = MapLight::new(test_map_sized(128, 64), 75.0, 1.0);
    // The sun's direction (the brightest texel), and a normal turned 100° from it.
    let sun = (0..20_000)
        .filter_map(|k| m.sample_direction(Vec2::new((k % 141) as f32 / 141.0, (k / 141) as f32 / 142.0)))
        .max_by(|a, b| m.eval(a.0).x.total_cmp(&m.eval(b.0).x))
        .unwrap()
        .0;
    let side = sun.cross(Vec3::Z).normalize();
    let t = 100f32.to_radians();
    let n = (sun * t.cos() + side.cross(sun) * t.sin()).normalize();
    let (v_plain, v_facing) = irradiance_variances(&m, n, &|u| m.sample_facing(n, u));
    eprintln!("variance {v_facing} (facing) vs {v_plain} (plain)");
    assert!(v_facing < 0.25 * v_plain, "variance {v_facing} (facing) vs {v_plain} (plain)");
}
