//! Bad input is refused with a reason, and the result does not depend on the thread count.

mod common;

use common::*;
use glam::{DMat3, DVec2, DVec3};
use inlay_register::{register, Model, PointCloud, Pose, RegisterError, RegisterSettings};

const TWO_VIEWS: &[f64] = &[-60.0, 20.0];

fn settings() -> RegisterSettings {
    RegisterSettings { model_samples: 20_000, icp_points: 12_000, ..Default::default() }
}

fn box_scan() -> (Pose, PointCloud) {
    let truth = Pose::new(DMat3::from_rotation_z(0.7), DVec3::new(0.1, -0.2, 0.03));
    let sc = Scan { noise_m: 0.001, outliers: 0.1, table: false, views: TWO_VIEWS, width: 320 };
    (truth, scan(&test_box(), &truth, &sc, 9))
}

fn scaled(m: &Model, s: f64) -> Model {
    Model { positions: m.positions.iter().map(|p| *p * s).collect(), triangles: m.triangles.clone() }
}

#[test]
fn the_box_registers_and_reports_its_fit() {
    let (truth, cloud) = box_scan();
    let r = register(&test_box(), &cloud, &settings()).unwrap();
    let (deg, m) = pose_error(&r.pose, &truth, &box_symmetries());
    println!(
        "box: {deg:.4}° {:.3} mm; rms {:.3} mm, inliers {:.1} %, σ t {:?} mm, σ r {:?}°",
        m * 1e3,
        r.rms_m * 1e3,
        r.inlier_fraction * 100.0,
        r.sigma_translation_mm,
        r.sigma_rotation_deg
    );
    assert!(deg < 0.5 && m < 0.002);
    // 1 mm noise per axis: the point-to-plane RMS is about 1 mm, the pose σ far below it.
    assert!((0.7e-3..1.3e-3).contains(&r.rms_m), "{}", r.rms_m);
    assert!(r.inlier_fraction > 0.8, "{}", r.inlier_fraction);
    let st = r.sigma_translation_mm.unwrap();
    assert!(st.iter().all(|&s| s > 0.0 && s < 0.2), "{st:?}");
    // The covariance is symmetric with a positive diagonal.
    let c = r.covariance.unwrap();
    for i in 0..6 {
        assert!(c[i][i] > 0.0);
        for j in 0..6 {
            assert!((c[i][j] - c[j][i]).abs() <= 1e-12 * (c[i][i] * c[j][j]).sqrt());
        }
    }
}

#[test]
fn too_few_points_are_refused() {
    let (_, cloud) = box_scan();
    let few = PointCloud { points: cloud.points[..50].to_vec(), normals: None, colours: None };
    let e = register(&test_box(), &few, &settings()).unwrap_err();
    println!("{e}");
    assert!(matches!(e, RegisterError::TooFewPoints(_)));
    assert!(e.to_string().contains("too few points: 50 given"), "{e}");
}

#[test]
fn a_model_in_the_wrong_units_is_refused() {
    let (_, cloud) = box_scan();
    // A model in mm read as m: 1000 times too large.
    let e = register(&scaled(&test_box(), 1000.0), &cloud, &settings()).unwrap_err();
    println!("mm as m: {e}");
    assert!(matches!(e, RegisterError::Units(_)), "{e}");
    assert!(e.to_string().contains("(156 m across) does not match the points (0."), "{e}");
    assert!(e.to_string().contains("are --units right?"), "{e}");
    // A model in cm read as m: 100 times too large.
    let e = register(&scaled(&test_box(), 100.0), &cloud, &settings()).unwrap_err();
    println!("cm as m: {e}");
    assert!(e.to_string().contains("are --units right?"), "{e}");
    // A model in m read as mm: 1000 times too small.
    let e = register(&scaled(&test_box(), 0.001), &cloud, &settings()).unwrap_err();
    println!("m as mm: {e}");
    assert!(e.to_string().contains("are --units right?"), "{e}");
    // m read as cm: 100 times too small (1.6 mm across).
    let e = register(&scaled(&test_box(), 0.01), &cloud, &settings()).unwrap_err();
    println!("m as cm: {e}");
    assert!(e.to_string().contains("are --units right?"), "{e}");
}

#[test]
fn points_elsewhere_or_of_another_shape_are_refused() {
    let (_, cloud) = box_scan();
    let s = RegisterSettings { near_xy: Some(DVec2::new(2.0, 2.0)), ..settings() };
    let e = register(&test_box(), &cloud, &s).unwrap_err();
    println!("far --near: {e}");
    assert!(matches!(e, RegisterError::NoOverlap(_)));
    assert!(e.to_string().starts_with("no overlap: only 0 of the"), "{e}");
    // A sphere of 10 cm radius scanned, the box given: no placement explains the points.
    let sphere = uv_sphere(0.1, 48, 24);
    let truth = Pose::new(DMat3::IDENTITY, DVec3::new(0.0, 0.0, 0.1));
    let sc = Scan { noise_m: 0.0, outliers: 0.0, table: false, views: TWO_VIEWS, width: 320 };
    let pts = scan(&sphere, &truth, &sc, 3);
    let e = register(&test_box(), &pts, &settings()).unwrap_err();
    println!("box on a sphere: {e}");
}

#[test]
fn the_result_does_not_depend_on_the_thread_count() {
    let (_, cloud) = box_scan();
    let run = |n: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(n).build().unwrap();
        pool.install(|| register(&test_box(), &cloud, &settings()).unwrap())
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a.pose, b.pose);
    assert_eq!(a.rms_m, b.rms_m);
    assert_eq!(a.inliers, b.inliers);
}

fn uv_sphere(r: f64, nu: u32, nv: u32) -> Model {
    let mut positions = Vec::new();
    for j in 0..=nv {
        let th = std::f64::consts::PI * j as f64 / nv as f64;
        for i in 0..nu {
            let ph = std::f64::consts::TAU * i as f64 / nu as f64;
            positions.push(DVec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()) * r);
        }
    }
    let mut triangles = Vec::new();
    for j in 0..nv {
        for i in 0..nu {
            let a = j * nu + i;
            let b = j * nu + (i + 1) % nu;
            let c = a + nu;
            let d = b + nu;
            triangles.push([a, c, d]);
            triangles.push([a, d, b]);
        }
    }
    Model { positions, triangles }
}

#[test]
fn point_clouds_round_trip_through_ply() {
    let (_, cloud) = box_scan();
    let dir = std::env::temp_dir().join(format!("inlay_register_ply_{}", std::process::id()));
    let path = dir.join("points.ply");
    inlay_io::write_point_cloud(&path, &cloud, "").unwrap();
    let back = inlay_io::read_point_cloud(&path).unwrap();
    assert_eq!(back.points.len(), cloud.points.len());
    let n = back.normals.as_ref().unwrap();
    for (i, p) in back.points.iter().enumerate() {
        assert!((*p - cloud.points[i]).length() < 1e-6);
        assert!((n[i] - cloud.normals.as_ref().unwrap()[i]).length() < 1e-6);
    }
    // An ASCII cloud with colours and without normals; a truncated one is refused.
    let ascii = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n0 0 0 255 0 0\n1 2 3 0 255 0\n";
    std::fs::write(dir.join("a.ply"), ascii).unwrap();
    let a = inlay_io::read_point_cloud(&dir.join("a.ply")).unwrap();
    assert_eq!(a.points, vec![DVec3::ZERO, DVec3::new(1.0, 2.0, 3.0)]);
    assert!(a.normals.is_none());
    std::fs::write(dir.join("t.ply"), ascii.replace("vertex 2", "vertex 3")).unwrap();
    let e = inlay_io::read_point_cloud(&dir.join("t.ply")).unwrap_err();
    println!("{e}");
    std::fs::remove_dir_all(&dir).ok();
}
