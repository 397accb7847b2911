//! `inlay demo --video` at a small size (240×180, 6 frames, 4 spp, fixed seed): the whole
//! sequence pipeline (board-tracked cameras, an animated ball, a simulated cloth, motion blur)
//! against its ground truth.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const WIDTH: &str = "240";
const FRAMES: &str = "6";
const SPP: &str = "4";
const SEED: &str = "2";

/// Bounds, from the figures measured at this size, spp and seed (2026-12-12: final-vs-truth
/// RMSE 0.0179 against the plate's 0.0289; over the pixels the objects change 0.0357 against
/// 0.0634; tracked camera centres within 4.8 mm, 0.33° of the truth at the start of each
/// exposure, the lag a motion-blurred board gives), with margin.
const FINAL_RMSE_MAX: f64 = 0.025;
/// Where the objects change the image the final must be far closer to the truth than the
/// plate.
const CHANGED_OVER_PLATE_MAX: f64 = 0.75;
const CAMERA_CENTRE_MAX_MM: f64 = 15.0;

fn inlay(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_inlay")).args(args).output().expect("running inlay")
}

fn s(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

#[test]
fn video_demo_matches_its_truth() {
    let dir: PathBuf = Path::new(env!("CARGO_TARGET_TMPDIR")).join("demo_video");
    let _ = std::fs::remove_dir_all(&dir);
    let o = inlay(&[
        "demo",
        "--video",
        "--out",
        &s(&dir),
        "--width",
        WIDTH,
        "--frames",
        FRAMES,
        "--spp",
        SPP,
        "--seed",
        SEED,
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "inlay demo --video failed: {}\n{stdout}",
        String::from_utf8_lossy(&o.stderr)
    );
    println!("{stdout}");
    let video = dir.join("video");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(video.join("report.json")).unwrap()).unwrap();
    let f = |k: &str| report.pointer(k).and_then(|v| v.as_f64()).unwrap_or(f64::NAN);
    let (fin, plate) = (f("/final/rmse"), f("/final/plate_rmse"));
    let (fin_ch, plate_ch) = (f("/final/rmse_changed_pixels"), f("/final/plate_rmse_changed_pixels"));
    println!("final {fin:.5} (plate {plate:.5}); changed pixels {fin_ch:.5} (plate {plate_ch:.5})");
    assert!(fin < FINAL_RMSE_MAX, "final-vs-truth RMSE {fin} ≥ {FINAL_RMSE_MAX}");
    assert!(fin < plate, "final {fin} is not closer to the truth than the plate {plate}");
    assert!(
        fin_ch < CHANGED_OVER_PLATE_MAX * plate_ch,
        "where the objects are, the final ({fin_ch}) is not far below the plate-only error ({plate_ch})"
    );
    let frames = report["per_frame"].as_array().unwrap();
    assert_eq!(frames.len(), 6);
    for e in frames {
        assert!(e["final_rmse_changed"].as_f64().unwrap() < e["plate_rmse_changed"].as_f64().unwrap(), "{e}");
        assert_eq!(e["tracking"], "tracked", "{e}");
        assert!(e["camera_centre_error_mm"].as_f64().unwrap() < CAMERA_CENTRE_MAX_MM, "{e}");
    }
    for p in [
        "plates/frame_0001.png",
        "plates/frame_0006.png",
        "truth/frame_0006.exr",
        "cloth/cloth_0006.obj",
        "out/frame_0001.exr",
        "out/frame_0006.png",
        "out/cameras_0001-0006.json",
        "compare.png",
    ] {
        assert!(video.join(p).is_file(), "{p} missing");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The video demo's report after a run with `extra` flags (12 frames, 8 spp).
fn video_report(name: &str, extra: &[&str]) -> serde_json::Value {
    let dir: PathBuf = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    let mut args = vec!["demo", "--video", "--width", WIDTH, "--frames", "12", "--spp", "8", "--seed", SEED];
    let out = s(&dir);
    args.extend(["--out", out.as_str()]);
    args.extend(extra);
    let o = inlay(&args);
    assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(dir.join("video/report.json")).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    serde_json::from_str(&text).unwrap()
}

/// `--interpolate 4`: keys 1, 5, 9 rendered in full, the frames between reprojected. The
/// final-vs-truth error stays within 10 % of the fully rendered sequence's (over the image and
/// where the objects change it) with at most 40 % of its samples (every rendered pixel takes
/// the same samples, so that is the share of pixels rendered). Measured at this size
/// (2026-12-21): 0.01176 against 0.01187, 0.02848 against 0.02862, 32.4 % of the samples.
#[test]
fn interpolated_video_keeps_the_error_with_fewer_samples() {
    let full = video_report("demo_video_full", &[]);
    let interp = video_report("demo_video_interp", &["--interpolate", "4"]);
    let f = |r: &serde_json::Value, k: &str| r.pointer(k).and_then(|v| v.as_f64()).unwrap_or(f64::NAN);
    let share = f(&interp, "/rendered_share");
    let (a, b) = (f(&full, "/final/rmse"), f(&interp, "/final/rmse"));
    let (ac, bc) = (f(&full, "/final/rmse_changed_pixels"), f(&interp, "/final/rmse_changed_pixels"));
    println!(
        "rendered {:.1} % of the pixels; RMSE {b:.5} (full {a:.5}), changed pixels {bc:.5} (full {ac:.5})",
        100.0 * share
    );
    assert_eq!(f(&full, "/rendered_share"), 1.0);
    assert!(share <= 0.40, "rendered {share} of the sequence's pixels");
    assert!(share > 0.25, "the keys alone are a quarter: {share}");
    assert!(b <= 1.1 * a, "final-vs-truth RMSE {b} against {a} rendering every frame");
    assert!(bc <= 1.1 * ac, "where the objects change the image: {bc} against {ac}");
    let per_frame = interp["rendered_share_per_frame"].as_array().unwrap();
    assert_eq!(per_frame.len(), 12);
    for (i, v) in per_frame.iter().enumerate() {
        let key = i % 4 == 0;
        assert_eq!(v.as_f64().unwrap() == 1.0, key, "frame {}: {v}", i + 1);
    }
}

#[test]
fn video_demo_bad_flags_are_one_clear_error() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("demo_video_bad");
    for (args, says) in [
        (vec!["demo", "--video", "--frames", "1"], "--frames 1"),
        (vec!["demo", "--frames", "6"], "--video"),
        (vec!["demo", "--video", "--width", "250"], "--width 250"),
        (vec!["demo", "--interpolate", "4"], "--video"),
        (vec!["demo", "--video", "--interpolate", "0"], "--interpolate K"),
    ] {
        let mut a = args.clone();
        let out = s(&dir);
        a.extend(["--out", out.as_str()]);
        let o = inlay(&a);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.trim().lines().count() == 1 && err.contains(says), "{args:?}: {err}");
    }
}
