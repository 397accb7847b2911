//! The whole pipeline on `inlay demo`'s synthetic shoot (fixed seed, small size, low spp)
//! against its ground truth, and `inlay run`'s stage cache on the project the demo writes.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Photo width of the test shoot (240×180) and samples per pixel of the insertion.
const WIDTH: &str = "240";
const SPP: &str = "8";
const SEED: &str = "1";

/// Bounds, from the figures measured at this size, spp and seed (2026-12-12: final-vs-truth
/// RMSE 0.0185, plate-only 0.0506; over the pixels the objects do not touch 0.0089 against
/// the plate's 0.0245 (the shadows); focal error 0.81 %, 0.12 px rms; probe 9.9 % away from
/// the sun's rim), with margin. The final must be far closer to the truth than the plate is,
/// over the whole image and where only the shadows and reflections change it.
const FINAL_RMSE_MAX: f64 = 0.028;
const FINAL_OVER_PLATE_MAX: f64 = 0.55;
const NON_OBJECT_OVER_PLATE_MAX: f64 = 0.6;
const FOCAL_REL_ERROR_MAX: f64 = 0.02;
const CALIBRATION_RMS_MAX_PX: f64 = 0.3;
const PROBE_REL_RMSE_NO_SUN_MAX: f64 = 0.2;
/// The calibrated reference pose against the true one (measured 6.8 mm, 0.52°): the world
/// frame the calibration finds is the board's, as the shoot laid it out.
const POSE_CENTRE_MAX_MM: f64 = 25.0;
const POSE_ROTATION_MAX_DEG: f64 = 2.0;

/// The stages of `inlay run`, in order.
const STAGES: [&str; 6] = ["calibrate", "hdr_0", "hdr_1", "probe", "scene", "insert"];

fn inlay(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_inlay")).args(args).output().expect("running inlay")
}

fn ok(o: &Output) -> String {
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "inlay failed: {}\n{out}", String::from_utf8_lossy(&o.stderr));
    out
}

fn s(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

fn statuses(dir: &Path) -> Vec<(String, String)> {
    let text = std::fs::read_to_string(dir.join("out/run.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v.as_array()
        .unwrap()
        .iter()
        .map(|r| (r["stage"].as_str().unwrap().to_string(), r["status"].as_str().unwrap().to_string()))
        .collect()
}

fn status_of(list: &[(String, String)], stage: &str) -> String {
    list.iter().find(|(s, _)| s == stage).map(|(_, st)| st.clone()).unwrap_or_default()
}

#[test]
fn demo_matches_truth_and_rerun_skips_every_stage() {
    let dir: PathBuf = Path::new(env!("CARGO_TARGET_TMPDIR")).join("demo_pipeline");
    let _ = std::fs::remove_dir_all(&dir);
    let out = ok(&inlay(&["demo", "--out", &s(&dir), "--spp", SPP, "--width", WIDTH, "--seed", SEED]));
    println!("{out}");

    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    let f = |k: &str| report.pointer(k).and_then(|v| v.as_f64()).unwrap_or(f64::NAN);
    let (fin, plate) = (f("/final/rmse"), f("/final/plate_rmse"));
    println!(
        "final rmse {fin:.5}, plate {plate:.5}, focal error {:.3} %, rms {:.3} px, probe {:.2} % ({:.2} % without the sun)",
        100.0 * f("/calibration/focal_rel_error"),
        f("/calibration/rms_px"),
        100.0 * f("/probe/relative_rmse"),
        100.0 * f("/probe/relative_rmse_without_sun"),
    );
    assert!(fin < FINAL_RMSE_MAX, "final-vs-truth RMSE {fin} ≥ {FINAL_RMSE_MAX}");
    assert!(fin < FINAL_OVER_PLATE_MAX * plate, "final {fin} is not far below the plate-only error {plate}");
    let (rest, plate_rest) = (f("/final/rmse_non_object_pixels"), f("/final/plate_rmse_non_object_pixels"));
    assert!(
        rest < NON_OBJECT_OVER_PLATE_MAX * plate_rest,
        "outside the objects the final ({rest}) is not far below the plate-only error ({plate_rest})"
    );
    assert!(f("/calibration/focal_rel_error") < FOCAL_REL_ERROR_MAX);
    assert!(f("/calibration/rms_px") < CALIBRATION_RMS_MAX_PX);
    assert!(f("/calibration/camera_centre_error_mm") < POSE_CENTRE_MAX_MM);
    assert!(f("/calibration/camera_rotation_error_deg") < POSE_ROTATION_MAX_DEG);
    assert!(f("/probe/relative_rmse_without_sun") < PROBE_REL_RMSE_NO_SUN_MAX);
    for p in
        ["out/camera.json", "out/env.exr", "out/scene.json", "out/final.exr", "out/final.png", "compare.png"]
    {
        assert!(dir.join(p).is_file(), "{p} missing");
    }
    let first = statuses(&dir);
    assert_eq!(first.len(), STAGES.len());
    for st in STAGES {
        assert_eq!(status_of(&first, st), "ran", "stage {st} on the first run");
    }

    // The same project again: nothing changed, every stage is skipped and says so.
    let out = ok(&inlay(&["run", &s(&dir)]));
    println!("{out}");
    for st in STAGES {
        assert!(out.contains(&format!("stage {st}: skipped")), "stage {st} not reported skipped:\n{out}");
        assert_eq!(status_of(&statuses(&dir), st), "skipped");
    }
    assert!(out.contains("every stage skipped"), "{out}");

    // An edit that changes one bracket's times file (a comment only) reruns that hdr stage;
    // its radiance map comes out identical, so the stages after it stay skipped.
    let times = dir.join("capture/ball_b/times.txt");
    let mut text = std::fs::read_to_string(&times).unwrap();
    text.push_str("# edited\n");
    std::fs::write(&times, text).unwrap();
    let out = ok(&inlay(&["run", &s(&dir)]));
    let after = statuses(&dir);
    assert_eq!(status_of(&after, "hdr_1"), "ran", "{out}");
    for st in ["calibrate", "hdr_0", "probe", "scene", "insert"] {
        assert_eq!(status_of(&after, st), "skipped", "stage {st}:\n{out}");
    }

    // A deleted artifact is made again; `--force` runs everything.
    std::fs::remove_file(dir.join("out/env.exr")).unwrap();
    let out = ok(&inlay(&["run", &s(&dir)]));
    let after = statuses(&dir);
    assert_eq!(status_of(&after, "probe"), "ran", "{out}");
    assert_eq!(status_of(&after, "insert"), "skipped", "{out}");
    assert!(dir.join("out/env.exr").is_file());
    // A damaged artifact (cut short) is not trusted: its hash differs from the one recorded.
    let env = std::fs::OpenOptions::new().write(true).open(dir.join("out/env.exr")).unwrap();
    env.set_len(env.metadata().unwrap().len() / 2).unwrap();
    drop(env);
    let out = ok(&inlay(&["run", &s(&dir)]));
    assert_eq!(status_of(&statuses(&dir), "probe"), "ran", "a truncated env.exr reruns the probe:\n{out}");
    assert!(inlay_io::exr_io::read_exr_rgb(&dir.join("out/env.exr")).is_ok());
    let out = ok(&inlay(&["run", &s(&dir), "--force"]));
    for st in STAGES {
        assert_eq!(status_of(&statuses(&dir), st), "ran", "stage {st} with --force:\n{out}");
    }
}

#[test]
fn run_without_a_project_file_is_one_clear_error() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("demo_pipeline_empty");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let o = inlay(&["run", &s(&dir)]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("project.toml"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");

    std::fs::write(dir.join("project.toml"), "plate = \"p.png\"\n[calibrate]\nimages = []\n").unwrap();
    let o = inlay(&["run", &s(&dir)]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("project.toml"), "{err}");
}

#[test]
fn a_demo_too_narrow_to_find_its_board_is_refused_at_once() {
    // `inlay demo --width 160` rendered the shoot, then failed (the board found as 9x4).
    let dir = std::env::temp_dir().join(format!("inlay_demo_narrow_{}", std::process::id()));
    let o = inlay(&["demo", "--width", "160", "--out", &s(&dir)]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.starts_with("error: --width 160: the demo needs photos at least 196 pixels wide"), "{e}");
    assert!(!dir.join("capture").exists(), "nothing is rendered");
    let o = inlay(&["demo", "--width", "198", "--out", &s(&dir)]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("multiple of 4 in 196..=4096"));
}
