//! Path splitting (`render.split`, [`inlay_render::split`]): averaging several continuations
//! keeps the estimate's mean, lowers the noise where continuations carry it (a caustic through
//! a mirror), and the pilot asks for it only there.

mod common;

use glam::Vec3;
use inlay_render::split::{Split, SplitMap};
use inlay_render::{render, RenderOptions, RenderScene, Visibility};

/// A dim sky with a small bright window toward +Y, 35° high (what makes caustics through a
/// mirror noisy).
fn window_map(dir: &std::path::Path, name: &str) -> std::path::PathBuf {
    let (w, h) = (64usize, 32usize);
    let mut img = inlay_core::Image::new(w, h, inlay_core::Rgb::splat(0.2));
    for y in 9..11 {
        for x in 15..17 {
            *img.get_mut(x, y) = inlay_core::Rgb::splat(400.0);
        }
    }
    let map = dir.join(format!("{name}.exr"));
    inlay_io::write_rgb(&map, &img).unwrap();
    map
}

/// The ground (and `objects`) seen from −Y and above, lit by `light` (the scene file's
/// `environment` and `lights` keys).
fn ball_scene(light: &str, objects: &str, split: &str) -> RenderScene {
    let cam = inlay_core::PinholeCamera::look_at(
        64,
        48,
        50.0,
        glam::DVec3::new(0.0, -2.5, 2.0),
        glam::DVec3::new(0.0, 0.5, 0.0),
        glam::DVec3::Z,
    );
    let cam = serde_json::to_string(&cam).unwrap();
    let s = common::scene(&format!(
        r#"{{"camera": {cam}, {light},
            "ground": {{"size": 100, "albedo": [0.5, 0.5, 0.5]}},
            "objects": [{objects}],
            "render": {{"max_depth": 4 {split}}}}}"#
    ));
    RenderScene::build(&s, Visibility::All)
}

/// Lit by [`window_map`] from behind the ball, which throws the window's caustic onto the
/// ground beyond it.
fn caustic_scene(map: &std::path::Path, objects: &str, split: &str) -> RenderScene {
    ball_scene(&format!(r#""environment": {{"path": "{}"}}"#, map.display()), objects, split)
}

const BALL: &str = r#"{"type": "sphere", "center": [0, 0, 0.35], "radius": 0.35,
                      "material": {"type": "mirror", "albedo": [0.95, 0.95, 0.95]}}"#;

fn mean(v: &[Vec3]) -> f64 {
    v.iter().map(|c| c.element_sum() as f64).sum::<f64>() / (3 * v.len()) as f64
}

fn rmse(a: &[Vec3], b: &[Vec3]) -> f64 {
    let s: f64 = a.iter().zip(b).map(|(x, y)| (*x - *y).length_squared() as f64).sum();
    (s / (3 * a.len()) as f64).sqrt()
}

#[test]
fn splitting_keeps_the_mean_and_lowers_caustic_noise() {
    let map = window_map(&common::out_dir("splitting"), "mean");
    let opts = |spp, seed| RenderOptions { spp, seed, ..Default::default() };
    let reference = render(&caustic_scene(&map, BALL, r#", "split": 1"#), &opts(4096, 7)).unwrap();
    let plain = render(&caustic_scene(&map, BALL, r#", "split": 1"#), &opts(64, 1)).unwrap();
    let split = render(&caustic_scene(&map, BALL, r#", "split": 4"#), &opts(64, 1)).unwrap();
    let (m_ref, m_split) = (mean(&reference.beauty), mean(&split.beauty));
    assert!((m_split - m_ref).abs() < 0.01 * m_ref, "mean {m_split} with splitting, {m_ref} without");
    let (e_plain, e_split) = (rmse(&plain.beauty, &reference.beauty), rmse(&split.beauty, &reference.beauty));
    assert!(e_split < 0.75 * e_plain, "RMSE {e_split} with 4 continuations, {e_plain} with one");
}

/// Lit by a dim constant sky and a sun (a disk of 0.02 sr) behind the camera: the sun's light
/// on the ground is smooth (next-event estimation), its caustic through the ball a rare,
/// bright continuation.
fn sun_scene(objects: &str, split: &str) -> RenderScene {
    ball_scene(
        r#""environment": {"radiance": [0.2, 0.2, 0.2]},
           "lights": [{"type": "distant", "direction": [0.3, -0.75, 0.6], "solid_angle_sr": 0.02, "radiance": [75, 75, 75]}]"#,
        objects,
        split,
    )
}

/// The pilot's choice for each 16×16 block of a [`ball_scene`] (64 spp, seed 0).
fn block_choices(scene: &RenderScene) -> Vec<Split> {
    let (w, h) = (64usize, 48usize);
    let whole = inlay_render::Region { x0: 0, y0: 0, x1: w, y1: h };
    let m = SplitMap::for_scene(scene, 0, 0, 64, whole, None);
    (0..h)
        .step_by(16)
        .flat_map(|y| (0..w).step_by(16).map(move |x| (x, y)))
        .map(|(x, y)| m.at(x, y))
        .collect()
}

#[test]
fn the_pilot_splits_only_where_continuations_carry_the_noise() {
    let counts = |scene: &RenderScene| -> Vec<u32> { block_choices(scene).iter().map(|c| c.paths).collect() };
    // The sun's caustic through the mirror: some block asks for more than one continuation.
    let with_ball = counts(&sun_scene(BALL, ""));
    assert!(with_ball.iter().any(|&n| n > 1), "{with_ball:?}");
    // The bare ground under a map: a continuation from it only escapes, which carries
    // nothing (a map's light on a diffuse surface is estimated by light sampling alone).
    let map = window_map(&common::out_dir("splitting"), "pilot");
    let bare = counts(&caustic_scene(&map, "", ""));
    assert!(bare.iter().all(|&n| n == 1), "{bare:?}");
    // A fixed `render.split` is taken as it is.
    let fixed = counts(&sun_scene(BALL, r#", "split": 3"#));
    assert!(fixed.iter().all(|&n| n == 3), "{fixed:?}");
}

#[test]
fn a_split_render_is_the_same_at_any_thread_count_and_by_region() {
    let map = window_map(&common::out_dir("splitting"), "threads");
    let scene = caustic_scene(&map, BALL, "");
    let one = render(&scene, &RenderOptions { spp: 16, threads: Some(1), ..Default::default() }).unwrap();
    let two = render(&scene, &RenderOptions { spp: 16, threads: Some(2), ..Default::default() }).unwrap();
    assert!(one.beauty == two.beauty, "1 and 2 threads differ");
    let region = inlay_render::Region { x0: 16, y0: 8, x1: 40, y1: 46 };
    let part =
        render(&scene, &RenderOptions { spp: 16, region: Some(region), ..Default::default() }).unwrap();
    for y in region.y0..region.y1 {
        for x in region.x0..region.x1 {
            assert_eq!(part.beauty[y * 64 + x], one.beauty[y * 64 + x], "pixel ({x}, {y})");
        }
    }
}

const DIFFUSE_BALL: &str = r#"{"type": "sphere", "center": [0, 0, 0.35], "radius": 0.35,
                              "material": {"type": "diffuse", "albedo": [0.6, 0.6, 0.6]}}"#;

#[test]
fn light_samples_keep_the_mean_and_lower_shadow_noise() {
    // A diffuse ball's shadow on the ground under a map's bright window and dim sky: the light
    // sample's visibility carries the noise, which four light samples per first vertex average.
    let map = window_map(&common::out_dir("splitting"), "lights");
    let scene = caustic_scene(&map, DIFFUSE_BALL, r#", "split": 1"#);
    let (w, h) = (64, 48);
    let with = |lights| SplitMap::uniform_with(w, h, Split { paths: 1, lights });
    let (one, four) = (with(1), with(4));
    let opts = |spp, seed, splits| RenderOptions { spp, seed, splits: Some(splits), ..Default::default() };
    let reference = render(&scene, &opts(4096, 7, &one)).unwrap();
    let plain = render(&scene, &opts(64, 1, &one)).unwrap();
    let lit = render(&scene, &opts(64, 1, &four)).unwrap();
    let (m_ref, m_lit) = (mean(&reference.beauty), mean(&lit.beauty));
    assert!((m_lit - m_ref).abs() < 0.005 * m_ref, "mean {m_lit} with 4 light samples, {m_ref} with one");
    let (e_plain, e_lit) = (rmse(&plain.beauty, &reference.beauty), rmse(&lit.beauty, &reference.beauty));
    assert!(e_lit < 0.7 * e_plain, "RMSE {e_lit} with 4 light samples, {e_plain} with one");
}

#[test]
fn the_pilot_takes_more_light_samples_where_shadows_carry_the_noise() {
    let lights =
        |scene: &RenderScene| -> Vec<u32> { block_choices(scene).iter().map(|c| c.lights).collect() };
    let chosen = lights(&sun_scene(DIFFUSE_BALL, ""));
    assert!(chosen.iter().any(|&m| m > 1), "{chosen:?}");
    // A fixed `render.split` takes one light sample.
    let fixed = lights(&sun_scene(DIFFUSE_BALL, r#", "split": 2"#));
    assert!(fixed.iter().all(|&m| m == 1), "{fixed:?}");
}
