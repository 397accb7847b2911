//! `inlay insert --frames` and `inlay track`: frames rendered as separate processes equal one
//! run byte for byte; cameras tracked from a rendered chessboard sequence recover the true
//! path; the MP4 when ffmpeg is installed; bad input fails with one line naming the problem.
//!
//! Self-contained: plates are written by the test or rendered by `inlay render`.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use inlay_core::glam::{DMat3, DVec3};
use inlay_core::{Image, PinholeCamera, Rgb};

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("inlay_sequence_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn inlay(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_inlay")).args(args).output().expect("run inlay")
}

fn ok(o: &Output) -> String {
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{err}");
    err
}

fn failed(o: &Output) -> String {
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "expected exit 2, got {:?}: {err}", o.status.code());
    assert_eq!(err.lines().filter(|l| l.starts_with("error:")).count(), 1, "{err}");
    assert!(!err.contains("panicked"), "{err}");
    err
}

fn s(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

fn ffmpeg_installed() -> bool {
    Command::new("ffmpeg").arg("-version").output().map(|o| o.status.success()).unwrap_or(false)
}

// --- Frames as separate processes --------------------------------------------------------

const W: u32 = 160;
const H: u32 = 120;

fn camera_at(frame: u32) -> PinholeCamera {
    let a = (frame as f64 - 1.0) * 0.06;
    let eye = DVec3::new(3.0 * a.sin(), -3.0 * a.cos(), 1.6);
    PinholeCamera::look_at(W, H, 150.0, eye, DVec3::new(0.0, 0.0, 0.3), DVec3::Z)
}

/// A sequence scene over frames 1–8 whose plates are smooth gradients (different per frame)
/// and whose camera follows a camera-path file with key frames 1 and 8.
fn write_sequence(d: &Path) -> PathBuf {
    std::fs::create_dir_all(d.join("plates")).unwrap();
    for f in 1..=8u32 {
        let img = Image {
            width: W as usize,
            height: H as usize,
            data: (0..(W * H) as usize)
                .map(|i| {
                    let (x, y) = ((i % W as usize) as f32 / W as f32, (i / W as usize) as f32 / H as f32);
                    Rgb::new(0.2 + 0.3 * x, 0.25 + 0.2 * y, 0.3 + 0.02 * f as f32)
                })
                .collect(),
        };
        inlay_io::write_rgb(&d.join(format!("plates/frame_{f:04}.png")), &img).unwrap();
    }
    let key = |f: u32| {
        let c = camera_at(f);
        serde_json::json!({"frame": f, "R": c.r, "t": c.t})
    };
    let c1 = camera_at(1);
    std::fs::write(
        d.join("path.json"),
        serde_json::json!({
            "intrinsics": {"width": W, "height": H, "K": c1.k, "dist": [0, 0, 0, 0, 0]},
            "keyframes": [key(1), key(8)]
        })
        .to_string(),
    )
    .unwrap();
    let scene = d.join("scene.json");
    std::fs::write(
        &scene,
        serde_json::json!({
            "camera": serde_json::to_value(c1).unwrap(),
            "environment": {"radiance": [0.6, 0.65, 0.7]},
            "ground": {"z": 0, "size": 6, "albedo": [0.5, 0.5, 0.5], "shadow_catcher": true},
            "objects": [{"type": "sphere", "center": [0, 0, 0.3], "radius": 0.3,
                         "material": {"type": "roughplastic", "albedo": [0.7, 0.3, 0.2], "alpha": 0.2}}],
            "lights": [{"type": "distant", "direction": [0.4, -0.3, 0.8], "solid_angle_sr": 6.8e-5,
                        "radiance": [2e4, 1.9e4, 1.8e4]}],
            "render": {"spp": 4, "max_depth": 3},
            "sequence": {"frames": "1-8", "plates": "plates/frame_%04d.png", "cameras": {"path": "path.json"}}
        })
        .to_string(),
    )
    .unwrap();
    scene
}

fn bytes(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn interpolated_frames_report_what_they_rendered_and_bad_flags_are_one_line() {
    let d = temp_dir("interpolate");
    let scene = write_sequence(&d);
    let out = d.join("interp");
    let o = inlay(&[
        "insert",
        &s(&scene),
        "--frames",
        "1-8",
        "--interpolate",
        "4",
        "--out",
        &s(&out),
        "--json",
        "--no-video",
    ]);
    ok(&o);
    let json = String::from_utf8_lossy(&o.stdout).into_owned();
    let summary: serde_json::Value = serde_json::from_str(json.lines().last().unwrap()).unwrap();
    let frames = summary["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 8);
    for (i, f) in frames.iter().enumerate() {
        // In frame order; keys 1 and 5; 2–4 between them, 6–8 from key 5 alone.
        assert_eq!(f["frame"], i as u64 + 1);
        let key = i == 0 || i == 4;
        assert_eq!(f["role"], if key { "key" } else { "interpolated" }, "frame {}", i + 1);
        let share = f["rendered_share"].as_f64().unwrap();
        assert!(if key { share == 1.0 } else { share < 0.6 }, "frame {} rendered {share}", i + 1);
        assert!(out.join(format!("frame_{:04}.exr", i + 1)).is_file());
    }
    let err = failed(&inlay(&["insert", &s(&scene), "--interpolate", "4", "--out", &s(&d.join("x.exr"))]));
    assert!(err.contains("--interpolate makes the frames between key frames"), "{err}");
    let err = failed(&inlay(&[
        "insert",
        &s(&scene),
        "--frames",
        "1-8",
        "--interpolate",
        "0",
        "--out",
        &s(&d.join("y")),
    ]));
    assert!(err.contains("--interpolate K must be at least 1"), "{err}");
}

#[test]
fn frames_as_separate_processes_equal_one_run() {
    let d = temp_dir("processes");
    let scene = write_sequence(&d);
    let full = d.join("full");
    let t0 = std::time::Instant::now();
    let err = ok(&inlay(&["insert", &s(&scene), "--frames", "1-8", "--out", &s(&full)]));
    eprintln!("8 frames {W}x{H} in one run: {:.2} s", t0.elapsed().as_secs_f64());
    for f in [3u32, 4, 7] {
        let alone = d.join(format!("alone{f}"));
        ok(&inlay(&[
            "insert",
            &s(&scene),
            "--frames",
            &format!("{f}-{f}"),
            "--out",
            &s(&alone),
            "--threads",
            "1",
        ]));
        for ext in ["exr", "png"] {
            let name = format!("frame_{f:04}.{ext}");
            assert!(
                bytes(&alone.join(&name)) == bytes(&full.join(&name)),
                "{name} alone differs from the full run"
            );
        }
        // A one-frame run writes no video.
        assert!(!alone.join("final.mp4").exists());
        assert!(alone.join(format!("cameras_{f:04}-{f:04}.json")).is_file());
    }
    // Frames differ (camera, plate and sample streams), and frame 4 is not frame 3.
    assert!(bytes(&full.join("frame_0003.exr")) != bytes(&full.join("frame_0004.exr")));
    // The camera report: the path's cameras, interpolated between the key frames.
    let report: serde_json::Value =
        serde_json::from_slice(&bytes(&full.join("cameras_0001-0008.json"))).unwrap();
    let frames = report["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 8);
    for fr in frames {
        assert_eq!(fr["status"], "path");
    }
    // The path's centre moves linearly between key frames 1 and 8 (the truth moves on a
    // circle): frame 1 and 8 exact, frame 4 on the chord.
    let centre = |v: &serde_json::Value| {
        DVec3::new(v[0].as_f64().unwrap(), v[1].as_f64().unwrap(), v[2].as_f64().unwrap())
    };
    let (c1, c8) = (camera_at(1).center_world(), camera_at(8).center_world());
    assert!((centre(&frames[0]["center"]) - c1).length() < 1e-9);
    assert!((centre(&frames[7]["center"]) - c8).length() < 1e-9);
    assert!((centre(&frames[3]["center"]) - c1.lerp(c8, 3.0 / 7.0)).length() < 1e-9);
    assert!(report["path"]["frames"][3]["step_translation_m"].as_f64().unwrap() > 0.0);
    // The MP4.
    if ffmpeg_installed() {
        let mp4 = full.join("final.mp4");
        assert!(std::fs::metadata(&mp4).map(|m| m.len() > 1000).unwrap_or(false), "no final.mp4: {err}");
        let probe = Command::new("ffprobe")
            .args(["-v", "error", "-count_frames", "-select_streams", "v:0", "-show_entries"])
            .args(["stream=codec_name,pix_fmt,nb_read_frames", "-of", "csv=p=0", &s(&mp4)])
            .output();
        if let Ok(p) = probe {
            let text = String::from_utf8_lossy(&p.stdout).into_owned();
            eprintln!("ffprobe final.mp4: {text}");
            assert!(text.contains("h264") && text.contains("yuv420p") && text.contains('8'), "{text}");
        }
    } else {
        eprintln!("skipped: ffmpeg is not installed, so no MP4 is written (checking the note instead)");
        assert!(!full.join("final.mp4").exists());
        assert!(err.contains("ffmpeg is not installed"), "{err}");
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn merged_insert_tiles_equal_the_whole_frame() {
    let d = temp_dir("tiles");
    let scene = write_sequence(&d);
    let (whole, tiles) = (d.join("whole"), d.join("tiles"));
    ok(&inlay(&["insert", &s(&scene), "--frames", "5-5", "--out", &s(&whole)]));
    let mut names = Vec::new();
    for i in 1..=3 {
        ok(&inlay(&[
            "insert",
            &s(&scene),
            "--frames",
            "5-5",
            "--tile",
            &format!("{i}/3"),
            "--out",
            &s(&tiles),
        ]));
        let t = tiles.join(format!("frame_0005.tile{i}.exr"));
        assert!(t.is_file(), "{}", t.display());
        names.push(s(&t));
    }
    // Nothing is composited from a tile.
    assert!(!tiles.join("frame_0005.exr").exists());
    // Each tile carries its index, count and frame; a duplicate or a gap is refused.
    let tag = inlay_io::exr_io::read_tile_tag(Path::new(&names[1])).unwrap().expect("tile tag");
    assert_eq!((tag.index, tag.count, tag.frame, tag.width, tag.height), (2, 3, 5, W as usize, H as usize));
    let merged = tiles.join("frame_0005.layers.exr");
    let e = failed(&inlay(&["merge", &names[0], &names[2], &names[0], "--out", &s(&merged)]));
    assert!(e.contains("given twice"), "{e}");
    let e = failed(&inlay(&["merge", &names[0], &names[2], "--out", &s(&merged)]));
    assert!(e.contains("missing tile 2 of 3"), "{e}");
    let mut args = vec!["merge".to_string()];
    args.extend(names.iter().cloned());
    args.extend(["--out".into(), s(&merged)]);
    ok(&inlay(&args.iter().map(String::as_str).collect::<Vec<_>>()));
    ok(&inlay(&["insert", &s(&scene), "--frames", "5-5", "--layers", &s(&merged), "--out", &s(&tiles)]));
    for ext in ["exr", "png"] {
        let name = format!("frame_0005.{ext}");
        assert!(
            bytes(&tiles.join(&name)) == bytes(&whole.join(&name)),
            "{name}: merged tiles differ from the whole frame"
        );
    }
    // One tile's layers alone are not the frame's: refused (it composited a frame with two
    // bands missing).
    let one = d.join("one");
    let e =
        failed(&inlay(&["insert", &s(&scene), "--frames", "5-5", "--layers", &names[0], "--out", &s(&one)]));
    assert!(e.contains("tile 1/3 of frame 5") && e.contains("inlay merge"), "{e}");
    assert!(!one.join("frame_0005.exr").exists());
    let e = failed(&inlay(&["insert", &s(&scene), "--frames", "4-5", "--tile", "1/3", "--out", &s(&tiles)]));
    assert!(e.contains("one frame"), "{e}");
    let e = failed(&inlay(&["insert", &s(&scene), "--frames", "5-5", "--tile", "4/3", "--out", &s(&tiles)]));
    assert!(e.contains("--tile"), "{e}");
    let _ = std::fs::remove_dir_all(&d);
}

/// A unit cube's OBJ text, centred at (x, 0, 0.25), edge 0.5.
fn cube_obj(x: f64) -> String {
    let mut o = String::new();
    for z in [0.0, 0.5] {
        for y in [-0.25, 0.25] {
            for dx in [-0.25, 0.25] {
                o.push_str(&format!("v {} {y} {z}\n", x + dx));
            }
        }
    }
    for f in ["1 3 4 2", "5 6 8 7", "1 2 6 5", "3 7 8 4", "1 5 7 3", "2 4 8 6"] {
        o.push_str(&format!("f {f}\n"));
    }
    o
}

#[test]
fn per_frame_meshes_follow_the_frame() {
    let d = temp_dir("meshes");
    let scene = write_sequence(&d);
    std::fs::create_dir_all(d.join("meshes")).unwrap();
    for f in 1..=3u32 {
        std::fs::write(d.join(format!("meshes/cube_{f:04}.obj")), cube_obj(-0.6 + 0.4 * f as f64)).unwrap();
    }
    let with_mesh = |path: &str| {
        let mut v: serde_json::Value = serde_json::from_slice(&bytes(&scene)).unwrap();
        v["objects"].as_array_mut().unwrap().push(serde_json::json!({"type": "mesh", "path": path,
            "material": {"type": "diffuse", "albedo": [0.2, 0.4, 0.8]}}));
        v
    };
    let (moving, fixed) = (d.join("moving.json"), d.join("fixed.json"));
    std::fs::write(&moving, with_mesh("meshes/cube_%04d.obj").to_string()).unwrap();
    std::fs::write(&fixed, with_mesh("meshes/cube_0003.obj").to_string()).unwrap();
    let (run, alone) = (d.join("run"), d.join("alone"));
    ok(&inlay(&["insert", &s(&moving), "--frames", "1-3", "--out", &s(&run), "--no-video"]));
    ok(&inlay(&["insert", &s(&fixed), "--frames", "3-3", "--out", &s(&alone)]));
    assert!(
        bytes(&run.join("frame_0003.exr")) == bytes(&alone.join("frame_0003.exr")),
        "frame 3 is not cube_0003"
    );
    ok(&inlay(&["insert", &s(&fixed), "--frames", "2-2", "--out", &s(&alone)]));
    assert!(
        bytes(&run.join("frame_0002.exr")) != bytes(&alone.join("frame_0002.exr")),
        "frame 2 must be cube_0002"
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn motion_blurred_frames_alone_equal_the_run() {
    let d = temp_dir("shutter");
    let scene = write_sequence(&d);
    let text = std::fs::read_to_string(&scene).unwrap();
    let blurred = d.join("blurred.json");
    std::fs::write(&blurred, text.replace("\"max_depth\":3", "\"max_depth\":3,\"shutter\":0.5")).unwrap();
    assert!(std::fs::read_to_string(&blurred).unwrap().contains("shutter"));
    let (run, alone, sharp) = (d.join("run"), d.join("alone"), d.join("sharp"));
    ok(&inlay(&["insert", &s(&blurred), "--frames", "2-3", "--out", &s(&run), "--no-video"]));
    ok(&inlay(&["insert", &s(&blurred), "--frames", "3-3", "--out", &s(&alone)]));
    ok(&inlay(&["insert", &s(&scene), "--frames", "3-3", "--out", &s(&sharp)]));
    let name = "frame_0003.exr";
    assert!(bytes(&run.join(name)) == bytes(&alone.join(name)), "blurred frame 3 alone differs from the run");
    // The camera moves over the shutter: the image is not the sharp one.
    let (a, b) =
        (inlay_io::read_rgb(&run.join(name)).unwrap(), inlay_io::read_rgb(&sharp.join(name)).unwrap());
    let diff = a.data.iter().zip(&b.data).map(|(p, q)| (*p - *q).abs().max_element()).fold(0.0f32, f32::max);
    eprintln!("largest blurred − sharp difference: {diff:.3}");
    assert!(diff > 0.05, "{diff}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn video_plates_equal_their_images() {
    if !ffmpeg_installed() {
        eprintln!("skipped: ffmpeg is not installed (video plates are read through it)");
        return;
    }
    let d = temp_dir("video");
    let scene = write_sequence(&d);
    // A lossless video of the plates (FFV1, RGB): its frames decode to the PNGs' codes.
    let video = d.join("shot.mkv");
    let o = Command::new("ffmpeg")
        .args(["-hide_banner", "-loglevel", "error", "-y", "-framerate", "24", "-start_number", "1", "-i"])
        .arg(d.join("plates/frame_%04d.png"))
        .args(["-c:v", "ffv1", "-pix_fmt", "bgr0"])
        .arg(&video)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (from_images, from_video) = (d.join("images"), d.join("video"));
    ok(&inlay(&["insert", &s(&scene), "--frames", "2-3", "--out", &s(&from_images), "--no-video"]));
    ok(&inlay(&[
        "insert",
        &s(&scene),
        "--frames",
        "2-3",
        "--background",
        &s(&video),
        "--out",
        &s(&from_video),
        "--no-video",
    ]));
    for f in [2, 3] {
        let name = format!("frame_{f:04}.exr");
        assert!(bytes(&from_images.join(&name)) == bytes(&from_video.join(&name)), "{name}");
    }
    // A frame past the video's end names the video.
    let short = d.join("short.mkv");
    let o = Command::new("ffmpeg")
        .args(["-hide_banner", "-loglevel", "error", "-y", "-i"])
        .arg(&video)
        .args(["-frames:v", "5", "-c:v", "ffv1"])
        .arg(&short)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let e = failed(&inlay(&[
        "insert",
        &s(&scene),
        "--frames",
        "7-7",
        "--background",
        &s(&short),
        "--out",
        &s(&from_video),
    ]));
    assert!(e.contains("short.mkv") && e.contains("frame 7"), "{e}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn bad_sequence_input_is_one_line() {
    let d = temp_dir("bad");
    let scene = write_sequence(&d);
    let out = d.join("out");
    let e = failed(&inlay(&["insert", &s(&scene), "--frames", "5-2", "--out", &s(&out)]));
    assert!(e.contains("--frames") && e.contains("before"), "{e}");
    let e = failed(&inlay(&["insert", &s(&scene), "--frames", "7-12", "--out", &s(&out)]));
    assert!(e.contains("sequence.frames"), "{e}");
    let e = failed(&inlay(&["insert", &s(&scene), "--frames", "1-2", "--out", &s(&d.join("x.png"))]));
    assert!(e.contains("directory"), "{e}");
    // Without --frames a sequence scene says how to render it.
    let e = failed(&inlay(&["insert", &s(&scene), "--out", &s(&d.join("one.exr"))]));
    assert!(e.contains("--frames"), "{e}");
    // A missing plate is named, and nothing is rendered or written.
    std::fs::remove_file(d.join("plates/frame_0005.png")).unwrap();
    let e = failed(&inlay(&["insert", &s(&scene), "--frames", "4-6", "--out", &s(&out)]));
    assert!(e.contains("frame_0005.png"), "{e}");
    assert!(!out.join("frame_0004.exr").exists());
    // A video without ffmpeg (INLAY_FFMPEG names a command that does not exist).
    std::fs::write(d.join("shot.mp4"), b"not really a video").unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_inlay"))
        .args([
            "insert",
            &s(&scene),
            "--frames",
            "1-2",
            "--out",
            &s(&out),
            "--background",
            &s(&d.join("shot.mp4")),
        ])
        .env("INLAY_FFMPEG", d.join("no-such-ffmpeg"))
        .output()
        .unwrap();
    let e = failed(&o);
    assert!(e.contains("shot.mp4") && e.contains("ffmpeg"), "{e}");
    // Tracking plates that show no board, or whose names carry no frame number.
    let cam = d.join("camera.json");
    std::fs::write(&cam, serde_json::to_string(&camera_at(1)).unwrap()).unwrap();
    let p1 = s(&d.join("plates/frame_0001.png"));
    let p2 = s(&d.join("plates/frame_0002.png"));
    let track = |plates: &[&str]| {
        let mut args = vec!["track"];
        args.extend_from_slice(plates);
        let path = s(&d.join("path_out.json"));
        let cam = s(&cam);
        args.extend(["--camera", &cam, "--board", "9x6", "--square", "0.05", "--out", &path]);
        failed(&inlay(&args))
    };
    let e = track(&[&p1, &p2]);
    assert!(e.contains("no plate shows the 9x6 board") && e.contains("frame_0001.png"), "{e}");
    assert!(!d.join("path_out.json").exists());
    std::fs::copy(d.join("plates/frame_0001.png"), d.join("plate.png")).unwrap();
    let e = track(&[&s(&d.join("plate.png"))]);
    assert!(e.contains("--first-frame"), "{e}");
    // A scene whose sequence key is wrong names the key.
    let text = std::fs::read_to_string(&scene).unwrap().replace("\"1-8\"", "\"8-1\"");
    std::fs::write(d.join("bad_scene.json"), text).unwrap();
    let e = failed(&inlay(&["insert", &s(&d.join("bad_scene.json")), "--frames", "1-1", "--out", &s(&out)]));
    assert!(e.contains("sequence.frames"), "{e}");
    let _ = std::fs::remove_dir_all(&d);
}

// --- Chessboard tracking -----------------------------------------------------------------------

const BW: u32 = 320;
const BH: u32 = 240;
/// Inner corners (9 × 6; 10 × 7 squares) and square side.
const COLS: usize = 9;
const ROWS: usize = 6;
const SQUARE: f64 = 0.05;
/// The ground (and its texture) spans ±GROUND/2; texels per side.
const GROUND: f64 = 1.6;
const TEXELS: usize = 1600;
const FRAMES: u32 = 6;

/// The true camera of a frame: moving round and up the board.
fn board_camera(frame: u32) -> PinholeCamera {
    let target = DVec3::new((COLS - 1) as f64 * SQUARE / 2.0, -((ROWS - 1) as f64) * SQUARE / 2.0, 0.0);
    let az = (-95.0 + 4.0 * frame as f64).to_radians();
    let el = (58.0 + 1.5 * frame as f64).to_radians();
    let dist = 0.75 + 0.01 * frame as f64;
    let eye = target + dist * DVec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
    PinholeCamera::look_at(BW, BH, 330.0, eye, target, DVec3::Z)
}

/// The board's albedo at world (x, y): corner (i, j) at (i·s, −j·s), the square between
/// corners 0, 1, cols, cols + 1 dark (inlay_calibrate's order), a white margin, grey table.
fn board_albedo(x: f64, y: f64) -> f32 {
    let (u, v) = (x / SQUARE, -y / SQUARE);
    let inside = |m: f64| u >= -1.0 - m && u < COLS as f64 + m && v >= -1.0 - m && v < ROWS as f64 + m;
    if !inside(0.8) {
        0.35
    } else if !inside(0.0) {
        0.85
    } else if (u.floor() as i64 + v.floor() as i64).rem_euclid(2) == 0 {
        0.04
    } else {
        0.85
    }
}

fn write_board_plates(d: &Path) -> PathBuf {
    std::fs::create_dir_all(d.join("plates")).unwrap();
    let mut tex = Image::new(TEXELS, TEXELS, Rgb::ZERO);
    for row in 0..TEXELS {
        for col in 0..TEXELS {
            let mut a = 0.0;
            for (p, q) in [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)] {
                let x = (col as f64 + p) / TEXELS as f64 * GROUND - GROUND / 2.0;
                let y = GROUND / 2.0 - (row as f64 + q) / TEXELS as f64 * GROUND;
                a += board_albedo(x, y) / 4.0;
            }
            tex.data[row * TEXELS + col] = Rgb::splat(a);
        }
    }
    inlay_io::write_rgb(&d.join("board.exr"), &tex).unwrap();
    let scene_for = |cam: &PinholeCamera| {
        serde_json::json!({
            "camera": serde_json::to_value(cam).unwrap(),
            "environment": {"radiance": [1.0, 1.0, 1.0]},
            "ground": {"z": 0, "size": GROUND, "albedo": [0.5, 0.5, 0.5], "texture": "board.exr"},
            "render": {"spp": 16, "max_depth": 2}
        })
    };
    for f in 1..=FRAMES {
        let p = d.join(format!("plate_scene_{f}.json"));
        std::fs::write(&p, scene_for(&board_camera(f)).to_string()).unwrap();
        let out = d.join(format!("plates/frame_{f:04}.png"));
        ok(&inlay(&["render", &s(&p), "--frame", &f.to_string(), "--out", &s(&out)]));
    }
    let cam = d.join("camera.json");
    std::fs::write(&cam, serde_json::to_string(&board_camera(1)).unwrap()).unwrap();
    cam
}

fn rotation(v: &serde_json::Value) -> DMat3 {
    let m: [[f64; 3]; 3] = serde_json::from_value(v.clone()).unwrap();
    DMat3::from_cols_array_2d(&m).transpose()
}

fn vec3(v: &serde_json::Value) -> DVec3 {
    let a: [f64; 3] = serde_json::from_value(v.clone()).unwrap();
    DVec3::from_array(a)
}

/// (rotation error °, translation error m, centre error m) against the truth of `frame`.
fn pose_error(frame: u32, r: DMat3, t: DVec3) -> (f64, f64, f64) {
    let truth = board_camera(frame);
    let (rt, tt) = (truth.camera_from_world_rotation(), truth.camera_from_world_translation());
    let d = r * rt.transpose();
    let angle = ((d.x_axis.x + d.y_axis.y + d.z_axis.z - 1.0) / 2.0).clamp(-1.0, 1.0).acos().to_degrees();
    let centre = -(r.transpose() * t);
    (angle, (t - tt).length(), (centre - truth.center_world()).length())
}

#[test]
fn board_tracked_cameras_recover_the_true_path() {
    let d = temp_dir("board");
    let cam = write_board_plates(&d);
    // Frame 4 loses the board (a blank plate): it is interpolated from frames 3 and 5.
    let blank = Image::new(BW as usize, BH as usize, Rgb::splat(0.3));
    let hidden = d.join("plates/frame_0004.png");
    inlay_io::write_rgb(&hidden, &blank).unwrap();
    let plates: Vec<String> = (1..=FRAMES).map(|f| s(&d.join(format!("plates/frame_{f:04}.png")))).collect();
    let path = d.join("camera_path.json");
    let report = d.join("track_report.json");
    let mut args = vec!["track".to_string()];
    args.extend(plates.iter().cloned());
    for a in [
        "--camera",
        &s(&cam),
        "--board",
        "9x6",
        "--square",
        "0.05",
        "--out",
        &s(&path),
        "--report",
        &s(&report),
    ] {
        args.push(a.to_string());
    }
    let err = ok(&inlay(&args.iter().map(String::as_str).collect::<Vec<_>>()));
    eprintln!("{err}");
    assert!(err.contains("interpolated from frames 3 and 5"), "{err}");
    let p: serde_json::Value = serde_json::from_slice(&bytes(&path)).unwrap();
    let keys = p["keyframes"].as_array().unwrap();
    assert_eq!(keys.iter().map(|k| k["frame"].as_u64().unwrap()).collect::<Vec<_>>(), vec![1, 2, 3, 5, 6]);
    let (mut worst_deg, mut worst_m) = (0.0f64, 0.0f64);
    for k in keys {
        let f = k["frame"].as_u64().unwrap() as u32;
        let (deg, dt, dc) = pose_error(f, rotation(&k["R"]), vec3(&k["t"]));
        eprintln!("frame {f}: rotation {deg:.4}°, t {:.3} mm, centre {:.3} mm", dt * 1e3, dc * 1e3);
        worst_deg = worst_deg.max(deg);
        worst_m = worst_m.max(dt).max(dc);
    }
    assert!(worst_deg < 0.1 && worst_m < 1e-3, "worst {worst_deg:.4}°, {:.3} mm", worst_m * 1e3);
    let r: serde_json::Value = serde_json::from_slice(&bytes(&report)).unwrap();
    assert_eq!(r["missing"], serde_json::json!([4]));
    assert_eq!(r["frames"][3]["status"], "interpolated");
    assert_eq!(r["frames"][3]["from_frames"], serde_json::json!([3, 5]));
    assert!(r["frames"][3]["reason"].as_str().unwrap().contains("corners"), "{}", r["frames"][3]);
    let rms = r["path"]["rms_px"].as_f64().unwrap();
    eprintln!("tracking reprojection RMS {rms:.4} px");
    assert!(rms > 0.0 && rms < 0.3, "{rms}");

    // The same plates as a (lossless) video give the same path.
    if ffmpeg_installed() {
        let video = d.join("shot.mkv");
        let o = Command::new("ffmpeg")
            .args([
                "-hide_banner",
                "-loglevel",
                "error",
                "-y",
                "-framerate",
                "24",
                "-start_number",
                "1",
                "-i",
            ])
            .arg(d.join("plates/frame_%04d.png"))
            .args(["-c:v", "ffv1", "-pix_fmt", "bgr0"])
            .arg(&video)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let from_video = d.join("video_path.json");
        let e = ok(&inlay(&[
            "track",
            &s(&video),
            "--camera",
            &s(&cam),
            "--board",
            "9x6",
            "--square",
            "0.05",
            "--out",
            &s(&from_video),
        ]));
        assert!(e.contains("interpolated from frames 3 and 5"), "{e}");
        assert!(bytes(&from_video) == bytes(&path), "tracking the video differs from tracking its images");
    } else {
        eprintln!("skipped: ffmpeg is not installed, so tracking a video is not checked");
    }

    // The same through the scene: `cameras.board` in `inlay insert --frames` (frame 4 still
    // without its board: interpolated, the same alone as in a run).
    let scene = d.join("scene.json");
    std::fs::write(
        &scene,
        serde_json::json!({
            "camera": "camera.json",
            "environment": {"radiance": [1.0, 1.0, 1.0]},
            "ground": {"z": 0, "size": GROUND, "albedo": [0.5, 0.5, 0.5]},
            "objects": [{"type": "sphere", "center": [0.2, -0.12, 0.05], "radius": 0.05,
                         "material": {"type": "diffuse", "albedo": [0.8, 0.2, 0.2]}}],
            "render": {"spp": 4, "max_depth": 2},
            "sequence": {"frames": "1-6", "plates": "plates/frame_%04d.png",
                         "cameras": {"board": {"cols": 9, "rows": 6, "square": 0.05}}}
        })
        .to_string(),
    )
    .unwrap();
    let (out, alone) = (d.join("out"), d.join("alone"));
    ok(&inlay(&["insert", &s(&scene), "--frames", "3-5", "--out", &s(&out), "--no-video"]));
    ok(&inlay(&["insert", &s(&scene), "--frames", "4-4", "--out", &s(&alone)]));
    assert!(
        bytes(&out.join("frame_0004.exr")) == bytes(&alone.join("frame_0004.exr")),
        "frame 4 alone differs"
    );
    let rep: serde_json::Value = serde_json::from_slice(&bytes(&out.join("cameras_0003-0005.json"))).unwrap();
    for (i, f) in [3u32, 5].iter().enumerate() {
        let fr = &rep["frames"][2 * i];
        assert_eq!(fr["status"], "tracked");
        let (deg, dt, dc) = pose_error(*f, rotation(&fr["R"]), vec3(&fr["t"]));
        assert!(deg < 0.1 && dt < 1e-3 && dc < 1e-3, "frame {f}: {deg}°, {dt} m, {dc} m");
        assert!(fr["rms_px"].as_f64().unwrap() < 0.3);
    }
    assert_eq!(rep["frames"][1]["status"], "interpolated");
    assert_eq!(rep["missing"], serde_json::json!([4]));
    // The interpolated camera is the same as the tracked path's at frame 4.
    let key4 = &r["frames"][3];
    assert_eq!(rep["frames"][1]["t"], key4["t"]);
    let _ = std::fs::remove_dir_all(&d);
}
