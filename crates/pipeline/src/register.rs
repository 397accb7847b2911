//! The register stage: a known model (OBJ/PLY/glTF, its units stated) placed on measured
//! points (a PLY point cloud in the world frame) → the scene's proxy entry with the fit's
//! report, and the registered model's outline drawn on photos.

use std::path::{Component, Path, PathBuf};

use inlay_register::{Model, PointCloud, Registration, Units};
use serde::Serialize;

use crate::{bail, Context, Result};

/// What the register stage needs, validated.
#[derive(Clone, Debug)]
pub struct RegisterStageSettings {
    /// The model's mesh file.
    pub model: PathBuf,
    /// Its length unit.
    pub units: Units,
    /// The measured points (PLY).
    pub points: PathBuf,
    /// The output (`.json`): the proxy entry and the report.
    pub out: PathBuf,
    /// The registration's own settings.
    pub register: inlay_register::RegisterSettings,
    /// Photos to draw the registered outline on, each with its camera.
    pub overlays: Vec<(PathBuf, PathBuf)>,
}

/// Parses `--units`.
pub fn parse_units(text: &str) -> Result<Units> {
    inlay_register::UNITS_NAMES.lookup(text).map_err(|e| crate::invalid!("--units: {e}"))
}

/// Parses `--near X,Y` (metres on the ground plane).
pub fn parse_near(text: &str) -> Result<glam::DVec2> {
    let v: Vec<f64> = text
        .split(',')
        .map(|s| s.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| crate::invalid!("--near {text}: expected X,Y in metres, e.g. 0.1,-0.05"))?;
    if v.len() != 2 || !v.iter().all(|x| x.is_finite()) {
        bail!("--near {text}: expected X,Y in metres, e.g. 0.1,-0.05");
    }
    Ok(glam::DVec2::new(v[0], v[1]))
}

impl RegisterStageSettings {
    /// Pairs `photos` with `cameras` (one camera for every photo, or one per photo) and checks
    /// the output's name.
    pub fn new(
        model: PathBuf,
        units: Units,
        points: PathBuf,
        out: PathBuf,
        register: inlay_register::RegisterSettings,
        cameras: &[PathBuf],
        photos: &[PathBuf],
    ) -> Result<Self> {
        crate::check_json_name(&out, "--out")?;
        let overlays = match (cameras.len(), photos.len()) {
            (_, 0) if cameras.is_empty() => Vec::new(),
            (_, 0) => bail!("--overlay-camera is given without --overlay PHOTO"),
            (0, _) => bail!("--overlay needs --overlay-camera (one for all photos, or one per photo)"),
            (1, _) => photos.iter().map(|p| (cameras[0].clone(), p.clone())).collect(),
            (c, p) if c == p => cameras.iter().cloned().zip(photos.iter().cloned()).collect(),
            (c, p) => {
                bail!("{c} --overlay-camera for {p} --overlay photos: give one camera, or one per photo")
            }
        };
        Ok(Self { model, units, points, out, register, overlays })
    }

    /// The overlay pictures written: `<out stem>_<photo stem>.png` beside the output.
    pub fn overlay_paths(&self) -> Vec<PathBuf> {
        let dir = self.out.parent().map(Path::to_path_buf).unwrap_or_default();
        let stem =
            self.out.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "proxy".into());
        self.overlays
            .iter()
            .enumerate()
            .map(|(i, (_, photo))| {
                let p = photo
                    .file_stem()
                    .map(|s| s.to_string_lossy().to_string())
                    .unwrap_or_else(|| format!("view{i}"));
                dir.join(format!("{stem}_{p}.png"))
            })
            .collect()
    }
}

/// The scene object a registration gives (the strict scene schema's `objects[]` entry).
#[derive(Clone, Debug, Serialize)]
pub struct ProxyObject {
    /// Always `mesh`.
    #[serde(rename = "type")]
    pub kind: &'static str,
    /// The model file, relative to the output's folder when both are on the same tree.
    pub path: String,
    /// Always true: a stand-in of a real object.
    pub proxy: bool,
    /// Row-major 4×4 `world_from_object`, the unit scale included.
    pub to_world: [[f64; 4]; 4],
    /// The model file's stem.
    pub name: String,
}

/// The register stage's artifact: the proxy entry and the fit's report.
#[derive(Clone, Debug, Serialize)]
pub struct RegisterArtifact {
    /// The entry to put in a scene's `objects`.
    pub object: ProxyObject,
    /// The model's unit.
    pub units: &'static str,
    /// The measured points.
    pub points: String,
    /// The fit: residual, inliers, covariance.
    pub registration: Registration,
}

/// Reads the model and the points.
pub fn load(s: &RegisterStageSettings) -> Result<(Model, PointCloud)> {
    let model = inlay_register::load_model(&s.model, s.units)?;
    let cloud = inlay_io::read_point_cloud(&s.points)?;
    Ok((model, cloud))
}

/// Registers the model to the points.
pub fn run(s: &RegisterStageSettings, model: &Model, cloud: &PointCloud) -> Result<RegisterArtifact> {
    let reg = inlay_register::register(model, cloud, &s.register).map_err(|e| crate::invalid!("{e}"))?;
    let name = s.model.file_stem().map(|n| n.to_string_lossy().to_string()).unwrap_or_else(|| "proxy".into());
    let object = ProxyObject {
        kind: "mesh",
        path: relative_to(&s.model, s.out.parent().unwrap_or(Path::new(""))),
        proxy: true,
        to_world: reg.to_world(s.units),
        name,
    };
    Ok(RegisterArtifact {
        object,
        units: inlay_register::UNITS_NAMES.name_of(s.units),
        points: s.points.display().to_string(),
        registration: reg,
    })
}

/// Writes the artifact as JSON.
pub fn save(a: &RegisterArtifact, path: &Path) -> Result<()> {
    crate::write_json(path, a)
}

/// Draws the registered model's outline on every overlay photo through its camera.
pub fn write_overlays(
    s: &RegisterStageSettings,
    model: &Model,
    a: &RegisterArtifact,
) -> Result<Vec<PathBuf>> {
    let placed = model.transformed(&a.registration.pose);
    let outs = s.overlay_paths();
    for ((cam_path, photo), out) in s.overlays.iter().zip(&outs) {
        let cam = inlay_io::read_camera(cam_path)?;
        let mut img = inlay_io::read_rgb8(photo)?;
        if img.width != cam.width as usize || img.height != cam.height as usize {
            bail!(
                "--overlay {}: the photo is {}x{} but the camera {} is {}x{}",
                photo.display(),
                img.width,
                img.height,
                cam_path.display(),
                cam.width,
                cam.height
            );
        }
        inlay_register::raster::draw_outline(&mut img, &placed, &cam, [255, 210, 0]);
        inlay_io::write_rgb8(out, &img).with_context(|| format!("writing {}", out.display()))?;
    }
    Ok(outs)
}

/// A relative `path` rewritten relative to `dir` (so the entry loads from a scene file beside
/// the output); an absolute one as given.
fn relative_to(path: &Path, dir: &Path) -> String {
    if path.is_absolute() {
        return path.display().to_string();
    }
    let dir = if dir.as_os_str().is_empty() { Path::new(".") } else { dir };
    let (Ok(p), Ok(d)) = (std::fs::canonicalize(path), std::fs::canonicalize(dir)) else {
        return path.display().to_string();
    };
    let pc: Vec<Component> = p.components().collect();
    let dc: Vec<Component> = d.components().collect();
    let common = pc.iter().zip(&dc).take_while(|(a, b)| a == b).count();
    let mut rel = PathBuf::new();
    for _ in common..dc.len() {
        rel.push("..");
    }
    for c in &pc[common..] {
        rel.push(c);
    }
    rel.display().to_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DMat3, DVec3};
    use inlay_core::PinholeCamera;
    use inlay_register::{Model, Pose};

    /// The stage end to end on a box OBJ in centimetres: the pose is right, the unit scale is
    /// in `to_world`, and the proxy entry loads under the strict scene schema.
    #[test]
    fn proxy_entry_loads_as_a_scene_object_with_the_right_pose() {
        let dir = std::env::temp_dir().join(format!("inlay_register_stage_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // A 12 × 8 × 6 cm box written in cm.
        let cm = Model::cuboid(DVec3::new(-6.0, -4.0, -3.0), DVec3::new(6.0, 4.0, 3.0));
        let mut obj = String::new();
        for p in &cm.positions {
            obj.push_str(&format!("v {} {} {}\n", p.x, p.y, p.z));
        }
        for t in &cm.triangles {
            obj.push_str(&format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1));
        }
        std::fs::write(dir.join("box.obj"), obj).unwrap();
        // Its scan at a known pose (metres), from two cameras.
        let m = Model {
            positions: cm.positions.iter().map(|p| *p * 0.01).collect(),
            triangles: cm.triangles.clone(),
        };
        let truth = Pose::new(DMat3::from_rotation_z(0.4), DVec3::new(0.05, 0.02, 0.03));
        let world = m.transformed(&truth);
        let mut pts = Vec::new();
        let mut nrm = Vec::new();
        let mut cams = Vec::new();
        for (k, eye) in [DVec3::new(0.4, -0.3, 0.35), DVec3::new(-0.3, -0.4, 0.3)].into_iter().enumerate() {
            let cam = PinholeCamera::look_at(320, 240, 290.0, eye, truth.t, DVec3::Z);
            let s = inlay_register::raster::simulate_scan(&world, &cam, 0.0005, k as u64);
            pts.extend(s.points);
            nrm.extend(s.normals.unwrap());
            cams.push(cam);
        }
        let cloud = inlay_register::PointCloud { points: pts, normals: Some(nrm), colours: None };
        inlay_io::write_point_cloud(&dir.join("points.ply"), &cloud, "").unwrap();
        std::fs::write(dir.join("camera.json"), serde_json::to_string(&cams[0]).unwrap()).unwrap();
        inlay_io::write_rgb8(&dir.join("photo.png"), &inlay_core::Image::new(320, 240, [90u8, 90, 90]))
            .unwrap();
        let s = RegisterStageSettings::new(
            dir.join("box.obj"),
            parse_units("cm").unwrap(),
            dir.join("points.ply"),
            dir.join("proxy.json"),
            inlay_register::RegisterSettings { model_samples: 20_000, ..Default::default() },
            &[dir.join("camera.json")],
            &[dir.join("photo.png")],
        )
        .unwrap();
        let (model, cloud) = load(&s).unwrap();
        let a = run(&s, &model, &cloud).unwrap();
        save(&a, &s.out).unwrap();
        let outs = write_overlays(&s, &model, &a).unwrap();
        assert_eq!(outs, vec![dir.join("proxy_photo.png")]);
        // The overlay drew the outline: some pixels are the outline colour.
        let img = inlay_io::read_rgb8(&outs[0]).unwrap();
        assert!(img.data.iter().filter(|p| **p == [255, 210, 0]).count() > 100);
        // to_world maps the cm model onto the truth (up to the box's symmetries).
        let tw = a.object.to_world;
        let col = |j: usize| DVec3::new(tw[0][j], tw[1][j], tw[2][j]);
        assert!((col(0).length() - 0.01).abs() < 1e-9, "the unit scale is in to_world");
        let est = Pose::new(DMat3::from_cols(col(0) * 100.0, col(1) * 100.0, col(2) * 100.0), col(3));
        let best = [
            DMat3::IDENTITY,
            DMat3::from_rotation_z(std::f64::consts::PI),
            DMat3::from_rotation_x(std::f64::consts::PI),
            DMat3::from_rotation_y(std::f64::consts::PI),
        ]
        .iter()
        .map(|q| est.distance(&Pose::new(truth.r * *q, truth.t)))
        .fold((f64::INFINITY, 0.0), |a, b| if b.0 < a.0 { b } else { a });
        assert!(best.0 < 0.5 && best.1 < 0.002, "{best:?}");
        // The entry loads under the strict scene schema, from a scene beside proxy.json.
        let text = std::fs::read_to_string(&s.out).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["object"]["path"], dir.join("box.obj").display().to_string());
        let scene = serde_json::json!({
            "camera": serde_json::to_value(&cams[0]).unwrap(),
            "objects": [v["object"].clone()],
        });
        let loaded = inlay_scene::load_scene_str(&scene.to_string(), false, &dir).unwrap();
        assert_eq!(loaded.meshes.len(), 1);
        assert!(loaded.file.objects[0].proxy);
        std::fs::remove_dir_all(&dir).ok();
    }
}
