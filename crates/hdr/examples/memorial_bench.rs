//! Times response recovery + merge on Debevec's Memorial Church bracket.
//!
//! `cargo run --release -p inlay-hdr --example memorial_bench [-- DIR [RUNS]]`; DIR defaults to
//! `../shared/data/hdr/memorial_church`. Prints one JSON line (milliseconds, best and median of
//! RUNS), comparable with `shared/peers/hdr_opencv.py merge --methods debevec`.

use std::path::PathBuf;
use std::time::Instant;

use inlay_hdr::exposure::parse_times;
use inlay_hdr::{merge, recover_response, Bracket, Exposure, MergeOptions, ResponseMethod, ResponseOptions};

fn main() {
    let mut args = std::env::args().skip(1);
    let dir = args.next().map(PathBuf::from).unwrap_or_else(|| {
        let shared = inlay_testkit::shared::shared_dir().unwrap_or_else(|why| {
            eprintln!("{why}; or give the bracket's folder as the first argument");
            std::process::exit(2);
        });
        shared.join("data/hdr/memorial_church")
    });
    let runs: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(9);
    let text = match std::fs::read_to_string(dir.join("shutter_times.txt")) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("{}: {e}", dir.display());
            std::process::exit(2);
        }
    };
    let names: Vec<String> = (61..=76).map(|i| format!("memorial{i:04}.png")).collect();
    let times = parse_times(&text).and_then(|t| t.for_images(&names)).unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(2)
    });
    let t0 = Instant::now();
    let exposures: Vec<Exposure> = names
        .iter()
        .zip(&times)
        .map(|(n, &t)| {
            let image = inlay_io::read_rgb8(&dir.join(n)).unwrap_or_else(|e| {
                eprintln!("{e}");
                std::process::exit(2)
            });
            Exposure { name: n.clone(), image, exposure: t }
        })
        .collect();
    let load_ms = t0.elapsed().as_secs_f64() * 1e3;
    let bracket = Bracket::new(exposures).unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(2)
    });
    let stats = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        (v[0], v[v.len() / 2])
    };
    for method in [ResponseMethod::Debevec, ResponseMethod::Robertson] {
        let (mut cal, mut mer, mut tot) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..runs {
            let t0 = Instant::now();
            let resp = recover_response(&bracket, &ResponseOptions { method, ..Default::default() })
                .unwrap_or_else(|e| {
                    eprintln!("{e}");
                    std::process::exit(2)
                });
            let t1 = t0.elapsed().as_secs_f64() * 1e3;
            let map = merge(&bracket, &resp, &MergeOptions::default()).unwrap_or_else(|e| {
                eprintln!("{e}");
                std::process::exit(2)
            });
            let t2 = t0.elapsed().as_secs_f64() * 1e3;
            std::hint::black_box(map);
            cal.push(t1);
            mer.push(t2 - t1);
            tot.push(t2);
        }
        let ((cb, cm), (mb, mm), (tb, tm)) = (stats(cal), stats(mer), stats(tot));
        println!(
            "{{\"tool\":\"inlay\",\"method\":\"{}\",\"runs\":{runs},\"load_ms\":{load_ms:.1},\"threads\":{},\
             \"calibrate_ms\":{{\"best\":{cb:.1},\"median\":{cm:.1}}},\"merge_ms\":{{\"best\":{mb:.1},\"median\":{mm:.1}}},\
             \"total_ms\":{{\"best\":{tb:.1},\"median\":{tm:.1}}}}}",
            method.name(),
            rayon::current_num_threads()
        );
    }
}
