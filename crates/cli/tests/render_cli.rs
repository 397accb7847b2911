//! `inlay render` end to end: outputs by extension, passes, and bad input (one clear line
//! naming the file and key, exit 2, no panic, no output file).

use std::path::{Path, PathBuf};
use std::process::Command;

fn inlay() -> Command {
    Command::new(env!("CARGO_BIN_EXE_inlay"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("inlay-render-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

const CAMERA: &str = r#"{"width": 32, "height": 24, "K": [[30, 0, 15.5], [0, 30, 11.5], [0, 0, 1]],
    "R": [[1, 0, 0], [0, 0, -1], [0, 1, 0]], "t": [0, 0.5, 4]}"#;

fn write_scene(dir: &Path, objects: &str, extra: &str) -> PathBuf {
    let p = dir.join("scene.json");
    std::fs::write(
        &p,
        format!(
            r#"{{"camera": {CAMERA}, "environment": {{"radiance": [1, 1, 1]}}, "objects": [{objects}]{extra},
                "render": {{"spp": 4}}}}"#
        ),
    )
    .unwrap();
    p
}

/// Runs and returns (exit code, stderr).
fn run(args: &[&str]) -> (i32, String) {
    let out = inlay().arg("render").args(args).output().unwrap();
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn assert_clean_failure(code: i32, err: &str, must_contain: &[&str]) {
    assert_eq!(code, 2, "exit code; stderr: {err}");
    assert!(!err.contains("panicked"), "panic: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "one line expected: {err}");
    assert!(lines[0].starts_with("error: "), "{err}");
    for m in must_contain {
        assert!(err.contains(m), "{m:?} missing in: {err}");
    }
}

#[test]
fn writes_every_format_and_pass_layers() {
    let d = tmp("formats");
    let scene = write_scene(&d, r#"{"type": "sphere", "center": [0, 0, 0.5], "radius": 0.5}"#, "");
    for ext in ["exr", "hdr", "pfm", "png", "jpg"] {
        let out = d.join(format!("out.{ext}"));
        let (code, err) = run(&[scene.to_str().unwrap(), "--out", out.to_str().unwrap(), "--spp", "2"]);
        assert_eq!(code, 0, "{ext}: {err}");
        let img = inlay_io::read_rgb(&out).unwrap();
        assert_eq!((img.width, img.height), (32, 24));
    }
    let out = d.join("passes.exr");
    let (code, err) = run(&[
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--passes",
        "beauty,alpha,depth,normal,albedo,mask",
        "--width",
        "16",
        "--height",
        "12",
    ]);
    assert_eq!(code, 0, "{err}");
    let (w, h, channels) = inlay_io::exr_io::read_exr_channels(&out).unwrap();
    assert_eq!((w, h), (16, 12));
    let names: Vec<&str> = channels.iter().map(|(n, _)| n.as_str()).collect();
    for n in ["R", "G", "B", "alpha.A", "depth.Z", "normal.X", "albedo.R", "mask.Y"] {
        assert!(names.contains(&n), "{n} missing from {names:?}");
    }
    // Depth of the sphere's front at the image centre: the camera is 4 m from the origin.
    let depth = &channels.iter().find(|(n, _)| n == "depth.Z").unwrap().1;
    let centre = depth[6 * 16 + 8];
    assert!((centre - 3.5).abs() < 0.2, "centre depth {centre}");
}

#[test]
fn missing_mesh_names_the_file_and_key() {
    let d = tmp("mesh");
    let scene = write_scene(&d, r#"{"type": "mesh", "path": "nowhere.obj"}"#, "");
    let out = d.join("o.exr");
    let (code, err) = run(&[scene.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_clean_failure(code, &err, &["scene.json", "objects[0].path", "nowhere.obj"]);
    assert!(!out.exists());
}

#[test]
fn missing_scene_file_is_named_once() {
    let d = tmp("noscene");
    let scene = d.join("absent.json");
    let out = d.join("o.exr");
    let (code, err) = run(&[scene.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_clean_failure(code, &err, &["absent.json"]);
    assert_eq!(err.matches("absent.json").count(), 1, "the path once, without an empty key: {err}");
    assert!(!out.exists());
}

#[test]
fn malformed_json_and_unknown_material() {
    let d = tmp("json");
    let p = d.join("bad.json");
    std::fs::write(&p, "{\"camera\": [1, 2").unwrap();
    let out = d.join("o.png");
    let (code, err) = run(&[p.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_clean_failure(code, &err, &["bad.json"]);
    let scene = write_scene(
        &d,
        r#"{"type": "sphere", "center": [0, 0, 0.5], "radius": 0.5, "material": {"type": "velvet"}}"#,
        "",
    );
    let (code, err) = run(&[scene.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_clean_failure(code, &err, &["objects[0].material", "velvet", "diffuse", "roughplastic", "mirror"]);
    assert!(!out.exists());
}

#[test]
fn nan_vertices_are_rejected() {
    let d = tmp("nan");
    std::fs::write(d.join("bad.obj"), "v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n").unwrap();
    let scene = write_scene(&d, r#"{"type": "mesh", "path": "bad.obj"}"#, "");
    let out = d.join("o.exr");
    let (code, err) = run(&[scene.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_clean_failure(code, &err, &["bad.obj"]);
    assert!(!out.exists());
}

#[test]
fn truncated_environment_map_names_itself() {
    let d = tmp("trunc");
    let env = d.join("env.exr");
    let img = inlay_core::Image::new(64, 32, inlay_core::Rgb::splat(0.5));
    inlay_io::write_rgb(&env, &img).unwrap();
    let bytes = std::fs::read(&env).unwrap();
    std::fs::write(&env, &bytes[..bytes.len() / 2]).unwrap();
    let p = d.join("scene.json");
    std::fs::write(&p, format!(r#"{{"camera": {CAMERA}, "environment": {{"path": "env.exr"}}}}"#)).unwrap();
    let out = d.join("o.exr");
    let (code, err) = run(&[p.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_clean_failure(code, &err, &["environment.path", "env.exr"]);
    assert!(!out.exists());
}

#[test]
fn zero_size_images_are_refused() {
    let d = tmp("zero");
    let p = d.join("scene.json");
    std::fs::write(&p, r#"{"camera": {"width": 0, "height": 0, "K": [[30, 0, 0], [0, 30, 0], [0, 0, 1]], "R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "t": [0, 0, 0]}}"#).unwrap();
    let out = d.join("o.exr");
    let (code, err) = run(&[p.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_clean_failure(code, &err, &["camera", "0x0"]);
    let scene = write_scene(&d, "", "");
    let (code, err) =
        run(&[scene.to_str().unwrap(), "--out", out.to_str().unwrap(), "--width", "0", "--height", "0"]);
    assert_clean_failure(code, &err, &["width"]);
    assert!(!out.exists());
}

#[test]
fn unknown_pass_and_output_format_list_the_valid_ones() {
    let d = tmp("names");
    let scene = write_scene(&d, "", "");
    let (code, err) = run(&[
        scene.to_str().unwrap(),
        "--out",
        d.join("o.exr").to_str().unwrap(),
        "--passes",
        "beauty,shadow",
    ]);
    assert_clean_failure(code, &err, &["shadow", "alpha", "depth"]);
    let (code, err) = run(&[scene.to_str().unwrap(), "--out", d.join("o.bmp").to_str().unwrap()]);
    assert_clean_failure(code, &err, &["bmp", "exr", "png"]);
}
