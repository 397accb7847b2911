//! The exact perspective ball model: a ball photographed by a wide-angle pinhole camera is
//! rendered by ray tracing (forward mapping) and unwrapped by the inverse mapping.

use glam::Vec3;
use inlay_core::{Image, Rgb};
use inlay_probe::ball::{unwrap_ball, BallCircle};
use inlay_probe::perspective::{unwrap_ball_perspective, Intrinsics, PerspectiveBall};
use inlay_probe::Mapping;

fn env_fn(d: Vec3) -> Rgb {
    let stripes = 1.0 + 0.3 * (6.0 * d.z).sin() * (4.0 * d.y.atan2(d.x)).cos();
    Rgb::new(1.0 + 0.5 * d.x, 1.0 + 0.4 * d.y * d.z, 0.6 + 0.4 * d.z * d.z) * stripes
}

#[test]
fn perspective_round_trip_and_unwrap() {
    let k = Intrinsics { fx: 300.0, fy: 300.0, cx: 199.5, cy: 149.5 };
    let circle = BallCircle { cx: 290.0, cy: 90.0, radius: 55.0 };
    let ball = PerspectiveBall::new(k, circle).unwrap();
    // Pixel → direction → pixel.
    let mut worst = 0.0f64;
    for v in (40..140).step_by(3) {
        for u in (240..340).step_by(3) {
            if let Some(d) = ball.direction(u as f64, v as f64) {
                if d.x < -0.95 {
                    continue; // the rim, where every pixel sees nearly −X
                }
                let (pu, pv) = ball.pixel(d).expect("inverse");
                worst = worst.max((pu - u as f64).abs().max((pv - v as f64).abs()));
            }
        }
    }
    println!("perspective pixel round trip: worst {worst:.2e} px");
    assert!(worst < 1e-3, "{worst}");
    // The ball's centre pixel reflects straight back towards the camera (+X).
    let d = ball.direction(circle.cx, circle.cy).unwrap();
    assert!(d.x > 0.99, "{d}");

    // Render the photo by ray tracing, then unwrap it with both models.
    let (pw, ph) = (400, 300);
    let mut photo = Image::new(pw, ph, Rgb::ZERO);
    for y in 0..ph {
        for x in 0..pw {
            let mut s = Rgb::ZERO;
            for (dx, dy) in [(-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25)] {
                if let Some(d) = ball.direction(x as f64 + dx, y as f64 + dy) {
                    s += env_fn(d.as_vec3()) * 0.25;
                }
            }
            *photo.get_mut(x, y) = s;
        }
    }
    let (w, h) = (256, 128);
    let exact = unwrap_ball_perspective(&photo, &ball, Mapping::LatLong, w, h, 0.0, 2).unwrap();
    let ortho = unwrap_ball(&photo, circle, Mapping::LatLong, w, h, 0.0, 2).unwrap();
    let err = |img: &Image<Rgb>| {
        let mut e = Vec::new();
        for row in 0..h {
            for col in 0..w {
                let d = Mapping::LatLong.direction(col as f32 + 0.5, row as f32 + 0.5, w, h).unwrap();
                if d.x < -0.5 {
                    continue;
                }
                e.push(((*img.get(col, row) - env_fn(d)).abs() / env_fn(d)).max_element());
            }
        }
        e.sort_by(f32::total_cmp);
        (e[e.len() / 2], e[e.len() * 95 / 100])
    };
    let (em, ep) = err(&exact);
    let (om, op) = err(&ortho);
    println!("unwrap error median / p95: perspective {em:.4} / {ep:.4}, orthographic {om:.4} / {op:.4}");
    assert!(ep < 0.04, "perspective p95 {ep}");
    assert!(op > 2.0 * ep, "the orthographic model should be visibly worse here");
    assert!(PerspectiveBall::new(Intrinsics { fx: -1.0, ..k }, circle).is_err());
}
