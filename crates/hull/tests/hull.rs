//! Known-answer tests of the visual hull: a sphere (analytic silhouettes, the exact hull by
//! dense sampling of the intersection of its 8 cones) and the Stanford bunny (shared data;
//! skipped with a reason when absent) seen by 8 cameras; masks from clean plates over a
//! textured ground; bad input.

use std::time::Instant;

use inlay_core::glam::{DVec2, DVec3};
use inlay_core::{Image, PinholeCamera};
use inlay_hull::mask::mask_from_clean_plate;
use inlay_hull::report::{compare, rasterize};
use inlay_hull::{visual_hull, CleanPlateParams, HullError, HullMesh, HullParams, Mask, View};

const W: u32 = 320;
const H: u32 = 240;
const FX: f64 = 400.0;

/// 8 cameras around the target, alternately low and high.
fn ring(target: DVec3, radius: f64) -> Vec<PinholeCamera> {
    (0..8)
        .map(|k| {
            let a = k as f64 * std::f64::consts::FRAC_PI_4 + 0.2;
            let z = if k % 2 == 0 { 0.8 } else { 1.7 };
            let eye = DVec3::new(radius * a.cos(), radius * a.sin(), z);
            PinholeCamera::look_at(W, H, FX, eye, target, DVec3::Z)
        })
        .collect()
}

/// The pixels whose centre's ray meets the sphere.
fn sphere_mask(cam: &PinholeCamera, c: DVec3, r: f64) -> Mask {
    let o = cam.center_world();
    let (w, h) = (cam.width as usize, cam.height as usize);
    let inside = (0..w * h)
        .map(|i| {
            let d = cam.ray_direction_world(DVec2::new((i % w) as f64, (i / w) as f64));
            let t = (c - o).dot(d);
            t > 0.0 && (o + d * t).distance(c) <= r
        })
        .collect();
    Mask { width: w, height: h, inside }
}

fn views(cams: &[PinholeCamera], masks: Vec<Mask>) -> Vec<View> {
    cams.iter()
        .zip(masks)
        .enumerate()
        .map(|(i, (c, m))| View { name: format!("view{i}"), camera: c.clone(), mask: m })
        .collect()
}

/// Generalised winding number of `p` with respect to the mesh (Van Oosterom & Strackee's
/// solid angle): about 1 inside a closed outward mesh, 0 outside.
fn winding(mesh: &HullMesh, p: DVec3) -> f64 {
    let mut sum = 0.0;
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| DVec3::from_array(mesh.positions[i as usize]) - p);
        let (la, lb, lc) = (a.length(), b.length(), c.length());
        let num = a.dot(b.cross(c));
        let den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
        sum += 2.0 * num.atan2(den);
    }
    sum / (4.0 * std::f64::consts::PI)
}

fn point_triangle_distance(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> f64 {
    // Closest point by the region tests of Ericson, "Real-Time Collision Detection" §5.1.5.
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return p.distance(a);
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return p.distance(b);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return p.distance(a + ab * (d1 / (d1 - d3)));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return p.distance(c);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return p.distance(a + ac * (d2 / (d2 - d6)));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        return p.distance(b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6))));
    }
    let denom = 1.0 / (va + vb + vc);
    p.distance(a + ab * (vb * denom) + ac * (vc * denom))
}

/// How far outside the hull each sample lies (0 inside); the largest.
fn worst_outside(mesh: &HullMesh, samples: &[DVec3]) -> f64 {
    use rayon::prelude::*;
    samples
        .par_iter()
        .map(|&p| {
            if winding(mesh, p) > 0.5 {
                return 0.0;
            }
            mesh.triangles
                .iter()
                .map(|t| {
                    let [a, b, c] = t.map(|i| DVec3::from_array(mesh.positions[i as usize]));
                    point_triangle_distance(p, a, b, c)
                })
                .fold(f64::INFINITY, f64::min)
        })
        .reduce(|| 0.0, f64::max)
}

/// The volume of the points of `bx` that `inside` accepts, on a `n`-a-side lattice of cell centres.
fn sampled_volume(bx: &inlay_hull::Aabb, n: usize, inside: &(dyn Fn(DVec3) -> bool + Sync)) -> f64 {
    use rayon::prelude::*;
    let (lo, hi) = (bx.lo(), bx.hi());
    let step = (hi - lo) / n as f64;
    let count: usize = (0..n * n)
        .into_par_iter()
        .map(|ij| {
            let (i, j) = (ij % n, ij / n);
            (0..n)
                .filter(|&k| inside(lo + step * DVec3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5)))
                .count()
        })
        .sum();
    count as f64 * step.x * step.y * step.z
}

fn fibonacci_sphere(n: usize) -> Vec<DVec3> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let a = golden * i as f64;
            DVec3::new(r * a.cos(), r * a.sin(), z)
        })
        .collect()
}

#[test]
fn sphere_from_8_views_matches_the_exact_hull() {
    let t0 = Instant::now();
    let (c, r) = (DVec3::new(0.05, -0.03, 0.35), 0.3);
    let cams = ring(DVec3::new(0.0, 0.0, 0.35), 2.4);
    let masks: Vec<Mask> = cams.iter().map(|cam| sphere_mask(cam, c, r)).collect();
    let vs = views(&cams, masks);
    let hull = visual_hull(&vs, &HullParams { resolution: 96, bounds: None }).unwrap();
    let mesh = &hull.mesh;
    assert!(mesh.is_closed(), "the hull mesh is not closed");
    // The exact visual hull of the sphere: the points inside all 8 circular cones.
    let cones: Vec<(DVec3, DVec3, f64)> = cams
        .iter()
        .map(|cam| {
            let o = cam.center_world();
            ((o), (c - o).normalize(), (r / (c - o).length()).asin().cos())
        })
        .collect();
    let in_cones = |p: DVec3| cones.iter().all(|(o, axis, cos)| (p - *o).normalize().dot(*axis) >= *cos);
    let exact = sampled_volume(&hull.start_box, 200, &in_cones);
    let v = mesh.volume();
    let rel = (v - exact).abs() / exact;
    let sphere_v = 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    println!(
        "sphere: hull volume {v:.6} m³, exact hull {exact:.6} m³ ({:.2} %), sphere {sphere_v:.6} m³",
        rel * 100.0
    );
    assert!(rel < 0.05, "volume {v} vs exact hull {exact}");
    assert!(v > sphere_v, "the hull is smaller than the sphere");
    // Contains the sphere: every surface sample inside, or within a pixel at its depth.
    let samples: Vec<DVec3> = fibonacci_sphere(400).into_iter().map(|d| c + d * r).collect();
    let worst = worst_outside(mesh, &samples);
    let px_m = 2.4 / FX;
    println!("sphere: worst surface sample outside the hull {:.5} m ({:.2} px)", worst, worst / px_m);
    assert!(worst < px_m, "a sphere point lies {worst} m outside the hull");
    // Reprojection.
    let mut worst_contour: f64 = 0.0;
    for v in &vs {
        let rep = compare(&v.name, &v.mask, &rasterize(mesh, &v.camera));
        worst_contour = worst_contour.max(rep.contour_mean_px);
        assert!(rep.contour_mean_px < 1.0 && rep.iou > 0.97, "{rep:?}");
    }
    println!(
        "sphere: worst mean contour distance {worst_contour:.3} px; {:.2} s",
        t0.elapsed().as_secs_f64()
    );
    // The box the cones give contains the sphere.
    let b = hull.start_box;
    assert!(hull.box_from_cones && (0..3).all(|a| b.min[a] <= c[a] - r && b.max[a] >= c[a] + r), "{b:?}");
    // Written and read back as a PLY with normals.
    let dir = std::env::temp_dir().join(format!("inlay_hull_sphere_{}", std::process::id()));
    let path = dir.join("hull.ply");
    mesh.write_ply(&path).unwrap();
    let back = inlay_io::load_mesh(&path).unwrap().meshes;
    assert_eq!(back[0].positions.len(), mesh.positions.len());
    assert_eq!(back[0].indices.len(), mesh.triangles.len());
    assert!(back[0].normals.as_ref().is_some_and(|n| n.len() == mesh.positions.len()));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The bunny (`bun_zipper_res2.ply`, y up in metres) turned Z-up, scaled 3×, on the ground.
fn bunny() -> Option<Vec<[DVec3; 3]>> {
    let path = inlay_testkit::shared::find_or_skip("data/meshes/stanford_bunny/bun_zipper_res2.ply")?;
    let m = inlay_io::load_mesh(&path).unwrap().meshes.remove(0);
    let p: Vec<DVec3> =
        m.positions.iter().map(|v| DVec3::new(v[0] as f64, -(v[2] as f64), v[1] as f64) * 3.0).collect();
    let lo = p.iter().fold(DVec3::splat(f64::INFINITY), |a, b| a.min(*b));
    let hi = p.iter().fold(DVec3::splat(f64::NEG_INFINITY), |a, b| a.max(*b));
    let shift = DVec3::new(-(lo.x + hi.x) / 2.0, -(lo.y + hi.y) / 2.0, -lo.z);
    Some(m.indices.iter().map(|t| t.map(|i| p[i as usize] + shift)).collect())
}

#[test]
fn bunny_from_8_views_contains_the_bunny() {
    let Some(tris) = bunny() else { return };
    let t0 = Instant::now();
    let positions: Vec<[f64; 3]> = tris.iter().flatten().map(|p| p.to_array()).collect();
    let triangles: Vec<[u32; 3]> = (0..tris.len() as u32).map(|i| [3 * i, 3 * i + 1, 3 * i + 2]).collect();
    let truth = HullMesh::new(positions, triangles);
    let cams = ring(DVec3::new(0.0, 0.0, 0.22), 1.6);
    let masks: Vec<Mask> = cams.iter().map(|cam| rasterize(&truth, cam)).collect();
    let vs = views(&cams, masks);
    let hull = visual_hull(&vs, &HullParams { resolution: 96, bounds: None }).unwrap();
    let mesh = &hull.mesh;
    assert!(mesh.is_closed(), "not closed: {:?}", mesh.edge_defects());
    // The exact hull of these silhouettes: points whose nearest pixel is inside every mask.
    let in_masks = |p: DVec3| {
        vs.iter().all(|v| match v.camera.project(p) {
            Some(q) => v.mask.at(q.x.round() as i64, q.y.round() as i64),
            None => false,
        })
    };
    let exact = sampled_volume(&hull.start_box, 200, &in_masks);
    let v = mesh.volume();
    let rel = (v - exact).abs() / exact;
    println!("bunny: hull volume {v:.6} m³, exact hull of the masks {exact:.6} m³ ({:.2} %)", rel * 100.0);
    assert!(rel < 0.05);
    let samples: Vec<DVec3> =
        tris.iter().step_by(tris.len() / 500).map(|t| (t[0] + t[1] + t[2]) / 3.0).collect();
    let worst = worst_outside(mesh, &samples);
    let px_m = 1.8 / FX;
    println!("bunny: worst surface sample outside the hull {worst:.5} m ({:.2} px)", worst / px_m);
    assert!(worst < px_m, "a bunny point lies {worst} m outside the hull");
    let mut worst_contour: f64 = 0.0;
    for v in &vs {
        let rep = compare(&v.name, &v.mask, &rasterize(mesh, &v.camera));
        worst_contour = worst_contour.max(rep.contour_mean_px);
        assert!(rep.contour_mean_px < 1.0 && rep.iou > 0.95, "{rep:?}");
    }
    println!("bunny: worst mean contour distance {worst_contour:.3} px; {:.2} s", t0.elapsed().as_secs_f64());
}

/// A deterministic noise in [−a, a].
fn noise(i: usize, seed: u64, a: f64) -> f64 {
    let mut x = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ seed.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x ^= x >> 31;
    x = x.wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^= x >> 29;
    ((x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) * a
}

/// A photo of a textured ground (a checker of two woods and a printed grid), with or without
/// a shaded sphere standing on it; camera noise of ±3 levels.
fn photo(cam: &PinholeCamera, sphere: Option<(DVec3, f64)>, seed: u64) -> Image<[u8; 3]> {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let o = cam.center_world();
    let data = (0..w * h)
        .map(|i| {
            let d = cam.ray_direction_world(DVec2::new((i % w) as f64, (i / w) as f64));
            let mut colour = if d.z < -1e-6 {
                let p = o + d * (-o.z / d.z);
                let (u, v) = ((p.x / 0.08).floor() as i64, (p.y / 0.08).floor() as i64);
                let base = if (u + v) % 2 == 0 { [170.0, 120.0, 70.0] } else { [90.0, 60.0, 40.0] };
                let line = (p.x / 0.02).fract().abs() < 0.08;
                if line {
                    [60.0, 60.0, 60.0]
                } else {
                    base
                }
            } else {
                [180.0, 200.0, 230.0]
            };
            if let Some((c, r)) = sphere {
                let t = (c - o).dot(d);
                let q = o + d * t;
                if t > 0.0 && q.distance(c) <= r {
                    let back = (r * r - q.distance_squared(c)).sqrt();
                    let n = (o + d * (t - back) - c) / r;
                    let shade = 0.35 + 0.65 * n.dot(DVec3::new(0.3, -0.4, 0.86).normalize()).max(0.0);
                    colour = [60.0 * shade + 20.0, 150.0 * shade + 20.0, 210.0 * shade + 20.0];
                }
            }
            colour.map(|v| (v + noise(i, seed, 3.0)).round().clamp(0.0, 255.0) as u8)
        })
        .collect();
    Image::from_vec(w, h, data).unwrap()
}

#[test]
fn masks_from_clean_plates_recover_the_silhouette() {
    let (c, r) = (DVec3::new(0.0, 0.0, 0.25), 0.25);
    let cams = ring(DVec3::new(0.0, 0.0, 0.25), 2.0);
    let mut worst: f64 = 0.0;
    for (k, cam) in cams.iter().enumerate().take(4) {
        let shot = photo(cam, Some((c, r)), 2 * k as u64);
        let plate = photo(cam, None, 2 * k as u64 + 1);
        let m = mask_from_clean_plate(&shot, &plate, &CleanPlateParams::default());
        let truth = sphere_mask(cam, c, r);
        let rep = compare("view", &truth, &m);
        println!(
            "clean plate view {k}: IoU {:.4}, mean outline distance {:.3} px, max {:.2} px",
            rep.iou, rep.contour_mean_px, rep.contour_max_px
        );
        worst = worst.max(rep.contour_mean_px);
        assert!(rep.iou > 0.97 && rep.contour_mean_px < 1.0 && rep.contour_max_px < 3.0, "{rep:?}");
    }
    // Without the clean-up, the noise and the object's ground-coloured pixels would show.
    let shot = photo(&cams[0], Some((c, r)), 0);
    let plate = photo(&cams[0], None, 1);
    let raw = mask_from_clean_plate(
        &shot,
        &plate,
        &CleanPlateParams { threshold: 5.0, open_px: 0.0, close_px: 0.0, keep_fraction: 0.0 },
    );
    let rep = compare("raw", &sphere_mask(&cams[0], c, r), &raw);
    assert!(rep.iou < 0.9, "the raw difference at a low threshold should be noisy: {rep:?}");
    let _ = worst;
}

#[test]
fn bad_input_is_refused_naming_the_view() {
    let (c, r) = (DVec3::new(0.0, 0.0, 0.35), 0.3);
    let cams = ring(DVec3::new(0.0, 0.0, 0.35), 2.4);
    let masks: Vec<Mask> = cams.iter().map(|cam| sphere_mask(cam, c, r)).collect();
    let p = HullParams { resolution: 32, bounds: None };
    // Fewer than 2 views.
    let one = views(&cams[..1], masks[..1].to_vec());
    assert!(matches!(visual_hull(&one, &p), Err(HullError::TooFewViews(1))));
    // An empty mask.
    let mut vs = views(&cams, masks.clone());
    vs[3].mask.inside.iter_mut().for_each(|b| *b = false);
    let e = visual_hull(&vs, &p).unwrap_err().to_string();
    assert!(e.contains("view3") && e.contains("empty"), "{e}");
    // A mask of the wrong size.
    let mut vs = views(&cams, masks.clone());
    vs[5].mask = Mask { width: 100, height: 80, inside: vec![true; 8000] };
    let e = visual_hull(&vs, &p).unwrap_err().to_string();
    assert!(e.contains("view5") && e.contains("100x80") && e.contains("320x240"), "{e}");
    // Cones that do not meet: two cameras back to back, each seeing a sphere in front of it.
    let apart: Vec<PinholeCamera> = [-1.0, 1.0]
        .iter()
        .map(|&y| {
            PinholeCamera::look_at(W, H, FX, DVec3::new(0.0, y, 0.5), DVec3::new(0.0, 3.0 * y, 0.4), DVec3::Z)
        })
        .collect();
    let apart_masks: Vec<Mask> = [-1.0, 1.0]
        .iter()
        .zip(&apart)
        .map(|(&y, cam)| sphere_mask(cam, DVec3::new(0.0, 3.0 * y, 0.4), 0.3))
        .collect();
    let e = visual_hull(&views(&apart, apart_masks.clone()), &p).unwrap_err();
    assert!(matches!(e, HullError::NoIntersection(_)), "{e}");
    // The same with a given box.
    let bx = inlay_hull::Aabb::new([-4.0, -4.0, 0.0], [4.0, 4.0, 2.0]).unwrap();
    let e = visual_hull(&views(&apart, apart_masks), &HullParams { bounds: Some(bx), ..p }).unwrap_err();
    assert!(matches!(e, HullError::NoIntersection(_)), "{e}");
    println!("{e}");
    // Two views from one place looking a little up do not bound a volume.
    let up = PinholeCamera::look_at(W, H, FX, DVec3::new(0.0, 1.0, 0.5), DVec3::new(0.0, 3.0, 0.7), DVec3::Z);
    let up_mask = sphere_mask(&up, DVec3::new(0.0, 3.0, 0.7), 0.3);
    let e = visual_hull(&views(&[up.clone(), up], vec![up_mask.clone(), up_mask]), &p).unwrap_err();
    assert!(matches!(e, HullError::Unbounded), "{e}");
}

/// The pixels whose centre's ray (through the lens's distortion) meets the sphere.
fn distorted_sphere_mask(cam: &PinholeCamera, c: DVec3, r: f64) -> Mask {
    let o = cam.center_world();
    let (w, h) = (cam.width as usize, cam.height as usize);
    let inside = (0..w * h)
        .map(|i| {
            let px = DVec2::new((i % w) as f64, (i / w) as f64);
            let n = cam.dist.undistort(cam.normalized_from_pixel(px)).expect("invertible lens");
            let d = cam.world_from_camera_dir(DVec3::new(n.x, n.y, 1.0)).normalize();
            let t = (c - o).dot(d);
            t > 0.0 && (o + d * t).distance(c) <= r
        })
        .collect();
    Mask { width: w, height: h, inside }
}

#[test]
fn a_distorting_lens_gives_the_same_hull_and_any_thread_count_the_same_mesh() {
    let (c, r) = (DVec3::new(0.0, 0.04, 0.3), 0.28);
    let cams: Vec<PinholeCamera> = ring(DVec3::new(0.0, 0.0, 0.3), 2.2)
        .into_iter()
        .map(|mut cam| {
            cam.dist = inlay_core::Distortion([-0.12, 0.03, 0.0005, -0.0003, 0.0]);
            cam
        })
        .collect();
    let masks: Vec<Mask> = cams.iter().map(|cam| distorted_sphere_mask(cam, c, r)).collect();
    let vs = views(&cams, masks);
    let params = HullParams { resolution: 64, bounds: None };
    let hull = visual_hull(&vs, &params).unwrap();
    assert!(hull.mesh.is_closed(), "{:?}", hull.mesh.edge_defects());
    let cones: Vec<(DVec3, DVec3, f64)> = cams
        .iter()
        .map(|cam| {
            let o = cam.center_world();
            (o, (c - o).normalize(), (r / (c - o).length()).asin().cos())
        })
        .collect();
    let in_cones = |p: DVec3| cones.iter().all(|(o, axis, cos)| (p - *o).normalize().dot(*axis) >= *cos);
    let exact = sampled_volume(&hull.start_box, 160, &in_cones);
    let v = hull.mesh.volume();
    println!(
        "distorted lens: hull volume {v:.6} m³, exact {exact:.6} m³ ({:.2} %)",
        (v - exact).abs() / exact * 100.0
    );
    assert!((v - exact).abs() / exact < 0.05);
    for v in &vs {
        let rep = compare(&v.name, &v.mask, &rasterize(&hull.mesh, &v.camera));
        assert!(rep.contour_mean_px < 1.0, "{rep:?}");
    }
    // One thread gives the same mesh, bit for bit.
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let single = pool.install(|| visual_hull(&vs, &params).unwrap());
    assert_eq!(single.mesh.positions, hull.mesh.positions);
    assert_eq!(single.mesh.triangles, hull.mesh.triangles);
}
