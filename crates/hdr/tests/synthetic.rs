//! Known-answer tests on synthetic brackets: a radiance map made here, photographed through a
//! known S-shaped response with noise, quantisation and a one-pixel shake between frames.

use inlay_core::rng::Pcg32;
use inlay_core::{Image, Rgb};
use inlay_hdr::merge::{FLAG_CLIPPED, FLAG_GHOST};
use inlay_hdr::{merge, recover_response, Bracket, Exposure, MergeOptions, ResponseMethod, ResponseOptions};

/// Frame size.
const W: usize = 192;
const H: usize = 128;
/// Border of the truth map beyond the frame, so shifted frames stay inside it.
const PAD: usize = 8;
/// S-curve contrast per channel: y = 1 / (1 + (X / 0.18)^-c).
const CONTRAST: [f64; 3] = [1.3, 1.5, 1.7];
const NOISE_DN: f64 = 0.5;
const STOPS: f64 = 2.0;
const FRAMES: usize = 7;

fn curve(x: f64, c: f64) -> f64 {
    if x <= 0.0 {
        0.0
    } else {
        1.0 / (1.0 + (x / 0.18).powf(-c))
    }
}

/// Truth radiance, (W + 2 PAD) × (H + 2 PAD): 8-pixel tiles of log-uniform radiance over four
/// decades with tints, a smooth modulation, and an optional unrecoverable hot spot.
fn truth(seed: u64, sun: bool) -> Image<Rgb> {
    let (tw, th) = (W + 2 * PAD, H + 2 * PAD);
    let mut rng = Pcg32::new(seed, 7);
    let tiles_x = tw.div_ceil(8);
    let tiles_y = th.div_ceil(8);
    let tiles: Vec<Rgb> = (0..tiles_x * tiles_y)
        .map(|_| {
            let level = 10f64.powf(-3.0 + 4.0 * rng.next_f64());
            let tint = [0.5 + 0.5 * rng.next_f64(), 0.5 + 0.5 * rng.next_f64(), 0.5 + 0.5 * rng.next_f64()];
            Rgb::new((level * tint[0]) as f32, (level * tint[1]) as f32, (level * tint[2]) as f32)
        })
        .collect();
    let mut img = Image::new(tw, th, Rgb::ZERO);
    for y in 0..th {
        for x in 0..tw {
            let m = 0.75 + 0.25 * (x as f32 / 5.3).sin() * (y as f32 / 3.7).cos();
            let mut v = tiles[(y / 8) * tiles_x + x / 8] * m;
            if sun {
                let (dx, dy) = (x as f32 - 150.0, y as f32 - 30.0);
                if dx * dx + dy * dy <= 16.0 {
                    v = Rgb::splat(1.0e4);
                }
            }
            *img.get_mut(x, y) = v;
        }
    }
    img
}

/// Frame j's camera shake: one pixel per frame in x, alternating in y.
fn shake(j: usize) -> (i32, i32) {
    (j as i32 - 3, (j % 2) as i32)
}

fn times() -> Vec<f64> {
    // The truth's median luminance is ~0.03; centre the bracket on it.
    (0..FRAMES).map(|j| 6.0 * 2f64.powf(STOPS * (j as f64 - (FRAMES as f64 - 1.0) / 2.0))).collect()
}

/// Photographs the truth: frame j pixel (x, y) sees truth at (x + PAD + shake_x, y + PAD + shake_y).
fn photograph(e: &Image<Rgb>, t: f64, s: (i32, i32), rng: &mut Pcg32) -> Image<[u8; 3]> {
    let mut img = Image::new(W, H, [0u8; 3]);
    for y in 0..H {
        for x in 0..W {
            let p = *e.get((x as i32 + PAD as i32 + s.0) as usize, (y as i32 + PAD as i32 + s.1) as usize);
            let mut out = [0u8; 3];
            for c in 0..3 {
                let z = 255.0 * curve(p[c] as f64 * t, CONTRAST[c]) + NOISE_DN * rng.next_gaussian();
                out[c] = z.round().clamp(0.0, 255.0) as u8;
            }
            *img.get_mut(x, y) = out;
        }
    }
    img
}

fn bracket(e: &Image<Rgb>, shaken: bool, seed: u64) -> Bracket {
    let mut rng = Pcg32::new(seed, 11);
    let exposures = times()
        .iter()
        .enumerate()
        .map(|(j, &t)| Exposure {
            name: format!("frame{j}"),
            image: photograph(e, t, if shaken { shake(j) } else { (0, 0) }, &mut rng),
            exposure: t,
        })
        .collect();
    Bracket::new(exposures).unwrap()
}

/// Median relative error after one scale factor (fitted in log space), over channels that
/// some frame saw unclipped, in the region every frame covers.
/// `origin` is the shake of the reference frame (the merged map is in its pixel grid).
fn median_rel_error(
    rec: &Image<Rgb>,
    e: &Image<Rgb>,
    b: &Bracket,
    border: usize,
    origin: (i32, i32),
) -> (f64, f64) {
    let mut pairs = Vec::new();
    for y in border..H - border {
        for x in border..W - border {
            let t = *e.get(
                (x as i32 + PAD as i32 + origin.0) as usize,
                (y as i32 + PAD as i32 + origin.1) as usize,
            );
            let r = *rec.get(x, y);
            for c in 0..3 {
                let seen = (0..b.len()).any(|j| b.code(j, x, y).is_some_and(|p| (3..=252).contains(&p[c])));
                if seen && t[c] > 0.0 && r[c] > 0.0 {
                    pairs.push((r[c] as f64, t[c] as f64));
                }
            }
        }
    }
    let log_s = pairs.iter().map(|(r, t)| t.ln() - r.ln()).sum::<f64>() / pairs.len() as f64;
    let s = log_s.exp();
    let mut rel: Vec<f64> = pairs.iter().map(|(r, t)| (s * r - t).abs() / t).collect();
    rel.sort_by(f64::total_cmp);
    (rel[rel.len() / 2], s)
}

/// RMS of the recovered ln X(z) minus the truth, for z in 10..=245, after removing the mean.
fn response_log_rms(resp: &inlay_hdr::Response, c: usize) -> f64 {
    let truth_g = |z: usize| {
        let y = z as f64 / 255.0;
        (0.18f64 * (y / (1.0 - y)).powf(1.0 / CONTRAST[c])).ln()
    };
    let d: Vec<f64> = (10..=245).map(|z| resp.log_exposure[c][z] - truth_g(z)).collect();
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    (d.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / d.len() as f64).sqrt()
}

#[test]
fn debevec_recovers_radiance_from_shaken_bracket() {
    let e = truth(1, false);
    let mut b = bracket(&e, true, 2);
    let offsets = b.align();
    // Reference = middle frame (3): frame j's offset is shake(j) − shake(3) ... with the sign of
    // "reference pixel p lies at p + offset in frame j": frame j shows truth(p' + shake_j), so
    // p' = p + shake_ref − shake_j.
    for (j, o) in offsets.iter().enumerate() {
        let (s, r) = (shake(j), shake(3));
        assert_eq!(*o, (r.0 - s.0, r.1 - s.1), "frame {j}");
    }
    let resp = recover_response(&b, &ResponseOptions::default()).unwrap();
    let map = merge(&b, &resp, &MergeOptions::default()).unwrap();
    let (err, scale) = median_rel_error(&map.radiance, &e, &b, b.max_offset(), shake(3));
    println!("debevec: median relative error {:.4} % (scale {scale:.4})", err * 100.0);
    // The response itself: ln X(z) vs the truth up to the gauge, for z in 10..=245.
    for c in 0..3 {
        let rms = response_log_rms(&resp, c);
        println!("channel {c}: response log RMS {rms:.4}");
        assert!(rms < 0.01, "channel {c}: log RMS {rms}");
    }
    assert!(err < 0.005, "median relative error {err}");
}

#[test]
fn without_alignment_the_shake_costs_accuracy() {
    let e = truth(1, false);
    let b = bracket(&e, true, 2);
    let resp = recover_response(&b, &ResponseOptions::default()).unwrap();
    let map = merge(&b, &resp, &MergeOptions::default()).unwrap();
    let (err, _) = median_rel_error(&map.radiance, &e, &b, 4, (0, 0));
    println!("unaligned: median relative error {:.3} %", err * 100.0);
    assert!(err > 0.01, "{err}");
}

#[test]
fn robertson_recovers_radiance() {
    let e = truth(3, false);
    let mut b = bracket(&e, true, 4);
    b.align();
    let opts = ResponseOptions { method: ResponseMethod::Robertson, ..Default::default() };
    let resp = recover_response(&b, &opts).unwrap();
    let map = merge(&b, &resp, &MergeOptions::default()).unwrap();
    let (err, _) = median_rel_error(&map.radiance, &e, &b, b.max_offset(), shake(3));
    println!("robertson: median relative error {:.4} %, {:?} iterations", err * 100.0, resp.iterations);
    for c in 0..3 {
        println!("channel {c}: response log RMS {:.4}", response_log_rms(&resp, c));
    }
    assert!(err < 0.01, "median relative error {err}");
}

#[test]
fn clipped_sun_is_flagged() {
    let e = truth(5, true);
    let b = bracket(&e, false, 6);
    let resp = recover_response(&b, &ResponseOptions::default()).unwrap();
    let map = merge(&b, &resp, &MergeOptions::default()).unwrap();
    // The disc of radius 4 around (150, 30) in truth coordinates → (142, 22) in the frame.
    assert_eq!(*map.flags.get(142, 22) & FLAG_CLIPPED, FLAG_CLIPPED);
    assert!(map.stats.clipped_pixels >= 40 && map.stats.clipped_pixels <= 60, "{:?}", map.stats);
    // The flagged value is a lower bound: below the truth, but far above everything else.
    let v = map.radiance.get(142, 22).max_element();
    assert!(v.is_finite() && v > 1.0, "{v}");
}

#[test]
fn deghost_takes_moving_object_from_reference() {
    let e = truth(7, false);
    let mut b = bracket(&e, false, 8);
    // A bright object crosses frame 5 (sorted order = input order here) only.
    for y in 40..70 {
        for x in 60..100 {
            *b.frames[5].exposure.image.get_mut(x, y) = [250, 240, 230];
        }
    }
    let resp = recover_response(&b, &ResponseOptions::default()).unwrap();
    let ghosted = merge(&b, &resp, &MergeOptions::default()).unwrap();
    let clean =
        merge(&b, &resp, &MergeOptions { deghost: true, reference: Some(3), ..Default::default() }).unwrap();
    let (_, scale) = median_rel_error(&clean.radiance, &e, &b, 0, (0, 0));
    let region_err = |m: &Image<Rgb>| {
        let mut errs = Vec::new();
        for y in 42..68 {
            for x in 62..98 {
                let t = e.get(x + PAD, y + PAD).y as f64;
                let r = scale * m.get(x, y).y as f64;
                let z = b.frames[3].exposure.image.get(x, y)[1];
                if (10..=245).contains(&z) {
                    errs.push(((r - t) / t).abs());
                }
            }
        }
        errs.sort_by(f64::total_cmp);
        errs[errs.len() / 2]
    };
    let (eg, ec) = (region_err(&ghosted.radiance), region_err(&clean.radiance));
    println!(
        "ghost region median error: plain {eg:.3}, deghosted {ec:.3}; {} ghost px",
        clean.stats.ghost_pixels
    );
    assert!(ec < 0.5 * eg && ec < 0.02, "plain {eg}, deghosted {ec}");
    assert_eq!(*clean.flags.get(80, 55) & FLAG_GHOST, FLAG_GHOST);
    // Outside the object, few pixels are flagged.
    assert!(clean.stats.ghost_pixels < 30 * 40 + W * H / 50, "{:?}", clean.stats);
}

#[test]
fn response_json_round_trip_and_plot() {
    let e = truth(1, false);
    let b = bracket(&e, false, 2);
    let resp = recover_response(&b, &ResponseOptions::default()).unwrap();
    let json = serde_json::to_string(&resp).unwrap();
    let back: inlay_hdr::Response = serde_json::from_str(&json).unwrap();
    assert_eq!(back.method, ResponseMethod::Debevec);
    for c in 0..3 {
        for z in 0..256 {
            assert!((back.log_exposure[c][z] - resp.log_exposure[c][z]).abs() < 1e-12);
        }
    }
    let plot = inlay_hdr::plot::plot_response(&resp, 320, 240);
    let red = plot.data.iter().filter(|p| p[0] > 200 && p[1] < 80).count();
    let blue = plot.data.iter().filter(|p| p[2] > 200 && p[0] < 80).count();
    assert!(red > 200 && blue > 200, "red {red}, blue {blue}");
    // Axes with numbers and titles: dark ink left of the plot area (code values, the turned
    // title) and below it (ln X values, the title).
    let ink = |x0: usize, x1: usize, y0: usize, y1: usize| {
        (y0..y1).flat_map(|y| (x0..x1).map(move |x| (x, y))).filter(|&(x, y)| plot.get(x, y)[0] < 100).count()
    };
    let (left, below) = (ink(0, 66, 30, 190), ink(76, 320, 200, 240));
    assert!(left > 150 && below > 150, "left margin ink {left}, bottom margin ink {below}");
    let mut bad = resp.clone();
    bad.log_exposure[1][7] = f64::NAN;
    assert!(bad.validate().is_err());
    assert!("durand".parse::<ResponseMethod>().unwrap_err().to_string().contains("debevec, robertson"));
}

#[test]
fn bad_brackets_are_clear_errors() {
    let img = |v: u8, w: usize| Image::new(w, 4, [v, v, v]);
    let ex =
        |name: &str, image: Image<[u8; 3]>, exposure: f64| Exposure { name: name.into(), image, exposure };
    let e = Bracket::new(vec![ex("a", img(100, 4), 1.0)]).unwrap_err().to_string();
    assert!(e.contains("at least 2"), "{e}");
    let e = Bracket::new(vec![ex("a", img(100, 4), 1.0), ex("b", img(100, 5), 2.0)]).unwrap_err().to_string();
    assert!(e.contains("b is 5x4") && e.contains("a is 4x4"), "{e}");
    let e = Bracket::new(vec![ex("a", img(100, 4), 1.0), ex("b", img(0, 4), 2.0)]).unwrap_err().to_string();
    assert!(e.contains("b is entirely black"), "{e}");
    let e = Bracket::new(vec![ex("a", img(100, 4), 0.5), ex("b", img(120, 4), 0.5)]).unwrap_err().to_string();
    assert!(e.contains("same exposure"), "{e}");
    let e = Bracket::new(vec![ex("a", img(100, 4), 0.5), ex("b", img(120, 4), f64::NAN)])
        .unwrap_err()
        .to_string();
    assert!(e.contains("b: exposure NaN"), "{e}");
}
