//! Two mirror-ball views 90° apart, each with a photographer reflected at the ball's centre and
//! a blind spot behind the ball: the merge registers the second view and fills both regions.

use glam::Vec3;
use inlay_core::{Image, Rgb};
use inlay_probe::ball::{render_ball_photo, unwrap_ball, BallCircle};
use inlay_probe::{merge_two_views, Mapping};

const BLOBS: [([f32; 3], f32, [f32; 3]); 4] = [
    ([0.3, 0.8, 0.5], 0.15, [4.0, 3.0, 2.0]),
    ([-0.7, -0.2, 0.3], 0.25, [0.5, 1.5, 2.5]),
    ([0.9, -0.3, -0.1], 0.2, [2.0, 0.5, 0.5]),
    ([-0.2, -0.9, -0.4], 0.3, [1.0, 2.0, 1.0]),
];

fn truth(d: Vec3) -> Rgb {
    let mut v = Rgb::new(0.5 + 0.2 * d.z, 0.6 + 0.1 * d.x, 0.7 - 0.2 * d.z);
    for (c, width, col) in BLOBS {
        let a = d.dot(Vec3::from(c).normalize()).clamp(-1.0, 1.0).acos();
        v += Rgb::from(col) * (-(a / width).powi(2)).exp();
    }
    v
}

/// The lat-long map a ball with its camera turned by `angle_deg` sees, in its own frame.
fn ball_frame_env(angle_deg: f64, w: usize, h: usize) -> Image<Rgb> {
    let (s, c) = (angle_deg.to_radians().sin() as f32, angle_deg.to_radians().cos() as f32);
    let mut img = Image::new(w, h, Rgb::ZERO);
    for row in 0..h {
        for col in 0..w {
            let d = Mapping::LatLong.direction(col as f32 + 0.5, row as f32 + 0.5, w, h).unwrap();
            *img.get_mut(col, row) = truth(inlay_core::latlong::world_from_map(d, c, s));
        }
    }
    img
}

fn photo(angle_deg: f64, circle: BallCircle) -> Image<Rgb> {
    let mut p = render_ball_photo(&ball_frame_env(angle_deg, 512, 256), circle, 240, 240, 3);
    // The photographer: a dark figure reflected around the ball's centre.
    for y in 0..240 {
        for x in 0..240 {
            let (dx, dy) = (x as f64 - circle.cx, y as f64 - circle.cy);
            if dx * dx + dy * dy < (0.2 * circle.radius).powi(2) {
                *p.get_mut(x, y) = Rgb::splat(0.02);
            }
        }
    }
    p
}

#[test]
fn second_view_fills_photographer_and_blind_spot() {
    let (w, h) = (512, 256);
    let circle = BallCircle { cx: 119.5, cy: 119.5, radius: 110.0 };
    let true_angle = 93.0;
    let v1 = unwrap_ball(&photo(0.0, circle), circle, Mapping::LatLong, w, h, 0.0, 2).unwrap();
    let v2 = unwrap_ball(&photo(true_angle, circle), circle, Mapping::LatLong, w, h, 90.0, 2).unwrap();
    let m = merge_two_views(&v1, &v2, 90.0).unwrap();
    println!("registered angle {:.2}° (truth {true_angle}°)", m.second_angle_deg);
    assert!((m.second_angle_deg - true_angle).abs() <= 360.0 / w as f64, "{}", m.second_angle_deg);
    let rel = |img: &Image<Rgb>, col: usize, row: usize, d: Vec3| {
        ((*img.get(col, row) - truth(d)).abs() / truth(d)).max_element()
    };
    let (mut all, mut fixed_merged, mut fixed_v1) = (Vec::new(), Vec::new(), Vec::new());
    for row in 0..h {
        for col in 0..w {
            let d = Mapping::LatLong.direction(col as f32 + 0.5, row as f32 + 0.5, w, h).unwrap();
            all.push(rel(&m.env, col, row, d));
            // View 1's photographer (near +X) and blind spot (near −X).
            if d.x > 0.99 || d.x < -0.9 {
                fixed_merged.push(rel(&m.env, col, row, d));
                fixed_v1.push(rel(&v1, col, row, d));
            }
        }
    }
    let q = |v: &mut Vec<f32>, p: f64| {
        v.sort_by(f32::total_cmp);
        v[((v.len() - 1) as f64 * p) as usize]
    };
    let (med, p99) = (q(&mut all, 0.5), q(&mut all, 0.99));
    let (fm, fv) = (q(&mut fixed_merged, 0.95), q(&mut fixed_v1, 0.95));
    println!("merged: median {med:.4}, p99 {p99:.4}; view-1 problem regions p95: merged {fm:.4}, view 1 alone {fv:.4}");
    assert!(med < 0.01 && p99 < 0.05, "median {med}, p99 {p99}");
    assert!(fm < 0.05 && fv > 0.3, "merged {fm}, view 1 {fv}");
    assert!(merge_two_views(&v1, &Image::new(10, 5, Rgb::ONE), 90.0).is_err());
}
