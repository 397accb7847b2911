//! inlay studio: a local web page to drive a project by eye, served by the inlay binary on
//! this machine's loopback and built on the `pipeline` library.
//!
//! The page shows the plate, lets the user click the local scene's outline on it (click to
//! add a point, drag to move one, Delete to remove the selected one), shows that outline
//! back-projected onto the table as a metric grid through the calibrated lens, lists the
//! stages with their state and runs the pipeline with its progress streamed to the page
//! (server-sent events) and a button to stop it. All state lives in the project's files:
//! the outline is saved as `project.toml`'s `[scene.local] ground_pixels`, and a reload, or
//! an edit of `project.toml` by hand, shows the same state.
//!
//! Its Captures panel lists the raw captures with their status: each chessboard view with the
//! corners the calibrate stage's detector finds in it and the world axes (X red, Y green, Z
//! blue) through that view's calibrated pose, the ball brackets with their exposure times,
//! the ball photos, the real objects' photos; every stage has a button that runs the project
//! up to it, with its progress, its log and its error as the CLI's one line. Its Light panel
//! shows the first ball photo with the ball's circle (dragged to correct it, saved as
//! `probe.circle`), the unwrapped probe with the lights extracted from it, and the probe's
//! turn about +Z (`probe.rotate`) with a live preview. "Add mesh" adds an OBJ, PLY or glTF
//! file from inside the project folder as an object.
//!
//! It is a server, so: it listens on 127.0.0.1 only; every request needs the per-run token
//! (given in the URL once, a cookie after that); a `Host` that is not a loopback name or an
//! `Origin` that is not the page's own is refused (DNS rebinding, cross-site requests); files
//! are served only from inside the project (canonicalised; `..`, absolute paths and symlinks
//! that leave it are refused); request bodies are limited to [`MAX_BODY_BYTES`]; a malformed
//! request gets a 4xx with a message.
#![deny(missing_docs)]

mod api;
mod assets;
mod captures;
pub mod geometry;
mod light;
mod meshes;
mod security;

pub use api::{PREVIEW_PASSES, PREVIEW_WIDTH};

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

use tokio::sync::{broadcast, oneshot};

/// Largest request body accepted (bytes); a larger one gets 413.
pub const MAX_BODY_BYTES: usize = 256 * 1024;

/// Events kept for a page that connects late.
const EVENT_BUFFER: usize = 1024;

/// What the studio needs, validated.
#[derive(Clone, Debug)]
pub struct StudioSettings {
    /// The project folder (with `project.toml`).
    pub project: PathBuf,
    /// Port on 127.0.0.1 (0: any free one).
    pub port: u16,
}

/// Why the studio could not start or stopped.
#[derive(Debug, thiserror::Error)]
pub enum StudioError {
    /// The project folder is not usable.
    #[error("{0}")]
    Project(String),
    /// The port could not be bound.
    #[error("cannot listen on 127.0.0.1:{port}: {source}")]
    Bind {
        /// The port asked for.
        port: u16,
        /// Why.
        source: std::io::Error,
    },
    /// The system's random source failed (the token).
    #[error("cannot make a token: {0}")]
    Token(String),
    /// The server's runtime failed.
    #[error("server: {0}")]
    Serve(String),
}

impl StudioSettings {
    /// Checks that the project folder exists and holds a valid `project.toml`.
    pub fn new(project: PathBuf, port: u16) -> Result<Self, StudioError> {
        let dir = std::fs::canonicalize(&project)
            .map_err(|e| StudioError::Project(format!("{}: {e}", project.display())))?;
        if !dir.is_dir() {
            return Err(StudioError::Project(format!("{}: not a folder", project.display())));
        }
        inlay_pipeline::project::Project::load(&dir).map_err(|e| StudioError::Project(e.to_string()))?;
        Ok(Self { project: dir, port })
    }
}

/// The server's shared state.
pub(crate) struct AppState {
    /// The project folder, canonical.
    pub root: PathBuf,
    /// The per-run token.
    pub token: String,
    /// The port the server listens on.
    pub port: u16,
    /// Progress events of runs, as JSON text.
    pub events: broadcast::Sender<String>,
    /// The cancel flag of the run under way.
    pub running: Mutex<Option<Arc<AtomicBool>>>,
    /// The cancel flag of the preview under way (a new one cancels it).
    pub preview: Mutex<Option<Arc<AtomicBool>>>,
}

/// A running studio: its address, and a handle to stop it.
pub struct Studio {
    /// The page's address with the token (`http://127.0.0.1:PORT/?token=…`).
    pub url: String,
    /// The port it listens on.
    pub port: u16,
    /// The per-run token.
    pub token: String,
    stop: Option<oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<Result<(), StudioError>>>,
}

impl Studio {
    /// Binds 127.0.0.1:`port` and serves the project on a thread of its own.
    pub fn start(settings: &StudioSettings) -> Result<Self, StudioError> {
        let token = new_token()?;
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .map_err(|e| StudioError::Serve(e.to_string()))?;
        let std_listener = std::net::TcpListener::bind(("127.0.0.1", settings.port))
            .map_err(|source| StudioError::Bind { port: settings.port, source })?;
        std_listener.set_nonblocking(true).map_err(|e| StudioError::Serve(e.to_string()))?;
        let port = std_listener.local_addr().map_err(|e| StudioError::Serve(e.to_string()))?.port();
        let (events, _) = broadcast::channel(EVENT_BUFFER);
        let state = Arc::new(AppState {
            root: settings.project.clone(),
            token: token.clone(),
            port,
            events,
            running: Mutex::new(None),
            preview: Mutex::new(None),
        });
        let (stop_tx, stop_rx) = oneshot::channel::<()>();
        let thread = std::thread::Builder::new()
            .name("inlay-studio".into())
            .spawn(move || {
                runtime.block_on(async move {
                    let listener = tokio::net::TcpListener::from_std(std_listener)
                        .map_err(|e| StudioError::Serve(e.to_string()))?;
                    let app = api::router(state);
                    // On stop the server future is dropped, and with the runtime every open
                    // connection (the pages' event streams never end on their own).
                    tokio::select! {
                        r = std::future::IntoFuture::into_future(axum::serve(listener, app)) => r.map_err(|e| StudioError::Serve(e.to_string())),
                        _ = stop_rx => Ok(()),
                    }
                })
            })
            .map_err(|e| StudioError::Serve(e.to_string()))?;
        Ok(Self {
            url: format!("http://127.0.0.1:{port}/?token={token}"),
            port,
            token,
            stop: Some(stop_tx),
            thread: Some(thread),
        })
    }

    /// Stops the server and waits for it.
    pub fn stop(mut self) -> Result<(), StudioError> {
        self.shutdown()
    }

    /// Waits until the server ends (it ends on [`Studio::stop`] or a failure).
    pub fn wait(mut self) -> Result<(), StudioError> {
        match self.thread.take() {
            Some(t) => t.join().map_err(|_| StudioError::Serve("the server thread panicked".into()))?,
            None => Ok(()),
        }
    }

    fn shutdown(&mut self) -> Result<(), StudioError> {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        match self.thread.take() {
            Some(t) => t.join().map_err(|_| StudioError::Serve("the server thread panicked".into()))?,
            None => Ok(()),
        }
    }
}

impl Drop for Studio {
    fn drop(&mut self) {
        let _ = self.shutdown();
    }
}

/// 128 random bits from the system, as hex.
fn new_token() -> Result<String, StudioError> {
    let mut bytes = [0u8; 16];
    getrandom::fill(&mut bytes).map_err(|e| StudioError::Token(e.to_string()))?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// `p` resolved inside `root`: relative, no `..`, and after following symlinks still inside.
pub(crate) fn inside(root: &Path, p: &str) -> Option<PathBuf> {
    let rel = Path::new(p);
    if p.is_empty()
        || rel.is_absolute()
        || !rel.components().all(|c| matches!(c, std::path::Component::Normal(_)))
    {
        return None;
    }
    let full = std::fs::canonicalize(root.join(rel)).ok()?;
    full.starts_with(root).then_some(full)
}
