//! `inlay demo --real-box`: a real, textured box on the table with a synthetic mirror ball
//! behind it, half hidden by it and reflecting it. The box's proxy found by `inlay run`'s
//! stereo and register stages (`[[real]]` with a model), or its hull stage (`[[real]]` with
//! views and masks), against the same demo with the proxy given exactly, and with no proxy at
//! all; the new stages in the stage cache; a model in the wrong units.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Photo width, samples per pixel and seed of the three shoots.
const WIDTH: &str = "320";
const SPP: &str = "16";
const SEED: &str = "0";

/// The bound: the found proxy's final-vs-truth error within 10 % of the given one's,
/// over the whole image and around the box and the ball. Measured at this size, spp and seed
/// (2026-12-21, 2-vCPU AMD EPYC): whole image 0.00883 found, 0.00873 hull, 0.00872 given,
/// 0.01059 with no proxy; around the box 0.0290, 0.0282, 0.0281, 0.0409.
const FOUND_OVER_GIVEN_MAX: f64 = 1.10;
/// Without a proxy the error around the box must be clearly larger, or the bound above
/// would not test anything.
const UNMODELLED_OVER_GIVEN_MIN: f64 = 1.3;
/// The registered pose against the truth (measured 2.8 mm, 1.29°; upright).
const POSE_MAX_MM: f64 = 8.0;
const YAW_MAX_DEG: f64 = 3.0;

fn inlay(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_inlay")).args(args).output().expect("run inlay")
}

fn ok(o: &Output) -> String {
    let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "inlay failed:\n{text}");
    text
}

fn s(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

fn report(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap()
}

fn num(r: &serde_json::Value, key: &str) -> f64 {
    r.pointer(key).and_then(|v| v.as_f64()).unwrap_or_else(|| panic!("{key} missing"))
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

fn demo(root: &Path, variant: &str) -> PathBuf {
    let dir = root.join(variant);
    let _ = std::fs::remove_dir_all(&dir);
    let t0 = std::time::Instant::now();
    let out = ok(&inlay(&[
        "demo",
        "--out",
        &s(&dir),
        "--width",
        WIDTH,
        "--spp",
        SPP,
        "--seed",
        SEED,
        "--real-box",
        variant,
    ]));
    println!("{variant} ({:.1} s):\n{out}", t0.elapsed().as_secs_f64());
    dir
}

#[test]
fn a_box_found_by_stereo_and_registration_inserts_as_well_as_the_given_one() {
    let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("demo_real_box");
    let given = report(&demo(&root, "given"));
    let found_dir = demo(&root, "found");
    let found = report(&found_dir);
    let none = report(&demo(&root, "unmodelled"));
    let hull_dir = demo(&root, "hull");
    let hull = report(&hull_dir);

    let whole = |r: &serde_json::Value| num(r, "/final/rmse");
    let region = |r: &serde_json::Value| num(r, "/real_box/rmse_region");
    println!(
        "final vs truth: whole {:.5} found, {:.5} given, {:.5} no proxy; around the box {:.5}, {:.5}, {:.5}",
        whole(&found),
        whole(&given),
        whole(&none),
        region(&found),
        region(&given),
        region(&none)
    );
    assert!(whole(&found) <= FOUND_OVER_GIVEN_MAX * whole(&given), "whole image: found vs given");
    assert!(region(&found) <= FOUND_OVER_GIVEN_MAX * region(&given), "around the box: found vs given");
    println!("with the visual hull: whole {:.5}, around the box {:.5}", whole(&hull), region(&hull));
    assert!(whole(&hull) <= FOUND_OVER_GIVEN_MAX * whole(&given), "whole image: hull vs given");
    assert!(region(&hull) <= FOUND_OVER_GIVEN_MAX * region(&given), "around the box: hull vs given");
    assert!(
        region(&none) >= UNMODELLED_OVER_GIVEN_MIN * region(&given),
        "without a proxy the box's region is not clearly worse ({} vs {})",
        region(&none),
        region(&given)
    );
    // Every variant is far closer to the truth than the plate alone.
    for r in [&given, &found, &none, &hull] {
        assert!(region(r) < 0.3 * num(r, "/real_box/plate_rmse_region"));
    }
    let (mm, yaw) =
        (num(&found, "/real_box/found/translation_error_mm"), num(&found, "/real_box/found/yaw_error_deg"));
    println!("registered box: {mm:.2} mm, {yaw:.2}° from the truth");
    assert!(mm < POSE_MAX_MM && yaw < YAW_MAX_DEG, "{mm} mm, {yaw}°");
    assert!(num(&found, "/real_box/found/tilt_deg") < 1.0);
    // The hull contains the box (6 views from the board's side leave it deeper than the box).
    let v = num(&hull, "/real_box/hull/volume_over_box");
    println!("the hull holds {v:.3} times the box's volume");
    assert!((1.0..2.0).contains(&v), "{v}");
    assert!(statuses(&hull_dir).contains(&("hull_box".to_string(), "ran".to_string())));
    assert!(hull_dir.join("out/real/box/hull_views/key_0.png").is_file());

    // The new stages ran, with their pictures; run again, everything is skipped.
    let first = statuses(&found_dir);
    for st in ["stereo_box", "register_box"] {
        assert!(first.contains(&(st.to_string(), "ran".to_string())), "{st}: {first:?}");
    }
    for f in [
        "out/real/box/stereo/points.ply",
        "out/real/box/stereo/disparity.png",
        "out/real/box/proxy_plate.png",
    ] {
        assert!(found_dir.join(f).is_file(), "{f} missing");
    }
    let scene: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(found_dir.join("out/scene.json")).unwrap()).unwrap();
    let proxy = scene["objects"].as_array().unwrap().iter().find(|o| o["proxy"] == true).expect("a proxy");
    assert_eq!(proxy["appearance"], "plate");
    assert_eq!(proxy["path"], "../objects/real_box.obj");
    let out = ok(&inlay(&["run", &s(&found_dir)]));
    assert!(out.contains("every stage skipped"), "{out}");

    // The registration made again gives the same bytes, so the stages after it stay skipped.
    std::fs::remove_file(found_dir.join("out/real/box/proxy.json")).unwrap();
    let out = ok(&inlay(&["run", &s(&found_dir)]));
    let after = statuses(&found_dir);
    assert!(after.contains(&("register_box".into(), "ran".into())), "{out}");
    for st in ["stereo_box", "scene", "insert"] {
        assert!(after.contains(&(st.into(), "skipped".into())), "{st}:\n{out}");
    }

    // The model stated in millimetres (it is in metres): the register stage fails with one
    // line that says the sizes do not match, and leaves no record of the stage as finished.
    let project = found_dir.join("project.toml");
    let text = std::fs::read_to_string(&project).unwrap();
    assert!(text.contains("units = \"m\""), "{text}");
    std::fs::write(&project, text.replace("units = \"m\"", "units = \"mm\"")).unwrap();
    let o = inlay(&["run", &s(&found_dir)]);
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    println!("{err}");
    assert_eq!(o.status.code(), Some(2), "{err}");
    let line = err.lines().find(|l| l.starts_with("error:")).expect("an error line");
    assert!(line.contains("stage register_box") && line.contains("unit"), "{line}");
    assert!(!found_dir.join("out/register_box.stage.json").exists());
    // An unknown unit lists the valid ones before any stage runs.
    std::fs::write(&project, text.replace("units = \"m\"", "units = \"feet\"")).unwrap();
    let o = inlay(&["run", &s(&found_dir)]);
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(err.contains("real[0].units") && err.contains("m, cm, mm"), "{err}");
}
