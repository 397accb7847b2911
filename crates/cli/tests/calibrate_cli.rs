//! `inlay calibrate` / `inlay undistort` on bad and good input, through the built binary.
//! Views are rendered by `inlay_testkit::chessboard`, so no shared data is needed.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use inlay_core::{Distortion, Image};
use inlay_testkit::chessboard::{random_cameras, render_view, Chessboard, PoseRange, RenderOptions};

const BOARD: Chessboard = Chessboard { cols: 9, rows: 6, square: 0.025 };

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("inlay_calibrate_cli_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn write_gray(path: &Path, img: &Image<u8>) {
    inlay_io::write_rgb8(path, &img.map(|&v| [v, v, v])).expect("write png");
}

/// Renders `n` board views of `size` into `dir`, returning their paths.
fn board_views(dir: &Path, n: usize, size: [u32; 2], seed: u64) -> Vec<PathBuf> {
    let range = PoseRange { distance: [0.35, 0.5], max_tilt_deg: 35.0, max_roll_deg: 20.0, margin_px: 15.0 };
    let f = 0.85 * size[0] as f64;
    let k = [f, f, size[0] as f64 / 2.0, size[1] as f64 / 2.0];
    let cams = random_cameras(n, size, k, Distortion([-0.1, 0.02, 0.0, 0.0, 0.0]), &BOARD, &range, seed);
    assert_eq!(cams.len(), n);
    cams.iter()
        .enumerate()
        .map(|(i, c)| {
            let opts = RenderOptions { noise_sigma: 0.01, seed: seed + i as u64, ..Default::default() };
            let v = render_view(c, &BOARD, &opts);
            let p = dir.join(format!("view{seed}_{i}.png"));
            write_gray(&p, &v.image);
            p
        })
        .collect()
}

fn inlay(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_inlay")).args(args).output().expect("run inlay")
}

fn calibrate(images: &[PathBuf], board: &str, out: &Path, extra: &[&str]) -> Output {
    let mut args: Vec<String> = vec!["calibrate".into()];
    args.extend(images.iter().map(|p| p.display().to_string()));
    args.extend(["--board", board, "--square", "0.025", "--out"].map(String::from));
    args.push(out.display().to_string());
    args.extend(extra.iter().map(|s| s.to_string()));
    let refs: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
    inlay(&refs)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

fn views_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("camera.json")).expect("json")
}

#[test]
fn image_without_board_is_listed_and_skipped() {
    let dir = temp_dir("noboard");
    let mut images = board_views(&dir, 4, [640, 480], 1);
    let blank = dir.join("blank.png");
    write_gray(&blank, &Image::new(640, 480, 128u8));
    images.insert(1, blank);
    let out = dir.join("camera.json");
    let o = calibrate(&images, "9x6", &out, &["--overlay", &dir.join("overlay").display().to_string()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = views_json(&out);
    let v = &j["views"][1];
    assert_eq!(v["found"], false);
    assert!(v["reason"].as_str().unwrap_or("").contains("no chessboard"), "{v}");
    assert_eq!(j["views"].as_array().map(|a| a.len()), Some(5));
    for key in ["width", "height", "K", "dist", "R", "t", "rms_px", "std"] {
        assert!(!j[key].is_null(), "missing {key}");
    }
    assert!(j["rms_px"].as_f64().unwrap_or(9.0) < 0.1, "{}", j["rms_px"]);
    // One overlay per readable image.
    assert!(dir.join("overlay/view1_3.png").is_file() && dir.join("overlay/blank.png").is_file());
    // The output is a scene camera as it is.
    let cam: inlay_core::PinholeCamera = serde_json::from_value(j).expect("camera");
    cam.validate().expect("valid");
}

#[test]
fn fewer_than_three_views_is_an_error() {
    let dir = temp_dir("few");
    let images = board_views(&dir, 2, [640, 480], 2);
    let o = calibrate(&images, "9x6", &dir.join("camera.json"), &[]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.starts_with("error:") && e.contains("only 2 usable view(s), need at least 3"), "{e}");
    assert_eq!(e.trim_end().lines().count(), 1, "{e}");
}

#[test]
fn wrong_board_size_is_reported() {
    let dir = temp_dir("wrongsize");
    let images = board_views(&dir, 3, [640, 480], 3);
    let o = calibrate(&images, "8x6", &dir.join("camera.json"), &[]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("9x6 grid") && e.contains("expected 8x6"), "{e}");
    let o = calibrate(&images, "9", &dir.join("camera.json"), &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("COLSxROWS"));
}

#[test]
fn image_of_another_size_is_left_out() {
    let dir = temp_dir("othersize");
    let mut images = board_views(&dir, 4, [640, 480], 4);
    images.insert(0, board_views(&dir, 1, [320, 240], 5).remove(0));
    let out = dir.join("camera.json");
    let o = calibrate(&images, "9x6", &out, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = views_json(&out);
    assert_eq!((j["width"].as_u64(), j["height"].as_u64()), (Some(640), Some(480)));
    let v = &j["views"][0];
    assert_eq!((v["found"].as_bool(), v["used"].as_bool()), (Some(true), Some(false)));
    assert!(
        v["reason"].as_str().unwrap_or("").contains("320x240 differs from the calibration size 640x480"),
        "{v}"
    );
    // Four views near the centre leave k3 free to fold the model before the corners: the fit
    // is redone with k3 = 0, saying so, and the camera written is invertible over the image.
    let refit = stderr(&o).contains("refitting with k3 = 0");
    assert_eq!(j["flags"]["fix_k3"].as_bool(), Some(refit), "{}", stderr(&o));
    let cam: inlay_core::PinholeCamera = serde_json::from_value(j).expect("camera");
    cam.validate().expect("an invertible lens");
}

#[test]
fn truncated_jpeg_names_itself() {
    let dir = temp_dir("truncated");
    let images = board_views(&dir, 4, [640, 480], 6);
    // A real JPEG cut to a third of its length.
    let mut rgb = Image::new(640, 480, [0u8; 3]);
    for (i, p) in rgb.data.iter_mut().enumerate() {
        *p = [(i % 251) as u8, (i % 13) as u8 * 19, 90];
    }
    let full = dir.join("full.jpg");
    inlay_io::write_rgb8(&full, &rgb).expect("jpeg");
    let bytes = std::fs::read(&full).expect("jpeg bytes");
    // Cut to a third: the decoder returns the top part only, so the view has no board.
    let third = dir.join("third.jpg");
    std::fs::write(&third, &bytes[..bytes.len() / 3]).expect("write");
    // Cut inside the header: undecodable.
    let bad = dir.join("truncated.jpg");
    std::fs::write(&bad, &bytes[..200]).expect("write");
    // As one of several views: a warning naming the file, and the view listed with the reason.
    let mut with_bad = images.clone();
    with_bad.insert(0, bad.clone());
    with_bad.insert(1, third);
    let out = dir.join("camera.json");
    let o = calibrate(&with_bad, "9x6", &out, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("truncated.jpg"), "{}", stderr(&o));
    let j = views_json(&out);
    let reason = j["views"][0]["reason"].as_str().unwrap_or("").to_string();
    assert!(reason.contains("unreadable") && reason.contains("truncated.jpg"), "{reason}");
    assert_eq!(j["views"][1]["found"], false);
    // As the reference view: exit 2, naming the file.
    let mut bad_last = images;
    bad_last.push(bad);
    let o = calibrate(&bad_last, "9x6", &dir.join("camera2.json"), &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("truncated.jpg"), "{}", stderr(&o));
}

#[test]
fn undistort_writes_image_camera_and_stmaps() {
    let dir = temp_dir("undistort");
    let images = board_views(&dir, 4, [640, 480], 7);
    let cam = dir.join("camera.json");
    let o = calibrate(&images, "9x6", &cam, &["--fix-k3", "--zero-tangent"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = views_json(&cam);
    assert_eq!(j["std"]["k3"], serde_json::Value::Null);
    assert_eq!(j["dist"][2].as_f64(), Some(0.0));
    let out = dir.join("undistorted.png");
    let st = dir.join("lens.exr");
    let o = inlay(&[
        "undistort",
        &images[0].display().to_string(),
        "--camera",
        &cam.display().to_string(),
        "--out",
        &out.display().to_string(),
        "--keep-all",
        "--stmap",
        &st.display().to_string(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.is_file() && st.is_file() && dir.join("undistorted.camera.json").is_file());
    let img = inlay_io::read_rgb8(&out).expect("png");
    assert_eq!((img.width, img.height), (640, 480));
    // A photo of another size than the camera's is refused.
    let small = board_views(&dir, 1, [320, 240], 8).remove(0);
    let o = inlay(&[
        "undistort",
        &small.display().to_string(),
        "--camera",
        &cam.display().to_string(),
        "--out",
        &out.display().to_string(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("calibrated at 640x480"), "{}", stderr(&o));
}

#[test]
fn opencv_left_views_through_the_cli() {
    let Some(data) = inlay_testkit::shared::find_or_skip("data/calib/opencv_stereo_9x6") else { return };
    let mut images: Vec<PathBuf> = std::fs::read_dir(&data)
        .expect("dir")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("left") && n.ends_with(".jpg"))
        })
        .collect();
    images.sort();
    assert_eq!(images.len(), 13);
    let dir = temp_dir("opencv_left");
    let out = dir.join("camera.json");
    let overlay = dir.join("overlay");
    let o = calibrate(
        &images,
        "9x6",
        &out,
        &["--json", "--overlay", &overlay.display().to_string(), "--reference", "left01.jpg"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).expect("--json prints the calibration");
    assert_eq!(j["reference"].as_u64(), Some(0));
    assert!(j["rms_px"].as_f64().is_some_and(|e| e <= 0.41));
    assert_eq!(j["views"].as_array().map(|v| v.iter().filter(|v| v["used"] == true).count()), Some(13));
    // R, t are the reference view's: the same as its entry in `views`.
    assert_eq!(j["R"], j["views"][0]["R"]);
    assert_eq!(std::fs::read_dir(&overlay).expect("overlays").count(), 13);
}

/// Exit 2 with one `error:` line containing every one of `what`.
fn refused(o: &Output, what: &[&str]) {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.starts_with("error:") && e.trim_end().lines().count() == 1, "{e}");
    assert!(what.iter().all(|w| e.contains(w)), "{what:?}: {e}");
}

#[test]
fn a_photo_given_twice_is_refused() {
    let dir = temp_dir("duplicates");
    let images = board_views(&dir, 3, [640, 480], 9);
    let out = dir.join("camera.json");
    // The same path three times: one view, not three.
    let same = vec![images[0].clone(), images[0].clone(), images[0].clone()];
    refused(&calibrate(&same, "9x6", &out, &[]), &["view9_0.png", "given twice"]);
    // Another file with the same pixels (a copy, or the same photo re-saved as another format).
    let copy = dir.join("copy.png");
    std::fs::copy(&images[1], &copy).unwrap();
    let mut with_copy = images.clone();
    with_copy.push(copy.clone());
    refused(&calibrate(&with_copy, "9x6", &out, &[]), &["view9_1.png", "copy.png", "identical pixels"]);
    let tiff = dir.join("copy.tiff");
    inlay_io::write_rgb8(&tiff, &inlay_io::read_rgb8(&images[2]).unwrap()).unwrap();
    let mut with_tiff = images.clone();
    with_tiff.insert(0, tiff);
    refused(&calibrate(&with_tiff, "9x6", &out, &[]), &["copy.tiff", "view9_2.png", "identical pixels"]);
    assert!(!out.exists());
    // Distinct photos calibrate.
    let o = calibrate(&images, "9x6", &out, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// A camera JSON of a 640×480 image at f = 500 with distortion `dist`.
fn camera_with(dir: &Path, dist: &str) -> PathBuf {
    let p = dir.join("lens.json");
    std::fs::write(
        &p,
        format!(
            r#"{{"width": 640, "height": 480, "K": [[500, 0, 319.5], [0, 500, 239.5], [0, 0, 1]],
                "R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "t": [0, 0, 1], "dist": {dist}}}"#
        ),
    )
    .unwrap();
    p
}

#[test]
fn undistort_refuses_a_lens_that_is_not_invertible_over_the_image() {
    let dir = temp_dir("badlens");
    let photo = board_views(&dir, 1, [640, 480], 10).remove(0);
    let out = dir.join("u.png");
    let run = |cam: &Path, keep_all: bool| {
        let mut args = vec![
            "undistort".to_string(),
            photo.display().to_string(),
            "--camera".into(),
            cam.display().to_string(),
            "--out".into(),
            out.display().to_string(),
        ];
        if keep_all {
            args.push("--keep-all".into());
        }
        inlay(&args.iter().map(String::as_str).collect::<Vec<_>>())
    };
    // Monotonic but absurd (the whole photo would come from a pixel of the pinhole image),
    // folding back inside the image (k1 alone, or a k3), and folding tangential terms.
    for (dist, what) in [
        ("[1e10, 0, 0, 0, 0]", "scales the radius"),
        ("[-5, 0, 0, 0, 0]", "folds back"),
        ("[-0.1, 0.02, 0, 0, -2]", "folds back"),
        ("[0, 0, 3, 0, 0]", "lens model"),
    ] {
        let cam = camera_with(&dir, dist);
        for keep_all in [false, true] {
            refused(&run(&cam, keep_all), &["lens.json", "invalid camera", what]);
            assert!(!out.exists(), "{dist}");
        }
    }
    // A real lens passes.
    let o = run(&camera_with(&dir, "[-0.28, 0.07, 0.0012, -0.0007, 0.02]"), true);
    assert!(o.status.success(), "{}", stderr(&o));
    // The same check on a scene's camera: `insert` refused the lens instead of returning the
    // plate with the object gone.
    let scene = dir.join("scene.json");
    std::fs::write(
        &scene,
        format!(
            r#"{{"camera": {{"width": 640, "height": 480, "K": [[500, 0, 319.5], [0, 500, 239.5], [0, 0, 1]],
                "R": [[1, 0, 0], [0, 0, -1], [0, 1, 0]], "t": [0, 0.2, 1], "dist": [1e10, 0, 0, 0, 0]}},
                "plate": {:?}, "environment": {{"radiance": [1, 1, 1]}},
                "objects": [{{"type": "sphere", "center": [0, 0, 0.1], "radius": 0.1}}], "render": {{"spp": 1}}}}"#,
            photo.display().to_string()
        ),
    )
    .unwrap();
    let composite = dir.join("composite.png");
    let o = inlay(&["insert", &scene.display().to_string(), "--out", &composite.display().to_string()]);
    refused(&o, &["scene.json", "camera", "scales the radius"]);
    assert!(!composite.exists());
}

#[test]
fn output_names_must_match_the_format_written() {
    let dir = temp_dir("extensions");
    let images = board_views(&dir, 3, [640, 480], 11);
    // calibrate writes JSON: a camera named .png is refused before any work.
    let png = dir.join("camera.png");
    refused(&calibrate(&images, "9x6", &png, &[]), &["--out", "camera.png", ".json"]);
    assert!(!png.exists());
    // ST maps are float: an ST map named .png (EXR bytes under a PNG name before) is refused.
    let cam = camera_with(&dir, "[-0.1, 0.02, 0, 0, 0]");
    let st = dir.join("st.png");
    let o = inlay(&[
        "undistort",
        &images[0].display().to_string(),
        "--camera",
        &cam.display().to_string(),
        "--stmap",
        &st.display().to_string(),
    ]);
    refused(&o, &["--stmap", "st.png", ".exr"]);
    assert!(!st.exists());
    // Nor is anything written when --out is fine but --stmap is not.
    let out = dir.join("u.png");
    let o = inlay(&[
        "undistort",
        &images[0].display().to_string(),
        "--camera",
        &cam.display().to_string(),
        "--out",
        &out.display().to_string(),
        "--stmap",
        &dir.join("st.jpg").display().to_string(),
    ]);
    refused(&o, &["--stmap", "st.jpg"]);
    assert!(!out.exists());
}

/// Renders `n` views of `board` whose board leaves the frame (15 to 40 corners visible).
fn cropped_board_views(dir: &Path, board: &Chessboard, n: usize, seed: u64) -> Vec<PathBuf> {
    let size = [640, 480];
    let range = PoseRange { distance: [0.3, 0.45], max_tilt_deg: 35.0, max_roll_deg: 20.0, margin_px: 10.0 };
    let k = [544.0, 544.0, 320.0, 240.0];
    let cams = inlay_testkit::chessboard::cropped_cameras(
        n,
        size,
        k,
        Distortion([-0.1, 0.02, 0.0, 0.0, 0.0]),
        board,
        &range,
        [15, 40],
        seed,
    );
    assert_eq!(cams.len(), n);
    cams.iter()
        .enumerate()
        .map(|(i, c)| {
            let v = render_view(
                c,
                board,
                &RenderOptions { noise_sigma: 0.01, seed: seed + i as u64, ..Default::default() },
            );
            let p = dir.join(format!("cropped{seed}_{i}.png"));
            write_gray(&p, &v.image);
            p
        })
        .collect()
}

#[test]
fn a_smaller_whole_board_names_the_grid_found() {
    // Photos of a whole 7×5 board given as --board 9x6: one line naming the 7x5 grid.
    let dir = temp_dir("smallerboard");
    let small = Chessboard { cols: 7, rows: 5, square: 0.025 };
    let range = PoseRange { distance: [0.3, 0.4], max_tilt_deg: 30.0, max_roll_deg: 20.0, margin_px: 40.0 };
    let cams =
        random_cameras(3, [640, 480], [544.0, 544.0, 320.0, 240.0], Distortion::default(), &small, &range, 9);
    assert_eq!(cams.len(), 3);
    let images: Vec<PathBuf> = cams
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let p = dir.join(format!("small{i}.png"));
            write_gray(&p, &render_view(c, &small, &RenderOptions::default()).image);
            p
        })
        .collect();
    let o = calibrate(&images, "9x6", &dir.join("camera.json"), &[]);
    refused(&o, &["small2.png", "found a 7x5 grid", "expected 9x6 (check --board)"]);
    println!("{}", stderr(&o));
}

#[test]
fn boards_leaving_the_frame_are_used_and_reported_partial() {
    let dir = temp_dir("partial");
    let mut images = cropped_board_views(&dir, &BOARD, 3, 10);
    images.extend(board_views(&dir, 4, [640, 480], 11));
    let out = dir.join("camera.json");
    let o = calibrate(&images, "9x6", &out, &["--overlay", &dir.join("overlay").display().to_string()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary = String::from_utf8_lossy(&o.stdout).to_string();
    println!("{summary}");
    let j = views_json(&out);
    for (i, v) in j["views"].as_array().expect("views").iter().enumerate() {
        assert_eq!(v["used"], true, "{v}");
        assert_eq!(v["partial"], i < 3, "{v}");
        let n = v["corners_used"].as_u64().unwrap_or(0);
        assert!(if i < 3 { (15..54).contains(&n) } else { n == 54 }, "{v}");
    }
    assert_eq!(
        summary.lines().filter(|l| l.contains("partial:") && l.contains("of 54 corners")).count(),
        3,
        "{summary}"
    );
    assert!(dir.join("overlay/cropped10_0.png").is_file());
    // A partial view as the reference: exit 2, one line naming it.
    let o = calibrate(&images, "9x6", &dir.join("camera2.json"), &["--reference", "cropped10_1.png"]);
    refused(&o, &["cropped10_1.png", "must show the whole board"]);
}
