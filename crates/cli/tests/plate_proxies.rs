//! Real objects seen in synthetic reflections: a proxy with `"appearance": "plate"` shows the
//! plate's colours in a mirror sphere inserted beside it. Against a ground-truth render of the
//! real scene with the sphere in place, the sphere's pixels match far better than with the
//! same proxy untextured (its grey material), which is what a stand-in gives today.
//!
//! Self-contained: the "real" scene is a textured box on a table, rendered by inlay.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use inlay_core::glam::DVec3;
use inlay_core::{Image, PinholeCamera, Rgb};

/// The plate's units per light unit.
const SCALE: f32 = 0.05;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("inlay_plate_proxies_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn inlay(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_inlay")).args(args).output().expect("run inlay")
}

fn ok(o: &Output) {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn s(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

/// A unit cube (0..1 on each axis) with a (0,0)–(1,1) texture on every face, outward winding.
fn cube_obj() -> String {
    let mut o = String::from("vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n");
    for z in [0, 1] {
        for y in [0, 1] {
            for x in [0, 1] {
                o += &format!("v {x} {y} {z}\n");
            }
        }
    }
    // Vertex index (1-based) of corner (x, y, z) is 1 + x + 2y + 4z.
    let v = |x: u32, y: u32, z: u32| 1 + x + 2 * y + 4 * z;
    let faces = [
        [v(0, 0, 0), v(0, 1, 0), v(1, 1, 0), v(1, 0, 0)], // -Z
        [v(0, 0, 1), v(1, 0, 1), v(1, 1, 1), v(0, 1, 1)], // +Z
        [v(0, 0, 0), v(1, 0, 0), v(1, 0, 1), v(0, 0, 1)], // -Y
        [v(0, 1, 0), v(0, 1, 1), v(1, 1, 1), v(1, 1, 0)], // +Y
        [v(0, 0, 0), v(0, 0, 1), v(0, 1, 1), v(0, 1, 0)], // -X
        [v(1, 0, 0), v(1, 1, 0), v(1, 1, 1), v(1, 0, 1)], // +X
    ];
    for f in faces {
        o += &format!("f {}/1 {}/2 {}/3\nf {}/1 {}/3 {}/4\n", f[0], f[1], f[2], f[0], f[2], f[3]);
    }
    o
}

/// Saturated colour checks, 4×4, 32 texels each.
fn texture(path: &Path) {
    let colours =
        [Rgb::new(0.8, 0.1, 0.1), Rgb::new(0.1, 0.7, 0.2), Rgb::new(0.1, 0.2, 0.8), Rgb::new(0.8, 0.7, 0.1)];
    let n = 128;
    let mut img = Image::new(n, n, Rgb::ZERO);
    for y in 0..n {
        for x in 0..n {
            *img.get_mut(x, y) = colours[(x / 32 + 2 * (y / 32)) % 4];
        }
    }
    inlay_io::write_rgb(path, &img).unwrap();
}

fn camera() -> PinholeCamera {
    PinholeCamera::look_at(160, 120, 170.0, DVec3::new(1.4, -2.2, 1.0), DVec3::new(0.05, 0.05, 0.2), DVec3::Z)
}

/// The box (0.4 m, its +X face towards the sphere and the camera), as a real textured object
/// or as a proxy (grey, or seen in the plate's colours).
fn the_box(kind: &str) -> serde_json::Value {
    let mut b = serde_json::json!({"type": "mesh", "path": "cube.obj",
        "transform": {"translate": [-0.35, -0.2, 0.0], "scale": 0.4}});
    match kind {
        "real" => b["material"] = serde_json::json!({"type": "diffuse", "texture": "tex.png"}),
        "grey" => b["proxy"] = true.into(),
        "plate" => {
            b["proxy"] = true.into();
            b["appearance"] = "plate".into();
        }
        _ => unreachable!(),
    }
    b
}

fn mirror_sphere() -> serde_json::Value {
    serde_json::json!({"type": "sphere", "center": [0.35, 0.0, 0.22], "radius": 0.22,
                       "material": {"type": "mirror", "albedo": [0.9, 0.9, 0.9]}})
}

fn write_scene(path: &Path, objects: Vec<serde_json::Value>) {
    let scene = serde_json::json!({
        "camera": serde_json::to_value(camera()).unwrap(),
        "environment": {"radiance": [0.6, 0.65, 0.8]},
        "ground": {"size": 8.0, "albedo": [0.45, 0.45, 0.45]},
        "lights": [{"type": "distant", "direction": [0.6, -0.5, 1.0], "solid_angle_sr": 6.8e-5,
                    "radiance": [40000.0, 38000.0, 36000.0]}],
        "objects": objects,
        "render": {"spp": 128, "max_depth": 5, "seed": 3}
    });
    std::fs::write(path, serde_json::to_string_pretty(&scene).unwrap()).unwrap();
}

/// Renders a scene and brings it to the plate's units.
fn render_scaled(d: &Path, name: &str, objects: Vec<serde_json::Value>) -> Image<Rgb> {
    let scene = d.join(format!("{name}.json"));
    write_scene(&scene, objects);
    let out = d.join(format!("{name}.exr"));
    ok(&inlay(&["render", &s(&scene), "--out", &s(&out)]));
    inlay_io::read_rgb(&out).unwrap().map(|c| *c * SCALE)
}

#[test]
fn a_mirror_shows_the_real_box_in_the_plates_colours() {
    let d = temp_dir("mirror");
    std::fs::write(d.join("cube.obj"), cube_obj()).unwrap();
    texture(&d.join("tex.png"));
    let plate = render_scaled(&d, "plate", vec![the_box("real")]);
    let truth = render_scaled(&d, "truth", vec![the_box("real"), mirror_sphere()]);
    let plate_path = d.join("plate_scaled.exr");
    inlay_io::write_rgb(&plate_path, &plate).unwrap();
    let scale = SCALE.to_string();
    // The sphere's pixels: the insertion's mask, fully covered.
    let insert = |kind: &str| -> (Image<Rgb>, Image<f32>) {
        let scene = d.join(format!("insert_{kind}.json"));
        write_scene(&scene, vec![the_box(kind), mirror_sphere()]);
        let out = d.join(format!("final_{kind}.exr"));
        let passes = d.join(format!("passes_{kind}"));
        ok(&inlay(&[
            "insert",
            &s(&scene),
            "--background",
            &s(&plate_path),
            "--out",
            &s(&out),
            "--exposure",
            &scale,
            "--passes",
            &s(&passes),
        ]));
        let (w, h, ch) = inlay_io::exr_io::read_exr_channels(&passes.join("mask.exr")).unwrap();
        let m = ch.into_iter().find(|(n, _)| n.ends_with('Y')).unwrap().1;
        (inlay_io::read_rgb(&out).unwrap(), Image::from_vec(w, h, m).unwrap())
    };
    let (with_plate, mask) = insert("plate");
    let (grey, _) = insert("grey");
    // The sphere's pixels that reflect the box: where the two insertions differ most is the
    // box's reflection; measure over every fully covered sphere pixel.
    let rmse = |img: &Image<Rgb>| {
        let (mut s2, mut n) = (0.0f64, 0usize);
        for i in 0..img.data.len() {
            if mask.data[i] >= 0.999 {
                let e = img.data[i] - truth.data[i];
                s2 += (e.length_squared() / 3.0) as f64;
                n += 1;
            }
        }
        assert!(n > 500, "sphere pixels: {n}");
        (s2 / n as f64).sqrt()
    };
    let (e_plate, e_grey) = (rmse(&with_plate), rmse(&grey));
    let mean_truth = {
        let v: Vec<f64> = truth
            .data
            .iter()
            .zip(&mask.data)
            .filter(|(_, m)| **m >= 0.999)
            .map(|(c, _)| c.element_sum() as f64 / 3.0)
            .collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    eprintln!(
        "sphere pixels vs truth: plate-seen proxy RMSE {e_plate:.5}, grey proxy {e_grey:.5} (mean radiance {mean_truth:.4})"
    );
    assert!(e_plate < 0.5 * e_grey, "plate {e_plate:.5} vs grey {e_grey:.5}");
    assert!(e_plate < 0.06 * mean_truth.max(1e-6) + 0.01, "plate {e_plate:.5}, mean {mean_truth:.4}");
    // The proxy itself is not drawn over the plate: away from the sphere the final is the plate.
    let far = [(5usize, 5usize), (150, 110)];
    for (x, y) in far {
        let i = y * 160 + x;
        assert!(
            (with_plate.data[i] - plate.data[i]).abs().max_element()
                < 0.02 * plate.data[i].max_element() + 1e-4
        );
    }
}

#[test]
fn plate_appearance_is_for_proxies_with_a_known_exposure() {
    let d = temp_dir("bad");
    std::fs::write(d.join("cube.obj"), cube_obj()).unwrap();
    let mut not_proxy = the_box("plate");
    not_proxy["proxy"] = false.into();
    let scene = d.join("a.json");
    write_scene(&scene, vec![not_proxy, mirror_sphere()]);
    let plate = d.join("plate.exr");
    inlay_io::write_rgb(&plate, &Image::new(160, 120, Rgb::splat(0.1))).unwrap();
    let out = s(&d.join("f.exr"));
    let o = inlay(&["insert", &s(&scene), "--background", &s(&plate), "--out", &out, "--exposure", "0.05"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("objects[0].appearance") && err.contains("proxies"), "{err}");
    write_scene(&scene, vec![the_box("plate"), mirror_sphere()]);
    let o = inlay(&["insert", &s(&scene), "--background", &s(&plate), "--out", &out, "--exposure", "auto"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("appearance") && err.contains("--exposure N, exif or board"), "{err}");
}
