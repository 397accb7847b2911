//! The hull stage: photos of an object from N calibrated views and its silhouettes (masks, or
//! clean plates to take them from) → a visual hull mesh (PLY), to place in a scene as a proxy
//! (`{"type": "mesh", "path": "hull.ply", "proxy": true}`), with a report of how well it
//! reprojects into every view and a picture per view.

use std::path::{Path, PathBuf};

pub use inlay_hull;
use inlay_hull::mask::mask_from_clean_plate;
use inlay_hull::{Aabb, CleanPlateParams, Hull, HullParams, Mask, View, ViewReprojection};
use rayon::prelude::*;
use serde::Serialize;

use crate::{bail, Context, Observer, Result};

/// Where the silhouettes come from.
#[derive(Clone, Debug)]
pub enum Silhouettes {
    /// 8-bit masks (white = object), one per view.
    Masks(Vec<PathBuf>),
    /// Clean plates (the same view without the object), one per view, and how to difference.
    CleanPlates(Vec<PathBuf>, CleanPlateParams),
}

/// What the hull stage needs, validated.
#[derive(Clone, Debug)]
pub struct HullSettings {
    /// The photos, one per view.
    pub views: Vec<PathBuf>,
    /// The silhouettes.
    pub silhouettes: Silhouettes,
    /// The camera file giving the intrinsics and distortion.
    pub camera: PathBuf,
    /// One camera file per view giving its pose (`R`, `t`).
    pub poses: Vec<PathBuf>,
    /// Carving parameters.
    pub params: HullParams,
}

/// Parses `--bounds x0,y0,z0,x1,y1,z1` (metres).
pub fn parse_bounds(text: &str, key: &str) -> Result<Aabb> {
    let v: Vec<f64> = text
        .split(',')
        .map(|s| s.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| crate::invalid!("{key} {text}: expected six numbers x0,y0,z0,x1,y1,z1 (metres)"))?;
    if v.len() != 6 {
        bail!("{key} {text}: expected six numbers x0,y0,z0,x1,y1,z1 (metres), got {}", v.len());
    }
    Aabb::new([v[0], v[1], v[2]], [v[3], v[4], v[5]]).map_err(|e| crate::invalid!("{key} {e}"))
}

impl HullSettings {
    /// Checks the counts: one silhouette source and one pose per view, at least 2 views, a
    /// resolution in range.
    pub fn new(
        views: Vec<PathBuf>,
        silhouettes: Silhouettes,
        camera: PathBuf,
        poses: Vec<PathBuf>,
        params: HullParams,
    ) -> Result<Self> {
        if views.len() < 2 {
            bail!("hull: a visual hull needs at least 2 views, got {}", views.len());
        }
        let (flag, n) = match &silhouettes {
            Silhouettes::Masks(m) => ("--masks", m.len()),
            Silhouettes::CleanPlates(p, c) => {
                if !(c.threshold > 0.0 && c.threshold.is_finite()) {
                    bail!(
                        "--plate-threshold {}: must be a positive colour difference (8-bit units)",
                        c.threshold
                    );
                }
                ("--clean-plates", p.len())
            }
        };
        if n != views.len() {
            bail!(
                "{flag}: {n} given for {} views; give one per view, in the order of the views",
                views.len()
            );
        }
        if poses.is_empty() {
            bail!("--poses: give one camera file per view (its R, t), in the order of the views");
        }
        if poses.len() != views.len() {
            bail!(
                "--poses: {} given for {} views; give one per view, in the order of the views",
                poses.len(),
                views.len()
            );
        }
        let r = inlay_hull::carve::RESOLUTION_RANGE;
        if !r.contains(&params.resolution) {
            bail!("--resolution {}: must be {} to {}", params.resolution, r.start(), r.end());
        }
        Ok(Self { views, silhouettes, camera, poses, params })
    }
}

/// The hull stage's result: the hull, its per-view reprojection and the silhouettes used.
#[derive(Debug)]
pub struct HullOutcome {
    /// The carved hull.
    pub hull: Hull,
    /// The views (cameras and masks used).
    pub views: Vec<View>,
    /// Per view: the reprojection and the hull's silhouette.
    pub reprojection: Vec<(ViewReprojection, Mask)>,
}

/// The report written beside the mesh.
#[derive(Debug, Serialize)]
pub struct HullReport {
    /// The mesh file.
    pub mesh: String,
    /// The scene entry that uses it as a proxy.
    pub scene_object: serde_json::Value,
    /// Enclosed volume (m³).
    pub volume_m3: f64,
    /// The mesh's bounding box (m).
    pub bounds: Aabb,
    /// The box carving started from (m).
    pub start_box: Aabb,
    /// `cones` (the silhouettes' cones with Z ≥ 0) or `given`.
    pub start_box_from: &'static str,
    /// Cells along the start box's longest side.
    pub resolution: usize,
    /// The finest cell's side (m).
    pub cell_m: f64,
    /// Vertex count.
    pub vertices: usize,
    /// Triangle count.
    pub triangles: usize,
    /// The octree's levels.
    pub levels: Vec<inlay_hull::carve::LevelCount>,
    /// Per view: IoU and outline distance of the hull's silhouette against the mask.
    pub views: Vec<ViewReprojection>,
}

fn name_of(p: &Path) -> String {
    p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| p.display().to_string())
}

/// Reads the cameras, photos and silhouettes, carves the hull and reprojects it.
pub fn run(s: &HullSettings, observer: &dyn Observer) -> Result<HullOutcome> {
    let intrinsics = inlay_io::read_camera(&s.camera)?;
    let k = inlay_core::Intrinsics::of(&intrinsics);
    let views: Vec<View> = (0..s.views.len())
        .into_par_iter()
        .map(|i| -> Result<View> {
            let photo = &s.views[i];
            let name = name_of(photo);
            let pose = inlay_io::read_camera(&s.poses[i])?;
            let camera = k.camera(pose.camera_from_world_rotation(), pose.camera_from_world_translation());
            let size = |what: &str, w: usize, h: usize| -> Result<()> {
                if (w, h) != (camera.width as usize, camera.height as usize) {
                    bail!(
                        "view {name}: {what} is {w}x{h}, the camera ({}) is {}x{}",
                        s.camera.display(),
                        camera.width,
                        camera.height
                    );
                }
                Ok(())
            };
            let mask = match &s.silhouettes {
                Silhouettes::Masks(m) => {
                    let shot = inlay_io::read_rgb8(photo)?;
                    size("the photo", shot.width, shot.height)?;
                    let img = inlay_io::read_luma8(&m[i])?;
                    size(&format!("the mask {}", m[i].display()), img.width, img.height)?;
                    Mask::from_luma(&img)
                }
                Silhouettes::CleanPlates(p, params) => {
                    let shot = inlay_io::read_rgb8(photo)?;
                    let plate = inlay_io::read_rgb8(&p[i])?;
                    size("the photo", shot.width, shot.height)?;
                    size(&format!("the clean plate {}", p[i].display()), plate.width, plate.height)?;
                    mask_from_clean_plate(&shot, &plate, params)
                }
            };
            if mask.area() == 0 {
                bail!("view {name}: the mask is empty (no object pixel)");
            }
            Ok(View { name, camera, mask })
        })
        .collect::<Result<_>>()?;
    crate::check_cancel(observer, || "hull: stopped before carving".into())?;
    let hull = inlay_hull::visual_hull(&views, &s.params).map_err(|e| crate::invalid!("hull: {e}"))?;
    observer.note(&format!(
        "hull: {} triangles, volume {:.6} m³ (cell {:.4} m)",
        hull.mesh.triangles.len(),
        hull.mesh.volume(),
        hull.cell_m
    ));
    let reprojection = inlay_hull::reproject(&hull.mesh, &views);
    Ok(HullOutcome { hull, views, reprojection })
}

/// The report of an outcome whose mesh is written to `mesh_path`.
pub fn report(o: &HullOutcome, s: &HullSettings, mesh_path: &Path) -> HullReport {
    let m = &o.hull.mesh;
    HullReport {
        mesh: mesh_path.display().to_string(),
        scene_object: serde_json::json!({"type": "mesh", "path": name_of(mesh_path), "proxy": true}),
        volume_m3: m.volume(),
        bounds: m.bounds().unwrap_or(o.hull.start_box),
        start_box: o.hull.start_box,
        start_box_from: if o.hull.box_from_cones { "cones" } else { "given" },
        resolution: s.params.resolution,
        cell_m: o.hull.cell_m,
        vertices: m.positions.len(),
        triangles: m.triangles.len(),
        levels: o.hull.levels.clone(),
        views: o.reprojection.iter().map(|(r, _)| r.clone()).collect(),
    }
}

/// Where the report goes by default: `<mesh stem>.json` beside the mesh.
pub fn report_path(mesh: &Path) -> PathBuf {
    mesh.with_extension("json")
}

/// Where the pictures go by default: `<mesh stem>_views/` beside the mesh.
pub fn overlay_dir(mesh: &Path) -> PathBuf {
    let stem = mesh.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "hull".into());
    mesh.with_file_name(format!("{stem}_views"))
}

/// Writes the mesh (binary PLY with normals).
pub fn save_mesh(o: &HullOutcome, path: &Path) -> Result<()> {
    o.hull.mesh.write_ply(path).map_err(|e| crate::invalid!("{e}"))
}

/// Writes one PNG per view in `dir`: the photo with the mask's outline (green) and the hull's
/// projected outline (magenta). A view whose photo cannot be read is drawn on grey.
pub fn write_overlays(o: &HullOutcome, photos: &[PathBuf], dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("{}: cannot create the picture folder", dir.display()))?;
    o.views.par_iter().zip(&o.reprojection).zip(photos).try_for_each(
        |((v, (rep, hull_mask)), photo)| -> Result<()> {
            let img = inlay_io::read_rgb8(photo)
                .ok()
                .filter(|i| i.width == v.mask.width && i.height == v.mask.height)
                .unwrap_or_else(|| inlay_core::Image::new(v.mask.width, v.mask.height, [90, 90, 90]));
            let pic = inlay_hull::report::overlay(&img, &v.mask, hull_mask, rep);
            let stem =
                photo.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| v.name.clone());
            inlay_io::write_rgb8(&dir.join(format!("{stem}.png")), &pic)?;
            Ok(())
        },
    )
}
