//! Development tool: runs the detector on images and prints the result.
use inlay_calibrate::{detect_chessboard, BoardSize};
fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (c, r) = args[0].split_once('x').expect("COLSxROWS");
    let size = BoardSize { cols: c.parse().expect("cols"), rows: r.parse().expect("rows") };
    for p in &args[1..] {
        let img = inlay_io::read_luma8(std::path::Path::new(p)).expect("read");
        let t = std::time::Instant::now();
        let res = detect_chessboard(&img, size);
        let dt = t.elapsed().as_secs_f64() * 1e3;
        match res {
            Ok(c) => println!("{p}: ok {:.1} ms first {:.2?} last {:.2?}", dt, c[0], c[c.len() - 1]),
            Err(e) => println!("{p}: FAIL {e} ({dt:.1} ms)"),
        }
    }
}
