//! The hull's error type.

/// What is wrong with the views, the masks or the request.
#[derive(Debug, thiserror::Error)]
pub enum HullError {
    /// Fewer than two views: one silhouette does not bound a volume.
    #[error("a visual hull needs at least 2 views, got {0}")]
    TooFewViews(usize),
    /// A mask with no object pixel.
    #[error("view {view}: the mask is empty (no object pixel)")]
    EmptyMask {
        /// The view's name.
        view: String,
    },
    /// A mask (or clean plate) whose size differs from its view's.
    #[error("view {view}: {what} is {got_w}x{got_h}, the view is {want_w}x{want_h}")]
    SizeMismatch {
        /// The view's name.
        view: String,
        /// What has the wrong size (mask, clean plate, photo).
        what: &'static str,
        /// Its width.
        got_w: usize,
        /// Its height.
        got_h: usize,
        /// The view's width.
        want_w: usize,
        /// The view's height.
        want_h: usize,
    },
    /// The silhouette cones have no common point (wrong poses, or masks of different objects).
    #[error("the views' silhouette cones do not intersect{0}: check the poses and that every mask shows the same object")]
    NoIntersection(String),
    /// The cones' intersection is not bounded (all views look the same way).
    #[error(
        "the views' silhouette cones do not bound a volume (views too alike in direction); give --bounds"
    )]
    Unbounded,
    /// A parameter out of range.
    #[error("{0}")]
    Invalid(String),
    /// Reading or writing a file.
    #[error(transparent)]
    Io(#[from] inlay_io::IoError),
}
