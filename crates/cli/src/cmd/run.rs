//! `inlay run PROJECT`: the whole pipeline on a project folder of raw captures, with every
//! stage's artifact kept and stages whose inputs did not change skipped.

use std::path::PathBuf;

use anyhow::Result;

/// Run calibrate → hdr → probe → scene → insert on a project folder.
///
/// PROJECT holds `project.toml` naming the raw captures (paths relative to the folder):
/// `plate`; `[calibrate]` with `images`, `reference`, `board` ("9x6"), `square` (metres) and
/// optionally `fix_k3`, `zero_tangent`, `fix_aspect`; one `[[ball]]` per mirror-ball view with
/// the bracketed `images` and a `times` file; `[probe]` with the ball's `circle` ("CX,CY,R"),
/// `rotate` (azimuth of the first ball photo's camera, degrees), `second_angle`, `width`;
/// `[scene]` with the ground (`ground_size`, `ground_albedo`), the synthetic `objects` (the
/// scene schema's, mesh paths relative to the project) and the render settings (`spp`, `seed`,
/// `max_depth`, `exposure`: a number, `auto`, or `board` to measure it on the reference view's
/// white squares of reflectance `board_reflectance`). Every artifact goes to `out` (default `out/`): camera.json,
/// ball_N.exr, env.exr, scene.json, final.exr/.png and passes/. Each stage stores a hash of
/// its input files and options beside its artifacts (`<stage>.stage.json`) and is skipped when
/// that hash and the artifacts are unchanged.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The project folder (holding project.toml).
    pub project: PathBuf,
    /// Run every stage even when its inputs did not change.
    #[arg(long)]
    pub force: bool,
    /// Samples per pixel of the insertion renders (default: the project's `scene.spp`).
    #[arg(long)]
    pub spp: Option<u32>,
    /// Worker threads (default: all cores).
    #[arg(long, value_parser = crate::util::parse_threads)]
    pub threads: Option<usize>,
}

/// Runs `inlay run`.
pub fn run(a: Args) -> Result<()> {
    let settings =
        inlay_pipeline::project::RunSettings { force: a.force, spp: a.spp, threads: a.threads, until: None };
    let observer = crate::util::Terminal::new();
    let reports = inlay_pipeline::project::run_project(&a.project, &settings, &observer)?;
    let ran = reports.iter().filter(|r| r.status == "ran").count();
    if ran == 0 {
        println!("run: every stage skipped (nothing changed); artifacts in {}", a.project.display());
    } else {
        let total: f64 = reports.iter().map(|r| r.seconds).sum();
        println!("run: {ran} of {} stages ran in {total:.2} s", reports.len());
    }
    Ok(())
}
