//! `inlay stereo` end to end on views rendered by inlay (the stereo crate's fixture: a
//! textured table with a box and a sphere), and its one-line refusals of bad pairs.

#[path = "../../stereo/tests/common/mod.rs"]
mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use glam::DVec3;

fn inlay(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_inlay")).args(args).output().expect("run inlay")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The fixture at 320×240: photos, camera.json (intrinsics) and the two pose files.
struct Shot {
    dir: PathBuf,
    left: PathBuf,
    right: PathBuf,
    camera: PathBuf,
    poses: String,
}

fn shot(name: &str, right_shift: DVec3) -> Shot {
    let dir = common::fixture_dir(&format!("cli_{name}"));
    let scene = common::write_assets(&dir);
    let (lc, rc0) = common::cameras(320, 240, 300.0);
    let mut rc = rc0.clone();
    let c = rc0.center_world() + right_shift;
    let t = -(rc0.camera_from_world_rotation() * c);
    rc.t = t.to_array();
    let (a, _) = common::render_view(&dir, &scene, &lc, 4);
    let (b, _) = common::render_view(&dir, &scene, &rc, 4);
    let (left, right) = (dir.join("left.png"), dir.join("right.png"));
    inlay_io::write_rgb(&left, &a).unwrap();
    inlay_io::write_rgb(&right, &b).unwrap();
    // The camera file: intrinsics (its pose is not used with --poses).
    let camera = dir.join("camera.json");
    std::fs::write(&camera, serde_json::to_string(&lc).unwrap()).unwrap();
    let (lp, rp) = (dir.join("left_pose.json"), dir.join("right_pose.json"));
    std::fs::write(&lp, serde_json::to_string(&lc).unwrap()).unwrap();
    std::fs::write(&rp, serde_json::to_string(&rc).unwrap()).unwrap();
    Shot { dir, left, right, camera, poses: format!("{},{}", lp.display(), rp.display()) }
}

/// Positions of a binary PLY written by `inlay stereo` (x y z nx ny nz as floats, then rgb).
fn ply_points(path: &Path) -> Vec<[f32; 6]> {
    let bytes = std::fs::read(path).unwrap();
    let marker = b"end_header\n";
    let end = bytes.windows(marker.len()).position(|w| w == marker).unwrap() + marker.len();
    let header = std::str::from_utf8(&bytes[..end]).unwrap();
    assert!(header.contains("format binary_little_endian 1.0"), "{header}");
    assert!(header.contains("property float nx") && header.contains("property uchar red"), "{header}");
    let n: usize = header.lines().find_map(|l| l.strip_prefix("element vertex ")).unwrap().parse().unwrap();
    let body = &bytes[end..];
    assert_eq!(body.len(), n * 27);
    body.chunks_exact(27)
        .map(|r| std::array::from_fn(|k| f32::from_le_bytes(r[4 * k..4 * k + 4].try_into().unwrap())))
        .collect()
}

#[test]
fn stereo_writes_depth_points_and_pictures() {
    let sh = shot("ok", DVec3::ZERO);
    let out = sh.dir.join("out");
    let _ = std::fs::remove_dir_all(&out);
    let o = inlay(&[
        "stereo",
        s(&sh.left),
        s(&sh.right),
        "--camera",
        s(&sh.camera),
        "--poses",
        &sh.poses,
        "--out",
        s(&out),
        "--disparities",
        "64",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let coverage = report["coverage"].as_f64().unwrap();
    for f in [
        "points.ply",
        "depth.exr",
        "depth.png",
        "disparity.png",
        "rectified_left.png",
        "rectified_right.png",
        "rectified/left.png",
        "rectified/right.png",
        "stereo.json",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // The cloud on the true surfaces, in the world frame of the pose files.
    let pts = ply_points(&out.join("points.ply"));
    let mut d: Vec<f64> = pts
        .iter()
        .map(|p| common::surface_distance(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)))
        .collect();
    d.sort_by(f64::total_cmp);
    let med = d[d.len() / 2];
    println!(
        "cli: coverage {:.1} %, {} points, median surface distance {:.2} mm",
        coverage * 100.0,
        pts.len(),
        med * 1e3
    );
    assert!(coverage > 0.8, "{coverage}");
    assert!(pts.len() > 40_000, "{}", pts.len());
    assert!(med < 0.003, "{med}");
    // Depth and confidence layers, 0 where invalid, depths of the table's distances.
    let (_, _, channels) = inlay_io::exr_io::read_exr_channels(&out.join("depth.exr")).unwrap();
    let names: Vec<String> = channels.iter().map(|c| c.0.clone()).collect();
    assert!(
        names.contains(&"depth.Z".to_string()) && names.contains(&"confidence.Y".to_string()),
        "{names:?}"
    );
    let z = &channels.iter().find(|c| c.0 == "depth.Z").unwrap().1;
    let valid: Vec<f32> = z.iter().copied().filter(|v| *v > 0.0).collect();
    assert!(valid.iter().all(|v| (0.3..4.0).contains(v)), "depths out of range");
    assert!(z.contains(&0.0));
}

#[test]
fn bad_pairs_exit_2_with_one_line() {
    let sh = shot("bad", DVec3::ZERO);
    let out = sh.dir.join("out");
    let base = |left: &Path, right: &Path, poses: &str| {
        inlay(&["stereo", s(left), s(right), "--camera", s(&sh.camera), "--poses", poses, "--out", s(&out)])
    };
    let expect = |o: Output, what: &str| {
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{e}");
        assert_eq!(e.trim().lines().count(), 1, "{e}");
        assert!(e.starts_with("error: ") && e.contains(what), "{what}: {e}");
    };
    // The same photo twice.
    expect(base(&sh.left, &sh.left, &sh.poses), "zero baseline");
    // The same pose twice (a copy of the photo): zero baseline too.
    let lp = sh.poses.split(',').next().unwrap().to_string();
    expect(base(&sh.left, &sh.right, &format!("{lp},{lp}")), "same camera centre");
    // Photos of different sizes.
    let small = sh.dir.join("small.png");
    let img = inlay_io::read_rgb(&sh.right).unwrap();
    inlay_io::write_rgb(&small, &img.resample_area(200, 150)).unwrap();
    expect(base(&sh.left, &small, &sh.poses), "differ in size");
    // No poses at all.
    let o = inlay(&["stereo", s(&sh.left), s(&sh.right), "--camera", s(&sh.camera), "--out", s(&out)]);
    expect(o, "--poses LEFT.json,RIGHT.json or --board");
    // Views without overlap: the right camera 1.2 m further right, looking the same way.
    let far = shot("far", DVec3::new(1.2, 0.0, 0.0));
    let o = inlay(&[
        "stereo",
        s(&far.left),
        s(&far.right),
        "--camera",
        s(&far.camera),
        "--poses",
        &far.poses,
        "--out",
        s(&far.dir.join("out")),
        "--disparities",
        "64",
    ]);
    expect(o, "do not overlap");
}

#[test]
fn board_poses_put_the_cloud_in_the_board_frame() {
    // The two views see a chessboard on the table: each pose from the board (detection +
    // PnP), the cloud in the board's frame (origin at its first inner corner, Z = 0 on it).
    let dir = common::fixture_dir("cli_board");
    let scene = common::write_assets_with_board(&dir);
    let (lc, rc) = common::cameras(640, 480, 600.0);
    let (a, _) = common::render_view(&dir, &scene, &lc, 4);
    let (b, _) = common::render_view(&dir, &scene, &rc, 4);
    let (left, right, camera) = (dir.join("left.png"), dir.join("right.png"), dir.join("camera.json"));
    inlay_io::write_rgb(&left, &a).unwrap();
    inlay_io::write_rgb(&right, &b).unwrap();
    std::fs::write(&camera, serde_json::to_string(&lc).unwrap()).unwrap();
    let out = dir.join("out");
    let bd = common::BOARD;
    let o = inlay(&[
        "stereo",
        s(&left),
        s(&right),
        "--camera",
        s(&camera),
        "--board",
        &format!("{}x{}", bd.cols, bd.rows),
        "--square",
        &bd.square.to_string(),
        "--out",
        s(&out),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for v in report["views"].as_array().unwrap() {
        assert_eq!(v["source"], "board");
        assert!(v["board_rms_px"].as_f64().unwrap() < 0.5, "{v}");
    }
    // Board frame → the scene's world: a translation by the board's origin.
    let pts = ply_points(&out.join("points.ply"));
    let mut d: Vec<f64> = pts
        .iter()
        .map(|p| {
            let w = DVec3::new(p[0] as f64 + bd.origin[0], p[1] as f64 + bd.origin[1], p[2] as f64);
            common::surface_distance(w)
        })
        .collect();
    d.sort_by(f64::total_cmp);
    let med = d[d.len() / 2];
    // Table points (|z| small) have +Z normals: Z is up.
    let up = pts.iter().filter(|p| p[2].abs() < 0.003).filter(|p| p[5] > 0.9).count() as f64
        / pts.iter().filter(|p| p[2].abs() < 0.003).count().max(1) as f64;
    println!(
        "board: {} points, median surface distance {:.2} mm, table normals up {:.1} %, board rms {} / {} px",
        pts.len(),
        med * 1e3,
        up * 100.0,
        report["views"][0]["board_rms_px"],
        report["views"][1]["board_rms_px"]
    );
    assert!(med < 0.003, "{med}");
    assert!(up > 0.8, "{up}");
}
