//! `inlay stereo`: depth and a point cloud from two calibrated photos.

use std::path::PathBuf;

use anyhow::{bail, Result};
use inlay_pipeline::stereo::{PoseSource, StereoSettings};

/// Depth and a point cloud with normals from two calibrated photos of the scene.
///
/// Both photos are rectified (Fusiello et al. 2000: both cameras turned to one orientation
/// with the baseline along x, one shared K, lens distortion removed, one bilinear remap each),
/// matched densely by semi-global matching (Hirschmüller 2008: 9x7 census costs, 8 paths, P2
/// lowered across intensity edges, left-right check, sub-pixel parabola, speckle filter), and
/// turned into depth (Z = f·B/d along the left rectified camera's z), a confidence per pixel
/// (uniqueness of the cost minimum times left-right agreement) and a point cloud with normals
/// (plane fits on the depth map, facing the camera) in the world frame.
///
/// Each view's pose comes from a camera JSON (`--poses LEFT.json,RIGHT.json`, e.g. two frames
/// of `inlay track` or a scene camera; only R and t are read, the intrinsics are
/// `--camera`'s) or from the chessboard in each photo (`--board COLSxROWS --square M`; the
/// world frame is then the board's: origin at its first inner corner, Z = 0 on the board).
/// RIGHT must be to the right of LEFT (the baseline along the left camera's +x).
///
/// Writes into `--out`: points.ply (binary: x y z nx ny nz red green blue, metres),
/// depth.exr (layers depth.Z in metres and confidence.Y in [0, 1]; 0 where there is no
/// depth, as EXR outputs hold finite values only) with depth.png beside it, disparity.png
/// (far dark blue → blue → green → yellow → red near over the 2nd–98th percentile, black =
/// no depth; the legend strip gives the disparities and depths), rectified_left.png and
/// rectified_right.png (green and magenta lines every 40 rows: a point lies on the same row
/// in both), rectified/left.png and rectified/right.png (the same pair without lines, for
/// other matchers), and stereo.json (rectified cameras, baseline, coverage, timings).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The reference photo (the depth map's view).
    pub left: PathBuf,
    /// The second photo, taken to the right of the first.
    pub right: PathBuf,
    /// The calibrated camera (`inlay calibrate`'s camera.json): intrinsics and distortion.
    #[arg(long)]
    pub camera: PathBuf,
    /// The two views' poses as camera JSONs, LEFT.json,RIGHT.json.
    #[arg(long, value_delimiter = ',', num_args = 1, conflicts_with_all = ["board", "square"])]
    pub poses: Option<Vec<PathBuf>>,
    /// Inner corners of the chessboard seen in both photos, COLSxROWS (e.g. 9x6).
    #[arg(long, requires = "square")]
    pub board: Option<String>,
    /// Side of a board square, metres.
    #[arg(long, requires = "board")]
    pub square: Option<f64>,
    /// The output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Disparities searched (0 .. N pixels; a multiple of 8). A point at depth Z has
    /// disparity f·B/Z.
    #[arg(long, default_value_t = 128)]
    pub disparities: usize,
    /// Print the report JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Runs `inlay stereo`.
pub fn run(a: Args) -> Result<()> {
    let poses = match (&a.poses, &a.board, a.square) {
        (Some(p), None, None) => match p.as_slice() {
            [l, r] => PoseSource::Files([l.clone(), r.clone()]),
            _ => bail!("--poses takes two camera files, LEFT.json,RIGHT.json ({} given)", p.len()),
        },
        (None, Some(b), Some(sq)) => {
            PoseSource::Board(inlay_pipeline::calibrate::parse_board(b, sq, "--board")?)
        }
        _ => bail!("give the views' poses: --poses LEFT.json,RIGHT.json or --board COLSxROWS --square M"),
    };
    let camera = inlay_io::read_camera(&a.camera)?;
    let settings = StereoSettings::new(
        a.left.clone(),
        a.right.clone(),
        a.camera.clone(),
        camera,
        poses,
        a.out.clone(),
        a.disparities,
    )?;
    let observer = crate::util::Terminal::new();
    let (report, _) = inlay_pipeline::stereo::run(&settings, &observer)?;
    drop(observer);
    for line in inlay_pipeline::stereo::report_lines(&report) {
        eprintln!("{line}");
    }
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
    }
    eprintln!("wrote {}", a.out.display());
    Ok(())
}
