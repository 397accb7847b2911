//! The hdr stage: bracketed 8-bit exposures → a linear [`RadianceMap`] (Debevec & Malik 1997
//! or Robertson et al. 2003 response recovery, then a weighted merge).

use std::path::{Path, PathBuf};
use std::time::Instant;

use inlay_hdr::exposure::{exposures_from_exif, parse_time, parse_times};
use inlay_hdr::merge::{MergeWeighting, FLAG_CLIPPED, FLAG_DARK, FLAG_GHOST};
use inlay_hdr::{
    merge, recover_response, Bracket, Exposure, MergeOptions, RadianceMap, Response, ResponseOptions,
};
use inlay_io::{ImageFormat, Layer};

use crate::{bail, Context, Observer, Result};

/// Most Robertson iterations (`--iterations`); it converges in tens.
pub const MAX_ROBERTSON_ITERATIONS: usize = 10_000;

/// Where the exposure times come from.
#[derive(Clone, Debug)]
pub enum Times {
    /// Each photo's EXIF: `t · (ISO/100) / N²`.
    Exif,
    /// A times file (`time` or `filename time` lines).
    File(PathBuf),
    /// One time per image, in image order.
    Values(Vec<f64>),
}

impl Times {
    /// Reads `--times` as given on a command line: nothing (EXIF), one file, or one value per
    /// image (`1/250` allowed).
    pub fn parse(args: &[String]) -> Result<Self> {
        if args.is_empty() {
            return Ok(Self::Exif);
        }
        if args.len() == 1 && (Path::new(&args[0]).is_file() || parse_time(&args[0]).is_none()) {
            return Ok(Self::File(PathBuf::from(&args[0])));
        }
        let mut v = Vec::with_capacity(args.len());
        for t in args {
            v.push(
                parse_time(t)
                    .with_context(|| format!("--times: {t:?} is not a positive time (e.g. 0.01 or 1/250)"))?,
            );
        }
        Ok(Self::Values(v))
    }

    /// Where the times came from, for the summary.
    pub fn source(&self) -> &'static str {
        match self {
            Self::Exif => "exif",
            Self::File(_) => "times file",
            Self::Values(_) => "command line",
        }
    }
}

/// What the hdr stage needs, validated.
#[derive(Clone, Debug)]
pub struct HdrSettings {
    /// The bracketed photos.
    pub images: Vec<PathBuf>,
    /// Their exposure times.
    pub times: Times,
    /// A response to use instead of recovering one.
    pub response: Option<Response>,
    /// Response recovery.
    pub recovery: ResponseOptions,
    /// Merge weighting.
    pub weighting: MergeWeighting,
    /// Align hand-held frames (median threshold bitmaps, Ward 2003).
    pub align: bool,
    /// Replace ghosts by the reference exposure.
    pub deghost: bool,
    /// Reference image of `deghost` (index in `images`).
    pub reference: Option<usize>,
}

impl HdrSettings {
    /// Settings with the stage's defaults: response recovered by Debevec's method, noise
    /// weighting, no alignment.
    pub fn new(images: Vec<PathBuf>, times: Times) -> Self {
        Self {
            images,
            times,
            response: None,
            recovery: ResponseOptions::default(),
            weighting: MergeWeighting::Noise,
            align: false,
            deghost: false,
            reference: None,
        }
    }

    /// Checks what can be checked before reading the images.
    pub fn validate(&self) -> Result<()> {
        if self.images.len() < inlay_hdr::bracket::MIN_EXPOSURES {
            bail!("need at least {} images, got {}", inlay_hdr::bracket::MIN_EXPOSURES, self.images.len());
        }
        if let Some(r) = self.reference {
            if r >= self.images.len() {
                bail!("--reference {r}: there are only {} images (indices from 0)", self.images.len());
            }
        }
        let o = &self.recovery;
        if !(o.lambda.is_finite() && o.lambda >= 0.0) {
            bail!("--lambda {}: must be finite and >= 0", o.lambda);
        }
        if o.samples == 0 {
            bail!("--samples 0: must be at least 1");
        }
        // Debevec's sample selection keeps a bin per sample: bounded like any sample count.
        inlay_core::limits::current()
            .check_samples("--samples", o.samples as u64)
            .map_err(|e| crate::Error::Invalid(e.to_string()))?;
        if !(1..=MAX_ROBERTSON_ITERATIONS).contains(&o.max_iterations) {
            bail!("--iterations {}: must be in 1..={MAX_ROBERTSON_ITERATIONS}", o.max_iterations);
        }
        Ok(())
    }
}

/// Reads a response JSON (`inlay hdr`'s `response.json`) and checks it.
pub fn read_response(path: &Path) -> Result<Response> {
    let text = inlay_io::read_text(path)?;
    let r: Response =
        serde_json::from_str(&text).with_context(|| format!("{}: not a response JSON", path.display()))?;
    r.validate().with_context(|| path.display().to_string())?;
    Ok(r)
}

/// The hdr stage's artifact and what made it.
pub struct HdrOutput {
    /// The radiance map with its flags.
    pub map: RadianceMap,
    /// The aligned, sorted bracket.
    pub bracket: Bracket,
    /// The response used.
    pub response: Response,
    /// True when the response was recovered here (not given).
    pub recovered: bool,
    /// Milliseconds spent loading, aligning, recovering and merging.
    pub timings_ms: [f64; 4],
}

fn display_name(p: &Path) -> String {
    p.to_string_lossy().to_string()
}

/// The exposure of each image.
fn exposures(s: &HdrSettings, names: &[String]) -> Result<Vec<f64>> {
    match &s.times {
        Times::Exif => {
            let mut exif = Vec::with_capacity(s.images.len());
            for p in &s.images {
                exif.push(
                    inlay_io::exif::read_exposure(p)
                        .context("give --times FILE or --times T1 T2 … instead")?,
                );
            }
            Ok(exposures_from_exif(names, &exif)?)
        }
        Times::File(path) => {
            let text = inlay_io::read_text(path)
                .with_context(|| format!("{}: cannot read times file", path.display()))?;
            let file = parse_times(&text).with_context(|| path.display().to_string())?;
            file.for_images(names).with_context(|| path.display().to_string())
        }
        Times::Values(v) => {
            if v.len() != names.len() {
                bail!("--times gives {} values for {} images", v.len(), names.len());
            }
            Ok(v.clone())
        }
    }
}

/// The exposure time of each of `s.images`, in their order, from `s.times` (as the stage reads
/// them).
pub fn exposure_times(s: &HdrSettings) -> Result<Vec<f64>> {
    let names: Vec<String> = s.images.iter().map(|p| display_name(p)).collect();
    exposures(s, &names)
}

/// Merges the bracket.
pub fn run(s: &HdrSettings, observer: &dyn Observer) -> Result<HdrOutput> {
    s.validate()?;
    let names: Vec<String> = s.images.iter().map(|p| display_name(p)).collect();
    let times = exposures(s, &names)?;
    let t0 = Instant::now();
    let mut frames = Vec::with_capacity(s.images.len());
    for (i, (p, &t)) in s.images.iter().zip(&times).enumerate() {
        frames.push(Exposure { name: display_name(p), image: inlay_io::read_rgb8(p)?, exposure: t });
        observer.progress("reading exposures", i + 1, s.images.len());
    }
    let load_ms = t0.elapsed().as_secs_f64() * 1e3;
    let mut bracket = Bracket::new(frames)?;
    let t0 = Instant::now();
    if s.align {
        bracket.align();
    }
    let align_ms = t0.elapsed().as_secs_f64() * 1e3;
    let t0 = Instant::now();
    let recovered = s.response.is_none();
    let response = match &s.response {
        Some(r) => r.clone(),
        None => recover_response(&bracket, &s.recovery)?,
    };
    let response_ms = t0.elapsed().as_secs_f64() * 1e3;
    let t0 = Instant::now();
    let map = merge(
        &bracket,
        &response,
        &MergeOptions { weighting: s.weighting, deghost: s.deghost, reference: s.reference },
    )?;
    let merge_ms = t0.elapsed().as_secs_f64() * 1e3;
    Ok(HdrOutput {
        map,
        bracket,
        response,
        recovered,
        timings_ms: [load_ms, align_ms, response_ms, merge_ms],
    })
}

/// `dir/stem.suffix` beside `out`.
pub fn sidecar(out: &Path, suffix: &str) -> PathBuf {
    let stem = out.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "radiance".into());
    out.with_file_name(format!("{stem}.{suffix}"))
}

/// Checks that `out` names a linear format (EXR, HDR, PFM) for a radiance map.
pub fn check_radiance_path(out: &Path) -> Result<ImageFormat> {
    let format = ImageFormat::from_path(out)?;
    if !format.is_linear() {
        bail!("{}: the radiance map must be .exr, .hdr or .pfm (linear)", out.display());
    }
    Ok(format)
}

/// Writes the radiance map: in an EXR with its flags as the `mask.clipped` / `mask.dark` /
/// `mask.ghost` channels; as `.hdr`/`.pfm` with a sidecar `<stem>.mask.png` (R clipped, G dark,
/// B ghost) when any pixel is flagged. An EXR gets its picture beside it (`<stem>.png`,
/// automatic exposure, [`crate::preview`]).
pub fn save(map: &RadianceMap, out: &Path) -> Result<SavedMap> {
    let mask = save_map(map, out)?;
    let picture = crate::preview::write_rgb_beside(
        out,
        &map.radiance,
        crate::preview::Look::Radiance(inlay_composite::PreviewExposure::Auto),
    )?;
    Ok(SavedMap { mask, picture })
}

/// The files [`save`] wrote besides the map.
#[derive(Clone, Debug, Default)]
pub struct SavedMap {
    /// The flags' sidecar picture (`.hdr`/`.pfm` with flagged pixels).
    pub mask: Option<PathBuf>,
    /// The tone-mapped picture beside an EXR.
    pub picture: Option<PathBuf>,
}

fn save_map(map: &RadianceMap, out: &Path) -> Result<Option<PathBuf>> {
    let format = check_radiance_path(out)?;
    let (w, h) = (map.radiance.width, map.radiance.height);
    if format == ImageFormat::Exr {
        let bit = |f: u8, b: u8| if f & b != 0 { 1.0f32 } else { 0.0 };
        let mask = Layer {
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
        };
        inlay_io::exr_io::write_exr_layers(out, &[inlay_io::Layer::rgb("beauty", &map.radiance), mask])?;
        return Ok(None);
    }
    inlay_io::write_rgb(out, &map.radiance)?;
    if map.flags.data.iter().all(|&f| f == 0) {
        return Ok(None);
    }
    let p = sidecar(out, "mask.png");
    let on = |f: u8, b: u8| if f & b != 0 { 255u8 } else { 0 };
    let img = map.flags.map(|&f| [on(f, FLAG_CLIPPED), on(f, FLAG_DARK), on(f, FLAG_GHOST)]);
    inlay_io::write_rgb8(&p, &img)?;
    Ok(Some(p))
}
