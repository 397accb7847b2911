//! `inlay studio`: the local web page on a project (`inlay_studio`).

use std::path::PathBuf;
use std::sync::atomic::Ordering;

use anyhow::Result;

/// Open the project in the studio: a local web page to click the local scene on the plate,
/// see it as a metric grid on the table, and run the stages with their progress.
///
/// Serves on 127.0.0.1 only, and prints the address with a per-run token; every request
/// needs it (a cookie after the first visit). Ctrl-C stops the server.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The project folder (with project.toml).
    pub project: PathBuf,
    /// Port on 127.0.0.1 (0: any free one).
    #[arg(long, default_value_t = 0)]
    pub port: u16,
    /// Do not open the page in a browser (`xdg-open`).
    #[arg(long)]
    pub no_open: bool,
}

/// Runs `inlay studio`.
pub fn run(a: Args) -> Result<()> {
    let settings = inlay_studio::StudioSettings::new(a.project.clone(), a.port)?;
    let interrupt = crate::util::interrupt_flag();
    let studio = inlay_studio::Studio::start(&settings)?;
    println!("inlay studio on {} — open {}", settings.project.display(), studio.url);
    println!("Ctrl-C stops it.");
    if !a.no_open {
        // A browser when the desktop has one; the address above works either way.
        let _ = std::process::Command::new("xdg-open")
            .arg(&studio.url)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn();
    }
    while !interrupt.load(Ordering::SeqCst) {
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    studio.stop()?;
    println!("stopped");
    Ok(())
}
