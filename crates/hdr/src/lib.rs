//! HDR radiance maps from bracketed 8-bit exposures.
//!
//! The stage takes a [`Bracket`] (8-bit photos of a static scene with known relative exposures)
//! and returns a [`RadianceMap`]:
//! 1. optional alignment of hand-held frames by median threshold bitmaps ([`align`], Ward 2003);
//! 2. recovery of the camera response per channel ([`response`]: Debevec & Malik 1997, or
//!    Robertson, Borman & Stevenson 2003), or a response given as JSON;
//! 3. the weighted merge of all exposures into log radiance ([`merge`], Debevec & Malik 1997
//!    eq. 6), with clipped/black pixels flagged and optional ghost removal;
//! 4. a plot of the response ([`plot`]).
//!
//! No file I/O happens here: the CLI reads images, EXIF and times files through `inlay-io` and
//! [`exposure`], and writes the results.
//!
//! # Conventions
//! See `shared/docs/CONVENTIONS.md`. Radiance is linear Rec. 709 RGB on the scale of the
//! exposures given: with EXIF exposures `H = t · (ISO/100) / N²` (`inlay_io::exif`), a merged
//! value is "code-value-equivalent exposure per unit H"; with plain shutter times it is per
//! second. The response is stored as `g(z) = ln X(z)` for code values `z = 0..=255`, fixed by
//! `g(128) = 0` (Debevec) or `X(128) = 1` (Robertson), so radiance scales agree between methods.
//! Pixel (x, y) of frame j is read at `(x + dx_j, y + dy_j)` where `(dx_j, dy_j)` is the frame's
//! offset from [`align`]; the reference frame has offset (0, 0).
#![deny(missing_docs)]

pub mod align;
pub mod bracket;
mod codes;
mod error;
pub mod exposure;
mod linalg;
pub mod merge;
pub mod plate;
pub mod plot;
pub mod response;

pub use bracket::{Bracket, Exposure};
pub use error::HdrError;
pub use merge::{merge, MergeOptions, RadianceMap};
pub use plate::PlateResponse;
pub use response::{recover_response, Response, ResponseMethod, ResponseOptions};
