//! The probe stage's error type.

/// What is wrong with a probe image or a request.
#[derive(Debug, thiserror::Error)]
pub enum ProbeError {
    /// A name that is not in a closed set.
    #[error(transparent)]
    UnknownName(#[from] inlay_core::UnknownName),
    /// An image whose size does not fit its mapping.
    #[error("{mapping} image must be {expect}, got {w}x{h}")]
    BadSize {
        /// The mapping's name.
        mapping: &'static str,
        /// What the size must be.
        expect: &'static str,
        /// Width given.
        w: usize,
        /// Height given.
        h: usize,
    },
    /// A parameter out of range.
    #[error("{0}")]
    Invalid(String),
}
