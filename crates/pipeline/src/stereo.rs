//! `inlay stereo`: two calibrated photos → a rectified pair, a dense disparity map, depth with
//! a confidence, and a world-frame point cloud with normals ([`inlay_stereo`]).
//!
//! Each view's pose comes from a camera file (`--poses`) or from the chessboard seen in the
//! photo (`--board`, detection and PnP as `inlay track` does; the world frame is the board's:
//! origin at its first inner corner, Z = 0 on the board).

use std::path::{Path, PathBuf};

use inlay_camera_path::Intrinsics;
use inlay_core::{Image, PinholeCamera};
use inlay_stereo::{colormap, Reconstruction, SgmParams};
use serde::Serialize;

use crate::{bail, Context, Observer, Result};

/// Rows between the lines drawn on the rectified pictures.
pub const ROW_LINE_SPACING: usize = 40;

/// Where the two views' poses come from.
#[derive(Clone, Debug)]
pub enum PoseSource {
    /// Camera files (`camera_from_world` `R`, `t`; their intrinsics are not used).
    Files([PathBuf; 2]),
    /// The chessboard seen in each photo.
    Board(inlay_calibrate::Chessboard),
}

/// What the stereo stage needs, validated.
#[derive(Clone, Debug)]
pub struct StereoSettings {
    /// The reference photo (the depth map's view).
    pub left: PathBuf,
    /// The second photo, to the right of the first.
    pub right: PathBuf,
    /// The calibrated camera file (for messages).
    pub camera_path: PathBuf,
    /// Intrinsics and distortion of both photos.
    pub camera: PinholeCamera,
    /// The poses.
    pub poses: PoseSource,
    /// The output folder.
    pub out: PathBuf,
    /// Matching parameters.
    pub params: SgmParams,
}

impl StereoSettings {
    /// Checks the settings: `disparities` a multiple of 8 in range, the two photos different
    /// files.
    pub fn new(
        left: PathBuf,
        right: PathBuf,
        camera_path: PathBuf,
        camera: PinholeCamera,
        poses: PoseSource,
        out: PathBuf,
        disparities: usize,
    ) -> Result<Self> {
        if !(inlay_stereo::MIN_DISPARITIES..=inlay_stereo::MAX_DISPARITIES).contains(&disparities)
            || !disparities.is_multiple_of(8)
        {
            bail!(
                "--disparities {disparities}: must be a multiple of 8 from {} to {}",
                inlay_stereo::MIN_DISPARITIES,
                inlay_stereo::MAX_DISPARITIES
            );
        }
        let same = left == right
            || std::fs::canonicalize(&left)
                .ok()
                .zip(std::fs::canonicalize(&right).ok())
                .is_some_and(|(a, b)| a == b);
        if same {
            bail!(
                "{} is given as both views: stereo needs two photos from two viewpoints (zero baseline)",
                left.display()
            );
        }
        let params = SgmParams { disparities, ..SgmParams::default() };
        Ok(Self { left, right, camera_path, camera, poses, out, params })
    }

    /// The files the stage writes, in `out`.
    pub fn outputs(&self) -> StereoOutputs {
        StereoOutputs::in_dir(&self.out)
    }
}

/// The stage's output files.
#[derive(Clone, Debug, Serialize)]
pub struct StereoOutputs {
    /// The point cloud (binary PLY: x y z nx ny nz red green blue, world frame, metres).
    pub points: PathBuf,
    /// Depth (layer `depth`, channel Z, metres along the left rectified camera's z; 0 where
    /// invalid) and `confidence` (0 where invalid); its picture `depth.png` beside it.
    pub depth: PathBuf,
    /// The depth picture.
    pub depth_picture: PathBuf,
    /// The coloured disparity map with its legend.
    pub disparity: PathBuf,
    /// The rectified left photo with row lines.
    pub rectified_left: PathBuf,
    /// The rectified right photo with row lines.
    pub rectified_right: PathBuf,
    /// The rectified pair without lines (for other matchers).
    pub pair_left: PathBuf,
    /// The rectified right photo without lines.
    pub pair_right: PathBuf,
    /// The report (rectified cameras, baseline, coverage, timings).
    pub report: PathBuf,
}

impl StereoOutputs {
    /// The outputs in `dir`.
    pub fn in_dir(dir: &Path) -> Self {
        Self {
            points: dir.join("points.ply"),
            depth: dir.join("depth.exr"),
            depth_picture: dir.join("depth.png"),
            disparity: dir.join("disparity.png"),
            rectified_left: dir.join("rectified_left.png"),
            rectified_right: dir.join("rectified_right.png"),
            pair_left: dir.join("rectified").join("left.png"),
            pair_right: dir.join("rectified").join("right.png"),
            report: dir.join("stereo.json"),
        }
    }

    fn files(&self) -> [&Path; 8] {
        [
            &self.points,
            &self.depth,
            &self.disparity,
            &self.rectified_left,
            &self.rectified_right,
            &self.pair_left,
            &self.pair_right,
            &self.report,
        ]
    }
}

/// One view's pose and how it was found.
#[derive(Clone, Debug, Serialize)]
pub struct ViewPose {
    /// The photo.
    pub image: PathBuf,
    /// The camera (intrinsics of the camera file, this view's pose).
    pub camera: PinholeCamera,
    /// `file` or `board`.
    pub source: &'static str,
    /// RMS reprojection error of the board corners, pixels (board poses).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub board_rms_px: Option<f64>,
}

/// What the stage found, written as `stereo.json`.
#[derive(Clone, Debug, Serialize)]
pub struct StereoReport {
    /// The two views.
    pub views: [ViewPose; 2],
    /// The rectification (shared focal length and principal point, rotation, centres,
    /// baseline).
    pub rectification: inlay_stereo::Rectification,
    /// The left rectified camera: the frame of `depth.exr` and of the disparities.
    pub left_rectified_camera: PinholeCamera,
    /// The right rectified camera.
    pub right_rectified_camera: PinholeCamera,
    /// Matching parameters.
    pub params: SgmParams,
    /// Share of the left view's textured pixels with a depth.
    pub coverage: f64,
    /// Points in `points.ply`.
    pub points: usize,
    /// The 2nd and 98th percentiles of the disparities (the colour map's range), pixels.
    pub disparity_range_px: [f32; 2],
    /// The depths of that range, metres (far, near).
    pub depth_range_m: [f64; 2],
    /// Median confidence of the valid pixels.
    pub median_confidence: f32,
    /// Pixels removed by each filter.
    pub rejected: inlay_stereo::Rejected,
    /// Stage timings.
    pub timings: inlay_stereo::Timings,
    /// Matching step timings.
    pub matching_timings: inlay_stereo::MatchTimings,
    /// The files written.
    pub outputs: StereoOutputs,
}

/// A view's pose from its camera file or its chessboard.
fn view_pose(s: &StereoSettings, image: &Path, k: usize, photo: &Image<inlay_core::Rgb>) -> Result<ViewPose> {
    let intrinsics = Intrinsics::of(&s.camera);
    match &s.poses {
        PoseSource::Files(files) => {
            let c = inlay_io::read_camera(&files[k]).context(format!("--poses {}", files[k].display()))?;
            Ok(ViewPose {
                image: image.to_path_buf(),
                camera: intrinsics.camera(c.camera_from_world_rotation(), c.camera_from_world_translation()),
                source: "file",
                board_rms_px: None,
            })
        }
        PoseSource::Board(board) => {
            let pose = crate::track::board_pose(photo, *board, &intrinsics).map_err(|e| {
                crate::invalid!("{}: no pose from the {} board: {e}", image.display(), board.size())
            })?;
            Ok(ViewPose {
                image: image.to_path_buf(),
                camera: intrinsics.camera(pose.r, pose.t),
                source: "board",
                board_rms_px: Some(pose.rms_px),
            })
        }
    }
}

/// Runs the stage: reads the photos, finds the poses, reconstructs, writes every output.
pub fn run(s: &StereoSettings, observer: &dyn Observer) -> Result<(StereoReport, Reconstruction)> {
    let outs = s.outputs();
    crate::check_outputs(outs.files(), [s.out.as_path()])?;
    let (a, b) = rayon::join(|| inlay_io::read_rgb(&s.left), || inlay_io::read_rgb(&s.right));
    let left = a.with_context(|| format!("reading {}", s.left.display()))?;
    let right = b.with_context(|| format!("reading {}", s.right.display()))?;
    let cam = &s.camera;
    if (left.width, left.height) != (right.width, right.height) {
        bail!(
            "the views differ in size: {} is {}x{}, {} is {}x{}",
            s.left.display(),
            left.width,
            left.height,
            s.right.display(),
            right.width,
            right.height
        );
    }
    for (p, img) in [(&s.left, &left), (&s.right, &right)] {
        if (img.width, img.height) != (cam.width as usize, cam.height as usize) {
            bail!(
                "{}: the photo is {}x{} but the camera {} is {}x{}",
                p.display(),
                img.width,
                img.height,
                s.camera_path.display(),
                cam.width,
                cam.height
            );
        }
    }
    observer.progress("stereo: poses", 0, 3);
    let lp = view_pose(s, &s.left, 0, &left)?;
    let rp = view_pose(s, &s.right, 1, &right)?;
    crate::check_cancel(observer, || "stereo stopped before matching; nothing written".to_string())?;
    observer.progress("stereo: matching", 1, 3);
    let rec = inlay_stereo::reconstruct(&left, &right, &lp.camera, &rp.camera, &s.params)
        .map_err(|e| crate::invalid!("stereo: {e}"))?;
    observer.progress("stereo: writing", 2, 3);
    let report = write(s, &rec, [lp, rp])?;
    observer.progress("stereo", 3, 3);
    Ok((report, rec))
}

/// Writes the outputs of a reconstruction and returns the report.
fn write(s: &StereoSettings, rec: &Reconstruction, views: [ViewPose; 2]) -> Result<StereoReport> {
    let outs = s.outputs();
    let (w, h) = (rec.rect.width, rec.rect.height);
    let fb = rec.rect.focal_px * rec.rect.baseline_m;
    let mut written = crate::Written::default();
    written.add(&outs.points, inlay_stereo::write_ply(&outs.points, &rec.points).map_err(Into::into))?;
    // Depth and confidence; inlay's EXR writers refuse non-finite values, so invalid is 0.
    let depth: Vec<f32> = rec.depth.iter().map(|z| if z.is_finite() { *z } else { 0.0 }).collect();
    let layers = [
        inlay_io::Layer {
            name: "depth".into(),
            channels: vec!["Z".into()],
            width: w,
            height: h,
            data: depth,
        },
        inlay_io::Layer::scalar(
            "confidence",
            &Image { width: w, height: h, data: rec.disparity.confidence.clone() },
        ),
    ];
    written.add(&outs.depth, inlay_io::exr_io::write_exr_layers(&outs.depth, &layers).map_err(Into::into))?;
    let preview =
        crate::preview::write_layers_beside(&outs.depth, &layers, inlay_composite::PreviewExposure::Auto);
    written.add(&outs.depth_picture, preview)?;
    let pic = colormap::disparity_picture(&rec.disparity.disparity, w, h, fb);
    written.add(&outs.disparity, inlay_io::write_rgb8(&outs.disparity, &pic).map_err(Into::into))?;
    for (path, view) in [(&outs.rectified_left, &rec.left), (&outs.rectified_right, &rec.right)] {
        let img = inlay_stereo::with_row_lines(view, ROW_LINE_SPACING);
        written.add(path, inlay_io::write_rgb8(path, &img).map_err(Into::into))?;
    }
    for (path, view) in [(&outs.pair_left, &rec.left), (&outs.pair_right, &rec.right)] {
        written.add(path, inlay_io::write_rgb(path, &view.image).map_err(Into::into))?;
    }
    let (lo, hi) = colormap::disparity_range(&rec.disparity.disparity).unwrap_or((0.0, 0.0));
    let mut conf: Vec<f32> = rec
        .disparity
        .confidence
        .iter()
        .zip(&rec.disparity.disparity)
        .filter(|(_, d)| !d.is_nan())
        .map(|(c, _)| *c)
        .collect();
    conf.sort_by(f32::total_cmp);
    let report = StereoReport {
        views,
        rectification: rec.rect.clone(),
        left_rectified_camera: rec.rect.rectified_camera(inlay_stereo::View::Left),
        right_rectified_camera: rec.rect.rectified_camera(inlay_stereo::View::Right),
        params: s.params,
        coverage: rec.coverage,
        points: rec.points.len(),
        disparity_range_px: [lo, hi],
        depth_range_m: [fb / lo.max(1e-3) as f64, fb / hi.max(1e-3) as f64],
        median_confidence: conf.get(conf.len() / 2).copied().unwrap_or(0.0),
        rejected: rec.disparity.rejected,
        timings: rec.timings,
        matching_timings: rec.disparity.timings,
        outputs: outs.clone(),
    };
    written.add(&outs.report, crate::write_json(&outs.report, &report))?;
    Ok(report)
}

/// The lines `inlay stereo` prints.
pub fn report_lines(r: &StereoReport) -> Vec<String> {
    vec![
        format!(
            "rectified {}x{}, focal {:.1} px, baseline {:.4} m; disparities {:.1}-{:.1} px (depth {:.3}-{:.3} m)",
            r.rectification.width,
            r.rectification.height,
            r.rectification.focal_px,
            r.rectification.baseline_m,
            r.disparity_range_px[0],
            r.disparity_range_px[1],
            r.depth_range_m[1],
            r.depth_range_m[0]
        ),
        format!(
            "depth for {:.1} % of the left view's textured pixels, {} points, median confidence {:.2}; {:.0} ms (rectify {:.0}, match {:.0}, cloud {:.0})",
            r.coverage * 100.0,
            r.points,
            r.median_confidence,
            r.timings.rectify_ms + r.timings.matching_ms + r.timings.cloud_ms,
            r.timings.rectify_ms,
            r.timings.matching_ms,
            r.timings.cloud_ms
        ),
    ]
}
