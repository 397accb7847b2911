//! `inlay camera-match` end to end through the built binary, on plates rendered by
//! `inlay_testkit::chessboard` from known cameras: a big board lying on the floor, its outer
//! inner corners clicked as the rectangle (or its outer rows and columns as the lines), so the
//! matched camera must equal the true one in the chessboard's own world frame. The EXIF focal
//! length of a JPEG (tags written here by hand) must agree with `inlay calibrate` on views of
//! the same camera. Bad inputs exit 2 with one `error:` line.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use glam::{DVec2, DVec3};
use inlay_core::{Distortion, Image, PinholeCamera};
use inlay_testkit::chessboard::{random_cameras, render_view, Chessboard, PoseRange, RenderOptions};

/// A 1.0 × 0.6 m board of 0.1 m squares lying on the floor.
const FLOOR_BOARD: Chessboard = Chessboard { cols: 11, rows: 7, square: 0.1 };

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("inlay_camera_match_cli_{}_{name}", std::process::id()));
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

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("camera file")).expect("json")
}

/// A camera standing 1.5 m from the board, 1.2 m up, off to one side and slightly rolled.
fn floor_camera() -> PinholeCamera {
    let centre = FLOOR_BOARD.centre();
    let mut c = PinholeCamera::look_at(
        960,
        640,
        800.0,
        centre + DVec3::new(-0.5, -1.3, 1.2),
        centre + DVec3::new(0.05, 0.05, 0.0),
        DVec3::Z,
    );
    let roll = glam::DMat3::from_rotation_z(4f64.to_radians());
    c.r = (roll * c.camera_from_world_rotation()).transpose().to_cols_array_2d();
    c.t = (roll * c.camera_from_world_translation()).to_array();
    c
}

fn write_plate(path: &Path, cam: &PinholeCamera) -> Vec<DVec2> {
    let v = render_view(cam, &FLOOR_BOARD, &RenderOptions::default());
    inlay_io::write_rgb8(path, &v.image.map(|&g| [g, g, g])).expect("write plate");
    v.corners
}

/// The outer inner corners in the board's order: 0, cols − 1, last, (rows − 1)·cols; clicked
/// to 0.1 px.
fn rectangle_arg(corners: &[DVec2], b: &Chessboard) -> String {
    let idx = [0, b.cols - 1, b.cols * b.rows - 1, (b.rows - 1) * b.cols];
    idx.iter().map(|&i| format!("{:.1},{:.1}", corners[i].x, corners[i].y)).collect::<Vec<_>>().join(";")
}

fn size_arg(b: &Chessboard) -> String {
    format!("{},{}", (b.cols - 1) as f64 * b.square, (b.rows - 1) as f64 * b.square)
}

fn rows(v: &serde_json::Value, key: &str) -> Vec<f64> {
    v[key]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|r| r.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()))
        .collect()
}

/// The matched camera against the truth: focal within `focal_rel`, R within `r_tol`, the
/// camera centre within `pos_m`.
fn check_camera(j: &serde_json::Value, truth: &PinholeCamera, focal_rel: f64, r_tol: f64, pos_m: f64) {
    let k = rows(j, "K");
    assert!((k[0] - truth.k[0][0]).abs() / truth.k[0][0] < focal_rel, "fx {} vs {}", k[0], truth.k[0][0]);
    let r = rows(j, "R");
    let rt: Vec<f64> = truth.r.iter().flatten().copied().collect();
    let dr = r.iter().zip(&rt).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(dr < r_tol, "R {r:?} vs {rt:?}");
    let pos: Vec<f64> =
        j["camera_match"]["position_m"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let c = truth.center_world();
    let dp = (DVec3::new(pos[0], pos[1], pos[2]) - c).length();
    assert!(dp < pos_m, "position {pos:?} vs {c}");
}

#[test]
fn rectangle_on_a_rendered_plate_matches_the_true_camera_and_draws_the_grid() {
    let dir = temp_dir("rect");
    let plate = dir.join("plate.png");
    let cam = floor_camera();
    let corners = write_plate(&plate, &cam);
    let out = dir.join("camera.json");
    let o = inlay(&[
        "camera-match",
        plate.to_str().unwrap(),
        "--rectangle",
        &rectangle_arg(&corners, &FLOOR_BOARD),
        "--size",
        &size_arg(&FLOOR_BOARD),
        "--out",
        out.to_str().unwrap(),
        "--grid",
        "0.1",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    println!("{}", String::from_utf8_lossy(&o.stdout));
    let j = json(&out);
    for key in ["width", "height", "K", "dist", "R", "t", "rms_px", "std", "camera_match"] {
        assert!(j.get(key).is_some(), "{key} missing");
    }
    assert_eq!(j["camera_match"]["focal_source"], "solved from the points (no EXIF focal length)");
    assert!(j["std"]["fx"].as_f64().is_some_and(|s| s > 0.0 && s < 20.0), "{}", j["std"]);
    // Clicked to 0.1 px: the camera is the true one, in the chessboard's world frame.
    check_camera(&j, &cam, 0.005, 0.002, 0.01);
    // A scene camera as it is.
    let read = inlay_io::read_camera(&out).expect("read_camera");
    assert_eq!(read.width, 960);
    // The picture beside the camera: the plate with the grid drawn.
    let picture = dir.join("camera.match.png");
    let img = inlay_io::read_rgb8(&picture).expect("picture written");
    assert_eq!((img.width, img.height), (960, 640));
    let yellow = img.data.iter().filter(|p| **p == [255, 220, 40]).count();
    assert!(yellow > 2000, "{yellow} grid pixels");
    // The grid's lines at 0.1 m fall on the board's square edges: the midpoint of an edge
    // between two inner corners is drawn (yellow, or under an axis or the outline).
    let plain = inlay_io::read_rgb8(&plate).unwrap();
    let mut on = 0;
    let mut total = 0;
    for j in 1..FLOOR_BOARD.rows - 1 {
        for i in 1..FLOOR_BOARD.cols - 2 {
            let a = corners[j * FLOOR_BOARD.cols + i];
            let b = corners[j * FLOOR_BOARD.cols + i + 1];
            let m = (a + b) / 2.0;
            let (x, y) = (m.x.round() as usize, m.y.round() as usize);
            total += 1;
            let near = (-1i64..=1).any(|dy| {
                (-1i64..=1).any(|dx| {
                    let (xx, yy) = ((x as i64 + dx) as usize, (y as i64 + dy) as usize);
                    img.get(xx, yy) != plain.get(xx, yy)
                })
            });
            on += near as usize;
        }
    }
    assert_eq!(on, total, "grid misses board edges");
}

/// The lines file of a board's outer rows and columns, its corner 0 as origin and its first
/// row as the scale.
fn lines_json(corners: &[DVec2], b: &Chessboard) -> String {
    let p = |i: usize| format!("[{:.2}, {:.2}]", corners[i].x, corners[i].y);
    let (c, r) = (b.cols, b.rows);
    format!(
        r#"{{"x_lines": [[{}, {}], [{}, {}]], "y_lines": [[{}, {}], [{}, {}]], "origin_px": {},
            "scale": {{"from_px": {}, "to_px": {}, "length_m": {}}}}}"#,
        p(0),
        p(c - 1),
        p((r - 1) * c),
        p(r * c - 1),
        p(0),
        p((r - 1) * c),
        p(c - 1),
        p(r * c - 1),
        p(0),
        p(0),
        p(c - 1),
        (c - 1) as f64 * b.square
    )
}

#[test]
fn lines_file_end_to_end() {
    let dir = temp_dir("lines");
    let plate = dir.join("plate.png");
    let cam = floor_camera();
    let corners = write_plate(&plate, &cam);
    let lines = dir.join("lines.json");
    std::fs::write(&lines, lines_json(&corners, &FLOOR_BOARD)).unwrap();
    let out = dir.join("cam.json");
    let picture = dir.join("lines.png");
    let o = inlay(&[
        "camera-match",
        plate.to_str().unwrap(),
        "--lines",
        lines.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--picture",
        picture.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json(&out);
    assert_eq!(j["camera_match"]["method"], "lines");
    check_camera(&j, &cam, 0.005, 0.002, 0.01);
    assert!(picture.exists());
    // With the focal length given (mm over the sensor width), the same camera.
    let out2 = dir.join("cam2.json");
    let o = inlay(&[
        "camera-match",
        plate.to_str().unwrap(),
        "--lines",
        lines.to_str().unwrap(),
        "--out",
        out2.to_str().unwrap(),
        "--focal-mm",
        "20",
        "--sensor-mm",
        "24",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j2 = json(&out2);
    assert_eq!(j2["camera_match"]["focal_source"], "--focal-mm and --sensor-mm");
    assert!(j2["std"]["fx"].is_null());
    check_camera(&j2, &cam, 1e-9, 0.002, 0.01);
}

fn fails_with(args: &[&str], needle: &str) {
    let o = inlay(args);
    let e = stderr(&o);
    println!("{}", e.trim());
    assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
    assert_eq!(e.trim().lines().count(), 1, "{e}");
    assert!(e.starts_with("error: ") && e.contains(needle), "{args:?}: {e}");
}

#[test]
fn bad_inputs_exit_2_with_one_line() {
    let dir = temp_dir("bad");
    let plate = dir.join("plate.png");
    let corners = write_plate(&plate, &floor_camera());
    let p = plate.to_str().unwrap();
    let out = dir.join("c.json");
    let o = out.to_str().unwrap();
    // Collinear corners.
    fails_with(
        &["camera-match", p, "--rectangle", "100,100;200,100;300,100;100,300", "--size", "1,1", "--out", o],
        "collinear",
    );
    fails_with(
        &["camera-match", p, "--rectangle", "100,100;200,100;300", "--size", "1,1", "--out", o],
        "four corners",
    );
    fails_with(
        &[
            "camera-match",
            p,
            "--rectangle",
            &rectangle_arg(&corners, &FLOOR_BOARD),
            "--size",
            "1,-1",
            "--out",
            o,
        ],
        "positive",
    );
    // A frontal view without EXIF: the focal length cannot be solved.
    let front = dir.join("front.png");
    let centre = FLOOR_BOARD.centre();
    let fcam =
        PinholeCamera::look_at(960, 640, 800.0, centre + DVec3::new(0.0, -0.001, 1.6), centre, DVec3::Y);
    let fc = write_plate(&front, &fcam);
    fails_with(
        &[
            "camera-match",
            front.to_str().unwrap(),
            "--rectangle",
            &rectangle_arg(&fc, &FLOOR_BOARD),
            "--size",
            &size_arg(&FLOOR_BOARD),
            "--out",
            o,
        ],
        "--focal-mm",
    );
    // --focal-mm alone on a photo without EXIF.
    fails_with(
        &[
            "camera-match",
            p,
            "--rectangle",
            &rectangle_arg(&corners, &FLOOR_BOARD),
            "--size",
            "1,0.6",
            "--out",
            o,
            "--focal-mm",
            "20",
        ],
        "--sensor-mm",
    );
    // Parallel lines: the board seen square-on to its rows.
    let square_on = dir.join("square.png");
    let scam = PinholeCamera::look_at(960, 640, 800.0, centre + DVec3::new(0.0, -1.5, 1.2), centre, DVec3::Z);
    let sc = write_plate(&square_on, &scam);
    let lines = dir.join("parallel.json");
    std::fs::write(&lines, lines_json(&sc, &FLOOR_BOARD)).unwrap();
    fails_with(
        &["camera-match", square_on.to_str().unwrap(), "--lines", lines.to_str().unwrap(), "--out", o],
        "parallel in the image",
    );
    // Unknown keys in the lines file name the key and list the valid ones.
    let bogus = dir.join("bogus.json");
    let text = lines_json(&corners, &FLOOR_BOARD).replacen('{', "{\"bogus\": 1, ", 1);
    std::fs::write(&bogus, text).unwrap();
    fails_with(&["camera-match", p, "--lines", bogus.to_str().unwrap(), "--out", o], "unknown field `bogus`");
    let nested = dir.join("nested.json");
    let text = lines_json(&corners, &FLOOR_BOARD).replace("\"length_m\"", "\"len\": 2, \"length_m\"");
    std::fs::write(&nested, text).unwrap();
    fails_with(&["camera-match", p, "--lines", nested.to_str().unwrap(), "--out", o], "`len`");
    assert!(!out.exists());
    // Neither target, or both.
    let e = inlay(&["camera-match", p, "--out", o]);
    assert_eq!(e.status.code(), Some(2));
}

// --- EXIF ---------------------------------------------------------------------------------

enum Tag {
    Rational(u16, u32, u32),
    Short(u16, u16),
    Long(u16, u32),
}

/// A JPEG APP1 EXIF segment (little-endian TIFF) holding `tags` in the Exif IFD.
fn exif_app1(tags: &[Tag]) -> Vec<u8> {
    let mut tiff: Vec<u8> = b"II*\0".to_vec();
    tiff.extend(8u32.to_le_bytes());
    // IFD0: one entry, the Exif IFD pointer.
    let exif_ifd = 8 + 2 + 12 + 4;
    tiff.extend(1u16.to_le_bytes());
    tiff.extend(0x8769u16.to_le_bytes());
    tiff.extend(4u16.to_le_bytes());
    tiff.extend(1u32.to_le_bytes());
    tiff.extend((exif_ifd as u32).to_le_bytes());
    tiff.extend(0u32.to_le_bytes());
    // Exif IFD, then the rationals' data.
    let mut data_at = exif_ifd + 2 + 12 * tags.len() + 4;
    let mut data = Vec::new();
    tiff.extend((tags.len() as u16).to_le_bytes());
    for t in tags {
        match *t {
            Tag::Rational(tag, n, d) => {
                tiff.extend(tag.to_le_bytes());
                tiff.extend(5u16.to_le_bytes());
                tiff.extend(1u32.to_le_bytes());
                tiff.extend((data_at as u32).to_le_bytes());
                data.extend(n.to_le_bytes());
                data.extend(d.to_le_bytes());
                data_at += 8;
            }
            Tag::Short(tag, v) => {
                tiff.extend(tag.to_le_bytes());
                tiff.extend(3u16.to_le_bytes());
                tiff.extend(1u32.to_le_bytes());
                tiff.extend(v.to_le_bytes());
                tiff.extend([0, 0]);
            }
            Tag::Long(tag, v) => {
                tiff.extend(tag.to_le_bytes());
                tiff.extend(4u16.to_le_bytes());
                tiff.extend(1u32.to_le_bytes());
                tiff.extend(v.to_le_bytes());
            }
        }
    }
    tiff.extend(0u32.to_le_bytes());
    tiff.extend(data);
    let mut seg = vec![0xFF, 0xE1];
    seg.extend(((tiff.len() + 8) as u16).to_be_bytes());
    seg.extend(b"Exif\0\0");
    seg.extend(tiff);
    seg
}

/// Writes `img` as a JPEG with the EXIF segment right after SOI.
fn write_jpeg_with_exif(path: &Path, img: &Image<u8>, tags: &[Tag]) {
    let tmp = path.with_extension("plain.jpg");
    inlay_io::write_rgb8(&tmp, &img.map(|&g| [g, g, g])).unwrap();
    let bytes = std::fs::read(&tmp).unwrap();
    assert_eq!(&bytes[..2], &[0xFF, 0xD8]);
    let mut out = bytes[..2].to_vec();
    out.extend(exif_app1(tags));
    out.extend(&bytes[2..]);
    std::fs::write(path, out).unwrap();
}

/// A camera with f = 1000 px on a 1200-px-wide, 23.5 mm sensor (19.583 mm lens; a 3:2 frame,
/// so its 35 mm equivalent is 30 mm): `inlay calibrate` on chessboard views of it and the
/// EXIF focal length of a JPEG from it agree, and the camera match of the reference view (EXIF
/// focal, clicked board corners) agrees with calibrate's reference pose.
#[test]
fn exif_focal_agrees_with_the_chessboard_calibration() {
    let dir = temp_dir("exif");
    let board = Chessboard { cols: 9, rows: 6, square: 0.03 };
    let (w, h, f) = (1200u32, 800u32, 1000.0);
    let range = PoseRange { distance: [0.45, 0.6], max_tilt_deg: 40.0, max_roll_deg: 20.0, margin_px: 20.0 };
    let k = [f, f, (w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0];
    let cams = random_cameras(6, [w, h], k, Distortion::default(), &board, &range, 5);
    assert_eq!(cams.len(), 6);
    let mut views = Vec::new();
    let mut last = None;
    for (i, c) in cams.iter().enumerate() {
        let v = render_view(
            c,
            &board,
            &RenderOptions { noise_sigma: 0.005, seed: i as u64, ..Default::default() },
        );
        let p = dir.join(format!("view{i}.png"));
        inlay_io::write_rgb8(&p, &v.image.map(|&g| [g, g, g])).unwrap();
        views.push(p.display().to_string());
        last = Some(v);
    }
    let cal_out = dir.join("calibration.json");
    let mut args = vec!["calibrate".to_string()];
    args.extend(views.iter().cloned());
    args.extend(
        ["--board", "9x6", "--square", "0.03", "--fix-k3", "--zero-tangent", "--out"].map(String::from),
    );
    args.push(cal_out.display().to_string());
    let o = inlay(&args.iter().map(|s| s.as_str()).collect::<Vec<_>>());
    assert!(o.status.success(), "{}", stderr(&o));
    let cal = json(&cal_out);
    let cal_f = rows(&cal, "K")[0];
    // The reference view (the last) as a JPEG with the lens in EXIF.
    let reference = last.unwrap();
    let sensor_mm = 23.5;
    let focal_mm = f * sensor_mm / w as f64;
    let lens = [
        Tag::Rational(0x920A, (focal_mm * 10_000.0).round() as u32, 10_000),
        Tag::Long(0xA002, w),
        Tag::Rational(0xA20E, w * 1000, 2350),
        Tag::Short(0xA210, 3),
    ];
    let jpeg = dir.join("reference.jpg");
    write_jpeg_with_exif(&jpeg, &reference.image, &lens);
    let exif = inlay_io::exif::read_lens(&jpeg).unwrap();
    let (exif_f, _) = exif.focal_px(w, h).unwrap();
    println!("focal: EXIF {exif_f:.3} px, calibrate {cal_f:.3} px, truth {f}");
    assert!((exif_f - f).abs() < 0.01, "{exif_f}");
    assert!((exif_f - cal_f).abs() / cal_f < 0.003, "EXIF {exif_f} vs calibrate {cal_f}");
    // Camera match of the JPEG with the EXIF focal: the clicked (true) board corners.
    let out = dir.join("match.json");
    let o = inlay(&[
        "camera-match",
        jpeg.to_str().unwrap(),
        "--rectangle",
        &rectangle_arg(&reference.corners, &board),
        "--size",
        &size_arg(&board),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json(&out);
    assert_eq!(j["camera_match"]["focal_source"], "EXIF focal length and focal-plane resolution");
    assert!((j["camera_match"]["sensor_width_mm"].as_f64().unwrap() - sensor_mm).abs() < 1e-6);
    let mf = rows(&j, "K")[0];
    assert!((mf - exif_f).abs() < 1e-9);
    // Its pose is calibrate's reference pose (world = the reference board for both).
    let (r, rc) = (rows(&j, "R"), rows(&cal, "R"));
    let dr = r.iter().zip(&rc).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(dr < 0.003, "R {r:?} vs calibrate {rc:?}");
    // The 35 mm equivalent alone (30 mm on a 3:2 frame) gives the same focal length.
    let jpeg35 = dir.join("reference35.jpg");
    write_jpeg_with_exif(&jpeg35, &reference.image, &[Tag::Short(0xA405, 30)]);
    let (f35, _) = inlay_io::exif::read_lens(&jpeg35).unwrap().focal_px(w, h).unwrap();
    assert!((f35 - f).abs() / f < 1e-3, "{f35}");
    assert!((f35 - cal_f).abs() / cal_f < 0.003, "35 mm {f35} vs calibrate {cal_f}");
}
