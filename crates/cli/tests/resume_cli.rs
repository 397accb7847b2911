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
            "render": {{"spp": {spp}, "max_depth": 8, "seed": 3}}}}"#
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
    let common = ["--adaptive", "0.002", "--min-spp", "8"];
    let run = |out: &Path, extra: &[&str]| -> Vec<String> {
        let mut a: Vec<String> = ["insert", &sc, "--out", &s(out)].iter().map(|x| x.to_string()).collect();
        a.extend(common.iter().chain(extra).map(|x| x.to_string()));
        a
    };
    let t0 = Instant::now();
    let e = ok(&inlay(&run(&reference, &["--no-checkpoint"]).iter().map(String::as_str).collect::<Vec<_>>()));
    assert!(e.contains("adaptive sampling:"), "{e}");
    eprintln!("uninterrupted insertion {:.1} s", t0.elapsed().as_secs_f64());

    let out = d.join("out.exr");
    let args = run(&out, &[]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let ckpt = d.join("out.exr.checkpoint");
    kill_when(&args, &ckpt, 1);
    let e = ok(&inlay(&args));
    let kept = resumed_units(&e);
    // Rows of two passes over 192 rows and a one-pixel margin (none outside the image here).
    assert!(kept > 0 && kept < 2 * 192, "{kept} adaptive rows resumed: {e}");
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&reference).unwrap(), "resumed final differs");
    assert_eq!(
        std::fs::read(out.with_extension("png")).unwrap(),
        std::fs::read(reference.with_extension("png")).unwrap()
    );
    assert!(!ckpt.exists(), "the checkpoint is removed once the final is written");
    eprintln!("resumed with {kept} of 384 rows");
}
