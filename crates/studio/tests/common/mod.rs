//! A studio project made by code with known truth: a 320×240 plate and a calibrated camera
//! (with lens distortion) looking at the table; raw HTTP requests to the server.
#![allow(dead_code)]

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};

use glam::DVec3;
use inlay_core::PinholeCamera;

/// Plate size.
pub const W: u32 = 320;
pub const H: u32 = 240;

/// The project's calibrated camera.
pub fn camera() -> PinholeCamera {
    let mut cam =
        PinholeCamera::look_at(W, H, 300.0, DVec3::new(0.25, -0.9, 0.6), DVec3::new(0.0, 0.0, 0.0), DVec3::Z);
    cam.dist = inlay_core::Distortion([-0.08, 0.01, 0.0, 0.0, 0.0]);
    cam
}

/// Writes a project into a fresh folder under the target dir: `project.toml`, the plate (a
/// checker of 20-pixel squares, so a person can read positions off the screenshots) and
/// `out/camera.json`.
pub fn project(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("studio").join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("capture")).unwrap();
    std::fs::create_dir_all(dir.join("out")).unwrap();
    let mut plate = inlay_core::Image::new(W as usize, H as usize, [0u8; 3]);
    for y in 0..H as usize {
        for x in 0..W as usize {
            let v = if (x / 20 + y / 20) % 2 == 0 { 150 } else { 110 };
            *plate.get_mut(x, y) = [v, v - 10, v - 25];
        }
    }
    inlay_io::write_rgb8(&dir.join("capture/plate.png"), &plate).unwrap();
    std::fs::write(dir.join("out/camera.json"), serde_json::to_string_pretty(&camera()).unwrap()).unwrap();
    std::fs::write(
        dir.join("project.toml"),
        r#"plate = "capture/plate.png"

[calibrate]
images = ["capture/board/reference.png"]
reference = "capture/board/reference.png"
board = "9x6"
square = 0.04

[[ball]]
images = ["capture/ball/ev_0.png"]
times = "capture/ball/times.txt"

[probe]
circle = "80,80,70"

[scene]
ground_albedo = [0.5, 0.42, 0.34]
objects = []
"#,
    )
    .unwrap();
    dir
}

/// One HTTP/1.1 request over a fresh connection; returns (status, headers, body).
pub fn request(port: u16, raw: &[u8]) -> (u16, String, Vec<u8>) {
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(std::time::Duration::from_secs(20))).unwrap();
    s.write_all(raw).unwrap();
    let mut buf = Vec::new();
    let _ = s.read_to_end(&mut buf);
    let text = String::from_utf8_lossy(&buf).to_string();
    let split = text.find("\r\n\r\n").map(|i| i + 4).unwrap_or(text.len());
    let head = text[..split].to_string();
    let status = head.split(' ').nth(1).and_then(|c| c.parse().ok()).unwrap_or(0);
    (status, head, buf[split.min(buf.len())..].to_vec())
}

/// A GET with the given extra header lines.
pub fn get(port: u16, path: &str, extra: &str) -> (u16, String, Vec<u8>) {
    let raw = format!("GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n{extra}\r\n");
    request(port, raw.as_bytes())
}

/// A request with the token's cookie and a JSON body; returns (status, the reply as JSON or
/// as a string).
pub fn send(port: u16, token: &str, method: &str, path: &str, body: &str) -> (u16, serde_json::Value) {
    let raw = format!(
        "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nCookie: inlay_token={token}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    );
    let (status, _, reply) = request(port, raw.as_bytes());
    let text = String::from_utf8_lossy(&reply).to_string();
    (status, serde_json::from_str(&text).unwrap_or(serde_json::Value::String(text)))
}

/// A demo project (the synthetic shoot at 196 pixels, 4 spp, run through the pipeline once per
/// test binary) copied into a fresh folder `name`.
pub fn demo(name: &str) -> PathBuf {
    static MADE: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    let source = MADE.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("studio").join("demo_source");
        let _ = std::fs::remove_dir_all(&dir);
        inlay_pipeline::demo::run(&demo_settings(dir.clone()), &inlay_pipeline::Quiet::default()).unwrap();
        dir
    });
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("studio").join(name);
    let _ = std::fs::remove_dir_all(&dir);
    copy_tree(source, &dir);
    dir
}

fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let (src, dst) = (e.path(), to.join(e.file_name()));
        if e.file_type().unwrap().is_dir() {
            copy_tree(&src, &dst);
        } else {
            std::fs::copy(&src, &dst).unwrap();
        }
    }
}

/// The demo shoot the studio tests use, into `out`: 196 pixels, 4 spp, seed 0.
pub fn demo_settings(out: PathBuf) -> inlay_pipeline::demo::DemoSettings {
    inlay_pipeline::demo::DemoSettings {
        out,
        spp: Some(4),
        width: 196,
        seed: 0,
        threads: None,
        frames: 24,
        real_box: Default::default(),
        interpolate: None,
    }
}

/// How a preview's final (8-bit) differs from the plate, in code values averaged over the
/// channels: (pixels its mask covers, their mean change, pixels farther than a fifth of the
/// width from every covered one, their mean change).
pub fn preview_change(fin: &Path, mask: &Path, plate: &Path) -> (usize, f64, usize, f64) {
    let fin = inlay_io::read_rgb8(fin).unwrap();
    let mask = inlay_io::read_rgb8(mask).unwrap();
    let plate = inlay_io::read_rgb8(plate).unwrap();
    assert_eq!((fin.width, fin.height), (plate.width, plate.height));
    let diff =
        |i: usize| (0..3).map(|c| (fin.data[i][c] as f64 - plate.data[i][c] as f64).abs()).sum::<f64>() / 3.0;
    let (w, h) = (fin.width, fin.height);
    let covered: Vec<usize> = (0..w * h).filter(|&i| mask.data[i][0] > 128).collect();
    let r = (w / 5) as i64;
    let far: Vec<usize> = (0..w * h)
        .filter(|&i| {
            let (x, y) = ((i % w) as i64, (i / w) as i64);
            !covered.iter().any(|&j| ((j % w) as i64 - x).abs() <= r && ((j / w) as i64 - y).abs() <= r)
        })
        .collect();
    let mean = |v: &[usize]| v.iter().map(|&i| diff(i)).sum::<f64>() / v.len().max(1) as f64;
    (covered.len(), mean(&covered), far.len(), mean(&far))
}
