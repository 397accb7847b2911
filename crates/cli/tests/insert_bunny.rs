//! `inlay insert` on the benchmark's insertion test (`../shared/bench/scenes/insert_bunny.json`):
//! RMSE against the ground truth (the bunny really rendered in the scene) over all pixels, the
//! non-object pixels, the shadow region and the object, against the peers' figures in
//! `../shared/bench/README.md`; the same over the 8-bit sRGB plate; and bad input.
//!
//! The benchmark test is skipped (with a printed reason) when the shared folder is absent.
//! Timing is printed; set `INLAY_ASSERT_TIMING=1` to also assert the time goals (on an
//! otherwise idle machine).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Instant;

use inlay_core::{Image, Rgb};

/// Mitsuba 3 differential script, multijitter sampler, 64 spp (bench README, "Insertion").
const MITSUBA_ALL: f64 = 0.0074;
const MITSUBA_NON_OBJECT: f64 = 0.0050;
const MITSUBA_SHADOW: f64 = 0.0120;
const MITSUBA_OBJECT: f64 = 0.0211;
/// Blender Cycles shadow-catcher composite, 64 spp: outside the object and in the shadow.
const BLENDER_NON_OBJECT: f64 = 0.0066;
const BLENDER_SHADOW: f64 = 0.0159;
/// The time goals: under Mitsuba's differential time (≈5 s) and a tenth of Blender's
/// shadow-catcher render (34.6 s).
const MITSUBA_TIME_S: f64 = 5.04;
const BLENDER_TIME_S: f64 = 34.6;
/// Over the pixels the 8-bit plate does not clip, its non-object RMSE may exceed the EXR
/// plate's by this fraction (quantisation).
const PNG_TOLERANCE: f64 = 0.10;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("inlay_insert_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn inlay(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_inlay")).args(args).output().expect("run inlay")
}

fn s(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

fn fails_with(o: &Output, needles: &[&str]) {
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.starts_with("error:"), "{e}");
    for n in needles {
        assert!(e.contains(n), "{n:?} not in {e:?}");
    }
}

/// RMSE over the pixels `keep` selects, all three channels, in f64.
fn rmse(img: &Image<Rgb>, reference: &Image<Rgb>, keep: impl Fn(usize) -> bool) -> f64 {
    let (mut sum, mut n) = (0.0f64, 0usize);
    for (i, (a, b)) in img.data.iter().zip(&reference.data).enumerate() {
        if keep(i) {
            let d = (*a - *b).as_dvec3();
            sum += d.length_squared();
            n += 3;
        }
    }
    (sum / n.max(1) as f64).sqrt()
}

struct Run {
    final_image: Image<Rgb>,
    summary: serde_json::Value,
    wall_s: f64,
    stderr: String,
}

fn insert(scene: &Path, extra: &[&str], out: &Path) -> Run {
    let t0 = Instant::now();
    let mut args = vec!["insert".to_string(), s(scene), "--out".into(), s(out), "--json".into()];
    args.extend(extra.iter().map(|a| a.to_string()));
    let argv: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = inlay(&argv);
    let wall_s = t0.elapsed().as_secs_f64();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    eprint!("{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON summary");
    let final_image = inlay_io::read_rgb(out).expect("final EXR");
    assert!(out.with_extension("png").is_file(), "PNG beside the EXR");
    Run { final_image, summary, wall_s, stderr: String::from_utf8_lossy(&o.stderr).into_owned() }
}

#[test]
fn insert_bunny_beats_the_peers() {
    if inlay_testkit::shared::find_or_skip("bench/scenes/insert_bunny.json").is_none() {
        return;
    }
    let shared = inlay_testkit::shared::shared_dir().expect("found above");
    let scene = shared.join("bench/scenes/insert_bunny.json");
    let refs = shared.join("bench/refs/insert_bunny");
    let truth = inlay_io::read_rgb(&refs.join("truth.exr")).expect("truth");
    let object = inlay_io::read_luma8(&refs.join("object_mask.png")).expect("object mask");
    let shadow = inlay_io::read_luma8(&refs.join("shadow_mask.png")).expect("shadow mask");
    let d = temp_dir("bunny");

    // 1. Over the linear EXR plate named by the scene.
    let out = d.join("final.exr");
    let passes = d.join("passes");
    let run = insert(&scene, &["--spp", "64", "--passes", &s(&passes)], &out);
    for f in ["local.exr", "objects.exr", "mask.exr", "difference.exr", "contact_sheet.png"] {
        assert!(passes.join(f).is_file(), "{f} missing from --passes");
    }
    let img = &run.final_image;
    assert_eq!((img.width, img.height), (truth.width, truth.height));
    let all = rmse(img, &truth, |_| true);
    let non_object = rmse(img, &truth, |i| object.data[i] == 0);
    let shadow_r = rmse(img, &truth, |i| shadow.data[i] == 255);
    let object_r = rmse(img, &truth, |i| object.data[i] != 0);
    let render_s = run.summary["render_and_composite_s"].as_f64().unwrap_or(f64::NAN);
    eprintln!(
        "insert_bunny (EXR plate, 64 spp): RMSE all {all:.5} (Mitsuba {MITSUBA_ALL}), non-object \
         {non_object:.5} (Mitsuba {MITSUBA_NON_OBJECT}, Blender {BLENDER_NON_OBJECT}), shadow {shadow_r:.5} \
         (Mitsuba {MITSUBA_SHADOW}, Blender {BLENDER_SHADOW}), object {object_r:.5} (Mitsuba {MITSUBA_OBJECT})"
    );
    eprintln!(
        "insert_bunny time: objects {:.2} s + local {:.2} s + composite {:.3} s = {render_s:.2} s; process wall \
         {:.2} s (goal: < {MITSUBA_TIME_S} s Mitsuba, < {:.2} s = Blender/10)",
        run.summary["objects_render_s"].as_f64().unwrap_or(f64::NAN),
        run.summary["local_render_s"].as_f64().unwrap_or(f64::NAN),
        run.summary["composite_s"].as_f64().unwrap_or(f64::NAN),
        run.wall_s,
        BLENDER_TIME_S / 10.0
    );
    // For the record: the same renders composited without the change layer's smoothing.
    let exr_plate = inlay_io::read_rgb(&shared.join("bench/scenes/insert_bunny/plate.exr")).expect("plate");
    let layer = |name: &str| inlay_io::read_rgb(&passes.join(name)).expect("pass");
    let raw_layers = inlay_composite::CgLayers {
        objects: layer("objects.exr"),
        local: layer("local.exr"),
        mask: layer("mask.exr").map(|c| c.x),
    };
    let raw = inlay_composite::differential(&exr_plate, &raw_layers).expect("raw composite");
    eprintln!(
        "insert_bunny without smoothing (--smooth 0): RMSE all {:.5}, non-object {:.5}, shadow {:.5}, object {:.5}",
        rmse(&raw, &truth, |_| true),
        rmse(&raw, &truth, |i| object.data[i] == 0),
        rmse(&raw, &truth, |i| shadow.data[i] == 255),
        rmse(&raw, &truth, |i| object.data[i] != 0),
    );
    assert!(all <= MITSUBA_ALL, "RMSE all {all} > Mitsuba's {MITSUBA_ALL}");
    assert!(non_object <= MITSUBA_NON_OBJECT.min(BLENDER_NON_OBJECT), "non-object {non_object}");
    assert!(shadow_r <= MITSUBA_SHADOW.min(BLENDER_SHADOW), "shadow {shadow_r}");
    assert!(object_r <= MITSUBA_OBJECT, "object {object_r}");

    // 2. Over the 8-bit sRGB plate: the pixels it does not clip (every channel < 255).
    let png_plate = shared.join("bench/scenes/insert_bunny/plate.png");
    let codes = inlay_io::read_rgb8(&png_plate).expect("plate.png");
    let png_out = d.join("final_png.exr");
    let png_run = insert(&scene, &["--spp", "64", "--background", &s(&png_plate)], &png_out);
    let unclipped = |i: usize| codes.data[i].iter().all(|c| *c < 255);
    let keep = |i: usize| object.data[i] == 0 && unclipped(i);
    let png_non_object = rmse(&png_run.final_image, &truth, keep);
    let exr_same_pixels = rmse(img, &truth, keep);
    let clipped = codes.data.iter().filter(|c| c.contains(&255)).count();
    eprintln!(
        "insert_bunny (PNG plate, {clipped} clipped px left out): non-object RMSE {png_non_object:.5} vs EXR plate \
         {exr_same_pixels:.5} on the same pixels (+{:.1} %); all {:.5}, shadow {:.5}, object {:.5}",
        100.0 * (png_non_object / exr_same_pixels - 1.0),
        rmse(&png_run.final_image, &truth, unclipped),
        rmse(&png_run.final_image, &truth, |i| shadow.data[i] == 255 && unclipped(i)),
        rmse(&png_run.final_image, &truth, |i| object.data[i] != 0),
    );
    assert!(
        png_non_object <= exr_same_pixels * (1.0 + PNG_TOLERANCE),
        "PNG plate non-object RMSE {png_non_object} vs EXR {exr_same_pixels}"
    );

    // 3. The default: no sample flags, the noise target (4 to the scene's 64 spp): the same
    // bounds, and the pixels the bunny does not touch stop at the first pass.
    let ad_out = d.join("final_adaptive.exr");
    let ad = insert(&scene, &[], &ad_out);
    let ad_img = &ad.final_image;
    let ad_all = rmse(ad_img, &truth, |_| true);
    let ad_non_object = rmse(ad_img, &truth, |i| object.data[i] == 0);
    let ad_shadow = rmse(ad_img, &truth, |i| shadow.data[i] == 255);
    let ad_object = rmse(ad_img, &truth, |i| object.data[i] != 0);
    let ad_s = ad.summary["render_and_composite_s"].as_f64().unwrap_or(f64::NAN);
    eprintln!(
        "insert_bunny by default (noise target {}, up to 64 spp): RMSE all {ad_all:.5}, non-object \
         {ad_non_object:.5}, shadow {ad_shadow:.5}, object {ad_object:.5}; {ad_s:.2} s against {render_s:.2} s at 64 spp",
        inlay_scene::DEFAULT_NOISE
    );
    assert!(ad_all <= MITSUBA_ALL, "adaptive: RMSE all {ad_all} > Mitsuba's {MITSUBA_ALL}");
    assert!(
        ad_non_object <= MITSUBA_NON_OBJECT.min(BLENDER_NON_OBJECT),
        "adaptive: non-object {ad_non_object}"
    );
    assert!(ad_shadow <= MITSUBA_SHADOW.min(BLENDER_SHADOW), "adaptive: shadow {ad_shadow}");
    assert!(ad_object <= MITSUBA_OBJECT, "adaptive: object {ad_object}");
    // "… 6.9 samples per pixel on average (4 to 64; …)": most pixels stopped at 4.
    let mean_spp: f64 = ad
        .stderr
        .split(" samples per pixel on average")
        .next()
        .and_then(|t| t.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no sample count in {}", ad.stderr));
    // At most 4 where neither the bunny nor its shadow is, 64 where they are.
    let touched = (0..object.data.len()).filter(|&i| object.data[i] != 0 || shadow.data[i] == 255).count();
    let bound = 4.0 + 60.0 * touched as f64 / object.data.len() as f64;
    eprintln!("insert_bunny by default: {mean_spp} samples per pixel on average (bound {bound:.2})");
    assert!(mean_spp <= bound, "{mean_spp} samples per pixel on average, more than {bound}");

    if std::env::var("INLAY_ASSERT_TIMING").is_ok_and(|v| v == "1") {
        assert!(render_s < MITSUBA_TIME_S, "{render_s} s is not under Mitsuba's {MITSUBA_TIME_S} s");
        assert!(
            ad_s < BLENDER_TIME_S / 10.0,
            "adaptive: {ad_s} s is not a tenth of Blender's {BLENDER_TIME_S} s"
        );
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// A small self-contained scene (constant sky, a sphere on the default ground), no plate key.
fn tiny_scene(dir: &Path) -> PathBuf {
    let scene = serde_json::json!({
        "camera": {
            "width": 64, "height": 48,
            "K": [[60.0, 0.0, 31.5], [0.0, 60.0, 23.5], [0.0, 0.0, 1.0]],
            "R": [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]],
            "t": [0.0, 0.5, 3.0]
        },
        "environment": {"radiance": [1.0, 1.0, 1.0]},
        "objects": [{"type": "sphere", "center": [0.0, 0.0, 0.3], "radius": 0.3}],
        "render": {"spp": 4, "max_depth": 3}
    });
    let p = dir.join("tiny.json");
    std::fs::write(&p, serde_json::to_string_pretty(&scene).unwrap()).unwrap();
    p
}

#[test]
fn bad_plates_are_refused_with_clear_errors() {
    let d = temp_dir("bad");
    let scene = tiny_scene(&d);
    let out = d.join("final.exr");
    // No --background and no `plate` key.
    fails_with(&inlay(&["insert", &s(&scene), "--out", &s(&out)]), &["no plate", "--background", "`plate`"]);
    // A plate file that does not exist.
    let missing = d.join("nope.exr");
    fails_with(
        &inlay(&["insert", &s(&scene), "--background", &s(&missing), "--out", &s(&out)]),
        &["nope.exr"],
    );
    // A plate of another size than the camera's.
    let small = d.join("small.exr");
    inlay_io::write_rgb(&small, &Image::new(32, 24, Rgb::splat(0.5))).unwrap();
    fails_with(
        &inlay(&["insert", &s(&scene), "--background", &s(&small), "--out", &s(&out)]),
        &["32x24", "64x48", "must match"],
    );
    // An unknown mode lists the valid ones.
    let plate = d.join("plate.exr");
    inlay_io::write_rgb(&plate, &Image::new(64, 48, Rgb::splat(0.5))).unwrap();
    fails_with(
        &inlay(&["insert", &s(&scene), "--background", &s(&plate), "--out", &s(&out), "--mode", "ratio"]),
        &["differential, attenuation"],
    );
    assert!(!out.exists(), "nothing written on bad input");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn tiny_scene_composites_in_both_modes() {
    // The plate is the local scene's own render (with another seed): where the composited
    // change layer is "no change" the composite equals the plate exactly in both modes, and the
    // sphere's shadow darkens it.
    let d = temp_dir("tiny");
    let scene = tiny_scene(&d);
    let plate = d.join("plate.exr");
    let mut local =
        serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(&scene).unwrap()).unwrap();
    local["objects"] = serde_json::json!([]);
    local["render"]["spp"] = serde_json::json!(16);
    let local_scene = d.join("local.json");
    std::fs::write(&local_scene, local.to_string()).unwrap();
    let o = inlay(&["render", &s(&local_scene), "--out", &s(&plate), "--seed", "7"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let plate_img = inlay_io::read_rgb(&plate).unwrap();
    for mode in ["differential", "attenuation"] {
        let out = d.join(format!("{mode}.exr"));
        let passes = d.join(format!("{mode}_passes"));
        let o = inlay(&[
            "insert",
            &s(&scene),
            "--background",
            &s(&plate),
            "--out",
            &s(&out),
            "--mode",
            mode,
            "--passes",
            &s(&passes),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let fin = inlay_io::read_rgb(&out).unwrap();
        let change = inlay_io::read_rgb(&passes.join("change.exr")).unwrap();
        let identity = if mode == "attenuation" { Rgb::ONE } else { Rgb::ZERO };
        let (mut same, mut darker) = (0, 0);
        for i in 0..fin.data.len() {
            if change.data[i] == identity {
                assert_eq!(fin.data[i], plate_img.data[i], "{mode}: untouched pixel {i} changed");
                same += 1;
            } else if fin.data[i].element_sum() < plate_img.data[i].element_sum() {
                darker += 1;
            }
        }
        assert!(same > 0 && darker > 50, "{mode}: {same} untouched, {darker} darkened");
        assert!(fin.data.iter().all(|c| c.min_element() >= 0.0));
    }
    let _ = std::fs::remove_dir_all(&d);
}
