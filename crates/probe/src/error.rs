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
    /// No circle in a photo looks enough like a mirror ball.
    #[error("{}", no_ball_message(best))]
    NoBall {
        /// The best candidate and its confidence, if any circle was found.
        best: Option<(crate::BallCircle, f64)>,
    },
    /// A parameter out of range.
    #[error("{0}")]
    Invalid(String),
}

fn no_ball_message(best: &Option<(crate::BallCircle, f64)>) -> String {
    let ask = "give the ball's circle with --circle CX,CY,R";
    match best {
        None => format!("no circular outline found in the photo; {ask}"),
        Some((c, conf)) => format!(
            "no mirror ball found: the best circle, centre ({:.1}, {:.1}) radius {:.1}, has confidence {conf:.2} \
             (below {}); {ask}",
            c.cx,
            c.cy,
            c.radius,
            crate::detect::MIN_CONFIDENCE
        ),
    }
}
