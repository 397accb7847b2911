//! Development tool: corner error of the detector against a `ground_truth.json` written by
//! `shared/peers/make_chessboard_views.py` (for side-by-side comparison with OpenCV).
use inlay_calibrate::{detect_chessboard, BoardSize};
fn main() {
    let dir = std::path::PathBuf::from(std::env::args().nth(1).expect("DIR"));
    let gt: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("ground_truth.json")).expect("gt"))
            .expect("json");
    let size = BoardSize {
        cols: gt["cols"].as_u64().unwrap_or(9) as usize,
        rows: gt["rows"].as_u64().unwrap_or(6) as usize,
    };
    let (mut sum, mut sq, mut max, mut n) = (0.0, 0.0, 0.0f64, 0.0);
    let t = std::time::Instant::now();
    for v in gt["views"].as_array().expect("views") {
        let name = v["image"].as_str().expect("image");
        let img = inlay_io::read_luma8(&dir.join(name)).expect("read");
        let truth: Vec<glam::DVec2> = v["corners_px"]
            .as_array()
            .expect("corners")
            .iter()
            .map(|p| glam::DVec2::new(p[0].as_f64().unwrap_or(0.0), p[1].as_f64().unwrap_or(0.0)))
            .collect();
        match detect_chessboard(&img, size) {
            Ok(c) => {
                for (a, b) in c.iter().zip(&truth) {
                    let e = (*a - *b).length();
                    sum += e;
                    sq += e * e;
                    max = max.max(e);
                    n += 1.0;
                }
            }
            Err(e) => println!("{name}: {e}"),
        }
    }
    println!(
        "corners {n}: mean {:.4} px, rms {:.4} px, max {:.4} px ({:.3} s)",
        sum / n,
        (sq / n).sqrt(),
        max,
        t.elapsed().as_secs_f64()
    );
}
