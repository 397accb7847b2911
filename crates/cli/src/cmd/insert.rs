//! `inlay insert`: put a scene's synthetic objects into its background photo by differential
//! rendering (Debevec 1998) or its attenuation variant (Karsch et al. 2011).

use std::path::PathBuf;

use anyhow::{bail, Result};
use inlay_composite::DEFAULT_WHITE_REFLECTANCE;
use inlay_composite::{CompositeMode, DEFAULT_CHANGE_SIGMA_PX};
use inlay_pipeline::insert::{Exposure, InsertSettings, SequenceSettings};

/// Insert the scene's synthetic objects into a photograph of the real scene (the plate).
///
/// Renders the local scene alone (`local`: the ground, no objects) and with the objects
/// (`objects`) using the same sample streams, so their difference is the objects' effect and not
/// noise, plus the objects' sub-pixel coverage (`mask`), then composites in linear radiance:
/// `differential`: `mask·objects + (1 − mask)·max(0, plate + objects − local)`;
/// `attenuation`: `mask·objects + (1 − mask)·plate·objects/local`. With a lens distortion in the
/// camera the CG layers (never the plate) are distorted to the plate, so plate pixels the objects
/// do not change stay as they were.
///
/// The change layer's Monte Carlo noise is smoothed away from the objects (`--smooth`, σ in
/// pixels). The scene's `local` key may give the ground as a polygon clicked on the plate
/// (`ground_pixels`, back-projected to the ground plane; the change is limited to it) and
/// `"albedo": "plate"` for a per-pixel ground albedo measured from the plate (one more render, of
/// a unit-albedo ground), so that shadows darken a textured ground in proportion.
///
/// The plate is `--background` or the scene's `plate` key (relative to the scene file); 8-bit
/// plates are sRGB-decoded (or through `--response`). It must have the camera's size. FINAL's
/// extension picks the format; an EXR final also gets a PNG beside it (sRGB, or through the
/// plate's response).
///
/// Sequences: `--frames A-B[:STEP]` runs the same insertion for every frame of the range, each
/// with its own plate, camera and sample streams (the frame number selects them), so a frame
/// rendered alone (`--frames 7-7`) is identical to frame 7 of a whole run. The plates, cameras
/// and frame range come from the scene's `sequence` key (README: plates as `frame_%04d.png` or a
/// video through `ffmpeg`; cameras from a camera-path file, e.g. `inlay track`'s, or from the
/// chessboard in each plate), or `--background` with `%04d`. OUT is then a directory: finals are
/// `OUT/frame_0001.exr` and `.png` (or OUT is a pattern such as `out/shot_%04d.png`), with
/// `final.mp4` (H.264, yuv420p) when the run has several frames and `ffmpeg` is installed, and
/// the per-frame camera report `cameras_A-B.json` (reprojection RMS of board-tracked frames,
/// jitter). Finished frames stay written when Ctrl-C stops the run.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scene file with the local scene (ground), the objects and the camera.
    pub scene: PathBuf,
    /// Background plate (default: the scene's `plate`). With --frames it replaces the scene's
    /// `sequence.plates`: a pattern with %04d, a video (through ffmpeg), or one image for all.
    #[arg(long)]
    pub background: Option<PathBuf>,
    /// The composite (.exr linear, also written as .png beside it; or .png/.jpg/.tif/.hdr/.pfm).
    /// With --frames: a directory, DIR/frame_0001.exr + .png per frame, DIR/final.mp4 (with
    /// ffmpeg, several frames) and the camera report DIR/cameras_A-B.json; or a pattern with
    /// %04d such as out/shot_%04d.png.
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub sampling: crate::util::Sampling,
    /// Seed of every sample stream, shared by both renders (default: the scene's `render.seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Worker threads (default: all cores).
    #[arg(long, value_parser = crate::util::parse_threads)]
    pub threads: Option<usize>,
    /// Also write local.exr, objects.exr, mask.exr, difference.exr (objects − local), change.exr
    /// (the change layer as composited: smoothed, limited, scaled, distorted) and
    /// contact_sheet.png here.
    #[arg(long, value_name = "DIR")]
    pub passes: Option<PathBuf>,
    /// Compositing: differential or attenuation.
    #[arg(long, default_value = "differential")]
    pub mode: String,
    /// Multiplies the rendered radiance to match the plate's exposure: a number, `auto` to
    /// estimate it from the plate and the local render over the ground (known albedo),
    /// `board` to measure it on the chessboard's white squares in the reference view
    /// (`--reference`, `--board`, `--square`, `--reflectance`; recorded in FINAL.exposure.json),
    /// or `exif`: the plate's relative exposure t·ISO/100/N² from its EXIF, which is the scale
    /// from an HDR merged by `inlay hdr` to a plate decoded through the same `--response`.
    /// Default: `exif` with --response, else 1. The summary reports the scale used and the
    /// ground albedo the plate implies at it (far from the scene's: the exposure or light is off).
    #[arg(long)]
    pub exposure: Option<String>,
    /// The flags of `--exposure board`.
    #[command(flatten)]
    pub board_exposure: BoardExposureArgs,
    /// σ in pixels of the Gaussian that smooths the change layer's noise over the pixels the
    /// objects do not cover (0 = off).
    #[arg(long, default_value_t = DEFAULT_CHANGE_SIGMA_PX)]
    pub smooth: f32,
    /// The camera response of an 8-bit plate (the `response.json` of `inlay hdr`): the plate is
    /// decoded through it instead of sRGB (relative radiance, so pair it with `--exposure auto`
    /// or a measured scale), and the 8-bit outputs are encoded through it.
    #[arg(long)]
    pub response: Option<PathBuf>,
    /// A smaller insertion for a quick try: this width in pixels (the height follows the
    /// camera's aspect unless --height is given). Camera, plate (box-averaged) and reference
    /// view are scaled together; the ground polygon stays where it was clicked.
    #[arg(long)]
    pub width: Option<u32>,
    /// A smaller insertion: this height in pixels (see --width).
    #[arg(long)]
    pub height: Option<u32>,
    /// A smaller insertion: both sides times this factor in (0, 1], e.g. 0.5.
    #[arg(long)]
    pub scale: Option<f64>,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    pub json: bool,
    /// Keep the checkpoint of the rendered layers (finished tiles, or an adaptive render's rows
    /// and sums, saved every ~2 s; removed once the frame is written) in DIR instead of beside
    /// OUT (`OUT.checkpoint/`; a sequence's `DIR/insert.frame_NNNN.checkpoint/`). The same
    /// command run again after a kill resumes from it, to the same bytes.
    #[arg(long, value_name = "DIR", conflicts_with = "no_checkpoint")]
    pub checkpoint: Option<PathBuf>,
    /// Save no checkpoint.
    #[arg(long)]
    pub no_checkpoint: bool,
    /// Sequence flags (`--frames`, `--fps`, `--no-video`).
    #[command(flatten)]
    pub sequence: SequenceArgs,
}

/// The flags of `inlay insert --frames`.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct SequenceArgs {
    /// Render the frames A to B (every STEP-th; e.g. 1-24, 5-5, 1-24:2) of a sequence; OUT is a
    /// directory (or a `%04d` pattern).
    #[arg(long, value_name = "A-B[:STEP]")]
    pub frames: Option<String>,
    /// Frames per second of `final.mp4` (default 24).
    #[arg(long)]
    pub fps: Option<f64>,
    /// Do not encode `final.mp4` even when ffmpeg is installed.
    #[arg(long)]
    pub no_video: bool,
    /// With one frame (`--frames F-F`): render only band I of N of its layers (objects, local,
    /// mask) into `OUT/frame_000F.tileI.exr`, zero elsewhere; `inlay merge` sums the N tiles
    /// into the frame's layers and `--layers` composites them, identical to the whole frame.
    #[arg(long, value_name = "I/N", conflicts_with = "layers")]
    pub tile: Option<String>,
    /// With one frame (`--frames F-F`): composite these layers (the merged tiles of `--tile`)
    /// instead of rendering.
    #[arg(long, value_name = "LAYERS.exr")]
    pub layers: Option<PathBuf>,
    /// With `--frames`: render every K-th frame of the range in full and make the frames
    /// between by reprojecting their layers through each frame's camera, rendering only the
    /// pixels reprojection cannot give (moving objects and where they shadow or reflect,
    /// glossy and mirror surfaces, disocclusions, edges). Each frame's share of pixels
    /// rendered is in the summary; `--passes` adds `rendered.png`. 1 = every frame in full.
    #[arg(long, value_name = "K", conflicts_with_all = ["tile", "layers"])]
    pub interpolate: Option<u32>,
}

/// The flags of `--exposure board`.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct BoardExposureArgs {
    /// With `--exposure board`: the reference view (the photo from the plate's viewpoint with
    /// the chessboard lying on the table, same exposure as the plate; linear EXR/HDR/PFM, or
    /// 8-bit decoded through sRGB or `--response`). Its pose is the camera's.
    #[arg(long, value_name = "REF")]
    pub reference: Option<PathBuf>,
    /// With `--exposure board`: the board's inner corners, COLSxROWS (as for `inlay calibrate`).
    #[arg(long, value_name = "COLSxROWS")]
    pub board: Option<String>,
    /// With `--exposure board`: the side of a square, metres.
    #[arg(long, value_name = "METRES")]
    pub square: Option<f64>,
    /// With `--exposure board`: the reflectance of the white squares.
    #[arg(long, default_value_t = DEFAULT_WHITE_REFLECTANCE)]
    pub reflectance: f32,
}

impl BoardExposureArgs {
    /// Checks the flags `--exposure board` needs.
    fn spec(&self) -> inlay_pipeline::Result<inlay_pipeline::board::BoardExposureSpec> {
        let missing = |m: &str| inlay_pipeline::Error::Invalid(m.to_string());
        let reference = self.reference.clone().ok_or_else(|| {
            missing("--exposure board needs --reference REF (the reference view with the chessboard)")
        })?;
        let board =
            self.board.as_deref().ok_or_else(|| missing("--exposure board needs --board COLSxROWS"))?;
        let square = self.square.ok_or_else(|| missing("--exposure board needs --square METRES"))?;
        let board = inlay_pipeline::calibrate::parse_board(board, square, "--board")?;
        inlay_pipeline::board::BoardExposureSpec::new(reference, board, self.reflectance)
    }
}

impl Args {
    /// The validated settings of the insertion.
    pub fn settings(&self) -> Result<InsertSettings> {
        let mut s = InsertSettings::new(self.scene.clone(), self.out.clone());
        s.background = self.background.clone();
        s.overrides =
            inlay_pipeline::settings::Overrides::flags(self.sampling.overrides(self.seed), self.threads);
        s.overrides.validate()?;
        s.passes = self.passes.clone();
        s.mode = CompositeMode::parse(&self.mode)?;
        s.exposure = match &self.exposure {
            Some(text) => Exposure::parse(text, || self.board_exposure.spec(), "--exposure")?,
            None => Exposure::default_for(self.response.is_some()),
        };
        s.smooth = self.smooth;
        s.checkpoint = crate::util::checkpointing(self.checkpoint.clone(), self.no_checkpoint);
        s.resize = inlay_pipeline::insert::Resize::new(self.width, self.height, self.scale)?;
        if let Some(p) = &self.response {
            s.response = Some(inlay_hdr::PlateResponse::new(&inlay_pipeline::hdr::read_response(p)?));
        }
        let q = &self.sequence;
        s.sequence = match &q.frames {
            None => {
                if q.tile.is_some() || q.layers.is_some() {
                    bail!("--tile and --layers work on one frame of a sequence: give --frames F-F");
                }
                if q.interpolate.is_some() {
                    bail!("--interpolate makes the frames between key frames: give --frames A-B");
                }
                inlay_io::ImageFormat::from_path(&self.out)?;
                None
            }
            Some(text) => {
                let frames =
                    inlay_scene::FrameRange::parse(text).map_err(|e| anyhow::anyhow!("--frames {e}"))?;
                if (q.tile.is_some() || q.layers.is_some()) && frames.first != frames.last {
                    bail!("--tile and --layers work on one frame: give --frames F-F (got {frames})");
                }
                if q.interpolate == Some(0) {
                    bail!("--interpolate K must be at least 1 (1: every frame rendered in full)");
                }
                let fps = q.fps.unwrap_or(24.0);
                if !(fps.is_finite() && fps > 0.0) {
                    bail!("--fps must be a positive number, got {fps}");
                }
                Some(SequenceSettings {
                    frames,
                    fps,
                    video: !q.no_video,
                    tile: q.tile.clone(),
                    layers: q.layers.clone(),
                    interpolate: q.interpolate,
                })
            }
        };
        Ok(s)
    }
}

/// Runs `inlay insert`.
pub fn run(a: Args) -> Result<()> {
    let settings = a.settings()?;
    let observer = crate::util::Terminal::new();
    let summary = inlay_pipeline::insert::run(&settings, &observer)?;
    if a.json {
        println!("{summary}");
    }
    Ok(())
}
