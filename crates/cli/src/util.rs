//! Shared CLI helpers: error reporting, Ctrl-C handling, progress bars.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Prints an error chain as one line: `error: outer: inner: …`.
pub fn report_error(e: &anyhow::Error) {
    let mut line = String::new();
    for (i, cause) in e.chain().enumerate() {
        let s = cause.to_string();
        if i > 0 {
            if line.contains(&s) {
                continue;
            }
            line.push_str(": ");
        }
        line.push_str(&s);
    }
    eprintln!("error: {}", line.replace('\n', " "));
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

/// Exit status of a run stopped by Ctrl-C.
pub const EXIT_INTERRUPTED: i32 = 130;
