//! Development tool: detects and calibrates, printing the result as JSON.
use inlay_calibrate::{calibrate, detect_chessboard, BoardSize, CalibrationFlags, Chessboard, ViewInput};
use rayon::prelude::*;
fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (c, r) = args[0].split_once('x').expect("COLSxROWS");
    let size = BoardSize { cols: c.parse().expect("cols"), rows: r.parse().expect("rows") };
    let fix_aspect = std::env::var("FIX_ASPECT").is_ok();
    let t = std::time::Instant::now();
    let views: Vec<ViewInput> = args[1..]
        .par_iter()
        .map(|p| {
            let img = inlay_io::read_luma8(std::path::Path::new(p)).expect("read");
            let corners = detect_chessboard(&img, size).map_err(|e| e.to_string());
            ViewInput { image: p.clone(), width: img.width, height: img.height, corners, ids: None }
        })
        .collect();
    let t1 = t.elapsed().as_secs_f64();
    let mut views = views;
    if let Ok(path) = std::env::var("OCV_JSON") {
        let txt = std::fs::read_to_string(path).expect("json");
        let m: std::collections::HashMap<String, Vec<[f64; 2]>> = serde_json::from_str(&txt).expect("parse");
        let mut sum = glam::DVec2::ZERO;
        let mut sq = 0.0;
        let mut n = 0.0;
        for v in views.iter_mut() {
            let Some(oc) = m.get(&v.image) else { continue };
            let oc: Vec<glam::DVec2> = oc.iter().map(|p| glam::DVec2::new(p[0], p[1])).collect();
            if let Ok(mine) = &v.corners {
                let e: f64 = mine.iter().zip(&oc).map(|(a, b)| (*a - *b).length_squared()).sum::<f64>()
                    / oc.len() as f64;
                let mx = mine.iter().zip(&oc).map(|(a, b)| (*a - *b).length()).fold(0.0, f64::max);
                println!("{}: diff rms {:.3} max {:.3}", v.image, e.sqrt(), mx);
                for (a, b) in mine.iter().zip(&oc) {
                    sum += *a - *b;
                    sq += (*a - *b).length_squared();
                    n += 1.0;
                }
            }
            if std::env::var("USE_OCV").is_ok() {
                v.corners = Ok(oc);
            }
        }
        println!("mine - opencv: mean {:?} rms {:.4}", sum / n, (sq / n).sqrt());
    }
    let flags = CalibrationFlags { fix_aspect, ..Default::default() };
    let cal = calibrate(&views, Chessboard::of(size, 0.025), flags, None).expect("calibrate");
    let t2 = t.elapsed().as_secs_f64();
    println!("detect {:.3} s, total {:.3} s", t1, t2);
    println!("K {:?}\ndist {:?}\nrms {:.4} std {:?}", cal.camera.k, cal.camera.dist.0, cal.rms_px, cal.std);
    for v in &cal.views {
        println!(
            "{} found {} used {} rms {:?} {:?}",
            v.image,
            v.found,
            v.used,
            v.rms_px.map(|x| (x * 1000.0).round() / 1000.0),
            v.reason
        );
    }
}
