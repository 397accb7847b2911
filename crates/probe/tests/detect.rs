//! Ball detection on synthetic photos: a mirror ball rendered into a textured background.

use inlay_core::rng::Pcg32;
use inlay_core::{Image, Rgb};
use inlay_probe::ball::{render_ball_photo, BallCircle};
use inlay_probe::{detect_ball, Mapping};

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
fn finds_the_ball_within_a_third_of_a_pixel() {
    for (i, (w, h, c)) in [
        (320, 240, BallCircle { cx: 170.3, cy: 110.8, radius: 62.4 }),
        (640, 480, BallCircle { cx: 250.0, cy: 260.5, radius: 150.2 }),
        (900, 600, BallCircle { cx: 600.7, cy: 300.2, radius: 90.0 }),
    ]
    .into_iter()
    .enumerate()
    {
        let found = detect_ball(&photo(w, h, c, i as u64 + 1)).unwrap();
        let (dc, dr) =
            (((found.cx - c.cx).powi(2) + (found.cy - c.cy).powi(2)).sqrt(), (found.radius - c.radius).abs());
        println!(
            "{w}x{h}: found ({:.2}, {:.2}, r {:.2}) vs ({}, {}, r {}): centre {dc:.2} px, radius {dr:.2} px",
            found.cx, found.cy, found.radius, c.cx, c.cy, c.radius
        );
        assert!(dc < 0.3 && dr < 0.3, "centre {dc}, radius {dr}");
    }
    assert!(detect_ball(&Image::new(8, 8, Rgb::ONE)).is_err());
}

#[test]
fn finds_the_real_ball_in_pietka_raw1() {
    let Some(p) = inlay_testkit::shared::find_or_skip("data/scenes/pietka_livingroom_mirrorball/raw1.jpg")
    else {
        return;
    };
    let c = detect_ball(&inlay_io::read_rgb(&p).unwrap()).unwrap();
    println!("raw1.jpg: ball at ({:.2}, {:.2}), r {:.2}", c.cx, c.cy, c.radius);
    // Checked by eye on a zoomed overlay: the outline sits on the ball's rim to ~1 px.
    assert!(
        (c.cx - 755.0).abs() < 2.0 && (c.cy - 549.5).abs() < 2.0 && (c.radius - 72.0).abs() < 2.0,
        "{c:?}"
    );
}
