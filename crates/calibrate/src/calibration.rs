//! The calibration pipeline over many views and its serialisable artifact, [`Calibration`].
//!
//! Steps: choose the calibration image size (the most common one among views with a board);
//! Zhang's closed form (falling back to a centred principal point) and poses from the
//! homographies; Levenberg–Marquardt over everything; views whose RMS error is an outlier
//! are left out and the fit repeated; the poses of views left out are then refined with the
//! intrinsics fixed so every found view reports `R`, `t`.
//!
//! Partial views ([`ViewInput::ids`]: a board leaving the frame or partly hidden) enter every
//! step with the board points of the corners they show; their labels are relative, so they
//! constrain the intrinsics and distortion but never the world frame: the reference view must
//! show the whole board.

use glam::{DMat3, DVec2, DVec3};
use inlay_core::{Distortion, PinholeCamera};
use serde::{Deserialize, Serialize};

use crate::detect::{BoardCorners, DetectError, MIN_PARTIAL_CORNERS};
use crate::lm::{self, CalibrationFlags, IntrinsicParams, Pose, ViewObservations};
use crate::zhang;

/// Fewest usable views for a calibration.
pub const MIN_VIEWS: usize = 3;
/// Views whose size differs from the calibration size by at most this many pixels in each
/// dimension are used as they are (one-pixel-larger re-saves, as in the Udacity set); pixel
/// coordinates share the top-left origin, so the extra column or row changes nothing.
pub const SIZE_TOLERANCE_PX: usize = 2;
/// A view is an outlier when its RMS exceeds this multiple of the median view RMS …
pub const OUTLIER_FACTOR: f64 = 5.0;
/// … and also exceeds this absolute RMS (pixels).
pub const OUTLIER_MIN_RMS_PX: f64 = 2.0;

pub use inlay_core::Chessboard;

/// One input view: its name, size and detection outcome.
#[derive(Clone, Debug)]
pub struct ViewInput {
    /// Image name (path) as reported.
    pub image: String,
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// Detected corners (row by row) or the reason there are none.
    pub corners: Result<Vec<DVec2>, String>,
    /// For a partly visible board ([`BoardCorners::partial`]), the board index `j · cols + i` of
    /// each corner, relative to an unknown offset; `None` for the whole board, row by row.
    /// Partial views constrain the intrinsics and distortion only, and cannot be the reference.
    pub ids: Option<Vec<usize>>,
}

impl ViewInput {
    /// A view from the detector's outcome ([`crate::detect_board`]).
    pub fn detected(
        image: String,
        width: usize,
        height: usize,
        board: Result<BoardCorners, DetectError>,
    ) -> Self {
        let (corners, ids) = match board {
            Ok(b) if b.partial => (Ok(b.pixels), Some(b.ids)),
            Ok(b) => (Ok(b.pixels), None),
            Err(e) => (Err(e.to_string()), None),
        };
        Self { image, width, height, corners, ids }
    }
}

/// Standard deviations of the intrinsics (`null` when held fixed).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct IntrinsicsStd {
    /// σ(fx), pixels.
    pub fx: Option<f64>,
    /// σ(fy), pixels.
    pub fy: Option<f64>,
    /// σ(cx), pixels.
    pub cx: Option<f64>,
    /// σ(cy), pixels.
    pub cy: Option<f64>,
    /// σ(k1).
    pub k1: Option<f64>,
    /// σ(k2).
    pub k2: Option<f64>,
    /// σ(p1).
    pub p1: Option<f64>,
    /// σ(p2).
    pub p2: Option<f64>,
    /// σ(k3).
    pub k3: Option<f64>,
}

/// What happened to one view.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ViewReport {
    /// Image name.
    pub image: String,
    /// Whether the board was detected.
    pub found: bool,
    /// Whether the view took part in the final fit.
    pub used: bool,
    /// Only part of the board was seen: the view constrains the intrinsics and distortion, and
    /// its `R`, `t` are those of the frame of its own corner labelling (the board's, shifted by
    /// an unknown whole number of squares).
    #[serde(default)]
    pub partial: bool,
    /// Corners of this view in the final fit (`null` when it is not used).
    #[serde(default)]
    pub corners_used: Option<usize>,
    /// Why the view was not found or not used (`null` when it was used).
    pub reason: Option<String>,
    /// Anything worth knowing about a used view (e.g. a slightly different image size).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
    /// RMS reprojection error of this view with the final camera (pixels).
    pub rms_px: Option<f64>,
    /// `camera_from_world` rotation of this view (rows), world = this view's board.
    #[serde(rename = "R")]
    pub r: Option<[[f64; 3]; 3]>,
    /// `camera_from_world` translation (metres).
    pub t: Option<[f64; 3]>,
    /// Detected corners (pixels), row by row; omitted from JSON.
    #[serde(skip)]
    pub corners: Option<Vec<DVec2>>,
    /// Board indices of `corners` for a partial view (see [`ViewInput::ids`]); omitted from JSON.
    #[serde(skip)]
    pub ids: Option<Vec<usize>>,
}

/// The calibration artifact. Its `width`, `height`, `K`, `dist`, `R`, `t` keys make it a
/// scene `camera` as it is (`R`, `t` are the reference view's `camera_from_world`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// The calibrated camera posed at the reference view.
    #[serde(flatten)]
    pub camera: PinholeCamera,
    /// Overall RMS reprojection error of the used views (pixels).
    pub rms_px: f64,
    /// Standard deviations of the intrinsics.
    pub std: IntrinsicsStd,
    /// The board.
    pub board: Chessboard,
    /// The fixed-parameter flags used.
    pub flags: CalibrationFlags,
    /// Index into `views` of the reference view.
    pub reference: usize,
    /// Every input view, in input order.
    pub views: Vec<ViewReport>,
}

/// Why a calibration failed.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    /// Fewer than [`MIN_VIEWS`] views are usable.
    #[error("only {usable} usable view(s), need at least {MIN_VIEWS}{details}")]
    TooFewViews {
        /// Usable views.
        usable: usize,
        /// A summary of why the others were rejected.
        details: String,
    },
    /// The requested reference view cannot be used.
    #[error("reference view {image}: {reason}")]
    Reference {
        /// Image name.
        image: String,
        /// Why.
        reason: String,
    },
    /// No used view shows the whole board, so none can define the world frame.
    #[error(
        "no used view shows the whole board: the reference view defines the world frame and must show all of it"
    )]
    NoWholeBoard,
    /// The closed-form initialisation failed.
    #[error("initialisation failed: {0}")]
    Initialisation(String),
    /// The board specification is invalid.
    #[error("invalid board: {0}")]
    Board(String),
    /// Two views are the same photo (identical corners): it would count twice.
    #[error(
        "{first} and {second} are the same view (identical corners): one photo given twice would count as two \
         views; give each photo once"
    )]
    DuplicateViews {
        /// The earlier image.
        first: String,
        /// The later one.
        second: String,
    },
    /// The fitted lens model is not monotonic and invertible over the image.
    #[error("the fitted lens is not usable over the image: {0}; hold k3 at 0 (--fix-k3) or add views that fill the image's corners")]
    Lens(String),
}

fn to_rows(m: &DMat3) -> [[f64; 3]; 3] {
    m.transpose().to_cols_array_2d()
}

/// Calibrates from the views; `reference` is an index into `views` (default: the last view
/// with a usable board — the last image when it has one).
pub fn calibrate(
    views: &[ViewInput],
    board: Chessboard,
    flags: CalibrationFlags,
    reference: Option<usize>,
) -> Result<Calibration, CalibrationError> {
    check_board(&board)?;
    let n_corners = board.cols * board.rows;
    let (width, height) = calibration_size(views);
    check_duplicates(views)?;
    let mut reports = view_reports(views, n_corners, width, height);
    if let Some(r) = reference {
        if let Some(reason) = reports.get(r).and_then(|v| v.reason.clone()) {
            return Err(CalibrationError::Reference { image: reports[r].image.clone(), reason });
        }
        // A partial view's corner labels are relative (unknown offset): it cannot define the
        // world frame.
        if let Some(v) = reports.get(r).filter(|v| v.partial) {
            return Err(CalibrationError::Reference {
                image: v.image.clone(),
                reason: format!(
                    "only part of the board is visible ({} of its {n_corners} corners): the reference view \
                     defines the world frame and must show the whole board",
                    v.corners.as_ref().map_or(0, |c| c.len())
                ),
            });
        }
    }
    // Every view's board points, in the order of its corners (a partial view's subset).
    let world = board.world_points();
    let worlds: Vec<Vec<DVec3>> = views
        .iter()
        .map(|v| match &v.ids {
            Some(ids) => ids.iter().filter_map(|&k| world.get(k).copied()).collect(),
            None => world.clone(),
        })
        .collect();
    let mut used: Vec<usize> = (0..views.len()).filter(|&i| reports[i].used).collect();
    if used.len() < MIN_VIEWS {
        return Err(too_few(&used, &reports));
    }
    let fit = Fit { views, worlds: &worlds, n_corners, flags };
    let (k0, poses0) = fit.initial_guess(&used, (width as f64, height as f64))?;

    // Levenberg–Marquardt, then outlier rejection and a refit.
    let intr0: IntrinsicParams = [k0[0], k0[1], k0[2], k0[3], 0.0, 0.0, 0.0, 0.0, 0.0];
    let mut all_poses: Vec<Option<Pose>> = vec![None; views.len()];
    for (p, &i) in poses0.iter().zip(&used) {
        all_poses[i] = Some(*p);
    }
    let solution =
        fit.refine_rejecting_outliers(intr0, poses0[0], &mut used, &mut all_poses, &mut reports)?;
    if used.len() < MIN_VIEWS {
        return Err(too_few(&used, &reports));
    }
    for (k, &i) in used.iter().enumerate() {
        reports[i].rms_px = Some(solution.view_rms_px[k]);
        reports[i].corners_used = Some(fit.pixels(i).len());
    }
    let intr = solution.intrinsics;
    fit.pose_left_out_views(intr, &mut all_poses, &mut reports);
    for (rep, p) in reports.iter_mut().zip(&all_poses) {
        if let (Some(p), true) = (p, rep.found && rep.rms_px.is_some()) {
            rep.r = Some(to_rows(&p.r));
            rep.t = Some(p.t.to_array());
        }
    }
    let reference = match reference {
        Some(r) => r,
        None => (0..views.len())
            .rev()
            .find(|&i| reports[i].used && !reports[i].partial)
            .ok_or(CalibrationError::NoWholeBoard)?,
    };
    let ref_pose =
        all_poses.get(reference).copied().flatten().ok_or_else(|| CalibrationError::Reference {
            image: views.get(reference).map(|v| v.image.clone()).unwrap_or_default(),
            reason: "no pose could be estimated".into(),
        })?;
    let s = solution.std;
    let camera = PinholeCamera {
        width: width as u32,
        height: height as u32,
        k: [[intr[0], 0.0, intr[2]], [0.0, intr[1], intr[3]], [0.0, 0.0, 1.0]],
        r: to_rows(&ref_pose.r),
        t: ref_pose.t.to_array(),
        dist: Distortion([intr[4], intr[5], intr[6], intr[7], intr[8]]),
    };
    inlay_core::Intrinsics::of(&camera).check_distortion().map_err(CalibrationError::Lens)?;
    Ok(Calibration {
        camera,
        rms_px: solution.rms_px,
        std: IntrinsicsStd {
            fx: s[0],
            fy: s[1],
            cx: s[2],
            cy: s[3],
            k1: s[4],
            k2: s[5],
            p1: s[6],
            p2: s[7],
            k3: s[8],
        },
        board,
        flags,
        reference,
        views: reports,
    })
}

/// Refuses two views whose detected corners are bit for bit the same: the detector is
/// deterministic, so that is one photo given twice (two photos never agree to the last bit).
fn check_duplicates(views: &[ViewInput]) -> Result<(), CalibrationError> {
    let key = |c: &[DVec2]| -> Vec<u64> { c.iter().flat_map(|p| [p.x.to_bits(), p.y.to_bits()]).collect() };
    let mut seen: std::collections::HashMap<Vec<u64>, usize> = std::collections::HashMap::new();
    for (i, v) in views.iter().enumerate() {
        let Ok(c) = &v.corners else { continue };
        if c.is_empty() {
            continue;
        }
        if let Some(&j) = seen.get(&key(c)) {
            return Err(CalibrationError::DuplicateViews {
                first: views[j].image.clone(),
                second: v.image.clone(),
            });
        }
        seen.insert(key(c), i);
    }
    Ok(())
}

fn check_board(board: &Chessboard) -> Result<(), CalibrationError> {
    if !(board.square > 0.0 && board.square.is_finite()) {
        return Err(CalibrationError::Board(format!("square size {} must be positive", board.square)));
    }
    if board.cols < 3 || board.rows < 3 {
        return Err(CalibrationError::Board(format!("{} needs at least 3x3 inner corners", board.size())));
    }
    Ok(())
}

/// Calibration image size: the most common size among views with a board.
fn calibration_size(views: &[ViewInput]) -> (usize, usize) {
    let mut sizes: Vec<((usize, usize), usize)> = Vec::new();
    for v in views.iter().filter(|v| v.corners.is_ok()) {
        match sizes.iter_mut().find(|s| s.0 == (v.width, v.height)) {
            Some(s) => s.1 += 1,
            None => sizes.push(((v.width, v.height), 1)),
        }
    }
    sizes.iter().max_by_key(|s| s.1).map(|s| s.0).unwrap_or((0, 0))
}

/// The too-few-views error, listing why each view was left out.
fn too_few(used: &[usize], reports: &[ViewReport]) -> CalibrationError {
    let mut details = String::new();
    for r in reports.iter().filter(|r| !r.used) {
        details.push_str(&format!("; {}: {}", r.image, r.reason.as_deref().unwrap_or("not used")));
    }
    CalibrationError::TooFewViews { usable: used.len(), details }
}

/// `K` from `[fx, fy, cx, cy]`.
fn kmat(k: &[f64; 4]) -> DMat3 {
    DMat3::from_cols(DVec3::new(k[0], 0.0, 0.0), DVec3::new(0.0, k[1], 0.0), DVec3::new(k[2], k[3], 1.0))
}

/// What every fitting step shares: the views, each view's board points and the flags.
struct Fit<'a> {
    views: &'a [ViewInput],
    worlds: &'a [Vec<DVec3>],
    n_corners: usize,
    flags: CalibrationFlags,
}

impl Fit<'_> {
    fn pixels(&self, i: usize) -> &[DVec2] {
        self.views[i].corners.as_ref().map(|c| c.as_slice()).unwrap_or(&[])
    }

    /// The board-plane (X, Y) of view `i`'s corners.
    fn board2d(&self, i: usize) -> Vec<DVec2> {
        self.worlds[i].iter().map(|p| DVec2::new(p.x, p.y)).collect()
    }

    /// Closed-form initialisation (Zhang 2000): `[fx, fy, cx, cy]` and a pose per used view.
    /// A partial view's homography maps its relatively labelled corners: an in-plane shift of
    /// the board frame leaves the homography's first two columns, which carry Zhang's
    /// constraints, unchanged.
    fn initial_guess(
        &self,
        used: &[usize],
        (w, h): (f64, f64),
    ) -> Result<([f64; 4], Vec<Pose>), CalibrationError> {
        let (views, flags) = (self.views, self.flags);
        let mut hs = Vec::new();
        for &i in used {
            hs.push(zhang::homography(&self.board2d(i), self.pixels(i)).ok_or_else(|| {
                CalibrationError::Initialisation(format!("degenerate corner layout in {}", views[i].image))
            })?);
        }
        let centre = DVec2::new((w - 1.0) / 2.0, (h - 1.0) / 2.0);
        let mut k0 = match zhang::zhang_intrinsics(&hs, w, h) {
            Some([fx, fy, cx, cy]) if fx < 20.0 * w && fy < 20.0 * w => [fx, fy, cx, cy],
            _ => {
                let [fx, fy] =
                    zhang::focal_with_principal_point(&hs, centre, flags.fix_aspect).ok_or_else(|| {
                        CalibrationError::Initialisation("views do not constrain the focal length".into())
                    })?;
                [fx, fy, centre.x, centre.y]
            }
        };
        if flags.fix_aspect {
            let f = (k0[0] * k0[1]).sqrt();
            k0[0] = f;
            k0[1] = f;
        }
        let mut poses0 = Vec::new();
        for (hm, &i) in hs.iter().zip(used) {
            let (r, t) = zhang::pose_from_homography(hm, &kmat(&k0))
                .ok_or_else(|| CalibrationError::Initialisation(format!("no pose for {}", views[i].image)))?;
            poses0.push(Pose { r, t });
        }
        Ok((k0, poses0))
    }

    /// Levenberg–Marquardt over the `used` views; views whose RMS exceeds
    /// [`OUTLIER_FACTOR`] × the median are marked outliers in `reports` and the fit repeats
    /// without them (while at least [`MIN_VIEWS`] remain). `all_poses` holds the latest pose of
    /// every view fitted; a view without one starts from `fallback_pose`.
    fn refine_rejecting_outliers(
        &self,
        mut intr: IntrinsicParams,
        fallback_pose: Pose,
        used: &mut Vec<usize>,
        all_poses: &mut [Option<Pose>],
        reports: &mut [ViewReport],
    ) -> Result<lm::Solution, CalibrationError> {
        loop {
            let obs: Vec<ViewObservations> = used
                .iter()
                .map(|&i| ViewObservations { world: &self.worlds[i], pixels: self.pixels(i) })
                .collect();
            let init: Vec<Pose> = used.iter().map(|&i| all_poses[i].unwrap_or(fallback_pose)).collect();
            let solution = lm::refine(&obs, intr, init, self.flags).ok_or_else(|| {
                CalibrationError::Initialisation("board behind the camera in the initial poses".into())
            })?;
            intr = solution.intrinsics;
            for (p, &i) in solution.poses.iter().zip(used.iter()) {
                all_poses[i] = Some(*p);
            }
            let mut sorted = solution.view_rms_px.clone();
            sorted.sort_by(f64::total_cmp);
            let median = sorted[sorted.len() / 2];
            let limit = (OUTLIER_FACTOR * median).max(OUTLIER_MIN_RMS_PX);
            let outliers: Vec<usize> =
                used.iter().zip(&solution.view_rms_px).filter(|(_, &e)| e > limit).map(|(&i, _)| i).collect();
            if outliers.is_empty() || used.len() - outliers.len() < MIN_VIEWS {
                return Ok(solution);
            }
            for &i in &outliers {
                reports[i].used = false;
                let e = solution.view_rms_px[used.iter().position(|&u| u == i).unwrap_or(0)];
                reports[i].reason = Some(format!(
                    "outlier: RMS {e:.3} px > {limit:.3} px ({OUTLIER_FACTOR}× the median view)"
                ));
            }
            used.retain(|i| !outliers.contains(i));
        }
    }

    /// Views with a board that were left out: pose with the intrinsics fixed.
    fn pose_left_out_views(
        &self,
        intr: IntrinsicParams,
        all_poses: &mut [Option<Pose>],
        reports: &mut [ViewReport],
    ) {
        let pose_only = CalibrationFlags { fix_intrinsics: true, ..self.flags };
        for i in 0..self.views.len() {
            if reports[i].used || !reports[i].found || label_problem(&self.views[i], self.n_corners).is_some()
            {
                continue;
            }
            let start = zhang::homography(&self.board2d(i), self.pixels(i)).and_then(|hm| {
                zhang::pose_from_homography(&hm, &kmat(&[intr[0], intr[1], intr[2], intr[3]]))
            });
            if let Some((r, t)) = start {
                let obs = [ViewObservations { world: &self.worlds[i], pixels: self.pixels(i) }];
                if let Some(s) = lm::refine(&obs, intr, vec![Pose { r, t }], pose_only) {
                    all_poses[i] = Some(s.poses[0]);
                    reports[i].rms_px = Some(s.view_rms_px[0]);
                }
            }
        }
    }
}

/// Why a view's corners cannot be matched to board points, if they cannot: a whole board
/// needs all `n_corners`; a partial one a valid, distinct board index per corner and at least
/// [`MIN_PARTIAL_CORNERS`] corners.
fn label_problem(v: &ViewInput, n_corners: usize) -> Option<String> {
    let c = v.corners.as_ref().ok()?;
    match &v.ids {
        None if c.len() != n_corners => Some(format!("{} corners detected, expected {n_corners}", c.len())),
        None => None,
        Some(ids) => {
            let mut seen = vec![false; n_corners];
            let valid = ids.len() == c.len()
                && ids.iter().all(|&k| k < n_corners && !std::mem::replace(&mut seen[k], true));
            if !valid {
                Some(format!("the corners' board indices do not match its {} corners", c.len()))
            } else if c.len() < MIN_PARTIAL_CORNERS {
                Some(format!(
                    "only {} corners of a partial board, need at least {MIN_PARTIAL_CORNERS}",
                    c.len()
                ))
            } else {
                None
            }
        }
    }
}

/// A report per view: whether a board was found, and why a view is not used.
fn view_reports(views: &[ViewInput], n_corners: usize, width: usize, height: usize) -> Vec<ViewReport> {
    views
        .iter()
        .map(|v| {
            let (found, reason) = match &v.corners {
                Ok(_) if label_problem(v, n_corners).is_some() => (true, label_problem(v, n_corners)),
                Ok(_)
                    if v.width.abs_diff(width) > SIZE_TOLERANCE_PX
                        || v.height.abs_diff(height) > SIZE_TOLERANCE_PX =>
                {
                    (
                        true,
                        Some(format!(
                            "image size {}x{} differs from the calibration size {width}x{height}",
                            v.width, v.height
                        )),
                    )
                }
                Ok(_) => (true, None),
                Err(e) => (false, Some(e.clone())),
            };
            let note = (reason.is_none() && (v.width, v.height) != (width, height)).then(|| {
                format!(
                    "image size {}x{} differs from {width}x{height} by at most {SIZE_TOLERANCE_PX} px: used as is, same \
                     top-left pixel origin",
                    v.width, v.height
                )
            });
            ViewReport {
                image: v.image.clone(),
                found,
                used: reason.is_none(),
                partial: v.ids.is_some(),
                corners_used: None,
                reason,
                note,
                rms_px: None,
                r: None,
                t: None,
                corners: v.corners.as_ref().ok().cloned(),
                ids: v.ids.clone(),
            }
        })
        .collect()
}
