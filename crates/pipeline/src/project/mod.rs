//! A project folder: `project.toml` naming the raw captures, the whole pipeline run on it in
//! [`Stage::ORDER`], every artifact kept in `out/`, and a stage skipped when its input files,
//! its options and its artifacts are unchanged (a hash of each in `<stage>.stage.json`).
//!
//! `project.toml` holds `plate`; `[calibrate]` with `images`, `reference`, `board` ("9x6"),
//! `square` (metres) and optionally `fix_k3`, `zero_tangent`, `fix_aspect`; one `[[ball]]` per
//! mirror-ball view with the bracketed `images` and a `times` file; `[probe]` with the ball's
//! `circle` ("CX,CY,R"), `rotate` (azimuth of the first ball photo's camera, degrees),
//! `second_angle`, `width`; `[scene]` with the ground (`ground_size`, `ground_albedo`), the
//! synthetic `objects` (the scene schema's, mesh paths relative to the project) and the render
//! settings (`spp`, `seed`, `max_depth`, `exposure`: a number, `auto`, or `board` to measure it
//! on the reference view's white squares of reflectance `board_reflectance`).

use std::path::{Component, Path, PathBuf};
use std::time::Instant;

use serde::Deserialize;

use crate::{bail, Context, Observer, Result, Stage};

mod real;
pub use real::{validate_all as validate_real, RealCfg};

/// Name of the project file inside a project folder.
pub const PROJECT_FILE: &str = "project.toml";

/// `project.toml`.
#[derive(Clone, Deserialize, Debug, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Project {
    /// Artifact folder, relative to the project.
    #[serde(default = "default_out")]
    pub out: String,
    /// The background photo (the reference view without the board).
    pub plate: String,
    /// Chessboard calibration.
    pub calibrate: CalibrateCfg,
    /// Mirror-ball views (one or two), each a bracket of exposures.
    pub ball: Vec<BallCfg>,
    /// Unwrapping of the ball.
    pub probe: ProbeCfg,
    /// The scene built around the calibrated camera and the probe.
    pub scene: SceneCfg,
    /// Real objects of the plate whose proxies are found from photos (stereo, registration).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub real: Vec<RealCfg>,
}

fn default_out() -> String {
    "out".into()
}

/// `[calibrate]`.
#[derive(Clone, Deserialize, Debug, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrateCfg {
    /// Chessboard photos (the reference included).
    pub images: Vec<String>,
    /// The photo taken from the plate's viewpoint with the board on the table.
    pub reference: String,
    /// Inner corners, `COLSxROWS`.
    pub board: String,
    /// Square side, metres.
    pub square: f64,
    /// Keep k3 = 0.
    #[serde(default)]
    pub fix_k3: bool,
    /// Keep p1 = p2 = 0.
    #[serde(default)]
    pub zero_tangent: bool,
    /// Keep fx = fy.
    #[serde(default)]
    pub fix_aspect: bool,
}

/// `[[ball]]`.
#[derive(Clone, Deserialize, Debug, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct BallCfg {
    /// Bracketed 8-bit photos.
    pub images: Vec<String>,
    /// Times file (`filename time` lines).
    pub times: String,
}

/// `[probe]`.
#[derive(Clone, Deserialize, Debug, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct ProbeCfg {
    /// The ball's circle `CX,CY,R` (or `auto`).
    pub circle: String,
    /// Azimuth (degrees, counter-clockwise from world +X seen from above) of the first ball
    /// photo's camera as seen from the ball.
    #[serde(default)]
    pub rotate: f64,
    /// How much further round the second view's camera is, degrees.
    #[serde(default = "default_second_angle")]
    pub second_angle: f64,
    /// Lat-long width of the environment.
    #[serde(default = "default_env_width")]
    pub width: usize,
}

fn default_second_angle() -> f64 {
    90.0
}
fn default_env_width() -> usize {
    256
}

/// `[scene]`.
#[derive(Clone, Deserialize, Debug, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct SceneCfg {
    /// Edge of the square ground plane, metres.
    #[serde(default = "default_ground_size")]
    pub ground_size: f64,
    /// Ground (table) albedo.
    pub ground_albedo: [f32; 3],
    /// Synthetic objects, in the scene schema's `objects` shape.
    pub objects: Vec<toml::Value>,
    /// Samples per pixel of the insertion.
    #[serde(default = "default_spp")]
    pub spp: u32,
    /// Seed.
    #[serde(default)]
    pub seed: u64,
    /// Longest path.
    #[serde(default = "default_max_depth")]
    pub max_depth: u32,
    /// Radiance scale from the probe to the plate: a number, `auto` (plate / local render over
    /// the ground of known albedo) or `board` (measured on the white squares of the chessboard
    /// in `calibrate.reference`, shot with the plate's exposure).
    #[serde(default = "default_exposure")]
    pub exposure: String,
    /// Reflectance of the board's white squares, for `exposure = "board"`.
    #[serde(default = "default_board_reflectance")]
    pub board_reflectance: f32,
    /// The local scene (the scene schema's `local`: the ground's outline clicked on the plate
    /// as `ground_pixels`, or `ground_points`, and where its albedo comes from).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub local: Option<inlay_scene::LocalSpec>,
}

fn default_ground_size() -> f64 {
    4.0
}
fn default_spp() -> u32 {
    32
}
fn default_max_depth() -> u32 {
    4
}
fn default_exposure() -> String {
    "auto".into()
}
fn default_board_reflectance() -> f32 {
    inlay_composite::DEFAULT_WHITE_REFLECTANCE
}

/// Whether a stage ran or was skipped.
#[derive(Clone, Debug, serde::Serialize)]
pub struct StageReport {
    /// Stage name (`hdr_0`, `hdr_1` for the ball views).
    pub stage: String,
    /// `ran` or `skipped`.
    pub status: &'static str,
    /// Wall time, seconds (0 when skipped).
    pub seconds: f64,
}

impl Project {
    /// Parses and checks a project file's text; `path` names it in messages.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        // Path-tracking, so that an unknown key or a bad value names its key (`probe.bogus:
        // unknown key (valid: …)`) on one line.
        let p: Project = serde_path_to_error::deserialize(toml::Deserializer::new(text)).map_err(|e| {
            let key = e.path().to_string();
            let inner = e.into_inner();
            let line = inner.span().map(|s| text[..s.start.min(text.len())].lines().count().max(1));
            let (key, what) = inlay_core::names::unknown_key(&key, inner.message())
                .unwrap_or((key, inner.message().to_string()));
            let at = line.map_or(String::new(), |l| format!(" (line {l})"));
            let key = if key.is_empty() || key == "." { String::new() } else { format!("{key}: ") };
            crate::Error::Invalid(format!("{}: {key}{what}{at}", path.display()))
        })?;
        p.validate().with_context(|| path.display().to_string())?;
        Ok(p)
    }

    /// Reads and checks `dir/project.toml`.
    pub fn load(dir: &Path) -> Result<Self> {
        let path = dir.join(PROJECT_FILE);
        let text = inlay_io::read_text(&path)?;
        Self::parse(&text, &path)
    }

    /// Writes the project file into `dir`.
    pub fn save(&self, dir: &Path) -> Result<()> {
        self.save_with_header(dir, "")
    }

    /// Writes the project file into `dir` after `header` (comment lines).
    pub fn save_with_header(&self, dir: &Path, header: &str) -> Result<()> {
        let text = toml::to_string_pretty(self).map_err(|e| crate::invalid!("project.toml: {e}"))?;
        crate::write_text(&dir.join(PROJECT_FILE), &format!("{header}{text}"))
    }

    /// Checks every value, naming its key.
    pub fn validate(&self) -> Result<()> {
        let out = Path::new(&self.out);
        if out.as_os_str().is_empty() || !out.components().all(|c| matches!(c, Component::Normal(_))) {
            bail!("out = {:?} must be a relative folder inside the project", self.out);
        }
        if self.ball.is_empty() || self.ball.len() > 2 {
            bail!("need one or two [[ball]] views, got {}", self.ball.len());
        }
        if !self.calibrate.images.contains(&self.calibrate.reference) {
            bail!("calibrate.reference {:?} is not one of calibrate.images", self.calibrate.reference);
        }
        crate::calibrate::parse_board(&self.calibrate.board, self.calibrate.square, "calibrate.board")?;
        crate::probe::Circle::parse(&self.probe.circle).context("probe.circle")?;
        for (key, v) in [("probe.rotate", self.probe.rotate), ("probe.second_angle", self.probe.second_angle)]
        {
            if !v.is_finite() {
                bail!("{key} = {v}: must be a finite angle in degrees");
            }
        }
        if self.probe.width < 8 || self.probe.width > 16384 {
            bail!("probe.width = {}: must be in 8..=16384", self.probe.width);
        }
        let s = &self.scene;
        let render = inlay_scene::RenderOverrides {
            spp: Some(s.spp),
            max_depth: Some(s.max_depth),
            ..Default::default()
        };
        inlay_scene::RenderSpec::default().with_overrides(&render, inlay_scene::SettingOrigin::Project)?;
        if !(s.ground_size.is_finite() && s.ground_size > 0.0) {
            bail!("scene.ground_size = {}: must be a positive length in metres", s.ground_size);
        }
        if !s.ground_albedo.iter().all(|a| a.is_finite() && (0.0..=1.0).contains(a)) {
            bail!("scene.ground_albedo = {:?}: each must be in [0, 1]", s.ground_albedo);
        }
        let r = s.board_reflectance;
        if !(r.is_finite() && r > 0.0 && r <= 1.0) {
            bail!("scene.board_reflectance = {r}: must be in (0, 1]");
        }
        crate::insert::Exposure::parse(&s.exposure, || self.board_spec(Path::new("")), "scene.exposure")?;
        real::validate_all(&self.real)?;
        // The objects against the scene schema now, so that a typo is caught before the
        // stages before the scene's have run.
        for (i, object) in s.objects.iter().enumerate() {
            let parsed: std::result::Result<inlay_scene::ObjectSpec, _> =
                serde_path_to_error::deserialize(object.clone());
            if let Err(e) = parsed {
                let path = e.path().to_string();
                let msg = e.inner().to_string();
                let (key, what) = inlay_core::names::unknown_key(&path, &msg).unwrap_or((path, msg));
                let key = if key == "." { String::new() } else { format!(".{key}") };
                bail!("scene.objects[{i}]{key}: {what}");
            }
        }
        Ok(())
    }

    /// The stage records a run of this project writes, in run order: each stage with its
    /// record's name (`hdr_1` for the second ball view, `stereo_<name>`, `register_<name>`,
    /// `hull_<name>` for the real objects), as [`run_project`] names them.
    pub fn stage_records(&self) -> Vec<(Stage, String)> {
        let mut names = Vec::new();
        for stage in Stage::ORDER {
            let modelled = |yes: bool| {
                self.real
                    .iter()
                    .filter(move |r| r.model.is_some() == yes)
                    .map(move |r| (stage, format!("{}_{}", stage.name(), r.name)))
            };
            match stage {
                Stage::Hdr => {
                    names.extend((0..self.ball.len()).map(|i| (stage, format!("{}_{i}", stage.name()))))
                }
                Stage::Stereo | Stage::Register => names.extend(modelled(true)),
                Stage::Hull => names.extend(modelled(false)),
                other => names.push((other, other.name().to_string())),
            }
        }
        names
    }

    /// The insertion's exposure as the project states it (`scene.exposure`), the board's
    /// reference view resolved inside `dir`.
    pub fn insert_exposure(&self, dir: &Path) -> Result<crate::insert::Exposure> {
        crate::insert::Exposure::parse(&self.scene.exposure, || self.board_spec(dir), "scene.exposure")
    }

    /// The chessboard of the reference view as `--exposure board` needs it.
    fn board_spec(&self, dir: &Path) -> Result<crate::board::BoardExposureSpec> {
        let c = &self.calibrate;
        let board = crate::calibrate::parse_board(&c.board, c.square, "calibrate.board")?;
        crate::board::BoardExposureSpec::new(dir.join(&c.reference), board, self.scene.board_reflectance)
            .context("scene.board_reflectance")
    }
}

/// The file of the stage record `name` (one of [`Project::stage_records`]) in the artifact
/// folder `out`: there once the stage has finished.
pub fn record_file(out: &Path, name: &str) -> PathBuf {
    out.join(format!("{name}.stage.json"))
}

/// 64-bit FNV-1a, the stage-input hash (stable across runs and platforms).
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= x as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
        // A length marker so that concatenations of different splits differ.
        for x in (b.len() as u64).to_le_bytes() {
            self.0 ^= x as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
}

/// The hash of a file's bytes.
fn file_hash(p: &Path) -> Result<String> {
    let mut h = Fnv::new();
    // Inputs and artifacts are images at most: read within that limit, regular files only.
    h.bytes(&inlay_io::read_bytes(p, inlay_core::FileKind::Image)?);
    Ok(format!("{:016x}", h.0))
}

/// One run of a stage: its input files, its options (as text), the artifacts it writes.
struct StageRun {
    stage: Stage,
    /// The record's name: the stage's, with the ball view for hdr (`hdr_1`).
    name: String,
    inputs: Vec<PathBuf>,
    options: String,
    artifacts: Vec<PathBuf>,
}

/// The record of a finished stage (`<stage>.stage.json`).
#[derive(serde::Serialize, Deserialize)]
struct StageRecord {
    stage: String,
    hash: String,
    inputs: Vec<PathBuf>,
    artifacts: Vec<PathBuf>,
    /// The hash of each artifact as written, so a damaged or replaced artifact reruns the stage.
    #[serde(default)]
    artifact_hashes: Vec<String>,
    seconds: f64,
}

impl StageRun {
    fn hash(&self) -> Result<String> {
        let mut h = Fnv::new();
        // The program's version too: a new release may change what a stage makes.
        h.bytes(env!("CARGO_PKG_VERSION").as_bytes());
        h.bytes(self.name.as_bytes());
        h.bytes(self.options.as_bytes());
        for p in &self.inputs {
            let data = inlay_io::read_bytes(p, inlay_core::FileKind::Image)
                .with_context(|| format!("stage {}: cannot read input {}", self.name, p.display()))?;
            h.bytes(p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default().as_bytes());
            h.bytes(&data);
        }
        Ok(format!("{:016x}", h.0))
    }

    /// True when the stored record matches `hash` and every artifact is as it was written.
    fn is_current(&self, record: &Path, hash: &str) -> bool {
        let Ok(text) = inlay_io::read_text(record) else { return false };
        let Ok(r) = serde_json::from_str::<StageRecord>(&text) else { return false };
        r.hash == hash
            && r.artifacts == self.artifacts
            && r.artifact_hashes.len() == self.artifacts.len()
            && self
                .artifacts
                .iter()
                .zip(&r.artifact_hashes)
                .all(|(a, h)| file_hash(a).ok().as_deref() == Some(h))
    }
}

/// Runs `stage` unless it is current; its record is written only once it finished.
fn run_stage(
    out: &Path,
    stage: StageRun,
    force: bool,
    observer: &dyn Observer,
    f: impl FnOnce() -> Result<()>,
) -> Result<StageReport> {
    let record = out.join(format!("{}.stage.json", stage.name));
    let hash = stage.hash()?;
    if !force && stage.is_current(&record, &hash) {
        observer.status(&format!("stage {}: skipped (inputs unchanged)", stage.name));
        return Ok(StageReport { stage: stage.name, status: "skipped", seconds: 0.0 });
    }
    crate::check_cancel(observer, || format!("interrupted before stage {}", stage.name))?;
    // A stale record goes first: a stage stopped half-way is never taken as finished.
    if record.exists() {
        std::fs::remove_file(&record).with_context(|| format!("removing {}", record.display()))?;
    }
    let t0 = Instant::now();
    f().map_err(|e| e.context(format!("stage {}", stage.name)))?;
    let seconds = t0.elapsed().as_secs_f64();
    let artifact_hashes = stage.artifacts.iter().map(|a| file_hash(a)).collect::<Result<Vec<_>>>()?;
    let rec = StageRecord {
        stage: stage.stage.name().to_string(),
        hash,
        inputs: stage.inputs,
        artifacts: stage.artifacts,
        artifact_hashes,
        seconds,
    };
    crate::write_json(&record, &rec)?;
    observer.status(&format!("stage {}: ran in {seconds:.2} s", stage.name));
    Ok(StageReport { stage: stage.name, status: "ran", seconds })
}

/// How to run a project.
#[derive(Clone, Debug, Default)]
pub struct RunSettings {
    /// Run every stage even when its inputs did not change.
    pub force: bool,
    /// Samples per pixel of the insertion (default: the project's `scene.spp`).
    pub spp: Option<u32>,
    /// Worker threads (None: all cores).
    pub threads: Option<usize>,
    /// Stop after this stage (a studio's preview needs the scene, not the final insertion).
    pub until: Option<Stage>,
}

/// Runs the project's pipeline in [`Stage::ORDER`]; returns one report per stage. A cancelled
/// run keeps the records of the stages that finished, so the next run resumes after them.
pub fn run_project(dir: &Path, settings: &RunSettings, observer: &dyn Observer) -> Result<Vec<StageReport>> {
    run_project_value(dir, &Project::load(dir)?, settings, observer)
}

/// [`run_project`] of a project given as a value (checked here) whose paths are relative to
/// `dir`.
pub fn run_project_value(
    dir: &Path,
    p: &Project,
    settings: &RunSettings,
    observer: &dyn Observer,
) -> Result<Vec<StageReport>> {
    p.validate()?;
    let flags = inlay_scene::RenderOverrides { spp: settings.spp, ..Default::default() };
    crate::settings::Overrides::flags(flags, settings.threads).validate()?;
    let out = dir.join(&p.out);
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    let mut reports = Vec::new();
    let camera = out.join("camera.json");
    let env = out.join("env.exr");
    let scene = out.join("scene.json");
    let balls: Vec<PathBuf> = (0..p.ball.len()).map(|i| out.join(format!("ball_{i}.exr"))).collect();
    let ctx = Ctx {
        p,
        dir,
        out: &out,
        camera: &camera,
        env: &env,
        scene: &scene,
        balls: &balls,
        settings,
        observer,
    };
    for stage in Stage::ORDER {
        match stage {
            Stage::Calibrate => calibrate_stage(&ctx, stage, &mut reports)?,
            Stage::Hdr => hdr_stages(&ctx, stage, &mut reports)?,
            Stage::Probe => probe_stage(&ctx, stage, &mut reports)?,
            Stage::Stereo => real::stereo_stages(&ctx, stage, &mut reports)?,
            Stage::Register => real::register_stages(&ctx, stage, &mut reports)?,
            Stage::Hull => real::hull_stages(&ctx, stage, &mut reports)?,
            Stage::Scene => scene_stage(&ctx, stage, &mut reports)?,
            Stage::Insert => insert_stage(&ctx, stage, &mut reports)?,
            Stage::Track => unreachable!("track is not in a project's order"),
        }
        if settings.until == Some(stage) {
            break;
        }
    }
    let summary = inlay_io::to_json_pretty(&reports)?;
    crate::write_text(&out.join("run.json"), &summary)?;
    Ok(reports)
}

/// What every stage of a project run sees: the project, its folders and artifact paths.
#[derive(Clone, Copy)]
struct Ctx<'a> {
    p: &'a Project,
    dir: &'a Path,
    out: &'a Path,
    camera: &'a Path,
    env: &'a Path,
    scene: &'a Path,
    balls: &'a [PathBuf],
    settings: &'a RunSettings,
    observer: &'a dyn Observer,
}

/// Chessboard photos -> camera.json (world = the reference view's board).
fn calibrate_stage(c: &Ctx<'_>, stage: Stage, reports: &mut Vec<StageReport>) -> Result<()> {
    let Ctx { p, dir, out, camera, settings, observer, .. } = *c;
    let rel = |s: &str| dir.join(s);
    let c = &p.calibrate;
    let images: Vec<PathBuf> = c.images.iter().map(|s| rel(s)).collect();
    let run = StageRun {
        stage,
        name: stage.name().into(),
        inputs: images.clone(),
        options: serde_json::to_string(c)?,
        artifacts: vec![camera.to_path_buf()],
    };
    reports.push(run_stage(out, run, settings.force, observer, || {
        let board = crate::calibrate::parse_board(&c.board, c.square, "calibrate.board")?;
        let flags = inlay_calibrate::CalibrationFlags {
            fix_k3: c.fix_k3,
            zero_tangent: c.zero_tangent,
            fix_aspect: c.fix_aspect,
            ..Default::default()
        };
        let s =
            crate::calibrate::CalibrateSettings::new(images.clone(), board, Some(&rel(&c.reference)), flags)?;
        let cal = crate::calibrate::run(&s, observer)?;
        crate::calibrate::save(&cal, camera)
    })?);
    Ok(())
}

/// Each ball view's bracket -> ball_N.exr.
fn hdr_stages(c: &Ctx<'_>, stage: Stage, reports: &mut Vec<StageReport>) -> Result<()> {
    let Ctx { p, dir, out, balls, settings, observer, .. } = *c;
    let rel = |s: &str| dir.join(s);
    for (i, b) in p.ball.iter().enumerate() {
        let imgs: Vec<PathBuf> = b.images.iter().map(|s| rel(s)).collect();
        let mut inputs = imgs.clone();
        inputs.push(rel(&b.times));
        let run = StageRun {
            stage,
            name: format!("{}_{i}", stage.name()),
            inputs,
            options: serde_json::to_string(b)?,
            artifacts: vec![balls[i].clone()],
        };
        reports.push(run_stage(out, run, settings.force, observer, || {
            let s = crate::hdr::HdrSettings::new(imgs.clone(), crate::hdr::Times::File(rel(&b.times)));
            let made = crate::hdr::run(&s, observer)?;
            crate::hdr::save(&made.map, &balls[i])?;
            let response = crate::hdr::sidecar(&balls[i], "response.json");
            crate::write_json(&response, &made.response)
        })?);
    }
    Ok(())
}

/// Unwrap (and merge the second view) -> env.exr in the world frame.
fn probe_stage(c: &Ctx<'_>, stage: Stage, reports: &mut Vec<StageReport>) -> Result<()> {
    let Ctx { p, out, env, balls, settings, observer, .. } = *c;
    let pr = &p.probe;
    let run = StageRun {
        stage,
        name: stage.name().into(),
        inputs: balls.to_vec(),
        options: serde_json::to_string(pr)?,
        artifacts: vec![env.to_path_buf(), out.join(crate::probe::CIRCLE_PNG)],
    };
    reports.push(run_stage(out, run, settings.force, observer, || {
        let circle = crate::probe::Circle::parse(&pr.circle)?;
        let mut s = crate::probe::ProbeSettings::ball(balls[0].clone(), circle, pr.width);
        s.picture_dir = Some(out.to_path_buf());
        s.rotate_deg = pr.rotate;
        s.second = balls.get(1).map(|b| crate::probe::SecondView {
            photo: b.clone(),
            circle: None,
            angle_deg: pr.second_angle,
        });
        let made = crate::probe::run(&s, observer)?;
        inlay_io::write_rgb(env, &made.env)?;
        let auto = crate::preview::Look::Radiance(inlay_composite::PreviewExposure::Auto);
        crate::preview::write_rgb_beside(env, &made.env, auto)?;
        Ok(())
    })?);
    Ok(())
}

/// Camera + env + ground + objects -> scene.json (paths relative to it).
fn scene_stage(c: &Ctx<'_>, stage: Stage, reports: &mut Vec<StageReport>) -> Result<()> {
    let Ctx { p, dir, out, camera, env, scene, settings, observer, .. } = *c;
    let rel = |s: &str| dir.join(s);
    let (json, object_files) = scene_json(p, dir);
    let mut inputs = vec![camera.to_path_buf(), env.to_path_buf(), rel(&p.plate)];
    inputs.extend(object_files);
    for r in &p.real {
        inputs.push(r.proxy_source(out));
        inputs.extend(r.source_files(dir));
    }
    let run = StageRun {
        stage,
        name: stage.name().into(),
        inputs,
        options: format!(
            "{}|{}|{}",
            serde_json::to_string(&p.scene)?,
            p.plate,
            serde_json::to_string(&p.real)?
        ),
        artifacts: vec![scene.to_path_buf()],
    };
    reports.push(run_stage(out, run, settings.force, observer, || {
        // Built as a value, checked by the scene loader before it is written, so a
        // bad object is reported by this stage with its key. The registered proxies last.
        let mut json = json.clone();
        let up = "../".repeat(Path::new(&p.out).components().count());
        if let Some(list) = json["objects"].as_array_mut() {
            list.extend(real::scene_objects(p, out, dir, &up)?);
        }
        let text = inlay_io::to_json_pretty(&json)?;
        inlay_scene::load_scene_str(&text, false, out)
            .map_err(|e| crate::Error::from(e).context(scene.display().to_string()))?;
        crate::write_text(scene, &text)
    })?);
    Ok(())
}

/// Render local + objects, composite over the plate -> final.exr/.png.
fn insert_stage(c: &Ctx<'_>, stage: Stage, reports: &mut Vec<StageReport>) -> Result<()> {
    let Ctx { p, dir, out, camera, env, scene, settings, observer, .. } = *c;
    let rel = |s: &str| dir.join(s);
    let s = &p.scene;
    let fin = out.join("final.exr");
    let spp = settings.spp.unwrap_or(s.spp);
    let exposure = p.insert_exposure(dir)?;
    let board = matches!(exposure, crate::insert::Exposure::Board(_));
    let mut artifacts = vec![fin.clone(), fin.with_extension("png")];
    let mut inputs = vec![scene.to_path_buf(), camera.to_path_buf(), env.to_path_buf(), rel(&p.plate)];
    inputs.extend(s.objects.iter().filter_map(|o| o.get("path")?.as_str().map(&rel)));
    inputs.extend(p.real.iter().map(|r| r.mesh_file(dir, out)));
    if board {
        artifacts.push(crate::board::record_path(&fin));
        inputs.push(rel(&p.calibrate.reference));
    }
    let run = StageRun {
        stage,
        name: stage.name().into(),
        inputs,
        options: format!(
            "spp {spp} seed {} exposure {} reflectance {}",
            s.seed, s.exposure, s.board_reflectance
        ),
        artifacts,
    };
    reports.push(run_stage(out, run, settings.force, observer, || {
        let mut is = crate::insert::InsertSettings::new(scene.to_path_buf(), fin.clone());
        is.overrides = crate::settings::Overrides {
            render: inlay_scene::RenderOverrides { spp: Some(spp), seed: Some(s.seed), ..Default::default() },
            threads: settings.threads,
            origin: inlay_scene::SettingOrigin::Project,
        };
        is.passes = Some(out.join("passes"));
        is.exposure = exposure.clone();
        crate::insert::run(&is, observer).map(|_| ())
    })?);
    Ok(())
}

/// The scene artifact of a project (paths relative to `out/`) and the object files it names.
fn scene_json(p: &Project, dir: &Path) -> (serde_json::Value, Vec<PathBuf>) {
    let s = &p.scene;
    let up = "../".repeat(Path::new(&p.out).components().count());
    let mut objects = Vec::new();
    let mut object_files = Vec::new();
    for o in &s.objects {
        let mut v = serde_json::to_value(o).unwrap_or(serde_json::Value::Null);
        if let Some(path) = v.get("path").and_then(|x| x.as_str()).map(str::to_string) {
            if Path::new(&path).is_relative() {
                object_files.push(dir.join(&path));
                v["path"] = serde_json::Value::String(format!("{up}{path}"));
            }
        }
        objects.push(v);
    }
    let json = serde_json::json!({
        "version": 1,
        "camera": "camera.json",
        "plate": format!("{up}{}", p.plate),
        "environment": {"path": "env.exr", "rotation_deg": 0.0, "intensity": 1.0},
        "ground": {"z": 0.0, "size": s.ground_size, "albedo": s.ground_albedo, "shadow_catcher": true},
        "objects": objects,
        "render": {"spp": s.spp, "max_depth": s.max_depth, "seed": s.seed, "filter": "box"}
    });
    let mut json = json;
    if let Some(local) = &s.local {
        json["local"] = serde_json::to_value(local).unwrap_or(serde_json::Value::Null);
    }
    (json, object_files)
}
