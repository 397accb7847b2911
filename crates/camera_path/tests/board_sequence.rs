//! End to end on rendered frames: a camera moving along a smooth path films a chessboard;
//! each frame's corners are detected (inlay-calibrate), its pose solved by PnP, and the path
//! reported. Ground truth comes from the renderer (inlay-testkit).

use inlay_calibrate::{detect_chessboard, BoardSize};
use inlay_camera_path::{path_report, solve_pnp, CameraPath, FramePose, Intrinsics};
use inlay_core::glam::{DMat3, DVec3};
use inlay_core::{Distortion, PinholeCamera};
use inlay_testkit::chessboard::{render_view, Chessboard, RenderOptions};

fn rotation_angle_deg(a: DMat3, b: DMat3) -> f64 {
    let m = a.transpose() * b;
    ((m.x_axis.x + m.y_axis.y + m.z_axis.z - 1.0) / 2.0).clamp(-1.0, 1.0).acos().to_degrees()
}

#[test]
fn poses_from_detected_corners_along_a_camera_path() {
    let board = Chessboard { cols: 9, rows: 6, square: 0.04 };
    let centre = board.centre();
    let frames = 12;
    let mut solutions = Vec::new();
    let mut poses = Vec::new();
    let (mut worst_deg, mut worst_mm) = (0.0f64, 0.0f64);
    let mut intrinsics = None;
    for f in 0..frames {
        // A dolly move: sideways and forward with a slow pan, always aimed near the centre.
        let s = f as f64 / (frames - 1) as f64;
        let eye = centre + DVec3::new(-0.12 + 0.24 * s, -0.15 + 0.05 * s, 0.62 - 0.06 * s);
        let target = centre + DVec3::new(0.01 * (3.0 * s).sin(), 0.0, 0.0);
        let mut cam = PinholeCamera::look_at(640, 480, 800.0, eye, target, DVec3::Y);
        cam.k = [[800.0, 0.0, 322.5], [0.0, 790.0, 241.0], [0.0, 0.0, 1.0]];
        cam.dist = Distortion([-0.25, 0.08, 0.0008, -0.0005, 0.01]);
        let opts = RenderOptions {
            blur_sigma: 0.6,
            noise_sigma: 0.01,
            seed: 100 + f as u64,
            ..RenderOptions::default()
        };
        let view = render_view(&cam, &board, &opts);
        let corners = detect_chessboard(&view.image, BoardSize { cols: 9, rows: 6 }).expect("board found");
        let intr = Intrinsics::of(&cam);
        let sol = solve_pnp(&board.world_points(), &corners, &intr).expect("pnp");
        let (r, t) = (cam.camera_from_world_rotation(), cam.camera_from_world_translation());
        worst_deg = worst_deg.max(rotation_angle_deg(sol.r, r));
        worst_mm = worst_mm.max((sol.t - t).length() * 1e3);
        poses.push(FramePose::from_solution(f, &sol));
        solutions.push((f, sol));
        intrinsics = Some(intr);
    }
    let report = path_report(&poses);
    println!(
        "rendered sequence, {frames} frames: worst rotation {worst_deg:.4}°, worst |Δt| {worst_mm:.3} mm; \
         RMS reprojection {:.3} px; RMS jitter {:.3} mm, {:.4}°",
        report.rms_px.unwrap_or(f64::NAN),
        report.rms_jitter_translation_m.unwrap_or(f64::NAN) * 1e3,
        report.rms_jitter_rotation_deg.unwrap_or(f64::NAN)
    );
    assert!(worst_deg < 0.1 && worst_mm < 1.0);
    assert!(report.rms_px.unwrap_or(f64::INFINITY) < 0.1);
    assert!(report.rms_jitter_translation_m.unwrap_or(f64::INFINITY) < 1e-3);
    // The solved poses make a path whose key frames are the frames themselves.
    let path = CameraPath::from_solutions(intrinsics.expect("frames"), &solutions).expect("path");
    assert_eq!(path.keyframes.len(), frames as usize);
    let mid = path.camera_at(5.5);
    let (a, b) = (path.camera_at(5.0).center_world(), path.camera_at(6.0).center_world());
    assert!((mid.center_world() - (a + b) / 2.0).length() < 1e-12);
}
