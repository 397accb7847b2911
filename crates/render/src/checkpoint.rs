//! The render's side of a checkpoint: the units of work a render can keep and take back.
//!
//! A render is split into units whose results depend only on (seed, pixel, sample index,
//! frame) and the scene: the tiles of the tile loop ([`crate::render()`],
//! [`crate::render_differential`]) and the rows of each pass of an adaptive render
//! ([`crate::render_differential_adaptive`], whose pass-1 rows hold the running sums that
//! decide pass 2). A [`Checkpoint`] is asked for each unit before it is rendered and told of
//! each unit finished; a unit it gives back is used as rendered, so a resumed render equals
//! an uninterrupted one bit for bit. Where and how units are stored is the caller's.

use crate::passes::Passes;
use crate::pixels::Region;

/// A unit of a render's work.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum WorkUnit {
    /// A tile of the tile loop (its pixels, on the 16×16 grid).
    Tile(Region),
    /// Row `y` (image coordinates) of pass `pass` of an adaptive render.
    AdaptiveRow {
        /// The pass: 1 (every pixel's first samples), 2… (each doubling).
        pass: u8,
        /// The image row.
        y: usize,
    },
}

/// One pixel's running sums over its samples (one layer): radiance (3), alpha, mask, depth,
/// normal (3), albedo (3).
pub type LayerSums = [f32; 12];

/// One pixel's state in an adaptive render: both layers' sums, the samples taken, and the
/// luminance sums that estimate its error (Σo of the full scene; Σc of the composite over all
/// samples and over the first half, and that half's count).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PixelState {
    /// The full scene's (objects) sums.
    pub full: LayerSums,
    /// The local scene's sums.
    pub local: LayerSums,
    /// Samples taken.
    pub n: u32,
    /// Σo, Σc, Σc over the first half, the first half's count, the local layer's count.
    pub moments: [f64; 5],
}

/// What a finished unit holds.
// One value lives per unit in flight; boxing the tile's passes would buy nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
pub enum UnitData {
    /// A tile's passes: the scene's (or the full scene's) and, in a differential render, the
    /// local scene's.
    Tile {
        /// The (full) scene's passes of the tile.
        full: Passes,
        /// The local scene's passes (differential renders).
        local: Option<Passes>,
    },
    /// An adaptive row: each pixel's state, left to right over the row's span (pass 1), or
    /// the states of the pixels the pass sampled, left to right (later passes: the others
    /// keep the previous pass's).
    Row(Vec<PixelState>),
}

/// Where a render keeps finished units and finds those of an earlier run. Called from the
/// render's worker threads: implementations should be quick (batch their writes).
pub trait Checkpoint: Sync {
    /// The unit as an earlier run finished it, if kept. A unit of the wrong shape is ignored
    /// (rendered again).
    fn restore(&self, unit: &WorkUnit) -> Option<UnitData>;
    /// A unit this run finished (not called for restored units).
    fn finished(&self, unit: &WorkUnit, data: UnitData);
}
