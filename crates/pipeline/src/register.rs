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
    let cloud = inlay_register::read_ply_points(&s.points)?;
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
