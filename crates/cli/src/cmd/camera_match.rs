//! `inlay camera-match`: the plate's camera from a clicked rectangle or floor lines, without a
//! chessboard.

use std::path::PathBuf;

use anyhow::{bail, Result};
use inlay_pipeline::camera_match::{CameraMatchSettings, FocalSetting, Matched, Target};

/// The command's help after the flags: the two targets, the lines file, conventions, outputs.
const AFTER_HELP: &str = "\
Give one of:
  --rectangle \"x,y;x,y;x,y;x,y\" --size W,H   four corners of a real rectangle lying on the
      floor or table (a sheet of A4 is 0.297,0.210), in order round it; W is the side from
      corner 1 to corner 2, H from corner 2 to corner 3, in metres.
  --lines FILE   two pairs of lines parallel on the floor, the pairs perpendicular (tile
      joints, a rug's edges), an origin and one floor segment of known length
      (fSpy's two-vanishing-point method). FILE is JSON, unknown keys refused:
      {\"x_lines\": [[[x,y],[x,y]], [[x,y],[x,y]]], \"y_lines\": [[[x,y],[x,y]], [[x,y],[x,y]]],
       \"origin_px\": [x,y], \"scale\": {\"from_px\": [x,y], \"to_px\": [x,y], \"length_m\": 1.0}}

Pixels: the centre of the top-left pixel is (0, 0). The principal point is the image
centre, pixels square, no lens distortion (match an undistorted plate). The focal length
comes from --focal-mm/--sensor-mm, else the photo's EXIF (FocalLength with the sensor width
from FocalPlaneXResolution, else FocalLengthIn35mmFilm with the standard diagonal crop
factor), else it is solved from the points (refused, saying so, when the view is too
frontal).

World frame (as `inlay calibrate`'s): the floor is Z = 0, +Z up towards the camera, metres,
right-handed. Rectangle: corner 1 is the origin, X runs to corner 2, Y = Z × X (corners
clicked counter-clockwise on screen lie at +Y, clockwise at −Y). Lines: the origin is
`origin_px`, X runs along `x_lines` (the first line's direction from its first point to its
second), Y along `y_lines` with Z = X × Y up.

Writes the camera file of `inlay calibrate` (width, height, K, R, t, dist, rms_px, std; a
scene `camera` as it is) with a `camera_match` report: the focal length's source, the
camera position, tilt/roll/heading and `sigma` (the σ of the focal length in px, of the
rotation about the camera's x, y, z axes in degrees and of the position in metres, from
one pixel of clicking noise on every coordinate). And a picture: the plate with the floor
grid (yellow), the world axes (X red, Y green, Z blue) and the clicked points (cyan).";

/// Match the plate's camera to points clicked on it: no chessboard needed (see AFTER_HELP).
#[derive(clap::Args, Debug)]
#[command(group(clap::ArgGroup::new("target").required(true).args(["rectangle", "lines"])), after_help = AFTER_HELP)]
pub struct Args {
    /// The plate (the photo whose camera is matched).
    pub plate: PathBuf,
    /// Output camera (a `.json`).
    #[arg(long)]
    pub out: PathBuf,
    /// Four corners of a rectangle on the floor, "x,y;x,y;x,y;x,y" in pixels, in order round it.
    #[arg(long, requires = "size", allow_hyphen_values = true)]
    pub rectangle: Option<String>,
    /// The rectangle's sides W,H in metres: corner 1 → 2, then corner 2 → 3.
    #[arg(long, requires = "rectangle")]
    pub size: Option<String>,
    /// A JSON file of two pairs of floor lines, an origin and a scale segment (format below).
    #[arg(long)]
    pub lines: Option<PathBuf>,
    /// Focal length in millimetres (overrides EXIF; with --sensor-mm, or the EXIF sensor width).
    #[arg(long)]
    pub focal_mm: Option<f64>,
    /// Sensor width in millimetres, along the image's width (overrides EXIF).
    #[arg(long)]
    pub sensor_mm: Option<f64>,
    /// Solve the focal length from the points even when EXIF has it.
    #[arg(long, conflicts_with_all = ["focal_mm", "sensor_mm"])]
    pub solve_focal: bool,
    /// Floor grid spacing of the picture in metres (default: 1, 2 or 5 × 10ᵏ, at most half of
    /// the rectangle's longer side or of the scale segment).
    #[arg(long)]
    pub grid: Option<f64>,
    /// The picture (PNG); default: beside --out, `camera.json` → `camera.match.png`.
    #[arg(long)]
    pub picture: Option<PathBuf>,
    /// Print the camera JSON on stdout instead of the summary.
    #[arg(long)]
    pub json: bool,
}

/// Runs the subcommand.
pub fn run(args: Args) -> Result<()> {
    inlay_pipeline::check_json_name(&args.out, "--out")?;
    let target = match (&args.rectangle, &args.size, &args.lines) {
        (Some(r), Some(s), None) => Target::Rectangle(inlay_calibrate::camera_match::Rectangle {
            corners_px: inlay_pipeline::camera_match::parse_corners(r, "--rectangle")?,
            size_m: inlay_pipeline::camera_match::parse_size(s, "--size")?,
        }),
        (None, None, Some(l)) => Target::Lines(inlay_pipeline::camera_match::read_lines(l)?),
        _ => bail!("give either --rectangle with --size, or --lines"),
    };
    let focal = if args.solve_focal {
        FocalSetting::Solve
    } else if args.focal_mm.is_some() || args.sensor_mm.is_some() {
        FocalSetting::Lens { focal_mm: args.focal_mm, sensor_mm: args.sensor_mm }
    } else {
        FocalSetting::Auto
    };
    let settings = CameraMatchSettings::new(args.plate.clone(), target, focal, args.grid)?;
    let picture =
        args.picture.clone().unwrap_or_else(|| inlay_pipeline::camera_match::picture_path(&args.out));
    if !picture.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")) {
        bail!("--picture {}: the picture is written as PNG; name the file .png", picture.display());
    }
    inlay_pipeline::check_outputs([args.out.as_path(), picture.as_path()], None)?;
    let observer = crate::util::Terminal::new();
    let matched = inlay_pipeline::camera_match::run(&settings, &observer)?;
    drop(observer);
    let mut written = inlay_pipeline::Written::default();
    written.add(&args.out, inlay_pipeline::camera_match::save(&matched, &args.out))?;
    written.add(&picture, inlay_pipeline::camera_match::write_picture(&matched, &picture))?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&matched.file)?);
    } else {
        print_summary(&matched, &args.out, &picture);
    }
    Ok(())
}

fn print_summary(m: &Matched, out: &std::path::Path, picture: &std::path::Path) {
    let f = &m.file;
    let r = &f.camera_match;
    let s = &r.sigma;
    let fx = f.camera.k[0][0];
    let pm_f = s.focal_px.map(|v| format!(" ± {v:.1}")).unwrap_or_default();
    let mm = r
        .focal_mm
        .zip(r.sensor_width_mm)
        .map(|(fm, w)| format!(", {fm:.1} mm on a {w:.1} mm sensor"))
        .unwrap_or_default();
    println!("image  {}x{}", f.camera.width, f.camera.height);
    println!("focal  {fx:.1}{pm_f} px ({}{mm})", r.focal_source);
    let [x, y, z] = r.position_m;
    let [sx, sy, sz] = s.position_m;
    println!(
        "camera at ({x:.3}, {y:.3}, {z:.3}) m ± ({sx:.3}, {sy:.3}, {sz:.3}); height above the floor {z:.3} m"
    );
    let a = &r.attitude;
    let [rx, ry, rz] = s.rotation_deg;
    println!(
        "tilt {:.2}° down, roll {:.2}°, heading {:.2}°; rotation σ {rx:.2}° / {ry:.2}° / {rz:.2}° (camera x / y / z)",
        a.tilt_deg, a.roll_deg, a.heading_deg
    );
    println!(
        "σ from {} px of clicking; rms {:.3} px -> {}, picture {} (grid {} m)",
        s.click_px,
        f.rms_px,
        out.display(),
        picture.display(),
        m.grid_m
    );
}
