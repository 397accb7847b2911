//! The compositor's errors.

/// What went wrong while compositing; every variant says which input is at fault.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CompositeError {
    /// Two images that must align pixel for pixel have different sizes.
    #[error("{what} is {found_w}x{found_h}, expected {expected_w}x{expected_h} (the {reference}'s size)")]
    SizeMismatch {
        /// The image whose size is wrong.
        what: &'static str,
        /// The image it must match.
        reference: &'static str,
        /// Its width.
        found_w: usize,
        /// Its height.
        found_h: usize,
        /// The expected width.
        expected_w: usize,
        /// The expected height.
        expected_h: usize,
    },
    /// A numeric parameter is out of range.
    #[error("{name} must be {requirement}, got {value}")]
    InvalidParameter {
        /// The parameter.
        name: &'static str,
        /// What it must be.
        requirement: &'static str,
        /// The value given.
        value: f64,
    },
    /// A compositing mode name is not one of the table's.
    #[error(transparent)]
    UnknownMode(#[from] inlay_core::UnknownName),
    /// An image has no pixels.
    #[error("{what} is empty")]
    Empty {
        /// The empty image.
        what: &'static str,
    },
}

/// Checks that `found` has the size of `expected`.
pub(crate) fn check_same_size<A, B>(
    what: &'static str,
    found: &inlay_core::Image<A>,
    reference: &'static str,
    expected: &inlay_core::Image<B>,
) -> Result<(), CompositeError> {
    if (found.width, found.height) != (expected.width, expected.height) {
        return Err(CompositeError::SizeMismatch {
            what,
            reference,
            found_w: found.width,
            found_h: found.height,
            expected_w: expected.width,
            expected_h: expected.height,
        });
    }
    Ok(())
}
