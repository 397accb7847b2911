//! The calibrate stage: chessboard photos → [`Calibration`] (intrinsics, distortion, the
//! reference view's pose; the world frame is that view's board).

use std::path::{Path, PathBuf};

use inlay_calibrate::{
    calibrate, detect_board, BoardSize, Calibration, CalibrationError, CalibrationFlags, Chessboard,
    ViewInput,
};
use rayon::prelude::*;

use crate::{bail, Context, Observer, Result};

/// Parses a board `COLSxROWS` (inner corners) with its square side in metres; `key` names the
/// setting in messages (`--board`, `calibrate.board`).
pub fn parse_board(text: &str, square_m: f64, key: &str) -> Result<Chessboard> {
    let size = BoardSize::parse(text).map_err(|e| crate::invalid!("{key} {e}"))?;
    if !(square_m > 0.0 && square_m.is_finite()) {
        let square_key =
            if key.starts_with("--") { "--square".to_string() } else { key.replace("board", "square") };
        bail!("{square_key} {square_m}: must be a positive length in metres");
    }
    Ok(Chessboard::of(size, square_m))
}

/// What the calibrate stage needs, validated.
#[derive(Clone, Debug)]
pub struct CalibrateSettings {
    /// The chessboard photos.
    pub images: Vec<PathBuf>,
    /// The board.
    pub board: Chessboard,
    /// Index in `images` of the reference view (the plate's viewpoint).
    pub reference: usize,
    /// Parameters held fixed.
    pub flags: CalibrationFlags,
}

impl CalibrateSettings {
    /// Checks the settings; `reference` must be one of `images` (by path, or by file name when
    /// given as a bare name), default the last image.
    pub fn new(
        images: Vec<PathBuf>,
        board: Chessboard,
        reference: Option<&Path>,
        flags: CalibrationFlags,
    ) -> Result<Self> {
        if images.is_empty() {
            bail!("calibrate: no chessboard photos given");
        }
        let reference = match reference {
            Some(r) => images
                .iter()
                .position(|p| p == r || p.file_name() == r.file_name() && r.components().count() == 1)
                .with_context(|| format!("--reference {} is not one of the images", r.display()))?,
            None => images.len() - 1,
        };
        Ok(Self { images, board, reference, flags })
    }
}

/// Detects the board in every photo and calibrates.
pub fn run(s: &CalibrateSettings, observer: &dyn Observer) -> Result<Calibration> {
    let done = std::sync::atomic::AtomicUsize::new(0);
    let (views, hashes): (Vec<ViewInput>, Vec<Option<u64>>) = s
        .images
        .par_iter()
        .map(|p| {
            let view = match inlay_io::read_luma8(p) {
                // Whole boards and partly visible ones (used for the intrinsics only).
                Ok(img) => (
                    ViewInput::detected(
                        p.display().to_string(),
                        img.width,
                        img.height,
                        detect_board(&img, s.board.size()),
                    ),
                    Some(pixel_hash(&img)),
                ),
                Err(e) => (
                    ViewInput {
                        image: p.display().to_string(),
                        width: 0,
                        height: 0,
                        corners: Err(format!("unreadable: {e}")),
                        ids: None,
                    },
                    None,
                ),
            };
            let n = done.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
            observer.progress("chessboard detection", n, s.images.len());
            view
        })
        .unzip();
    check_duplicates(&s.images, &hashes)?;
    for v in &views {
        if let Err(reason) = &v.corners {
            if reason.starts_with("unreadable") {
                observer.note(&format!("warning: {}: {reason}", v.image));
            }
        }
    }
    // A reference view that cannot be read is an error of its own, naming the file.
    if let Err(reason) = &views[s.reference].corners {
        if reason.starts_with("unreadable") {
            bail!("reference view {}: {reason}", views[s.reference].image);
        }
    }
    match calibrate(&views, s.board, s.flags, Some(s.reference)) {
        // A free k3 is what most often folds the model inside the image (few views, none near
        // the corners): refit without it, saying so (the result's `flags` record it).
        Err(CalibrationError::Lens(why)) if !s.flags.fix_k3 => {
            observer.note(&format!(
                "warning: the fit with a free k3 is not usable over the image ({why}); refitting with k3 = 0"
            ));
            let flags = CalibrationFlags { fix_k3: true, ..s.flags };
            Ok(calibrate(&views, s.board, flags, Some(s.reference))?)
        }
        other => Ok(other?),
    }
}

/// The board's corners in one photo, found by the detector the stage uses (pixels, row by row;
/// a partly visible board's with their board indices).
pub fn detect_view(photo: &Path, board: Chessboard) -> Result<inlay_calibrate::BoardCorners> {
    let img = inlay_io::read_luma8(photo)?;
    detect_board(&img, board.size()).map_err(|e| crate::invalid!("{}: {e}", photo.display()))
}

/// A hash of a decoded photo (size and pixels).
fn pixel_hash(img: &inlay_core::Image<u8>) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    (img.width, img.height, &img.data).hash(&mut h);
    h.finish()
}

/// Refuses a photo given twice (the same path, or another file with the same pixels): it
/// would count as two views and bias the fit.
fn check_duplicates(images: &[PathBuf], hashes: &[Option<u64>]) -> Result<()> {
    let mut seen: std::collections::HashMap<u64, usize> = std::collections::HashMap::new();
    for (i, h) in hashes.iter().enumerate() {
        let Some(h) = h else { continue };
        if let Some(&j) = seen.get(h) {
            let (a, b) = (&images[j], &images[i]);
            let same =
                std::fs::canonicalize(a).ok().zip(std::fs::canonicalize(b).ok()).is_some_and(|(x, y)| x == y);
            if same {
                bail!("calibrate: {} is given twice: a photo counts as one view, give it once", b.display());
            }
            bail!(
                "calibrate: {} and {} are the same photo (identical pixels): it would count as two views, give it once",
                a.display(),
                b.display()
            );
        }
        seen.insert(*h, i);
    }
    Ok(())
}

/// Writes the calibration (the scene's `camera` with `rms_px`, `std` and the views) as JSON.
pub fn save(cal: &Calibration, path: &Path) -> Result<()> {
    crate::write_json(path, cal)
}

/// Draws the detected and reprojected corners (and the world axes on the reference view) on
/// every readable photo, one PNG each in `dir`.
pub fn write_overlays(cal: &Calibration, images: &[PathBuf], dir: &Path) -> Result<()> {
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
