//! Hostile input, by the command that reproduces each defect: sizes taken on trust from a
//! header or a flag, devices and FIFOs where a file is expected, outputs that cannot be
//! written, long names, usage errors. Each must give exit 2 and one `error:` line, at once.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A test's folder, removed when the test ends (its sparse giants and FIFOs with it).
struct TempDir(PathBuf);

impl std::ops::Deref for TempDir {
    type Target = PathBuf;
    fn deref(&self) -> &PathBuf {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn tmp(name: &str) -> TempDir {
    let d = std::env::temp_dir().join(format!("inlay-hostile-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    TempDir(d)
}

/// Runs `inlay ARGS` under a 4 GiB address-space limit and a 60 s deadline; returns (exit code,
/// stderr). An abort (out of memory) or a hang fails the test.
fn inlay(args: &[&str], envs: &[(&str, &str)]) -> (i32, String) {
    let mut cmd = Command::new("sh");
    cmd.arg("-c").arg("ulimit -v 4194304; exec \"$0\" \"$@\"").arg(env!("CARGO_BIN_EXE_inlay")).args(args);
    for (k, v) in envs {
        cmd.env(k, v);
    }
    let mut child = cmd.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let mut err = String::new();
            std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
            return (status.code().unwrap_or(-1), err);
        }
        if start.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            panic!("inlay {args:?} did not finish in 60 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn one_error_line(code: i32, err: &str, must: &[&str]) {
    assert_eq!(code, 2, "exit code; stderr: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "one line expected: {err}");
    assert!(lines[0].starts_with("error: "), "{err}");
    for m in must {
        assert!(err.contains(m), "{m:?} missing in: {err}");
    }
}

const CAMERA: &str = r#"{"width": 32, "height": 24, "K": [[30, 0, 15.5], [0, 30, 11.5], [0, 0, 1]],
    "R": [[1, 0, 0], [0, 0, -1], [0, 1, 0]], "t": [0, 0.5, 4]}"#;

fn scene(dir: &Path, camera: &str) -> PathBuf {
    let p = dir.join("scene.json");
    let text = format!(
        r#"{{"camera": {camera}, "environment": {{"radiance": [1, 1, 1]}},
            "objects": [{{"type": "sphere", "center": [0, 0, 0.5], "radius": 0.5}}], "render": {{"spp": 2}}}}"#
    );
    std::fs::write(&p, text).unwrap();
    p
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn usage_errors_are_one_line_with_a_hint() {
    let (code, err) = inlay(&["render", "--bogus"], &[]);
    one_error_line(code, &err, &["--bogus", "inlay render --help"]);
    let (code, err) = inlay(&["render"], &[]);
    one_error_line(code, &err, &["--out", "<SCENE>"]);
    let (code, err) = inlay(&["rendr", "x"], &[]);
    one_error_line(code, &err, &["rendr", "'render'", "inlay --help"]);
}

#[test]
fn threads_are_limited_and_clamped_to_the_cores() {
    let d = tmp("threads");
    let sc = scene(&d, CAMERA);
    let out = d.join("a.exr");
    let (code, err) = inlay(&["render", s(&sc), "--out", s(&out), "--threads", "100000"], &[]);
    one_error_line(code, &err, &["--threads", "100000", "limit 1024", "INLAY_LIMITS=threads="]);
    let (code, err) = inlay(&["render", s(&sc), "--out", s(&out), "--threads", "1000"], &[]);
    assert_eq!(code, 0, "{err}");
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    if cores < 1000 {
        assert!(err.contains(&format!("using {cores}")), "a note says the count was clamped: {err}");
    }
    let (code, err) = inlay(&["render", s(&sc), "--out", s(&out)], &[("INLAY_LIMITS", "thread=4")]);
    one_error_line(code, &err, &["INLAY_LIMITS", "unknown limit \"thread\"", "threads"]);
}

#[test]
fn image_headers_are_checked_before_allocating() {
    let d = tmp("headers");
    // Radiance HDR declaring 200000×100000 (240 GB as floats), with a few bytes of pixels.
    let hdr = d.join("huge.hdr");
    let mut bytes = b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 100000 +X 200000\n".to_vec();
    bytes.extend_from_slice(&[128; 64]);
    std::fs::write(&hdr, bytes).unwrap();
    let pfm = d.join("huge.pfm");
    let mut bytes = b"PF\n200000 100000\n-1.0\n".to_vec();
    bytes.extend_from_slice(&[0; 64]);
    std::fs::write(&pfm, bytes).unwrap();
    for map in [&hdr, &pfm] {
        let (code, err) = inlay(&["probe", s(map), "--out", s(&d.join("env.exr"))], &[]);
        one_error_line(code, &err, &[s(map), "200000", "exceeds the limit 32768", "image-side"]);
    }
    let sc = scene(&d, CAMERA);
    let (code, err) = inlay(&["insert", s(&sc), "--background", s(&hdr), "--out", s(&d.join("f.png"))], &[]);
    one_error_line(code, &err, &[s(&hdr), "exceeds the limit"]);
    // The limit can be raised: the same file then fails for what it is (truncated), not its size.
    let (code, err) = inlay(
        &["probe", s(&hdr), "--out", s(&d.join("env.exr"))],
        &[("INLAY_LIMITS", "image-side=200000,image-pixels=2e10,alloc=1T")],
    );
    one_error_line(code, &err, &["truncated"]);
    assert!(!d.join("env.exr").exists());
}

#[test]
fn image_sizes_from_cameras_and_flags_are_limited() {
    let d = tmp("sizes");
    let huge = CAMERA.replace("\"width\": 32, \"height\": 24", "\"width\": 100000, \"height\": 100000");
    let sc = scene(&d, &huge);
    let out = d.join("a.exr");
    let (code, err) = inlay(&["render", s(&sc), "--out", s(&out)], &[]);
    one_error_line(code, &err, &["100000", "limit", "image-side"]);
    let sc = scene(&d, CAMERA);
    let (code, err) =
        inlay(&["render", s(&sc), "--out", s(&out), "--width", "4000000000", "--height", "4000000000"], &[]);
    one_error_line(code, &err, &["--width", "4000000000", "limit"]);
    let (code, err) = inlay(&["render", s(&sc), "--out", s(&out), "--spp", "4000000000"], &[]);
    one_error_line(code, &err, &["4000000000", "limit", "samples"]);
    assert!(!out.exists());
}

#[cfg(unix)]
#[test]
fn devices_fifos_directories_and_sparse_giants_are_refused_at_once() {
    let d = tmp("devices");
    let plate = d.join("plate.png");
    inlay_io::write_rgb8(&plate, &inlay_core::Image { width: 8, height: 6, data: vec![[90u8; 3]; 48] })
        .unwrap();
    let fifo = d.join("camera.fifo");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let big = d.join("big.json");
    std::fs::File::create(&big).unwrap().set_len(2 << 30).unwrap();
    let out = d.join("path.json");
    for (camera, why) in [
        (Path::new("/dev/zero"), "not a regular file"),
        (Path::new("/dev/urandom"), "not a regular file"),
        (fifo.as_path(), "not a regular file"),
        (d.as_path(), "a directory"),
        (big.as_path(), "exceeds the limit"),
    ] {
        let args = [
            "track",
            s(&plate),
            "--camera",
            s(camera),
            "--board",
            "9x6",
            "--square",
            "0.025",
            "--out",
            s(&out),
        ];
        let (code, err) = inlay(&args, &[]);
        one_error_line(code, &err, &[why]);
    }
    for (image, why) in
        [(Path::new("/dev/zero"), "not a regular file"), (fifo.as_path(), "not a regular file")]
    {
        let (code, err) = inlay(&["probe", s(image), "--out", s(&d.join("env.exr"))], &[]);
        assert_eq!(code, 2, "{err}");
        assert!(err.contains(why) || err.contains("unknown"), "{err}");
    }
    let sc = scene(&d, CAMERA);
    let sparse = d.join("giant.exr");
    std::fs::File::create(&sparse).unwrap().set_len(9 << 30).unwrap();
    let (code, err) =
        inlay(&["insert", s(&sc), "--background", s(&sparse), "--out", s(&d.join("f.png"))], &[]);
    one_error_line(code, &err, &["giant.exr", "exceeds the limit", "image-file"]);
}

#[test]
fn every_output_is_checked_before_the_work() {
    let d = tmp("outputs");
    let blocker = d.join("file.json");
    std::fs::write(&blocker, b"{}").unwrap();
    let in_file = blocker.join("x.png");
    let plate = d.join("plate.png");
    inlay_io::write_rgb8(
        &plate,
        &inlay_core::Image { width: 32, height: 24, data: vec![[90u8; 3]; 32 * 24] },
    )
    .unwrap();
    // calibrate --overlay where a folder cannot be made: refused before the camera is written.
    let cam_out = d.join("camera.json");
    let args = ["calibrate", s(&plate), s(&plate), "--board", "9x6", "--square", "0.025"];
    let (code, err) = inlay(&[&args[..], &["--out", s(&cam_out), "--overlay", s(&blocker)]].concat(), &[]);
    one_error_line(code, &err, &["file.json", "it is a file"]);
    assert!(!cam_out.exists());
    // track --report under a file.
    let camera = d.join("cam.json");
    std::fs::write(&camera, CAMERA).unwrap();
    let path_out = d.join("path.json");
    let args = ["track", s(&plate), "--camera", s(&camera), "--board", "9x6", "--square", "0.025"];
    let report = blocker.join("report.json");
    let (code, err) = inlay(&[&args[..], &["--out", s(&path_out), "--report", s(&report)]].concat(), &[]);
    one_error_line(code, &err, &["it is a file"]);
    assert!(!path_out.exists());
    // insert --passes where a folder cannot be made.
    let sc = scene(&d, CAMERA);
    let fin = d.join("final.png");
    let args = ["insert", s(&sc), "--background", s(&plate), "--out", s(&fin), "--passes", s(&blocker)];
    let (code, err) = inlay(&args, &[]);
    one_error_line(code, &err, &["it is a file"]);
    assert!(!fin.exists());
    // --out a/x.png with a a file: said plainly, not "File exists".
    let (code, err) = inlay(&["render", s(&sc), "--out", s(&in_file)], &[]);
    one_error_line(code, &err, &["it is a file"]);
}

#[test]
fn long_output_names_work_and_leave_no_temporaries() {
    let d = tmp("long");
    let sc = scene(&d, CAMERA);
    let out = d.join(format!("{}.exr", "n".repeat(247)));
    let (code, err) = inlay(&["render", s(&sc), "--out", s(&out)], &[]);
    assert_eq!(code, 0, "{err}");
    assert!(out.exists());
    let left: Vec<_> = std::fs::read_dir(d.as_path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

/// Each kind of input path, given `/dev/zero`, a FIFO and a 2 GB sparse file: refused at once
/// with one line (no hang on the FIFO, no read of the device or the giant).
#[cfg(unix)]
#[test]
fn every_kind_of_input_path_refuses_devices_fifos_and_giants() {
    let d = tmp("kinds");
    let fifo = d.join("input.fifo");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let plate = d.join("plate.png");
    inlay_io::write_rgb8(
        &plate,
        &inlay_core::Image { width: 32, height: 24, data: vec![[90u8; 3]; 32 * 24] },
    )
    .unwrap();
    let sc = scene(&d, CAMERA);
    let out = d.join("out");
    // (what, command with INPUT where the hostile path goes, the extension the path needs)
    let cases: [(&str, Vec<&str>, &str); 6] = [
        ("scene", vec!["render", "INPUT", "--out", "OUT.exr"], "json"),
        ("plate", vec!["insert", s(&sc), "--background", "INPUT", "--out", "OUT.png"], "png"),
        (
            "camera",
            vec![
                "track",
                s(&plate),
                "--camera",
                "INPUT",
                "--board",
                "9x6",
                "--square",
                "0.025",
                "--out",
                "OUT.json",
            ],
            "json",
        ),
        ("cloth spec", vec!["cloth", "INPUT", "--frames", "2", "--out", "OUT"], "json"),
        ("times file", vec!["hdr", s(&plate), s(&plate), "--times", "INPUT", "--out", "OUT.exr"], "txt"),
        (
            "bracket",
            vec!["hdr", "INPUT", s(&plate), "--times", "0.01", "--times", "0.04", "--out", "OUT.exr"],
            "jpg",
        ),
    ];
    for (what, args, ext) in cases {
        let zero = d.join(format!("zero-{}.{ext}", what.replace(' ', "_")));
        let giant = d.join(format!("giant-{}.{ext}", what.replace(' ', "_")));
        let pipe = d.join(format!("pipe-{}.{ext}", what.replace(' ', "_")));
        std::os::unix::fs::symlink("/dev/zero", &zero).unwrap();
        std::os::unix::fs::symlink(&fifo, &pipe).unwrap();
        std::fs::File::create(&giant).unwrap().set_len(9 << 30).unwrap();
        for (input, why) in
            [(&zero, "not a regular file"), (&pipe, "not a regular file"), (&giant, "exceeds the limit")]
        {
            let o = out.join(what.replace(' ', "_"));
            let o = o.to_str().unwrap();
            let args: Vec<String> =
                args.iter().map(|a| a.replace("INPUT", s(input)).replace("OUT", o)).collect();
            let args: Vec<&str> = args.iter().map(String::as_str).collect();
            let start = Instant::now();
            let (code, err) = inlay(&args, &[]);
            one_error_line(code, &err, &[why]);
            assert!(
                start.elapsed() < Duration::from_secs(10),
                "{what} {input:?}: took {:?}",
                start.elapsed()
            );
        }
    }
    // A project folder whose project.toml is each of them.
    for (target, why) in
        [(Path::new("/dev/zero"), "not a regular file"), (fifo.as_path(), "not a regular file")]
    {
        let p = d.join(format!("project-{}", target.file_name().unwrap().to_string_lossy()));
        std::fs::create_dir_all(&p).unwrap();
        std::os::unix::fs::symlink(target, p.join("project.toml")).unwrap();
        let (code, err) = inlay(&["run", s(&p)], &[]);
        one_error_line(code, &err, &[why]);
    }
}

/// JSON outputs named as something else are refused before the work (they used to be written
/// as JSON under a `.png` name).
#[test]
fn json_outputs_must_be_named_json() {
    let d = tmp("json-names");
    let plate = d.join("plate.png");
    inlay_io::write_rgb8(
        &plate,
        &inlay_core::Image { width: 32, height: 24, data: vec![[90u8; 3]; 32 * 24] },
    )
    .unwrap();
    let camera = d.join("cam.json");
    std::fs::write(&camera, CAMERA).unwrap();
    let track = ["track", s(&plate), "--camera", s(&camera), "--board", "9x6", "--square", "0.025"];
    let png = d.join("path.png");
    let (code, err) = inlay(&[&track[..], &["--out", s(&png)]].concat(), &[]);
    one_error_line(code, &err, &["--out", "path.png", "name the file .json"]);
    let ok = d.join("path.json");
    let (code, err) = inlay(&[&track[..], &["--out", s(&ok), "--report", s(&png)]].concat(), &[]);
    one_error_line(code, &err, &["--report", "name the file .json"]);
    let map = d.join("env.pfm");
    inlay_io::pfm::write_pfm(
        &map,
        &inlay_core::Image { width: 16, height: 8, data: vec![inlay_core::Rgb::splat(1.0); 128] },
    )
    .unwrap();
    let env = d.join("env.exr");
    let (code, err) = inlay(&["probe", s(&map), "--out", s(&env), "--lights", s(&png)], &[]);
    one_error_line(code, &err, &["--lights", "name the file .json"]);
    assert!(!png.exists() && !ok.exists() && !env.exists());
}
