//! `inlay hdr` through the built binary: a small synthetic bracket, and bad input that must
//! fail with a clear one-line error and exit status 2.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use inlay_core::Image;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("inlay_hdr_cli_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn inlay(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_inlay")).args(args).output().expect("run inlay")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

/// Radiance of pixel (x, y): a smooth ramp over three decades.
fn radiance(x: usize, y: usize) -> [f64; 3] {
    let r = 10f64.powf(-2.0 + 3.0 * x as f64 / 63.0) * (0.8 + 0.2 * (y as f64 / 7.0).sin());
    [r, 0.8 * r, 0.6 * r]
}

/// Writes a 64×48 bracket through a gamma-2.2 camera; returns the paths.
fn bracket(dir: &Path, times: &[f64]) -> Vec<String> {
    times
        .iter()
        .enumerate()
        .map(|(j, &t)| {
            let mut img = Image::new(64, 48, [0u8; 3]);
            for y in 0..48 {
                for x in 0..64 {
                    let e = radiance(x, y);
                    let px = img.get_mut(x, y);
                    for c in 0..3 {
                        px[c] = (255.0 * (e[c] * t).min(1.0).powf(1.0 / 2.2)).round() as u8;
                    }
                }
            }
            let p = dir.join(format!("b{j}.png"));
            inlay_io::write_rgb8(&p, &img).expect("write png");
            p.to_string_lossy().to_string()
        })
        .collect()
}

fn assert_fails(o: &Output, needles: &[&str]) {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(2), "stderr: {e}");
    assert!(e.starts_with("error:"), "{e}");
    for n in needles {
        assert!(e.contains(n), "{n:?} not in {e:?}");
    }
}

#[test]
fn merges_a_bracket_with_times_and_writes_mask_response_plot() {
    let d = temp_dir("ok");
    let imgs = bracket(&d, &[0.25, 1.0, 4.0, 16.0]);
    let out = d.join("rad.exr");
    let plot = d.join("resp.png");
    let mut args: Vec<&str> = vec!["hdr"];
    args.extend(imgs.iter().map(|s| s.as_str()));
    let out_s = out.to_string_lossy().to_string();
    let plot_s = plot.to_string_lossy().to_string();
    args.extend(["--times", "1/4", "1", "4", "16", "--out", &out_s, "--plot", &plot_s, "--json", "--align"]);
    let o = inlay(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json summary");
    assert_eq!(summary["width"], 64);
    assert_eq!(summary["frames"].as_array().map(|a| a.len()), Some(4));
    let (w, h, channels) = inlay_io::exr_io::read_exr_channels(&out).expect("read exr");
    assert_eq!((w, h), (64, 48));
    let names: Vec<&str> = channels.iter().map(|(n, _)| n.as_str()).collect();
    for n in ["R", "G", "B", "mask.clipped", "mask.dark", "mask.ghost"] {
        assert!(names.contains(&n), "{n} missing from {names:?}");
    }
    assert!(plot.is_file());
    let resp_path = d.join("rad.response.json");
    assert!(resp_path.is_file());
    // The radiance increases along x like the truth (ratio of the ends ≈ 10^3 within 20 %).
    let rad = inlay_io::read_rgb(&out).expect("read radiance");
    let (a, b) = (rad.get(8, 20).y as f64, rad.get(56, 20).y as f64);
    let want = radiance(56, 20)[1] / radiance(8, 20)[1];
    assert!((b / a / want - 1.0).abs() < 0.2, "ratio {} vs {want}", b / a);

    // The saved response can be given back, with a times file.
    let times = d.join("times.txt");
    std::fs::write(&times, "b0.png 1/4\nb1.png 1\nb2.png 4\nb3.png 16\n").unwrap();
    let out2 = d.join("rad2.pfm").to_string_lossy().to_string();
    let mut args: Vec<&str> = vec!["hdr"];
    args.extend(imgs.iter().map(|s| s.as_str()));
    let times_s = times.to_string_lossy().to_string();
    let resp_s = resp_path.to_string_lossy().to_string();
    args.extend(["--times", &times_s, "--response", &resp_s, "--out", &out2]);
    let o = inlay(&args);
    assert!(o.status.success(), "{}", stderr(&o));

    // Robertson, hat weights, ghost removal against image 1: a static bracket has no ghosts.
    let out3 = d.join("rad3.exr").to_string_lossy().to_string();
    let mut args: Vec<&str> = vec!["hdr"];
    args.extend(imgs.iter().map(|s| s.as_str()));
    args.extend([
        "--times",
        &times_s,
        "--method",
        "robertson",
        "--weighting",
        "hat",
        "--deghost",
        "--reference",
        "1",
    ]);
    args.extend(["--out", &out3, "--json"]);
    let o = inlay(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json summary");
    assert_eq!(summary["response"]["method"], "robertson");
    assert_eq!(summary["stats"]["reference"], 1);
    let ghosts = summary["stats"]["ghost_pixels"].as_u64().unwrap();
    assert!(ghosts < 64 * 48 / 50, "{ghosts} ghost pixels in a static bracket");
}

#[test]
fn bad_input_is_a_clear_error() {
    let d = temp_dir("bad");
    let imgs = bracket(&d, &[0.25, 1.0, 4.0]);
    let out = d.join("rad.exr").to_string_lossy().to_string();
    let run = |extra: &[&str], images: &[&str]| {
        let mut args: Vec<&str> = vec!["hdr"];
        args.extend(images);
        args.extend(["--out", &out]);
        args.extend(extra);
        inlay(&args)
    };
    let all: Vec<&str> = imgs.iter().map(|s| s.as_str()).collect();

    // One exposure.
    assert_fails(&run(&["--times", "1"], &all[..1]), &["at least 2"]);
    // No EXIF in PNGs and no --times.
    assert_fails(&run(&[], &all), &["b0.png", "EXIF", "--times"]);
    // Wrong count and duplicate exposures.
    assert_fails(&run(&["--times", "1", "2"], &all), &["2 values for 3 images"]);
    assert_fails(&run(&["--times", "1", "1", "4"], &all), &["same exposure"]);
    // Different sizes.
    let small = d.join("small.png");
    inlay_io::write_rgb8(&small, &Image::new(32, 48, [100u8, 100, 100])).unwrap();
    let small_s = small.to_string_lossy().to_string();
    assert_fails(
        &run(&["--times", "1", "2", "4"], &[all[0], all[1], &small_s]),
        &["small.png is 32x48", "64x48"],
    );
    // An all-black frame.
    let black = d.join("black.png");
    inlay_io::write_rgb8(&black, &Image::new(64, 48, [0u8, 0, 0])).unwrap();
    let black_s = black.to_string_lossy().to_string();
    assert_fails(
        &run(&["--times", "1", "2", "4"], &[all[0], all[1], &black_s]),
        &["black.png", "entirely black"],
    );
    // An 8-bit output format, an unknown method, a missing times file entry.
    let o = inlay(&["hdr", all[0], all[1], "--times", "1", "2", "--out", "x.png"]);
    assert_fails(&o, &[".exr, .hdr or .pfm"]);
    assert_fails(&run(&["--times", "1", "2", "4", "--method", "mitsunaga"], &all), &["debevec, robertson"]);
    let times = d.join("t.txt");
    std::fs::write(&times, "b0.png 1\nb1.png 2\n").unwrap();
    let times_s = times.to_string_lossy().to_string();
    assert_fails(&run(&["--times", &times_s], &all), &["no entry for b2.png"]);
    // A missing image.
    assert_fails(&run(&["--times", "1", "2"], &[all[0], "/nonexistent/x.png"]), &["/nonexistent/x.png"]);
}

#[test]
fn numeric_flags_are_bounded_before_any_image_is_read() {
    // `--samples 4000000000` aborted (exit 134) asking for the sample bins.
    let d = temp_dir("numbers");
    let out = d.join("rad.exr");
    let o = out.to_string_lossy().to_string();
    // The images need not exist: the flags are refused first.
    let base = ["hdr", "a.png", "b.png", "c.png", "--times", "1", "2", "4", "--out", &o];
    for (extra, needles) in [
        (
            &["--samples", "4000000000"][..],
            &["--samples 4000000000 exceeds the limit", "INLAY_LIMITS=samples=N"][..],
        ),
        (&["--samples", "0"], &["--samples 0"]),
        (&["--lambda", "nan"], &["--lambda NaN"]),
        (&["--lambda", "inf"], &["--lambda inf"]),
        (&["--lambda=-1"], &["--lambda -1"]),
        (&["--iterations", "4000000000"], &["--iterations 4000000000"]),
        (&["--iterations", "0"], &["--iterations 0"]),
    ] {
        let mut args = base.to_vec();
        args.extend(extra);
        assert_fails(&inlay(&args), needles);
    }
    let o2 = d.join("rad2.exr").to_string_lossy().to_string();
    assert_fails(
        &inlay(&["hdr", "a.png", "b.png", "--times", "1", "nan", "--out", &o2]),
        &["--times", "\"nan\""],
    );
    assert!(!out.exists());
}

#[test]
fn exposures_from_exif_of_real_jpegs() {
    let Some(raw1) = inlay_testkit::shared::find_or_skip("data/scenes/pietka_livingroom_mirrorball/raw1.jpg")
    else {
        return;
    };
    let s = raw1.parent().expect("a folder holds raw1.jpg");
    let d = temp_dir("exif");
    let out = d.join("rad.hdr").to_string_lossy().to_string();
    let imgs: Vec<String> = ["raw1.jpg", "raw2.jpg", "raw3.jpg"]
        .iter()
        .map(|n| s.join(n).to_string_lossy().to_string())
        .collect();
    let o = inlay(&["hdr", &imgs[0], &imgs[1], &imgs[2], "--out", &out, "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json summary");
    assert_eq!(summary["exposure_source"], "exif");
    // f/5.6, ISO 1600: H = t · 16 / 31.36; sorted shortest first (raw3 = 1/160 s).
    let h: Vec<f64> =
        summary["frames"].as_array().unwrap().iter().map(|f| f["exposure"].as_f64().unwrap()).collect();
    let want = [0.00625, 0.025, 0.1].map(|t| t * 16.0 / 31.36);
    for (a, b) in h.iter().zip(want) {
        assert!((a / b - 1.0).abs() < 1e-9, "{h:?}");
    }
}
