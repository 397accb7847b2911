use std::path::{Path, PathBuf};

/// What went wrong with a file.
#[derive(Debug, thiserror::Error)]
pub enum IoErrorKind {
    /// The operating system refused (missing file, permissions, disk full, …).
    #[error("{0}")]
    Os(#[from] std::io::Error),
    /// The file is not a valid instance of its format (truncated, corrupt, unsupported variant).
    #[error("cannot decode: {0}")]
    Decode(String),
    /// The file extension (lower case) names no format inlay knows; boxed to keep errors small.
    #[error(transparent)]
    UnknownFormat(Box<inlay_core::UnknownName>),
    /// A size read from the file or asked for exceeds a resource limit; boxed to keep errors
    /// small.
    #[error(transparent)]
    Limit(Box<inlay_core::LimitExceeded>),
    /// A NaN or an infinity in an image read or to be written: a failed computation or a
    /// damaged file, never a value.
    #[error("pixel ({x}, {y}) channel {channel} is {value}")]
    NonFinite {
        /// Column.
        x: usize,
        /// Row.
        y: usize,
        /// Channel index within the pixel.
        channel: usize,
        /// The value (NaN, inf or -inf).
        value: f32,
    },
    /// The data to write cannot be represented (empty image, wrong sizes, …).
    #[error("invalid data: {0}")]
    Invalid(String),
}

impl From<inlay_core::LimitExceeded> for IoErrorKind {
    fn from(e: inlay_core::LimitExceeded) -> Self {
        Self::Limit(Box::new(e))
    }
}

/// An error reading or writing a file; it names the file.
#[derive(Debug, thiserror::Error)]
#[error("{}: {kind}", path.display())]
pub struct IoError {
    /// The file concerned.
    pub path: PathBuf,
    /// What went wrong.
    pub kind: IoErrorKind,
}

impl IoError {
    /// An error about `path`.
    pub fn new(path: &Path, kind: impl Into<IoErrorKind>) -> Self {
        Self { path: path.to_path_buf(), kind: kind.into() }
    }

    /// A decoding error about `path`.
    pub fn decode(path: &Path, msg: impl std::fmt::Display) -> Self {
        Self::new(path, IoErrorKind::Decode(msg.to_string()))
    }

    /// An invalid-data error about `path`.
    pub fn invalid(path: &Path, msg: impl std::fmt::Display) -> Self {
        Self::new(path, IoErrorKind::Invalid(msg.to_string()))
    }
}

/// The format in `table` named by `path`'s extension (lower-cased); the error names the file
/// and lists the valid extensions.
pub(crate) fn format_from_path<T: Copy + PartialEq>(
    table: &inlay_core::NameTable<T>,
    path: &Path,
) -> Result<T, IoError> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    table.lookup(&ext).map_err(|e| IoError::new(path, IoErrorKind::UnknownFormat(Box::new(e))))
}
