//! `inlay demo`: a synthetic photo shoot run through the whole pipeline and checked against a
//! ground-truth render (`inlay_pipeline::demo`).

use std::path::PathBuf;

use anyhow::{bail, Result};

/// Run the whole pipeline on a synthetic photo shoot and compare it with the truth.
///
/// Needs no input files. Under a known procedural environment, inlay's renderer makes the
/// captures a user would take: chessboard photos from 6 viewpoints plus the reference view
/// (the background's viewpoint) through a distorting lens (Brown–Conrady, by resampling the
/// pinhole render), the plate (the reference view without board or object), and bracketed
/// 8-bit photos of a mirror ball from two directions 90° apart through a known S-shaped
/// response with a times file. It writes them as a project (`DIR/project.toml`, `DIR/capture/`)
/// and runs `inlay run DIR` on it (calibrate → hdr → probe → scene → insert, artifacts in
/// `DIR/out/`), renders the truth (the object really there, true light and lens) into
/// `DIR/truth/`, and reports the calibration, probe and final errors in `DIR/report.json`,
/// with `DIR/compare.png` (plate | final | truth | 4×|final − truth|).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output folder (the project folder).
    #[arg(long, default_value = "demo")]
    pub out: PathBuf,
    /// Samples per pixel of the insertion renders (default 64; 16 with `--video`).
    #[arg(long)]
    pub spp: Option<u32>,
    /// Width of the photos in pixels (height 3/4 of it): a multiple of 4 in 196..=4096.
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    /// Seed of every render of the shoot and the pipeline.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long, value_parser = crate::util::parse_threads)]
    pub threads: Option<usize>,
    /// The video demo instead (into OUT/video): a synthetic sequence shot along a camera
    /// path — a bouncing ball and a cloth falling onto a real box — through `inlay insert
    /// --frames`, against the truth ([`inlay_pipeline::demo::video`]).
    #[arg(long)]
    pub video: bool,
    /// With `--video`: the number of frames.
    #[arg(long, default_value_t = inlay_pipeline::demo::video::DEFAULT_FRAMES)]
    pub frames: u32,
    /// A real, textured box on the table beside a synthetic mirror ball, and how the pipeline
    /// knows it: `given` (its proxy with the true pose), `found` (by stereo on two key photos
    /// and registration of its model: the project's `[[real]]`), `unmodelled` (no proxy), or
    /// `none` (no box).
    #[arg(long, default_value = "none")]
    pub real_box: String,
    /// With `--video`: the insertion renders every K-th frame in full and reprojects the
    /// frames between (`inlay insert --interpolate K`); the report gives the share of pixels
    /// rendered and the errors, to compare with a run without it.
    #[arg(long, value_name = "K")]
    pub interpolate: Option<u32>,
}

/// Runs `inlay demo`.
pub fn run(a: Args) -> Result<()> {
    if !a.video && a.frames != inlay_pipeline::demo::video::DEFAULT_FRAMES {
        bail!("--frames is for the video demo: add --video");
    }
    if !a.video && a.interpolate.is_some() {
        bail!("--interpolate is for the video demo: add --video");
    }
    if a.interpolate == Some(0) {
        bail!("--interpolate K must be at least 1 (1: every frame rendered in full)");
    }
    let real_box = inlay_pipeline::demo::REAL_BOX_NAMES
        .lookup(&a.real_box)
        .map_err(|e| anyhow::anyhow!("--real-box: {e}"))?;
    if a.video && real_box != inlay_pipeline::demo::RealBox::None {
        bail!("--real-box is for the still demo (the video demo has its own real box)");
    }
    let settings = inlay_pipeline::demo::DemoSettings {
        out: a.out.clone(),
        spp: a.spp,
        width: a.width,
        seed: a.seed,
        threads: a.threads,
        frames: a.frames,
        real_box,
        interpolate: a.interpolate,
    };
    let observer = crate::util::Terminal::new();
    if a.video {
        inlay_pipeline::demo::video::run(&settings, &observer)?;
    } else {
        inlay_pipeline::demo::run(&settings, &observer)?;
    }
    Ok(())
}
