//! Development tool: detection rate and corner error on synthetic views under hard conditions.
use inlay_calibrate::{detect_chessboard, BoardSize};
use inlay_core::Distortion;
use inlay_testkit::chessboard::{random_cameras, render_view, Chessboard, PoseRange, RenderOptions};
fn main() {
    let board = Chessboard { cols: 9, rows: 6, square: 0.03 };
    let size = BoardSize { cols: 9, rows: 6 };
    type Case = (&'static str, [u32; 2], f64, f64, f64, f64, f64, [f64; 2]);
    let cases: Vec<Case> = vec![
        // name, size, blur, noise, gradient, k1, tilt, distance
        ("baseline", [1280, 960], 1.0, 0.02, 0.3, -0.25, 40.0, [0.45, 0.7]),
        ("blur2.5", [1280, 960], 2.5, 0.02, 0.3, -0.25, 40.0, [0.45, 0.7]),
        ("noise0.06", [1280, 960], 1.0, 0.06, 0.3, -0.25, 40.0, [0.45, 0.7]),
        ("gradient0.7", [1280, 960], 1.0, 0.02, 0.7, -0.25, 40.0, [0.45, 0.7]),
        ("tilt60", [1280, 960], 1.0, 0.02, 0.3, -0.25, 60.0, [0.45, 0.7]),
        ("far", [1280, 960], 1.0, 0.02, 0.3, -0.25, 40.0, [1.2, 1.6]),
        ("k1-0.45", [1280, 960], 1.0, 0.02, 0.3, -0.45, 40.0, [0.4, 0.6]),
        ("small640", [640, 480], 1.0, 0.02, 0.3, -0.25, 50.0, [0.9, 1.3]),
        ("big4000", [4000, 3000], 2.0, 0.02, 0.3, -0.2, 40.0, [0.5, 0.8]),
    ];
    for (name, sz, blur, noise, grad, k1, tilt, dist) in cases {
        let f = 0.86 * sz[0] as f64;
        let range = PoseRange { distance: dist, max_tilt_deg: tilt, max_roll_deg: 30.0, margin_px: 10.0 };
        let n = if sz[0] > 2000 { 2 } else { 8 };
        let cams = random_cameras(
            n,
            sz,
            [f, f, sz[0] as f64 / 2.0, sz[1] as f64 / 2.0],
            Distortion([k1, 0.05, 0.0, 0.0, 0.0]),
            &board,
            &range,
            5,
        );
        let (mut found, mut sq, mut cnt, mut t) = (0, 0.0, 0.0, 0.0);
        let mut reasons = Vec::new();
        for (i, c) in cams.iter().enumerate() {
            let opts = RenderOptions {
                blur_sigma: blur,
                noise_sigma: noise,
                illumination_gradient: grad,
                seed: i as u64,
                ..Default::default()
            };
            let v = render_view(c, &board, &opts);
            let t0 = std::time::Instant::now();
            let r = detect_chessboard(&v.image, size);
            t += t0.elapsed().as_secs_f64();
            match r {
                Ok(cs) => {
                    found += 1;
                    for (a, b) in cs.iter().zip(&v.corners) {
                        sq += (*a - *b).length_squared();
                        cnt += 1.0;
                    }
                }
                Err(e) => reasons.push(e.to_string()),
            }
        }
        println!(
            "{name:12} found {found}/{} rms {:.4} px, {:.1} ms/view {:?}",
            cams.len(),
            (sq / cnt).sqrt(),
            1e3 * t / cams.len() as f64,
            reasons
        );
    }
}
