//! Renders that survive a kill: `inlay render` and an adaptive `inlay insert` are killed with
//! `kill -9` once their checkpoint holds some finished work (at two points in a row for the
//! render), run again with the same command, and their outputs are byte for byte those of an
//! uninterrupted run; a checkpoint made with another spp or another scene file is named in one
//! line and not mixed in (the fresh render equals its own reference).
//!
//! Self-contained: the scenes (and the insertion's plate) are made here.

use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn inlay(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_inlay")).args(args).output().expect("run inlay")
}

fn s(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

fn ok(o: &Output) -> String {
    let e = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "inlay failed: {e}");
    e
}

fn temp_dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("resume_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The batch files saved in checkpoint folder `dir`.
fn batches(dir: &Path) -> usize {
    std::fs::read_dir(dir)
        .map(|r| r.flatten().filter(|e| e.file_name().to_string_lossy().starts_with("batch_")).count())
        .unwrap_or(0)
}

/// Runs inlay with `args` and kills it with `kill -9` once checkpoint `dir` holds `batches_at_least`
/// batches; panics if it finishes first (the scene would be too quick for the test).
fn kill_when(args: &[&str], dir: &Path, batches_at_least: usize) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_inlay"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("inlay {args:?} ended ({status}) before its checkpoint had {batches_at_least} batches");
        }
        if batches(dir) >= batches_at_least {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(300), "no checkpoint after 300 s");
        std::thread::sleep(Duration::from_millis(20));
    }
    let kill = Command::new("kill").args(["-9", &child.id().to_string()]).status().unwrap();
    assert!(kill.success(), "kill -9 failed");
    let status = child.wait().unwrap();
    assert_eq!(status.signal(), Some(9), "killed by SIGKILL: {status}");
    eprintln!("killed after {:.1} s with {} batches saved", t0.elapsed().as_secs_f64(), batches(dir));
}

/// The number in `checkpoint …: resuming with N finished units`.
fn resumed_units(stderr: &str) -> usize {
    let line = stderr
        .lines()
        .find(|l| l.contains("resuming with"))
        .unwrap_or_else(|| panic!("no resume line in {stderr}"));
    line.split("resuming with ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap()
}

/// A camera 3.6 m from the scene's centre, 256×192 pixels.
fn camera() -> String {
    let cam = inlay_core::PinholeCamera::look_at(
        256,
        192,
        230.0,
        glam::DVec3::new(0.2, -3.2, 1.6),
        glam::DVec3::new(0.0, 0.0, 0.35),
        glam::DVec3::Z,
    );
    serde_json::to_string(&cam).unwrap()
}

/// A scene of a rough sphere and a glass sphere on the ground under sky and sun; `sun`
/// scales the sun (a changed scene), `spp` is the file's sample count.
fn scene(sun: f64, spp: u32) -> String {
    let camera = camera();
    format!(
        r#"{{"camera": {camera}, "environment": {{"radiance": [0.3, 0.35, 0.45]}},
            "ground": {{"size": 6.0, "albedo": [0.5, 0.5, 0.5]}},
            "lights": [{{"type": "distant", "direction": [0.4, -0.5, 0.75], "solid_angle_sr": 6.8e-5, "radiance": [{sun}, {sun}, {sun}]}}],
            "objects": [
              {{"type": "sphere", "center": [-0.45, 0, 0.4], "radius": 0.4, "material": {{"type": "roughplastic", "albedo": [0.7, 0.3, 0.2], "alpha": 0.15}}}},
              {{"type": "sphere", "center": [0.5, 0.1, 0.35], "radius": 0.35, "material": {{"type": "dielectric"}}}}],
            "render": {{"spp": {spp}, "noise": 0, "max_depth": 8, "seed": 3}}}}"#
    )
}

#[test]
fn a_render_killed_twice_resumes_to_the_same_bytes_and_other_settings_start_afresh() {
    let d = temp_dir("render");
    let sc = d.join("scene.json");
    std::fs::write(&sc, scene(30000.0, 256)).unwrap();
    let (sc, reference, out) = (s(&sc), d.join("reference.exr"), d.join("out.exr"));
    let t0 = Instant::now();
    ok(&inlay(&["render", &sc, "--out", &s(&reference), "--no-checkpoint"]));
    let render_s = t0.elapsed().as_secs_f64();
    let want = std::fs::read(&reference).unwrap();

    // Killed once a batch is saved, resumed and killed again a batch later, resumed to the end.
    let ckpt = d.join("out.exr.checkpoint");
    let args = ["render", &sc, "--out", &s(&out)];
    kill_when(&args, &ckpt, 1);
    let first = batches(&ckpt);
    kill_when(&args, &ckpt, first + 1);
    let e = ok(&inlay(&args));
    let kept = resumed_units(&e);
    // 16×12 tiles: some were kept, not all.
    assert!(kept > 0 && kept < 192, "{kept} of 192 tiles resumed: {e}");
    assert_eq!(std::fs::read(&out).unwrap(), want, "resumed output differs from the uninterrupted one");
    assert!(!ckpt.exists(), "the checkpoint is removed once the output is written");
    eprintln!("uninterrupted {render_s:.1} s; resumed with {kept} of 192 tiles");

    // An old checkpoint and another spp: one line, a fresh render equal to its own reference.
    kill_when(&args, &ckpt, 1);
    let low = d.join("low.exr");
    ok(&inlay(&["render", &sc, "--out", &s(&low), "--spp", "16", "--no-checkpoint"]));
    let e = ok(&inlay(&["render", &sc, "--out", &s(&out), "--spp", "16"]));
    assert!(
        e.contains(&format!(
            "checkpoint {} was made with other settings (spp 256 → 16); starting afresh",
            ckpt.display()
        )),
        "{e}"
    );
    assert!(!e.contains("resuming"), "{e}");
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&low).unwrap());

    // An old checkpoint and a changed scene file (a brighter sun, same settings): the same.
    kill_when(&args, &ckpt, 1);
    std::fs::write(&sc, scene(45000.0, 256)).unwrap();
    let e = ok(&inlay(&args));
    assert!(e.contains("was made with other settings (the scene file changed); starting afresh"), "{e}");
    let changed = d.join("changed.exr");
    ok(&inlay(&["render", &sc, "--out", &s(&changed), "--no-checkpoint"]));
    let fresh = std::fs::read(&out).unwrap();
    assert_eq!(fresh, std::fs::read(&changed).unwrap(), "the fresh render of the changed scene");
    assert_ne!(fresh, want, "the changed scene renders differently");
}

#[test]
fn an_adaptive_insertion_killed_resumes_to_the_same_bytes() {
    let d = temp_dir("insert");
    // The plate: the local scene (ground under sky and sun) alone.
    let plate_scene = d.join("plate.json");
    let camera = camera();
    std::fs::write(
        &plate_scene,
        format!(
            r#"{{"camera": {camera}, "environment": {{"radiance": [0.3, 0.35, 0.45]}},
                "ground": {{"size": 6.0, "albedo": [0.5, 0.5, 0.5]}},
                "lights": [{{"type": "distant", "direction": [0.4, -0.5, 0.75], "solid_angle_sr": 6.8e-5, "radiance": [30000, 30000, 30000]}}],
                "render": {{"spp": 16, "max_depth": 4}}}}"#
        ),
    )
    .unwrap();
    let plate = d.join("plate.exr");
    ok(&inlay(&["render", &s(&plate_scene), "--out", &s(&plate), "--no-checkpoint"]));
    let sc = d.join("insert.json");
    let mut v: serde_json::Value = serde_json::from_str(&scene(30000.0, 256)).unwrap();
    v["plate"] = serde_json::Value::String(s(&plate));
    std::fs::write(&sc, serde_json::to_string(&v).unwrap()).unwrap();
    let sc = s(&sc);
    let reference = d.join("reference.exr");
    let common = ["--noise", "0.01", "--min-spp", "512", "--spp", "2048"];
    let run = |out: &Path, extra: &[&str]| -> Vec<String> {
        let mut a: Vec<String> = ["insert", &sc, "--out", &s(out)].iter().map(|x| x.to_string()).collect();
        a.extend(common.iter().chain(extra).map(|x| x.to_string()));
        a
    };
    let t0 = Instant::now();
    let e = ok(&inlay(&run(&reference, &["--no-checkpoint"]).iter().map(String::as_str).collect::<Vec<_>>()));
    assert!(e.contains("adaptive sampling to"), "{e}");
    eprintln!("uninterrupted insertion {:.1} s", t0.elapsed().as_secs_f64());

    let out = d.join("out.exr");
    let args = run(&out, &[]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let ckpt = d.join("out.exr.checkpoint");
    kill_when(&args, &ckpt, 1);
    let e = ok(&inlay(&args));
    let kept = resumed_units(&e);
    // Rows of the three passes (512, 1024 and 2048 samples) over 192 rows (the margin is
    // outside the image here), not all of them kept yet.
    assert!(kept > 0 && kept < 3 * 192, "{kept} adaptive rows resumed: {e}");
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&reference).unwrap(), "resumed final differs");
    assert_eq!(
        std::fs::read(out.with_extension("png")).unwrap(),
        std::fs::read(reference.with_extension("png")).unwrap()
    );
    assert!(!ckpt.exists(), "the checkpoint is removed once the final is written");
    eprintln!("resumed with {kept} of at most 576 rows");
}

#[test]
fn a_sequence_frame_killed_resumes_and_every_frame_equals_the_uninterrupted_run() {
    let d = temp_dir("sequence");
    let (w, h) = (256u32, 192u32);
    let cam = |f: u32| {
        let a = (f as f64 - 1.0) * 0.08;
        inlay_core::PinholeCamera::look_at(
            w,
            h,
            230.0,
            glam::DVec3::new(3.2 * a.sin(), -3.2 * a.cos(), 1.6),
            glam::DVec3::new(0.0, 0.0, 0.35),
            glam::DVec3::Z,
        )
    };
    // Two gradient plates and a camera path with keys at both frames.
    std::fs::create_dir_all(d.join("plates")).unwrap();
    for f in 1..=2u32 {
        let data = (0..(w * h) as usize)
            .map(|i| {
                let (x, y) = ((i % w as usize) as f32 / w as f32, (i / w as usize) as f32 / h as f32);
                inlay_core::Rgb::new(0.2 + 0.3 * x, 0.25 + 0.2 * y, 0.3 + 0.05 * f as f32)
            })
            .collect();
        let img = inlay_core::Image { width: w as usize, height: h as usize, data };
        inlay_io::write_rgb(&d.join(format!("plates/frame_{f:04}.exr")), &img).unwrap();
    }
    let key = |f: u32| {
        let c = cam(f);
        serde_json::json!({"frame": f, "R": c.r, "t": c.t})
    };
    let c1 = cam(1);
    let path = serde_json::json!({
        "intrinsics": {"width": w, "height": h, "K": c1.k, "dist": [0, 0, 0, 0, 0]},
        "keyframes": [key(1), key(2)]
    });
    std::fs::write(d.join("path.json"), path.to_string()).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&scene(30000.0, 160)).unwrap();
    v["camera"] = serde_json::to_value(c1).unwrap();
    v["sequence"] = serde_json::json!({"frames": "1-2", "plates": "plates/frame_%04d.exr", "cameras": {"path": "path.json"}});
    let sc = d.join("scene.json");
    std::fs::write(&sc, v.to_string()).unwrap();
    let sc = s(&sc);
    let (reference, out) = (d.join("reference"), d.join("out"));
    let t0 = Instant::now();
    ok(&inlay(&["insert", &sc, "--frames", "1-2", "--no-video", "--out", &s(&reference), "--no-checkpoint"]));
    eprintln!("uninterrupted sequence {:.1} s", t0.elapsed().as_secs_f64());
    let args = ["insert", &sc, "--frames", "1-2", "--no-video", "--out", &s(&out)];
    let ckpt = out.join("insert.frame_0001.checkpoint");
    kill_when(&args, &ckpt, 1);
    let e = ok(&inlay(&args));
    let kept = resumed_units(&e);
    assert!(kept > 0 && kept < 192, "{kept} of frame 1's 192 tiles resumed: {e}");
    for f in ["frame_0001.exr", "frame_0002.exr"] {
        assert_eq!(std::fs::read(out.join(f)).unwrap(), std::fs::read(reference.join(f)).unwrap(), "{f}");
    }
    let left: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("checkpoint"))
        .collect();
    assert!(left.is_empty(), "checkpoints left: {left:?}");
}
