//! The pipeline's error: a stage crate's typed error, a bad setting, a cancelled run, each
//! wrapped in the contexts that say where it happened (`stage insert: frame 3: …`).

use std::fmt;

/// Defines [`Error`]: its own variants, then one variant per stage crate's error (with
/// `From`, `Display` and `source` passing through), each listed once.
macro_rules! pipeline_error {
    ($($(#[doc = $doc:literal])* $variant:ident($t:ty),)*) => {
        /// What went wrong in a pipeline call.
        #[derive(Debug)]
        pub enum Error {
            /// A bad setting or input, said in one line (the key or flag that holds it included).
            Invalid(String),
            /// The work was stopped through the observer (Ctrl-C); the text says what was kept.
            Cancelled(String),
            /// A context around an inner error.
            Context {
                /// Where it happened.
                message: String,
                /// What happened.
                source: Box<Error>,
            },
            $($(#[doc = $doc])* $variant($t),)*
        }

        impl fmt::Display for Error {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                match self {
                    Self::Invalid(m) | Self::Cancelled(m) => f.write_str(m),
                    Self::Context { message, .. } => f.write_str(message),
                    $(Self::$variant(e) => e.fmt(f),)*
                }
            }
        }

        impl std::error::Error for Error {
            fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
                match self {
                    Self::Invalid(_) | Self::Cancelled(_) => None,
                    Self::Context { source, .. } => Some(source.as_ref()),
                    $(Self::$variant(e) => e.source(),)*
                }
            }
        }

        $(impl From<$t> for Error {
            fn from(e: $t) -> Self {
                Self::$variant(e)
            }
        })*
    };
}

pipeline_error!(
    /// Reading or writing a file.
    Io(inlay_io::IoError),
    /// A scene file.
    Scene(inlay_scene::SceneError),
    /// A render.
    Render(inlay_render::RenderError),
    /// Camera calibration.
    Calibration(inlay_calibrate::CalibrationError),
    /// A camera matched to clicked points.
    CameraMatch(inlay_calibrate::camera_match::CameraMatchError),
    /// HDR merging.
    Hdr(inlay_hdr::HdrError),
    /// Light probes.
    Probe(inlay_probe::ProbeError),
    /// Compositing.
    Composite(inlay_composite::CompositeError),
    /// Camera paths and tracking.
    CameraPath(inlay_camera_path::CameraPathError),
    /// Cloth simulation.
    Sim(inlay_sim::SimError),
    /// An exposure measured on a chessboard.
    BoardExposure(inlay_composite::BoardExposureError),
    /// A camera pose from points.
    Pnp(inlay_camera_path::PnpError),
    /// A JSON text.
    Json(serde_json::Error),
    /// An artifact that cannot be written as JSON (a non-finite number).
    JsonOut(inlay_io::json::JsonError),
    /// A TOML text.
    Toml(toml::de::Error),
    /// A value that TOML cannot hold.
    TomlValue(toml::ser::Error),
    /// The operating system.
    Os(std::io::Error),
);

/// The pipeline's result.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// True when the error, or one it wraps, is a cancellation.
    pub fn is_cancelled(&self) -> bool {
        match self {
            Self::Cancelled(_) => true,
            Self::Context { source, .. } => source.is_cancelled(),
            _ => false,
        }
    }

    /// Wraps the error in a context.
    pub fn context(self, message: impl Into<String>) -> Self {
        Self::Context { message: message.into(), source: Box::new(self) }
    }
}

/// Contexts on results and options: `.context("reading the plate")?`.
pub trait Context<T> {
    /// Wraps an error (or a `None`) in `message`.
    fn context(self, message: impl Into<String>) -> Result<T>;
    /// Wraps an error (or a `None`) in the message `f` makes, made only on failure.
    fn with_context<S: Into<String>>(self, f: impl FnOnce() -> S) -> Result<T>;
}

impl<T, E: Into<Error>> Context<T> for std::result::Result<T, E> {
    fn context(self, message: impl Into<String>) -> Result<T> {
        self.map_err(|e| e.into().context(message))
    }
    fn with_context<S: Into<String>>(self, f: impl FnOnce() -> S) -> Result<T> {
        self.map_err(|e| e.into().context(f()))
    }
}

impl<T> Context<T> for Option<T> {
    fn context(self, message: impl Into<String>) -> Result<T> {
        self.ok_or_else(|| Error::Invalid(message.into()))
    }
    fn with_context<S: Into<String>>(self, f: impl FnOnce() -> S) -> Result<T> {
        self.ok_or_else(|| Error::Invalid(f().into()))
    }
}

/// Returns early with [`Error::Invalid`] made by `format!`.
#[macro_export]
macro_rules! bail {
    ($($arg:tt)*) => {
        return Err($crate::Error::Invalid(format!($($arg)*)))
    };
}

/// An [`Error::Invalid`] made by `format!`.
#[macro_export]
macro_rules! invalid {
    ($($arg:tt)*) => {
        $crate::Error::Invalid(format!($($arg)*))
    };
}

/// An error and its causes on one line, as the CLI prints it and the studio shows it:
/// `outer: inner: …`, a cause already in the line left out, newlines as spaces (without the
/// leading `error: `).
pub fn error_line(e: &(dyn std::error::Error + 'static)) -> String {
    let mut line = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let s = c.to_string();
        if !line.contains(&s) {
            line.push_str(": ");
            line.push_str(&s);
        }
        cause = c.source();
    }
    line.replace('\n', " ")
}
