//! Ball detection on synthetic photos: a mirror ball rendered into a textured background, and
//! cluttered frames holding a mirror ball (the room reflected by the mirror-ball model), a dark
//! glass sphere and a textured disc, at random places and sizes.

use glam::Vec3;
use inlay_core::rng::Pcg32;
use inlay_core::{Image, Rgb};
use inlay_probe::ball::{ball_direction, render_ball_photo, BallCircle};
use inlay_probe::detect::{ball_candidates, MIN_CONFIDENCE};
use inlay_probe::{detect_ball, sample, Mapping, ProbeError};

fn env() -> Image<Rgb> {
    let (w, h) = (256, 128);
    let mut img = Image::new(w, h, Rgb::ZERO);
    for row in 0..h {
        for col in 0..w {
            let d = Mapping::LatLong.direction(col as f32 + 0.5, row as f32 + 0.5, w, h).unwrap();
            let stripes = if ((col / 16) + (row / 16)) % 2 == 0 { 1.0 } else { 0.6 };
            *img.get_mut(col, row) = Rgb::new(0.8 + 0.4 * d.z, 0.7, 0.6 - 0.2 * d.x) * stripes;
        }
    }
    img
}

/// A photo: textured background (random boxes) with the ball composited inside `c`.
fn photo(w: usize, h: usize, c: BallCircle, seed: u64) -> Image<Rgb> {
    let mut rng = Pcg32::new(seed, 3);
    let mut img = Image::new(w, h, Rgb::splat(0.3));
    for _ in 0..40 {
        let (x0, y0) = (rng.next_below(w as u32) as usize, rng.next_below(h as u32) as usize);
        let (bw, bh) = (5 + rng.next_below(60) as usize, 5 + rng.next_below(60) as usize);
        let v = Rgb::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 0.8 + Rgb::splat(0.05);
        for y in y0..(y0 + bh).min(h) {
            for x in x0..(x0 + bw).min(w) {
                *img.get_mut(x, y) = v;
            }
        }
    }
    let ball = render_ball_photo(&env(), c, w, h, 4);
    for y in 0..h {
        for x in 0..w {
            let (dx, dy) = (x as f64 - c.cx, y as f64 - c.cy);
            let r = (dx * dx + dy * dy).sqrt();
            // Anti-aliased edge: coverage over one pixel.
            let cover = (c.radius + 0.5 - r).clamp(0.0, 1.0) as f32;
            if cover > 0.0 {
                let inside = *ball.get(x, y) / cover.max(1e-3);
                *img.get_mut(x, y) = *img.get(x, y) * (1.0 - cover) + inside.min(Rgb::splat(10.0)) * cover;
            }
        }
    }
    img
}

#[test]
fn finds_the_ball_within_a_sixth_of_a_pixel() {
    for (i, (w, h, c)) in [
        (320, 240, BallCircle { cx: 170.3, cy: 110.8, radius: 62.4 }),
        (640, 480, BallCircle { cx: 250.0, cy: 260.5, radius: 150.2 }),
        (900, 600, BallCircle { cx: 600.7, cy: 300.2, radius: 90.0 }),
    ]
    .into_iter()
    .enumerate()
    {
        let found = detect_ball(&photo(w, h, c, i as u64 + 1)).unwrap().circle;
        let (dc, dr) =
            (((found.cx - c.cx).powi(2) + (found.cy - c.cy).powi(2)).sqrt(), (found.radius - c.radius).abs());
        println!(
            "{w}x{h}: found ({:.2}, {:.2}, r {:.2}) vs ({}, {}, r {}): centre {dc:.2} px, radius {dr:.2} px",
            found.cx, found.cy, found.radius, c.cx, c.cy, c.radius
        );
        assert!(dc < 0.17 && dr < 0.17, "centre {dc}, radius {dr}");
    }
    assert!(detect_ball(&Image::new(8, 8, Rgb::ONE)).is_err());
}

#[test]
fn finds_the_real_ball_in_pietka_raw1() {
    let Some(p) = inlay_testkit::shared::find_or_skip("data/scenes/pietka_livingroom_mirrorball/raw1.jpg")
    else {
        return;
    };
    let img = inlay_io::read_rgb(&p).unwrap();
    let d = detect_ball(&img).unwrap();
    let c = d.circle;
    println!("raw1.jpg: {:?}", d.stats);
    println!("raw1.jpg: ball at ({:.2}, {:.2}), r {:.2}", c.cx, c.cy, c.radius);
    // Checked by eye on a 3× overlay: the outline sits on the ball's rim to ~1 px (the glass
    // under the ball, the wrong pick, scores near 0).
    assert!(
        (c.cx - 755.0).abs() < 1.5 && (c.cy - 549.5).abs() < 1.5 && (c.radius - 72.5).abs() < 1.5,
        "{c:?}"
    );
    assert!(d.stats.confidence >= MIN_CONFIDENCE, "{:?}", d.stats);
}

/// The same room: the darkest bracket still shows the ball; the plate (no ball) is refused.
#[test]
fn finds_the_ball_in_the_dark_bracket_and_refuses_the_plate() {
    let (Some(dark), Some(plate)) = (
        inlay_testkit::shared::find_or_skip("data/scenes/pietka_livingroom_mirrorball/raw3.jpg"),
        inlay_testkit::shared::find_or_skip("data/scenes/pietka_livingroom_mirrorball/raw0.jpg"),
    ) else {
        return;
    };
    let d = detect_ball(&inlay_io::read_rgb(&dark).unwrap()).unwrap();
    let c = d.circle;
    println!("raw3.jpg: ball at ({:.2}, {:.2}), r {:.2}, {:?}", c.cx, c.cy, c.radius, d.stats);
    assert!(
        (c.cx - 755.0).abs() < 2.0 && (c.cy - 549.5).abs() < 2.0 && (c.radius - 72.5).abs() < 2.0,
        "{c:?}"
    );
    match detect_ball(&inlay_io::read_rgb(&plate).unwrap()) {
        Err(ProbeError::NoBall { best }) => println!("raw0.jpg (no ball): refused, best {best:?}"),
        other => panic!("the plate without a ball gave {other:?}"),
    }
}

/// A room as a lat-long map: striped walls, a darker floor, a bright ceiling, three lamps and a
/// window (the highlights a chrome ball shows).
fn room() -> Image<Rgb> {
    let (w, h) = (512, 256);
    let lamps = [
        (Vec3::new(0.3, 0.5, 0.8).normalize(), 80.0),
        (Vec3::new(-0.6, -0.2, 0.7).normalize(), 40.0),
        (Vec3::new(0.2, -0.9, 0.3).normalize(), 60.0),
    ];
    let mut img = Image::new(w, h, Rgb::ZERO);
    for row in 0..h {
        for col in 0..w {
            let d = Mapping::LatLong.direction(col as f32 + 0.5, row as f32 + 0.5, w, h).unwrap();
            let az = d.y.atan2(d.x);
            let mut v = if d.z > 0.6 {
                Rgb::splat(0.9)
            } else if d.z < -0.2 {
                Rgb::new(0.25, 0.18, 0.12) * (1.0 + 0.3 * (9.0 * az).sin())
            } else {
                let stripe = if ((az * 12.0 / std::f32::consts::PI + 0.37).floor() as i32).rem_euclid(2) == 0
                {
                    0.7
                } else {
                    0.3
                };
                Rgb::new(0.8, 0.7, 0.55) * stripe * (1.0 + 0.2 * (14.0 * d.z).sin())
            };
            // A window at azimuth ~150°, slightly above the horizon.
            if (az - 2.6).abs() < 0.25 && d.z > 0.0 && d.z < 0.4 {
                v = Rgb::new(6.0, 7.0, 8.0);
            }
            for (dir, radiance) in lamps {
                if d.dot(dir) > 0.05f32.cos() {
                    v = Rgb::splat(radiance);
                }
            }
            *img.get_mut(col, row) = v;
        }
    }
    img
}

/// Which round things a cluttered frame holds.
#[derive(Clone, Copy, PartialEq)]
enum Thing {
    Mirror,
    DarkGlass,
    Textured,
}

/// Composites disc `c` of `inside` (a function of the disc coordinates (a, b), right/up, unit
/// radius, and the photo pixel) over `img`, 4×4 samples per pixel (anti-aliased outline).
fn put_disc(img: &mut Image<Rgb>, c: BallCircle, inside: impl Fn(f64, f64, &Image<Rgb>) -> Rgb) {
    let bg = img.clone();
    let n = 4;
    let (x0, x1) =
        ((c.cx - c.radius - 1.0).max(0.0) as usize, ((c.cx + c.radius + 2.0) as usize).min(img.width));
    let (y0, y1) =
        ((c.cy - c.radius - 1.0).max(0.0) as usize, ((c.cy + c.radius + 2.0) as usize).min(img.height));
    for y in y0..y1 {
        for x in x0..x1 {
            let mut sum = Rgb::ZERO;
            for s in 0..n * n {
                let px = x as f64 - 0.5 + ((s % n) as f64 + 0.5) / n as f64;
                let py = y as f64 - 0.5 + ((s / n) as f64 + 0.5) / n as f64;
                let (a, b) = ((px - c.cx) / c.radius, (c.cy - py) / c.radius);
                sum += if a * a + b * b <= 1.0 { inside(a, b, &bg) } else { *bg.get(x, y) };
            }
            *img.get_mut(x, y) = sum / (n * n) as f32;
        }
    }
}

/// A cluttered frame: the room, random boxes (furniture), then the `things` at random non-overlapping
/// places and sizes. Returns the photo and the circles in the order of `things`.
fn cluttered(
    w: usize,
    h: usize,
    seed: u64,
    things: &[Thing],
    env: &Image<Rgb>,
) -> (Image<Rgb>, Vec<BallCircle>) {
    let mut rng = Pcg32::new(seed, 11);
    // The room behind, seen by a pinhole camera on +X looking towards −X (image right = +Y, up =
    // +Z, focal length = width): what the ball's rim reflects is what stands around it, as in a
    // real photo (where the rim has little contrast but for the chrome's reflectance).
    let f = w as f32;
    let mut img = Image::new(w, h, Rgb::ZERO);
    for y in 0..h {
        for x in 0..w {
            let d = Vec3::new(-f, x as f32 - (w as f32 - 1.0) / 2.0, (h as f32 - 1.0) / 2.0 - y as f32)
                .normalize();
            *img.get_mut(x, y) = sample(env, Mapping::LatLong, d).unwrap();
        }
    }
    // Furniture.
    for _ in 0..25 {
        let (x0, y0) = (rng.next_below(w as u32) as usize, rng.next_below(h as u32) as usize);
        let (bw, bh) = (5 + rng.next_below(80) as usize, 5 + rng.next_below(80) as usize);
        let v = Rgb::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 0.7 + Rgb::splat(0.05);
        for y in y0..(y0 + bh).min(h) {
            for x in x0..(x0 + bw).min(w) {
                *img.get_mut(x, y) = v;
            }
        }
    }
    let short = w.min(h) as f64;
    let mut circles: Vec<BallCircle> = Vec::new();
    for &thing in things {
        let c = loop {
            let r = short * (0.08 + 0.12 * rng.next_f32() as f64);
            let cx = r + 4.0 + (w as f64 - 2.0 * r - 8.0) * rng.next_f32() as f64;
            let cy = r + 4.0 + (h as f64 - 2.0 * r - 8.0) * rng.next_f32() as f64;
            let c = BallCircle { cx, cy, radius: r };
            if circles.iter().all(|o| (o.cx - cx).hypot(o.cy - cy) > o.radius + r + 6.0) {
                break c;
            }
        };
        let reflect = |a: f64, b: f64| {
            ball_direction(a, b).and_then(|d| sample(env, Mapping::LatLong, d)).unwrap_or(Rgb::ZERO)
        };
        match thing {
            // Chrome: about 60 % of the reflected room (polished chrome's reflectance).
            Thing::Mirror => put_disc(&mut img, c, |a, b, _| reflect(a, b) * 0.6),
            // Dark glass: Schlick's Fresnel reflection (4 % head-on, all at the rim) over a
            // dim, inverted view of what is behind it.
            Thing::DarkGlass => put_disc(&mut img, c, |a, b, bg| {
                let cos_i = (1.0 - a * a - b * b).max(0.0).sqrt();
                let f = (0.04 + 0.96 * (1.0 - cos_i).powi(5)) as f32;
                let (bx, by) = (c.cx - 0.6 * a * c.radius, c.cy + 0.6 * b * c.radius);
                reflect(a, b) * f + bg.sample_bilinear(bx as f32 + 0.5, by as f32 + 0.5) * (1.0 - f) * 0.06
            }),
            // A printed plate: a rotated checker of two paper colours.
            Thing::Textured => {
                let (sa, ca) = (0.4f64.sin(), 0.4f64.cos());
                put_disc(&mut img, c, |a, b, _| {
                    let (u, v) = ((a * ca - b * sa) * 4.0, (a * sa + b * ca) * 4.0);
                    if (u.floor() + v.floor()) as i64 % 2 == 0 {
                        Rgb::new(0.85, 0.8, 0.7)
                    } else {
                        Rgb::new(0.08, 0.1, 0.2)
                    }
                })
            }
        }
        circles.push(c);
    }
    (img, circles)
}

#[test]
fn picks_the_mirror_ball_among_a_dark_glass_sphere_and_a_textured_disc() {
    let env = room();
    let mut worst: (f64, f64) = (0.0, 0.0);
    for seed in 1..=12u64 {
        let (w, h) = [(640, 480), (900, 600), (500, 500)][seed as usize % 3];
        // The mirror ball is drawn last or first: the order does not favour it.
        let order = if seed % 2 == 0 {
            [Thing::DarkGlass, Thing::Textured, Thing::Mirror]
        } else {
            [Thing::Mirror, Thing::Textured, Thing::DarkGlass]
        };
        let (img, circles) = cluttered(w, h, seed, &order, &env);
        let truth = circles[order.iter().position(|&t| t == Thing::Mirror).unwrap()];
        for (c, s) in ball_candidates(&img).unwrap().iter().take(3) {
            println!(
                "  seed {seed} candidate ({:.1}, {:.1}, r {:.1}): confidence {:.3}, E {:.2} B {:.2} \
                 C {:.2} H {:.2} D {:.2}",
                c.cx,
                c.cy,
                c.radius,
                s.confidence,
                s.edge_fraction,
                s.brightness_ratio,
                s.rim_anisotropy,
                s.highlight_ratio,
                s.dynamic_range
            );
        }
        let found = detect_ball(&img).unwrap();
        let c = found.circle;
        let (dc, dr) = ((c.cx - truth.cx).hypot(c.cy - truth.cy), (c.radius - truth.radius).abs());
        println!(
            "seed {seed} {w}x{h}: ball ({:.2}, {:.2}, r {:.2}) found ({:.2}, {:.2}, r {:.2}): centre \
             {dc:.3} px, radius {dr:.3} px, confidence {:.3}, runner-up {:.3}",
            truth.cx,
            truth.cy,
            truth.radius,
            c.cx,
            c.cy,
            c.radius,
            found.stats.confidence,
            found.runner_up_confidence
        );
        worst = (worst.0.max(dc), worst.1.max(dr));
        assert!(dc < 1.0 && dr < 1.0, "seed {seed}: centre {dc}, radius {dr}");
        assert!(found.stats.confidence >= MIN_CONFIDENCE);
        // The clutter is refused, not taken for a ball, when the ball is absent.
        let without: Vec<Thing> = order.iter().copied().filter(|&t| t != Thing::Mirror).collect();
        let (img, _) = cluttered(w, h, seed, &without, &env);
        match detect_ball(&img) {
            Err(ProbeError::NoBall { best }) => {
                println!("  without the ball: refused, best {best:?}");
                assert!(best.is_none_or(|b| b.1 < MIN_CONFIDENCE));
            }
            other => panic!("seed {seed}: a frame without a ball gave {other:?}"),
        }
    }
    println!("worst centre error {:.3} px, radius error {:.3} px", worst.0, worst.1);
}
