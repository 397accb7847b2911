//! Debevec's Memorial Church bracket (16 exposures, `../shared/data/hdr/memorial_church/`)
//! against the reference radiance map distributed with it. Skipped when the data are absent.

use std::path::{Path, PathBuf};

use inlay_core::color::luminance;
use inlay_hdr::exposure::parse_times;
use inlay_hdr::{merge, recover_response, Bracket, Exposure, MergeOptions, ResponseMethod, ResponseOptions};

/// The bracket's folder, or `None` after printing why the test skips.
fn memorial_dir() -> Option<PathBuf> {
    let times = inlay_testkit::shared::find_or_skip("data/hdr/memorial_church/shutter_times.txt")?;
    times.parent().map(PathBuf::from)
}

fn load(dir: &Path) -> Bracket {
    let text = std::fs::read_to_string(dir.join("shutter_times.txt")).unwrap();
    let names: Vec<String> = (61..=76).map(|i| format!("memorial{i:04}.png")).collect();
    let times = parse_times(&text).unwrap().for_images(&names).unwrap();
    let exposures = names
        .iter()
        .zip(&times)
        .map(|(n, &t)| Exposure {
            name: n.clone(),
            image: inlay_io::read_rgb8(&dir.join(n)).unwrap(),
            exposure: t,
        })
        .collect();
    Bracket::new(exposures).unwrap()
}

/// Pearson correlation of log luminance over pixels where both maps are positive and finite.
fn log_lum_correlation(
    a: &inlay_core::Image<inlay_core::Rgb>,
    b: &inlay_core::Image<inlay_core::Rgb>,
) -> f64 {
    let pairs: Vec<(f64, f64)> = a
        .data
        .iter()
        .zip(&b.data)
        .map(|(p, q)| (luminance(*p) as f64, luminance(*q) as f64))
        .filter(|(x, y)| x.is_finite() && y.is_finite() && *x > 0.0 && *y > 0.0)
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    let n = pairs.len() as f64;
    let (mx, my) = pairs.iter().fold((0.0, 0.0), |(sx, sy), (x, y)| (sx + x / n, sy + y / n));
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (x, y) in &pairs {
        sxy += (x - mx) * (y - my);
        sxx += (x - mx) * (x - mx);
        syy += (y - my) * (y - my);
    }
    sxy / (sxx * syy).sqrt()
}

#[test]
fn memorial_matches_reference() {
    let Some(dir) = memorial_dir() else { return };
    let reference = inlay_io::read_rgb(&dir.join("reference_radiance_map/memorial.hdr")).unwrap();
    let b = load(&dir);
    assert_eq!((b.width, b.height), (reference.width, reference.height));
    for method in [ResponseMethod::Debevec, ResponseMethod::Robertson] {
        let t0 = std::time::Instant::now();
        let resp = recover_response(&b, &ResponseOptions { method, ..Default::default() }).unwrap();
        let t1 = t0.elapsed();
        let map = merge(&b, &resp, &MergeOptions::default()).unwrap();
        let t2 = t0.elapsed();
        let r = log_lum_correlation(&map.radiance, &reference);
        println!(
            "{}: log-luminance correlation {r:.4}; recover {:.1} ms, merge {:.1} ms; {:?}",
            method.name(),
            t1.as_secs_f64() * 1e3,
            (t2 - t1).as_secs_f64() * 1e3,
            map.stats
        );
        assert!(r >= 0.99, "{}: correlation {r}", method.name());
    }
}

/// Translates an image so that content at (x, y) moves to (x + dx, y + dy) (edges repeated).
fn shifted(img: &inlay_core::Image<[u8; 3]>, dx: i32, dy: i32) -> inlay_core::Image<[u8; 3]> {
    let (w, h) = (img.width as i32, img.height as i32);
    let mut out = img.clone();
    for y in 0..h {
        for x in 0..w {
            let (sx, sy) = ((x - dx).clamp(0, w - 1), (y - dy).clamp(0, h - 1));
            *out.get_mut(x as usize, y as usize) = *img.get(sx as usize, sy as usize);
        }
    }
    out
}

#[test]
fn mtb_recovers_shifts_of_the_darkest_and_brightest_frames() {
    let Some(dir) = memorial_dir() else { return };
    let mut b = load(&dir);
    // Sorted order: frame 0 is 1/1024 s (nearly black), frame 15 is 32 s (mostly white).
    let shifts = [(0usize, (-4i32, 1i32)), (3, (2, -3)), (12, (5, 2)), (15, (3, -2))];
    for &(j, (dx, dy)) in &shifts {
        let img = shifted(&b.frames[j].exposure.image, dx, dy);
        b.frames[j].exposure.image = img;
    }
    let t0 = std::time::Instant::now();
    let offsets = b.align();
    println!("MTB on 16 frames: {:.1} ms; offsets {offsets:?}", t0.elapsed().as_secs_f64() * 1e3);
    for (j, o) in offsets.iter().enumerate() {
        // Content moved by (dx, dy) is found at reference pixel + (dx, dy). The 1/1024 s frame
        // has 90 % of its pixels within a few codes of the black level: ±1 px there.
        let want = shifts.iter().find(|s| s.0 == j).map_or((0, 0), |s| s.1);
        let tol = if j == 0 { 1 } else { 0 };
        assert!((o.0 - want.0).abs() <= tol && (o.1 - want.1).abs() <= tol, "frame {j}: {o:?} vs {want:?}");
    }
}
