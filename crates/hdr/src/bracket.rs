//! A validated set of 8-bit frames with their relative exposures.

use inlay_core::Image;

use crate::error::HdrError;

/// Fewest frames a merge accepts.
pub const MIN_EXPOSURES: usize = 2;
/// Two exposures closer than this relative difference count as the same exposure.
pub const DUPLICATE_EXPOSURE_TOLERANCE: f64 = 1e-6;
/// A frame whose every code value is at most this is "all black" (lens cap, wrong file).
pub const BLACK_FRAME_MAX_CODE: u8 = 2;
/// A frame whose every code value is at least this is "all saturated".
pub const SATURATED_FRAME_MIN_CODE: u8 = 253;

/// One photo of the bracket: 8-bit code values (no transfer function applied) and its relative
/// exposure (shutter time, or `t · ISO/100 / N²`).
#[derive(Clone, Debug)]
pub struct Exposure {
    /// A name for messages (usually the file name).
    pub name: String,
    /// Raw 8-bit RGB code values.
    pub image: Image<[u8; 3]>,
    /// Relative exposure (> 0).
    pub exposure: f64,
}

/// One frame inside a [`Bracket`].
#[derive(Clone, Debug)]
pub struct Frame {
    /// The photo.
    pub exposure: Exposure,
    /// `ln` of the relative exposure.
    pub ln_exposure: f64,
    /// Index of the frame in the order the caller gave.
    pub input_index: usize,
    /// Where reference pixel (x, y) lies in this frame: `(x + dx, y + dy)` (see `align`).
    pub offset: (i32, i32),
}

/// A validated bracket, frames sorted by increasing exposure.
#[derive(Clone, Debug)]
pub struct Bracket {
    /// Frames, shortest exposure first.
    pub frames: Vec<Frame>,
    /// Common width.
    pub width: usize,
    /// Common height.
    pub height: usize,
}

impl Bracket {
    /// Validates and sorts a bracket: at least [`MIN_EXPOSURES`] frames of one size, positive
    /// finite distinct exposures, no frame all black or all saturated.
    pub fn new(exposures: Vec<Exposure>) -> Result<Self, HdrError> {
        if exposures.len() < MIN_EXPOSURES {
            return Err(HdrError::TooFewExposures { got: exposures.len(), min: MIN_EXPOSURES });
        }
        let (w, h) = (exposures[0].image.width, exposures[0].image.height);
        for e in &exposures {
            if e.image.width == 0
                || e.image.height == 0
                || e.image.data.len() != e.image.width * e.image.height
            {
                return Err(HdrError::EmptyImage(e.name.clone()));
            }
            if (e.image.width, e.image.height) != (w, h) {
                return Err(HdrError::SizeMismatch {
                    name: e.name.clone(),
                    got_w: e.image.width,
                    got_h: e.image.height,
                    first: exposures[0].name.clone(),
                    w,
                    h,
                });
            }
            if !(e.exposure.is_finite() && e.exposure > 0.0) {
                return Err(HdrError::BadExposure { name: e.name.clone(), value: e.exposure });
            }
            let max = e.image.data.iter().map(|p| p[0].max(p[1]).max(p[2])).max().unwrap_or(0);
            if max <= BLACK_FRAME_MAX_CODE {
                return Err(HdrError::DegenerateFrame {
                    name: e.name.clone(),
                    what: "black",
                    bound: format!("<= {BLACK_FRAME_MAX_CODE}"),
                });
            }
            let min = e.image.data.iter().map(|p| p[0].min(p[1]).min(p[2])).min().unwrap_or(255);
            if min >= SATURATED_FRAME_MIN_CODE {
                return Err(HdrError::DegenerateFrame {
                    name: e.name.clone(),
                    what: "saturated",
                    bound: format!(">= {SATURATED_FRAME_MIN_CODE}"),
                });
            }
        }
        let mut frames: Vec<Frame> = exposures
            .into_iter()
            .enumerate()
            .map(|(i, e)| Frame { ln_exposure: e.exposure.ln(), exposure: e, input_index: i, offset: (0, 0) })
            .collect();
        frames.sort_by(|a, b| a.exposure.exposure.total_cmp(&b.exposure.exposure));
        for pair in frames.windows(2) {
            let (a, b) = (&pair[0].exposure, &pair[1].exposure);
            if (b.exposure - a.exposure).abs() <= DUPLICATE_EXPOSURE_TOLERANCE * b.exposure {
                return Err(HdrError::DuplicateExposure {
                    a: a.name.clone(),
                    b: b.name.clone(),
                    value: a.exposure,
                });
            }
        }
        Ok(Self { frames, width: w, height: h })
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Always false for a validated bracket.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// The index (in the sorted order) of the middle exposure, the default reference frame.
    pub fn middle(&self) -> usize {
        self.frames.len() / 2
    }

    /// Code values of frame `j` for reference pixel (x, y), or `None` when the frame's offset
    /// moves it outside the frame.
    #[inline]
    pub fn code(&self, j: usize, x: usize, y: usize) -> Option<[u8; 3]> {
        let f = &self.frames[j];
        let xs = x as i64 + f.offset.0 as i64;
        let ys = y as i64 + f.offset.1 as i64;
        if xs < 0 || ys < 0 || xs >= self.width as i64 || ys >= self.height as i64 {
            return None;
        }
        Some(f.exposure.image.data[ys as usize * self.width + xs as usize])
    }

    /// The largest |offset| component over all frames.
    pub fn max_offset(&self) -> usize {
        self.frames
            .iter()
            .map(|f| f.offset.0.unsigned_abs().max(f.offset.1.unsigned_abs()) as usize)
            .max()
            .unwrap_or(0)
    }
}
