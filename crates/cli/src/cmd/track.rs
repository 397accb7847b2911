//! `inlay track`: the camera of every frame from the chessboard in its plate → a camera path.

use std::path::PathBuf;

use anyhow::Result;

/// Track the camera through plates that show a chessboard: per frame, the board's inner
/// corners are detected, the pose is solved by PnP with the calibrated intrinsics (a
/// homography initialisation, then Levenberg–Marquardt on the reprojection error with the
/// lens distortion), and the poses are written as a camera-path file (one key frame per
/// tracked frame; `sequence.cameras.path` in a scene reads it).
///
/// The board's frame is the world frame (`inlay calibrate`'s convention: origin at the first
/// inner corner, X along a row, Z out of the board). Frame numbers come from the last number
/// in each plate's file name (`frame_0007.png` → 7), or count from `--first-frame` in the
/// order given. Frames where no board is found are listed with the reason; the camera path
/// interpolates them from the neighbouring key frames (linear centre, slerped rotation), and
/// the report says so. Per-frame reprojection RMS and jitter (deviation from a local smooth
/// fit) are printed and written to `--report`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The plates (images), one per frame; or one video file (read through `ffmpeg`; its first
    /// frame is `--first-frame`, default 1).
    #[arg(required = true)]
    pub plates: Vec<PathBuf>,
    /// The calibrated camera (`inlay calibrate`'s camera.json): intrinsics and distortion.
    #[arg(long)]
    pub camera: PathBuf,
    /// Inner corners of the board, COLSxROWS (e.g. 9x6).
    #[arg(long)]
    pub board: String,
    /// Side of a board square, metres.
    #[arg(long)]
    pub square: f64,
    /// The camera-path JSON to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Also write the per-frame report (reprojection error, jitter, missing frames) here.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Number the plates from this frame in the order given, instead of by their file names.
    #[arg(long)]
    pub first_frame: Option<u32>,
    /// Print the report JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Runs `inlay track`.
pub fn run(a: Args) -> Result<()> {
    let board = inlay_pipeline::calibrate::parse_board(&a.board, a.square, "--board")?;
    let camera = inlay_io::read_camera(&a.camera)?;
    let settings = inlay_pipeline::track::TrackSettings {
        plates: a.plates.clone(),
        camera_path: a.camera.clone(),
        camera,
        board,
        first_frame: a.first_frame,
    };
    inlay_pipeline::check_json_name(&a.out, "--out")?;
    if let Some(r) = &a.report {
        inlay_pipeline::check_json_name(r, "--report")?;
    }
    inlay_pipeline::check_outputs([a.out.as_path()].into_iter().chain(a.report.as_deref()), None)?;
    let observer = crate::util::Terminal::new();
    let made = inlay_pipeline::track::track(&settings, &observer)?;
    drop(observer);
    let report = &made.report;
    let mut written = inlay_pipeline::Written::default();
    written.add(&a.out, made.path.write(&a.out).map_err(Into::into))?;
    for line in inlay_pipeline::track::report_lines(report) {
        eprintln!("{line}");
    }
    if let Some(r) = &a.report {
        written.add(r, inlay_pipeline::write_json(r, report))?;
    }
    if a.json {
        println!("{}", serde_json::to_string(report)?);
    }
    eprintln!(
        "wrote {}{}",
        a.out.display(),
        a.report.as_ref().map(|r| format!(" and {}", r.display())).unwrap_or_default()
    );
    if !report.missing.is_empty() {
        eprintln!(
            "note: {} frame(s) without a board ({:?}): the camera path interpolates them from the neighbouring \
             tracked frames",
            report.missing.len(),
            report.missing
        );
    }
    Ok(())
}
