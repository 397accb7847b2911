//! `inlay hull`: a visual hull from silhouettes in calibrated views, as a proxy mesh.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Result};
use inlay_pipeline::hull::inlay_hull::{CleanPlateParams, HullParams};
use inlay_pipeline::hull::{HullSettings, Silhouettes};

/// Carve a visual hull (Laurentini 1994) from an object's silhouettes in N calibrated views.
///
/// VIEWS are the photos; their silhouettes are 8-bit masks (--masks, white = object, one per
/// view in the same order) or are taken from the difference with a clean plate of each view
/// (--clean-plates: the same viewpoint without the object; a pixel is the object's when its
/// sRGB colour differs by more than --plate-threshold (default 40 of 441), then an opening of
/// 1.5 px and a closing of 3 px, keeping the largest connected components, those at least 20 %
/// of the largest's area). --camera gives the intrinsics and distortion; --poses one camera
/// file per view (its R, t in the world frame, e.g. from `inlay calibrate` or `inlay track`).
/// Carving starts from --bounds or from the box of the silhouettes' bounding cones cut at
/// Z = 0, refines an octree to --resolution cells along the box's longest side, and extracts
/// the surface by marching cubes with vertices on the silhouettes' outlines. Points outside a
/// view's image count as outside that view's silhouette: the object must be whole in every
/// view. Writes OUT (binary PLY with normals; use it in a scene as {"type": "mesh", "path":
/// "hull.ply", "proxy": true}), a report OUT.json (volume, bounds, per-view IoU and outline
/// distance in px) and one picture per view in --overlay (default OUT-stem_views/): the
/// mask's outline in green, the hull's projected outline in magenta.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The photos, one per view.
    #[arg(required = true)]
    pub views: Vec<PathBuf>,
    /// The masks (8-bit PNG, white = object), one per view in the order of the views.
    #[arg(long, num_args = 1..)]
    pub masks: Vec<PathBuf>,
    /// Clean plates (each view without the object), one per view: the masks are taken from
    /// the difference.
    #[arg(long, num_args = 1..)]
    pub clean_plates: Vec<PathBuf>,
    /// Camera JSON with the intrinsics and distortion (`inlay calibrate` output).
    #[arg(long)]
    pub camera: PathBuf,
    /// One camera JSON per view giving its pose (R, t), in the order of the views.
    #[arg(long, num_args = 1..)]
    pub poses: Vec<PathBuf>,
    /// Output mesh (.ply).
    #[arg(long)]
    pub out: PathBuf,
    /// Cells along the start box's longest side at the finest octree level (8 to 1024).
    #[arg(long, default_value_t = inlay_pipeline::hull::inlay_hull::carve::DEFAULT_RESOLUTION)]
    pub resolution: usize,
    /// The box to carve, x0,y0,z0,x1,y1,z1 in metres (default: the silhouettes' cones with Z ≥ 0).
    #[arg(long, allow_hyphen_values = true)]
    pub bounds: Option<String>,
    /// Colour difference (8-bit sRGB units, Euclidean) above which a pixel differs from its
    /// clean plate.
    #[arg(long, default_value_t = CleanPlateParams::default().threshold)]
    pub plate_threshold: f64,
    /// Folder for the per-view pictures (default: OUT's stem + `_views` beside OUT).
    #[arg(long)]
    pub overlay: Option<PathBuf>,
    /// Print the report JSON on stdout instead of the summary.
    #[arg(long)]
    pub json: bool,
}

/// Runs the subcommand.
pub fn run(args: Args) -> Result<()> {
    if !args.out.extension().is_some_and(|e| e.eq_ignore_ascii_case("ply")) {
        bail!("--out {}: the hull is written as PLY; name the file .ply", args.out.display());
    }
    let silhouettes = match (args.masks.is_empty(), args.clean_plates.is_empty()) {
        (false, true) => Silhouettes::Masks(args.masks.clone()),
        (true, false) => Silhouettes::CleanPlates(
            args.clean_plates.clone(),
            CleanPlateParams { threshold: args.plate_threshold, ..Default::default() },
        ),
        (true, true) => {
            bail!("hull: give the silhouettes: --masks (one per view) or --clean-plates (one per view)")
        }
        (false, false) => bail!("hull: give --masks or --clean-plates, not both"),
    };
    let bounds =
        args.bounds.as_deref().map(|b| inlay_pipeline::hull::parse_bounds(b, "--bounds")).transpose()?;
    let params = HullParams { resolution: args.resolution, bounds };
    let settings =
        HullSettings::new(args.views.clone(), silhouettes, args.camera.clone(), args.poses.clone(), params)?;
    let report_path = inlay_pipeline::hull::report_path(&args.out);
    let overlay = args.overlay.clone().unwrap_or_else(|| inlay_pipeline::hull::overlay_dir(&args.out));
    inlay_pipeline::check_outputs([args.out.as_path(), report_path.as_path()], [overlay.as_path()])?;
    let start = Instant::now();
    let observer = crate::util::Terminal::new();
    let outcome = inlay_pipeline::hull::run(&settings, &observer)?;
    drop(observer);
    let elapsed = start.elapsed().as_secs_f64();
    let report = inlay_pipeline::hull::report(&outcome, &settings, &args.out);
    let mut written = inlay_pipeline::Written::default();
    written.add(&args.out, inlay_pipeline::hull::save_mesh(&outcome, &args.out))?;
    written.add(&report_path, inlay_pipeline::write_json(&report_path, &report))?;
    written.add(&overlay, inlay_pipeline::hull::write_overlays(&outcome, &args.views, &overlay))?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!("views:");
    for v in &report.views {
        println!(
            "  {}: IoU {:.4}  outline {:.2} px (max {:.1})  mask {} px, hull {} px",
            v.view, v.iou, v.contour_mean_px, v.contour_max_px, v.mask_px, v.hull_px
        );
    }
    let (b, s) = (report.bounds, report.start_box);
    println!(
        "start box ({}) {:.3},{:.3},{:.3} .. {:.3},{:.3},{:.3} m, cell {:.4} m",
        report.start_box_from, s.min[0], s.min[1], s.min[2], s.max[0], s.max[1], s.max[2], report.cell_m
    );
    println!(
        "hull {:.3},{:.3},{:.3} .. {:.3},{:.3},{:.3} m, volume {:.6} m³, {} triangles ({elapsed:.2} s) -> {}",
        b.min[0],
        b.min[1],
        b.min[2],
        b.max[0],
        b.max[1],
        b.max[2],
        report.volume_m3,
        report.triangles,
        args.out.display()
    );
    println!("report -> {}, pictures -> {}", report_path.display(), overlay.display());
    Ok(())
}
