//! A project's real objects (`[[real]]`): the proxy of each found from the photos instead of
//! typed by hand. A known model is registered (Besl & McKay 1992; [`crate::register`]) to the
//! points of a stereo pair ([`crate::stereo`]) whose poses come from the chessboard seen in
//! each photo, where it lay for the reference view, so the points are in the world frame.
//!
//! Each entry runs two stages: `stereo_<name>` (the pair → `out/real/<name>/stereo/`, the
//! point cloud among them) and `register_<name>` (the model and the points →
//! `out/real/<name>/proxy.json`, with the registered outline drawn on the plate). The scene
//! stage puts the proxy in the scene with the entry's appearance and material.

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
    /// The object's known model (OBJ, PLY or glTF), relative to the project.
    pub model: String,
    /// The model's length unit (`m`, `cm`, `mm`).
    #[serde(default = "default_units")]
    pub units: String,
    /// Two photos of the object, left then right, each showing the chessboard where it lay
    /// for the reference view.
    pub stereo: Vec<String>,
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
        if self.model.is_empty() {
            bail!("{key}.model: give the object's model file (OBJ, PLY or glTF)");
        }
        inlay_register::UNITS_NAMES.lookup(&self.units).map_err(|e| crate::invalid!("{key}.units: {e}"))?;
        if self.stereo.len() != 2 {
            bail!("{key}.stereo: give two photos (left, right), got {}", self.stereo.len());
        }
        if self.stereo[0] == self.stereo[1] {
            bail!("{key}.stereo: {:?} is given twice; stereo needs two viewpoints", self.stereo[0]);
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
    for r in &p.real {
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
    for r in &p.real {
        let model = dir.join(&r.model);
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
        let path = r.proxy_path(out);
        let text = inlay_io::read_text(&path)?;
        let f: ProxyFile =
            serde_json::from_str(&text).with_context(|| format!("{}: not a registration", path.display()))?;
        let model = if Path::new(&r.model).is_relative() {
            format!("{up}{}", r.model)
        } else {
            dir.join(&r.model).to_string_lossy().into_owned()
        };
        let mut o = serde_json::json!({
            "type": "mesh", "path": model, "proxy": true, "to_world": f.object.to_world,
            "name": r.name, "appearance": r.appearance,
        });
        if let Some(m) = &r.material {
            o["material"] = serde_json::to_value(m)?;
        }
        objects.push(o);
    }
    Ok(objects)
}
