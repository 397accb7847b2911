//! `inlay register`: place a known model on measured points (a proxy for a real object).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Result;
use inlay_pipeline::register::{RegisterArtifact, RegisterStageSettings};

/// Place a known model (the real object's mesh) on measured points, e.g. `inlay stereo`'s
/// points.ply, and write the scene's proxy entry.
///
/// The model's surface is sampled by area; a global start is found by FPFH features and
/// RANSAC (Rusu et al. 2009) or, with --resting, by a search over ground position and yaw for
/// an object standing on Z = 0; then robust trimmed point-to-plane ICP (Chen & Medioni 1992,
/// Huber loss with a MAD scale) refines the pose. The output holds `object` (a `"proxy": true`
/// mesh entry with its `to_world`, ready for a scene's `objects`) and `registration` (RMS
/// residual, inlier fraction, the pose's 6×6 covariance with σ of translation in mm and
/// rotation in degrees). A fit that does not explain the points is refused with the reason
/// (too few points, no overlap, a model in the wrong units), never written as a wrong pose.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The model's mesh (OBJ, PLY, glTF/GLB).
    pub model: PathBuf,
    /// Measured points in the world frame: a PLY with x y z [nx ny nz] (colours ignored).
    #[arg(long)]
    pub points: PathBuf,
    /// Output (a `.json`): the proxy entry and the report.
    #[arg(long)]
    pub out: PathBuf,
    /// The model file's length unit: m, cm or mm.
    #[arg(long, default_value = "m")]
    pub units: String,
    /// Only points within the model's size of this ground position count: X,Y in metres.
    #[arg(long)]
    pub near: Option<String>,
    /// The object stands on the ground Z = 0: search ground position and yaw (its lowest
    /// point on the plane) instead of matching features.
    #[arg(long)]
    pub resting: bool,
    /// Camera file(s) for --overlay: one for all photos, or one per photo.
    #[arg(long = "overlay-camera")]
    pub overlay_camera: Vec<PathBuf>,
    /// Photo(s) to draw the registered model's outline on; writes `<out stem>_<photo stem>.png`
    /// beside the output.
    #[arg(long, num_args = 1..)]
    pub overlay: Vec<PathBuf>,
    /// Seed of the random choices (sampling, RANSAC).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print the output JSON on stdout instead of the summary.
    #[arg(long)]
    pub json: bool,
}

/// Runs the subcommand.
pub fn run(args: Args) -> Result<()> {
    let units = inlay_pipeline::register::parse_units(&args.units)?;
    let near_xy = args.near.as_deref().map(inlay_pipeline::register::parse_near).transpose()?;
    let core = inlay_register::RegisterSettings {
        near_xy,
        resting: args.resting,
        seed: args.seed,
        ..Default::default()
    };
    let settings = RegisterStageSettings::new(
        args.model.clone(),
        units,
        args.points.clone(),
        args.out.clone(),
        core,
        &args.overlay_camera,
        &args.overlay,
    )?;
    let overlays = settings.overlay_paths();
    inlay_pipeline::check_outputs(
        std::iter::once(args.out.as_path()).chain(overlays.iter().map(PathBuf::as_path)),
        None,
    )?;
    let (model, cloud) = inlay_pipeline::register::load(&settings)?;
    let start = Instant::now();
    let artifact = inlay_pipeline::register::run(&settings, &model, &cloud)?;
    let elapsed = start.elapsed().as_secs_f64();
    let mut written = inlay_pipeline::Written::default();
    written.add(&args.out, inlay_pipeline::register::save(&artifact, &args.out))?;
    if !settings.overlays.is_empty() {
        let dir = args.out.parent().unwrap_or(Path::new("."));
        written.add(dir, inlay_pipeline::register::write_overlays(&settings, &model, &artifact))?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&artifact)?);
    } else {
        print_summary(&artifact, elapsed, &args.out, &overlays);
    }
    Ok(())
}

fn print_summary(a: &RegisterArtifact, elapsed: f64, out: &Path, overlays: &[PathBuf]) {
    let r = &a.registration;
    println!(
        "start {}; {} ICP iterations; {} of {} points near the model, {} inliers ({:.1} %)",
        r.start,
        r.iterations,
        r.points_near,
        r.points_total,
        r.inliers,
        r.inlier_fraction * 100.0
    );
    println!("rms {:.3} mm (robust σ {:.3} mm)", r.rms_m * 1000.0, r.sigma_m * 1000.0);
    match (r.sigma_translation_mm, r.sigma_rotation_deg) {
        (Some(t), Some(q)) => println!(
            "σ translation {:.3} {:.3} {:.3} mm, σ rotation {:.4} {:.4} {:.4}° (world x y z)",
            t[0], t[1], t[2], q[0], q[1], q[2]
        ),
        _ => println!("covariance: undetermined (the points leave a direction free)"),
    }
    let m = &a.object.to_world;
    println!(
        "to_world translation {:.4} {:.4} {:.4} m ({elapsed:.2} s) -> {}",
        m[0][3],
        m[1][3],
        m[2][3],
        out.display()
    );
    for o in overlays {
        println!("overlay -> {}", o.display());
    }
}
