//! Analysis tool (not run by tests): the "fx on opencv_stereo_9x6" study in BENCHMARKS.md.
//!
//! ```text
//! fx_study dump OUT.json IMAGES...          inlay's corners per image (basename → [[x, y]; n])
//! fx_study calib CORNERS.json [--fix-aspect] [--truth GT.json] [--loo] [--drop a.jpg,b.jpg]
//!                                           inlay's solver on a corner set: K, σ, per-view RMS,
//!                                           leave-one-out fx
//! fx_study synth OUTDIR N SEED BLUR NOISE [RIM]
//!                                           testkit views mimicking the OpenCV left set
//!                                           (640×480, K 535/535/342/235, k1 −0.29), PNG +
//!                                           ground_truth.json (K, dist, corners_px). RIM > 0:
//!                                           a dark rim hides the board beyond RIM squares
//!                                           outside the first row and column of corners (like
//!                                           the clipboard edge next to left02's outer row).
//! fx_study gt CORNERS.json GT.json          corner error against the ground truth
//! ```
//! Board 9×6, 0.025 m throughout. The JSON corner files are also written by
//! `tools/fx_opencv_study.py` (OpenCV's corners), so both corner sets go through one solver.
use std::collections::BTreeMap;
use std::path::Path;

use glam::DVec2;
use inlay_calibrate::{
    calibrate, detect_chessboard, BoardSize, Calibration, CalibrationFlags, Chessboard, ViewInput,
};
use inlay_core::Distortion;
use inlay_testkit::chessboard::{board_point, random_cameras, render_view, PoseRange, RenderOptions};
use rayon::prelude::*;

const SIZE: BoardSize = BoardSize { cols: 9, rows: 6 };
const SQUARE: f64 = 0.025;
/// Camera of the synthetic set: close to the fit of the real left views.
const SYNTH_K: [f64; 4] = [535.0, 535.0, 342.0, 235.0];
const SYNTH_DIST: [f64; 5] = [-0.29, 0.08, 0.0, 0.0, 0.0];

type Corners = BTreeMap<String, Vec<[f64; 2]>>;

fn read_corners(path: &str) -> Corners {
    serde_json::from_str(&std::fs::read_to_string(path).expect("read corners")).expect("corners json")
}

fn to_vec(c: &[[f64; 2]]) -> Vec<DVec2> {
    c.iter().map(|p| DVec2::new(p[0], p[1])).collect()
}

fn run(set: &[(String, Vec<DVec2>)], fix_aspect: bool) -> Calibration {
    let views: Vec<ViewInput> = set
        .iter()
        .map(|(n, c)| ViewInput {
            image: n.clone(),
            width: 640,
            height: 480,
            corners: Ok(c.clone()),
            ids: None,
        })
        .collect();
    let flags = CalibrationFlags { fix_aspect, ..Default::default() };
    calibrate(&views, Chessboard::of(SIZE, SQUARE), flags, None).expect("calibrate")
}

fn line(c: &Calibration) -> String {
    let k = &c.camera.k;
    format!(
        "fx {:.3} (σ {:.3}) fy {:.3} cx {:.3} (σ {:.3}) cy {:.3} (σ {:.3}) k1 {:.4} k2 {:.4} k3 {:.4} rms {:.4}",
        k[0][0],
        c.std.fx.unwrap_or(f64::NAN),
        k[1][1],
        k[0][2],
        c.std.cx.unwrap_or(f64::NAN),
        k[1][2],
        c.std.cy.unwrap_or(f64::NAN),
        c.camera.dist.0[0],
        c.camera.dist.0[1],
        c.camera.dist.0[4],
        c.rms_px
    )
}

/// A testkit view (sharp, noise-free) with a dark rim painted over the board beyond `rim`
/// squares outside corner row 0 (board y > rim·s) and column 0 (x < −rim·s), 4×4 supersampled,
/// then blurred, lit, noised and quantised like `render_view`.
fn rimmed_view(
    cam: &inlay_core::PinholeCamera,
    board: &Chessboard,
    opts: &RenderOptions,
    rim: f64,
) -> inlay_testkit::chessboard::SyntheticView {
    let sharp = render_view(cam, board, &RenderOptions { blur_sigma: 0.0, noise_sigma: 0.0, ..*opts });
    let (w, h) = (sharp.image.width, sharp.image.height);
    let mut g = inlay_calibrate::gray::to_f32(&sharp.image);
    let lim = rim * board.square;
    for y in 0..h {
        for x in 0..w {
            let mut cover = 0.0;
            for sy in 0..4 {
                for sx in 0..4 {
                    let p =
                        DVec2::new(x as f64 - 0.375 + 0.25 * sx as f64, y as f64 - 0.375 + 0.25 * sy as f64);
                    if board_point(cam, p).is_some_and(|b| b.y > lim || b.x < -lim) {
                        cover += 1.0 / 16.0;
                    }
                }
            }
            let v = &mut g.data[y * w + x];
            *v = (*v as f64 * (1.0 - cover) + 0.15 * cover) as f32;
        }
    }
    let g = inlay_calibrate::gray::gaussian_blur(&g, opts.blur_sigma as f32);
    let mut rng = inlay_core::rng::Pcg32::new(opts.seed, 0x5eed);
    let data = g
        .data
        .iter()
        .map(|&v| {
            ((v as f64 + opts.noise_sigma * rng.next_gaussian()) * 255.0).round().clamp(0.0, 255.0) as u8
        })
        .collect();
    inlay_testkit::chessboard::SyntheticView {
        image: inlay_core::Image { width: w, height: h, data },
        ..sharp
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let has = |f: &str| args.iter().any(|a| a == f);
    let value = |f: &str| args.iter().position(|a| a == f).and_then(|i| args.get(i + 1)).cloned();
    match args.first().map(String::as_str) {
        Some("dump") => {
            let out: Corners = args[2..]
                .par_iter()
                .filter_map(|p| {
                    let img = inlay_io::read_luma8(Path::new(p)).expect("read image");
                    let name = Path::new(p).file_name()?.to_string_lossy().to_string();
                    match detect_chessboard(&img, SIZE) {
                        Ok(c) => Some((name, c.iter().map(|q| [q.x, q.y]).collect())),
                        Err(e) => {
                            eprintln!("{name}: {e}");
                            None
                        }
                    }
                })
                .collect();
            std::fs::write(&args[1], serde_json::to_string(&out).expect("json")).expect("write");
        }
        Some("calib") => {
            let corners = read_corners(&args[1]);
            let drop: Vec<String> =
                value("--drop").map(|s| s.split(',').map(String::from).collect()).unwrap_or_default();
            let set: Vec<(String, Vec<DVec2>)> = corners
                .iter()
                .filter(|(n, _)| !drop.contains(n))
                .map(|(n, c)| (n.clone(), to_vec(c)))
                .collect();
            let fix_aspect = has("--fix-aspect");
            let cal = run(&set, fix_aspect);
            println!("all {}: {}", set.len(), line(&cal));
            for v in &cal.views {
                println!("  {} rms {:.3} used {}", v.image, v.rms_px.unwrap_or(f64::NAN), v.used);
            }
            if let Some(gt) = value("--truth") {
                let gt: serde_json::Value =
                    serde_json::from_str(&std::fs::read_to_string(gt).expect("gt")).expect("gt json");
                let fx = gt["K"][0][0].as_f64().unwrap_or(f64::NAN);
                let e = cal.camera.k[0][0] - fx;
                println!("  fx error {e:+.3} px ({:+.3} %)", 100.0 * e / fx);
            }
            if has("--loo") {
                let mut fxs = vec![];
                for i in 0..set.len() {
                    let sub: Vec<_> =
                        set.iter().enumerate().filter(|(j, _)| *j != i).map(|(_, v)| v.clone()).collect();
                    let c = run(&sub, fix_aspect);
                    println!("  without {}: {}", set[i].0, line(&c));
                    fxs.push(c.camera.k[0][0]);
                }
                let n = fxs.len() as f64;
                let mean = fxs.iter().sum::<f64>() / n;
                let spread = fxs.iter().map(|f| (f - mean).powi(2)).sum::<f64>();
                // Jackknife standard error of fx.
                let jack = ((n - 1.0) / n * spread).sqrt();
                let (lo, hi) =
                    fxs.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &f| (a.min(f), b.max(f)));
                println!("  leave-one-out fx: min {lo:.3} max {hi:.3} mean {mean:.3}, jackknife σ {jack:.3}");
            }
        }
        Some("synth") => {
            let dir = Path::new(&args[1]);
            let n: usize = args[2].parse().expect("N");
            let seed: u64 = args[3].parse().expect("SEED");
            let blur: f64 = args[4].parse().expect("BLUR");
            let noise: f64 = args[5].parse().expect("NOISE");
            let rim: f64 = args.get(6).map(|r| r.parse().expect("RIM")).unwrap_or(0.0);
            std::fs::create_dir_all(dir).expect("out dir");
            let board = Chessboard { cols: SIZE.cols, rows: SIZE.rows, square: SQUARE };
            // Dark/white levels 25/240 and distances and tilts like the real set: squares of 20–45 px, boards turned up to 50°.
            let range =
                PoseRange { distance: [0.33, 0.5], max_tilt_deg: 50.0, max_roll_deg: 30.0, margin_px: 15.0 };
            let cams = random_cameras(n, [640, 480], SYNTH_K, Distortion(SYNTH_DIST), &board, &range, seed);
            let views: Vec<serde_json::Value> = cams
                .par_iter()
                .enumerate()
                .map(|(i, cam)| {
                    let opts = RenderOptions {
                        blur_sigma: blur,
                        noise_sigma: noise,
                        illumination_gradient: 0.2,
                        levels: [0.1, 0.94, 0.45],
                        seed: seed * 1000 + i as u64,
                        ..Default::default()
                    };
                    let v = if rim > 0.0 {
                        rimmed_view(cam, &board, &opts, rim)
                    } else {
                        render_view(cam, &board, &opts)
                    };
                    let name = format!("view_{i:02}.png");
                    let rgb = v.image.map(|&g| [g, g, g]);
                    inlay_io::write_rgb8(&dir.join(&name), &rgb).expect("write png");
                    let c: Vec<[f64; 2]> = v.corners.iter().map(|p| [p.x, p.y]).collect();
                    serde_json::json!({ "image": name, "corners_px": c })
                })
                .collect();
            let gt = serde_json::json!({
                "K": [[SYNTH_K[0], 0.0, SYNTH_K[2]], [0.0, SYNTH_K[1], SYNTH_K[3]], [0.0, 0.0, 1.0]],
                "dist": SYNTH_DIST, "cols": SIZE.cols, "rows": SIZE.rows, "square": SQUARE,
                "blur": blur, "noise": noise, "views": views,
            });
            std::fs::write(dir.join("ground_truth.json"), gt.to_string()).expect("write gt");
            println!("{} views in {}", cams.len(), dir.display());
        }
        Some("gt") => {
            let corners = read_corners(&args[1]);
            let gt: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(&args[2]).expect("gt")).expect("gt json");
            let (mut sum, mut sq, mut n, mut max) = (DVec2::ZERO, 0.0, 0.0, 0.0f64);
            for v in gt["views"].as_array().expect("views") {
                let name = v["image"].as_str().unwrap_or("").replace(".png", "");
                let Some((_, c)) = corners.iter().find(|(k, _)| k.starts_with(&name)) else {
                    println!("  {name}: not detected");
                    continue;
                };
                for (p, t) in c.iter().zip(v["corners_px"].as_array().expect("corners")) {
                    let d = DVec2::new(p[0], p[1])
                        - DVec2::new(t[0].as_f64().unwrap_or(0.0), t[1].as_f64().unwrap_or(0.0));
                    sum += d;
                    sq += d.length_squared();
                    max = max.max(d.length());
                    n += 1.0;
                }
            }
            println!("corners {n}: mean offset {:.4?} rms {:.4} max {:.4}", sum / n, (sq / n).sqrt(), max);
        }
        _ => eprintln!("usage: see the header of examples/fx_study.rs"),
    }
}
