//! `inlay track`: per-frame camera poses from the chessboard seen in each plate, written as the
//! camera-path file a scene's `sequence.cameras.path` reads; and the board tracking that
//! `inlay insert --frames` uses for `sequence.cameras.board`.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::{bail, Context, Result};
use inlay_camera_path::{path_report, solve_pnp, CameraPath, FramePose, Intrinsics, PathReport, PnpSolution};
use inlay_core::{Image, PinholeCamera, Rgb};
use inlay_scene::sequence::Chessboard;
use rayon::prelude::*;
use serde::Serialize;

/// The plate as 8-bit sRGB-encoded luminance (what the chessboard detector reads).
pub fn luma8(img: &Image<Rgb>) -> Image<u8> {
    img.map(|c| inlay_core::color::linear_to_srgb8(inlay_core::color::luminance(*c)))
}

/// The board's pose in one plate: detection, then PnP; the error says why it failed.
pub fn board_pose(
    plate: &Image<Rgb>,
    board: Chessboard,
    intrinsics: &Intrinsics,
) -> Result<PnpSolution, String> {
    let size = inlay_calibrate::BoardSize { cols: board.cols, rows: board.rows };
    let corners = inlay_calibrate::detect_chessboard(&luma8(plate), size).map_err(|e| e.to_string())?;
    let world = inlay_calibrate::Chessboard::of(size, board.square).world_points();
    solve_pnp(&world, &corners, intrinsics).map_err(|e| format!("pose: {e}"))
}

/// How one frame's camera was obtained.
#[derive(Clone, Debug, Serialize)]
pub struct TrackedFrame {
    /// Frame number.
    pub frame: u32,
    /// The plate.
    pub plate: PathBuf,
    /// `tracked`, `interpolated` (between the two neighbouring tracked frames) or `held`
    /// (beyond the first or last tracked frame: that frame's pose).
    pub status: &'static str,
    /// Why the board was not used, when it was not.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// The tracked frames the pose comes from, when not tracked itself.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub from_frames: Vec<u32>,
    /// RMS reprojection error of the board corners, pixels (tracked frames).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rms_px: Option<f64>,
    /// Largest reprojection error, pixels (tracked frames).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_px: Option<f64>,
    /// `camera_from_world` rotation (rows).
    #[serde(rename = "R")]
    pub r: [[f64; 3]; 3],
    /// `camera_from_world` translation, metres.
    pub t: [f64; 3],
    /// Camera centre in the world, metres.
    pub center: [f64; 3],
}

impl TrackedFrame {
    /// A frame's entry: `tracked` with a solution, else `interpolated` (callers adjust).
    pub fn new(frame: u32, plate: PathBuf, camera: &PinholeCamera, solution: Option<&PnpSolution>) -> Self {
        Self {
            frame,
            plate,
            status: if solution.is_some() { "tracked" } else { "interpolated" },
            reason: None,
            from_frames: Vec::new(),
            rms_px: solution.map(|s| s.rms_px),
            max_px: solution.map(|s| s.max_px),
            r: camera.r,
            t: camera.t,
            center: camera.center_world().to_array(),
        }
    }
}

/// The per-frame report of a tracked sequence.
#[derive(Clone, Debug, Serialize)]
pub struct TrackReport {
    /// Every frame, sorted.
    pub frames: Vec<TrackedFrame>,
    /// Frames with a board.
    pub tracked: usize,
    /// Frames without one (interpolated or held).
    pub missing: Vec<u32>,
    /// Reprojection and jitter statistics over the tracked frames.
    pub path: PathReport,
}

/// Loads a frame's plate: (name for messages, linear image).
type PlateLoader<'a> = dyn Fn(u32) -> Result<(PathBuf, Image<Rgb>)> + 'a;

/// Per-frame board poses of a sequence, solved on demand and cached. A frame without a board
/// takes its pose from the nearest tracked frames before and after it within `span` (linear
/// centre, slerped rotation), so a frame's pose is the same whichever other frames are asked for.
pub struct BoardTracker<'a> {
    board: Chessboard,
    intrinsics: Intrinsics,
    span: (u32, u32),
    plate: Box<PlateLoader<'a>>,
    solved: HashMap<u32, std::result::Result<PnpSolution, String>>,
}

impl<'a> BoardTracker<'a> {
    /// A tracker over frames `span` (inclusive) whose plates `plate` loads.
    pub fn new(
        board: Chessboard,
        intrinsics: Intrinsics,
        span: (u32, u32),
        plate: impl Fn(u32) -> Result<(PathBuf, Image<Rgb>)> + 'a,
    ) -> Self {
        Self { board, intrinsics, span, plate: Box::new(plate), solved: HashMap::new() }
    }

    /// The frames the tracker may look at (inclusive).
    pub fn span(&self) -> (u32, u32) {
        self.span
    }

    /// The board pose of `frame` alone (cached); `Err` is the reason there is none. Failing to
    /// read the plate is an error.
    pub fn solve(&mut self, frame: u32) -> Result<std::result::Result<PnpSolution, String>> {
        if let Some(s) = self.solved.get(&frame) {
            return Ok(s.clone());
        }
        let (path, img) = (self.plate)(frame)?;
        if (img.width, img.height) != (self.intrinsics.width as usize, self.intrinsics.height as usize) {
            bail!(
                "{}: the plate is {}x{} but the camera is {}x{}",
                path.display(),
                img.width,
                img.height,
                self.intrinsics.width,
                self.intrinsics.height
            );
        }
        let s = board_pose(&img, self.board, &self.intrinsics);
        self.solved.insert(frame, s.clone());
        Ok(s)
    }

    /// The nearest tracked frame from `frame` (exclusive) in direction `dir` within the span.
    fn nearest(&mut self, frame: u32, dir: i64) -> Result<Option<(u32, PnpSolution)>> {
        let mut f = frame as i64 + dir;
        while f >= self.span.0 as i64 && f <= self.span.1 as i64 {
            if let Ok(s) = self.solve(f as u32)? {
                return Ok(Some((f as u32, s)));
            }
            f += dir;
        }
        Ok(None)
    }

    /// The camera of `frame` and how it was obtained.
    pub fn camera(&mut self, frame: u32, plate: PathBuf) -> Result<(PinholeCamera, TrackedFrame)> {
        let reason = match self.solve(frame)? {
            Ok(s) => {
                let cam = self.intrinsics.camera(s.r, s.t);
                let tf = TrackedFrame::new(frame, plate, &cam, Some(&s));
                return Ok((cam, tf));
            }
            Err(reason) => reason,
        };
        let before = self.nearest(frame, -1)?;
        let after = self.nearest(frame, 1)?;
        let keys: Vec<(i64, PnpSolution)> =
            before.iter().chain(after.iter()).map(|(f, s)| (*f as i64, s.clone())).collect();
        if keys.is_empty() {
            bail!(
                "{}: frame {frame}: no chessboard ({reason}), and no other frame of {}-{} shows one to interpolate from",
                plate.display(),
                self.span.0,
                self.span.1
            );
        }
        let path = CameraPath::from_solutions(self.intrinsics.clone(), &keys)?;
        let cam = path.camera_at(frame as f64);
        let mut tf = TrackedFrame::new(frame, plate, &cam, None);
        tf.status = if keys.len() == 2 { "interpolated" } else { "held" };
        tf.reason = Some(reason);
        tf.from_frames = keys.iter().map(|(f, _)| *f as u32).collect();
        Ok((cam, tf))
    }

    /// The board pose of `frame` as a [`FramePose`] (tracked frames only).
    pub fn frame_pose(&self, frame: u32) -> Option<FramePose> {
        match self.solved.get(&frame) {
            Some(Ok(s)) => Some(FramePose::from_solution(frame as i64, s)),
            _ => None,
        }
    }
}

/// The last run of digits in a file name's stem (`frame_0007.png` → 7).
pub fn frame_number_in_name(path: &Path) -> Option<u32> {
    let stem = path.file_stem()?.to_string_lossy().into_owned();
    let end = stem.rfind(|c: char| c.is_ascii_digit())? + 1;
    let start = stem[..end].rfind(|c: char| !c.is_ascii_digit()).map(|i| i + 1).unwrap_or(0);
    stem[start..end].parse().ok()
}

fn fmt_opt(v: Option<f64>, scale: f64, digits: usize) -> String {
    v.map(|v| format!("{:.digits$}", v * scale)).unwrap_or_else(|| "-".into())
}

/// The report as lines for a person: one per frame, then the summary.
pub fn report_lines(report: &TrackReport) -> Vec<String> {
    let mut lines = vec!["frame  status        rms px  max px  jitter mm  jitter deg".to_string()];
    let jitter: HashMap<i64, &inlay_camera_path::FrameReport> =
        report.path.frames.iter().map(|f| (f.frame, f)).collect();
    for f in &report.frames {
        let j = jitter.get(&(f.frame as i64));
        lines.push(format!(
            "{:5}  {:12}  {:>6}  {:>6}  {:>9}  {:>10}{}",
            f.frame,
            f.status,
            fmt_opt(f.rms_px, 1.0, 3),
            fmt_opt(f.max_px, 1.0, 3),
            fmt_opt(j.and_then(|j| j.jitter_translation_m), 1e3, 3),
            fmt_opt(j.and_then(|j| j.jitter_rotation_deg), 1.0, 4),
            match (&f.reason, f.from_frames.as_slice()) {
                (Some(r), [a, b]) => format!("  ({r}; interpolated from frames {a} and {b})"),
                (Some(r), [a]) => format!("  ({r}; held from frame {a})"),
                (Some(r), _) => format!("  ({r})"),
                _ => String::new(),
            }
        ));
    }
    lines.push(format!(
        "tracked {} of {} frames: reprojection RMS {} px, jitter RMS {} mm / {} deg (max {} mm / {} deg)",
        report.tracked,
        report.frames.len(),
        fmt_opt(report.path.rms_px, 1.0, 3),
        fmt_opt(report.path.rms_jitter_translation_m, 1e3, 3),
        fmt_opt(report.path.rms_jitter_rotation_deg, 1.0, 4),
        fmt_opt(report.path.max_jitter_translation_m, 1e3, 3),
        fmt_opt(report.path.max_jitter_rotation_deg, 1.0, 4),
    ));
    lines
}

/// What `track` needs.
#[derive(Clone, Debug)]
pub struct TrackSettings {
    /// The plates, one per frame, or one video file.
    pub plates: Vec<PathBuf>,
    /// The calibrated camera file (for messages).
    pub camera_path: PathBuf,
    /// The calibrated camera: intrinsics and distortion.
    pub camera: PinholeCamera,
    /// The board.
    pub board: inlay_calibrate::Chessboard,
    /// Number the plates from this frame in the order given (None: from their file names).
    pub first_frame: Option<u32>,
}

/// The tracked camera path and its per-frame report.
pub struct TrackOutput {
    /// One key frame per tracked frame.
    pub path: CameraPath,
    /// Per-frame reprojection, jitter, missing frames.
    pub report: TrackReport,
}

/// The camera of every plate from the chessboard in it (detection and PnP per frame), frames
/// without a board interpolated from their neighbours.
pub fn track(s: &TrackSettings, observer: &dyn crate::Observer) -> Result<TrackOutput> {
    let size = s.board.size();
    let board = s.board;
    let camera = &s.camera;
    let intrinsics = Intrinsics::of(camera);
    let a = s.clone();
    // A video: its frames as images (kept while `_video` lives).
    let mut a = a;
    let mut _video = None;
    let mut names: Option<Vec<PathBuf>> = None;
    if let [v] = a.plates.as_slice() {
        if inlay_scene::sequence::is_video(v) {
            let first = a.first_frame.unwrap_or(1);
            let frames = crate::video::VideoFrames::open(v, first)?;
            let all = frames.all()?;
            names = Some(all.iter().map(|(f, _)| PathBuf::from(format!("{}#{f}", v.display()))).collect());
            a.plates = all.into_iter().map(|(_, p)| p).collect();
            a.first_frame = Some(first);
            _video = Some(frames);
        }
    }
    let names = names.unwrap_or_else(|| a.plates.clone());
    // Frame numbers.
    let frames: Vec<u32> = match a.first_frame {
        Some(f0) => (0..a.plates.len() as u32).map(|i| f0 + i).collect(),
        None => a
            .plates
            .iter()
            .map(|p| {
                frame_number_in_name(p).with_context(|| {
                    format!("{}: no frame number in the file name (give --first-frame N)", p.display())
                })
            })
            .collect::<Result<_>>()?,
    };
    let mut seen = HashMap::new();
    for (f, p) in frames.iter().zip(&a.plates) {
        if let Some(q) = seen.insert(*f, p) {
            bail!("{} and {} are both frame {f}", q.display(), p.display());
        }
    }
    let by_frame: HashMap<u32, &PathBuf> = frames.iter().copied().zip(&names).collect();
    // Detection and PnP in parallel; then the tracker only interpolates.
    let solved: Vec<(u32, std::result::Result<PnpSolution, String>)> = frames
        .par_iter()
        .zip(a.plates.par_iter().zip(&names))
        .map(|(f, (p, name))| {
            let img =
                inlay_io::read_rgb(p).with_context(|| format!("reading the plate {}", name.display()))?;
            if (img.width, img.height) != (camera.width as usize, camera.height as usize) {
                bail!(
                    "{}: the plate is {}x{} but the camera {} is {}x{}",
                    name.display(),
                    img.width,
                    img.height,
                    a.camera_path.display(),
                    camera.width,
                    camera.height
                );
            }
            Ok((*f, board_pose(&img, board, &intrinsics)))
        })
        .collect::<Result<_>>()?;
    let (lo, hi) = (*frames.iter().min().unwrap_or(&0), *frames.iter().max().unwrap_or(&0));
    let cache: HashMap<u32, std::result::Result<PnpSolution, String>> = solved.iter().cloned().collect();
    let mut tracker = BoardTracker::new(board, intrinsics.clone(), (lo, hi), |f| {
        bail!("frame {f} is not among the plates")
    });
    tracker.solved = cache;
    // Frames inside the span that were not given at all count as missing too.
    for f in lo..=hi {
        tracker.solved.entry(f).or_insert_with(|| Err("no plate given for this frame".to_string()));
    }
    let mut sorted = frames.clone();
    sorted.sort_unstable();
    let keys: Vec<(i64, PnpSolution)> = sorted
        .iter()
        .filter_map(|f| match &tracker.solved[f] {
            Ok(s) => Some((*f as i64, s.clone())),
            Err(_) => None,
        })
        .collect();
    if keys.is_empty() {
        let reasons: Vec<String> = sorted
            .iter()
            .take(3)
            .filter_map(|f| {
                tracker.solved[f].as_ref().err().map(|r| format!("{}: {r}", by_frame[f].display()))
            })
            .collect();
        bail!("no plate shows the {} board: {}", size, reasons.join("; "));
    }
    let mut report_frames = Vec::new();
    for f in &sorted {
        let (_, tf) = tracker.camera(*f, by_frame[f].to_path_buf())?;
        report_frames.push(tf);
    }
    let poses: Vec<FramePose> = sorted.iter().filter_map(|f| tracker.frame_pose(*f)).collect();
    let report = TrackReport {
        tracked: keys.len(),
        missing: report_frames.iter().filter(|f| f.status != "tracked").map(|f| f.frame).collect(),
        path: path_report(&poses),
        frames: report_frames,
    };
    let path = CameraPath::from_solutions(intrinsics, &keys)?;
    observer.progress("track", sorted.len(), sorted.len());
    Ok(TrackOutput { path, report })
}
