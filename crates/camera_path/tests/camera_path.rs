//! Known-answer tests of camera paths, PnP and the jitter report (seeded, deterministic).

use std::path::Path;

use inlay_calibrate::Chessboard;
use inlay_camera_path::{
    path_report, solve_pnp, CameraPath, CameraPathError, FramePose, Interpolation, Intrinsics, KeyFrame,
    PnpError, PnpInit,
};
use inlay_core::glam::{DMat3, DQuat, DVec2, DVec3};
use inlay_core::rng::Pcg32;
use inlay_core::{Distortion, PinholeCamera};

fn intrinsics() -> Intrinsics {
    Intrinsics {
        width: 640,
        height: 480,
        k: [[800.0, 0.0, 322.5], [0.0, 790.0, 241.0], [0.0, 0.0, 1.0]],
        dist: Distortion([-0.25, 0.08, 0.0008, -0.0005, 0.01]),
    }
}

/// The camera on a circle of radius `radius` at height `height` around the origin at angle
/// `theta`, looking at the origin.
fn circle_camera(theta: f64, radius: f64, height: f64) -> PinholeCamera {
    let eye = DVec3::new(radius * theta.cos(), radius * theta.sin(), height);
    PinholeCamera::look_at(640, 480, 800.0, eye, DVec3::ZERO, DVec3::Z)
}

fn rotation_angle_deg(a: DMat3, b: DMat3) -> f64 {
    let c = ((a.transpose() * b).to_cols_array()[0]
        + (a.transpose() * b).y_axis.y
        + (a.transpose() * b).z_axis.z
        - 1.0)
        / 2.0;
    c.clamp(-1.0, 1.0).acos().to_degrees()
}

#[test]
fn interpolated_cameras_reproduce_a_circular_path() {
    let (radius, height) = (3.0, 1.5);
    let frames_per_turn = 96.0;
    let angle = |f: f64| std::f64::consts::TAU * f / frames_per_turn;
    for key_step in [2i64, 4, 8] {
        let keys: Vec<KeyFrame> = (0..=96 / key_step)
            .map(|k| {
                let f = k * key_step;
                let c = circle_camera(angle(f as f64), radius, height);
                KeyFrame::new(f, c.camera_from_world_rotation(), c.camera_from_world_translation())
            })
            .collect();
        let path = CameraPath::new(Intrinsics::of(&circle_camera(0.0, radius, height)), keys).expect("path");
        // Linear centres on a circle fall inside the arc by at most the sagitta r(1 − cos(Δθ/2));
        // the rotations of a camera circling about Z form a one-parameter subgroup, which slerp
        // reproduces exactly.
        let dtheta = angle(key_step as f64);
        let sagitta = radius * (1.0 - (dtheta / 2.0).cos());
        let (mut worst_pos, mut worst_rot) = (0.0f64, 0.0f64);
        for i in 0..=96 * 4 {
            let f = i as f64 / 4.0;
            let truth = circle_camera(angle(f), radius, height);
            let cam = path.camera_at(f);
            worst_pos = worst_pos.max((cam.center_world() - truth.center_world()).length());
            worst_rot = worst_rot.max(rotation_angle_deg(
                cam.camera_from_world_rotation(),
                truth.camera_from_world_rotation(),
            ));
        }
        println!(
            "circle, key every {key_step} frames: max centre error {:.3} mm (sagitta {:.3} mm), max rotation error {worst_rot:.2e}°",
            worst_pos * 1e3,
            sagitta * 1e3
        );
        assert!(worst_pos <= sagitta + 1e-9, "centre error {worst_pos} > sagitta {sagitta}");
        assert!(worst_rot < 1e-5, "rotation error {worst_rot}°");
        // The Catmull–Rom centre curve follows the circle more closely inside the key range
        // (its error is O(Δθ³) against the sagitta's O(Δθ²)).
        let spline = path.clone().with_interpolation(Interpolation::CatmullRom);
        let error_at = |f: f64| {
            (spline.camera_at(f).center_world() - circle_camera(angle(f), radius, height).center_world())
                .length()
        };
        let worst_spline = (0..=96 * 4).map(|i| error_at(i as f64 / 4.0)).fold(0.0f64, f64::max);
        // The first and last intervals use one-sided tangents and are left out.
        let interior =
            (4 * key_step..=4 * (96 - key_step)).map(|i| error_at(i as f64 / 4.0)).fold(0.0f64, f64::max);
        println!(
            "  Catmull–Rom: max centre error {:.3} mm (interior {:.4} mm)",
            worst_spline * 1e3,
            interior * 1e3
        );
        assert!(interior < 0.1 * sagitta, "Catmull–Rom interior error {interior}");
    }
    // At key frames the path is exact, and beyond the ends it holds.
    let keys = vec![
        KeyFrame::new(
            10,
            circle_camera(0.0, 3.0, 1.5).camera_from_world_rotation(),
            circle_camera(0.0, 3.0, 1.5).camera_from_world_translation(),
        ),
        KeyFrame::new(
            20,
            circle_camera(0.5, 3.0, 1.5).camera_from_world_rotation(),
            circle_camera(0.5, 3.0, 1.5).camera_from_world_translation(),
        ),
    ];
    let path = CameraPath::new(intrinsics(), keys.clone()).expect("path");
    assert_eq!(path.camera_at(5.0).t, keys[0].t);
    assert_eq!(path.camera_at(25.0).t, keys[1].t);
    let mid = path.camera_at(20.0);
    assert!((DVec3::from_array(mid.t) - DVec3::from_array(keys[1].t)).length() < 1e-12);
}

#[test]
fn camera_path_file_round_trips_and_rejects_bad_input() {
    let c = circle_camera(0.3, 3.0, 1.5);
    let path = CameraPath::new(
        intrinsics(),
        vec![
            KeyFrame::new(5, c.camera_from_world_rotation(), c.camera_from_world_translation()),
            KeyFrame::new(1, DMat3::from_rotation_x(std::f64::consts::PI), DVec3::new(0.0, 0.0, 3.0)),
        ],
    )
    .expect("path");
    assert_eq!(path.keyframes[0].frame, 1); // sorted
    let dir = std::env::temp_dir().join(format!("inlay_camera_path_{}", std::process::id()));
    let file = dir.join("path.json");
    path.write(&file).expect("write");
    let back = CameraPath::read(&file).expect("read");
    let _ = std::fs::remove_dir_all(&dir);
    // serde_json's default float parsing may differ from the written value by one ulp.
    assert_eq!(back.intrinsics, path.intrinsics);
    for (a, b) in back.keyframes.iter().zip(&path.keyframes) {
        assert_eq!(a.frame, b.frame);
        let close =
            |x: &[f64], y: &[f64]| x.iter().zip(y).all(|(p, q)| (p - q).abs() <= 1e-15 * p.abs().max(1.0));
        assert!(close(a.r.as_flattened(), b.r.as_flattened()) && close(&a.t, &b.t));
    }
    // Bad inputs are typed errors naming the file.
    let src = Path::new("bad.json");
    let dup = r#"{"intrinsics": {"width": 640, "height": 480, "K": [[600,0,320],[0,600,240],[0,0,1]]},
                  "keyframes": [{"frame": 1, "R": [[1,0,0],[0,1,0],[0,0,1]], "t": [0,0,1]},
                                {"frame": 1, "R": [[1,0,0],[0,1,0],[0,0,1]], "t": [0,0,2]}]}"#;
    let e = CameraPath::from_json(dup, src).expect_err("duplicate");
    assert!(matches!(e, CameraPathError::File { .. }) && e.to_string().contains("appears twice"), "{e}");
    let scaled = dup.replacen(r#""frame": 1, "R": [[1,0,0]"#, r#""frame": 2, "R": [[2,0,0]"#, 1);
    let e = CameraPath::from_json(&scaled, src).expect_err("not a rotation");
    assert!(e.to_string().contains("not a rotation"), "{e}");
    assert!(CameraPath::from_json("{", src).is_err());
    assert!(matches!(CameraPath::new(intrinsics(), vec![]), Err(CameraPathError::Empty)));
}

/// A random camera looking at the board's centre from `range` metres, tilted up to 45°.
fn random_board_camera(rng: &mut Pcg32, board_centre: DVec3, range: (f64, f64)) -> (DMat3, DVec3) {
    let dist = range.0 + (range.1 - range.0) * rng.next_f64();
    let tilt = (45.0f64 * rng.next_f64()).to_radians();
    let azimuth = std::f64::consts::TAU * rng.next_f64();
    let dir = DVec3::new(tilt.sin() * azimuth.cos(), tilt.sin() * azimuth.sin(), tilt.cos());
    let eye = board_centre + dir * dist;
    // Aim near the centre, with a random roll.
    let aim = board_centre + DVec3::new(rng.next_f64() - 0.5, rng.next_f64() - 0.5, 0.0) * 0.03;
    let roll = (rng.next_f64() - 0.5) * 1.0;
    let up = DVec3::new(roll.sin(), roll.cos(), 0.3).normalize();
    let cam = PinholeCamera::look_at(640, 480, 800.0, eye, aim, up);
    (cam.camera_from_world_rotation(), cam.camera_from_world_translation())
}

fn noisy_projection(
    intr: &Intrinsics,
    r: DMat3,
    t: DVec3,
    world: &[DVec3],
    sigma: f64,
    rng: &mut Pcg32,
) -> Vec<DVec2> {
    let cam = intr.camera(r, t);
    world
        .iter()
        .map(|p| {
            cam.project(*p).expect("in front") + DVec2::new(rng.next_gaussian(), rng.next_gaussian()) * sigma
        })
        .collect()
}

#[test]
fn pnp_recovers_chessboard_poses_within_a_tenth_of_a_degree_and_a_millimetre() {
    // A 9 × 6 board of 40 mm squares (A3) seen from 0.45–0.6 m, tilted up to 45°, with every
    // corner inside the 640 × 480 frame (the board spans roughly half the image or more).
    // Farther away the error is limited by the 0.1 px noise itself, not by the solver: see
    // `pnp_accuracy_study` (ignored) for the numbers per distance.
    let board = Chessboard { cols: 9, rows: 6, square: 0.04 };
    let world = board.world_points();
    let centre = world.iter().copied().sum::<DVec3>() / world.len() as f64;
    let intr = intrinsics();
    for noise in [0.0, 0.1] {
        let mut rng = Pcg32::new(2026, 6);
        let (mut worst_deg, mut worst_mm, mut worst_centre_mm, mut worst_rms) =
            (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        let mut used = 0;
        for _ in 0..60 {
            let (r, t) = random_board_camera(&mut rng, centre, (0.45, 0.6));
            let pixels = noisy_projection(&intr, r, t, &world, noise, &mut rng);
            let inside = pixels.iter().all(|p| p.x >= 0.0 && p.y >= 0.0 && p.x <= 639.0 && p.y <= 479.0);
            if !inside {
                continue;
            }
            used += 1;
            let sol = solve_pnp(&world, &pixels, &intr).expect("pnp");
            assert_eq!(sol.init, PnpInit::Homography);
            let deg = rotation_angle_deg(sol.r, r);
            let mm = (sol.t - t).length() * 1e3;
            let centre_mm = ((-(sol.r.transpose() * sol.t)) - (-(r.transpose() * t))).length() * 1e3;
            worst_deg = worst_deg.max(deg);
            worst_mm = worst_mm.max(mm);
            worst_centre_mm = worst_centre_mm.max(centre_mm);
            worst_rms = worst_rms.max(sol.rms_px);
        }
        println!(
            "PnP chessboard 9x6 x 40 mm at 0.45-0.6 m, {used} frames, {noise} px noise: worst rotation {worst_deg:.4}°, \
             worst |Δt| {worst_mm:.3} mm, worst camera centre {worst_centre_mm:.3} mm, worst RMS {worst_rms:.3} px"
        );
        assert!(used >= 30, "only {used} frames had the board in view");
        if noise == 0.0 {
            assert!(worst_deg < 1e-6 && worst_mm < 1e-6 && worst_rms < 1e-6);
        } else {
            assert!(worst_deg < 0.1 && worst_mm < 1.0 && worst_centre_mm < 1.0);
            assert!(worst_rms < 0.16);
        }
    }
}

#[test]
fn pnp_handles_a_planar_target_in_any_plane() {
    // The board moved off Z = 0 by a rigid transform: the plane is found from the points.
    let board = Chessboard { cols: 9, rows: 6, square: 0.04 };
    let placement = DMat3::from_euler(inlay_core::glam::EulerRot::ZYX, 0.7, -0.4, 0.9);
    let offset = DVec3::new(0.3, -0.2, 0.5);
    let world: Vec<DVec3> = board.world_points().iter().map(|p| placement * *p + offset).collect();
    let centre = world.iter().copied().sum::<DVec3>() / world.len() as f64;
    let intr = intrinsics();
    let mut rng = Pcg32::new(31, 2);
    // A camera 0.55 m from the moved board, off its normal by ~25°.
    let normal = placement * DVec3::Z;
    let eye = centre + (normal + placement * DVec3::X * 0.45).normalize() * 0.55;
    let cam = PinholeCamera::look_at(640, 480, 800.0, eye, centre, placement * DVec3::Y);
    let (r, t) = (cam.camera_from_world_rotation(), cam.camera_from_world_translation());
    let pixels = noisy_projection(&intr, r, t, &world, 0.0, &mut rng);
    let sol = solve_pnp(&world, &pixels, &intr).expect("pnp");
    assert_eq!(sol.init, PnpInit::Homography);
    assert!(rotation_angle_deg(sol.r, r) < 1e-6 && (sol.t - t).length() < 1e-9, "{sol:?}");
}

#[test]
fn pnp_handles_non_planar_points_through_the_dlt() {
    let intr = intrinsics();
    let mut rng = Pcg32::new(77, 1);
    let world: Vec<DVec3> = (0..30)
        .map(|_| DVec3::new(rng.next_f64() - 0.5, rng.next_f64() - 0.5, rng.next_f64()) * 0.3)
        .collect();
    let (mut worst_deg, mut worst_mm) = (0.0f64, 0.0f64);
    for _ in 0..20 {
        let (r, t) = random_board_camera(&mut rng, DVec3::new(0.0, 0.0, 0.15), (0.35, 0.8));
        let t = t + r * DVec3::ZERO; // the points span ±0.15 m: keep them in view
        let pixels = noisy_projection(&intr, r, t, &world, 0.1, &mut rng);
        let sol = solve_pnp(&world, &pixels, &intr).expect("pnp");
        assert_eq!(sol.init, PnpInit::Dlt);
        worst_deg = worst_deg.max(rotation_angle_deg(sol.r, r));
        worst_mm = worst_mm.max((sol.t - t).length() * 1e3);
    }
    println!(
        "PnP non-planar (DLT init), 20 frames: worst rotation {worst_deg:.4}°, worst |Δt| {worst_mm:.3} mm"
    );
    assert!(worst_deg < 0.1 && worst_mm < 1.0);
}

#[test]
fn pnp_rejects_bad_input_with_typed_errors() {
    let intr = intrinsics();
    let w3 = [DVec3::ZERO, DVec3::X, DVec3::Y];
    let p3 = [DVec2::ZERO; 3];
    assert_eq!(
        solve_pnp(&w3, &p3, &intr),
        Err(PnpError::TooFewPoints { found: 3, needed: 4, kind: "planar" })
    );
    assert!(matches!(solve_pnp(&w3, &p3[..2], &intr), Err(PnpError::LengthMismatch { world: 3, pixels: 2 })));
    // Collinear world points (along a board row).
    let line: Vec<DVec3> = (0..9).map(|i| DVec3::new(0.025 * i as f64, 0.0, 0.0)).collect();
    let px: Vec<DVec2> = (0..9).map(|i| DVec2::new(100.0 + 20.0 * i as f64, 200.0)).collect();
    assert!(matches!(solve_pnp(&line, &px, &intr), Err(PnpError::Collinear { .. })));
    // Coincident points.
    let same = vec![DVec3::ONE; 6];
    assert!(matches!(solve_pnp(&same, &px[..6], &intr), Err(PnpError::Collinear { .. })));
    // Five non-planar points are too few for the DLT.
    let five = [DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z, DVec3::ONE];
    assert!(matches!(
        solve_pnp(&five, &px[..5], &intr),
        Err(PnpError::TooFewPoints { found: 5, needed: 6, kind: "non-planar" })
    ));
    let mut nan = px.clone();
    nan[2].x = f64::NAN;
    let board: Vec<DVec3> =
        (0..9).map(|i| DVec3::new(0.025 * (i % 3) as f64, 0.025 * (i / 3) as f64, 0.0)).collect();
    assert!(matches!(solve_pnp(&board, &nan, &intr), Err(PnpError::NonFinite { index: 2 })));
    // Planar world points seen on one image line (an undistorted camera, so the line stays
    // straight in normalised coordinates): the pose is undetermined.
    let flat: Vec<DVec2> = (0..9).map(|i| DVec2::new(100.0 + 10.0 * i as f64, 200.0)).collect();
    let pinhole = Intrinsics { dist: Distortion::default(), ..intr.clone() };
    assert_eq!(solve_pnp(&board, &flat, &pinhole), Err(PnpError::ImageCollinear));
    let mut skewed = intr.clone();
    skewed.k[0][1] = 1.0;
    assert!(matches!(solve_pnp(&board, &px, &skewed), Err(PnpError::Intrinsics(_))));
}

#[test]
fn jitter_report_finds_injected_noise_and_nothing_on_a_smooth_path() {
    let (radius, height) = (3.0, 1.5);
    let angle = |f: f64| 0.02 * f;
    let smooth: Vec<FramePose> = (0..120)
        .map(|f| {
            let c = circle_camera(angle(f as f64), radius, height);
            FramePose {
                frame: f,
                r: c.camera_from_world_rotation(),
                t: c.camera_from_world_translation(),
                reprojection_px: Some((0.1, 0.2)),
            }
        })
        .collect();
    let rep = path_report(&smooth);
    let jt = rep.rms_jitter_translation_m.expect("jitter");
    let jr = rep.rms_jitter_rotation_deg.expect("jitter");
    println!(
        "smooth path: RMS jitter {:.2e} mm, {jr:.2e}°; step {:.2} mm",
        jt * 1e3,
        rep.frames[1].step_translation_m.unwrap_or(0.0) * 1e3
    );
    assert!(jt < 1e-4 && jr < 1e-4); // a circle is not a quadratic: its cubic term stays
    assert!((rep.frames[1].step_translation_m.unwrap_or(0.0) - 2.0 * radius * (0.01f64).sin()).abs() < 1e-9);
    assert!((rep.rms_px.unwrap_or(0.0) - 0.1).abs() < 1e-12);
    // Inject isotropic noise: centre offsets of RMS length 2 mm, rotation vectors of RMS 0.1°.
    let (sigma_t, sigma_r_deg): (f64, f64) = (0.002, 0.1);
    let mut rng = Pcg32::new(11, 4);
    let gauss3 = |rng: &mut Pcg32| {
        DVec3::new(rng.next_gaussian(), rng.next_gaussian(), rng.next_gaussian()) / 3f64.sqrt()
    };
    let noisy: Vec<FramePose> = smooth
        .iter()
        .map(|p| {
            let centre = -(p.r.transpose() * p.t) + gauss3(&mut rng) * sigma_t;
            let w = gauss3(&mut rng) * sigma_r_deg.to_radians();
            let r = DMat3::from_quat(DQuat::from_scaled_axis(w)) * p.r;
            FramePose { r, t: -(r * centre), ..*p }
        })
        .collect();
    let rep = path_report(&noisy);
    let jt = rep.rms_jitter_translation_m.expect("jitter");
    let jr = rep.rms_jitter_rotation_deg.expect("jitter");
    println!("noisy path (σ 2 mm, 0.1°): RMS jitter {:.3} mm, {jr:.4}°", jt * 1e3);
    assert!((jt / sigma_t - 1.0).abs() < 0.2, "translation jitter {jt}");
    assert!((jr / sigma_r_deg - 1.0).abs() < 0.2, "rotation jitter {jr}");
}

#[test]
#[ignore]
fn pnp_accuracy_study() {
    let intr = intrinsics();
    for (cols, rows, sq) in [(9, 6, 0.025), (9, 6, 0.04), (11, 8, 0.03)] {
        let board = Chessboard { cols, rows, square: sq };
        let world = board.world_points();
        let centre = world.iter().copied().sum::<DVec3>() / world.len() as f64;
        for noise in [0.0, 0.1] {
            let mut rng = Pcg32::new(2026, 6);
            let mut errs = Vec::new();
            for _ in 0..200 {
                let (r, t) = random_board_camera(&mut rng, centre, (0.35, 0.8));
                let pixels = noisy_projection(&intr, r, t, &world, noise, &mut rng);
                let sol = solve_pnp(&world, &pixels, &intr).expect("pnp");
                let cam = intr.camera(r, t);
                let depth = cam.camera_from_world(centre).z;
                errs.push((depth, rotation_angle_deg(sol.r, r), (sol.t - t).length() * 1e3));
            }
            for (lo, hi) in [(0.3, 0.45), (0.45, 0.6), (0.6, 0.85)] {
                let sel: Vec<_> = errs.iter().filter(|e| e.0 >= lo && e.0 < hi).collect();
                let md = sel.iter().map(|e| e.1).fold(0.0, f64::max);
                let mt = sel.iter().map(|e| e.2).fold(0.0, f64::max);
                println!("{cols}x{rows} sq {sq} noise {noise} depth {lo}-{hi}: n {} max rot {md:.4} deg, max dt {mt:.3} mm", sel.len());
            }
        }
    }
}
