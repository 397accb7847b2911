//! `inlay render`: render a scene file to an image.

use std::path::PathBuf;

use anyhow::{bail, Result};

/// Render a scene (JSON or TOML) with the path tracer.
///
/// The output format follows OUT's extension: `.exr` (float32; all requested passes as layers),
/// `.hdr`, `.pfm` (linear), `.png`/`.jpg` (sRGB-encoded, clipped). With a non-EXR output, extra
/// passes go to `<OUT stem>.passes.exr`. Ctrl-C stops the render and writes what is finished to
/// `<OUT stem>.partial.<ext>`. Finished tiles are kept in `OUT.checkpoint/` as the render goes:
/// the same command run again after a kill (SIGKILL included) or Ctrl-C resumes, to the same
/// bytes; a checkpoint made with other settings is replaced.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scene file (inlay's schema; the benchmark interchange files load unchanged).
    pub scene: PathBuf,
    /// Output image.
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub sampling: crate::util::Sampling,
    /// Seed of every sample stream (default: the scene's `render.seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Worker threads (default: all cores). The image does not depend on it.
    #[arg(long, value_parser = crate::util::parse_threads)]
    pub threads: Option<usize>,
    /// Output width; K is scaled to keep the field of view (give --height too).
    #[arg(long, requires = "height")]
    pub width: Option<u32>,
    /// Output height.
    #[arg(long, requires = "width")]
    pub height: Option<u32>,
    /// Comma-separated passes: beauty, alpha, mask, depth, normal, albedo.
    #[arg(long, default_value = "beauty")]
    pub passes: String,
    /// Frame number (video): selects the sample streams, so a frame rendered alone equals the
    /// same frame of a whole sequence; places animated objects at that frame (moving over
    /// `render.shutter` for motion blur) and fills `%04d` in mesh paths with it.
    #[arg(long, default_value_t = 0)]
    pub frame: u32,
    /// Render only tile I of N (1-based; N horizontal bands aligned to the 16-pixel tile
    /// grid) into a full-size image that is zero elsewhere; `inlay merge` sums the tiles into
    /// the frame, identical to rendering it whole.
    #[arg(long, value_name = "I/N")]
    pub tile: Option<String>,
    /// Keep the checkpoint (finished tiles, saved every ~2 s as the render goes; removed once
    /// OUT is written) in DIR instead of beside OUT (`OUT.checkpoint/`). The same command run
    /// again after a kill resumes from it, to the same bytes.
    #[arg(long, value_name = "DIR", conflicts_with = "no_checkpoint")]
    pub checkpoint: Option<PathBuf>,
    /// Save no checkpoint.
    #[arg(long)]
    pub no_checkpoint: bool,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Runs `inlay render`.
pub fn run(a: Args) -> Result<()> {
    let size = match (a.width, a.height) {
        (Some(w), Some(h)) => Some((w, h)),
        _ => None,
    };
    let settings = inlay_pipeline::render::RenderSettings {
        scene: a.scene.clone(),
        out: a.out.clone(),
        passes: inlay_pipeline::render::parse_passes(&a.passes)?,
        overrides: inlay_pipeline::settings::Overrides::flags(a.sampling.overrides(a.seed), a.threads),
        size,
        frame: a.frame,
        tile: a.tile.clone(),
        checkpoint: crate::util::checkpointing(a.checkpoint.clone(), a.no_checkpoint),
    };
    settings.overrides.validate()?;
    let observer = crate::util::Terminal::new();
    let r = inlay_pipeline::render::render_file(&settings, &observer)?;
    drop(observer);
    if a.json {
        let j = serde_json::json!({
            "scene": a.scene, "out": r.out, "width": r.width, "height": r.height,
            "spp": r.spp, "mean_spp": r.mean_spp, "render_s": r.render_s, "build_s": r.build_s, "samples_per_s": r.samples_per_s,
            "complete": r.complete,
        });
        println!("{j}");
    }
    let names: Vec<String> = r.out.iter().map(|p| p.display().to_string()).collect();
    if !r.complete {
        bail!(inlay_pipeline::Error::Cancelled(format!(
            "interrupted: wrote the finished tiles to {}{}",
            names.join(", "),
            inlay_pipeline::checkpoint::resume_hint(r.checkpoint.as_deref())
        )));
    }
    let spp = if r.mean_spp < r.spp as f64 {
        format!("{:.1} spp on average (at most {})", r.mean_spp, r.spp)
    } else {
        format!("{} spp", r.spp)
    };
    eprintln!(
        "rendered {}x{} at {spp} in {:.2} s ({:.2} M samples/s): wrote {}",
        r.width,
        r.height,
        r.render_s,
        r.samples_per_s / 1e6,
        names.join(", ")
    );
    Ok(())
}
