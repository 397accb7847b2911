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
    let k = Intrinsics::pinhole(400, 300, 300.0, 300.0, 199.5, 149.5);
    let circle = BallCircle { cx: 290.0, cy: 90.0, radius: 55.0 };
    let ball = PerspectiveBall::new(&k, circle).unwrap();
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
    assert!(PerspectiveBall::new(&Intrinsics::pinhole(400, 300, -1.0, 300.0, 199.5, 149.5), circle).is_err());
}

#[test]
fn calibrated_camera_orients_the_probe_in_the_world() {
    use glam::DVec3;
    use inlay_core::PinholeCamera;
    use inlay_probe::perspective::unwrap_ball_oriented;
    let ball_c = DVec3::new(0.0, 0.0, 0.1);
    let rho = 0.15;
    let eye = DVec3::new(1.0, -0.7, 0.45);
    let cam = PinholeCamera::look_at(400, 300, 700.0, eye, ball_c, DVec3::Z);
    let (f, pp) = (cam.focal(), cam.principal_point());
    // Ray-trace the photo in world coordinates.
    let mut photo = Image::new(400, 300, Rgb::ZERO);
    for y in 0..300 {
        for x in 0..400 {
            let mut s = Rgb::ZERO;
            for (dx, dy) in [(-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25)] {
                let dc =
                    DVec3::new((x as f64 + dx - pp.x) / f.x, (y as f64 + dy - pp.y) / f.y, 1.0).normalize();
                let v = cam.world_from_camera_dir(dc);
                let oc = eye - ball_c;
                let b = v.dot(oc);
                let disc = b * b - oc.length_squared() + rho * rho;
                if disc < 0.0 {
                    continue;
                }
                let p = eye + v * (-b - disc.sqrt());
                let n = (p - ball_c) / rho;
                let r = v - 2.0 * v.dot(n) * n;
                s += env_fn(r.as_vec3()) * 0.25;
            }
            *photo.get_mut(x, y) = s;
        }
    }
    // The ball's outline: centred (the camera looks at it), angular radius asin(ρ / distance).
    let alpha = (rho / (eye - ball_c).length()).asin();
    let circle = BallCircle { cx: pp.x, cy: pp.y, radius: f.x * alpha.tan() };
    let k = Intrinsics::pinhole(cam.width, cam.height, f.x, f.y, pp.x, pp.y);
    let ball = PerspectiveBall::new(&k, circle).unwrap();
    let world_from_probe = ball.world_from_probe(cam.camera_from_world_rotation());
    // The probe's +X points from the ball to the camera, in the world.
    let x_world = world_from_probe * DVec3::X;
    assert!(x_world.dot((eye - ball_c).normalize()) > 0.9999, "{x_world}");
    let (w, h) = (256, 128);
    let env = unwrap_ball_oriented(&photo, &ball, world_from_probe, Mapping::LatLong, w, h, 2).unwrap();
    let to_cam = (eye - ball_c).normalize().as_vec3();
    let mut e = Vec::new();
    for row in 0..h {
        for col in 0..w {
            let d = Mapping::LatLong.direction(col as f32 + 0.5, row as f32 + 0.5, w, h).unwrap();
            if d.dot(to_cam) < -0.5 {
                continue; // the blind spot behind the ball
            }
            e.push(((*env.get(col, row) - env_fn(d)).abs() / env_fn(d)).max_element());
        }
    }
    e.sort_by(f32::total_cmp);
    let (med, p95) = (e[e.len() / 2], e[e.len() * 95 / 100]);
    println!("oriented unwrap in world frame: median {med:.4}, p95 {p95:.4}");
    assert!(med < 0.01 && p95 < 0.05, "median {med}, p95 {p95}");
}
