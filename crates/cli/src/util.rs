//! Shared CLI helpers: error reporting, Ctrl-C handling, progress bars.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Prints an error chain as one line: `error: outer: inner: …`.
pub fn report_error(e: &anyhow::Error) {
    eprintln!("error: {}", inlay_pipeline::error_line(e.as_ref()));
}

/// A flag set when the user presses Ctrl-C (installed once per process).
pub fn interrupt_flag() -> Arc<AtomicBool> {
    static FLAG: std::sync::OnceLock<Arc<AtomicBool>> = std::sync::OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let f = flag.clone();
        // If a handler cannot be installed (already set elsewhere), Ctrl-C keeps its default.
        let _ = ctrlc::set_handler(move || f.store(true, Ordering::SeqCst));
        flag
    })
    .clone()
}

/// A progress bar on stderr (hidden when stderr is not a terminal).
pub fn progress_bar(len: u64, what: &str) -> indicatif::ProgressBar {
    let pb = indicatif::ProgressBar::new(len);
    let style = indicatif::ProgressStyle::with_template(&format!(
        "{what} [{{elapsed_precise}}] {{wide_bar}} {{pos}}/{{len}} ({{eta}}) {{msg}}"
    ))
    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar());
    pb.set_style(style);
    pb
}

/// The terminal's observer: one progress bar on stderr (hidden when stderr is not a
/// terminal), notes printed above it, Ctrl-C as the cancellation.
pub struct Terminal {
    bar: indicatif::ProgressBar,
    cancel: Arc<AtomicBool>,
}

impl Terminal {
    /// A terminal observer with Ctrl-C installed.
    pub fn new() -> Self {
        Self { bar: progress_bar(0, "work"), cancel: interrupt_flag() }
    }
}

impl Drop for Terminal {
    fn drop(&mut self) {
        self.bar.finish_and_clear();
    }
}

impl inlay_pipeline::Observer for Terminal {
    fn progress(&self, what: &str, done: usize, total: usize) {
        self.bar.set_message(what.to_string());
        self.bar.set_length(total as u64);
        self.bar.set_position(done as u64);
    }
    fn note(&self, line: &str) {
        self.bar.suspend(|| eprintln!("{line}"));
    }
    fn status(&self, line: &str) {
        self.bar.suspend(|| println!("{line}"));
    }
    fn cancel_flag(&self) -> &AtomicBool {
        &self.cancel
    }
}

/// Installs the process's resource limits: the defaults, with `INLAY_LIMITS` applied.
pub fn install_limits() -> anyhow::Result<()> {
    let mut limits = inlay_core::Limits::default();
    if let Some(spec) = std::env::var_os("INLAY_LIMITS") {
        let spec = spec.to_str().ok_or_else(|| anyhow::anyhow!("INLAY_LIMITS is not UTF-8"))?;
        limits = limits.with_spec(spec).map_err(|e| anyhow::anyhow!("INLAY_LIMITS: {e}"))?;
    }
    inlay_core::limits::install(limits);
    Ok(())
}

/// Prints a command-line usage error as one `error:` line with a hint, and exits 2; help
/// and version requests print in full and exit 0.
pub fn exit_usage(e: clap::Error) -> ! {
    use clap::error::ErrorKind;
    if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion)
        || e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
    {
        let _ = e.print();
        std::process::exit(if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
            2
        } else {
            0
        });
    }
    eprintln!("error: {} (see '{} --help')", usage_line(&e.render().to_string()), command_path());
    std::process::exit(2);
}

/// clap's message without its usage block and tips, joined into one line.
fn usage_line(rendered: &str) -> String {
    let mut parts = Vec::new();
    for line in rendered.lines() {
        let t = line.trim();
        if t.starts_with("Usage:") || t.starts_with("For more information") {
            break;
        }
        if t.is_empty() {
            continue;
        }
        match t.strip_prefix("tip:") {
            Some(tip) => parts.push(format!("; {}", tip.trim())),
            None => parts.push(format!(" {}", t.strip_prefix("error:").unwrap_or(t).trim())),
        }
    }
    parts.concat().trim_start().to_string()
}

/// `inlay` or `inlay SUBCOMMAND`, for the hint after a usage error.
fn command_path() -> String {
    use clap::CommandFactory;
    let names: Vec<String> =
        crate::Cli::command().get_subcommands().map(|c| c.get_name().to_string()).collect();
    match std::env::args().skip(1).find(|a| !a.starts_with('-')) {
        Some(sub) if names.contains(&sub) => format!("inlay {sub}"),
        _ => "inlay".to_string(),
    }
}

/// Parses `--threads N`: at least 1, within the `threads` limit, clamped to the machine's
/// cores with a note.
pub fn parse_threads(s: &str) -> Result<usize, String> {
    let n: u64 = s.trim().parse().map_err(|_| format!("{s:?} is not a whole number"))?;
    if n == 0 {
        return Err("must be at least 1".into());
    }
    let (n, note) = inlay_core::limits::current().threads(n).map_err(|e| e.to_string())?;
    if let Some(note) = note {
        eprintln!("note: {note}");
    }
    Ok(n)
}

/// Exit status of a run stopped by Ctrl-C.
pub const EXIT_INTERRUPTED: i32 = 130;

/// `--checkpoint DIR` / `--no-checkpoint` as the pipeline's setting (default: beside the output).
pub fn checkpointing(
    dir: Option<std::path::PathBuf>,
    off: bool,
) -> inlay_pipeline::checkpoint::Checkpointing {
    use inlay_pipeline::checkpoint::Checkpointing;
    match (dir, off) {
        (_, true) => Checkpointing::Off,
        (Some(d), false) => Checkpointing::In(d),
        (None, false) => Checkpointing::Beside,
    }
}

/// How many samples a render takes: by default until the noise target is met.
#[derive(clap::Args, Debug, Clone)]
pub struct Sampling {
    /// Samples per pixel. Alone: a fixed count, every pixel takes N. With --noise: the most a
    /// pixel takes (default: the scene's `render.spp`).
    #[arg(long, value_name = "N")]
    pub spp: Option<u32>,
    /// Noise target (default: the scene's `render.noise`, else 0.05): a pixel stops once the
    /// estimated error of its luminance (from two halves of its samples, as Cycles does) is at
    /// most this fraction of its luminance (of the composite, with `insert`; dark pixels
    /// against a floor of 5 % of the environment's mean luminance). 0 = a fixed count. In an
    /// insertion, pixels whose paths never meet an object have no change to estimate and stop
    /// at --min-spp.
    #[arg(long, value_name = "E")]
    pub noise: Option<f64>,
    /// Samples every pixel takes before the noise is measured (default: the scene's
    /// `render.min_spp`, else 4).
    #[arg(long, value_name = "N")]
    pub min_spp: Option<u32>,
}

impl Sampling {
    /// The overrides these flags make (with the seed).
    pub fn overrides(&self, seed: Option<u64>) -> inlay_scene::RenderOverrides {
        inlay_scene::RenderOverrides {
            spp: self.spp,
            seed,
            noise: self.noise,
            min_spp: self.min_spp,
            ..Default::default()
        }
    }
}
