//! Mapping round trips, known directions, solid angles and image conversions.

use glam::Vec3;
use inlay_core::rng::Pcg32;
use inlay_core::{Image, Rgb};
use inlay_probe::{convert, Mapping};

const ALL: [Mapping; 4] = [Mapping::LatLong, Mapping::Angular, Mapping::MirrorBall, Mapping::Cube];

fn size(m: Mapping) -> (usize, usize) {
    match m {
        Mapping::LatLong => (256, 128),
        Mapping::Angular | Mapping::MirrorBall => (200, 200),
        Mapping::Cube => (6 * 64, 64),
    }
}

fn random_dir(rng: &mut Pcg32) -> Vec3 {
    loop {
        let v = Vec3::new(rng.next_f32() * 2.0 - 1.0, rng.next_f32() * 2.0 - 1.0, rng.next_f32() * 2.0 - 1.0);
        let l = v.length();
        if l > 0.1 && l <= 1.0 {
            return v / l;
        }
    }
}

#[test]
fn direction_pixel_direction_round_trip() {
    let mut rng = Pcg32::new(42, 1);
    for m in ALL {
        let (w, h) = size(m);
        let mut worst = 0.0f32;
        for _ in 0..20_000 {
            let d = random_dir(&mut rng);
            // The mirror ball squeezes the half-sphere behind it into the rim: skip 10° around −X.
            if m == Mapping::MirrorBall && d.x < -(10f32.to_radians().cos()) {
                continue;
            }
            let p = m.pixel(d, w, h).unwrap_or_else(|| panic!("{m:?}: no pixel for {d}"));
            let back = m.direction(p.x, p.y, w, h).unwrap_or_else(|| panic!("{m:?}: {p} outside"));
            // |d × back| = sin(angle), precise for small angles (acos of an f32 dot is not).
            worst = worst.max(d.cross(back).length().asin());
        }
        println!("{}: worst round-trip error {:.2e} rad", m.name(), worst);
        assert!(worst < 1e-4, "{m:?}: {worst}");
    }
}

#[test]
fn pixel_direction_pixel_round_trip() {
    for m in ALL {
        let (w, h) = size(m);
        let mut worst = 0.0f32;
        for row in 0..h {
            for col in 0..w {
                let (x, y) = (col as f32 + 0.5, row as f32 + 0.5);
                let Some(d) = m.direction(x, y, w, h) else { continue };
                // Skip the outermost ring of the ball (all of it maps near −X).
                if m == Mapping::MirrorBall && d.x < -0.98 {
                    continue;
                }
                let p = m.pixel(d, w, h).unwrap();
                let err = if m == Mapping::LatLong {
                    // Azimuth wraps: compare on the circle.
                    let dx = (p.x - x).abs();
                    dx.min(w as f32 - dx).max((p.y - y).abs())
                } else {
                    (p.x - x).abs().max((p.y - y).abs())
                };
                worst = worst.max(err);
            }
        }
        println!("{}: worst pixel round trip {worst:.2e} px", m.name());
        assert!(worst < 0.05, "{m:?}: {worst} px");
    }
}

#[test]
fn known_directions() {
    let close = |a: Vec3, b: Vec3| (a - b).length() < 1e-4;
    // Image centres: +X for lat-long, angular, ball; cube face 0 is +X, face 4 is +Z.
    for m in [Mapping::LatLong, Mapping::Angular, Mapping::MirrorBall] {
        let (w, h) = size(m);
        assert!(close(m.direction(w as f32 / 2.0, h as f32 / 2.0, w, h).unwrap(), Vec3::X), "{m:?}");
    }
    let (w, h) = size(Mapping::Cube);
    assert!(close(Mapping::Cube.direction(32.0, 32.0, w, h).unwrap(), Vec3::X));
    assert!(close(Mapping::Cube.direction(4.0 * 64.0 + 32.0, 32.0, w, h).unwrap(), Vec3::Z));
    // Angular: half radius to the right is 90° from the axis, on image-right = +Y; top is +Z.
    let a = Mapping::Angular;
    assert!(close(a.direction(150.0, 100.0, 200, 200).unwrap(), Vec3::Y));
    assert!(close(a.direction(100.0, 50.0, 200, 200).unwrap(), Vec3::Z));
    // Mirror ball: the normal at 45° (x = 100 + 100 sin 45°) reflects to 90°, i.e. +Y.
    let x = 100.0 + 100.0 * std::f32::consts::FRAC_1_SQRT_2;
    assert!(close(Mapping::MirrorBall.direction(x, 100.0, 200, 200).unwrap(), Vec3::Y));
    assert!(Mapping::MirrorBall.pixel(-Vec3::X, 200, 200).is_none(), "the blind spot has no pixel");
    assert!(Mapping::Angular.direction(1.0, 1.0, 200, 200).is_none(), "corner is outside the disc");
    // Lat-long: left quarter is +Y, top row the zenith.
    assert!(close(Mapping::LatLong.direction(64.0, 64.0, 256, 128).unwrap(), Vec3::Y));
}

#[test]
fn solid_angles_sum_to_the_sphere() {
    for m in ALL {
        let (w, h) = size(m);
        let mut total = 0.0f64;
        for row in 0..h {
            for col in 0..w {
                total += m.pixel_solid_angle(col, row, w, h) as f64;
            }
        }
        let rel = total / (4.0 * std::f64::consts::PI) - 1.0;
        println!("{}: Σ dΩ = 4π · (1 {rel:+.4})", m.name());
        // Disc maps lose part of their rim pixels (centre outside the disc).
        assert!(rel.abs() < 0.03, "{m:?}: {rel}");
    }
}

/// A smooth environment, known in closed form.
fn env_fn(d: Vec3) -> Rgb {
    Rgb::new(1.0 + 0.5 * d.x, 1.0 + 0.4 * d.y * d.z, 0.6 + 0.4 * d.z * d.z)
}

fn render(m: Mapping, w: usize, h: usize) -> Image<Rgb> {
    let mut img = Image::new(w, h, Rgb::ZERO);
    for row in 0..h {
        for col in 0..w {
            if let Some(d) = m.direction(col as f32 + 0.5, row as f32 + 0.5, w, h) {
                *img.get_mut(col, row) = env_fn(d);
            }
        }
    }
    img
}

#[test]
fn conversions_round_trip_through_every_mapping() {
    let (w, h) = (256, 128);
    let src = render(Mapping::LatLong, w, h);
    for (m, mw, mh) in
        [(Mapping::Angular, 256, 256), (Mapping::MirrorBall, 256, 256), (Mapping::Cube, 6 * 96, 96)]
    {
        let mid = convert(&src, Mapping::LatLong, m, mw, mh, 3).unwrap();
        let back = convert(&mid, m, Mapping::LatLong, w, h, 3).unwrap();
        let mut worst = 0.0f32;
        for row in 0..h {
            for col in 0..w {
                let d = Mapping::LatLong.direction(col as f32 + 0.5, row as f32 + 0.5, w, h).unwrap();
                // Away from the ball's blind spot / the angular map's rim singularity (−X).
                if m != Mapping::Cube && d.x < -0.5 {
                    continue;
                }
                let err = ((*back.get(col, row) - env_fn(d)).abs() / env_fn(d)).max_element();
                worst = worst.max(err);
            }
        }
        println!("latlong → {} → latlong: worst relative error {worst:.4}", m.name());
        assert!(worst < 0.02, "{m:?}: {worst}");
    }
}

#[test]
fn bad_sizes_and_names() {
    let img = Image::new(100, 100, Rgb::ONE);
    let e = convert(&img, Mapping::Cube, Mapping::LatLong, 64, 32, 2).unwrap_err().to_string();
    assert!(e.contains("cube") && e.contains("100x100"), "{e}");
    let e = convert(&img, Mapping::Angular, Mapping::MirrorBall, 64, 32, 2).unwrap_err().to_string();
    assert!(e.contains("square"), "{e}");
    let e = "sphere".parse::<Mapping>().unwrap_err().to_string();
    assert!(e.contains("latlong, angular, mirrorball, cube"), "{e}");
    assert!(convert(&img, Mapping::Angular, Mapping::LatLong, 64, 32, 0).is_err());
}

#[test]
fn mirror_ball_photo_unwraps_to_the_environment() {
    use inlay_probe::ball::{render_ball_photo, unwrap_ball, BallCircle};
    let (w, h) = (256, 128);
    let env = render(Mapping::LatLong, w, h);
    // A 300×240 photo with the ball at (150.3, 118.7), radius 100.
    let circle = BallCircle { cx: 150.3, cy: 118.7, radius: 100.0 };
    let photo = render_ball_photo(&env, circle, 300, 240, 4);
    for rotate in [0.0f64, 30.0] {
        let back = unwrap_ball(&photo, circle, Mapping::LatLong, w, h, rotate, 3).unwrap();
        let (s, c) = (rotate.to_radians().sin() as f32, rotate.to_radians().cos() as f32);
        let mut errs = Vec::new();
        for row in 0..h {
            for col in 0..w {
                let d = Mapping::LatLong.direction(col as f32 + 0.5, row as f32 + 0.5, w, h).unwrap();
                let d_map = inlay_core::latlong::map_from_world(d, c, s);
                // Away from the blind spot (60° cone behind the ball).
                if d_map.x < -0.5 {
                    continue;
                }
                errs.push(((*back.get(col, row) - env_fn(d_map)).abs() / env_fn(d_map)).max_element());
            }
        }
        errs.sort_by(f32::total_cmp);
        let (med, p99) = (errs[errs.len() / 2], errs[errs.len() * 99 / 100]);
        println!("ball unwrap (rotate {rotate}°): median {med:.4}, p99 {p99:.4}");
        assert!(p99 < 0.02, "p99 {p99}");
    }
    let e = unwrap_ball(
        &photo,
        BallCircle { cx: 250.0, cy: 118.0, radius: 100.0 },
        Mapping::LatLong,
        w,
        h,
        0.0,
        1,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("does not fit"), "{e}");
    assert!("1,2".parse::<BallCircle>().is_err());
    assert_eq!("1, 2,3.5".parse::<BallCircle>().unwrap(), BallCircle { cx: 1.0, cy: 2.0, radius: 3.5 });
}
