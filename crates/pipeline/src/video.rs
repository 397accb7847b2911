//! Video through the `ffmpeg` command (when installed): frames out of a video file, and an
//! H.264 MP4 out of numbered PNGs. inlay links no codec; without `ffmpeg` these fail with a
//! message naming the file.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use crate::{bail, Context, Result};

/// The `ffmpeg` command (the `INLAY_FFMPEG` environment variable overrides it, e.g. for a
/// build outside `PATH`, or a name that does not exist to test the absent case).
pub fn ffmpeg_command() -> String {
    std::env::var("INLAY_FFMPEG").unwrap_or_else(|_| "ffmpeg".to_string())
}

/// True when `ffmpeg -version` runs.
pub fn ffmpeg_available() -> bool {
    Command::new(ffmpeg_command())
        .arg("-version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .map(|s| s.success())
        .unwrap_or(false)
}

/// Runs ffmpeg with `args` (quiet, overwriting); the error carries ffmpeg's last stderr line.
fn run_ffmpeg(args: &[String], what: &str) -> Result<()> {
    let out = Command::new(ffmpeg_command())
        .args(["-hide_banner", "-loglevel", "error", "-nostdin", "-y"])
        .args(args)
        .output()
        .with_context(|| format!("{what}: cannot run `{}`", ffmpeg_command()))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let last = err.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("no message");
        bail!("{what}: ffmpeg failed ({}): {last}", out.status);
    }
    Ok(())
}

/// Frames taken out of a video file on demand, as PNGs in a private temporary folder
/// (removed when dropped).
pub struct VideoFrames {
    video: PathBuf,
    first_frame: u32,
    dir: PathBuf,
}

impl VideoFrames {
    /// Checks that the video exists and ffmpeg is installed.
    pub fn open(video: &Path, first_frame: u32) -> Result<Self> {
        if !video.is_file() {
            bail!("the video {} does not exist", video.display());
        }
        if !ffmpeg_available() {
            bail!(
                "the plates are a video ({}): reading it needs the `ffmpeg` command, which is not installed \
                 (install ffmpeg, or give the plates as numbered images, e.g. plates/frame_%04d.png)",
                video.display()
            );
        }
        let dir = std::env::temp_dir().join(format!(
            "inlay-video-{}-{}",
            std::process::id(),
            video.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()
        ));
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        Ok(Self { video: video.to_path_buf(), first_frame, dir })
    }

    /// The PNG of `frame` (extracted on first use); an error names the video and the frame.
    pub fn frame(&self, frame: u32) -> Result<PathBuf> {
        let Some(index) = frame.checked_sub(self.first_frame) else {
            bail!(
                "{}: frame {frame} comes before the video's first frame ({})",
                self.video.display(),
                self.first_frame
            );
        };
        let out = self.dir.join(format!("frame_{frame:04}.png"));
        if out.is_file() {
            return Ok(out);
        }
        let what = format!("{} frame {frame}", self.video.display());
        run_ffmpeg(
            &[
                "-i".into(),
                self.video.to_string_lossy().into_owned(),
                "-vf".into(),
                format!("select=eq(n\\,{index})"),
                "-vsync".into(),
                "0".into(),
                "-frames:v".into(),
                "1".into(),
                "-pix_fmt".into(),
                "rgb24".into(),
                out.to_string_lossy().into_owned(),
            ],
            &what,
        )?;
        if !out.is_file() {
            bail!("{what}: the video has no such frame (it is shorter)");
        }
        Ok(out)
    }
}

impl VideoFrames {
    /// Extracts every frame at once; returns (frame number, PNG) in order.
    pub fn all(&self) -> Result<Vec<(u32, PathBuf)>> {
        let what = self.video.display().to_string();
        run_ffmpeg(
            &[
                "-i".into(),
                self.video.to_string_lossy().into_owned(),
                "-vsync".into(),
                "0".into(),
                "-start_number".into(),
                self.first_frame.to_string(),
                "-pix_fmt".into(),
                "rgb24".into(),
                self.dir.join("frame_%04d.png").to_string_lossy().into_owned(),
            ],
            &what,
        )?;
        let mut frames = Vec::new();
        let mut f = self.first_frame;
        loop {
            let p = self.dir.join(format!("frame_{f:04}.png"));
            if !p.is_file() {
                break;
            }
            frames.push((f, p));
            f += 1;
        }
        if frames.is_empty() {
            bail!("{what}: ffmpeg found no frames in the video");
        }
        Ok(frames)
    }
}

impl Drop for VideoFrames {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// Encodes `pngs` (in order, all the same size) as an H.264 MP4 (yuv420p, so players accept
/// it; odd sizes are padded by one pixel) at `fps`, written through a temporary file and a
/// rename.
pub fn encode_mp4(pngs: &[PathBuf], fps: f64, out: &Path) -> Result<()> {
    if pngs.is_empty() {
        bail!("{}: no frames to encode", out.display());
    }
    let dir = out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    // ffmpeg's image reader wants consecutive numbers: link (or copy) the frames in order.
    let stage = dir.join(format!(".mp4-frames.{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&stage);
    std::fs::create_dir_all(&stage).with_context(|| format!("creating {}", stage.display()))?;
    let result = (|| {
        for (i, p) in pngs.iter().enumerate() {
            let q = stage.join(format!("{:06}.png", i + 1));
            let abs = std::fs::canonicalize(p).with_context(|| format!("{}: cannot read", p.display()))?;
            if std::fs::hard_link(&abs, &q).is_err() {
                std::fs::copy(&abs, &q).with_context(|| format!("copying {}", p.display()))?;
            }
        }
        let name = out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
        let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
        run_ffmpeg(
            &[
                "-framerate".into(),
                format!("{fps}"),
                "-start_number".into(),
                "1".into(),
                "-i".into(),
                stage.join("%06d.png").to_string_lossy().into_owned(),
                "-c:v".into(),
                "libx264".into(),
                "-pix_fmt".into(),
                "yuv420p".into(),
                "-vf".into(),
                "pad=ceil(iw/2)*2:ceil(ih/2)*2".into(),
                "-f".into(),
                "mp4".into(),
                tmp.to_string_lossy().into_owned(),
            ],
            &out.display().to_string(),
        )
        .inspect_err(|_| {
            let _ = std::fs::remove_file(&tmp);
        })?;
        std::fs::rename(&tmp, out).with_context(|| format!("writing {}", out.display()))
    })();
    let _ = std::fs::remove_dir_all(&stage);
    result
}
