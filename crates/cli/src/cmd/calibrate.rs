//! `inlay calibrate`: camera intrinsics, distortion and the reference view's pose from
//! chessboard photos.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use inlay_calibrate::{
    calibrate, detect_chessboard, Board, BoardSize, Calibration, CalibrationFlags, ViewInput,
};
use rayon::prelude::*;

/// Calibrate the camera from photos of a printed chessboard.
///
/// Detects the board's inner corners in every image (sub-pixel), initialises with Zhang's
/// closed form and refines intrinsics, distortion [k1 k2 p1 p2 k3] and every view's pose by
/// Levenberg–Marquardt. Images without a board are listed with the reason and skipped; views
/// whose error is an outlier are left out of the fit. The world frame is the board of the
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
    /// Output camera JSON.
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

/// Parses `COLSxROWS`.
pub fn parse_board(s: &str) -> Result<BoardSize> {
    let parsed = s
        .to_ascii_lowercase()
        .split_once('x')
        .and_then(|(c, r)| Some(BoardSize { cols: c.trim().parse().ok()?, rows: r.trim().parse().ok()? }));
    match parsed {
        Some(b) if b.cols >= 3 && b.rows >= 3 => Ok(b),
        Some(_) => bail!("--board {s}: need at least 3x3 inner corners"),
        None => bail!("--board {s}: expected COLSxROWS inner corners, e.g. 9x6"),
    }
}

fn display_name(p: &Path) -> String {
    p.display().to_string()
}

/// Runs the subcommand.
pub fn run(args: Args) -> Result<()> {
    let size = parse_board(&args.board)?;
    if !(args.square > 0.0 && args.square.is_finite()) {
        bail!("--square {}: must be a positive length in metres", args.square);
    }
    let reference = match &args.reference {
        Some(r) => Some(
            args.images
                .iter()
                .position(|p| p == r || p.file_name() == r.file_name() && r.components().count() == 1)
                .with_context(|| format!("--reference {} is not one of the images", r.display()))?,
        ),
        None => Some(args.images.len() - 1),
    };
    let start = Instant::now();
    let views: Vec<ViewInput> = args
        .images
        .par_iter()
        .map(|p| match inlay_io::read_luma8(p) {
            Ok(img) => ViewInput {
                image: display_name(p),
                width: img.width,
                height: img.height,
                corners: detect_chessboard(&img, size).map_err(|e| e.to_string()),
            },
            Err(e) => ViewInput {
                image: display_name(p),
                width: 0,
                height: 0,
                corners: Err(format!("unreadable: {e}")),
            },
        })
        .collect();
    for v in &views {
        if let Err(reason) = &v.corners {
            if reason.starts_with("unreadable") {
                eprintln!("warning: {}: {reason}", v.image);
            }
        }
    }
    // A reference view that cannot be read is an error of its own, naming the file.
    if let Some(r) = reference {
        if let Err(reason) = &views[r].corners {
            if reason.starts_with("unreadable") {
                bail!("reference view {}: {reason}", views[r].image);
            }
        }
    }
    let flags = CalibrationFlags {
        fix_k3: args.fix_k3,
        zero_tangent: args.zero_tangent,
        fix_aspect: args.fix_aspect,
        ..Default::default()
    };
    let cal = calibrate(&views, Board { size, square_m: args.square }, flags, reference)?;
    let elapsed = start.elapsed().as_secs_f64();
    let json = serde_json::to_string_pretty(&cal)?;
    inlay_io::write_atomic(&args.out, |w| {
        use std::io::Write;
        w.write_all(json.as_bytes())
            .and_then(|_| w.write_all(b"\n"))
            .map_err(|e| inlay_io::IoError::new(&args.out, e))
    })?;
    if let Some(dir) = &args.overlay {
        write_overlays(&cal, &args.images, dir)?;
    }
    if args.json {
        println!("{json}");
    } else {
        print_summary(&cal, elapsed, &args.out);
    }
    Ok(())
}

fn write_overlays(cal: &Calibration, images: &[PathBuf], dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("{}: cannot create the overlay folder", dir.display()))?;
    images.par_iter().enumerate().try_for_each(|(i, p)| -> Result<()> {
        let Ok(mut img) = inlay_io::read_rgb8(p) else { return Ok(()) };
        inlay_calibrate::overlay::draw_overlay(&mut img, cal, i);
        let stem =
            p.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| format!("view{i}"));
        inlay_io::write_rgb8(&dir.join(format!("{stem}.png")), &img)?;
        Ok(())
    })
}

fn print_summary(cal: &Calibration, elapsed: f64, out: &Path) {
    let k = &cal.camera.k;
    let s = &cal.std;
    let pm = |v: Option<f64>| v.map(|v| format!(" ± {v:.3}")).unwrap_or_else(|| " (fixed)".into());
    println!("views:");
    for (i, v) in cal.views.iter().enumerate() {
        let state = match (v.found, v.used) {
            (_, true) => format!(
                "used      rms {:.3} px{}",
                v.rms_px.unwrap_or(f64::NAN),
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
