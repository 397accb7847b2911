//! Calibration on hard boards, against synthetic ground truth (`inlay_testkit::chessboard`):
//! boards that leave the frame (partial views, relatively labelled), strong barrel distortion
//! (k1 = −0.3), a board of another size than asked for, and a partial reference view.

use glam::DVec2;
use inlay_calibrate::{
    calibrate, detect_board, BoardCorners, BoardSize, Calibration, CalibrationError, CalibrationFlags,
    Chessboard, DetectError, ViewInput,
};
use inlay_core::Distortion;
use inlay_testkit::chessboard::{
    cropped_cameras, random_cameras, render_view, visible_corner, PoseRange, RenderOptions, SyntheticView,
};

const BOARD: Chessboard = Chessboard { cols: 9, rows: 6, square: 0.03 };
const SIZE: [u32; 2] = [800, 600];
const K: [f64; 4] = [805.0, 798.0, 403.5, 297.2];

fn board_size() -> BoardSize {
    BoardSize { cols: BOARD.cols, rows: BOARD.rows }
}

fn range() -> PoseRange {
    PoseRange { distance: [0.45, 0.7], max_tilt_deg: 40.0, max_roll_deg: 25.0, margin_px: 25.0 }
}

/// Whole-board views (tilted up to 40°; `tilt_deg` overrides), rendered with 4×4 sub-samples
/// per pixel unless `supersample` says otherwise.
fn whole_views(n: usize, dist: Distortion, seed: u64) -> Vec<SyntheticView> {
    whole_views_with(n, dist, seed, 40.0, 4)
}

fn whole_views_with(
    n: usize,
    dist: Distortion,
    seed: u64,
    tilt_deg: f64,
    supersample: usize,
) -> Vec<SyntheticView> {
    let cams =
        random_cameras(n, SIZE, K, dist, &BOARD, &PoseRange { max_tilt_deg: tilt_deg, ..range() }, seed);
    assert_eq!(cams.len(), n, "pose generator found too few poses");
    render(&cams, supersample, seed)
}

/// Views whose board leaves the frame: 15 to 45 of its 54 corners visible.
fn cropped_views(n: usize, dist: Distortion, seed: u64) -> Vec<SyntheticView> {
    cropped_views_with(n, dist, seed, 4)
}

fn cropped_views_with(n: usize, dist: Distortion, seed: u64, supersample: usize) -> Vec<SyntheticView> {
    let r = PoseRange { distance: [0.35, 0.6], margin_px: 10.0, ..range() };
    let cams = cropped_cameras(n, SIZE, K, dist, &BOARD, &r, [15, 45], seed);
    assert_eq!(cams.len(), n, "pose generator found too few poses");
    render(&cams, supersample, seed)
}

fn render(cams: &[inlay_core::PinholeCamera], supersample: usize, seed: u64) -> Vec<SyntheticView> {
    cams.iter()
        .enumerate()
        .map(|(i, c)| {
            render_view(
                c,
                &BOARD,
                &RenderOptions { seed: seed + i as u64, supersample, ..Default::default() },
            )
        })
        .collect()
}

fn inputs(vs: &[SyntheticView], name: &str) -> Vec<ViewInput> {
    vs.iter()
        .enumerate()
        .map(|(i, v)| {
            ViewInput::detected(
                format!("{name}{i}"),
                v.image.width,
                v.image.height,
                detect_board(&v.image, board_size()),
            )
        })
        .collect()
}

/// Largest error of fx, fy, cx, cy against the truth (pixels).
fn intrinsic_error(cal: &Calibration) -> [f64; 4] {
    let k = &cal.camera.k;
    let got = [k[0][0], k[1][1], k[0][2], k[1][2]];
    std::array::from_fn(|i| (got[i] - K[i]).abs())
}

fn max4(e: [f64; 4]) -> f64 {
    e.iter().copied().fold(0.0, f64::max)
}

/// Checks that the detected corners of `v` carry a consistent lattice labelling: every corner
/// lies on a true board corner, and one rotation of the index lattice plus one offset maps
/// every detected index to its true one (squares keep their colour). Returns the corner count
/// and the largest pixel error.
fn check_labels(v: &SyntheticView, b: &BoardCorners) -> (usize, f64) {
    let cols = BOARD.cols as i64;
    let truth: Vec<Option<DVec2>> =
        BOARD.world_points().iter().map(|p| visible_corner(&v.camera, *p, 0.0)).collect();
    let mut pairs = Vec::new();
    let mut max_err = 0.0f64;
    for (p, &id) in b.pixels.iter().zip(&b.ids) {
        let (k, d) = truth
            .iter()
            .enumerate()
            .filter_map(|(k, t)| t.map(|t| (k, t.distance(*p))))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .expect("some corner visible");
        assert!(d < 0.5, "corner {id} at {p} is {d:.2} px from the nearest board corner");
        max_err = max_err.max(d);
        let det = (id as i64 % cols, id as i64 / cols);
        let tru = (k as i64 % cols, k as i64 / cols);
        pairs.push((det, tru));
    }
    // The proper rotations of the lattice: (i, j) → (±i, ±j) or (±j, ∓i).
    let rotations: [(bool, i64, i64); 4] = [(false, 1, 1), (false, -1, -1), (true, 1, -1), (true, -1, 1)];
    let apply = |(t, si, sj): (bool, i64, i64), (i, j): (i64, i64)| {
        if t {
            (si * j, sj * i)
        } else {
            (si * i, sj * j)
        }
    };
    let fitting: Vec<_> = rotations
        .iter()
        .filter(|&&r| {
            let (d0, t0) = pairs[0];
            let m = apply(r, d0);
            let off = (t0.0 - m.0, t0.1 - m.1);
            pairs.iter().all(|&(d, t)| {
                let m = apply(r, d);
                (m.0 + off.0, m.1 + off.1) == t
            })
        })
        .collect();
    assert_eq!(fitting.len(), 1, "no single lattice rotation and offset maps the labels to the board");
    // Where squares are visible, the square at even i + j is dark as on the board: the map
    // keeps the parity of squares. The square with lowest corner (i, j) maps to the square
    // whose lowest corner is the image of (i, j), (i+1, j), (i, j+1), (i+1, j+1) with the
    // smallest coordinates.
    let r = *fitting[0];
    let (d0, t0) = pairs[0];
    let m0 = apply(r, d0);
    let off = (t0.0 - m0.0, t0.1 - m0.1);
    let (i, j) = (0i64, 0i64);
    let image = |c: (i64, i64)| {
        let m = apply(r, c);
        (m.0 + off.0, m.1 + off.1)
    };
    let quad = [image((i, j)), image((i + 1, j)), image((i, j + 1)), image((i + 1, j + 1))];
    let lo = (quad.iter().map(|q| q.0).min().unwrap_or(0), quad.iter().map(|q| q.1).min().unwrap_or(0));
    if (lo.0 + lo.1).rem_euclid(2) != 0 {
        let mut ids = b.ids.clone();
        ids.sort();
        eprintln!("rotation {r:?} offset {off:?} ids {ids:?}");
    }
    assert_eq!((lo.0 + lo.1).rem_euclid(2), 0, "label square (0, 0) maps to a light board square");
    (pairs.len(), max_err)
}

#[test]
fn partial_views_are_labelled_consistently() {
    // Barrel distortion as strong as in the k1 test below: the grid growth must follow it up
    // to the frame's edge.
    for (dist, seed) in [(Distortion::default(), 3), (Distortion([-0.3, 0.0, 0.0, 0.0, 0.0]), 4)] {
        let vs = cropped_views(8, dist, seed);
        for (i, v) in vs.iter().enumerate() {
            let b = detect_board(&v.image, board_size()).unwrap_or_else(|e| panic!("view {i}: {e}"));
            assert!(b.partial, "view {i} is not whole");
            let visible = BOARD
                .world_points()
                .iter()
                .filter(|p| visible_corner(&v.camera, **p, 10.0).is_some())
                .count();
            let (n, err) = check_labels(v, &b);
            println!("k1 {:5.2} view {i}: {n} corners labelled ({visible} visible ≥ 10 px inside), max error {err:.3} px", dist.0[0]);
            assert!(
                n >= visible.min(inlay_calibrate::detect::MIN_PARTIAL_CORNERS),
                "view {i}: {n} of {visible}"
            );
        }
    }
}

#[test]
fn boards_leaving_the_frame_join_the_calibration() {
    // Five whole views near the centre, eight whose board leaves the frame (and so reaches the
    // image's edges and corners, where the distortion shows most).
    let dist = Distortion([-0.25, 0.07, 0.0005, -0.0004, 0.0]);
    let mut vs = cropped_views(8, dist, 21);
    let whole = whole_views(5, dist, 22);
    vs.extend(whole.iter().cloned());
    let inp = inputs(&vs, "view");
    let board = Chessboard::of(board_size(), BOARD.square);
    // k3 held at its true 0 in both fits: five central views alone would let it fold the lens.
    let flags = CalibrationFlags { fix_k3: true, ..Default::default() };
    let with = calibrate(&inp, board, flags, None).expect("calibration with partial views");
    let without =
        calibrate(&inputs(&whole, "whole"), board, CalibrationFlags { fix_k3: true, ..flags }, None)
            .expect("calibration from whole views");
    let (e_with, e_without) = (intrinsic_error(&with), intrinsic_error(&without));
    println!(
        "with partial views: error fx fy cx cy {e_with:.4?} px, rms {:.4}, dist {:.4?}",
        with.rms_px, with.camera.dist.0
    );
    println!(
        "whole views only:   error fx fy cx cy {e_without:.4?} px, rms {:.4}, dist {:.4?}",
        without.rms_px, without.camera.dist.0
    );
    for (i, v) in with.views.iter().enumerate() {
        assert!(v.used, "{}: {:?}", v.image, v.reason);
        assert_eq!(v.partial, i < 8, "{}", v.image);
        let n = v.corners_used.expect("corner count");
        assert!(if v.partial { n < 54 } else { n == 54 }, "{}: {n}", v.image);
        println!("  {}: partial {} corners {n} rms {:.4}", v.image, v.partial, v.rms_px.unwrap_or(f64::NAN));
    }
    // The reference is the last view showing the whole board, its pose the true one.
    assert_eq!(with.reference, vs.len() - 1);
    let t_err = glam::DVec3::from_array(with.camera.t)
        .distance(vs[vs.len() - 1].camera.camera_from_world_translation());
    assert!(t_err < 1e-3, "translation error {t_err} m");
    assert!(with.rms_px < 0.05, "rms {}", with.rms_px);
    // More corners, reaching the image's edges: every intrinsic is better determined, and the
    // largest error is no larger.
    let sd = |c: &Calibration| [c.std.fx, c.std.fy, c.std.cx, c.std.cy].map(|s| s.unwrap_or(f64::NAN));
    let (s_with, s_without) = (sd(&with), sd(&without));
    println!("σ fx fy cx cy with {s_with:.4?} without {s_without:.4?}");
    for k in 0..4 {
        assert!(s_with[k] < s_without[k], "σ with {s_with:?} without {s_without:?}");
        assert!(e_with[k] < 3.0 * s_with[k], "error {e_with:?} σ {s_with:?}");
    }
    assert!(max4(e_with) <= max4(e_without), "with {e_with:?} without {e_without:?}");
    // The JSON says which views are partial and how many corners each gave.
    let j = serde_json::to_value(&with).expect("json");
    assert_eq!(j["views"][0]["partial"], true);
    assert_eq!(j["views"][8]["corners_used"], 54);
}

#[test]
fn strong_barrel_distortion_keeps_intrinsics_within_five_hundredths_of_a_pixel() {
    // k1 = −0.3 (the image's corners pulled in by 11 %): whole views and views whose board
    // leaves the frame, noise free.
    let dist = Distortion([-0.3, 0.0, 0.0, 0.0, 0.0]);
    // 0.05 px is about 1.5 σ of the fit: it takes 36 views tilted up to 50° and corners good
    // to 0.014 px RMS (8×8 sub-samples per pixel; with 4×4 they are 0.025 px and σ(fx) 0.075 px).
    let mut vs = cropped_views_with(12, dist, 31, 8);
    vs.extend(whole_views_with(24, dist, 32, 50.0, 8));
    let inp = inputs(&vs, "view");
    let board = Chessboard::of(board_size(), BOARD.square);
    for (label, flags) in [
        ("k1..k3 free", CalibrationFlags::default()),
        ("k3 fixed", CalibrationFlags { fix_k3: true, ..Default::default() }),
    ] {
        let cal = calibrate(&inp, board, flags, None).expect("calibration");
        let e = intrinsic_error(&cal);
        let d = cal.camera.dist.0;
        println!(
            "{label}: error fx fy cx cy {e:.4?} px; dist {d:.5?}; rms {:.4} px; std fx {:?} cx {:?}",
            cal.rms_px, cal.std.fx, cal.std.cx
        );
        assert!(cal.views.iter().all(|v| v.used), "a view was left out");
        assert!(max4(e) <= 0.05, "{label}: {e:?}");
        assert!((d[0] + 0.3).abs() < 0.003, "{label}: k1 {}", d[0]);
        assert!(d[1].abs() < 0.01 && d[4].abs() < 0.02, "{label}: k2 {} k3 {}", d[1], d[4]);
    }
}

#[test]
fn a_partial_reference_view_is_refused_naming_it() {
    let dist = Distortion([-0.1, 0.0, 0.0, 0.0, 0.0]);
    let mut vs = whole_views(4, dist, 41);
    vs.extend(cropped_views(1, dist, 42));
    let inp = inputs(&vs, "view");
    let board = Chessboard::of(board_size(), BOARD.square);
    let e = calibrate(&inp, board, CalibrationFlags::default(), Some(4)).expect_err("partial reference");
    assert!(matches!(e, CalibrationError::Reference { .. }), "{e}");
    let msg = e.to_string();
    println!("{msg}");
    assert!(msg.contains("view4") && msg.contains("must show the whole board"), "{msg}");
    // Without a reference given, the last view with the whole board is taken.
    let cal = calibrate(&inp, board, CalibrationFlags::default(), None).expect("calibration");
    assert_eq!(cal.reference, 3);
    assert!(cal.views[4].used && cal.views[4].partial);
}

#[test]
fn a_whole_board_of_another_size_is_wrong_size_not_partial() {
    // A 7×5 board entirely in view, asked for as 9×6: the grid has a clean margin all round.
    let small = Chessboard { cols: 7, rows: 5, square: 0.03 };
    let cams = random_cameras(3, SIZE, K, Distortion([-0.2, 0.0, 0.0, 0.0, 0.0]), &small, &range(), 51);
    assert_eq!(cams.len(), 3);
    for c in &cams {
        let v = render_view(c, &small, &RenderOptions::default());
        let e = detect_board(&v.image, board_size()).expect_err("wrong size");
        println!("{e}");
        assert!(matches!(e, DetectError::WrongSize { found_cols: 7, found_rows: 5, .. }), "{e}");
        assert!(
            e.to_string().contains("found a 7x5 grid")
                && e.to_string().contains("expected 9x6 (check --board)")
        );
        // Asked for its own size, it is whole.
        let b = detect_board(&v.image, BoardSize { cols: 7, rows: 5 }).expect("found");
        assert!(!b.partial && b.pixels.len() == 35);
    }
    // The same board leaving the frame reads as part of a 9×6 board (nothing tells them apart).
    let cams = cropped_cameras(
        2,
        SIZE,
        K,
        Distortion::default(),
        &small,
        &PoseRange { margin_px: 10.0, ..range() },
        [15, 30],
        52,
    );
    for c in &cams {
        let v = render_view(c, &small, &RenderOptions::default());
        let b = detect_board(&v.image, board_size()).expect("partial");
        assert!(b.partial);
    }
}

#[test]
fn too_little_of_the_board_is_refused() {
    // Everything hidden but a plus of two strips, half a square either side of corner row 3
    // (corners 3..=5 of it) and of corner column 4 (rows 2..=4): 5 corners spanning 3×3, below
    // the rule (9 corners spanning 3 rows and 3 columns). Growing the strips to three corner
    // rows and columns (a 3×3 block and its arms) passes.
    let cams = random_cameras(2, SIZE, K, Distortion::default(), &BOARD, &range(), 61);
    let s = BOARD.square;
    for (c, (arm, want)) in cams.iter().zip([(0.5, None), (1.5, Some(21))]) {
        let v = render_view(c, &BOARD, &RenderOptions::default());
        let mut img = v.image.clone();
        for y in 0..img.height {
            for x in 0..img.width {
                let b = inlay_testkit::chessboard::board_point(c, DVec2::new(x as f64, y as f64));
                let shown = b.is_some_and(|b| {
                    let (i, j) = (b.x / s, -b.y / s);
                    let row = (j - 3.0).abs() < arm && (i - 4.0).abs() < 1.0 + arm;
                    let col = (i - 4.0).abs() < arm && (j - 3.0).abs() < 1.0 + arm;
                    row || col
                });
                if !shown {
                    *img.get_mut(x, y) = 115;
                }
            }
        }
        match (detect_board(&img, board_size()), want) {
            (Err(e), None) => {
                println!("{e}");
                assert!(matches!(e, DetectError::TooFewCorners { found: 5, .. }), "{e}");
                assert!(e.to_string().contains("at least 9 corners spanning 3 rows and 3 columns"), "{e}");
            }
            (Ok(b), Some(n)) => {
                println!("arms 1.5 squares: {} corners, partial {}", b.pixels.len(), b.partial);
                assert!(b.partial && b.pixels.len() == n, "{} corners", b.pixels.len());
                check_labels(&v, &b);
            }
            (r, _) => panic!("arm {arm}: {r:?}"),
        }
    }
}

#[test]
fn partial_views_with_bad_indices_are_left_out() {
    let dist = Distortion([-0.1, 0.0, 0.0, 0.0, 0.0]);
    let mut inp = inputs(&whole_views(3, dist, 71), "view");
    inp.extend(inputs(&cropped_views(2, dist, 72), "cropped"));
    // One index given twice, one out of the board.
    inp[3].ids.as_mut().expect("partial")[1] = inp[3].ids.as_ref().expect("partial")[0];
    inp[4].ids.as_mut().expect("partial")[0] = 54;
    let board = Chessboard::of(board_size(), BOARD.square);
    let cal = calibrate(&inp, board, CalibrationFlags::default(), None).expect("calibration");
    for v in &cal.views[3..] {
        assert!(v.found && !v.used, "{v:?}");
        assert!(v.reason.as_deref().unwrap_or("").contains("board indices do not match"), "{:?}", v.reason);
    }
}
