//! The still demo's real box: a textured box standing on the table in the plate and the truth,
//! behind which the variant puts a mirror ball, half hidden by the box from the reference view
//! and reflecting it. The pipeline knows the box in one of three ways ([`RealBox`]): its proxy given
//! exactly, found from two key photos by stereo and registration (a project's `[[real]]`), or
//! not at all.

use glam::DVec3;
use inlay_core::{NameTable, Rgb};

use super::{photo, scaled, shoot_scene, DemoSettings, PHOTO_EXPOSURE};
use crate::Result;

/// Whether the still demo's shoot has a real box, and how the pipeline knows it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum RealBox {
    /// No real box (the plain demo).
    #[default]
    None,
    /// The box is there; its proxy is given with the true pose.
    Given,
    /// The box is there; its proxy is found by stereo on two key photos and registration of
    /// its model.
    Found,
    /// The box is there; its proxy is its visual hull from its silhouettes in the key photos.
    Hull,
    /// The box is there; the scene does not know it (no proxy).
    Unmodelled,
}

/// The one name table of [`RealBox`].
pub const REAL_BOX_NAMES: NameTable<RealBox> = NameTable::new(
    "real box",
    &[
        ("none", RealBox::None),
        ("given", RealBox::Given),
        ("found", RealBox::Found),
        ("hull", RealBox::Hull),
        ("unmodelled", RealBox::Unmodelled),
    ],
);

/// Half sizes of the box (x, y, z), metres: 10 × 7 × 10 cm.
pub const BOX_HALF: [f64; 3] = [0.05, 0.035, 0.05];
/// Where the box stands (centre of its footprint) and its yaw, degrees: beside the board,
/// behind the synthetic objects from the reference view.
pub const BOX_AT: [f64; 2] = [-0.03, 0.15];
/// Yaw of the box, degrees.
pub const BOX_YAW_DEG: f64 = 20.0;
/// Mean albedo of the box's texture: the proxy's material, for the light it bounces.
const BOX_PROXY_ALBEDO: [f32; 3] = [0.5, 0.5, 0.48];
/// The mirror ball the variant adds: 12 cm behind the box seen from the reference view and
/// 5 cm to the side.
const MIRROR_CENTER: [f64; 3] = [-0.047, 0.278, 0.05];
const MIRROR_RADIUS: f64 = 0.05;
/// Pixels added around the projected bounds of the box and the ball for the region where the
/// box's proxy matters.
const REGION_MARGIN_PX: f64 = 3.0;
/// Texels of the box's noise texture (one per face), and its seed.
const BOX_TEXELS: usize = 256;
const BOX_TEXTURE_SEED: u64 = 11;
/// The key views of the box (azimuth°, elevation°, distance m, roll°), looking at a point
/// between the board and the box, from the board's side so that the box never hides it: the
/// first two (12 cm apart) are the stereo pair, all of them the visual hull's views.
const KEY_VIEWS: [(f64, f64, f64, f64); 6] = [
    (-72.0, 45.0, 0.75, 0.0),
    (-62.0, 45.0, 0.75, 0.0),
    (-130.0, 40.0, 0.8, 0.0),
    (-10.0, 40.0, 0.8, 0.0),
    (-100.0, 70.0, 0.7, 0.0),
    (-40.0, 25.0, 0.85, 0.0),
];
const KEY_TARGET: [f64; 3] = [0.08, 0.0, 0.03];
/// Samples per pixel of the key photos.
const KEY_SPP: u32 = 16;

/// The box's model file and texture, relative to the project.
pub const MODEL: &str = "objects/real_box.obj";
const TEXTURE: &str = "objects/real_box.png";
/// Key photo `k`, relative to the project.
fn key_photo(k: usize) -> String {
    format!("capture/real/key_{k}.png")
}

/// The box's silhouette in key photo `k` (white = box), relative to the project.
fn key_mask(k: usize) -> String {
    format!("capture/real/key_{k}.mask.png")
}

/// The box's true placement.
fn transform() -> serde_json::Value {
    serde_json::json!({"translate": [BOX_AT[0], BOX_AT[1], 0.0], "rotate_deg": [0.0, 0.0, BOX_YAW_DEG]})
}

/// The box as the shoot renders it: textured, a proxy so that it is part of the table (not in
/// the objects' mask).
pub(super) fn shoot_object() -> serde_json::Value {
    serde_json::json!({"type": "mesh", "path": MODEL, "proxy": true, "transform": transform(),
                       "material": {"type": "diffuse", "texture": TEXTURE}})
}

/// The proxy's material (what the box's shadows and bounce light are made with).
pub(super) fn proxy_material() -> inlay_scene::MaterialSpec {
    inlay_scene::MaterialSpec::Diffuse { albedo: BOX_PROXY_ALBEDO, texture: None }
}

/// The proxy with the true pose, as a project's scene object (the `given` variant).
pub(super) fn given_proxy() -> serde_json::Value {
    serde_json::json!({"type": "mesh", "path": MODEL, "proxy": true, "transform": transform(),
                       "name": "box", "appearance": "plate",
                       "material": {"type": "diffuse", "albedo": BOX_PROXY_ALBEDO}})
}

/// The synthetic mirror ball of the variant.
pub(super) fn mirror_ball() -> serde_json::Value {
    serde_json::json!({"type": "sphere", "center": MIRROR_CENTER, "radius": MIRROR_RADIUS,
                       "material": {"type": "mirror", "albedo": [0.9, 0.9, 0.9]}})
}

/// The project's `[[real]]` entry of the `found` variant.
pub(super) fn real_entry(how: RealBox) -> crate::project::RealCfg {
    let mut entry = crate::project::RealCfg {
        name: "box".into(),
        model: Some(MODEL.into()),
        units: "m".into(),
        stereo: vec![key_photo(0), key_photo(1)],
        views: Vec::new(),
        masks: Vec::new(),
        resolution: inlay_hull::carve::DEFAULT_RESOLUTION,
        disparities: inlay_stereo::SgmParams::default().disparities,
        near: None,
        resting: true,
        appearance: inlay_scene::Appearance::Plate,
        material: Some(proxy_material()),
    };
    if how == RealBox::Hull {
        entry.model = None;
        entry.stereo.clear();
        entry.views = (0..KEY_VIEWS.len()).map(key_photo).collect();
        entry.masks = (0..KEY_VIEWS.len()).map(key_mask).collect();
    }
    entry
}

/// Writes the box's model and texture into the project.
pub(super) fn write_assets(dir: &std::path::Path) -> Result<()> {
    crate::write_text(&dir.join(MODEL), &inlay_core::pattern::box_obj(BOX_HALF))?;
    inlay_io::write_rgb(
        &dir.join(TEXTURE),
        &inlay_core::pattern::noise_texture(BOX_TEXELS, BOX_TEXTURE_SEED),
    )?;
    Ok(())
}

/// Renders the key photos: the table with the board printed on it and the box, through the true
/// lens at the photos' exposure, and the box's silhouette in each (as a user would paint it).
pub(super) fn shoot_key_photos(
    dir: &std::path::Path,
    a: &DemoSettings,
    board_texture: std::sync::Arc<inlay_core::Image<Rgb>>,
    table: &serde_json::Value,
) -> Result<()> {
    std::fs::create_dir_all(dir.join("capture/real"))?;
    // Not a proxy here, so that the mask pass is the box's coverage.
    let mut object = shoot_object();
    object["proxy"] = false.into();
    let mut scene = shoot_scene(table.clone(), serde_json::json!([object]), dir)?;
    scene.ground_texture = Some(board_texture);
    for (k, view) in KEY_VIEWS.iter().enumerate() {
        let cam = super::view_camera_at(a.width, a.width * 3 / 4, *view, KEY_TARGET);
        let (img, mask) = photo(&mut scene, &cam, KEY_SPP, a.seed + 200 + k as u64, a.threads)?;
        inlay_io::write_rgb(&dir.join(key_photo(k)), &scaled(&img, PHOTO_EXPOSURE))?;
        let silhouette = mask.map(|m| if m.x >= 0.5 { [255u8; 3] } else { [0u8; 3] });
        inlay_io::write_rgb8(&dir.join(key_mask(k)), &silhouette)?;
    }
    Ok(())
}

/// The registered proxy's pose against the truth: translation error (mm) and yaw error (°,
/// modulo the box's half-turn symmetry), from `out/real/box/proxy.json`.
pub(super) fn pose_error(dir: &std::path::Path) -> Result<serde_json::Value> {
    let path = dir.join("out/real/box/proxy.json");
    let v: serde_json::Value = serde_json::from_str(&inlay_io::read_text(&path)?)?;
    let m = &v["object"]["to_world"];
    let at = |r: usize, c: usize| m[r][c].as_f64().unwrap_or(f64::NAN);
    let t = DVec3::new(at(0, 3), at(1, 3), at(2, 3));
    let truth = DVec3::new(BOX_AT[0], BOX_AT[1], 0.0);
    let yaw = at(1, 0).atan2(at(0, 0)).to_degrees();
    let d = (yaw - BOX_YAW_DEG).rem_euclid(180.0);
    let yaw_err = d.min(180.0 - d);
    // Tilt: the angle of the model's +Z from the world's.
    let tilt = at(2, 2).clamp(-1.0, 1.0).acos().to_degrees();
    Ok(serde_json::json!({
        "translation_error_mm": (t - truth).length() * 1e3,
        "yaw_error_deg": yaw_err,
        "tilt_deg": tilt,
        "registration": v["registration"].clone(),
    }))
}

/// The pixels of `camera`'s photo (row-major flags) inside the projected bounds of the box and
/// the mirror ball, with a margin: where the box's proxy changes the insertion (the ball hidden
/// by the box and reflecting it).
pub(super) fn region(camera: &inlay_core::PinholeCamera) -> Vec<bool> {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let (s, c) = BOX_YAW_DEG.to_radians().sin_cos();
    let mut corners = Vec::new();
    for (i, j, k) in (0..8).map(|n| (n & 1, (n >> 1) & 1, n >> 2)) {
        let [hx, hy, hz] = BOX_HALF;
        let (x, y) = (if i == 0 { -hx } else { hx }, if j == 0 { -hy } else { hy });
        corners.push(DVec3::new(BOX_AT[0] + c * x - s * y, BOX_AT[1] + s * x + c * y, 2.0 * hz * k as f64));
        let r = MIRROR_RADIUS;
        let o = DVec3::from_array(MIRROR_CENTER);
        corners.push(
            o + DVec3::new(
                if i == 0 { -r } else { r },
                if j == 0 { -r } else { r },
                if k == 0 { -r } else { r },
            ),
        );
    }
    let px: Vec<glam::DVec2> = corners.iter().filter_map(|p| camera.project(*p)).collect();
    let mut keep = vec![false; w * h];
    if px.len() != corners.len() {
        return keep;
    }
    let lo = px.iter().fold(glam::DVec2::splat(f64::INFINITY), |a, p| a.min(*p)) - REGION_MARGIN_PX;
    let hi = px.iter().fold(glam::DVec2::splat(f64::NEG_INFINITY), |a, p| a.max(*p)) + REGION_MARGIN_PX;
    for y in 0..h {
        for x in 0..w {
            let (fx, fy) = (x as f64, y as f64);
            keep[y * w + x] = fx >= lo.x && fx <= hi.x && fy >= lo.y && fy <= hi.y;
        }
    }
    keep
}

/// The visual hull against the box: its volume over the box's, from `out/real/box/hull.json`.
pub(super) fn hull_error(dir: &std::path::Path) -> Result<serde_json::Value> {
    let path = dir.join("out/real/box/hull.json");
    let v: serde_json::Value = serde_json::from_str(&inlay_io::read_text(&path)?)?;
    let volume = v["volume_m3"].as_f64().unwrap_or(f64::NAN);
    let truth = 8.0 * BOX_HALF.iter().product::<f64>();
    Ok(serde_json::json!({"volume_m3": volume, "box_volume_m3": truth, "volume_over_box": volume / truth,
                          "views": v["views"].clone()}))
}
