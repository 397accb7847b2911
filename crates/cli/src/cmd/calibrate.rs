//! `inlay calibrate`: camera intrinsics, distortion and the reference view's pose from
//! chessboard photos.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Result;
use inlay_calibrate::{Calibration, CalibrationFlags};
use inlay_pipeline::calibrate::CalibrateSettings;

/// Calibrate the camera from photos of a printed chessboard.
///
/// Detects the board's inner corners in every image (sub-pixel), initialises with Zhang's
/// closed form and refines intrinsics, distortion [k1 k2 p1 p2 k3] and every view's pose by
/// Levenberg–Marquardt. Images without a board are listed with the reason and skipped; views
/// whose error is an outlier are left out of the fit. A board that leaves the frame or is
/// partly hidden still counts, for the intrinsics and distortion only, when at least 9 of its
/// corners spanning 3 rows and 3 columns are visible; the reference view must show the whole
/// board. The world frame is the board of the
/// reference view: origin at its first inner corner, X along the rows, Z out of the board
/// towards the camera (so the table is Z = 0). The output is a scene `camera` with `rms_px`,
/// `std` and per-view results added.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Chessboard photos (all from the same camera and zoom).
    #[arg(required = true)]
    pub images: Vec<PathBuf>,
    /// Inner corners per row and per column, e.g. 9x6.
    #[arg(long)]
    pub board: String,
    /// Side of one square in metres.
    #[arg(long)]
    pub square: f64,
    /// Output camera (a `.json`).
    #[arg(long)]
    pub out: PathBuf,
    /// The reference view (board lying on the table, seen from the background's viewpoint);
    /// default: the last image.
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// Keep k3 = 0.
    #[arg(long)]
    pub fix_k3: bool,
    /// Keep the tangential terms p1 = p2 = 0.
    #[arg(long)]
    pub zero_tangent: bool,
    /// Keep fx = fy.
    #[arg(long)]
    pub fix_aspect: bool,
    /// Write one PNG per image here: detected corners (green), reprojected corners (magenta)
    /// and, on the reference view, the world axes X, Y, Z (red, green, blue; 3 squares long).
    #[arg(long)]
    pub overlay: Option<PathBuf>,
    /// Print the calibration JSON on stdout instead of the summary.
    #[arg(long)]
    pub json: bool,
}

/// Runs the subcommand.
pub fn run(args: Args) -> Result<()> {
    inlay_pipeline::check_json_name(&args.out, "--out")?;
    let board = inlay_pipeline::calibrate::parse_board(&args.board, args.square, "--board")?;
    let flags = CalibrationFlags {
        fix_k3: args.fix_k3,
        zero_tangent: args.zero_tangent,
        fix_aspect: args.fix_aspect,
        ..Default::default()
    };
    let settings = CalibrateSettings::new(args.images.clone(), board, args.reference.as_deref(), flags)?;
    inlay_pipeline::check_outputs([args.out.as_path()], args.overlay.as_deref())?;
    let start = Instant::now();
    let observer = crate::util::Terminal::new();
    let cal = inlay_pipeline::calibrate::run(&settings, &observer)?;
    drop(observer);
    let elapsed = start.elapsed().as_secs_f64();
    let mut written = inlay_pipeline::Written::default();
    written.add(&args.out, inlay_pipeline::calibrate::save(&cal, &args.out))?;
    if let Some(dir) = &args.overlay {
        written.add(dir, inlay_pipeline::calibrate::write_overlays(&cal, &args.images, dir))?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&cal)?);
    } else {
        print_summary(&cal, elapsed, &args.out);
    }
    Ok(())
}

fn print_summary(cal: &Calibration, elapsed: f64, out: &Path) {
    let k = &cal.camera.k;
    let s = &cal.std;
    let pm = |v: Option<f64>| v.map(|v| format!(" ± {v:.3}")).unwrap_or_else(|| " (fixed)".into());
    println!("views:");
    for (i, v) in cal.views.iter().enumerate() {
        let state = match (v.found, v.used) {
            (_, true) => format!(
                "used      rms {:.3} px{}{}",
                v.rms_px.unwrap_or(f64::NAN),
                if v.partial {
                    format!(
                        "  partial: {} of {} corners (intrinsics only)",
                        v.corners_used.unwrap_or(0),
                        cal.board.cols * cal.board.rows
                    )
                } else {
                    String::new()
                },
                v.note.as_deref().map(|n| format!("  ({n})")).unwrap_or_default()
            ),
            (true, false) => format!("left out  {}", v.reason.as_deref().unwrap_or("")),
            (false, _) => format!("no board  {}", v.reason.as_deref().unwrap_or("")),
        };
        let mark = if i == cal.reference { " (reference)" } else { "" };
        println!("  {}{mark}: {state}", v.image);
    }
    println!("image  {}x{}", cal.camera.width, cal.camera.height);
    println!("fx {:.3}{}  fy {:.3}{}", k[0][0], pm(s.fx), k[1][1], pm(s.fy));
    println!("cx {:.3}{}  cy {:.3}{}", k[0][2], pm(s.cx), k[1][2], pm(s.cy));
    let d = cal.camera.dist.0;
    println!("dist k1 {:.5} k2 {:.5} p1 {:.6} p2 {:.6} k3 {:.5}", d[0], d[1], d[2], d[3], d[4]);
    let used = cal.views.iter().filter(|v| v.used).count();
    println!("rms {:.4} px over {used} views ({elapsed:.2} s) -> {}", cal.rms_px, out.display());
}
