//! `inlay view`: a picture of any EXR.

use std::path::PathBuf;

use anyhow::Result;
use inlay_composite::PreviewExposure;
use inlay_pipeline::preview::ViewSettings;

/// Write an 8-bit picture of one layer of an EXR (a render, a radiance map, a probe, an
/// insertion's passes or layers).
///
/// Radiance is multiplied by `--exposure` and sRGB-encoded (clipped at 1); `auto` maps the
/// log-average luminance to middle grey 0.18 (Reinhard et al. 2002). Layers named `mask` or
/// `alpha` are drawn grey (white = covered), `difference` and `change` about mid-grey (darker =
/// darkened), `depth` from near (white) to far, `normal` as `0.5 + 0.5·n`. Every EXR an inlay
/// command writes already gets such a picture beside it (`NAME.png`).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The EXR.
    pub input: PathBuf,
    /// The picture (.png, .jpg, .tif).
    #[arg(long)]
    pub out: PathBuf,
    /// Radiance multiplier, or `auto`.
    #[arg(long, default_value = "auto")]
    pub exposure: String,
    /// The layer to show (default: the unnamed R, G, B channels, else the first layer); the
    /// printed line lists the file's layers.
    #[arg(long)]
    pub layer: Option<String>,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Runs the subcommand.
pub fn run(a: Args) -> Result<()> {
    let s = ViewSettings {
        input: a.input.clone(),
        out: a.out.clone(),
        exposure: PreviewExposure::parse(&a.exposure, "--exposure")?,
        layer: a.layer.clone(),
    };
    let r = inlay_pipeline::preview::view(&s)?;
    if a.json {
        println!("{}", serde_json::json!({"input": a.input, "out": a.out, "view": r}));
    } else {
        let layers: Vec<String> = r.layers.iter().map(|(l, c)| format!("{l} ({})", c.join(","))).collect();
        let exposure = r.exposure.map_or(String::new(), |e| format!(" at exposure {e:.4}"));
        println!(
            "{}: layer {} of {} ({}x{}){exposure}; layers: {}",
            a.out.display(),
            r.layer,
            a.input.display(),
            r.width,
            r.height,
            layers.join(", ")
        );
    }
    Ok(())
}
