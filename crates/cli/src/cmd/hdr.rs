//! `inlay hdr`: merge bracketed exposures into a linear HDR radiance map.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use inlay_hdr::exposure::{exposures_from_exif, parse_time, parse_times};
use inlay_hdr::merge::{MergeWeighting, FLAG_CLIPPED, FLAG_DARK, FLAG_GHOST};
use inlay_hdr::response::{DEFAULT_LAMBDA, DEFAULT_ROBERTSON_ITERATIONS, DEFAULT_SAMPLES};
use inlay_hdr::{
    merge, recover_response, Bracket, Exposure, MergeOptions, Response, ResponseMethod, ResponseOptions,
};
use inlay_io::{ImageFormat, Layer};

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

fn display_name(p: &Path) -> String {
    p.to_string_lossy().to_string()
}

fn sidecar(out: &Path, suffix: &str) -> PathBuf {
    let stem = out.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "radiance".into());
    out.with_file_name(format!("{stem}.{suffix}"))
}

/// The exposure of each image, from `--times` or EXIF.
fn exposures(args: &Args, names: &[String]) -> Result<(Vec<f64>, &'static str)> {
    if args.times.is_empty() {
        let mut exif = Vec::with_capacity(args.images.len());
        for p in &args.images {
            exif.push(
                inlay_io::exif::read_exposure(p).context("give --times FILE or --times T1 T2 … instead")?,
            );
        }
        return Ok((exposures_from_exif(names, &exif)?, "exif"));
    }
    let single_file = args.times.len() == 1
        && (Path::new(&args.times[0]).is_file() || parse_time(&args.times[0]).is_none());
    if single_file {
        let path = Path::new(&args.times[0]);
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("{}: cannot read times file", path.display()))?;
        let file = parse_times(&text).with_context(|| path.display().to_string())?;
        return Ok((file.for_images(names).with_context(|| path.display().to_string())?, "times file"));
    }
    let mut v = Vec::with_capacity(args.times.len());
    for t in &args.times {
        v.push(
            parse_time(t)
                .with_context(|| format!("--times: {t:?} is not a positive time (e.g. 0.01 or 1/250)"))?,
        );
    }
    if v.len() != names.len() {
        bail!("--times gives {} values for {} images", v.len(), names.len());
    }
    Ok((v, "command line"))
}

/// Runs the subcommand.
pub fn run(args: Args) -> Result<()> {
    let t_start = Instant::now();
    // Validate everything cheap before reading images.
    let format = ImageFormat::from_path(&args.out)?;
    if !format.is_linear() {
        bail!("{}: the radiance map must be .exr, .hdr or .pfm (linear)", args.out.display());
    }
    let method: ResponseMethod = args.method.parse()?;
    let weighting: MergeWeighting = args.weighting.parse()?;
    if args.images.len() < inlay_hdr::bracket::MIN_EXPOSURES {
        bail!("need at least {} images, got {}", inlay_hdr::bracket::MIN_EXPOSURES, args.images.len());
    }
    if let Some(r) = args.reference {
        if r >= args.images.len() {
            bail!("--reference {r}: there are only {} images (indices from 0)", args.images.len());
        }
    }
    let given: Option<Response> = match &args.response {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("{}: cannot read", p.display()))?;
            let r: Response = serde_json::from_str(&text)
                .with_context(|| format!("{}: not a response JSON", p.display()))?;
            r.validate().with_context(|| p.display().to_string())?;
            Some(r)
        }
        None => None,
    };
    let names: Vec<String> = args.images.iter().map(|p| display_name(p)).collect();
    let (times, source) = exposures(&args, &names)?;

    let t0 = Instant::now();
    let mut frames = Vec::with_capacity(args.images.len());
    for (p, &t) in args.images.iter().zip(&times) {
        frames.push(Exposure { name: display_name(p), image: inlay_io::read_rgb8(p)?, exposure: t });
    }
    let load_ms = t0.elapsed().as_secs_f64() * 1e3;
    let mut bracket = Bracket::new(frames)?;

    let t0 = Instant::now();
    if args.align {
        bracket.align();
    }
    let align_ms = t0.elapsed().as_secs_f64() * 1e3;

    let t0 = Instant::now();
    let recovered = given.is_none();
    let response = match given {
        Some(r) => r,
        None => recover_response(
            &bracket,
            &ResponseOptions {
                method,
                lambda: args.lambda,
                samples: args.samples,
                max_iterations: args.iterations,
            },
        )?,
    };
    let response_ms = t0.elapsed().as_secs_f64() * 1e3;

    let t0 = Instant::now();
    let map = merge(
        &bracket,
        &response,
        &MergeOptions { weighting, deghost: args.deghost, reference: args.reference },
    )?;
    let merge_ms = t0.elapsed().as_secs_f64() * 1e3;

    let t0 = Instant::now();
    let (w, h) = (map.radiance.width, map.radiance.height);
    let mut mask_path = None;
    if format == ImageFormat::Exr {
        let bit = |f: u8, b: u8| if f & b != 0 { 1.0f32 } else { 0.0 };
        inlay_io::exr_io::write_exr_layers(
            &args.out,
            &[
                Layer {
                    name: "beauty".into(),
                    channels: vec!["R".into(), "G".into(), "B".into()],
                    width: w,
                    height: h,
                    data: map.radiance.data.iter().flat_map(|p| p.to_array()).collect(),
                },
                Layer {
                    name: "mask".into(),
                    channels: vec!["clipped".into(), "dark".into(), "ghost".into()],
                    width: w,
                    height: h,
                    data: map
                        .flags
                        .data
                        .iter()
                        .flat_map(|&f| [bit(f, FLAG_CLIPPED), bit(f, FLAG_DARK), bit(f, FLAG_GHOST)])
                        .collect(),
                },
            ],
        )?;
    } else {
        inlay_io::write_rgb(&args.out, &map.radiance)?;
        if map.flags.data.iter().any(|&f| f != 0) {
            let p = sidecar(&args.out, "mask.png");
            let on = |f: u8, b: u8| if f & b != 0 { 255u8 } else { 0 };
            let img = map.flags.map(|&f| [on(f, FLAG_CLIPPED), on(f, FLAG_DARK), on(f, FLAG_GHOST)]);
            inlay_io::write_rgb8(&p, &img)?;
            mask_path = Some(p);
        }
    }
    let response_path = if recovered {
        let p = args.response_out.clone().unwrap_or_else(|| sidecar(&args.out, "response.json"));
        let json = serde_json::to_string_pretty(&response)?;
        inlay_io::write_atomic(&p, |f| {
            std::io::Write::write_all(f, (json + "\n").as_bytes()).map_err(|e| inlay_io::IoError::new(&p, e))
        })?;
        Some(p)
    } else {
        None
    };
    if let Some(p) = &args.plot {
        let img = inlay_hdr::plot::plot_response(&response, PLOT_SIZE.0, PLOT_SIZE.1);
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
            "mask": mask_path,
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
