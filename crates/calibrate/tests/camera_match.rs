//! Camera match on synthetic clicks from known cameras: the rectangle's corners and the floor
//! lines' endpoints are projected through a known `PinholeCamera`, then "clicked" with ±1 px
//! of uniform noise (and, for the uncertainty check, 1 px Gaussian noise) over many seeded
//! trials. Over the trials the RMS error of the solved focal length must be within 1 %, of
//! the rotation within 0.3° and of the position within 1 % of the camera's distance, for
//! several poses (centred, off-centre, tilted and rolled); the worst trial is printed (it is
//! about 2.5 times the RMS: one pixel is near what four corners can carry). The reported σ
//! must match the scatter of the trials.

use glam::{DMat3, DQuat, DVec2, DVec3};
use inlay_calibrate::camera_match::{
    match_lines, match_rectangle, solve_lines, solve_rectangle, CameraMatchError, ClickSigma, Focal, Lines,
    Rectangle, ScaleSegment, Solved,
};
use inlay_core::rng::Pcg32;
use inlay_core::PinholeCamera;

const W: u32 = 1500;
const H: u32 = 1000;
const F: f64 = 1300.0;
const TRIALS: usize = 200;

/// A camera at `eye` looking at `target` (world +Z up in the image), then rolled about its
/// optical axis by `roll_deg`.
fn camera(eye: DVec3, target: DVec3, roll_deg: f64) -> PinholeCamera {
    let mut c = PinholeCamera::look_at(W, H, F, eye, target, DVec3::Z);
    let roll = DMat3::from_rotation_z(roll_deg.to_radians());
    c.r = (roll * c.camera_from_world_rotation()).transpose().to_cols_array_2d();
    c.t = (roll * c.camera_from_world_translation()).to_array();
    c
}

fn px(c: &PinholeCamera, p: DVec3) -> [f64; 2] {
    let q = c.project(p).expect("in front");
    assert!(q.x > 0.0 && q.y > 0.0 && q.x < W as f64 - 1.0 && q.y < H as f64 - 1.0, "{q} outside");
    [q.x, q.y]
}

struct Pose {
    name: &'static str,
    camera: PinholeCamera,
    /// The point the distance is measured to (the rectangle's or lines' middle).
    target: DVec3,
}

/// The rectangle: a 1.6 × 1.0 m rug.
const RUG_M: [f64; 2] = [1.6, 1.0];

/// Poses for the rectangle: centred, off-centre (the rug in the lower left of the frame),
/// tilted steeply and rolled.
fn rectangle_poses() -> Vec<Pose> {
    let mid = DVec3::new(0.8, 0.5, 0.0);
    vec![
        Pose { name: "centred", camera: camera(DVec3::new(1.1, -1.3, 1.3), mid, 0.0), target: mid },
        Pose {
            name: "off-centre",
            camera: camera(DVec3::new(1.6, -1.3, 1.4), DVec3::new(1.0, 0.75, 0.0), 0.0),
            target: mid,
        },
        Pose { name: "tilted, rolled", camera: camera(DVec3::new(-0.6, -0.8, 0.9), mid, 12.0), target: mid },
    ]
}

/// Floor lines: the edges of a 2.4 m square of floor tiles, the origin at its corner and a
/// 1 m scale segment; the same kinds of pose.
const TILES_M: f64 = 2.4;

fn lines_poses() -> Vec<Pose> {
    let mid = DVec3::new(1.2, 1.2, 0.0);
    vec![
        Pose { name: "centred", camera: camera(DVec3::new(-1.0, -1.3, 1.6), mid, 0.0), target: mid },
        Pose {
            name: "off-centre",
            camera: camera(DVec3::new(-1.6, -1.4, 1.8), DVec3::new(1.5, 1.8, 0.0), 0.0),
            target: mid,
        },
        Pose { name: "tilted, rolled", camera: camera(DVec3::new(-0.9, -1.3, 1.2), mid, -10.0), target: mid },
    ]
}

fn rectangle_of(c: &PinholeCamera) -> Rectangle {
    let [w, h] = RUG_M;
    let corners = [DVec3::ZERO, DVec3::new(w, 0.0, 0.0), DVec3::new(w, h, 0.0), DVec3::new(0.0, h, 0.0)];
    Rectangle { corners_px: corners.map(|p| px(c, p)), size_m: [w, h] }
}

fn lines_of(c: &PinholeCamera) -> Lines {
    let seg =
        |a: [f64; 2], b: [f64; 2]| [px(c, DVec3::new(a[0], a[1], 0.0)), px(c, DVec3::new(b[0], b[1], 0.0))];
    Lines {
        x_lines: [seg([0.0, 0.0], [TILES_M, 0.0]), seg([0.0, TILES_M], [TILES_M, TILES_M])],
        y_lines: [seg([0.0, 0.0], [0.0, TILES_M]), seg([TILES_M, 0.0], [TILES_M, TILES_M])],
        origin_px: px(c, DVec3::ZERO),
        scale: ScaleSegment {
            from_px: px(c, DVec3::new(0.4, 0.4, 0.0)),
            to_px: px(c, DVec3::new(1.2, 1.0, 0.0)),
            length_m: 1.0,
        },
    }
}

/// Errors of a solution: focal (relative), rotation (degrees), position (relative to the
/// camera's distance to the target).
fn errors(s: &Solved, truth: &Pose) -> [f64; 3] {
    let f = s.camera.k[0][0];
    let dr = s.camera.camera_from_world_rotation() * truth.camera.camera_from_world_rotation().transpose();
    let angle = DQuat::from_mat3(&dr).to_scaled_axis().length().to_degrees();
    let dist = (truth.camera.center_world() - truth.target).length();
    let dp = (s.camera.center_world() - truth.camera.center_world()).length() / dist;
    [(f - F).abs() / F, angle, dp]
}

fn jitter(points: &mut [f64], rng: &mut Pcg32, gaussian: bool) {
    for v in points {
        *v += if gaussian { rng.next_gaussian() } else { 2.0 * rng.next_f64() - 1.0 };
    }
}

fn flat_rect(r: &Rectangle) -> Vec<f64> {
    r.corners_px.as_flattened().to_vec()
}

fn rect_from(r: &Rectangle, x: &[f64]) -> Rectangle {
    let mut out = *r;
    for (k, c) in out.corners_px.iter_mut().enumerate() {
        *c = [x[2 * k], x[2 * k + 1]];
    }
    out
}

fn flat_lines(l: &Lines) -> Vec<f64> {
    let mut v = l.x_lines.as_flattened().as_flattened().to_vec();
    v.extend_from_slice(l.y_lines.as_flattened().as_flattened());
    v.extend_from_slice(&l.origin_px);
    v.extend_from_slice(&l.scale.from_px);
    v.extend_from_slice(&l.scale.to_px);
    v
}

fn lines_from(l: &Lines, x: &[f64]) -> Lines {
    let mut out = *l;
    let mut it = x.chunks(2).map(|c| [c[0], c[1]]);
    for pair in [&mut out.x_lines, &mut out.y_lines] {
        for seg in pair.iter_mut() {
            for p in seg.iter_mut() {
                *p = it.next().unwrap();
            }
        }
    }
    out.origin_px = it.next().unwrap();
    out.scale.from_px = it.next().unwrap();
    out.scale.to_px = it.next().unwrap();
    out
}

/// Runs `TRIALS` noisy solves; returns the RMS and the worst of each error.
fn trials(truth: &Pose, clean: &[f64], solve: impl Fn(&[f64]) -> Solved, seed: u64) -> ([f64; 3], [f64; 3]) {
    let mut rng = Pcg32::new(seed, 11);
    let (mut sum2, mut worst) = ([0.0f64; 3], [0.0f64; 3]);
    for _ in 0..TRIALS {
        let mut x = clean.to_vec();
        jitter(&mut x, &mut rng, false);
        let e = errors(&solve(&x), truth);
        for k in 0..3 {
            sum2[k] += e[k] * e[k];
            worst[k] = worst[k].max(e[k]);
        }
    }
    (sum2.map(|s| (s / TRIALS as f64).sqrt()), worst)
}

/// Checks the RMS errors over the trials: focal within 1 % (when solved), rotation within
/// 0.3°, position within 1 % of the distance.
fn check(what: &str, pose: &str, (rms, worst): ([f64; 3], [f64; 3]), focal_solved: bool) {
    println!(
        "{what} {pose}: RMS (worst) of {TRIALS} trials, ±1 px uniform: focal {:.3} % ({:.3} %), rotation {:.3}° \
         ({:.3}°), position {:.3} % ({:.3} %) of the distance",
        100.0 * rms[0],
        100.0 * worst[0],
        rms[1],
        worst[1],
        100.0 * rms[2],
        100.0 * worst[2]
    );
    if focal_solved {
        assert!(rms[0] < 0.01, "{what} {pose}: focal error {:.3} %", 100.0 * rms[0]);
    }
    assert!(rms[1] < 0.3, "{what} {pose}: rotation error {:.3}°", rms[1]);
    assert!(rms[2] < 0.01, "{what} {pose}: position error {:.3} %", 100.0 * rms[2]);
}

#[test]
fn rectangle_with_clicking_noise_meets_the_tolerances() {
    for (i, pose) in rectangle_poses().iter().enumerate() {
        let rect = rectangle_of(&pose.camera);
        for focal in [Focal::Solve, Focal::Known(F)] {
            let w = trials(
                pose,
                &flat_rect(&rect),
                |x| solve_rectangle(W, H, &rect_from(&rect, x), focal).expect("solves"),
                100 + i as u64,
            );
            let what = if focal == Focal::Solve { "rectangle (f solved)" } else { "rectangle (f known)" };
            check(what, pose.name, w, focal == Focal::Solve);
        }
    }
}

#[test]
fn lines_with_clicking_noise_meet_the_tolerances() {
    for (i, pose) in lines_poses().iter().enumerate() {
        let lines = lines_of(&pose.camera);
        for focal in [Focal::Solve, Focal::Known(F)] {
            let w = trials(
                pose,
                &flat_lines(&lines),
                |x| solve_lines(W, H, &lines_from(&lines, x), focal).expect("solves"),
                200 + i as u64,
            );
            let what = if focal == Focal::Solve { "lines (f solved)" } else { "lines (f known)" };
            check(what, pose.name, w, focal == Focal::Solve);
        }
    }
}

/// A name, the true camera, the reported σ, the solver over clicks, the clean clicks.
type SigmaCase<'a> = (&'a str, &'a PinholeCamera, ClickSigma, Box<dyn Fn(&[f64]) -> Solved + 'a>, Vec<f64>);

/// The reported σ (first-order, 1 px) against the scatter of 400 trials with 1 px Gaussian
/// clicking noise: within 25 % for the focal length, the camera height and the tilt.
#[test]
fn reported_sigma_matches_the_scatter() {
    let pose = &rectangle_poses()[0];
    let rect = rectangle_of(&pose.camera);
    let m = match_rectangle(W, H, &rect, Focal::Solve).unwrap();
    let lp = &lines_poses()[0];
    let lines = lines_of(&lp.camera);
    let ml = match_lines(W, H, &lines, Focal::Solve).unwrap();
    let cases: [SigmaCase; 2] = [
        (
            "rectangle",
            &pose.camera,
            m.sigma,
            Box::new(|x: &[f64]| solve_rectangle(W, H, &rect_from(&rect, x), Focal::Solve).unwrap()),
            flat_rect(&rect),
        ),
        (
            "lines",
            &lp.camera,
            ml.sigma,
            Box::new(|x: &[f64]| solve_lines(W, H, &lines_from(&lines, x), Focal::Solve).unwrap()),
            flat_lines(&lines),
        ),
    ];
    for (what, truth, sigma, solve, clean) in cases {
        let mut rng = Pcg32::new(7, 3);
        let n = 400;
        let (mut sf, mut sz, mut stilt) = (0.0, 0.0, 0.0);
        let r0 = truth.camera_from_world_rotation();
        for _ in 0..n {
            let mut x = clean.clone();
            jitter(&mut x, &mut rng, true);
            let s = solve(&x);
            sf += (s.camera.k[0][0] - F).powi(2);
            sz += (s.camera.center_world().z - truth.center_world().z).powi(2);
            let d =
                DQuat::from_mat3(&(s.camera.camera_from_world_rotation() * r0.transpose())).to_scaled_axis();
            stilt += d.x.to_degrees().powi(2);
        }
        let emp = [(sf / n as f64).sqrt(), (sz / n as f64).sqrt(), (stilt / n as f64).sqrt()];
        let rep = [sigma.focal_px.unwrap(), sigma.position_m[2], sigma.rotation_deg[0]];
        println!(
            "{what}: σ reported vs measured: focal {:.3} / {:.3} px, height {:.5} / {:.5} m, tilt {:.4} / {:.4}°",
            rep[0], emp[0], rep[1], emp[1], rep[2], emp[2]
        );
        for k in 0..3 {
            let ratio = rep[k] / emp[k];
            assert!(
                (0.75..1.33).contains(&ratio),
                "{what}: reported {} vs measured {} (quantity {k})",
                rep[k],
                emp[k]
            );
        }
    }
}

#[test]
fn degenerate_inputs_are_refused_with_a_reason() {
    let pose = &rectangle_poses()[0];
    let mut rect = rectangle_of(&pose.camera);
    // Collinear: corner 3 moved onto the line through corners 2 and 4... and 1, 2, 3 in a row.
    let (a, b) = (DVec2::from(rect.corners_px[0]), DVec2::from(rect.corners_px[1]));
    let c = b + (b - a);
    rect.corners_px[2] = [c.x, c.y];
    let e = solve_rectangle(W, H, &rect, Focal::Solve).unwrap_err();
    assert!(matches!(e, CameraMatchError::DegenerateRectangle(_)), "{e}");
    assert!(e.to_string().contains("collinear"), "{e}");
    // A bow-tie (corners out of order).
    let mut bow = rectangle_of(&pose.camera);
    bow.corners_px.swap(1, 2);
    let e = solve_rectangle(W, H, &bow, Focal::Solve).unwrap_err();
    assert!(e.to_string().contains("convex"), "{e}");
    // A frontal view: the focal length cannot be solved, and says so.
    let frontal = camera(DVec3::new(0.5, 0.3499, 2.5), DVec3::new(0.5, 0.35, 0.0), 0.0);
    let e = match_rectangle(W, H, &rectangle_of(&frontal), Focal::Solve).unwrap_err();
    assert!(matches!(e, CameraMatchError::FocalUndetermined { .. }), "{e}");
    assert!(e.to_string().contains("focal length cannot be determined"), "{e}");
    // … but with the focal length known the same view matches.
    let m = match_rectangle(W, H, &rectangle_of(&frontal), Focal::Known(F)).unwrap();
    assert!((m.solved.camera.center_world() - frontal.center_world()).length() < 1e-6);
    // Lines parallel in the image (a camera square to the X direction): no vanishing point.
    let lp = camera(DVec3::new(1.2, -2.6, 2.2), DVec3::new(1.2, 1.2, 0.0), 0.0);
    let lines = lines_of(&lp);
    let e = solve_lines(W, H, &lines, Focal::Solve).unwrap_err();
    assert!(matches!(e, CameraMatchError::VanishingPointAtInfinity { pair: "x_lines" }), "{e}");
    // The same line twice.
    let mut same = lines_of(&lines_poses()[0].camera);
    same.y_lines[1] = same.y_lines[0];
    let e = solve_lines(W, H, &same, Focal::Solve).unwrap_err();
    assert!(e.to_string().contains("same line"), "{e}");
}
