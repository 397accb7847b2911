//! `inlay`: put synthetic 3D objects into real photographs.
//!
//! One subcommand per pipeline stage; each lives in `cmd/<name>.rs` with its arguments, docs
//! and `run` function. Errors print as one line `error: …` and exit with status 2.

mod cmd;
mod util;

use clap::{Parser, Subcommand};

/// Put synthetic 3D objects into real photographs and video, lit by the scene's own light.
///
/// Typical flow: calibrate the camera from chessboard photos, merge bracketed exposures into an
/// HDR radiance map, unwrap a mirror-ball probe into a lat-long environment, describe the scene,
/// then render and composite. `inlay demo` runs on built-in inputs and needs no files.
/// The pipeline, as a worked example (shown after `inlay --help`).
const HELP_FLOW: &str = "\
The pipeline, one stage per command (each writes an artifact the next one reads):
  inlay calibrate board/*.jpg --board 9x6 --square 0.025 --reference ref.jpg --out camera.json
  inlay hdr ball_*.jpg --out ball.exr              # exposure times from EXIF or --times
  inlay probe ball.exr --out env.exr --lights lights.json
  inlay render scene.json --out render.exr --passes beauty,alpha,depth,normal,albedo
  inlay insert scene.json --background plate.jpg --out final.exr
Try it without any files:   inlay demo            (writes demo/)
Measure against Mitsuba 3:  inlay bench           (needs ../shared/bench)
Scene files are JSON or TOML; see README.md for the schema.";

#[derive(Parser)]
#[command(name = "inlay", version, about, long_about = None, propagate_version = true, after_help = HELP_FLOW)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene file (JSON or TOML) with the path tracer.
    Render(cmd::render::Args),
    /// Sum tile renders (`inlay render --tile I/N`) into the whole frame.
    Merge(cmd::merge::Args),
    /// Simulate a cloth against spheres, planes and meshes; write a mesh per frame.
    Cloth(cmd::cloth::Args),
    /// Render the benchmark scenes against their Mitsuba references and report time and error.
    Bench(cmd::bench::Args),
    /// Synthetic photo shoot run through the whole pipeline and checked against the truth; no files.
    Demo(cmd::demo::Args),
    /// Calibrate the camera (intrinsics, distortion, reference pose) from chessboard photos.
    Calibrate(cmd::calibrate::Args),
    /// Match the plate's camera to a clicked rectangle or floor lines (no chessboard).
    CameraMatch(cmd::camera_match::Args),
    /// Undistort a photo with a calibrated camera, or write the lens's ST maps.
    Undistort(cmd::undistort::Args),
    /// Merge bracketed exposures into a linear HDR radiance map (response recovery, alignment).
    Hdr(cmd::hdr::Args),
    /// Unwrap a mirror-ball probe or convert an environment map; extract lights.
    Probe(cmd::probe::Args),
    /// Place a known model on measured points (FPFH + RANSAC or a resting search, robust ICP): a proxy entry.
    Register(cmd::register::Args),
    /// Insert synthetic objects into a photo by differential rendering (objects and local layers in one fused render).
    Insert(cmd::insert::Args),
    /// Track the camera through plates that show a chessboard: per-frame PnP → a camera path.
    Track(cmd::track::Args),
    /// Carve a visual hull (a proxy mesh) from an object's silhouettes in calibrated views.
    Hull(cmd::hull::Args),
    /// Depth and a point cloud with normals from two calibrated photos (rectification + semi-global matching).
    Stereo(cmd::stereo::Args),
    /// Run the whole pipeline on a project folder (project.toml), skipping unchanged stages.
    Run(cmd::run::Args),
    /// Write an 8-bit picture of any EXR (exposure, layer).
    View(cmd::view::Args),
    /// Spread a sequence over Slurm or Kubernetes: plan, batch scripts or manifests, one task, the finishing step.
    Farm(cmd::farm::Args),
    /// The studio: a local web page to click the local scene on the plate and run the stages.
    Studio(cmd::studio::Args),
}

fn main() {
    // Limits first: argument parsers (threads, sizes) check against them.
    if let Err(e) = util::install_limits() {
        util::report_error(&e);
        std::process::exit(2);
    }
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => util::exit_usage(e),
    };
    let result = match cli.command {
        Command::Render(a) => cmd::render::run(a),
        Command::Merge(a) => cmd::merge::run(a),
        Command::Cloth(a) => cmd::cloth::run(a),
        Command::Bench(a) => cmd::bench::run(a),
        Command::Demo(a) => cmd::demo::run(a),
        Command::Calibrate(a) => cmd::calibrate::run(a),
        Command::CameraMatch(a) => cmd::camera_match::run(a),
        Command::Undistort(a) => cmd::undistort::run(a),
        Command::Hdr(a) => cmd::hdr::run(a),
        Command::Probe(a) => cmd::probe::run(a),
        Command::Register(a) => cmd::register::run(a),
        Command::Insert(a) => cmd::insert::run(a),
        Command::Track(a) => cmd::track::run(a),
        Command::Hull(a) => cmd::hull::run(a),
        Command::Stereo(a) => cmd::stereo::run(a),
        Command::Run(a) => cmd::run::run(a),
        Command::View(a) => cmd::view::run(a),
        Command::Farm(a) => cmd::farm::run(a),
        Command::Studio(a) => cmd::studio::run(a),
    };
    if let Err(e) = result {
        // A run stopped by Ctrl-C says what it kept and exits 130, as a shell expects.
        let cancelled =
            e.chain().any(|c| c.downcast_ref::<inlay_pipeline::Error>().is_some_and(|p| p.is_cancelled()));
        if cancelled {
            eprintln!("{e:#}");
            std::process::exit(util::EXIT_INTERRUPTED);
        }
        util::report_error(&e);
        std::process::exit(2);
    }
}
