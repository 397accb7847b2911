//! `inlay hull` end to end: 8 views of a sphere on a textured table (photos, masks and clean
//! plates made here, cameras written as camera files), the mesh read back and loaded as a
//! scene proxy, the report's numbers, and bad input refused in one line with exit status 2.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use inlay_core::glam::{DVec2, DVec3};
use inlay_core::{Image, PinholeCamera};

const C: DVec3 = DVec3::new(0.02, -0.01, 0.25);
const R: f64 = 0.25;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("inlay_hull_cli_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn inlay(args: &[String]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_inlay")).args(args).output().expect("run inlay")
}

fn fails(o: &Output, needles: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().filter(|l| l.starts_with("error:")).count(), 1, "{err}");
    for n in needles {
        assert!(err.contains(n), "{n:?} not in {err}");
    }
}

fn s(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

fn cameras() -> Vec<PinholeCamera> {
    (0..8)
        .map(|k| {
            let a = k as f64 * std::f64::consts::FRAC_PI_4 + 0.3;
            let z = if k % 2 == 0 { 0.7 } else { 1.5 };
            let eye = DVec3::new(2.0 * a.cos(), 2.0 * a.sin(), z);
            PinholeCamera::look_at(240, 180, 300.0, eye, DVec3::new(0.0, 0.0, 0.25), DVec3::Z)
        })
        .collect()
}

/// The photo: a checkered, lined table and, when `with`, a shaded blue sphere on it.
fn photo(cam: &PinholeCamera, with: bool) -> (Image<[u8; 3]>, Image<[u8; 3]>) {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let o = cam.center_world();
    let mut img = Image::new(w, h, [0u8; 3]);
    let mut mask = Image::new(w, h, [0u8; 3]);
    for y in 0..h {
        for x in 0..w {
            let d = cam.ray_direction_world(DVec2::new(x as f64, y as f64));
            let mut c = if d.z < 0.0 {
                let p = o + d * (-o.z / d.z);
                let check = ((p.x / 0.1).floor() as i64 + (p.y / 0.1).floor() as i64).rem_euclid(2) == 0;
                if check {
                    [200, 170, 120]
                } else {
                    [110, 80, 50]
                }
            } else {
                [170, 190, 220]
            };
            let t = (C - o).dot(d);
            let q = o + d * t;
            if with && t > 0.0 && q.distance(C) <= R {
                let back = (R * R - q.distance_squared(C)).sqrt();
                let n = (o + d * (t - back) - C) / R;
                let shade = 0.4 + 0.6 * n.dot(DVec3::new(0.3, -0.3, 0.9).normalize()).max(0.0);
                c = [(40.0 * shade) as u8 + 10, (110.0 * shade) as u8 + 10, (230.0 * shade) as u8 + 10];
                *mask.get_mut(x, y) = [255; 3];
            }
            *img.get_mut(x, y) = c;
        }
    }
    (img, mask)
}

struct Fixture {
    dir: PathBuf,
    views: Vec<PathBuf>,
    masks: Vec<PathBuf>,
    plates: Vec<PathBuf>,
    poses: Vec<PathBuf>,
    camera: PathBuf,
}

fn fixture(name: &str) -> Fixture {
    let dir = temp_dir(name);
    let cams = cameras();
    let mut f = Fixture {
        views: vec![],
        masks: vec![],
        plates: vec![],
        poses: vec![],
        camera: dir.join("camera.json"),
        dir,
    };
    std::fs::write(&f.camera, serde_json::to_string(&cams[0]).unwrap()).unwrap();
    for (i, cam) in cams.iter().enumerate() {
        let (shot, mask) = photo(cam, true);
        let (plate, _) = photo(cam, false);
        let p = |n: &str| f.dir.join(format!("{n}_{i}.png"));
        inlay_io::write_rgb8(&p("view"), &shot).unwrap();
        inlay_io::write_rgb8(&p("mask"), &mask).unwrap();
        inlay_io::write_rgb8(&p("plate"), &plate).unwrap();
        let pose = f.dir.join(format!("pose_{i}.json"));
        std::fs::write(&pose, serde_json::to_string(cam).unwrap()).unwrap();
        f.views.push(p("view"));
        f.masks.push(p("mask"));
        f.plates.push(p("plate"));
        f.poses.push(pose);
    }
    f
}

fn args(
    f: &Fixture,
    views: &[PathBuf],
    flag: &str,
    sil: &[PathBuf],
    poses: &[PathBuf],
    out: &Path,
) -> Vec<String> {
    let mut a = vec!["hull".to_string()];
    a.extend(views.iter().map(|p| s(p)));
    a.push(flag.into());
    a.extend(sil.iter().map(|p| s(p)));
    a.push("--poses".into());
    a.extend(poses.iter().map(|p| s(p)));
    a.extend(["--camera".into(), s(&f.camera), "--out".into(), s(out), "--resolution".into(), "64".into()]);
    a
}

#[test]
fn hull_from_masks_and_from_clean_plates() {
    let f = fixture("ok");
    for (flag, sil, name) in [("--masks", &f.masks, "masks"), ("--clean-plates", &f.plates, "plates")] {
        let out = f.dir.join(format!("{name}/hull.ply"));
        let mut a = args(&f, &f.views, flag, sil, &f.poses, &out);
        a.push("--json".into());
        let o = inlay(&a);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let on_disk: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.with_extension("json")).unwrap()).unwrap();
        assert_eq!(report, on_disk);
        let v = report["volume_m3"].as_f64().unwrap();
        let sphere = 4.0 / 3.0 * std::f64::consts::PI * R.powi(3);
        println!("{name}: volume {v:.5} m³ (sphere {sphere:.5})");
        assert!(v > sphere * 0.98 && v < sphere * 1.15, "{v}");
        for view in report["views"].as_array().unwrap() {
            let (iou, d) = (view["iou"].as_f64().unwrap(), view["contour_mean_px"].as_f64().unwrap());
            println!("  {}: IoU {iou:.4}, outline {d:.3} px", view["view"]);
            assert!(iou > 0.95 && d < 1.0, "{view}");
        }
        for i in 0..8 {
            let pic = f.dir.join(format!("{name}/hull_views/view_{i}.png"));
            let img = inlay_io::read_rgb8(&pic).unwrap();
            assert_eq!((img.width, img.height), (240, 180));
            // Both outlines are drawn.
            assert!(img.data.iter().any(|p| *p == inlay_hull_colour()));
        }
        // The mesh is a proxy in a scene.
        let scene = serde_json::json!({
            "camera": serde_json::to_value(&cameras()[0]).unwrap(),
            "objects": [report["scene_object"].clone()],
        });
        let sp = f.dir.join(format!("{name}/scene.json"));
        std::fs::write(&sp, scene.to_string()).unwrap();
        let loaded = inlay_scene::load_scene(&sp).unwrap_or_else(|e| panic!("{e}"));
        assert!(loaded.meshes.len() == 1 && loaded.meshes[0].proxy && loaded.meshes[0].normals.is_some());
        assert_eq!(loaded.meshes[0].indices.len(), report["triangles"].as_u64().unwrap() as usize);
    }
    // INLAY_HULL_KEEP=1 keeps the outputs to look at.
    if std::env::var_os("INLAY_HULL_KEEP").is_none() {
        let _ = std::fs::remove_dir_all(&f.dir);
    }
}

fn inlay_hull_colour() -> [u8; 3] {
    [255, 40, 220]
}

#[test]
fn bad_input_is_one_line_exit_2() {
    let f = fixture("bad");
    let out = f.dir.join("hull.ply");
    // Fewer than 2 views.
    fails(
        &inlay(&args(&f, &f.views[..1], "--masks", &f.masks[..1], &f.poses[..1], &out)),
        &["at least 2 views"],
    );
    // An empty mask names its view.
    let empty = f.dir.join("empty.png");
    inlay_io::write_rgb8(&empty, &Image::new(240, 180, [0u8; 3])).unwrap();
    let mut masks = f.masks.clone();
    masks[2] = empty;
    fails(&inlay(&args(&f, &f.views, "--masks", &masks, &f.poses, &out)), &["view_2.png", "empty"]);
    // A mask of another size.
    let small = f.dir.join("small.png");
    inlay_io::write_rgb8(&small, &Image::new(120, 90, [255u8; 3])).unwrap();
    let mut masks = f.masks.clone();
    masks[4] = small;
    fails(
        &inlay(&args(&f, &f.views, "--masks", &masks, &f.poses, &out)),
        &["view_4.png", "120x90", "240x180"],
    );
    // Masks and views in different numbers.
    fails(
        &inlay(&args(&f, &f.views, "--masks", &f.masks[..7], &f.poses, &out)),
        &["--masks", "7 given for 8 views"],
    );
    // Cones that do not meet: view 0's pose is turned half round, so it looks away.
    let mut turned = cameras()[0].clone();
    let eye = turned.center_world();
    turned = PinholeCamera::look_at(240, 180, 300.0, eye, eye * 2.0 - DVec3::new(0.0, 0.0, 0.25), DVec3::Z);
    let tp = f.dir.join("turned.json");
    std::fs::write(&tp, serde_json::to_string(&turned).unwrap()).unwrap();
    let mut poses = f.poses.clone();
    poses[0] = tp;
    fails(&inlay(&args(&f, &f.views, "--masks", &f.masks, &poses, &out)), &["do not intersect"]);
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&f.dir);
}
