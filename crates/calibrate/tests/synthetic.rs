//! Known-answer tests on synthetic chessboard views rendered by `inlay_testkit::chessboard`.

use glam::DVec2;
use inlay_calibrate::{calibrate, detect_chessboard, BoardSize, CalibrationFlags, Chessboard, ViewInput};
use inlay_core::Distortion;
use inlay_testkit::chessboard::{
    board_point, random_cameras, render_view, PoseRange, RenderOptions, SyntheticView,
};

const BOARD: Chessboard = Chessboard { cols: 9, rows: 6, square: 0.03 };

fn views(
    size: [u32; 2],
    k: [f64; 4],
    dist: Distortion,
    n: usize,
    opts: RenderOptions,
    seed: u64,
) -> Vec<SyntheticView> {
    let range = PoseRange { distance: [0.45, 0.7], max_tilt_deg: 40.0, max_roll_deg: 25.0, margin_px: 25.0 };
    let cams = random_cameras(n, size, k, dist, &BOARD, &range, seed);
    assert_eq!(cams.len(), n, "pose generator found too few poses");
    cams.iter()
        .enumerate()
        .map(|(i, c)| render_view(c, &BOARD, &RenderOptions { seed: seed + i as u64, ..opts }))
        .collect()
}

fn board_size() -> BoardSize {
    BoardSize { cols: BOARD.cols, rows: BOARD.rows }
}

/// Corner RMS error (px) against ground truth, over all views; panics if a view is missed.
fn corner_rms(vs: &[SyntheticView]) -> f64 {
    let mut sq = 0.0;
    let mut n = 0.0;
    for (i, v) in vs.iter().enumerate() {
        let found = detect_chessboard(&v.image, board_size()).unwrap_or_else(|e| panic!("view {i}: {e}"));
        for (a, b) in found.iter().zip(&v.corners) {
            sq += (*a - *b).length_squared();
            n += 1.0;
        }
    }
    (sq / n).sqrt()
}

#[test]
fn noise_free_views_recover_intrinsics_within_a_tenth_of_a_percent() {
    let k = [820.0, 812.0, 405.0, 292.0];
    let dist = Distortion([-0.22, 0.06, 0.0008, -0.0005, 0.0]);
    let vs = views([800, 600], k, dist, 10, RenderOptions::default(), 11);
    let inputs: Vec<ViewInput> = vs
        .iter()
        .enumerate()
        .map(|(i, v)| ViewInput {
            image: format!("view{i}"),
            width: 800,
            height: 600,
            corners: detect_chessboard(&v.image, board_size()).map_err(|e| e.to_string()),
            ids: None,
        })
        .collect();
    let cal =
        calibrate(&inputs, Chessboard::of(board_size(), BOARD.square), CalibrationFlags::default(), None)
            .expect("calibration");
    let got = [cal.camera.k[0][0], cal.camera.k[1][1], cal.camera.k[0][2], cal.camera.k[1][2]];
    println!("K {got:?} dist {:?} rms {:.4}", cal.camera.dist.0, cal.rms_px);
    for (g, t) in got.iter().zip(&k) {
        assert!((g - t).abs() / t < 1e-3, "got {got:?}, true {k:?}");
    }
    assert!(cal.rms_px < 0.05, "rms {}", cal.rms_px);
    assert!(cal.views.iter().all(|v| v.used));
    // camera.json round trip, and it reads as a plain scene camera.
    let json = serde_json::to_string(&cal).expect("serialise");
    let back: inlay_calibrate::Calibration = serde_json::from_str(&json).expect("parse");
    let numbers = |c: &inlay_core::PinholeCamera| -> Vec<f64> {
        c.k.iter().flatten().chain(c.r.iter().flatten()).chain(&c.t).chain(&c.dist.0).copied().collect()
    };
    let close = |a: &inlay_core::PinholeCamera, b: &inlay_core::PinholeCamera| {
        (a.width, a.height) == (b.width, b.height)
            && numbers(a).iter().zip(numbers(b)).all(|(x, y)| (x - y).abs() <= 1e-12 * (1.0 + x.abs()))
    };
    assert!(close(&back.camera, &cal.camera));
    assert_eq!(back.views.len(), cal.views.len());
    let cam: inlay_core::PinholeCamera = serde_json::from_str(&json).expect("scene camera");
    assert!(close(&cam, &cal.camera));
    // The reference (last) view's pose matches the true camera_from_world.
    let truth = &vs[vs.len() - 1].camera;
    let t_err = glam::DVec3::from_array(cal.camera.t).distance(truth.camera_from_world_translation());
    assert!(t_err < 1e-3, "translation error {t_err} m");
    let r_err = (glam::DMat3::from_cols_array_2d(&cal.camera.r) - glam::DMat3::from_cols_array_2d(&truth.r))
        .to_cols_array()
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(r_err < 2e-3, "rotation error {r_err}");
}

#[test]
fn blurred_noisy_corners_are_at_least_as_accurate_as_opencv_cornersubpix() {
    // 1280×960, Gaussian blur σ = 1 px, noise σ = 0.02 (≈ 5/255), lighting falls 30 % across.
    let opts = RenderOptions {
        blur_sigma: 1.0,
        noise_sigma: 0.02,
        illumination_gradient: 0.3,
        ..Default::default()
    };
    let dist = Distortion([-0.25, 0.08, 0.0, 0.0, 0.0]);
    let vs = views([1280, 960], [1100.0, 1100.0, 640.0, 480.0], dist, 4, opts, 21);
    let rms = corner_rms(&vs);
    println!("corner RMS error {rms:.4} px");
    // OpenCV's cornerSubPix reaches 0.075 px RMS on such views.
    assert!(rms <= 0.075, "corner RMS {rms}");
}

#[test]
fn a_rim_beside_the_outer_row_does_not_pull_the_outer_corners() {
    // Like the clipboard edge next to the foreshortened outer row of OpenCV's left02.jpg: a
    // dark occluder covers the board from 0.35 squares beyond corner row 0 and column 0 on
    // (so the outer squares there are thin and an edge runs parallel to the outer grid lines
    // within the refinement window). 640×480, K and k1 like the OpenCV left views; blur σ 0.8,
    // noise σ 0.01 applied after the occluder.
    let size = [640, 480];
    let range = PoseRange { distance: [0.33, 0.5], max_tilt_deg: 50.0, max_roll_deg: 30.0, margin_px: 15.0 };
    let board = Chessboard { cols: 9, rows: 6, square: 0.025 };
    let dist = Distortion([-0.29, 0.08, 0.0, 0.0, 0.0]);
    let cams = random_cameras(4, size, [535.0, 535.0, 342.0, 235.0], dist, &board, &range, 1);
    assert_eq!(cams.len(), 4);
    let lim = 0.35 * board.square;
    let (mut sq, mut n, mut max) = (0.0, 0.0, 0.0f64);
    for (i, cam) in cams.iter().enumerate() {
        let sharp =
            render_view(cam, &board, &RenderOptions { levels: [0.1, 0.94, 0.45], ..Default::default() });
        let (w, h) = (sharp.image.width, sharp.image.height);
        let mut g = inlay_calibrate::gray::to_f32(&sharp.image);
        for y in 0..h {
            for x in 0..w {
                let hidden = (0..16)
                    .filter(|s| {
                        let o = DVec2::new((s % 4) as f64, (s / 4) as f64) * 0.25 - 0.375;
                        board_point(cam, DVec2::new(x as f64, y as f64) + o)
                            .is_some_and(|b| b.y > lim || b.x < -lim)
                    })
                    .count() as f32
                    / 16.0;
                let v = &mut g.data[y * w + x];
                *v = *v * (1.0 - hidden) + 0.15 * hidden;
            }
        }
        let g = inlay_calibrate::gray::gaussian_blur(&g, 0.8);
        let mut rng = inlay_core::rng::Pcg32::new(40 + i as u64, 3);
        let img = inlay_core::Image {
            width: w,
            height: h,
            data: g
                .data
                .iter()
                .map(|&v| ((v as f64 + 0.01 * rng.next_gaussian()) * 255.0).round().clamp(0.0, 255.0) as u8)
                .collect(),
        };
        let found = detect_chessboard(&img, board_size()).unwrap_or_else(|e| panic!("view {i}: {e}"));
        for (a, b) in found.iter().zip(&sharp.corners) {
            sq += (*a - *b).length_squared();
            max = max.max((*a - *b).length());
            n += 1.0;
        }
    }
    let rms = (sq / n).sqrt();
    println!("corner error with a rim: rms {rms:.4} px, max {max:.3} px");
    // Without line gating on the outer ring: 0.43 px RMS, 2.3 px max on these four views; with
    // it 0.074 px, 0.28 px (13 such views: 0.76 → 0.08 px RMS; OpenCV's cornerSubPix 11×11
    // 0.95 px, and its detector misses 4 of 13; BENCHMARKS.md).
    assert!(rms < 0.15 && max < 0.6, "rms {rms} max {max}");
}

#[test]
fn corner_order_follows_the_convention() {
    let vs = views(
        [640, 480],
        [600.0, 600.0, 320.0, 240.0],
        Distortion::default(),
        3,
        RenderOptions::default(),
        5,
    );
    for v in &vs {
        let found = detect_chessboard(&v.image, board_size()).expect("found");
        // Same order as the world corners (i, −j): every detected corner is at its true one.
        let max = found.iter().zip(&v.corners).map(|(a, b)| (*a - *b).length()).fold(0.0, f64::max);
        assert!(max < 0.2, "max corner error {max} px (order mismatch?)");
    }
}

#[test]
fn rotated_board_is_reordered_by_colour() {
    // Turn the image by 180°: the detected order must still start at the same physical corner.
    let vs = views(
        [640, 480],
        [600.0, 600.0, 320.0, 240.0],
        Distortion::default(),
        1,
        RenderOptions::default(),
        8,
    );
    let v = &vs[0];
    let mut turned = v.image.clone();
    turned.data.reverse();
    let found = detect_chessboard(&turned, board_size()).expect("found");
    let (w, h) = (v.image.width as f64 - 1.0, v.image.height as f64 - 1.0);
    let expect: Vec<DVec2> = v.corners.iter().map(|p| DVec2::new(w - p.x, h - p.y)).collect();
    let max = found.iter().zip(&expect).map(|(a, b)| (*a - *b).length()).fold(0.0, f64::max);
    assert!(max < 0.2, "max corner error {max} px");
}

fn inputs(vs: &[SyntheticView]) -> Vec<ViewInput> {
    vs.iter()
        .enumerate()
        .map(|(i, v)| ViewInput {
            image: format!("view{i}"),
            width: v.image.width,
            height: v.image.height,
            corners: detect_chessboard(&v.image, board_size()).map_err(|e| e.to_string()),
            ids: None,
        })
        .collect()
}

#[test]
fn a_view_with_bad_corners_is_reported_as_an_outlier_and_left_out() {
    let k = [700.0, 700.0, 322.0, 236.0];
    let vs = views([640, 480], k, Distortion([-0.15, 0.03, 0.0, 0.0, 0.0]), 6, RenderOptions::default(), 31);
    let mut inp = inputs(&vs);
    // Jitter view 2's corners by ±4 px (a mis-detection a calibration must not absorb).
    let mut rng = inlay_core::rng::Pcg32::new(99, 1);
    if let Ok(c) = &mut inp[2].corners {
        for p in c.iter_mut() {
            *p += DVec2::new(rng.next_gaussian(), rng.next_gaussian()) * 4.0;
        }
    }
    let board = Chessboard::of(board_size(), BOARD.square);
    let cal = calibrate(&inp, board, CalibrationFlags::default(), None).expect("calibration");
    let v = &cal.views[2];
    assert!(v.found && !v.used, "{v:?}");
    assert!(v.reason.as_deref().unwrap_or("").starts_with("outlier"), "{:?}", v.reason);
    // Its pose is still reported (intrinsics fixed), and the fit is clean without it.
    assert!(v.r.is_some() && v.rms_px.is_some_and(|e| e > 2.0));
    assert!(cal.rms_px < 0.05, "rms {}", cal.rms_px);
    assert!((cal.camera.k[0][0] - k[0]).abs() / k[0] < 1e-3);
}

#[test]
fn flags_hold_their_parameters_fixed() {
    let vs = views(
        [640, 480],
        [650.0, 640.0, 318.0, 243.0],
        Distortion([-0.12, 0.02, 0.0, 0.0, 0.0]),
        5,
        RenderOptions::default(),
        41,
    );
    let board = Chessboard::of(board_size(), BOARD.square);
    let flags = CalibrationFlags { fix_aspect: true, fix_k3: true, zero_tangent: true, ..Default::default() };
    let cal = calibrate(&inputs(&vs), board, flags, None).expect("calibration");
    assert_eq!(cal.camera.k[0][0], cal.camera.k[1][1]);
    let d = cal.camera.dist.0;
    assert_eq!((d[2], d[3], d[4]), (0.0, 0.0, 0.0));
    assert!(cal.std.k3.is_none() && cal.std.p1.is_none() && cal.std.fx.is_some());
    // The true aspect is 650 / 640: holding fx = fy must show up as a worse fit.
    let free = calibrate(&inputs(&vs), board, CalibrationFlags::default(), None).expect("calibration");
    assert!(cal.rms_px > 2.0 * free.rms_px, "fixed {} free {}", cal.rms_px, free.rms_px);
}

#[test]
fn nearly_fronto_parallel_views_still_calibrate() {
    // Zhang's closed form is degenerate without tilt; the centred-principal-point fallback and
    // LM must still give a usable camera (focal within 2 %).
    let range = PoseRange { distance: [0.5, 0.6], max_tilt_deg: 4.0, max_roll_deg: 20.0, margin_px: 25.0 };
    let k = [700.0, 700.0, 320.0, 240.0];
    let cams = random_cameras(3, [640, 480], k, Distortion::default(), &BOARD, &range, 51);
    let vs: Vec<SyntheticView> =
        cams.iter().map(|c| render_view(c, &BOARD, &RenderOptions::default())).collect();
    let flags = CalibrationFlags { fix_k3: true, zero_tangent: true, fix_aspect: true, ..Default::default() };
    let board = Chessboard::of(board_size(), BOARD.square);
    let cal = calibrate(&inputs(&vs), board, flags, None).expect("calibration");
    println!("fronto-parallel: K {:?} rms {:.4}", cal.camera.k, cal.rms_px);
    assert!((cal.camera.k[0][0] - 700.0).abs() / 700.0 < 0.02, "fx {}", cal.camera.k[0][0]);
    assert!(cal.std.fx.is_some_and(|s| s > 0.0));
}

#[test]
fn a_view_given_twice_is_refused() {
    let k = [600.0, 600.0, 320.0, 240.0];
    let vs = views([640, 480], k, Distortion([-0.1, 0.02, 0.0, 0.0, 0.0]), 4, RenderOptions::default(), 41);
    let input = |name: &str, v: &SyntheticView| ViewInput {
        image: name.into(),
        width: 640,
        height: 480,
        corners: Ok(v.corners.clone()),
        ids: None,
    };
    let mut inputs: Vec<ViewInput> =
        vs.iter().enumerate().map(|(i, v)| input(&format!("view{i}"), v)).collect();
    assert!(calibrate(&inputs, BOARD, CalibrationFlags::default(), None).is_ok());
    inputs.push(input("again", &vs[1]));
    let e = calibrate(&inputs, BOARD, CalibrationFlags::default(), None).unwrap_err().to_string();
    assert!(e.contains("view1 and again are the same view"), "{e}");
}
