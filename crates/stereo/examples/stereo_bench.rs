//! Times `inlay_stereo::reconstruct` on the rendered 640×480 fixture of the tests (128
//! disparities), and writes the rectified pair (`rect_left.png`, `rect_right.png`), inlay's
//! depth and the truth depth (`depth_inlay.f32`, `depth_truth.f32`: raw little-endian f32
//! rows, 0 = none) and `bench.json` for the OpenCV comparison (`benches/stereo_opencv.py`).
//!
//! `cargo run --release -p inlay-stereo --example stereo_bench [-- OUT_DIR [RUNS]]`

#[path = "../tests/common/mod.rs"]
mod common;

use inlay_stereo::{reconstruct, SgmParams, View};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let out = args.get(1).map(std::path::PathBuf::from).unwrap_or_else(|| common::fixture_dir("bench"));
    let runs: usize = args.get(2).and_then(|r| r.parse().ok()).unwrap_or(5);
    std::fs::create_dir_all(&out).unwrap();
    let scene = common::write_assets(&out);
    let (lc, rc) = common::cameras(640, 480, 600.0);
    let (left, _) = common::render_view(&out, &scene, &lc, 4);
    let (right, _) = common::render_view(&out, &scene, &rc, 4);
    let params = SgmParams::default();
    let mut best = f64::INFINITY;
    let mut rec = None;
    for run in 0..runs {
        let t = std::time::Instant::now();
        let c0 = cpu_s();
        let r = reconstruct(&left, &right, &lc, &rc, &params).unwrap();
        let s = t.elapsed().as_secs_f64();
        eprintln!(
            "run {run}: {:.3} s wall, {:.3} s CPU; {:?} {:?}",
            s,
            cpu_s() - c0,
            r.timings,
            r.disparity.timings
        );
        best = best.min(s);
        rec = Some(r);
    }
    let rec = rec.unwrap();
    let (_, truth) = common::render_view(&out, &scene, &rec.rect.rectified_camera(View::Left), 4);
    let (w, h) = (rec.rect.width, rec.rect.height);
    let img = |v: &inlay_stereo::RectifiedView| {
        v.image.map(|c| c.to_array().map(inlay_core::color::linear_to_srgb8))
    };
    inlay_io::write_rgb8(&out.join("rect_left.png"), &img(&rec.left)).unwrap();
    inlay_io::write_rgb8(&out.join("rect_right.png"), &img(&rec.right)).unwrap();
    // Raw little-endian f32 rows (W×H; 0 = no depth) for the comparison script.
    let raw = |v: &[f32]| {
        v.iter().flat_map(|z| if z.is_finite() { *z } else { 0.0 }.to_le_bytes()).collect::<Vec<u8>>()
    };
    std::fs::write(out.join("depth_inlay.f32"), raw(&rec.depth)).unwrap();
    std::fs::write(out.join("depth_truth.f32"), raw(&truth)).unwrap();
    let json = serde_json::json!({
        "width": w, "height": h, "disparities": params.disparities,
        "focal_px": rec.rect.focal_px, "baseline_m": rec.rect.baseline_m,
        "best_s": best, "threads": rayon::current_num_threads(),
    });
    std::fs::write(out.join("bench.json"), json.to_string()).unwrap();
    println!("{json}");
}

/// This process's CPU time (user + system), seconds, from /proc/self/stat.
fn cpu_s() -> f64 {
    let text = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = text.rsplit_once(')').map(|(_, r)| r).unwrap_or("");
    let f: Vec<f64> = after.split_whitespace().filter_map(|v| v.parse().ok()).collect();
    // Fields 14 and 15 (utime, stime): the 11th and 12th numbers after the command name
    // (field 3, the state, is not a number).
    (f.get(10).copied().unwrap_or(0.0) + f.get(11).copied().unwrap_or(0.0)) / 100.0
}
