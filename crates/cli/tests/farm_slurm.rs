//! `inlay farm`: a sequence spread over a scheduler equals one process byte for byte.
//!
//! - `slurm_cluster_renders_a_sequence_and_survives_a_requeue`: a real one-node Slurm cluster
//!   (munged, slurmctld, slurmd on localhost, started and stopped by the test, as root): a
//!   6-frame, 2-tile sequence submitted with `inlay farm slurm --submit`; every final equals a
//!   one-process `inlay insert --frames 1-6`; then a running task is cancelled and requeued
//!   (and another requeued while running, as a preemption does) and the finals are equal again.
//!   Skipped with a printed reason when Slurm or munge is not installed or not root.
//! - `a_task_run_twice_stops_at_once_and_a_damaged_output_is_redone`: no scheduler: the tasks
//!   and the finishing step run by hand, twice, with damaged outputs.
//! - `k8s_manifests_are_indexed_jobs_over_every_task`: the manifests' structure and counts.
//!
//! Self-contained: plates and the camera path are written by the test.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use inlay_core::glam::DVec3;
use inlay_core::{Image, PinholeCamera, Rgb};

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("inlay_farm_{}_{name}", std::process::id()));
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

fn bytes(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

const W: u32 = 64;
const H: u32 = 48;

fn camera_at(frame: u32) -> PinholeCamera {
    let a = (frame as f64 - 1.0) * 0.08;
    let eye = DVec3::new(3.0 * a.sin(), -3.0 * a.cos(), 1.6);
    PinholeCamera::look_at(W, H, 60.0, eye, DVec3::new(0.0, 0.0, 0.3), DVec3::Z)
}

/// A sequence scene over frames 1–`frames` at a fixed `spp` (no noise target, so that a
/// task takes the time its count says): gradient plates (one per frame), a
/// camera path with key frames at both ends, a sphere and its shadow on the ground.
fn write_sequence(d: &Path, frames: u32, spp: u32) -> PathBuf {
    std::fs::create_dir_all(d.join("plates")).unwrap();
    for f in 1..=frames {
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
            "keyframes": [key(1), key(frames)]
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
            "render": {"spp": spp, "noise": 0, "max_depth": 3},
            "sequence": {"frames": format!("1-{frames}"), "plates": "plates/frame_%04d.png",
                         "cameras": {"path": "path.json"}}
        })
        .to_string(),
    )
    .unwrap();
    scene
}

/// Asserts that every final (EXR and PNG) of `frames` in `farm` equals the one in `reference`.
fn assert_finals_equal(farm: &Path, reference: &Path, frames: std::ops::RangeInclusive<u32>, when: &str) {
    for f in frames {
        for ext in ["exr", "png"] {
            let name = format!("frame_{f:04}.{ext}");
            assert!(
                bytes(&farm.join(&name)) == bytes(&reference.join(&name)),
                "{when}: {name} of the farm differs from the one-process run"
            );
        }
    }
}

// --- No scheduler: tasks and the finishing step by hand ---------------------------------------

#[test]
fn a_task_run_twice_stops_at_once_and_a_damaged_output_is_redone() {
    let d = temp_dir("task");
    let scene = write_sequence(&d, 2, 4);
    let reference = d.join("reference");
    ok(&inlay(&["insert", &s(&scene), "--frames", "1-2", "--out", &s(&reference)]));
    let farm = d.join("farm");
    ok(&inlay(&["farm", "slurm", &s(&scene), "--frames", "1-2", "--tiles", "2", "--out", &s(&farm)]));
    let plan = s(&farm.join("plan.json"));
    let script = String::from_utf8(bytes(&farm.join("render.sbatch"))).unwrap();
    assert!(script.contains("#SBATCH --array=0-3\n"), "{script}");
    assert!(script.contains(&format!("--output={}", s(&farm.join("logs/task_%A_%a.out")))), "{script}");
    assert!(script.contains(&format!("farm task {plan} --index \"$SLURM_ARRAY_TASK_ID\"")), "{script}");
    let submit = String::from_utf8(bytes(&farm.join("submit.sh"))).unwrap();
    assert!(submit.contains("--dependency=afterok:\"$jid\""), "{submit}");
    let p: serde_json::Value = serde_json::from_slice(&bytes(&farm.join("plan.json"))).unwrap();
    assert_eq!(p["frames"], serde_json::json!([1, 2]));
    assert_eq!(p["tiles"], 2);
    assert_eq!(p["scene"], s(&scene));

    // The finishing step refuses to run before the tasks, naming them.
    let e = failed(&inlay(&["farm", "finish", &plan]));
    assert!(e.contains("4 of 4 tasks are not done") && e.contains("task 3 (frame 2, tile 2/2)"), "{e}");

    // Task 1 = frame 1, tile 2/2: rendered, then run again: stops at once, same bytes.
    let tile = farm.join("tiles/frame_0001.tile2.exr");
    let t0 = Instant::now();
    let first = ok(&inlay(&["farm", "task", &plan, "--index", "1"]));
    let render_s = t0.elapsed().as_secs_f64();
    assert!(first.contains("task 1 (frame 1, tile 2/2): rendering (not done yet)"), "{first}");
    let original = bytes(&tile);
    let t1 = Instant::now();
    let again = ok(&inlay(&["farm", "task", &plan, "--index", "1"]));
    let again_s = t1.elapsed().as_secs_f64();
    eprintln!("task 1: rendered in {render_s:.3} s, the rerun stopped in {again_s:.3} s");
    assert!(again.contains("already done") && !again.contains("rendering"), "{again}");
    assert!(bytes(&tile) == original);

    // A damaged tile (bytes flipped in its middle, as a torn copy would leave) is redone and
    // comes back identical; so does a deleted picture.
    let mut damaged = original.clone();
    let mid = damaged.len() / 2;
    damaged[mid] ^= 0xff;
    std::fs::write(&tile, &damaged).unwrap();
    let redo = ok(&inlay(&["farm", "task", &plan, "--index", "1"]));
    assert!(redo.contains("changed or is damaged") && redo.contains("rendering"), "{redo}");
    assert!(bytes(&tile) == original, "the redone tile differs from the first render");
    std::fs::remove_file(tile.with_extension("png")).unwrap();
    let redo = ok(&inlay(&["farm", "task", &plan, "--index", "1"]));
    assert!(redo.contains("is missing") && redo.contains("rendering"), "{redo}");
    assert!(bytes(&tile) == original);

    // Every task, then the finishing step: the finals equal the one-process run.
    for i in [0, 2, 3] {
        ok(&inlay(&["farm", "task", &plan, "--index", &i.to_string()]));
    }
    let e = failed(&inlay(&["farm", "task", &plan, "--index", "4"]));
    assert!(e.contains("the plan has 4 tasks"), "{e}");
    let fin = ok(&inlay(&["farm", "finish", &plan]));
    assert!(fin.contains("composited frame(s) 1, 2"), "{fin}");
    // The video when ffmpeg is installed, else a note saying why there is none.
    let ffmpeg = Command::new("ffmpeg").arg("-version").output().is_ok_and(|o| o.status.success());
    if ffmpeg {
        assert!(std::fs::metadata(farm.join("frames/final.mp4")).is_ok_and(|m| m.len() > 500), "{fin}");
    } else {
        assert!(fin.contains("no final.mp4: ffmpeg is not installed"), "{fin}");
        assert!(!farm.join("frames/final.mp4").exists());
    }
    assert_finals_equal(&farm.join("frames"), &reference, 1..=2, "by hand");
    // The finishing step again: nothing to composite; a damaged final is composited again.
    let fin = ok(&inlay(&["farm", "finish", &plan]));
    assert!(fin.contains("already composited"), "{fin}");
    let final1 = farm.join("frames/frame_0001.exr");
    std::fs::write(&final1, b"torn").unwrap();
    let fin = ok(&inlay(&["farm", "finish", &plan]));
    assert!(fin.contains("composited frame(s) 1") && !fin.contains("frame(s) 1, 2"), "{fin}");
    assert_finals_equal(&farm.join("frames"), &reference, 1..=2, "after a damaged final");

    // The video through a stand-in ffmpeg (INLAY_FFMPEG) that records its calls and writes
    // its last argument: encoded once, not again when nothing changed.
    let fake = d.join("fake_ffmpeg.sh");
    let calls = d.join("ffmpeg_calls.txt");
    std::fs::write(
        &fake,
        format!(
            "#!/bin/sh\necho \"$*\" >> {}\n[ \"$1\" = -version ] && exit 0\nfor a; do last=$a; done\necho video > \"$last\"\n",
            s(&calls)
        ),
    )
    .unwrap();
    assert!(Command::new("chmod").args(["+x", &s(&fake)]).status().unwrap().success());
    let finish_with_fake = || {
        let o = Command::new(env!("CARGO_BIN_EXE_inlay"))
            .args(["farm", "finish", &plan])
            .env("INLAY_FFMPEG", &fake)
            .output()
            .unwrap();
        ok(&o)
    };
    let encodes = || {
        std::fs::read_to_string(&calls).unwrap_or_default().lines().filter(|l| l.contains("libx264")).count()
    };
    let fin = finish_with_fake();
    assert!(fin.contains("video") && fin.contains("final.mp4"), "{fin}");
    assert_eq!(bytes(&farm.join("frames/final.mp4")), b"video\n");
    assert_eq!(encodes(), 1);
    finish_with_fake();
    assert_eq!(encodes(), 1, "the video was encoded again though nothing changed");

    // A changed scene invalidates the plan: one line saying so.
    let text = String::from_utf8(bytes(&scene)).unwrap();
    std::fs::write(&scene, text.replace("\"spp\":4", "\"spp\":5")).unwrap();
    let e = failed(&inlay(&["farm", "task", &plan, "--index", "0"]));
    assert!(e.contains("the scene changed"), "{e}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn bad_farm_input_fails_with_one_line() {
    let d = temp_dir("bad");
    let scene = write_sequence(&d, 2, 1);
    let e = failed(&inlay(&["farm", "slurm", &s(&scene), "--frames", "1-9"]));
    assert!(e.contains("outside the scene's sequence.frames 1-2"), "{e}");
    let e = failed(&inlay(&["farm", "slurm", &s(&scene), "--frames", "1-2", "--tiles", "0"]));
    assert!(e.contains("--tiles"), "{e}");
    let e = failed(&inlay(&["farm", "slurm", &s(&scene), "--frames", "2-1"]));
    assert!(e.contains("--frames"), "{e}");
    // A folder that is not a project.
    let e = failed(&inlay(&["farm", "slurm", &s(&d.join("plates")), "--frames", "1-2"]));
    assert!(e.contains("a folder without project.toml"), "{e}");
    // A project folder before `inlay run`: no out/scene.json yet; after it, its scene is used.
    let project = d.join("project");
    std::fs::create_dir_all(&project).unwrap();
    std::fs::write(
        project.join("project.toml"),
        "plate = \"plate.png\"\n[calibrate]\nimages = [\"a.png\"]\nreference = \"a.png\"\nboard = \"9x6\"\n\
         square = 0.025\n[[ball]]\nimages = [\"b.png\"]\ntimes = \"times.txt\"\n[probe]\ncircle = \"auto\"\n\
         [scene]\nground_albedo = [0.5, 0.5, 0.5]\nobjects = []\n",
    )
    .unwrap();
    let e = failed(&inlay(&["farm", "slurm", &s(&project), "--frames", "1-2"]));
    assert!(e.contains("no ") && e.contains("out/scene.json yet") && e.contains("inlay run"), "{e}");
    write_sequence(&project.join("out"), 2, 1);
    ok(&inlay(&["farm", "slurm", &s(&project), "--frames", "1-2"]));
    let p: serde_json::Value = serde_json::from_slice(&bytes(&project.join("out/farm/plan.json"))).unwrap();
    assert_eq!(p["scene"], s(&project.join("out/scene.json")));
    // The Kubernetes Jobs mount the scene's folder: a farm folder outside it is refused.
    let e = failed(&inlay(&["farm", "k8s", &s(&scene), "--frames", "1-2", "--out", "/tmp/elsewhere_farm"]));
    assert!(e.contains("inside it"), "{e}");
    assert!(!Path::new("/tmp/elsewhere_farm/plan.json").exists());
    let _ = std::fs::remove_dir_all(&d);
}

// --- Kubernetes manifests -------------------------------------------------------------------

/// The `key: value` leaves of a block-style YAML document (the subset the manifests use:
/// nested maps, `- ` list items, flow values left as text), as `a.b.0.c` paths. Fails on
/// indentation that is not a multiple of two or a line that is neither a key nor an item.
fn yaml_leaves(text: &str) -> BTreeMap<String, String> {
    let mut leaves = BTreeMap::new();
    // (indent, path) of the open maps and lists, innermost last.
    let mut stack: Vec<(usize, String)> = Vec::new();
    let mut items: BTreeMap<String, usize> = BTreeMap::new();
    for raw in text.lines() {
        if raw.trim().is_empty() || raw.trim_start().starts_with('#') {
            continue;
        }
        let mut indent = raw.len() - raw.trim_start().len();
        assert!(indent % 2 == 0, "odd indentation: {raw:?}");
        let mut line = raw.trim_start();
        while stack.last().is_some_and(|(i, _)| *i >= indent) {
            stack.pop();
        }
        let mut parent = stack.last().map(|(_, p)| p.clone()).unwrap_or_default();
        if let Some(rest) = line.strip_prefix("- ") {
            let n = items.entry(parent.clone()).or_insert(0);
            parent = format!("{parent}.{n}");
            *n += 1;
            stack.push((indent, parent.clone()));
            indent += 2;
            line = rest;
        }
        let (key, value) = line.split_once(':').unwrap_or_else(|| panic!("not a key: {raw:?}"));
        assert!(!key.is_empty() && !key.contains(' '), "bad key: {raw:?}");
        let path = if parent.is_empty() { key.to_string() } else { format!("{parent}.{key}") };
        let value = value.trim();
        if value.is_empty() {
            stack.push((indent, path));
        } else {
            leaves.insert(path, value.to_string());
        }
    }
    leaves
}

#[test]
fn k8s_manifests_are_indexed_jobs_over_every_task() {
    let d = temp_dir("k8s");
    let scene = write_sequence(&d, 4, 1);
    let e = ok(&inlay(&[
        "farm",
        "k8s",
        &s(&scene),
        "--frames",
        "1-4",
        "--tiles",
        "3",
        "--image",
        "registry.example/inlay:1.0",
        "--parallelism",
        "5",
    ]));
    assert!(e.contains("4 frame(s) 1-4 × 3 tiles = 12 tasks"), "{e}");
    let farm = d.join("farm");
    let plan = s(&farm.join("plan.json"));
    let render = String::from_utf8(bytes(&farm.join("k8s-render.yaml"))).unwrap();
    let r = yaml_leaves(&render);
    assert_eq!(r["kind"], "Job");
    assert_eq!(r["apiVersion"], "batch/v1");
    assert_eq!(r["metadata.name"], "inlay-render");
    assert_eq!(r["spec.completionMode"], "Indexed");
    assert_eq!(r["spec.completions"], "12");
    assert_eq!(r["spec.parallelism"], "5");
    assert_eq!(r["spec.template.spec.containers.0.image"], "\"registry.example/inlay:1.0\"");
    let args = &r["spec.template.spec.containers.0.args"];
    assert!(
        args.contains(&format!("inlay farm task {plan} --index \\\"$JOB_COMPLETION_INDEX\\\"")),
        "{args}"
    );
    assert_eq!(r["spec.template.spec.containers.0.volumeMounts.0.mountPath"], format!("\"{}\"", s(&d)));
    assert_eq!(r["spec.template.spec.volumes.0.persistentVolumeClaim.claimName"], "\"inlay-project\"");
    let finish = String::from_utf8(bytes(&farm.join("k8s-finish.yaml"))).unwrap();
    let f = yaml_leaves(&finish);
    assert_eq!(f["metadata.name"], "inlay-finish");
    assert_eq!(f["spec.completions"], "1");
    assert!(!f.contains_key("spec.completionMode"));
    assert!(f["spec.template.spec.containers.0.args"].contains(&format!("inlay farm finish {plan}")));
    // The plan the pods read names the 12 tasks.
    let p: serde_json::Value = serde_json::from_slice(&bytes(&farm.join("plan.json"))).unwrap();
    assert_eq!(p["frames"].as_array().unwrap().len() * p["tiles"].as_u64().unwrap() as usize, 12);
    let _ = std::fs::remove_dir_all(&d);
}

// --- A real Slurm cluster ---------------------------------------------------------------------

/// Why the Slurm test cannot run here, if it cannot.
fn slurm_missing() -> Option<String> {
    let on_path = |c: &str| {
        std::env::var_os("PATH").is_some_and(|p| std::env::split_paths(&p).any(|d| d.join(c).is_file()))
            || ["/usr/sbin", "/sbin"].iter().any(|d| Path::new(d).join(c).is_file())
    };
    let missing: Vec<&str> =
        ["sbatch", "slurmctld", "slurmd", "munged", "squeue", "scontrol", "sinfo", "scancel", "runuser"]
            .into_iter()
            .filter(|c| !on_path(c))
            .collect();
    if !missing.is_empty() {
        return Some(format!(
            "not installed: {} (Debian: apt-get install slurm-wlm munge)",
            missing.join(", ")
        ));
    }
    let uid = Command::new("id")
        .arg("-u")
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    if uid.as_deref() != Some("0") {
        return Some("not root (the daemons of a one-node cluster are started as root)".into());
    }
    let munge_user = Command::new("id").arg("munge").output().is_ok_and(|o| o.status.success());
    if !munge_user {
        return Some("no `munge` user (the munge package makes it)".into());
    }
    None
}

fn sbin(c: &str) -> String {
    ["/usr/sbin", "/sbin"]
        .iter()
        .map(|d| Path::new(d).join(c))
        .find(|p| p.is_file())
        .map(|p| s(&p))
        .unwrap_or_else(|| c.to_string())
}

/// The one-node cluster: its daemons (killed when dropped, also when the test fails) and the
/// jobs submitted (cancelled first).
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
    daemons: Vec<(&'static str, Child)>,
    jobs: Vec<String>,
}

impl Cluster {
    /// A Slurm client command with this cluster's configuration.
    fn cmd(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", &self.conf);
        c
    }

    /// Runs a client command; its stdout (panics with stderr on failure).
    fn run(&self, program: &str, args: &[&str]) -> String {
        let o = self.cmd(program).args(args).output().unwrap_or_else(|e| panic!("{program}: {e}"));
        assert!(o.status.success(), "{program} {args:?}: {}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned()
    }

    /// `scontrol show job ID -o`'s `KEY=value` fields (of its first record).
    fn job(&self, id: &str) -> BTreeMap<String, String> {
        let o = self.cmd("scontrol").args(["show", "job", id, "-o"]).output().expect("scontrol");
        let text = String::from_utf8_lossy(&o.stdout).into_owned();
        let first = text.lines().next().unwrap_or("");
        first
            .split_whitespace()
            .filter_map(|kv| kv.split_once('='))
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect()
    }

    /// Waits until job `id` ends; its final state. Prints the task logs when it does not
    /// complete.
    fn wait_end(&self, id: &str, logs: &Path, timeout: Duration) -> String {
        let t0 = Instant::now();
        loop {
            let j = self.job(id);
            let state = j.get("JobState").cloned().unwrap_or_default();
            let reason = j.get("Reason").cloned().unwrap_or_default();
            if ["COMPLETED", "FAILED", "CANCELLED", "TIMEOUT", "NODE_FAIL", "OUT_OF_MEMORY"]
                .contains(&state.as_str())
                || reason == "DependencyNeverSatisfied"
                || t0.elapsed() > timeout
            {
                if state != "COMPLETED" && reason != "DependencyNeverSatisfied" {
                    eprintln!("job {id}: {state} ({reason}) after {:.1} s", t0.elapsed().as_secs_f64());
                    eprintln!("{}", self.run("squeue", &[]));
                    for e in std::fs::read_dir(logs).into_iter().flatten().flatten() {
                        eprintln!(
                            "--- {}\n{}",
                            e.path().display(),
                            std::fs::read_to_string(e.path()).unwrap_or_default()
                        );
                    }
                }
                return if reason == "DependencyNeverSatisfied" { reason } else { state };
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        if !self.jobs.is_empty() {
            let _ = self.cmd("scancel").args(&self.jobs).stderr(Stdio::null()).status();
            std::thread::sleep(Duration::from_millis(500));
        }
        // slurmd, then slurmctld, then munged: the reverse of their start.
        while let Some((name, mut child)) = self.daemons.pop() {
            let _ = Command::new("kill").args(["-TERM", &child.id().to_string()]).status();
            let t0 = Instant::now();
            while t0.elapsed() < Duration::from_secs(5) {
                if let Ok(Some(_)) = child.try_wait() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            if !matches!(child.try_wait(), Ok(Some(_))) {
                let _ = child.kill();
                let _ = child.wait();
            }
            eprintln!("stopped {name} (pid {})", child.id());
        }
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// Starts munged, slurmctld and slurmd for this machine (one node, 2 CPUs) under `dir`; waits
/// until the node is idle.
fn start_cluster(dir: &Path) -> Cluster {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname").expect("hostname");
    let host = host.trim().split('.').next().unwrap().to_string();
    let (munge, state, spool, log) =
        (dir.join("munge"), dir.join("state"), dir.join("spool"), dir.join("log"));
    for d in [&munge, &state, &spool, &log] {
        std::fs::create_dir_all(d).unwrap();
    }
    let chmod =
        |mode: &str, p: &Path| assert!(Command::new("chmod").args([mode, &s(p)]).status().unwrap().success());
    chmod("755", dir);
    // munged wants its key and folder owned by its user, the key private; a key from mungekey
    // (or 1 KiB of random bytes when mungekey is absent).
    let key = munge.join("munge.key");
    let made =
        Command::new(sbin("mungekey")).args(["-c", "-f", "-k", &s(&key)]).status().is_ok_and(|s| s.success());
    if !made {
        assert!(Command::new("dd")
            .args(["if=/dev/urandom", &format!("of={}", s(&key)), "bs=1024", "count=1"])
            .stderr(Stdio::null())
            .status()
            .unwrap()
            .success());
    }
    assert!(Command::new("chown").args(["-R", "munge:munge", &s(&munge)]).status().unwrap().success());
    chmod("700", &munge);
    chmod("600", &key);
    let socket_dir = dir.join("munge_socket");
    std::fs::create_dir_all(&socket_dir).unwrap();
    assert!(Command::new("chown").args(["munge:munge", &s(&socket_dir)]).status().unwrap().success());
    chmod("755", &socket_dir);
    let socket = socket_dir.join("munge.socket");
    let (ctld_port, slurmd_port) = loop {
        let (a, b) = (free_port(), free_port());
        if a != b {
            break (a, b);
        }
    };
    let conf = dir.join("slurm.conf");
    let text = format!(
        "ClusterName=inlaytest\nSlurmctldHost={host}(127.0.0.1)\nSlurmUser=root\nSlurmdUser=root\n\
         SlurmctldPort={ctld_port}\nSlurmdPort={slurmd_port}\nAuthType=auth/munge\nCredType=cred/munge\n\
         AuthInfo=socket={socket}\nStateSaveLocation={state}\nSlurmdSpoolDir={spool}\n\
         SlurmctldPidFile={dir}/slurmctld.pid\nSlurmdPidFile={dir}/slurmd.pid\n\
         SlurmctldLogFile={log}/slurmctld.log\nSlurmdLogFile={log}/slurmd.log\n\
         ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\nSelectType=select/cons_tres\n\
         SelectTypeParameters=CR_CPU\nSchedulerType=sched/backfill\nJobAcctGatherType=jobacct_gather/none\n\
         AccountingStorageType=accounting_storage/none\nMpiDefault=none\nSlurmdParameters=config_overrides\n\
         ReturnToService=2\nSlurmctldTimeout=30\nSlurmdTimeout=30\nInactiveLimit=0\nMinJobAge=600\nKillWait=2\n\
         Waittime=0\nNodeName={host} NodeAddr=127.0.0.1 CPUs=2 State=UNKNOWN\n\
         PartitionName=debug Nodes={host} Default=YES MaxTime=INFINITE State=UP\n",
        socket = s(&socket),
        state = s(&state),
        spool = s(&spool),
        log = s(&log),
        dir = s(dir),
    );
    std::fs::write(&conf, text).unwrap();
    let mut cluster =
        Cluster { dir: dir.to_path_buf(), conf: conf.clone(), daemons: Vec::new(), jobs: Vec::new() };
    let out = |name: &str| std::fs::File::create(log.join(format!("{name}.out"))).unwrap();
    let munged = Command::new("runuser")
        .args(["-u", "munge", "--", &sbin("munged"), "-F", "--force", "-S", &s(&socket)])
        .arg(format!("--key-file={}", s(&key)))
        .arg(format!("--log-file={}", s(&munge.join("munged.log"))))
        .arg(format!("--pid-file={}", s(&munge.join("munged.pid"))))
        .arg(format!("--seed-file={}", s(&munge.join("munged.seed"))))
        .stdout(out("munged"))
        .stderr(out("munged.err"))
        .spawn()
        .expect("munged");
    cluster.daemons.push(("munged", munged));
    let t0 = Instant::now();
    while !socket.exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "munged made no socket: {:?}",
            std::fs::read_to_string(log.join("munged.err.out"))
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    for (name, program) in [("slurmctld", "slurmctld"), ("slurmd", "slurmd")] {
        let child = cluster
            .cmd(&sbin(program))
            .args(["-D", "-f", &s(&conf)])
            .stdout(out(name))
            .stderr(out(&format!("{name}.err")))
            .spawn()
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        cluster.daemons.push((name, child));
    }
    let t0 = Instant::now();
    loop {
        let o = cluster.cmd("sinfo").args(["-h", "-N", "-o", "%t"]).output().expect("sinfo");
        if String::from_utf8_lossy(&o.stdout).trim() == "idle" {
            break;
        }
        if t0.elapsed() > Duration::from_secs(60) {
            let logs: String = ["slurmctld.log", "slurmd.log", "slurmctld.err.out", "slurmd.err.out"]
                .iter()
                .map(|n| format!("--- {n}\n{}", std::fs::read_to_string(log.join(n)).unwrap_or_default()))
                .collect();
            panic!("the node did not become idle in 60 s: {}\n{logs}", String::from_utf8_lossy(&o.stderr));
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    cluster
}

/// The ids in `inlay farm slurm --submit`'s output: (render array, finishing job).
fn job_ids(stdout: &str) -> (String, String) {
    let id = |prefix: &str| {
        let line = stdout
            .lines()
            .find(|l| l.starts_with(prefix))
            .unwrap_or_else(|| panic!("no {prefix:?} in {stdout}"));
        line[prefix.len()..].split_whitespace().next().unwrap().to_string()
    };
    (id("render array: job "), id("finishing job: job "))
}

#[test]
fn slurm_cluster_renders_a_sequence_and_survives_a_requeue() {
    if let Some(why) = slurm_missing() {
        eprintln!("skipped: {why}");
        return;
    }
    let t_all = Instant::now();
    let mut stage_t = Instant::now();
    let mut stage = |what: &str| {
        eprintln!(
            "[{:6.1} s] {what} ({:.1} s)",
            t_all.elapsed().as_secs_f64(),
            stage_t.elapsed().as_secs_f64()
        );
        stage_t = Instant::now();
    };
    let d = temp_dir("slurm");
    // A 6-frame sequence; each of its 12 tiles takes a second or so on one thread, so that a
    // task is caught running and stopped in the middle of its render.
    let scene = write_sequence(&d, 6, 800);
    let reference = d.join("reference");
    ok(&inlay(&["insert", &s(&scene), "--frames", "1-6", "--out", &s(&reference)]));
    stage("one-process reference: inlay insert --frames 1-6");
    let mut cluster = start_cluster(&d.join("cluster"));
    stage("one-node cluster up: munged, slurmctld, slurmd; sinfo shows the node idle");

    let farm = d.join("farm");
    let frames = farm.join("frames");
    let logs = farm.join("logs");
    let submit = |cluster: &Cluster| {
        let o = cluster
            .cmd(env!("CARGO_BIN_EXE_inlay"))
            .args(["farm", "slurm", &s(&scene), "--frames", "1-6", "--tiles", "2", "--submit"])
            .output()
            .expect("inlay farm slurm");
        ok(&o);
        job_ids(&String::from_utf8_lossy(&o.stdout))
    };
    let (array, fin) = submit(&cluster);
    cluster.jobs.extend([array.clone(), fin.clone()]);
    eprintln!("submitted: render array {array} (12 tasks), finishing job {fin}");
    assert_eq!(
        cluster.job(&fin).get("Dependency").map(String::as_str),
        Some(format!("afterok:{array}_*(unfulfilled)").as_str())
    );
    let state = cluster.wait_end(&fin, &logs, Duration::from_secs(120));
    assert_eq!(state, "COMPLETED");
    stage("inlay farm slurm --submit: 12 tasks and the finishing job completed");
    assert_finals_equal(&frames, &reference, 1..=6, "first run");
    assert_eq!(
        std::fs::read_dir(&logs)
            .unwrap()
            .filter(|e| e
                .as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .starts_with(&format!("task_{array}_")))
            .count(),
        12
    );
    stage("the 6 finals (EXR and PNG) equal the one-process run; 12 task logs");

    // Again from nothing: one running task is requeued as a preemption does (scontrol requeue
    // of a running job), another is cancelled (scancel) and then requeued.
    for sub in ["frames", "tiles", "done"] {
        std::fs::remove_dir_all(farm.join(sub)).unwrap();
    }
    let (array, fin) = submit(&cluster);
    cluster.jobs.extend([array.clone(), fin.clone()]);
    let t0 = Instant::now();
    let running = loop {
        let r = cluster.run("squeue", &["-h", "-j", &array, "-t", "R", "-o", "%i"]);
        let ids: Vec<String> = r.lines().map(str::to_string).filter(|l| !l.is_empty()).collect();
        if ids.len() >= 2 {
            break ids;
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "no two tasks of {array} ran at once");
        std::thread::sleep(Duration::from_millis(50));
    };
    let (preempted, cancelled) = (running[0].clone(), running[1].clone());
    // Task `A_k` renders frame k / 2 + 1, tile k % 2 + 1.
    let tile_of = |id: &str| {
        let k: u32 = id.rsplit('_').next().unwrap().parse().unwrap();
        farm.join(format!("tiles/frame_{:04}.tile{}.exr", k / 2 + 1, k % 2 + 1))
    };
    cluster.run("scontrol", &["requeue", &preempted]);
    cluster.run("scancel", &[&cancelled]);
    let t1 = Instant::now();
    while cluster.job(&cancelled).get("JobState").map(String::as_str) != Some("CANCELLED") {
        assert!(t1.elapsed() < Duration::from_secs(30), "{cancelled} was not cancelled");
        std::thread::sleep(Duration::from_millis(100));
    }
    // Both were stopped in the middle of their render: no tile written, none half-written.
    for id in [&preempted, &cancelled] {
        assert!(!tile_of(id).exists(), "{id} had finished its tile before it was stopped");
    }
    cluster.run("scontrol", &["requeue", &cancelled]);
    // A requeued job waits for its begin time (two minutes); start both at once.
    for id in [&preempted, &cancelled] {
        cluster.run("scontrol", &["update", &format!("jobid={id}"), "StartTime=now"]);
    }
    stage(&format!("second submission ({array}, {fin}): requeued running task {preempted}, cancelled and requeued {cancelled}"));
    // A cancelled task fails the finishing job's `afterok` on the array for good when Slurm
    // sees it before the requeue (DependencyNeverSatisfied): then point the finishing job at
    // the array's tasks one by one (each is done or queued again now).
    let mut state = cluster.wait_end(&fin, &logs, Duration::from_secs(180));
    if state == "DependencyNeverSatisfied" {
        let tasks: Vec<String> = (0..12).map(|i| format!("{array}_{i}")).collect();
        let dependency = format!("dependency=afterok:{}", tasks.join(":"));
        eprintln!(
            "finishing job {fin}: DependencyNeverSatisfied after the cancel; scontrol update {dependency}"
        );
        cluster.run("scontrol", &["update", &format!("jobid={fin}"), &dependency]);
        state = cluster.wait_end(&fin, &logs, Duration::from_secs(180));
    } else {
        eprintln!("finishing job {fin}: {state} without a change to its dependency");
    }
    assert_eq!(state, "COMPLETED");
    stage("the requeued tasks and the finishing job completed");
    for id in [&preempted, &cancelled] {
        let j = cluster.job(id);
        assert_eq!(j.get("JobState").map(String::as_str), Some("COMPLETED"), "{id}: {j:?}");
        assert_eq!(j.get("Restarts").map(String::as_str), Some("1"), "{id}: {j:?}");
    }
    for id in [&preempted, &cancelled] {
        assert!(tile_of(id).is_file(), "{id}: no tile after the requeue");
    }
    assert_finals_equal(&frames, &reference, 1..=6, "after the requeues");
    stage("the finals equal the one-process run again");
    drop(cluster);
    stage("daemons stopped");
    eprintln!("slurm test: {:.1} s in all", t_all.elapsed().as_secs_f64());
    let _ = std::fs::remove_dir_all(&d);
}
