//! A sequence spread over a batch scheduler: the plan of render tasks (one per frame, or per
//! frame × tile) written once as `farm/plan.json`, the Slurm batch scripts (a job array and a
//! finishing job that waits for it) or the Kubernetes Indexed Job manifests that run them, one
//! task by its index, and the finishing step (merge the tiles, composite, encode the MP4).
//!
//! Every task is idempotent. A frame's samples depend only on (seed, pixel, sample index,
//! frame), so a task run again (after preemption, a requeue or a kill) writes the same bytes;
//! its outputs are written atomically (temporary file + rename), then a done-record
//! `done/task_NNNN.json` with their sizes and hashes (64-bit FNV-1a). A task whose record names
//! this plan and whose outputs still hash as recorded exits at once; a missing, damaged or
//! foreign output is rendered again.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::insert::{InsertSettings, SequenceSettings};
use crate::{bail, Context, Observer, Result};

/// The plan's file name inside the farm folder.
pub const PLAN_FILE: &str = "plan.json";
/// The plan format written by this version.
pub const PLAN_VERSION: u32 = 1;
/// The farm folder beside the scene when none is given.
pub const DEFAULT_DIR: &str = "farm";
/// Frames per second of `final.mp4` unless given.
pub const DEFAULT_FPS: f64 = 24.0;

/// What `inlay farm slurm|k8s` is asked, validated by [`plan`].
#[derive(Clone, Debug)]
pub struct FarmSettings {
    /// A scene file (with a `sequence` key, or one plate for every frame), or a project folder
    /// (its `out/scene.json` after `inlay run`).
    pub input: PathBuf,
    /// The frames.
    pub frames: inlay_scene::FrameRange,
    /// Tiles per frame (1: a task renders a whole frame).
    pub tiles: u32,
    /// The farm folder (default: `farm/` beside the scene).
    pub out: Option<PathBuf>,
    /// Worker threads of each task (the CPUs a task asks the scheduler for).
    pub threads: usize,
    /// Frames per second of `final.mp4`.
    pub fps: f64,
    /// Encode `final.mp4` in the finishing step (when ffmpeg is installed).
    pub video: bool,
    /// The `inlay` binary the tasks run (absolute; on a cluster, a path every node sees).
    pub binary: PathBuf,
}

/// The work of a farm, written once as `plan.json` and read by every task: values, not argv.
/// Every path is absolute.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// [`PLAN_VERSION`].
    pub version: u32,
    /// The scene file.
    pub scene: PathBuf,
    /// FNV-1a of the scene file's bytes when the plan was made: a task refuses a changed scene.
    pub scene_fingerprint: String,
    /// The `inlay` binary of the batch scripts.
    pub binary: PathBuf,
    /// The frame range as given (`A-B[:STEP]`).
    pub range: String,
    /// The frames, in order.
    pub frames: Vec<u32>,
    /// Tiles per frame (1: whole frames).
    pub tiles: u32,
    /// Worker threads of each task.
    pub threads: usize,
    /// Frames per second of `final.mp4`.
    pub fps: f64,
    /// Encode `final.mp4` when ffmpeg is installed.
    pub video: bool,
    /// The farm folder (plan, scripts, logs, done-records).
    pub dir: PathBuf,
    /// The finals: `frame_NNNN.exr` + `.png`, `final.mp4`.
    pub frames_dir: PathBuf,
    /// The tiles (`frame_NNNN.tileI.exr`) and merged layers (`frame_NNNN.layers.exr`).
    pub tiles_dir: PathBuf,
    /// The scheduler's per-task logs.
    pub logs_dir: PathBuf,
    /// The done-records.
    pub done_dir: PathBuf,
}

/// One task of a plan: a frame, or one tile of it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Task {
    /// The task's index, `0..task_count`.
    pub index: usize,
    /// The frame.
    pub frame: u32,
    /// The tile `(I, N)`, 1-based, when frames are split.
    pub tile: Option<(u32, u32)>,
}

impl std::fmt::Display for Task {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.tile {
            Some((i, n)) => write!(f, "task {} (frame {}, tile {i}/{n})", self.index, self.frame),
            None => write!(f, "task {} (frame {})", self.index, self.frame),
        }
    }
}

/// The scene file a farm input names: the file itself, or a project folder's `out/scene.json`.
pub fn scene_of(input: &Path) -> Result<PathBuf> {
    if !input.is_dir() {
        return Ok(input.to_path_buf());
    }
    if !input.join(crate::project::PROJECT_FILE).is_file() {
        bail!(
            "{}: a folder without {}: give a scene file or a project folder",
            input.display(),
            crate::project::PROJECT_FILE
        );
    }
    let project = crate::project::Project::load(input)?;
    let scene = input.join(&project.out).join("scene.json");
    if !scene.is_file() {
        bail!(
            "{}: the project has no {} yet: run `inlay run {}` first",
            input.display(),
            scene.display(),
            input.display()
        );
    }
    Ok(scene)
}

/// An absolute form of `path` (relative to the working directory), without `.` parts.
fn absolute(path: &Path) -> Result<PathBuf> {
    let abs = std::path::absolute(path).with_context(|| format!("{}: no absolute path", path.display()))?;
    Ok(abs.components().filter(|c| !matches!(c, std::path::Component::CurDir)).collect())
}

/// Checks the settings and the scene (it loads; its `sequence`, if any, spans the frames) and
/// makes the plan.
pub fn plan(s: &FarmSettings) -> Result<Plan> {
    if s.tiles == 0 {
        bail!("--tiles must be at least 1, got 0");
    }
    if !(s.fps.is_finite() && s.fps > 0.0) {
        bail!("--fps must be a positive number, got {}", s.fps);
    }
    crate::settings::Overrides::flags(Default::default(), Some(s.threads))
        .validate()
        .context("--cpus-per-task")?;
    let scene = absolute(&scene_of(&s.input)?)?;
    let loaded = inlay_scene::load_scene_frame(&scene, s.frames.first as i64)?;
    if let Some(seq) = loaded.file.sequence.as_ref().map(|q| q.resolve(&scene)).transpose()? {
        if !(seq.frames.spans(s.frames.first) && seq.frames.spans(s.frames.last)) {
            bail!(
                "--frames {}: outside the scene's sequence.frames {} ({})",
                s.frames,
                seq.frames,
                scene.display()
            );
        }
    }
    let rows = loaded.camera.height;
    if s.tiles > rows {
        bail!("--tiles {}: more tiles than the frame's {rows} rows", s.tiles);
    }
    let bytes = inlay_io::read_bytes(&scene, inlay_core::FileKind::Text)?;
    let dir = match &s.out {
        Some(d) => absolute(d)?,
        None => scene.parent().unwrap_or(Path::new("/")).join(DEFAULT_DIR),
    };
    Ok(Plan {
        version: PLAN_VERSION,
        scene,
        scene_fingerprint: fingerprint(&bytes),
        binary: absolute(&s.binary)?,
        range: s.frames.to_string(),
        frames: s.frames.frames(),
        tiles: s.tiles,
        threads: s.threads,
        fps: s.fps,
        video: s.video,
        frames_dir: dir.join("frames"),
        tiles_dir: dir.join("tiles"),
        logs_dir: dir.join("logs"),
        done_dir: dir.join("done"),
        dir,
    })
}

/// The 64-bit FNV-1a of `bytes`, as the tiles' render fingerprint ([`inlay_io::exr_io::TileTag`]).
fn fingerprint(bytes: &[u8]) -> String {
    inlay_io::exr_io::TileTag::fingerprint(bytes)
}

impl Plan {
    /// `dir/plan.json`.
    pub fn path(&self) -> PathBuf {
        self.dir.join(PLAN_FILE)
    }

    /// `frames 1-6 of SCENE × 2 tiles = 12 tasks`.
    pub fn summary(&self) -> String {
        let tiles = if self.tiles > 1 { format!(" × {} tiles", self.tiles) } else { String::new() };
        format!("frames {} of {}{tiles} = {} tasks", self.range, self.scene.display(), self.task_count())
    }

    /// The number of tasks: frames × tiles.
    pub fn task_count(&self) -> usize {
        self.frames.len() * self.tiles as usize
    }

    /// Task `index` (frame-major: the tiles of a frame are neighbours).
    pub fn task(&self, index: usize) -> Result<Task> {
        let n = self.task_count();
        if index >= n {
            bail!("--index {index}: the plan has {n} tasks (0..={})", n - 1);
        }
        let t = self.tiles as usize;
        let frame = self.frames[index / t];
        let tile = (t > 1).then(|| ((index % t) as u32 + 1, self.tiles));
        Ok(Task { index, frame, tile })
    }

    /// The files a task writes: the final and its picture, or the tile and its picture.
    pub fn task_outputs(&self, task: &Task) -> Vec<PathBuf> {
        let f = task.frame;
        let exr = match task.tile {
            Some((i, _)) => self.tiles_dir.join(format!("frame_{f:04}.tile{i}.exr")),
            None => self.frames_dir.join(format!("frame_{f:04}.exr")),
        };
        vec![exr.with_extension("png"), exr]
    }

    /// The final of frame `f`.
    pub fn final_of(&self, f: u32) -> PathBuf {
        self.frames_dir.join(format!("frame_{f:04}.exr"))
    }

    /// Writes the plan (and makes its folders).
    pub fn write(&self) -> Result<PathBuf> {
        for d in [&self.dir, &self.frames_dir, &self.logs_dir, &self.done_dir] {
            std::fs::create_dir_all(d).with_context(|| format!("{}: cannot create", d.display()))?;
        }
        if self.tiles > 1 {
            std::fs::create_dir_all(&self.tiles_dir)
                .with_context(|| format!("{}: cannot create", self.tiles_dir.display()))?;
        }
        let path = self.path();
        crate::write_json(&path, self)?;
        Ok(path)
    }

    /// Reads and checks a plan.
    pub fn read(path: &Path) -> Result<Self> {
        let text = inlay_io::read_text(path)?;
        let plan: Plan = serde_json::from_str(&text)
            .map_err(|e| crate::invalid!("{}: not a plan of `inlay farm` ({e})", path.display()))?;
        if plan.version != PLAN_VERSION {
            bail!(
                "{}: plan version {} (this inlay reads {PLAN_VERSION}): write the plan again",
                path.display(),
                plan.version
            );
        }
        if plan.frames.is_empty() || plan.tiles == 0 {
            bail!("{}: a plan without frames or tiles", path.display());
        }
        Ok(plan)
    }

    /// The fingerprint of the work (scene, frames, tiles, output folders; not the binary or
    /// the threads, which change no byte), which done-records name.
    fn fingerprint(&self) -> Result<String> {
        let work = (
            &self.scene,
            &self.scene_fingerprint,
            &self.frames,
            self.tiles,
            &self.frames_dir,
            &self.tiles_dir,
        );
        Ok(fingerprint(serde_json::to_string(&work)?.as_bytes()))
    }

    /// Fails when the scene file changed since the plan was made (done-records would lie).
    fn check_scene(&self) -> Result<()> {
        let bytes = inlay_io::read_bytes(&self.scene, inlay_core::FileKind::Text)?;
        if fingerprint(&bytes) != self.scene_fingerprint {
            bail!(
                "{}: the scene changed since {} was written: write the plan again (`inlay farm slurm|k8s …`)",
                self.scene.display(),
                self.path().display()
            );
        }
        Ok(())
    }

    /// The insertion of `frame` (a tile of it, or the composite of merged `layers`).
    fn insert_settings(
        &self,
        frame: u32,
        tile: Option<(u32, u32)>,
        layers: Option<PathBuf>,
    ) -> InsertSettings {
        let out = if tile.is_some() { &self.tiles_dir } else { &self.frames_dir };
        let mut s = InsertSettings::new(self.scene.clone(), out.clone());
        s.overrides = crate::settings::Overrides::flags(Default::default(), Some(self.threads));
        s.sequence = Some(SequenceSettings {
            frames: inlay_scene::FrameRange { first: frame, last: frame, step: 1 },
            fps: self.fps,
            video: false,
            tile: tile.map(|(i, n)| format!("{i}/{n}")),
            layers,
            interpolate: None,
        });
        s
    }
}

/// One file of a done-record.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DoneFile {
    /// The file.
    pub path: PathBuf,
    /// Its size in bytes.
    pub bytes: u64,
    /// FNV-1a of its bytes.
    pub fnv1a: String,
}

/// What a finished step wrote, so that a rerun can check it and stop at once.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DoneRecord {
    /// The plan's fingerprint.
    pub plan: String,
    /// What was done (`task 3 (frame 2, tile 2/2)`, `finish frame 2`).
    pub what: String,
    /// The inputs the step read from earlier steps (the tiles of a composite), as they were.
    pub inputs: Vec<DoneFile>,
    /// The outputs, as written.
    pub outputs: Vec<DoneFile>,
}

fn done_file(path: &Path) -> Result<DoneFile> {
    let bytes = inlay_io::read_bytes(path, inlay_core::FileKind::Image)?;
    Ok(DoneFile { path: path.to_path_buf(), bytes: bytes.len() as u64, fnv1a: fingerprint(&bytes) })
}

/// Why a step must run: `None` when its record names this plan, these inputs and outputs,
/// and every file still hashes as recorded.
fn stale(record: &Path, plan: &str, inputs: &[PathBuf], outputs: &[PathBuf]) -> Option<String> {
    let text = match inlay_io::read_text(record) {
        Ok(t) => t,
        Err(_) => return Some("not done yet".into()),
    };
    let Ok(r) = serde_json::from_str::<DoneRecord>(&text) else {
        return Some(format!("{}: unreadable done-record", record.display()));
    };
    if r.plan != plan {
        return Some(format!("{}: a record of another plan", record.display()));
    }
    let same = |files: &[DoneFile], paths: &[PathBuf]| {
        files.len() == paths.len() && files.iter().zip(paths).all(|(f, p)| &f.path == p)
    };
    if !same(&r.inputs, inputs) || !same(&r.outputs, outputs) {
        return Some(format!("{}: a record of other files", record.display()));
    }
    for f in r.inputs.iter().chain(&r.outputs) {
        match done_file(&f.path) {
            Ok(now) if now == *f => {}
            Ok(_) => return Some(format!("{} changed or is damaged", f.path.display())),
            Err(_) => return Some(format!("{} is missing", f.path.display())),
        }
    }
    None
}

fn write_record(
    record: &Path,
    plan: &str,
    what: &str,
    inputs: &[PathBuf],
    outputs: &[PathBuf],
) -> Result<()> {
    let r = DoneRecord {
        plan: plan.to_string(),
        what: what.to_string(),
        inputs: inputs.iter().map(|p| done_file(p)).collect::<Result<_>>()?,
        outputs: outputs.iter().map(|p| done_file(p)).collect::<Result<_>>()?,
    };
    crate::write_json(record, &r)
}

/// What a task or a finishing step did.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Its outputs were complete and valid: nothing run.
    AlreadyDone,
    /// Rendered (or composited) and recorded; the text says why it ran.
    Done(String),
}

/// Runs task `index` of the plan: renders its frame or tile through the insert stage, unless
/// its done-record shows the outputs complete and unchanged.
pub fn run_task(plan: &Plan, index: usize, observer: &dyn Observer) -> Result<Outcome> {
    let task = plan.task(index)?;
    plan.check_scene()?;
    let id = plan.fingerprint()?;
    let record = plan.done_dir.join(format!("task_{index:04}.json"));
    let outputs = plan.task_outputs(&task);
    let reason = match stale(&record, &id, &[], &outputs) {
        None => {
            observer.note(&format!(
                "{task}: already done ({} and its outputs check out); nothing to do",
                record.display()
            ));
            return Ok(Outcome::AlreadyDone);
        }
        Some(r) => r,
    };
    observer.note(&format!("{task}: rendering ({reason})"));
    let t0 = Instant::now();
    let s = plan.insert_settings(task.frame, task.tile, None);
    crate::insert::run(&s, observer).with_context(|| task.to_string())?;
    write_record(&record, &id, &task.to_string(), &[], &outputs)?;
    observer.note(&format!(
        "{task}: done in {:.2} s: {} (record {})",
        t0.elapsed().as_secs_f64(),
        outputs.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", "),
        record.display()
    ));
    Ok(Outcome::Done(reason))
}

/// Merges one frame's tiles (`tiles`, in order) into `out`: `inlay merge`, given by the caller.
pub type MergeTiles<'a> = &'a dyn Fn(&[PathBuf], &Path) -> Result<()>;

/// What the finishing step did.
#[derive(Debug, Default)]
pub struct FinishReport {
    /// Frames composited (or checked) now.
    pub composited: Vec<u32>,
    /// Frames whose finals were already complete.
    pub already_done: Vec<u32>,
    /// The video, when encoded.
    pub mp4: Option<PathBuf>,
    /// Why there is no video, when there is none.
    pub no_video: Option<String>,
}

/// The finishing step: checks that every task is done, merges each frame's tiles and
/// composites them (`--layers`), then encodes `final.mp4` when ffmpeg is installed. A frame
/// whose finals are recorded and unchanged is not done again.
pub fn finish(plan: &Plan, merge: MergeTiles<'_>, observer: &dyn Observer) -> Result<FinishReport> {
    plan.check_scene()?;
    let id = plan.fingerprint()?;
    // Every task's outputs first: a finishing step run too early says which are missing.
    let missing: Vec<String> = (0..plan.task_count())
        .filter_map(|i| {
            let task = plan.task(i).ok()?;
            let record = plan.done_dir.join(format!("task_{i:04}.json"));
            stale(&record, &id, &[], &plan.task_outputs(&task)).map(|why| format!("{task}: {why}"))
        })
        .collect();
    if !missing.is_empty() {
        bail!(
            "{} of {} tasks are not done ({}): run them first (`inlay farm task {} --index I`)",
            missing.len(),
            plan.task_count(),
            missing.join("; "),
            plan.path().display()
        );
    }
    let mut report = FinishReport::default();
    let mut pngs = Vec::new();
    let mut redone = false;
    for &f in &plan.frames {
        let finals = vec![plan.final_of(f).with_extension("png"), plan.final_of(f)];
        pngs.push(finals[0].clone());
        if plan.tiles == 1 {
            // Each task wrote its frame's finals itself.
            report.already_done.push(f);
            continue;
        }
        let tiles: Vec<PathBuf> = (1..=plan.tiles)
            .map(|i| plan.task_outputs(&Task { index: 0, frame: f, tile: Some((i, plan.tiles)) })[1].clone())
            .collect();
        let record = plan.done_dir.join(format!("finish_{f:04}.json"));
        let why = match stale(&record, &id, &tiles, &finals) {
            None => {
                report.already_done.push(f);
                continue;
            }
            Some(w) => w,
        };
        observer.note(&format!("frame {f}: merging {} tiles and compositing ({why})", plan.tiles));
        let layers = plan.tiles_dir.join(format!("frame_{f:04}.layers.exr"));
        merge(&tiles, &layers).with_context(|| format!("frame {f}: merging the tiles"))?;
        let s = plan.insert_settings(f, None, Some(layers));
        crate::insert::run(&s, observer).with_context(|| format!("frame {f}: compositing"))?;
        write_record(&record, &id, &format!("finish frame {f}"), &tiles, &finals)?;
        report.composited.push(f);
        redone = true;
    }
    // The video of the finals (what `inlay insert --frames` encodes itself in one process).
    let mp4 = plan.frames_dir.join("final.mp4");
    let record = plan.done_dir.join("finish_video.json");
    // The video's record names the rate too (it changes the video's bytes, not the frames').
    let video_id = format!("{id} fps {}", plan.fps);
    if !plan.video {
        report.no_video = Some("not asked (--no-video)".into());
    } else if plan.frames.len() < 2 {
        report.no_video = Some("one frame".into());
    } else if !crate::video::ffmpeg_available() {
        report.no_video = Some(format!(
            "ffmpeg is not installed (the frames are {}); install ffmpeg for the video",
            plan.frames_dir.join("frame_NNNN.png").display()
        ));
    } else if !redone && stale(&record, &video_id, &pngs, std::slice::from_ref(&mp4)).is_none() {
        report.mp4 = Some(mp4);
    } else {
        crate::video::encode_mp4(&pngs, plan.fps, &mp4)?;
        write_record(&record, &video_id, "finish video", &pngs, std::slice::from_ref(&mp4))?;
        report.mp4 = Some(mp4);
    }
    if let Some(why) = &report.no_video {
        observer.note(&format!("note: no final.mp4: {why}"));
    }
    Ok(report)
}

/// A word for a POSIX shell: single-quoted unless plainly safe.
pub fn shell_word(text: &str) -> String {
    let safe =
        !text.is_empty() && text.chars().all(|c| c.is_ascii_alphanumeric() || "-_./=:+,@%".contains(c));
    if safe {
        text.to_string()
    } else {
        format!("'{}'", text.replace('\'', r"'\''"))
    }
}

fn word(p: &Path) -> String {
    shell_word(&p.to_string_lossy())
}

/// The Slurm options of `inlay farm slurm`.
#[derive(Clone, Debug, Default)]
pub struct SlurmOptions {
    /// The partition (default: the cluster's default partition).
    pub partition: Option<String>,
}

/// The Slurm files `inlay farm slurm` writes.
#[derive(Clone, Debug)]
pub struct SlurmFiles {
    /// The job array of the render tasks.
    pub render: PathBuf,
    /// The finishing job.
    pub finish: PathBuf,
    /// `submit.sh`: both, the second after the first (what `--submit` does).
    pub submit: PathBuf,
}

/// The batch script of the render array: `--array=0-(T-1)`, a log per task, each task
/// `inlay farm task plan.json --index $SLURM_ARRAY_TASK_ID`.
pub fn slurm_render_script(plan: &Plan, o: &SlurmOptions) -> String {
    let t = plan.task_count();
    let mut s = String::from("#!/bin/bash\n");
    s += &format!("# inlay farm: {}; written by `inlay farm slurm`.\n", plan.summary());
    s += "#SBATCH --job-name=inlay-render\n";
    s += &format!("#SBATCH --array=0-{}\n", t - 1);
    s += &format!("#SBATCH --cpus-per-task={}\n", plan.threads);
    s += &format!("#SBATCH --output={}\n", plan.logs_dir.join("task_%A_%a.out").display());
    if let Some(p) = &o.partition {
        s += &format!("#SBATCH --partition={p}\n");
    }
    s += "#SBATCH --requeue\n";
    s += "set -eu\n";
    s += &format!(
        "exec {} farm task {} --index \"$SLURM_ARRAY_TASK_ID\"\n",
        word(&plan.binary),
        word(&plan.path())
    );
    s
}

/// The batch script of the finishing job (submitted with `--dependency=afterok:<array>`).
pub fn slurm_finish_script(plan: &Plan, o: &SlurmOptions) -> String {
    let mut s = String::from("#!/bin/bash\n");
    s += "# inlay farm: merge the tiles, composite, encode final.mp4; after the render array.\n";
    s += "#SBATCH --job-name=inlay-finish\n";
    s += &format!("#SBATCH --cpus-per-task={}\n", plan.threads);
    s += &format!("#SBATCH --output={}\n", plan.logs_dir.join("finish_%j.out").display());
    if let Some(p) = &o.partition {
        s += &format!("#SBATCH --partition={p}\n");
    }
    s += "#SBATCH --requeue\n";
    s += "set -eu\n";
    s += &format!("exec {} farm finish {}\n", word(&plan.binary), word(&plan.path()));
    s
}

/// Writes `render.sbatch`, `finish.sbatch` and `submit.sh` into the farm folder.
pub fn write_slurm(plan: &Plan, o: &SlurmOptions) -> Result<SlurmFiles> {
    let files = SlurmFiles {
        render: plan.dir.join("render.sbatch"),
        finish: plan.dir.join("finish.sbatch"),
        submit: plan.dir.join("submit.sh"),
    };
    crate::write_text(&files.render, &slurm_render_script(plan, o))?;
    crate::write_text(&files.finish, &slurm_finish_script(plan, o))?;
    let submit = format!(
        "#!/bin/sh\n# Submits the render array, then the finishing job after it (`inlay farm slurm --submit`).\n\
         set -eu\njid=$(sbatch --parsable {render})\njid=${{jid%%;*}}\n\
         fid=$(sbatch --parsable --dependency=afterok:\"$jid\" {finish})\nfid=${{fid%%;*}}\n\
         echo \"render array $jid ({t} tasks), finishing job $fid\"\n",
        render = word(&files.render),
        finish = word(&files.finish),
        t = plan.task_count()
    );
    crate::write_text(&files.submit, &submit)?;
    Ok(files)
}

/// The job ids of a submission.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Submitted {
    /// The render array's job id.
    pub render: String,
    /// The finishing job's id.
    pub finish: String,
    /// The array's tasks.
    pub tasks: usize,
}

/// Runs `sbatch --parsable` with `args` in `dir`; returns the job id.
fn sbatch(args: &[String], dir: &Path) -> Result<String> {
    let out = std::process::Command::new("sbatch")
        .arg("--parsable")
        .args(args)
        .current_dir(dir)
        .output()
        .map_err(|e| crate::invalid!("cannot run `sbatch` ({e}): is Slurm installed here?"))?;
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let last = err.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("no message");
        bail!("sbatch {} failed ({}): {last}", args.join(" "), out.status);
    }
    // `--parsable` prints `id` or `id;cluster`.
    let id = text.trim().split(';').next().unwrap_or("").to_string();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        bail!("sbatch {}: expected a job id, got {:?}", args.join(" "), text.trim());
    }
    Ok(id)
}

/// Submits the render array, then the finishing job with `--dependency=afterok:<array id>`;
/// records the ids in `jobs.json`.
pub fn submit_slurm(plan: &Plan, files: &SlurmFiles) -> Result<Submitted> {
    let render = sbatch(&[files.render.to_string_lossy().into_owned()], &plan.dir)?;
    let finish = sbatch(
        &[format!("--dependency=afterok:{render}"), files.finish.to_string_lossy().into_owned()],
        &plan.dir,
    )
    .with_context(|| format!("the render array is submitted as job {render}"))?;
    let s = Submitted { render, finish, tasks: plan.task_count() };
    crate::write_json(&plan.dir.join("jobs.json"), &s)?;
    Ok(s)
}

/// The options of `inlay farm k8s`.
#[derive(Clone, Debug)]
pub struct K8sOptions {
    /// The container image with `inlay` on its PATH.
    pub image: String,
    /// The persistent volume claim holding the project, mounted at the scene's folder.
    pub claim: String,
    /// Pods at once.
    pub parallelism: usize,
}

/// The Kubernetes files `inlay farm k8s` writes.
#[derive(Clone, Debug)]
pub struct K8sFiles {
    /// The render Job (Indexed, one completion per task).
    pub render: PathBuf,
    /// The finishing Job (apply once the render Job is complete).
    pub finish: PathBuf,
}

/// A YAML string scalar (JSON's quoting is valid YAML).
fn yaml_str(text: &str) -> String {
    serde_json::Value::String(text.to_string()).to_string()
}

/// The folder the claim is mounted at: the scene's folder (the farm folder must be inside it).
fn mount_of(plan: &Plan) -> Result<PathBuf> {
    let mount = plan.scene.parent().unwrap_or(Path::new("/")).to_path_buf();
    if !plan.dir.starts_with(&mount) {
        bail!(
            "--out {}: the Kubernetes Jobs mount the project volume at the scene's folder {}; \
             put the farm folder inside it",
            plan.dir.display(),
            mount.display()
        );
    }
    Ok(mount)
}

fn k8s_job(plan: &Plan, o: &K8sOptions, name: &str, indexed: bool, command: &str) -> Result<String> {
    let mount = mount_of(plan)?;
    let mut y = String::new();
    y += "apiVersion: batch/v1\nkind: Job\n";
    y += &format!("metadata:\n  name: {name}\n  labels:\n    app.kubernetes.io/name: inlay\n");
    y += "spec:\n";
    if indexed {
        let t = plan.task_count();
        y += "  completionMode: Indexed\n";
        y += &format!("  completions: {t}\n");
        y += &format!("  parallelism: {}\n", o.parallelism.min(t).max(1));
        y += &format!("  backoffLimit: {}\n", 3 * t);
    } else {
        y += "  completions: 1\n  parallelism: 1\n  backoffLimit: 3\n";
    }
    y += "  template:\n    spec:\n      restartPolicy: OnFailure\n      containers:\n";
    y += &format!("        - name: {}\n", if indexed { "render" } else { "finish" });
    y += &format!("          image: {}\n", yaml_str(&o.image));
    y += "          command: [\"/bin/sh\", \"-c\"]\n";
    y += &format!("          args: [{}]\n", yaml_str(command));
    y += "          resources:\n";
    y += &format!("            requests: {{ cpu: \"{}\", memory: \"1Gi\" }}\n", plan.threads);
    y += "          volumeMounts:\n";
    y += &format!(
        "            - name: project\n              mountPath: {}\n",
        yaml_str(&mount.to_string_lossy())
    );
    y += "      volumes:\n        - name: project\n          persistentVolumeClaim:\n";
    y += &format!("            claimName: {}\n", yaml_str(&o.claim));
    Ok(y)
}

/// The render Job: Indexed, `completions` = the task count, each pod
/// `inlay farm task plan.json --index $JOB_COMPLETION_INDEX`.
pub fn k8s_render_manifest(plan: &Plan, o: &K8sOptions) -> Result<String> {
    let cmd = format!("exec inlay farm task {} --index \"$JOB_COMPLETION_INDEX\"", word(&plan.path()));
    let head =
        format!("# inlay farm: {}; apply, then k8s-finish.yaml once this Job is complete.\n", plan.summary());
    Ok(head + &k8s_job(plan, o, "inlay-render", true, &cmd)?)
}

/// The finishing Job: one pod running `inlay farm finish plan.json`.
pub fn k8s_finish_manifest(plan: &Plan, o: &K8sOptions) -> Result<String> {
    let cmd = format!("exec inlay farm finish {}", word(&plan.path()));
    let head = "# inlay farm: merge the tiles, composite, encode final.mp4 (after inlay-render completes).\n";
    Ok(head.to_string() + &k8s_job(plan, o, "inlay-finish", false, &cmd)?)
}

/// Writes `k8s-render.yaml` and `k8s-finish.yaml` into the farm folder.
pub fn write_k8s(plan: &Plan, o: &K8sOptions) -> Result<K8sFiles> {
    if o.parallelism == 0 {
        bail!("--parallelism must be at least 1");
    }
    let files =
        K8sFiles { render: plan.dir.join("k8s-render.yaml"), finish: plan.dir.join("k8s-finish.yaml") };
    crate::write_text(&files.render, &k8s_render_manifest(plan, o)?)?;
    crate::write_text(&files.finish, &k8s_finish_manifest(plan, o)?)?;
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(frames: &[u32], tiles: u32) -> Plan {
        let dir = PathBuf::from("/p/farm");
        Plan {
            version: PLAN_VERSION,
            scene: "/p/scene.json".into(),
            scene_fingerprint: "0".into(),
            binary: "/usr/bin/inlay".into(),
            range: "1-3".into(),
            frames: frames.to_vec(),
            tiles,
            threads: 2,
            fps: 24.0,
            video: true,
            frames_dir: dir.join("frames"),
            tiles_dir: dir.join("tiles"),
            logs_dir: dir.join("logs"),
            done_dir: dir.join("done"),
            dir,
        }
    }

    #[test]
    fn tasks_are_frame_major_and_cover_every_tile_once() {
        let p = plan(&[1, 3, 5], 2);
        assert_eq!(p.task_count(), 6);
        let tasks: Vec<Task> = (0..6).map(|i| p.task(i).unwrap()).collect();
        assert_eq!(tasks[0], Task { index: 0, frame: 1, tile: Some((1, 2)) });
        assert_eq!(tasks[3], Task { index: 3, frame: 3, tile: Some((2, 2)) });
        assert_eq!(tasks[5], Task { index: 5, frame: 5, tile: Some((2, 2)) });
        assert!(p.task(6).unwrap_err().to_string().contains("6 tasks"));
        let whole = plan(&[1, 3, 5], 1);
        assert_eq!(whole.task(2).unwrap(), Task { index: 2, frame: 5, tile: None });
        assert_eq!(
            whole.task_outputs(&whole.task(2).unwrap())[1],
            PathBuf::from("/p/farm/frames/frame_0005.exr")
        );
        assert_eq!(p.task_outputs(&tasks[3])[1], PathBuf::from("/p/farm/tiles/frame_0003.tile2.exr"));
    }

    #[test]
    fn scripts_name_the_array_the_logs_and_the_plan() {
        let p = plan(&[1, 2, 3], 2);
        let o = SlurmOptions { partition: Some("gpu".into()) };
        let r = slurm_render_script(&p, &o);
        assert!(r.contains("#SBATCH --array=0-5\n"), "{r}");
        assert!(r.contains("#SBATCH --output=/p/farm/logs/task_%A_%a.out\n"), "{r}");
        assert!(r.contains("#SBATCH --partition=gpu\n"), "{r}");
        assert!(r.contains("#SBATCH --cpus-per-task=2\n"), "{r}");
        assert!(
            r.contains("/usr/bin/inlay farm task /p/farm/plan.json --index \"$SLURM_ARRAY_TASK_ID\""),
            "{r}"
        );
        let f = slurm_finish_script(&p, &SlurmOptions::default());
        assert!(f.contains("farm finish /p/farm/plan.json") && !f.contains("--partition"), "{f}");
        assert_eq!(shell_word("a b'c"), r"'a b'\''c'");
        assert_eq!(shell_word("/x/y.json"), "/x/y.json");
    }

    #[test]
    fn k8s_needs_the_farm_inside_the_mounted_folder() {
        let mut p = plan(&[1, 2], 1);
        let o = K8sOptions { image: "inlay:1".into(), claim: "c".into(), parallelism: 8 };
        let y = k8s_render_manifest(&p, &o).unwrap();
        assert!(y.contains("completions: 2\n") && y.contains("parallelism: 2\n"), "{y}");
        p.dir = "/elsewhere/farm".into();
        assert!(k8s_render_manifest(&p, &o).unwrap_err().to_string().contains("inside it"));
    }
}
