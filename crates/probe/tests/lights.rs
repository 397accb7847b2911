//! Light extraction: a synthetic sun of known direction and energy, energy conservation, and
//! the sun of a real Poly Haven sunset when `shared/` is present.

use glam::{DVec3, Vec3};
use inlay_core::color::luminance;
use inlay_core::{Image, Rgb};
use inlay_probe::{extract_lights, LightOptions, Mapping};
use inlay_testkit::shared::find_or_skip;

fn total_energy(img: &Image<Rgb>) -> DVec3 {
    let mut e = DVec3::ZERO;
    for row in 0..img.height {
        let dw = Mapping::LatLong.pixel_solid_angle(0, row, img.width, img.height) as f64;
        for col in 0..img.width {
            e += img.get(col, row).as_dvec3() * dw;
        }
    }
    e
}

fn angle_deg(a: DVec3, b: DVec3) -> f64 {
    a.normalize().cross(b.normalize()).length().asin().to_degrees()
}

#[test]
fn synthetic_sun_direction_energy_and_conservation() {
    let (w, h) = (1024, 512);
    let sun = DVec3::new(0.5, 0.3, 0.6).normalize();
    let cos_r = 1.5f64.to_radians().cos();
    let sun_radiance = Rgb::new(3.0e4, 2.5e4, 2.0e4);
    let mut env = Image::new(w, h, Rgb::ZERO);
    let mut disc_energy = DVec3::ZERO;
    for row in 0..h {
        let dw = Mapping::LatLong.pixel_solid_angle(0, row, w, h) as f64;
        for col in 0..w {
            let d = Mapping::LatLong.direction(col as f32 + 0.5, row as f32 + 0.5, w, h).unwrap().as_dvec3();
            // Sky: a gentle gradient, brighter at the horizon.
            let mut v = Rgb::new(0.4, 0.5, 0.8) * (1.0 + 0.5 * (1.0 - d.z.abs() as f32));
            if d.dot(sun) > cos_r {
                v = sun_radiance;
                disc_energy += sun_radiance.as_dvec3() * dw;
            }
            *env.get_mut(col, row) = v;
        }
    }
    let before = total_energy(&env);
    let (lights, rest) = extract_lights(&env, &LightOptions::default()).unwrap();
    assert_eq!(lights.len(), 1, "{lights:?}");
    let l = &lights[0];
    let dir = DVec3::from_array(l.direction);
    let err = angle_deg(dir, sun);
    println!("sun: direction error {err:.4}°, solid angle {:.3e} sr, {} px", l.solid_angle_sr, l.pixels);
    assert!(err < 0.05, "{err}°");
    // Energy: the light carries the disc's energy above the threshold; map + light = original.
    let after = total_energy(&rest) + DVec3::from_array(l.energy());
    let rel = ((after - before).abs() / before).max_element();
    assert!(rel < 1e-6, "energy not conserved: {rel}");
    let light_e = DVec3::from_array(l.energy());
    let frac = light_e.y / disc_energy.y;
    // The disc is the peak, so the threshold is peak_fraction of it and the light holds the rest.
    let want = 1.0 - LightOptions::default().peak_fraction as f64;
    println!("light holds {frac:.4} of the disc's energy (expected {want:.4})");
    assert!((frac - want).abs() < 1e-3, "{frac}");
    // The removed map has no pixel above the threshold.
    let peak = rest.data.iter().map(|p| luminance(*p)).fold(0.0f32, f32::max);
    assert!(peak < 0.06 * luminance(sun_radiance), "{peak}");
    // JSON has the scene's light shape.
    let json = serde_json::to_value(l).unwrap();
    assert_eq!(json["type"], "distant");
    assert!(json["solid_angle_sr"].as_f64().unwrap() > 0.0);
}

#[test]
fn uniform_map_has_no_lights_and_bad_maps_are_errors() {
    let env = Image::new(64, 32, Rgb::splat(2.0));
    let (lights, rest) = extract_lights(&env, &LightOptions::default()).unwrap();
    assert!(lights.is_empty());
    assert_eq!(rest, env);
    let mut bad = env.clone();
    bad.data[70] = Rgb::new(f32::NAN, 0.0, 0.0);
    let e = extract_lights(&bad, &LightOptions::default()).unwrap_err().to_string();
    assert!(e.contains("(6, 1)"), "{e}");
}

#[test]
fn venice_sunset_sun() {
    let Some(p) = find_or_skip("data/probes/polyhaven_1k/venice_sunset_1k.hdr") else { return };
    let env = inlay_io::read_rgb(&p).unwrap();
    let (w, h) = (env.width, env.height);
    let (imax, _) = env
        .data
        .iter()
        .enumerate()
        .map(|(i, p)| (i, luminance(*p)))
        .fold((0, f32::MIN), |a, b| if b.1 > a.1 { b } else { a });
    let brightest: Vec3 =
        Mapping::LatLong.direction((imax % w) as f32 + 0.5, (imax / w) as f32 + 0.5, w, h).unwrap();
    let (lights, _) = extract_lights(&env, &LightOptions::default()).unwrap();
    assert!(!lights.is_empty());
    let err = angle_deg(DVec3::from_array(lights[0].direction), brightest.as_dvec3());
    println!(
        "venice sun: {err:.3}° from the brightest pixel; {} px, {:.2e} sr, radiance {:?}; {} lights",
        lights[0].pixels,
        lights[0].solid_angle_sr,
        lights[0].radiance,
        lights.len()
    );
    assert!(err < 0.5, "{err}°");
}

/// Irradiance of a map on a surface with normal `n`: Σ L max(0, n·ω) dΩ (luminance).
fn irradiance(env: &Image<Rgb>, n: DVec3) -> f64 {
    let (w, h) = (env.width, env.height);
    let mut e = 0.0;
    for row in 0..h {
        let dw = Mapping::LatLong.pixel_solid_angle(0, row, w, h) as f64;
        for col in 0..w {
            let d = Mapping::LatLong.direction(col as f32 + 0.5, row as f32 + 0.5, w, h).unwrap().as_dvec3();
            e += luminance(*env.get(col, row)) as f64 * n.dot(d).max(0.0) * dw;
        }
    }
    e
}

#[test]
fn lights_plus_rest_give_the_same_irradiance_as_the_full_map() {
    let Some(p) = find_or_skip("data/probes/polyhaven_1k/venice_sunset_1k.hdr") else { return };
    let env = inlay_io::read_rgb(&p).unwrap();
    let (lights, rest) = extract_lights(&env, &LightOptions::default()).unwrap();
    // A diffuse surface's shading is its irradiance: compare for normals around the sphere.
    for n in [
        DVec3::Z,
        DVec3::X,
        DVec3::new(0.8, -0.6, 0.1),
        DVec3::new(-0.3, 0.5, 0.8),
        DVec3::new(0.6, -0.4, -0.2),
    ] {
        let n = n.normalize();
        let full = irradiance(&env, n);
        let split = irradiance(&rest, n)
            + lights
                .iter()
                .map(|l| l.illuminance() * n.dot(DVec3::from_array(l.direction)).max(0.0))
                .sum::<f64>();
        let rel = (split - full).abs() / full;
        println!(
            "n {n:?}: full {full:.4}, lights + rest {split:.4} ({:+.3} %)",
            100.0 * (split - full) / full
        );
        assert!(rel < 0.01, "{rel}");
    }
    let mut sun = lights[0].clone();
    let k = sun.rescale_to_illuminance(2.0 * lights[0].illuminance()).unwrap();
    assert!((k - 2.0).abs() < 1e-9 && (sun.illuminance() / lights[0].illuminance() - 2.0).abs() < 1e-6);
    assert!(sun.rescale_to_illuminance(-1.0).is_err());
}

/// Four suns of known radiance (10 000, 5 000, 2 000, 1 000) on a sky of 1: the threshold
/// `peak_fraction × peak` decides which are lights and each light holds exactly its radiance
/// above the threshold; `max_lights` keeps the most energetic.
#[test]
fn threshold_and_count_choose_the_suns_with_known_radiance() {
    let (w, h) = (256usize, 128usize);
    let suns = [(40usize, 30usize, 1.0e4f32), (100, 50, 5.0e3), (160, 40, 2.0e3), (220, 60, 1.0e3)];
    let mut env = Image::new(w, h, Rgb::ONE);
    for &(x, y, l) in &suns {
        for dy in 0..3 {
            for dx in 0..3 {
                *env.get_mut(x + dx, y + dy) = Rgb::splat(l);
            }
        }
    }
    let omega = |y: usize| 3.0 * 3.0 * Mapping::LatLong.pixel_solid_angle(0, y + 1, w, h) as f64;
    for (fraction, max_lights, want) in [
        (0.05f32, 4usize, vec![0usize, 1, 2, 3]),
        (0.15, 4, vec![0, 1, 2]),
        (0.05, 2, vec![0, 1]),
        (0.5, 4, vec![0]),
    ] {
        let opts = LightOptions { peak_fraction: fraction, max_lights, ..Default::default() };
        let (lights, _) = extract_lights(&env, &opts).unwrap();
        let t = fraction * 1.0e4;
        let got: Vec<f32> = lights.iter().map(|l| l.radiance[0]).collect();
        println!("threshold {fraction} (T = {t}), at most {max_lights}: radiance {got:?}");
        assert_eq!(lights.len(), want.len(), "{got:?}");
        for (l, &k) in lights.iter().zip(&want) {
            let (x, y, sun) = suns[k];
            assert!((l.radiance[0] - (sun - t)).abs() < 1e-3 * sun, "{got:?}");
            let d = Mapping::LatLong.direction(x as f32 + 1.5, y as f32 + 1.5, w, h).unwrap().as_dvec3();
            // The solid-angle-weighted centre of a 3×3 block (1.4° pixels) is within a tenth of
            // a pixel of its middle pixel's centre.
            let off = angle_deg(DVec3::from_array(l.direction), d);
            assert!(off < 0.14, "{off}°");
            // Its energy: the excess over the threshold across the sun's 3×3 pixels (rows of
            // nearly equal solid angle).
            let e = l.energy()[0];
            assert!((e - (sun - t) as f64 * omega(y)).abs() < 2e-3 * e, "{e}");
        }
    }
    for bad in [
        LightOptions { peak_fraction: 0.0, ..Default::default() },
        LightOptions { peak_fraction: f32::NAN, ..Default::default() },
        LightOptions { peak_fraction: 1.5, ..Default::default() },
        LightOptions { max_lights: 0, ..Default::default() },
    ] {
        assert!(extract_lights(&env, &bad).is_err(), "{bad:?}");
    }
}
