//! The scene's `sequence` key: a video insert's frame range, plates and per-frame cameras.
//!
//! ```json
//! "sequence": {
//!   "frames": "1-24",
//!   "plates": "plates/frame_%04d.png",
//!   "cameras": {"path": "camera_path.json"}
//! }
//! ```
//!
//! * `frames`: `A-B` or `A-B:STEP` (inclusive, STEP ≥ 1), or a single frame `A`; frame
//!   numbers are ≥ 0. `inlay insert --frames` renders a sub-range of it (default: all of it).
//! * `plates`: an image sequence whose `%04d` (any `%0Nd`, or `%d`) is replaced by the frame
//!   number (CONVENTIONS.md: four digits, `frame_0001.png`), or a video file (`.mp4`, `.mov`,
//!   `.mkv`, `.avi`, `.webm`, `.m4v`) whose frames are extracted by the `ffmpeg` command; the
//!   video's first frame is frame `first_frame` (default 1).
//! * `cameras` (default: the scene's `camera` in every frame):
//!   * `{"path": "camera_path.json"}`: the camera-path file of `inlay_camera_path` (key frames
//!     interpolated with a linear or Catmull–Rom centre and slerped rotation, or one key a
//!     frame, as `inlay track` writes);
//!   * `{"board": {"cols": 9, "rows": 6, "square": 0.025}}`: each frame's pose from the
//!     chessboard (inner corners, square side in metres) seen in that frame's plate, by PnP
//!     with the scene camera's intrinsics and Levenberg–Marquardt refinement; the board's
//!     frame is the world frame (`inlay calibrate`'s convention).
//!
//! Relative paths are relative to the scene file ([`SequenceSpec::resolve`]).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::SceneError;

/// File extensions read as videos (through `ffmpeg`), lower case.
pub const VIDEO_EXTENSIONS: [&str; 6] = ["mp4", "mov", "mkv", "avi", "webm", "m4v"];

/// The `sequence` key as written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SequenceSpec {
    /// `A-B[:STEP]` or `A`.
    pub frames: String,
    /// Image-sequence pattern (`%04d`) or video file.
    pub plates: String,
    /// The frame number of a video's first frame.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub first_frame: u32,
    /// Where each frame's camera comes from (absent: the scene's `camera`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cameras: Option<CamerasSpec>,
}

fn one() -> u32 {
    1
}

fn is_one(v: &u32) -> bool {
    *v == 1
}

/// Per-frame cameras.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CamerasSpec {
    /// A camera-path file.
    Path(String),
    /// The chessboard seen in each plate.
    Board(Chessboard),
}

pub use inlay_core::Chessboard;

/// An inclusive range of frames with a step: `first, first + step, …` up to `last`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameRange {
    /// First frame.
    pub first: u32,
    /// Last frame (inclusive; `first + k·step` for some k is not required).
    pub last: u32,
    /// Step (≥ 1).
    pub step: u32,
}

impl FrameRange {
    /// Parses `A-B[:STEP]` or `A`; the error says what is wrong (without naming the source).
    pub fn parse(text: &str) -> Result<Self, String> {
        let t = text.trim();
        let (range, step) = match t.split_once(':') {
            Some((r, s)) => {
                let step = s
                    .trim()
                    .parse::<u32>()
                    .map_err(|_| format!("{text:?}: STEP must be a whole number >= 1"))?;
                (r, step)
            }
            None => (t, 1),
        };
        if step == 0 {
            return Err(format!("{text:?}: STEP must be at least 1"));
        }
        let number = |s: &str| {
            s.trim()
                .parse::<u32>()
                .map_err(|_| format!("{text:?}: expected A-B[:STEP] with frame numbers >= 0"))
        };
        let (first, last) = match range.split_once('-') {
            Some((a, b)) => (number(a)?, number(b)?),
            None => {
                let a = number(range)?;
                (a, a)
            }
        };
        if last < first {
            return Err(format!("{text:?}: the last frame {last} comes before the first {first}"));
        }
        Ok(Self { first, last, step })
    }

    /// The frames in order.
    pub fn frames(&self) -> Vec<u32> {
        (self.first..=self.last).step_by(self.step as usize).collect()
    }

    /// True when `frame` lies in `[first, last]` (regardless of the step).
    pub fn spans(&self, frame: u32) -> bool {
        (self.first..=self.last).contains(&frame)
    }
}

impl std::fmt::Display for FrameRange {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}-{}", self.first, self.last)?;
        if self.step != 1 {
            write!(f, ":{}", self.step)?;
        }
        Ok(())
    }
}

/// Replaces the first `%0Nd` or `%d` of `pattern` by `frame` (zero-padded to N digits); `%%`
/// stands for `%`. A pattern without a frame field is returned unchanged.
pub fn frame_path(pattern: &str, frame: u32) -> String {
    let mut out = String::with_capacity(pattern.len() + 4);
    let mut chars = pattern.char_indices().peekable();
    let mut done = false;
    while let Some((i, c)) = chars.next() {
        if c != '%' {
            out.push(c);
            continue;
        }
        if pattern[i + 1..].starts_with('%') {
            chars.next();
            out.push('%');
            continue;
        }
        if !done {
            let rest = &pattern[i + 1..];
            let digits: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
            if rest[digits.len()..].starts_with('d') {
                let width: usize = digits.parse().unwrap_or(0);
                out.push_str(&format!("{frame:0width$}"));
                for _ in 0..=digits.len() {
                    chars.next();
                }
                done = true;
                continue;
            }
        }
        out.push(c);
    }
    out
}

/// True when `pattern` has a frame field (`%0Nd` or `%d`).
pub fn has_frame_field(pattern: &str) -> bool {
    frame_path(pattern, 0) != frame_path(pattern, 1)
}

/// True when the path's extension is one of [`VIDEO_EXTENSIONS`].
pub fn is_video(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .map(|e| VIDEO_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
        .unwrap_or(false)
}

/// Where the plates come from, paths resolved.
#[derive(Clone, Debug, PartialEq)]
pub enum PlateSource {
    /// An image per frame: the pattern (with its frame field).
    Images(PathBuf),
    /// A video whose first frame is frame `first_frame`.
    Video {
        /// The video file.
        path: PathBuf,
        /// Frame number of its first frame.
        first_frame: u32,
    },
}

impl PlateSource {
    /// The image of `frame` (image sequences only).
    pub fn image(&self, frame: u32) -> Option<PathBuf> {
        match self {
            Self::Images(p) => Some(PathBuf::from(frame_path(&p.to_string_lossy(), frame))),
            Self::Video { .. } => None,
        }
    }
}

/// Where the cameras come from, paths resolved.
#[derive(Clone, Debug, PartialEq)]
pub enum CameraSource {
    /// The scene's camera in every frame.
    Scene,
    /// A camera-path file.
    Path(PathBuf),
    /// The chessboard in each plate.
    Board(Chessboard),
}

/// A validated sequence with resolved paths.
#[derive(Clone, Debug, PartialEq)]
pub struct Sequence {
    /// The frames.
    pub frames: FrameRange,
    /// The plates.
    pub plates: PlateSource,
    /// The cameras.
    pub cameras: CameraSource,
}

fn resolve_path(base: &Path, p: &str) -> PathBuf {
    let q = Path::new(p);
    if q.is_absolute() {
        q.to_path_buf()
    } else {
        base.join(q)
    }
}

impl SequenceSpec {
    /// Validates the spec and resolves its paths against the folder of `scene_file` (which
    /// also names the source in errors).
    pub fn resolve(&self, scene_file: &Path) -> Result<Sequence, SceneError> {
        let invalid = |key: &str, message: String| SceneError::Invalid {
            file: scene_file.to_path_buf(),
            key: format!("sequence.{key}"),
            message,
        };
        let base = scene_file.parent().unwrap_or(Path::new(""));
        let frames = FrameRange::parse(&self.frames).map_err(|m| invalid("frames", m))?;
        let plate = resolve_path(base, &self.plates);
        let plates = if is_video(&plate) {
            PlateSource::Video { path: plate, first_frame: self.first_frame }
        } else if has_frame_field(&self.plates) {
            PlateSource::Images(plate)
        } else {
            return Err(invalid(
                "plates",
                format!(
                    "{:?} is neither a numbered image sequence (with %04d for the frame number) nor a video ({})",
                    self.plates,
                    VIDEO_EXTENSIONS.join(", ")
                ),
            ));
        };
        let cameras = match &self.cameras {
            None => CameraSource::Scene,
            Some(CamerasSpec::Path(p)) => CameraSource::Path(resolve_path(base, p)),
            Some(CamerasSpec::Board(b)) => {
                if b.cols < 3 || b.rows < 3 {
                    return Err(invalid(
                        "cameras.board",
                        format!("{}x{} inner corners: need at least 3x3", b.cols, b.rows),
                    ));
                }
                if !(b.square.is_finite() && b.square > 0.0) {
                    return Err(invalid(
                        "cameras.board.square",
                        format!("must be a positive length in metres, got {}", b.square),
                    ));
                }
                CameraSource::Board(*b)
            }
        };
        Ok(Sequence { frames, plates, cameras })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_ranges_parse_and_list() {
        assert_eq!(FrameRange::parse("1-6").unwrap().frames(), vec![1, 2, 3, 4, 5, 6]);
        assert_eq!(FrameRange::parse(" 2-9:3 ").unwrap().frames(), vec![2, 5, 8]);
        assert_eq!(FrameRange::parse("7").unwrap().frames(), vec![7]);
        assert_eq!(FrameRange::parse("4-4").unwrap().to_string(), "4-4");
        assert_eq!(FrameRange::parse("1-24:2").unwrap().to_string(), "1-24:2");
        for bad in ["5-2", "1-6:0", "a-b", "", "-3", "1-2:x", "1--2"] {
            assert!(FrameRange::parse(bad).is_err(), "{bad}");
        }
        assert!(FrameRange::parse("5-2").unwrap_err().contains("before"));
    }

    #[test]
    fn frame_fields_are_substituted() {
        assert_eq!(frame_path("plates/frame_%04d.png", 7), "plates/frame_0007.png");
        assert_eq!(frame_path("f%d.exr", 12), "f12.exr");
        assert_eq!(frame_path("a%%b_%02d.png", 3), "a%b_03.png");
        assert_eq!(frame_path("plain.png", 3), "plain.png");
        assert_eq!(frame_path("x_%04d_%04d.png", 3), "x_0003_%04d.png");
        assert!(has_frame_field("p_%04d.png"));
        assert!(!has_frame_field("p.png"));
    }

    #[test]
    fn specs_resolve_relative_to_the_scene() {
        let spec: SequenceSpec = serde_json::from_str(
            r#"{"frames": "1-24", "plates": "plates/frame_%04d.png", "cameras": {"path": "cam.json"}}"#,
        )
        .unwrap();
        let s = spec.resolve(Path::new("/p/scene.json")).unwrap();
        assert_eq!(s.frames, FrameRange { first: 1, last: 24, step: 1 });
        assert_eq!(s.plates.image(3), Some(PathBuf::from("/p/plates/frame_0003.png")));
        assert_eq!(s.cameras, CameraSource::Path(PathBuf::from("/p/cam.json")));

        let spec: SequenceSpec = serde_json::from_str(
            r#"{"frames": "2-5", "plates": "shot.MP4", "first_frame": 0,
                "cameras": {"board": {"cols": 9, "rows": 6, "square": 0.025}}}"#,
        )
        .unwrap();
        let s = spec.resolve(Path::new("scene.json")).unwrap();
        assert_eq!(s.plates, PlateSource::Video { path: PathBuf::from("shot.MP4"), first_frame: 0 });
        assert_eq!(s.cameras, CameraSource::Board(Chessboard { cols: 9, rows: 6, square: 0.025 }));
    }

    #[test]
    fn scene_files_carry_the_key() {
        let camera = r#""camera": {"width": 4, "height": 3, "K": [[4, 0, 1.5], [0, 4, 1], [0, 0, 1]],
                        "R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "t": [0, 0, 5]}"#;
        let text = format!(r#"{{{camera}, "sequence": {{"frames": "1-3", "plates": "p/f_%04d.png"}}}}"#);
        let scene = crate::load_scene_str(&text, false, Path::new("/s")).unwrap();
        let seq = scene.file.sequence.as_ref().unwrap().resolve(Path::new("/s/scene.json")).unwrap();
        assert_eq!(seq.frames.frames(), vec![1, 2, 3]);
        assert_eq!(seq.cameras, CameraSource::Scene);
        assert!(crate::load_scene_str(&format!("{{{camera}}}"), false, Path::new("/s"))
            .unwrap()
            .file
            .sequence
            .is_none());
        let bad =
            format!(r#"{{{camera}, "sequence": {{"frames": "1-3", "plates": "p_%04d.png", "cams": 1}}}}"#);
        let e = crate::load_scene_str(&bad, false, Path::new("/s")).unwrap_err().to_string();
        assert!(e.contains("sequence"), "{e}");
        let toml = "sequence = { frames = \"2-4:2\", plates = \"shot.mp4\", first_frame = 0 }\n\
                    [camera]\nwidth = 4\nheight = 3\nK = [[4, 0, 1.5], [0, 4, 1], [0, 0, 1]]\n\
                    R = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\nt = [0, 0, 5]\n";
        let scene = crate::load_scene_str(toml, true, Path::new("/s")).unwrap();
        let seq = scene.file.sequence.as_ref().unwrap().resolve(Path::new("/s/scene.toml")).unwrap();
        assert_eq!(seq.frames.frames(), vec![2, 4]);
        assert_eq!(seq.plates, PlateSource::Video { path: PathBuf::from("/s/shot.mp4"), first_frame: 0 });
    }

    #[test]
    fn bad_specs_name_the_key() {
        let bad = |json: &str| -> String {
            let spec: SequenceSpec = serde_json::from_str(json).unwrap();
            spec.resolve(Path::new("s.json")).unwrap_err().to_string()
        };
        assert!(bad(r#"{"frames": "5-2", "plates": "p_%04d.png"}"#).contains("sequence.frames"));
        assert!(bad(r#"{"frames": "1-2", "plates": "p.png"}"#).contains("sequence.plates"));
        assert!(bad(r#"{"frames": "1-2", "plates": "p_%04d.png", "cameras": {"board": {"cols": 2, "rows": 6, "square": 0.1}}}"#)
            .contains("sequence.cameras.board"));
        assert!(bad(r#"{"frames": "1-2", "plates": "p_%04d.png", "cameras": {"board": {"cols": 9, "rows": 6, "square": -1}}}"#)
            .contains("square"));
        assert!(serde_json::from_str::<SequenceSpec>(
            r#"{"frames": "1-2", "plates": "p_%04d.png", "cams": 1}"#
        )
        .is_err());
        assert!(serde_json::from_str::<SequenceSpec>(
            r#"{"frames": "1-2", "plates": "p_%04d.png", "cameras": {"orbit": 1}}"#
        )
        .is_err());
    }
}
