//! Compositing renders into a photograph: differential rendering (Debevec 1998, "Rendering
//! synthetic objects into real scenes"), the attenuation (ratio) variant used by Karsch et al.
//! 2011 ("Rendering synthetic objects into legacy photographs"), lens distortion of the CG
//! layers to the plate, exposure scaling, smoothing of the change layer, and a contact sheet of
//! the intermediate images.
//!
//! The flow, as `inlay insert` drives it:
//! 1. render `objects` (local scene + synthetic objects), `local` (local scene alone, the same
//!    sample streams) and the objects' sub-pixel coverage `mask`: [`CgLayers`];
//! 2. reduce them to what changes the plate, [`Changes::from_layers`]: the objects' radiance,
//!    the mask, and the local scene's change (`objects − local`, or `objects / local`);
//! 3. smooth the change's Monte Carlo noise away from the objects ([`Changes::smooth_change`]),
//!    limit it to the modelled local scene ([`Changes::limit_change`]), scale to the plate's
//!    exposure ([`Changes::scale_exposure`], given, from [`estimate_exposure`] or from the
//!    chessboard of the reference view, [`estimate_board_exposure`]) and distort
//!    to the plate's lens ([`DistortionWarp`], [`Changes::distort`]): the plate itself is never
//!    resampled, so plate pixels the objects do not change stay bit-identical;
//! 4. [`composite`] the changes over the plate;
//! 5. [`contact_sheet`] for a person to look at, and a [`tone_map`]ped picture of every layer.
//!
//! # Conventions
//! All images are linear Rec. 709 radiance, f32, row-major with row 0 at the top; the camera
//! model is OpenCV's (pixel centres at integers, distortion on normalised coordinates). See
//! `shared/docs/CONVENTIONS.md`.
#![deny(missing_docs)]

mod differential;
mod distort;
mod error;
mod exposure;
mod mode;
mod preview;
pub mod reproject;
mod sheet;
mod smooth;

pub use differential::{attenuation, composite, differential, CgLayers, Changes, LOCAL_EPSILON};
pub use distort::DistortionWarp;
pub use error::CompositeError;
pub use exposure::{
    estimate_board_exposure, estimate_exposure, implied_albedo, BoardExposure, BoardExposureError,
    BoardExposureOptions, Chessboard, ExposureEstimate, SquareMeasure, SquareRejections,
    DEFAULT_SQUARE_INTERIOR, DEFAULT_WHITE_REFLECTANCE, MIN_BOARD_CONTRAST, MIN_BOARD_SQUARES,
};
pub use mode::{CompositeMode, MODE_NAMES};
pub use preview::{auto_exposure, coverage_preview, tone_map, PreviewExposure, AUTO_KEY};
pub use sheet::{contact_sheet, difference_preview, SheetTile, SHEET_ORDER};
pub use smooth::{DEFAULT_CHANGE_SIGMA_PX, MAX_CHANGE_SIGMA_PX, OBJECT_MARGIN_PX};
