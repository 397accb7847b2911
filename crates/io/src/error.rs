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
    /// The file extension names no format inlay knows.
    #[error("unknown format {ext:?} (valid: {valid})")]
    UnknownFormat {
        /// The extension found.
        ext: String,
        /// The valid extensions.
        valid: String,
    },
    /// The data to write cannot be represented (empty image, wrong sizes, …).
    #[error("invalid data: {0}")]
    Invalid(String),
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
