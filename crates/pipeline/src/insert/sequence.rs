//! `insert --frames`: every frame of a sequence, each with its own plate, camera and sample
//! streams, then the camera report and the video.

use std::path::{Path, PathBuf};
use std::time::Instant;

use inlay_core::{Image, Rgb};

use super::frame::board_exposure_scale;
use super::frame::{
    composite_frame, insert_frame, prepare_local, read_plate, render_frame, resize_camera, resize_frame,
    write_frame, FrameLayers, Reuse,
};
use super::interpolate;
use super::settings::{apply_overrides, plate_path, settings, Exposure, InsertSettings, SequenceSettings};
use crate::track::TrackedFrame;
use crate::{bail, Context, Observer, Result};

/// Where a sequence's plates come from.
enum Plates {
    /// One image per frame: the path with its frame field.
    Pattern(String),
    /// The same image for every frame.
    Single(PathBuf),
    /// Frames of a video.
    Video(crate::video::VideoFrames, PathBuf),
}

impl Plates {
    /// The image of `frame`; a missing file is an error naming it.
    fn path(&self, frame: u32) -> Result<PathBuf> {
        let p = match self {
            Self::Pattern(p) => PathBuf::from(inlay_scene::sequence::frame_path(p, frame)),
            Self::Single(p) => p.clone(),
            Self::Video(v, _) => return v.frame(frame),
        };
        if !p.is_file() {
            bail!("frame {frame}: the plate {} does not exist", p.display());
        }
        Ok(p)
    }

    /// The plate of `frame` as named in reports (a video frame as `shot.mp4#12`).
    fn name(&self, frame: u32) -> PathBuf {
        match self {
            Self::Pattern(p) => PathBuf::from(inlay_scene::sequence::frame_path(p, frame)),
            Self::Single(p) => p.clone(),
            Self::Video(_, v) => PathBuf::from(format!("{}#{frame}", v.display())),
        }
    }
}

fn open_plates(path: &Path, first_frame: u32) -> Result<Plates> {
    let text = path.to_string_lossy().into_owned();
    if inlay_scene::sequence::is_video(path) {
        Ok(Plates::Video(crate::video::VideoFrames::open(path, first_frame)?, path.to_path_buf()))
    } else if inlay_scene::sequence::has_frame_field(&text) {
        Ok(Plates::Pattern(text))
    } else {
        Ok(Plates::Single(path.to_path_buf()))
    }
}

/// Camera keys over a shutter interval (its start, middle and end).
const SHUTTER_KEYS: usize = 3;

/// Where a sequence's cameras come from.
enum Cameras<'a> {
    /// The scene's camera in every frame.
    Scene(inlay_core::PinholeCamera),
    /// A camera-path file.
    Path(inlay_camera_path::CameraPath),
    /// The chessboard in each plate.
    Board(crate::track::BoardTracker<'a>),
}

impl Cameras<'_> {
    /// The camera of time `time` (frames; fractional inside the shutter) and, at integer
    /// frames, how it was obtained.
    fn camera(&mut self, frame: u32, plate: PathBuf) -> Result<(inlay_core::PinholeCamera, TrackedFrame)> {
        match self {
            Self::Scene(c) => {
                let mut tf = TrackedFrame::new(frame, plate, c, None);
                tf.status = "scene";
                Ok((c.clone(), tf))
            }
            Self::Path(p) => {
                let c = p.camera_at(frame as f64);
                let mut tf = TrackedFrame::new(frame, plate, &c, None);
                tf.status = "path";
                Ok((c, tf))
            }
            Self::Board(t) => t.camera(frame, plate),
        }
    }

    /// The camera at [`SHUTTER_KEYS`] times over the shutter `[frame, frame + shutter]`, for
    /// the renderer's motion blur (`camera` is the frame's own). A board-tracked pose is the
    /// pose at mid-exposure; between tracked frames the camera moves linearly (centre) and by
    /// slerp (rotation); past the first and last frame of the sequence it stands still.
    fn keys(
        &mut self,
        frame: u32,
        shutter: f64,
        camera: &inlay_core::PinholeCamera,
        plates: &Plates,
    ) -> Result<Vec<(f64, inlay_core::PinholeCamera)>> {
        let times = (0..SHUTTER_KEYS).map(|i| frame as f64 + shutter * i as f64 / (SHUTTER_KEYS - 1) as f64);
        match self {
            Self::Scene(_) => Ok(Vec::new()),
            Self::Path(p) => Ok(times.map(|t| (t, p.camera_at(t))).collect()),
            Self::Board(tracker) => {
                // A board seen in a blurred plate gives the pose at mid-exposure, f + shutter/2:
                // the keys are the tracked poses of this frame and its neighbours, placed at
                // their mid-exposure times (the path holds still past the sequence's ends).
                let (first, last) = tracker.span();
                let mut keys = Vec::with_capacity(3);
                let key = |f: u32, c: &inlay_core::PinholeCamera| {
                    inlay_camera_path::KeyFrame::new(
                        f as i64,
                        c.camera_from_world_rotation(),
                        c.camera_from_world_translation(),
                    )
                };
                if frame > first {
                    keys.push(key(frame - 1, &tracker.camera(frame - 1, plates.name(frame - 1))?.0));
                }
                keys.push(key(frame, camera));
                if frame < last {
                    keys.push(key(frame + 1, &tracker.camera(frame + 1, plates.name(frame + 1))?.0));
                }
                if keys.len() < 2 {
                    return Ok(times.map(|t| (t, camera.clone())).collect());
                }
                let path =
                    inlay_camera_path::CameraPath::new(inlay_camera_path::Intrinsics::of(camera), keys)?;
                Ok(times.map(|t| (t, path.camera_at(t - 0.5 * shutter))).collect())
            }
        }
    }

    /// The pose for the jitter report.
    fn frame_pose(&self, frame: u32, camera: &inlay_core::PinholeCamera) -> inlay_camera_path::FramePose {
        if let Self::Board(t) = self {
            if let Some(p) = t.frame_pose(frame) {
                return p;
            }
        }
        inlay_camera_path::FramePose {
            frame: frame as i64,
            r: camera.camera_from_world_rotation(),
            t: camera.camera_from_world_translation(),
            reprojection_px: None,
        }
    }
}

/// One rendered frame of a sequence, for the summary.
#[derive(serde::Serialize)]
struct FrameSummary {
    frame: u32,
    plate: PathBuf,
    out: Vec<PathBuf>,
    camera: &'static str,
    /// `rendered`, `key` (rendered, and lent to the frames between) or `interpolated`.
    role: &'static str,
    /// The share of the frame's pixels rendered (1 unless interpolated).
    rendered_share: f64,
    /// Seconds of the cheap pass of an interpolation (part of `objects_render_s`).
    analysis_s: f64,
    objects_render_s: f64,
    local_render_s: f64,
    unit_albedo_render_s: f64,
    composite_s: f64,
    exposure_scale: f32,
    /// The ground albedo the plate implies at that scale.
    implied_ground_albedo: Option<[f32; 3]>,
}

/// A frame's inputs at the insertion's size.
struct Prepared {
    plate: super::frame::Plate,
    camera: inlay_core::PinholeCamera,
    tracked: TrackedFrame,
    scene: inlay_scene::LoadedScene,
    polygon: Option<inlay_scene::GroundPolygon>,
    pose: inlay_camera_path::FramePose,
}

/// What a written frame leaves for the sequence's end.
struct WrittenFrame {
    summary: FrameSummary,
    report: TrackedFrame,
    pose: inlay_camera_path::FramePose,
    png: Option<PathBuf>,
}

/// How a frame of the sequence is made.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Role {
    /// Rendered in full (no interpolation).
    Full,
    /// Rendered in full and kept for the frames between it and the next key.
    Key,
    /// Reprojected from the keys around it, rendering only what they cannot give.
    Between { prev: u32, next: Option<u32> },
}

impl Role {
    fn name(self) -> &'static str {
        match self {
            Self::Full => "rendered",
            Self::Key => "key",
            Self::Between { .. } => "interpolated",
        }
    }
}

/// The order frames are made in: each key before the frames between it and the key before
/// it, which need both (`every`: every K-th frame of `frames` is a key; past the last key the
/// frames take from it alone).
fn frame_order(frames: &[u32], every: Option<u32>) -> Vec<(u32, Role)> {
    let k = match every {
        Some(k) if k > 1 => k as usize,
        _ => return frames.iter().map(|&f| (f, Role::Full)).collect(),
    };
    let mut order = Vec::with_capacity(frames.len());
    let key_indices: Vec<usize> = (0..frames.len()).step_by(k).collect();
    for (n, &ki) in key_indices.iter().enumerate() {
        order.push((frames[ki], Role::Key));
        if n > 0 {
            let pi = key_indices[n - 1];
            for &f in &frames[pi + 1..ki] {
                order.push((f, Role::Between { prev: frames[pi], next: Some(frames[ki]) }));
            }
        }
    }
    if let Some(&last) = key_indices.last() {
        for &f in &frames[last + 1..] {
            order.push((f, Role::Between { prev: frames[last], next: None }));
        }
    }
    order
}

/// Per object of the scene file, whether it names a mesh per frame (`%04d` in its `path`);
/// None when the file cannot be read as plain data (then any object may).
fn per_frame_objects(scene: &Path) -> Option<Vec<bool>> {
    let text = inlay_io::read_text(scene).ok()?;
    let is_toml = scene.extension().is_some_and(|e| e.eq_ignore_ascii_case("toml"));
    let value: serde_json::Value = if is_toml {
        serde_json::to_value(toml::from_str::<toml::Value>(&text).ok()?).ok()?
    } else {
        serde_json::from_str(&text).ok()?
    };
    match value.get("objects") {
        None => Some(Vec::new()),
        Some(serde_json::Value::Array(objects)) => objects
            .iter()
            .map(|o| match o.get("path") {
                None => Some(false),
                Some(serde_json::Value::String(p)) => Some(p.contains("%04d")),
                Some(_) => None,
            })
            .collect(),
        Some(_) => None,
    }
}

/// `inlay insert --frames`: every frame of the range through [`insert_frame`].
pub(super) fn run_sequence(
    a: &InsertSettings,
    sq: &SequenceSettings,
    observer: &dyn Observer,
) -> Result<serde_json::Value> {
    let t_start = Instant::now();
    let fps = sq.fps;
    let range = sq.frames;
    let mut set = settings(a)?;
    if (sq.tile.is_some() || sq.layers.is_some()) && range.first != range.last {
        bail!("--tile and --layers work on one frame: give --frames F-F (got {range})");
    }
    if !(fps.is_finite() && fps > 0.0) {
        bail!("--fps must be a positive number, got {fps}");
    }
    let pattern = finals_pattern(&a.out)?;
    let out_of = |f: u32| PathBuf::from(inlay_scene::sequence::frame_path(&pattern, f));
    inlay_io::ImageFormat::from_path(&out_of(range.first))?;
    let out_dir = out_of(range.first).parent().map(Path::to_path_buf).unwrap_or_default();

    let mut scene = inlay_scene::load_scene_frame(&a.scene, range.first as i64)?;
    scene.notes.iter().for_each(|n| observer.note(&format!("warning: {n}")));
    apply_overrides(&mut scene, a)?;
    // A mesh per frame (`%04d` in its path, e.g. a cloth) is loaded again for every frame;
    // otherwise one load serves every frame (maps and textures are read once).
    let per_frame = per_frame_objects(&a.scene);
    let per_frame_meshes = per_frame.as_ref().is_none_or(|v| v.iter().any(|&p| p));
    let sequence = scene.file.sequence.as_ref().map(|s| s.resolve(&a.scene)).transpose()?;
    if let Some(seq) = &sequence {
        if !(seq.frames.spans(range.first) && seq.frames.spans(range.last)) {
            bail!(
                "--frames {range}: outside the scene's sequence.frames {} ({})",
                seq.frames,
                a.scene.display()
            );
        }
    }
    let plates = sequence_plates(a, &scene, sequence.as_ref())?;
    let polygon = prepare_local(&mut scene, &set)?;
    // A board exposure is measured once, on the reference view, for every frame.
    if let (Exposure::Board(spec), None) = (&set.exposure, &sq.tile) {
        set.record_out = out_dir.join("sequence.exr");
        let scale = board_exposure_scale(&scene, spec, &set, observer)?;
        set.exposure = Exposure::Given(scale);
    }
    let span = sequence.as_ref().map_or((range.first, range.last), |s| (s.frames.first, s.frames.last));
    let mut cameras = sequence_cameras(sequence.as_ref(), &scene.camera, span, &plates)?;

    let frames = range.frames();
    // Every plate of an image sequence must be there before anything is rendered.
    if let Plates::Pattern(_) = &plates {
        for &f in &frames {
            plates.path(f)?;
        }
    }
    let (spp, seed) = (scene.file.render.spp, scene.file.render.seed);
    let moving = interpolate::moving_objects(&scene, per_frame.as_deref());
    // A frame's inputs: its plate and camera (at the insertion's size), its scene.
    let mut prepare = |f: u32| -> Result<Prepared> {
        let plate_file = plates.path(f)?;
        let (mut camera, tracked) = cameras.camera(f, plates.name(f))?;
        let mut plate = read_plate(&plate_file, &set, &camera)?;
        resize_frame(&set, &mut camera, &mut plate, observer)?;
        // The scene of this frame (`%04d` in mesh paths: a mesh per frame, e.g. a cloth).
        let (mut frame_scene, frame_polygon) = if f == range.first || !per_frame_meshes {
            (scene.clone(), polygon.clone())
        } else {
            let mut fs = inlay_scene::load_scene_frame(&a.scene, f as i64)?;
            apply_overrides(&mut fs, a)?;
            let poly = prepare_local(&mut fs, &set)?;
            (fs, poly)
        };
        frame_scene.camera = camera.clone();
        // Motion blur: the camera over the shutter [f, f + shutter).
        let shutter = frame_scene.file.render.shutter;
        if shutter > 0.0 {
            let mut keys = cameras.keys(f, shutter, &camera, &plates)?;
            // Keys of a camera path are at the full size; a board-tracked frame's are built
            // on its (already scaled) camera.
            for (_, key) in
                keys.iter_mut().filter(|(_, k)| (k.width, k.height) != (camera.width, camera.height))
            {
                resize_camera(&set, key)?;
            }
            frame_scene.camera_keys = keys;
        }
        let pose = cameras.frame_pose(f, &camera);
        Ok(Prepared { plate, camera, tracked, scene: frame_scene, polygon: frame_polygon, pose })
    };
    let order = frame_order(&frames, sq.interpolate);
    let mut keys: Vec<interpolate::Key> = Vec::new();
    let mut written: std::collections::BTreeMap<u32, WrittenFrame> = std::collections::BTreeMap::new();
    let mut interrupted = None;
    for (f, role) in order {
        if observer.cancelled() {
            interrupted = Some(format!("interrupted before frame {f}"));
            break;
        }
        let Prepared { plate, camera, tracked, scene: mut frame_scene, polygon: frame_polygon, pose } =
            prepare(f)?;
        let passes_dir = a.passes.as_ref().map(|d| d.join(format!("frame_{f:04}")));
        let mut analysis_s = 0.0;
        let mut rendered_share = 1.0;
        let mut rendered_map = None;
        let result = if let Some(spec) = &sq.tile {
            // One band of the frame's layers: written for `inlay merge`, nothing composited.
            match render_tile(a, spec, &mut frame_scene, &plate, &set, f, &out_of(f), observer) {
                Ok(summary) => return Ok(summary),
                Err(e) => Err(e),
            }
        } else if let Some(lp) = &sq.layers {
            FrameLayers::read(lp, &camera).and_then(|layers| {
                composite_frame(&frame_scene, &plate, frame_polygon.as_ref(), &set, f, observer, layers)
            })
        } else {
            match role {
                Role::Full => insert_frame(frame_scene, &plate, frame_polygon.as_ref(), &set, f, observer),
                Role::Key => (|| {
                    let ds = inlay_render::DifferentialScene::build_frame(&frame_scene, f as i64);
                    let analysis = interpolate::analyse(&ds, &moving, seed, f, set.threads, observer)?;
                    analysis_s = analysis.seconds;
                    let t_splits = Instant::now();
                    let splits = interpolate::splits(&ds.full, seed, f, spp, set.threads)?;
                    analysis_s += t_splits.elapsed().as_secs_f64();
                    let reuse = Reuse { scene: Some(ds), splits: Some(&splits), ..Default::default() };
                    let mut layers = render_frame(&mut frame_scene, &plate, &set, f, observer, None, reuse)?;
                    layers.objects_s += analysis_s;
                    // The frames after this key take from it and the key before.
                    if keys.len() >= 2 {
                        keys.remove(0);
                    }
                    keys.push(interpolate::Key::new(f, analysis, &layers.layers, splits));
                    composite_frame(&frame_scene, &plate, frame_polygon.as_ref(), &set, f, observer, layers)
                })(),
                Role::Between { prev, next } => (|| {
                    let ds = inlay_render::DifferentialScene::build_frame(&frame_scene, f as i64);
                    let mut analysis = interpolate::analyse(&ds, &moving, seed, f, set.threads, observer)?;
                    let key = |n: u32| keys.iter().find(|k| k.frame() == n);
                    let prev = key(prev).ok_or_else(|| {
                        crate::Error::Invalid(format!("frame {f}: key frame {prev} was not rendered"))
                    })?;
                    let next = next.and_then(key);
                    let plan = interpolate::plan(f, &mut analysis, prev, next);
                    rendered_share = plan.rendered_share();
                    // The nearer key lends its splitting factors.
                    let lender = match next {
                        Some(n) if n.frame() - f < f - prev.frame() => n,
                        _ => prev,
                    };
                    let reuse = Reuse {
                        scene: Some(ds),
                        pixels: Some(&plan.render),
                        local_pixels: Some(&plan.render_local),
                        splits: Some(lender.splits()),
                        first_sample: 0,
                    };
                    let mut layers = render_frame(&mut frame_scene, &plate, &set, f, observer, None, reuse)?;
                    let t_fill = Instant::now();
                    interpolate::fill(&plan, prev, next, &mut layers.layers);
                    analysis_s = analysis.seconds + t_fill.elapsed().as_secs_f64();
                    layers.objects_s += analysis_s;
                    rendered_map = Some(interpolate::rendered_image(
                        &plan,
                        camera.width as usize,
                        camera.height as usize,
                    ));
                    composite_frame(&frame_scene, &plate, frame_polygon.as_ref(), &set, f, observer, layers)
                })(),
            }
        };
        let r = match result {
            Ok(r) => r,
            Err(e) if e.is_cancelled() => {
                interrupted = Some(format!("{e} in frame {f}"));
                break;
            }
            Err(e) => return Err(e.context(format!("frame {f}"))),
        };
        let out = out_of(f);
        let mut files = write_frame(&out, &r, &plate, passes_dir.as_deref(), set.response.as_ref())?;
        if let (Some(dir), Some(map)) = (&passes_dir, &rendered_map) {
            let p = dir.join("rendered.png");
            let data = map.data.iter().map(|&v| [(v * 255.0) as u8; 3]).collect();
            inlay_io::write_rgb8(&p, &Image { width: map.width, height: map.height, data })?;
            files.push(p);
        }
        // The 8-bit final for the video: the final itself, or the PNG beside an EXR.
        let png = files
            .iter()
            .take(2)
            .find(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")))
            .cloned();
        let summary = FrameSummary {
            frame: f,
            plate: plates.name(f),
            out: files,
            camera: tracked.status,
            role: role.name(),
            rendered_share,
            analysis_s,
            objects_render_s: r.objects_s,
            local_render_s: r.local_s,
            unit_albedo_render_s: r.unit_s,
            composite_s: r.composite_s,
            exposure_scale: r.scale,
            implied_ground_albedo: r.implied_albedo.map(|c| c.to_array()),
        };
        written.insert(f, WrittenFrame { summary, report: tracked, pose, png });
        observer.progress("frames", written.len(), frames.len());
    }
    let mut summaries: Vec<FrameSummary> = Vec::new();
    let mut reports: Vec<TrackedFrame> = Vec::new();
    let mut poses = Vec::new();
    let mut pngs = Vec::new();
    for (_, w) in written {
        summaries.push(w.summary);
        reports.push(w.report);
        poses.push(w.pose);
        pngs.extend(w.png);
    }
    if summaries.is_empty() {
        if let Some(msg) = interrupted {
            return Err(crate::Error::Cancelled(format!("{msg}: nothing written")));
        }
    }

    let done = Done {
        summaries,
        reports,
        poses,
        pngs,
        interrupted,
        board_cameras: matches!(cameras, Cameras::Board(_)),
    };
    let run = RunInfo {
        range,
        out_dir: &out_dir,
        pattern: &pattern,
        fps,
        spp,
        seed,
        width: scene.camera.width,
        height: scene.camera.height,
        t_start,
    };
    finish_sequence(a, sq, &set, run, done, observer)
}

/// What the frame loop of [`run_sequence`] made.
struct Done {
    summaries: Vec<FrameSummary>,
    reports: Vec<TrackedFrame>,
    poses: Vec<inlay_camera_path::FramePose>,
    pngs: Vec<PathBuf>,
    interrupted: Option<String>,
    /// The cameras came from the board in each plate (the report is printed).
    board_cameras: bool,
}

/// The run's fixed facts that the end of a sequence reports.
struct RunInfo<'a> {
    range: inlay_scene::FrameRange,
    out_dir: &'a Path,
    pattern: &'a str,
    fps: f64,
    spp: u32,
    seed: u64,
    width: u32,
    height: u32,
    t_start: Instant,
}

/// The end of a sequence: the camera report and the video of the frames written, the summary.
fn finish_sequence(
    a: &InsertSettings,
    sq: &SequenceSettings,
    set: &super::settings::Settings,
    run: RunInfo<'_>,
    done: Done,
    observer: &dyn Observer,
) -> Result<serde_json::Value> {
    let RunInfo { range, out_dir, pattern, fps, spp, seed, t_start, .. } = run;
    let Done { summaries, reports, poses, pngs, interrupted, .. } = done;
    let out_of = |f: u32| PathBuf::from(inlay_scene::sequence::frame_path(pattern, f));
    // The camera report of the frames written.
    let (first_done, last_done) = (
        summaries.first().map_or(range.first, |s| s.frame),
        summaries.last().map_or(range.first, |s| s.frame),
    );
    let report_path = out_dir.join(format!("cameras_{first_done:04}-{last_done:04}.json"));
    let report = crate::track::TrackReport {
        tracked: reports.iter().filter(|r| r.status == "tracked").count(),
        missing: reports
            .iter()
            .filter(|r| r.status == "interpolated" || r.status == "held")
            .map(|r| r.frame)
            .collect(),
        path: inlay_camera_path::path_report(&poses),
        frames: reports,
    };
    crate::write_json(&report_path, &report)?;
    if done.board_cameras {
        for line in crate::track::report_lines(&report) {
            observer.note(&line);
        }
    }

    // The video of the frames written.
    let mut mp4 = None;
    if interrupted.is_none() && summaries.len() > 1 && sq.video {
        if pngs.len() != summaries.len() {
            observer
                .note("note: no final.mp4: the finals are not PNG (give --out DIR or a .png/.exr pattern)");
        } else if crate::video::ffmpeg_available() {
            let p = out_dir.join("final.mp4");
            crate::video::encode_mp4(&pngs, fps, &p)?;
            mp4 = Some(p);
        } else {
            observer.note(&format!(
                "note: ffmpeg is not installed: no final.mp4 (the frames are {}); install ffmpeg for the video",
                pattern.replace("%04d", "NNNN")
            ));
        }
    }

    let total_s = t_start.elapsed().as_secs_f64();
    let render_s: f64 =
        summaries.iter().map(|s| s.objects_render_s + s.local_render_s + s.unit_albedo_render_s).sum();
    let composite_s: f64 = summaries.iter().map(|s| s.composite_s).sum();
    let j = serde_json::json!({
        "scene": a.scene, "frames": summaries, "mode": set.mode.name(),
        "width": run.width, "height": run.height, "spp": spp, "seed": seed,
        "camera_report": report_path, "mp4": mp4, "render_s": render_s, "composite_s": composite_s,
        "total_s": total_s, "complete": interrupted.is_none(), "interpolate": sq.interpolate,
        "rendered_share": summaries.iter().map(|s| s.rendered_share).sum::<f64>() / summaries.len().max(1) as f64,
    });
    let done = summaries.len();
    let finals = match (summaries.first(), summaries.last()) {
        (Some(a), Some(b)) if done > 1 => {
            format!("{} … {}", a.out[0].display(), b.out[0].display())
        }
        (Some(a), _) => a.out[0].display().to_string(),
        _ => String::new(),
    };
    let exr_finals = inlay_io::ImageFormat::from_path(&out_of(first_done))? == inlay_io::ImageFormat::Exr;
    observer.note(&format!(
        "inserted {done} frame(s) {first_done}-{last_done} ({} mode, {} spp): render {render_s:.2} s + composite \
         {composite_s:.2} s ({total_s:.2} s in all); wrote {finals}{}, {}{}",
        set.mode.name(),
        spp,
        if exr_finals { " (+ .png)" } else { "" },
        report_path.display(),
        mp4.as_ref().map(|p| format!(", {}", p.display())).unwrap_or_default()
    ));
    // The in-between frames: what they rendered.
    let between: Vec<&FrameSummary> = summaries.iter().filter(|s| s.role == "interpolated").collect();
    if !between.is_empty() {
        let shares: Vec<f64> = between.iter().map(|s| s.rendered_share).collect();
        let keys = summaries.iter().filter(|s| s.role == "key").count();
        let all = summaries.iter().map(|s| s.rendered_share).sum::<f64>() / summaries.len() as f64;
        observer.note(&format!(
            "interpolated {} frame(s) between {keys} key(s): they rendered {:.1} % of their pixels on average ({:.1}–{:.1} %); the sequence {:.1} % of a full render's samples (per frame: `rendered_share`)",
            between.len(),
            100.0 * shares.iter().sum::<f64>() / shares.len() as f64,
            100.0 * shares.iter().cloned().fold(f64::INFINITY, f64::min),
            100.0 * shares.iter().cloned().fold(0.0, f64::max),
            100.0 * all
        ));
    }
    if let Some(msg) = interrupted {
        return Err(crate::Error::Cancelled(format!("{msg}: frames {first_done}-{last_done} were written")));
    }
    Ok(j)
}

/// The finals' path pattern: OUT/frame_%04d.exr, or OUT itself when it is a pattern.
pub(super) fn finals_pattern(out: &Path) -> Result<String> {
    let out_text = out.to_string_lossy().into_owned();
    Ok(if inlay_scene::sequence::has_frame_field(&out_text) {
        out_text
    } else if inlay_io::ImageFormat::from_path(out).is_ok() {
        bail!(
            "--out {}: with --frames, OUT is a directory (finals DIR/frame_0001.exr …) or a pattern with %04d",
            out.display()
        );
    } else {
        out.join("frame_%04d.exr").to_string_lossy().into_owned()
    })
}

/// The plates: `--background`, the sequence's, or the scene's single plate.
fn sequence_plates(
    a: &InsertSettings,
    scene: &inlay_scene::LoadedScene,
    sequence: Option<&inlay_scene::Sequence>,
) -> Result<Plates> {
    Ok(match (&a.background, sequence) {
        (Some(b), _) => open_plates(b, scene.file.sequence.as_ref().map_or(1, |s| s.first_frame))?,
        (None, Some(seq)) => match &seq.plates {
            inlay_scene::sequence::PlateSource::Images(p) => {
                Plates::Pattern(p.to_string_lossy().into_owned())
            }
            inlay_scene::sequence::PlateSource::Video { path, first_frame } => {
                Plates::Video(crate::video::VideoFrames::open(path, *first_frame)?, path.clone())
            }
        },
        (None, None) => Plates::Single(plate_path(a, scene)?),
    })
}

/// Where the sequence's cameras come from: the scene's, a camera-path file, or the board in
/// each plate (tracked over `span`).
fn sequence_cameras<'a>(
    sequence: Option<&inlay_scene::Sequence>,
    camera: &inlay_core::PinholeCamera,
    span: (u32, u32),
    plates: &'a Plates,
) -> Result<Cameras<'a>> {
    let read_for_tracking = |f: u32| -> Result<(PathBuf, Image<Rgb>)> {
        let p = plates.path(f)?;
        let img = inlay_io::read_rgb(&p).with_context(|| format!("reading the plate {}", p.display()))?;
        Ok((plates.name(f), img))
    };
    Ok(match sequence.map(|s| &s.cameras) {
        None | Some(inlay_scene::sequence::CameraSource::Scene) => Cameras::Scene(camera.clone()),
        Some(inlay_scene::sequence::CameraSource::Path(p)) => {
            let path = inlay_camera_path::CameraPath::read(p)?;
            Cameras::Path(path)
        }
        Some(inlay_scene::sequence::CameraSource::Board(b)) => {
            let intrinsics = inlay_camera_path::Intrinsics::of(camera);
            Cameras::Board(crate::track::BoardTracker::new(*b, intrinsics, span, read_for_tracking))
        }
    })
}

/// Renders band `spec` (`I/N`) of frame `f`'s layers into `<final stem>.tileI.exr` beside the
/// frame's final `out`; returns the tile's summary.
#[allow(clippy::too_many_arguments)]
fn render_tile(
    a: &InsertSettings,
    spec: &str,
    scene: &mut inlay_scene::LoadedScene,
    plate: &super::frame::Plate,
    set: &super::settings::Settings,
    f: u32,
    out: &Path,
    observer: &dyn Observer,
) -> Result<serde_json::Value> {
    let camera = &scene.camera;
    let region = crate::render::tile_region(spec, camera.width as usize, camera.height as usize)?;
    let (index, count) = crate::render::tile_index(spec)?;
    let tile_out = crate::render::sibling(out, &format!("tile{index}"), "exr");
    let scene_bytes = inlay_io::read_bytes(&a.scene, inlay_core::FileKind::Text)?;
    let settings = serde_json::to_string(&scene.file.render)?;
    let fingerprint =
        inlay_io::exr_io::TileTag::fingerprint(&[&scene_bytes[..], settings.as_bytes()].concat());
    let tag = inlay_io::exr_io::TileTag {
        index,
        count,
        frame: f,
        width: camera.width as usize,
        height: camera.height as usize,
        render: format!(
            "insert scene+settings {fingerprint} spp {} seed {}",
            scene.file.render.spp, scene.file.render.seed
        ),
    };
    let layers = render_frame(scene, plate, set, f, observer, Some(region), Default::default())?;
    layers.write_tile(&tile_out, &tag)?;
    // Its picture: the objects layer at the plate's exposure when it is given.
    let exposure = match &set.exposure {
        super::settings::Exposure::Given(s) => inlay_composite::PreviewExposure::Scale(*s),
        _ => inlay_composite::PreviewExposure::Auto,
    };
    let look = crate::preview::Look::Radiance(exposure);
    crate::preview::write_rgb_beside(&tile_out, &layers.layers.objects, look)?;
    let render_s = layers.unit_s + layers.objects_s + layers.local_s;
    observer.note(&format!(
        "rendered tile {spec} (rows {}..{}) of frame {f} in {render_s:.2} s: wrote {} (`inlay merge` the \
         tiles, then `inlay insert --frames {f}-{f} --layers MERGED.exr`)",
        region.y0,
        region.y1,
        tile_out.display()
    ));
    Ok(serde_json::json!({
        "scene": a.scene, "frame": f, "tile": spec, "rows": [region.y0, region.y1], "out": tile_out,
        "render_s": render_s,
    }))
}
