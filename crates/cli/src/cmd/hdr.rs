//! `inlay hdr`: merge bracketed exposures into a linear HDR radiance map.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use inlay_hdr::merge::MergeWeighting;
use inlay_hdr::response::{DEFAULT_LAMBDA, DEFAULT_ROBERTSON_ITERATIONS, DEFAULT_SAMPLES};
use inlay_hdr::{ResponseMethod, ResponseOptions};
use inlay_pipeline::hdr::{HdrSettings, Times};

/// Width and height of the response plot, pixels.
const PLOT_SIZE: (usize, usize) = (640, 480);

/// Merge bracketed 8-bit exposures of a static scene into a linear radiance map.
///
/// Exposures come from `--times` (a times file with lines `time` or `filename time`, or one
/// value per image; `1/250` allowed) or else from each photo's EXIF as
/// `t · (ISO/100) / N²`. The camera response is recovered per channel (Debevec & Malik 1997 by
/// default, `--method robertson`) or read from `--response`; the recovered curve is written to
/// `--response-out` (default `<out stem>.response.json`). Pixels clipped (or black) in every
/// exposure are flagged: in the `mask.clipped` / `mask.dark` / `mask.ghost` channels of an EXR
/// output, or in a sidecar `<out stem>.mask.png` (R clipped, G dark, B ghost) for `.hdr`/`.pfm`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The bracketed photos (PNG, JPEG, TIFF; 8-bit), in any order.
    #[arg(required = true)]
    pub images: Vec<PathBuf>,
    /// Radiance map to write (.exr, .hdr or .pfm).
    #[arg(long)]
    pub out: PathBuf,
    /// Exposure times: one times file, or one value per image in image order.
    #[arg(long, num_args = 1..)]
    pub times: Vec<String>,
    /// Use this response curve (JSON written by an earlier run) instead of recovering one.
    #[arg(long)]
    pub response: Option<PathBuf>,
    /// Where to write the recovered response JSON (default `<out stem>.response.json`).
    #[arg(long)]
    pub response_out: Option<PathBuf>,
    /// Response recovery method: debevec or robertson.
    #[arg(long, default_value = "debevec")]
    pub method: String,
    /// Debevec smoothness λ.
    #[arg(long, default_value_t = DEFAULT_LAMBDA)]
    pub lambda: f64,
    /// Debevec sample pixels.
    #[arg(long, default_value_t = DEFAULT_SAMPLES)]
    pub samples: usize,
    /// Robertson iteration limit.
    #[arg(long, default_value_t = DEFAULT_ROBERTSON_ITERATIONS)]
    pub iterations: usize,
    /// Merge weighting: noise (inverse variance) or hat (Debevec's eq. 4).
    #[arg(long, default_value = "noise")]
    pub weighting: String,
    /// Align hand-held frames (median threshold bitmaps, Ward 2003).
    #[arg(long)]
    pub align: bool,
    /// Take pixels that disagree with the reference exposure from the reference alone.
    #[arg(long)]
    pub deghost: bool,
    /// Reference image for --deghost (index in the IMAGES list; default: best exposed).
    #[arg(long)]
    pub reference: Option<usize>,
    /// Write a PNG plot of the response curve.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Runs the subcommand.
pub fn run(args: Args) -> Result<()> {
    let t_start = Instant::now();
    // Validate everything cheap before reading images.
    inlay_pipeline::hdr::check_radiance_path(&args.out)?;
    inlay_pipeline::check_outputs([args.out.as_path()].into_iter().chain(args.plot.as_deref()), None)?;
    let method: ResponseMethod = args.method.parse()?;
    let weighting: MergeWeighting = args.weighting.parse()?;
    let mut s = HdrSettings::new(args.images.clone(), Times::parse(&args.times)?);
    s.recovery = ResponseOptions {
        method,
        lambda: args.lambda,
        samples: args.samples,
        max_iterations: args.iterations,
    };
    s.weighting = weighting;
    s.align = args.align;
    s.deghost = args.deghost;
    s.reference = args.reference;
    s.validate()?;
    s.response = args.response.as_deref().map(inlay_pipeline::hdr::read_response).transpose()?;
    let source = s.times.source();
    let observer = crate::util::Terminal::new();
    let made = inlay_pipeline::hdr::run(&s, &observer)?;
    drop(observer);
    let (map, bracket, response, recovered) = (&made.map, &made.bracket, &made.response, made.recovered);
    let [load_ms, align_ms, response_ms, merge_ms] = made.timings_ms;

    let t0 = Instant::now();
    let (w, h) = (map.radiance.width, map.radiance.height);
    let saved = inlay_pipeline::hdr::save(map, &args.out)?;
    let response_path = if recovered {
        let p = args
            .response_out
            .clone()
            .unwrap_or_else(|| inlay_pipeline::hdr::sidecar(&args.out, "response.json"));
        inlay_pipeline::write_json(&p, response)?;
        Some(p)
    } else {
        None
    };
    if let Some(p) = &args.plot {
        let img = inlay_hdr::plot::plot_response(response, PLOT_SIZE.0, PLOT_SIZE.1);
        inlay_io::write_rgb8(p, &img)?;
    }
    let write_ms = t0.elapsed().as_secs_f64() * 1e3;
    if args.json {
        let frames: Vec<serde_json::Value> = bracket
            .frames
            .iter()
            .map(|f| {
                serde_json::json!({
                    "image": f.exposure.name,
                    "exposure": f.exposure.exposure,
                    "offset": [f.offset.0, f.offset.1],
                })
            })
            .collect();
        let summary = serde_json::json!({
            "out": args.out,
            "width": w,
            "height": h,
            "exposure_source": source,
            "frames": frames,
            "response": {
                "method": response.method.name(),
                "recovered": recovered,
                "lambda": response.lambda,
                "samples": response.samples,
                "iterations": response.iterations,
                "path": response_path,
            },
            "weighting": args.weighting,
            "stats": map.stats,
            "mask": saved.mask,
            "picture": saved.picture,
            "plot": args.plot,
            "timings_ms": {
                "load": load_ms, "align": align_ms, "response": response_ms, "merge": merge_ms,
                "write": write_ms, "total": t_start.elapsed().as_secs_f64() * 1e3,
            },
        });
        println!("{summary}");
    } else {
        println!(
            "{}: {w}x{h} from {} exposures ({source}); response {} ({}); {} clipped, {} dark, {} ghost pixels",
            args.out.display(),
            bracket.len(),
            response.method.name(),
            if recovered { "recovered" } else { "given" },
            map.stats.clipped_pixels,
            map.stats.dark_pixels,
            map.stats.ghost_pixels
        );
    }
    Ok(())
}
