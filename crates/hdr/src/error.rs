//! The HDR stage's error type.

/// What is wrong with a bracket, its exposures or a response curve.
#[derive(Debug, thiserror::Error)]
pub enum HdrError {
    /// Fewer frames than a merge needs.
    #[error("need at least {min} exposures, got {got}")]
    TooFewExposures {
        /// Frames given.
        got: usize,
        /// Minimum.
        min: usize,
    },
    /// Images and exposure values do not pair up.
    #[error("{images} images but {exposures} exposure values")]
    ExposureCount {
        /// Images given.
        images: usize,
        /// Exposure values given.
        exposures: usize,
    },
    /// A frame's size differs from the first frame's.
    #[error("{name} is {got_w}x{got_h}, but {first} is {w}x{h}: all frames must have one size")]
    SizeMismatch {
        /// The offending frame.
        name: String,
        /// Its width.
        got_w: usize,
        /// Its height.
        got_h: usize,
        /// The first frame.
        first: String,
        /// First frame width.
        w: usize,
        /// First frame height.
        h: usize,
    },
    /// A frame has no pixels.
    #[error("{0} has no pixels")]
    EmptyImage(String),
    /// An exposure value is not a positive finite number.
    #[error("{name}: exposure {value} is not a positive finite number")]
    BadExposure {
        /// The frame.
        name: String,
        /// The value.
        value: f64,
    },
    /// Two frames have the same exposure.
    #[error("{a} and {b} have the same exposure {value}: a bracket needs distinct exposures")]
    DuplicateExposure {
        /// First frame.
        a: String,
        /// Second frame.
        b: String,
        /// The shared value.
        value: f64,
    },
    /// A frame carries no usable signal.
    #[error("{name} is entirely {what} (every code value {bound}): no information to merge")]
    DegenerateFrame {
        /// The frame.
        name: String,
        /// "black" or "saturated".
        what: &'static str,
        /// The bound on the code values.
        bound: String,
    },
    /// Exposure metadata (EXIF or a times file) is missing, inconsistent or malformed.
    #[error("{0}")]
    Exposure(String),
    /// A response curve is malformed or cannot be recovered.
    #[error("response: {0}")]
    Response(String),
    /// A name that is not in a closed set.
    #[error(transparent)]
    UnknownName(#[from] inlay_core::UnknownName),
}
