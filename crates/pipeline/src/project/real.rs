//! A project's real objects (`[[real]]`): the proxy of each found from the photos instead of
//! typed by hand. Every photo's pose comes from the chessboard seen in it, where it lay for the
//! reference view, so what is measured is in the world frame.
//!
//! An object with a known `model` runs two stages: `stereo_<name>` (its stereo pair →
//! `out/real/<name>/stereo/`, the point cloud among them; [`crate::stereo`]) and
//! `register_<name>` (the model registered to the points, Besl & McKay 1992 →
//! `out/real/<name>/proxy.json`, its outline drawn on the plate; [`crate::register`]). One with
//! no model but `views` and their `masks` runs `hull_<name>`: its visual hull (Laurentini
//! 1994; [`crate::hull`]) → `out/real/<name>/hull.ply`. The scene stage puts the proxy in the
//! scene with the entry's appearance and material.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::{run_stage, Ctx, StageReport, StageRun};
use crate::{bail, Context, Result, Stage};

/// `[[real]]`: a real object of the plate, its proxy found by stereo and registration.
#[derive(Clone, Deserialize, Debug, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct RealCfg {
    /// Names its artifacts (`out/real/<name>/`) and its stages (`stereo_<name>`); letters,
    /// digits, `_` and `-`.
    pub name: String,
    /// The object's known model (OBJ, PLY or glTF), relative to the project; without one the
    /// proxy is the visual hull of `views`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
    /// The model's length unit (`m`, `cm`, `mm`).
    #[serde(default = "default_units")]
    pub units: String,
    /// Two photos of the object, left then right, each showing the chessboard where it lay
    /// for the reference view (with `model`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub stereo: Vec<String>,
    /// Photos of the object from around it, each showing the chessboard (without `model`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub views: Vec<String>,
    /// The object's silhouette in each of `views` (8-bit, white = object), in their order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub masks: Vec<String>,
    /// Cells along the hull's box's longest side.
    #[serde(default = "default_resolution")]
    pub resolution: usize,
    /// Disparities searched (a multiple of 8).
    #[serde(default = "default_disparities")]
    pub disparities: usize,
    /// Only points within the model's size of this ground position (x, y metres) count.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub near: Option<[f64; 2]>,
    /// The object stands on the table: the global search is over position and yaw.
    #[serde(default = "default_resting")]
    pub resting: bool,
    /// How the proxy is seen in synthetic mirrors and glossy objects: `plate` (the plate's
    /// colours projected onto it) or `material`.
    #[serde(default = "default_appearance")]
    pub appearance: inlay_scene::Appearance,
    /// The proxy's material (the scene schema's), for the shadows and light it gives the
    /// synthetic objects; the schema's default when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub material: Option<inlay_scene::MaterialSpec>,
}

fn default_resolution() -> usize {
    inlay_hull::carve::DEFAULT_RESOLUTION
}
fn default_units() -> String {
    "m".into()
}
fn default_disparities() -> usize {
    inlay_stereo::SgmParams::default().disparities
}
fn default_resting() -> bool {
    true
}
fn default_appearance() -> inlay_scene::Appearance {
    inlay_scene::Appearance::Plate
}

impl RealCfg {
    /// Checks the entry (`key` names it in messages, `real[0]`).
    pub fn validate(&self, key: &str) -> Result<()> {
        let ok_name = !self.name.is_empty()
            && self.name.len() <= 64
            && self.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if !ok_name {
            bail!("{key}.name = {:?}: use 1 to 64 letters, digits, '_' or '-'", self.name);
        }
        inlay_register::UNITS_NAMES.lookup(&self.units).map_err(|e| crate::invalid!("{key}.units: {e}"))?;
        match &self.model {
            Some(model) => {
                if model.is_empty() {
                    bail!("{key}.model: give the object's model file (OBJ, PLY or glTF)");
                }
                if !self.views.is_empty() || !self.masks.is_empty() {
                    bail!("{key}: views and masks make a visual hull of an object with no model; with a model give stereo");
                }
                if self.stereo.len() != 2 {
                    bail!("{key}.stereo: give two photos (left, right), got {}", self.stereo.len());
                }
                if self.stereo[0] == self.stereo[1] {
                    bail!("{key}.stereo: {:?} is given twice; stereo needs two viewpoints", self.stereo[0]);
                }
            }
            None => {
                if !self.stereo.is_empty() {
                    bail!("{key}.stereo: stereo points are registered to a model; give model, or views and masks for a visual hull");
                }
                if self.views.len() < 2 {
                    bail!(
                        "{key}: give model and stereo, or views (at least 2, got {}) and masks for a visual hull",
                        self.views.len()
                    );
                }
                if self.masks.len() != self.views.len() {
                    bail!(
                        "{key}.masks: {} given for {} views; give one per view",
                        self.masks.len(),
                        self.views.len()
                    );
                }
                let r = inlay_hull::carve::RESOLUTION_RANGE;
                if !r.contains(&self.resolution) {
                    bail!("{key}.resolution = {}: must be {} to {}", self.resolution, r.start(), r.end());
                }
            }
        }
        let d = self.disparities;
        if !(inlay_stereo::MIN_DISPARITIES..=inlay_stereo::MAX_DISPARITIES).contains(&d)
            || !d.is_multiple_of(8)
        {
            bail!(
                "{key}.disparities = {d}: must be a multiple of 8 from {} to {}",
                inlay_stereo::MIN_DISPARITIES,
                inlay_stereo::MAX_DISPARITIES
            );
        }
        if let Some(n) = self.near {
            if !n.iter().all(|v| v.is_finite()) {
                bail!("{key}.near = {n:?}: must be a finite ground position in metres");
            }
        }
        Ok(())
    }

    /// The entry's artifact folder inside `out`.
    pub fn dir(&self, out: &Path) -> PathBuf {
        out.join("real").join(&self.name)
    }

    /// Where its registration goes.
    pub fn proxy_path(&self, out: &Path) -> PathBuf {
        self.dir(out).join("proxy.json")
    }

    /// Where its visual hull goes.
    pub fn hull_path(&self, out: &Path) -> PathBuf {
        self.dir(out).join("hull.ply")
    }

    /// The file the scene stage reads the proxy from: the registration, or the hull.
    pub fn proxy_source(&self, out: &Path) -> PathBuf {
        if self.model.is_some() {
            self.proxy_path(out)
        } else {
            self.hull_path(out)
        }
    }

    /// The mesh file the scene's proxy reads: the model, or the hull.
    pub fn mesh_file(&self, dir: &Path, out: &Path) -> PathBuf {
        match &self.model {
            Some(m) => dir.join(m),
            None => self.hull_path(out),
        }
    }

    /// The project files the proxy is made from (the model, or the views and masks).
    pub fn source_files(&self, dir: &Path) -> Vec<PathBuf> {
        match &self.model {
            Some(m) => vec![dir.join(m)],
            None => self.views.iter().chain(&self.masks).map(|f| dir.join(f)).collect(),
        }
    }
}

/// Checks the entries and that their names differ.
pub fn validate_all(real: &[RealCfg]) -> Result<()> {
    for (i, r) in real.iter().enumerate() {
        r.validate(&format!("real[{i}]"))?;
        if let Some(j) = real[..i].iter().position(|o| o.name == r.name) {
            bail!("real[{i}].name = {:?}: real[{j}] has the same name", r.name);
        }
    }
    Ok(())
}

/// Each entry's stereo pair → `out/real/<name>/stereo/` (the points in the world frame).
pub(super) fn stereo_stages(c: &Ctx<'_>, stage: Stage, reports: &mut Vec<StageReport>) -> Result<()> {
    let Ctx { p, dir, out, camera, settings, observer, .. } = *c;
    for r in p.real.iter().filter(|r| r.model.is_some()) {
        let [left, right] = [0, 1].map(|k| dir.join(&r.stereo[k]));
        let stereo_dir = r.dir(out).join("stereo");
        let outputs = crate::stereo::StereoOutputs::in_dir(&stereo_dir);
        let run = StageRun {
            stage,
            name: format!("{}_{}", stage.name(), r.name),
            inputs: vec![left.clone(), right.clone(), camera.to_path_buf()],
            options: format!(
                "{}|{}|{}|{}",
                r.disparities,
                p.calibrate.board,
                p.calibrate.square,
                r.stereo.join("|")
            ),
            artifacts: vec![outputs.points.clone(), outputs.report.clone()],
        };
        reports.push(run_stage(out, run, settings.force, observer, || {
            let board =
                crate::calibrate::parse_board(&p.calibrate.board, p.calibrate.square, "calibrate.board")?;
            let cam = inlay_io::read_camera(camera)?;
            let s = crate::stereo::StereoSettings::new(
                left.clone(),
                right.clone(),
                camera.to_path_buf(),
                cam,
                crate::stereo::PoseSource::Board(board),
                stereo_dir.clone(),
                r.disparities,
            )?;
            let (report, _) = crate::stereo::run(&s, observer)?;
            for line in crate::stereo::report_lines(&report) {
                observer.note(&format!("{}: {line}", r.name));
            }
            Ok(())
        })?);
    }
    Ok(())
}

/// Each entry's model registered to its points → `out/real/<name>/proxy.json`, its outline
/// drawn on the plate.
pub(super) fn register_stages(c: &Ctx<'_>, stage: Stage, reports: &mut Vec<StageReport>) -> Result<()> {
    let Ctx { p, dir, out, camera, settings, observer, .. } = *c;
    for r in p.real.iter() {
        let Some(model) = &r.model else { continue };
        let model = dir.join(model);
        let points = crate::stereo::StereoOutputs::in_dir(&r.dir(out).join("stereo")).points;
        let proxy = r.proxy_path(out);
        let units =
            inlay_register::UNITS_NAMES.lookup(&r.units).map_err(|e| crate::invalid!("real.units: {e}"))?;
        let core = inlay_register::RegisterSettings {
            near_xy: r.near.map(glam::DVec2::from_array),
            resting: r.resting,
            seed: p.scene.seed,
            ..Default::default()
        };
        let s = crate::register::RegisterStageSettings::new(
            model.clone(),
            units,
            points.clone(),
            proxy.clone(),
            core,
            &[camera.to_path_buf()],
            &[dir.join(&p.plate)],
        )?;
        let mut artifacts = vec![proxy.clone()];
        artifacts.extend(s.overlay_paths());
        let run = StageRun {
            stage,
            name: format!("{}_{}", stage.name(), r.name),
            inputs: vec![model.clone(), points.clone(), camera.to_path_buf(), dir.join(&p.plate)],
            options: format!("{}|{:?}|{}|{}", r.units, r.near, r.resting, p.scene.seed),
            artifacts,
        };
        reports.push(run_stage(out, run, settings.force, observer, || {
            let (m, cloud) = crate::register::load(&s)?;
            let a =
                crate::register::run(&s, &m, &cloud).with_context(|| format!("real object {:?}", r.name))?;
            let g = &a.registration;
            let t = a.object.to_world;
            observer.note(&format!(
                "{}: registered to {} of {} points ({:.1} % inliers), rms {:.2} mm, at {:.4} {:.4} {:.4} m",
                r.name,
                g.points_near,
                g.points_total,
                100.0 * g.inlier_fraction,
                1e3 * g.rms_m,
                t[0][3],
                t[1][3],
                t[2][3]
            ));
            let mut written = crate::Written::default();
            written.add(&proxy, crate::register::save(&a, &proxy))?;
            written.add(&proxy, crate::register::write_overlays(&s, &m, &a))?;
            Ok(())
        })?);
    }
    Ok(())
}

/// Each model-less entry's views and masks → `out/real/<name>/hull.ply` (with `hull.json` and
/// a picture per view in `hull_views/`), every view's pose from the board in it.
pub(super) fn hull_stages(c: &Ctx<'_>, stage: Stage, reports: &mut Vec<StageReport>) -> Result<()> {
    let Ctx { p, dir, out, camera, settings, observer, .. } = *c;
    for r in p.real.iter().filter(|r| r.model.is_none()) {
        let views: Vec<PathBuf> = r.views.iter().map(|v| dir.join(v)).collect();
        let masks: Vec<PathBuf> = r.masks.iter().map(|m| dir.join(m)).collect();
        let mesh = r.hull_path(out);
        let report = crate::hull::report_path(&mesh);
        let pictures = crate::hull::overlay_dir(&mesh);
        let pose_dir = r.dir(out).join("poses");
        let poses: Vec<PathBuf> = (0..views.len()).map(|k| pose_dir.join(format!("view_{k}.json"))).collect();
        let mut inputs = views.clone();
        inputs.extend(masks.iter().cloned());
        inputs.push(camera.to_path_buf());
        let mut artifacts = vec![mesh.clone(), report.clone()];
        artifacts.extend(poses.iter().cloned());
        let run = StageRun {
            stage,
            name: format!("{}_{}", stage.name(), r.name),
            inputs,
            options: format!(
                "{}|{}|{}|{}|{}",
                r.resolution,
                p.calibrate.board,
                p.calibrate.square,
                r.views.join("|"),
                r.masks.join("|")
            ),
            artifacts,
        };
        reports.push(run_stage(out, run, settings.force, observer, || {
            let board =
                crate::calibrate::parse_board(&p.calibrate.board, p.calibrate.square, "calibrate.board")?;
            let cam = inlay_io::read_camera(camera)?;
            let intrinsics = inlay_camera_path::Intrinsics::of(&cam);
            std::fs::create_dir_all(&pose_dir)
                .with_context(|| format!("{}: cannot create", pose_dir.display()))?;
            // Each view's pose from its board, written as a camera file for the hull stage.
            for (view, pose_path) in views.iter().zip(&poses) {
                let photo = inlay_io::read_rgb(view)?;
                let pose = crate::track::board_pose(&photo, board, &intrinsics).map_err(|e| {
                    crate::invalid!("{}: no pose from the {} board: {e}", view.display(), board.size())
                })?;
                crate::write_json(pose_path, &intrinsics.camera(pose.r, pose.t))?;
            }
            let params = inlay_hull::HullParams { resolution: r.resolution, bounds: None };
            let s = crate::hull::HullSettings::new(
                views.clone(),
                crate::hull::Silhouettes::Masks(masks.clone()),
                camera.to_path_buf(),
                poses.clone(),
                params,
            )?;
            let outcome =
                crate::hull::run(&s, observer).with_context(|| format!("real object {:?}", r.name))?;
            let rep = crate::hull::report(&outcome, &s, &mesh);
            observer.note(&format!(
                "{}: visual hull of {} views, {} triangles, volume {:.6} m³",
                r.name,
                views.len(),
                rep.triangles,
                rep.volume_m3
            ));
            let mut written = crate::Written::default();
            written.add(&mesh, crate::hull::save_mesh(&outcome, &mesh))?;
            written.add(&report, crate::write_json(&report, &rep))?;
            written.add(&pictures, crate::hull::write_overlays(&outcome, &views, &pictures))?;
            Ok(())
        })?);
    }
    Ok(())
}

/// The registration artifact's parts the scene needs.
#[derive(Deserialize)]
struct ProxyFile {
    object: ProxyPose,
}

#[derive(Deserialize)]
struct ProxyPose {
    to_world: [[f64; 4]; 4],
}

/// The scene entries of the registered proxies (mesh paths as `up` + the project-relative
/// path) and the files they were made from.
pub(super) fn scene_objects(
    p: &super::Project,
    out: &Path,
    dir: &Path,
    up: &str,
) -> Result<Vec<serde_json::Value>> {
    let mut objects = Vec::new();
    for r in &p.real {
        let mut o = match &r.model {
            Some(model) => {
                let path = r.proxy_path(out);
                let text = inlay_io::read_text(&path)?;
                let f: ProxyFile = serde_json::from_str(&text)
                    .with_context(|| format!("{}: not a registration", path.display()))?;
                let model = if Path::new(model).is_relative() {
                    format!("{up}{model}")
                } else {
                    dir.join(model).to_string_lossy().into_owned()
                };
                serde_json::json!({"type": "mesh", "path": model, "to_world": f.object.to_world})
            }
            // The hull is in the world frame already; its path relative to the scene (in out/).
            None => serde_json::json!({"type": "mesh", "path": format!("real/{}/hull.ply", r.name)}),
        };
        o["proxy"] = true.into();
        o["name"] = r.name.clone().into();
        o["appearance"] = serde_json::to_value(r.appearance)?;
        if let Some(m) = &r.material {
            o["material"] = serde_json::to_value(m)?;
        }
        objects.push(o);
    }
    Ok(objects)
}
