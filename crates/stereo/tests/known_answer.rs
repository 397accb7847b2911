//! Known-answer tests of the stereo stage on views rendered by inlay (truth: the renderer's
//! depth pass seen from the rectified cameras, and the analytic surfaces of the scene).

mod common;

use glam::{DVec2, DVec3};
use inlay_core::{Distortion, Image, PinholeCamera, Rgb};
use inlay_stereo::{reconstruct, Rectification, SgmParams, StereoError, View};

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

#[test]
fn rectified_rows_of_corresponding_points_agree() {
    // Two lensy cameras (barrel distortion, tangential terms), toed in, one a little higher.
    let (mut l, mut r) = common::cameras(640, 480, 620.0);
    l.dist = Distortion([-0.12, 0.05, 0.001, -0.0008, 0.0]);
    r.dist = Distortion([-0.1, 0.03, -0.0005, 0.0007, 0.0]);
    r.k[0][2] += 4.0;
    r.k[1][2] -= 3.0;
    let rect = Rectification::new(&l, &r).unwrap();
    let (rl, rr) = (rect.rectified_camera(View::Left), rect.rectified_camera(View::Right));
    let fb = rect.focal_px * rect.baseline_m;
    let mut worst_row = 0.0f64;
    let mut worst_remap = 0.0f64;
    let mut worst_disp = 0.0f64;
    let mut n = 0;
    let mut state = 7u64;
    let mut rnd = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    for _ in 0..2000 {
        let p = DVec3::new(rnd() * 0.8 - 0.4, rnd() * 0.8 - 0.3, rnd() * 0.3);
        let (Some(pl), Some(pr)) = (l.project(p), r.project(p)) else { continue };
        let inside = |q: DVec2| (0.0..640.0).contains(&q.x) && (0.0..480.0).contains(&q.y);
        if !inside(pl) || !inside(pr) {
            continue;
        }
        n += 1;
        // The photographed (distorted) pixels, rectified: same row.
        let ql = rect.rectified_from_original(View::Left, pl).unwrap();
        let qr = rect.rectified_from_original(View::Right, pr).unwrap();
        worst_row = worst_row.max((ql.y - qr.y).abs());
        // Disparity = f·B / Z of the rectified camera.
        let z = rl.camera_from_world(p).z;
        worst_disp = worst_disp.max(((ql.x - qr.x) - fb / z).abs());
        // The remap reads the photographed pixel at the rectified projection.
        for (view, cam, orig) in [(View::Left, &rl, pl), (View::Right, &rr, pr)] {
            let q = cam.project(p).unwrap();
            let back = rect.original_from_rectified(view, q).unwrap();
            worst_remap = worst_remap.max((back - orig).length());
        }
    }
    println!("rectification: {n} points, worst row difference {worst_row:.2e} px, worst disparity error {worst_disp:.2e} px, worst remap error {worst_remap:.2e} px");
    assert!(n > 500, "{n}");
    assert!(worst_row < 0.1, "{worst_row}");
    assert!(worst_disp < 0.1, "{worst_disp}");
    assert!(worst_remap < 1e-3, "{worst_remap}");
    // Rows of the rectified pair of a real remap: the rectified cameras share K and rotation.
    assert_eq!(rl.k, rr.k);
    assert_eq!(rl.r, rr.r);
}

#[test]
fn depth_and_points_match_the_rendered_truth() {
    let dir = common::fixture_dir("known_answer");
    let scene = common::write_assets(&dir);
    let (lc, rc) = common::cameras(640, 480, 600.0);
    let (left, _) = common::render_view(&dir, &scene, &lc, 4);
    let (right, _) = common::render_view(&dir, &scene, &rc, 4);
    let params = SgmParams::default();
    let t = std::time::Instant::now();
    let rec = reconstruct(&left, &right, &lc, &rc, &params).unwrap();
    let secs = t.elapsed().as_secs_f64();
    let rect = &rec.rect;
    // Truth: the depth pass of the rectified cameras (same K, same orientation: a point has
    // the same depth in both).
    let (_, zl) = common::render_view(&dir, &scene, &rect.rectified_camera(View::Left), 4);
    let (_, zr) = common::render_view(&dir, &scene, &rect.rectified_camera(View::Right), 4);
    let (w, h) = (rect.width, rect.height);
    let fb = rect.focal_px * rect.baseline_m;
    let mut errors = Vec::new();
    let mut eval = 0usize;
    // The bunny's pixels: the truth's surface point lies on the bunny (within 3 mm, nearer
    // than the other surfaces).
    let bunny = common::bunny().map_err(|why| println!("skipped: the bunny's pixels: {why}")).ok();
    let rcam = rect.rectified_camera(View::Left);
    let mut bunny_errors = Vec::new();
    let mut bunny_eval = 0usize;
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let z = zl[i] as f64;
            // Textured pixels (every surface is), covered by both photos and seen by both
            // cameras (the right camera's depth at the match agrees: not occluded).
            if !(z > 0.0) || !rec.left.valid[i] {
                continue;
            }
            let d = fb / z;
            let xr = x as f64 - d;
            if d >= (params.disparities - 1) as f64 || xr < 0.0 {
                continue;
            }
            let j = y * w + xr.round() as usize;
            if !rec.right.valid[j] || ((zr[j] as f64) - z).abs() > 0.01 * z {
                continue;
            }
            // Away from depth edges (the truth's own pixel mixes two surfaces there).
            let edge = [(1isize, 0isize), (-1, 0), (0, 1), (0, -1)].iter().any(|(dx, dy)| {
                let (xx, yy) = (x as isize + dx, y as isize + dy);
                xx < 0
                    || yy < 0
                    || xx >= w as isize
                    || yy >= h as isize
                    || ((zl[yy as usize * w + xx as usize] as f64) - z).abs() > 0.02 * z
            });
            if edge {
                continue;
            }
            eval += 1;
            let est = rec.depth[i] as f64;
            if est.is_finite() {
                errors.push((est - z).abs() / z);
            }
            if let Some(b) = bunny {
                let n = rcam.normalized_from_pixel(DVec2::new(x as f64, y as f64));
                let p = rcam.center_world() + rcam.world_from_camera_dir(DVec3::new(n.x, n.y, 1.0) * z);
                let bd = b.distance_within(p, 0.003);
                if bd < 0.003 && bd < common::primitive_distance(p) {
                    bunny_eval += 1;
                    if est.is_finite() {
                        bunny_errors.push((est - z).abs() / z);
                    }
                }
            }
        }
    }
    let coverage = errors.len() as f64 / eval as f64;
    let med = median(&mut errors);
    let p90 = quantile(&mut errors, 0.9);
    println!(
        "depth: {eval} textured pixels seen by both views, coverage {:.1} %, median relative error {:.3} %, 90th percentile {:.3} %; reconstruct {secs:.2} s ({:?}); rejected {:?}",
        coverage * 100.0,
        med * 100.0,
        p90 * 100.0,
        rec.timings,
        rec.disparity.rejected
    );
    assert!(eval > 150_000, "{eval}");
    assert!(coverage >= 0.90, "coverage {coverage}");
    assert!(med <= 0.005, "median relative depth error {med}");
    if bunny.is_some() {
        assert!(bunny_eval > 5_000 && !bunny_errors.is_empty(), "{bunny_eval} {}", bunny_errors.len());
        let cov = bunny_errors.len() as f64 / bunny_eval as f64;
        let bmed = median(&mut bunny_errors);
        let b90 = quantile(&mut bunny_errors, 0.9);
        println!(
            "depth on the bunny: {bunny_eval} pixels, coverage {:.1} %, median relative error {:.3} %, 90th percentile {:.3} %",
            cov * 100.0,
            bmed * 100.0,
            b90 * 100.0
        );
        assert!(cov >= 0.90, "coverage on the bunny {cov}");
        assert!(bmed <= 0.005, "median relative depth error on the bunny {bmed}");
    }

    // The point cloud against the analytic surfaces (world frame, metres).
    let mut dist: Vec<f64> = rec
        .points
        .iter()
        .map(|p| common::surface_distance(DVec3::from_array(p.position.map(f64::from))))
        .collect();
    let dmed = median(&mut dist);
    let d90 = quantile(&mut dist, 0.9);
    // Normals of table points away from the objects face +Z.
    let mut tilt: Vec<f64> = rec
        .points
        .iter()
        .filter(|p| p.position[2].abs() < 0.003 && (p.position[0].abs() > 0.3 || p.position[1] < -0.15))
        .map(|p| (p.normal[2] as f64).clamp(-1.0, 1.0).acos().to_degrees())
        .collect();
    let tmed = median(&mut tilt);
    println!(
        "points: {} (coverage {:.1} % of the left view), surface distance median {:.2} mm, 90th percentile {:.2} mm; table normals median tilt {tmed:.2} deg over {}",
        rec.points.len(),
        rec.coverage * 100.0,
        dmed * 1e3,
        d90 * 1e3,
        tilt.len()
    );
    assert!(dmed < 0.0015, "{dmed}");
    assert!(d90 < 0.004, "{d90}");
    assert!(tilt.len() > 10_000 && tmed < 5.0, "{tmed}");

    // The pictures people look at.
    let pic = inlay_stereo::colormap::disparity_picture(&rec.disparity.disparity, w, h, fb);
    inlay_io::write_rgb8(&dir.join("disparity.png"), &pic).unwrap();
    inlay_io::write_rgb8(&dir.join("rectified_left.png"), &inlay_stereo::with_row_lines(&rec.left, 40))
        .unwrap();
    inlay_io::write_rgb8(&dir.join("rectified_right.png"), &inlay_stereo::with_row_lines(&rec.right, 40))
        .unwrap();
    inlay_stereo::write_ply(&dir.join("points.ply"), &rec.points).unwrap();
    let back = inlay_io::read_point_cloud(&dir.join("points.ply")).unwrap();
    assert_eq!(back.points.len(), rec.points.len());
    assert_eq!(back.points[0].as_vec3().to_array(), rec.points[0].position);
    assert_eq!(back.colours.as_ref().map(|c| c[0]), Some(rec.points[0].colour));
}

#[test]
fn the_bunny_distance_matches_brute_force() {
    let Ok(b) = common::bunny().map_err(|why| println!("skipped: the bunny: {why}")) else { return };
    let mut state = 11u64;
    let mut rnd = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let mut worst = 0.0f64;
    for k in 0..300 {
        // Near a vertex (up to 2 cm off), or anywhere around the bunny.
        let v = b.positions[(k * 7919) % b.positions.len()];
        let p = if k % 3 == 0 {
            DVec3::new(0.28 + rnd() * 0.4, -0.04 + rnd() * 0.4, 0.07 + rnd() * 0.3)
        } else {
            v + DVec3::new(rnd(), rnd(), rnd()) * 0.04
        };
        let brute = b
            .triangles
            .iter()
            .map(|t| (common::closest_on_triangle(p, t.map(|i| b.positions[i as usize])) - p).length())
            .fold(f64::INFINITY, f64::min)
            .min(common::BUNNY_REACH_M);
        worst = worst.max((b.distance(p) - brute).abs());
    }
    println!(
        "bunny distance: grid against brute force over {} triangles, worst difference {worst:.2e} m",
        b.triangles.len()
    );
    assert!(worst < 1e-12, "{worst}");
    // The triangle's own points are at distance 0; a point off a face at its offset.
    let t = b.triangles[100].map(|i| b.positions[i as usize]);
    let c = (t[0] + t[1] + t[2]) / 3.0;
    assert!((common::closest_on_triangle(c, t) - c).length() < 1e-15);
    let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize();
    let off = common::closest_on_triangle(c + n * 0.01, t);
    assert!((off - c).length() < 1e-12, "{off:?} {c:?}");
}

fn flat(w: usize, h: usize) -> Image<Rgb> {
    Image::new(w, h, Rgb::splat(0.5))
}

#[test]
fn bad_pairs_are_refused_with_the_reason() {
    let (l, r) = common::cameras(160, 120, 150.0);
    let p = SgmParams::default();
    // The same camera twice (the same photo twice).
    let e = reconstruct(&flat(160, 120), &flat(160, 120), &l, &l, &p).unwrap_err();
    assert!(matches!(e, StereoError::ZeroBaseline { .. }), "{e}");
    assert!(e.to_string().contains("same camera centre"), "{e}");
    // Photos of different sizes.
    let e = reconstruct(&flat(160, 120), &flat(120, 90), &l, &r, &p).unwrap_err();
    assert!(e.to_string().contains("differ in size"), "{e}");
    // Swapped views.
    let e = reconstruct(&flat(160, 120), &flat(160, 120), &r, &l, &p).unwrap_err();
    assert!(e.to_string().contains("to the left of the first"), "{e}");
    // Cameras looking away from each other.
    let away = PinholeCamera::look_at(
        160,
        120,
        150.0,
        DVec3::new(0.05, -0.75, 0.5),
        DVec3::new(0.05, -2.0, 0.5),
        DVec3::Z,
    );
    let e = reconstruct(&flat(160, 120), &flat(160, 120), &l, &away, &p).unwrap_err();
    assert!(e.to_string().contains("do not overlap"), "{e}");
    // Disparity count.
    let e = reconstruct(&flat(160, 120), &flat(160, 120), &l, &r, &SgmParams { disparities: 100, ..p })
        .unwrap_err();
    assert!(e.to_string().contains("multiple of 8"), "{e}");
}

#[test]
fn views_of_different_places_do_not_overlap() {
    // The same orientation, but the second camera 1.2 m to the right: the table it sees is
    // another part (disparities of ~400 px, far beyond the 64 searched), so nothing matches
    // consistently.
    let dir = common::fixture_dir("no_overlap");
    let scene = common::write_assets(&dir);
    let (eye, target) = (DVec3::new(-0.6, -0.75, 0.5), DVec3::new(-0.6, 0.05, 0.04));
    let l = PinholeCamera::look_at(320, 240, 300.0, eye, target, DVec3::Z);
    let shift = DVec3::new(1.2, 0.0, 0.0);
    let r = PinholeCamera::look_at(320, 240, 300.0, eye + shift, target + shift, DVec3::Z);
    let (a, _) = common::render_view(&dir, &scene, &l, 1);
    let (b, _) = common::render_view(&dir, &scene, &r, 1);
    let e = match reconstruct(&a, &b, &l, &r, &SgmParams { disparities: 64, ..SgmParams::default() }) {
        Ok(rec) => panic!("matched {:.1} % of the left view", rec.coverage * 100.0),
        Err(e) => e,
    };
    println!("{e}");
    assert!(e.to_string().contains("do not overlap"), "{e}");
}

#[test]
fn the_result_does_not_depend_on_the_thread_count() {
    let dir = common::fixture_dir("threads");
    let scene = common::write_assets(&dir);
    let (l, r) = common::cameras(320, 240, 300.0);
    let (a, _) = common::render_view(&dir, &scene, &l, 1);
    let (b, _) = common::render_view(&dir, &scene, &r, 1);
    let p = SgmParams { disparities: 64, ..SgmParams::default() };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| reconstruct(&a, &b, &l, &r, &p).unwrap())
    };
    let (one, three) = (run(1), run(3));
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&one.disparity.disparity), bits(&three.disparity.disparity));
    assert_eq!(bits(&one.disparity.confidence), bits(&three.disparity.confidence));
    assert_eq!(one.points, three.points);
}
