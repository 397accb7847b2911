//! `inlay run PROJECT`: the whole pipeline on a project folder of raw captures, with every
//! stage's artifact kept and stages whose inputs did not change skipped.

use std::path::{Component, Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use serde::Deserialize;

/// Name of the project file inside PROJECT.
pub const PROJECT_FILE: &str = "project.toml";

/// Run calibrate → hdr → probe → scene → insert on a project folder.
///
/// PROJECT holds `project.toml` naming the raw captures (paths relative to the folder):
/// `plate`; `[calibrate]` with `images`, `reference`, `board` ("9x6"), `square` (metres) and
/// optionally `fix_k3`, `zero_tangent`, `fix_aspect`; one `[[ball]]` per mirror-ball view with
/// the bracketed `images` and a `times` file; `[probe]` with the ball's `circle` ("CX,CY,R"),
/// `rotate` (azimuth of the first ball photo's camera, degrees), `second_angle`, `width`;
/// `[scene]` with the ground (`ground_size`, `ground_albedo`), the synthetic `objects` (the
/// scene schema's, mesh paths relative to the project) and the render settings (`spp`, `seed`,
/// `max_depth`, `exposure`: a number, `auto`, or `board` to measure it on the reference view's
/// white squares of reflectance `board_reflectance`). Every artifact goes to `out` (default `out/`): camera.json,
/// ball_N.exr, env.exr, scene.json, final.exr/.png and passes/. Each stage stores a hash of
/// its input files and options beside its artifacts (`<stage>.stage.json`) and is skipped when
/// that hash and the artifacts are unchanged.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The project folder (holding project.toml).
    pub project: PathBuf,
    /// Run every stage even when its inputs did not change.
    #[arg(long)]
    pub force: bool,
    /// Samples per pixel of the insertion renders (default: the project's `scene.spp`).
    #[arg(long)]
    pub spp: Option<u32>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// `project.toml`.
#[derive(Deserialize, Debug, serde::Serialize)]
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
}

fn default_out() -> String {
    "out".into()
}

/// `[calibrate]`.
#[derive(Deserialize, Debug, serde::Serialize)]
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
#[derive(Deserialize, Debug, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct BallCfg {
    /// Bracketed 8-bit photos.
    pub images: Vec<String>,
    /// Times file (`filename time` lines).
    pub times: String,
}

/// `[probe]`.
#[derive(Deserialize, Debug, serde::Serialize)]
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
#[derive(Deserialize, Debug, serde::Serialize)]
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
    /// Stage name.
    pub stage: String,
    /// `ran` or `skipped`.
    pub status: &'static str,
    /// Wall time, seconds (0 when skipped).
    pub seconds: f64,
}

/// Reads and checks `PROJECT/project.toml`.
pub fn load_project(dir: &Path) -> Result<Project> {
    let path = dir.join(PROJECT_FILE);
    let text = std::fs::read_to_string(&path).with_context(|| format!("{}: cannot read", path.display()))?;
    let p: Project =
        toml::from_str(&text).with_context(|| format!("{}: not a valid project", path.display()))?;
    let out = Path::new(&p.out);
    if out.as_os_str().is_empty() || !out.components().all(|c| matches!(c, Component::Normal(_))) {
        bail!("{}: out = {:?} must be a relative folder inside the project", path.display(), p.out);
    }
    if p.ball.is_empty() || p.ball.len() > 2 {
        bail!("{}: need one or two [[ball]] views, got {}", path.display(), p.ball.len());
    }
    if !p.calibrate.images.contains(&p.calibrate.reference) {
        bail!(
            "{}: calibrate.reference {:?} is not one of calibrate.images",
            path.display(),
            p.calibrate.reference
        );
    }
    Ok(p)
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

/// One stage: its input files, its options (as text), the artifacts it writes.
struct Stage {
    name: String,
    inputs: Vec<PathBuf>,
    options: String,
    artifacts: Vec<PathBuf>,
}

impl Stage {
    fn hash(&self) -> Result<String> {
        let mut h = Fnv::new();
        // The program's version too: a new release may change what a stage makes.
        h.bytes(env!("CARGO_PKG_VERSION").as_bytes());
        h.bytes(self.name.as_bytes());
        h.bytes(self.options.as_bytes());
        for p in &self.inputs {
            let data = std::fs::read(p)
                .with_context(|| format!("stage {}: cannot read input {}", self.name, p.display()))?;
            h.bytes(p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default().as_bytes());
            h.bytes(&data);
        }
        Ok(format!("{:016x}", h.0))
    }
}

/// Runs `stage` unless its stored hash matches and its artifacts exist.
fn run_stage(out: &Path, stage: Stage, force: bool, f: impl FnOnce() -> Result<()>) -> Result<StageReport> {
    let record = out.join(format!("{}.stage.json", stage.name));
    let hash = stage.hash()?;
    let stored = std::fs::read_to_string(&record)
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v["hash"].as_str().map(str::to_string));
    if !force && stored.as_deref() == Some(hash.as_str()) && stage.artifacts.iter().all(|a| a.is_file()) {
        println!("stage {}: skipped (inputs unchanged)", stage.name);
        return Ok(StageReport { stage: stage.name, status: "skipped", seconds: 0.0 });
    }
    let t0 = Instant::now();
    f().with_context(|| format!("stage {}", stage.name))?;
    let seconds = t0.elapsed().as_secs_f64();
    let json = serde_json::to_string_pretty(&serde_json::json!({
        "stage": stage.name,
        "hash": hash,
        "inputs": stage.inputs,
        "artifacts": stage.artifacts,
        "seconds": seconds,
    }))?;
    write_text(&record, &json)?;
    println!("stage {}: ran in {seconds:.2} s", stage.name);
    Ok(StageReport { stage: stage.name, status: "ran", seconds })
}

/// Writes a text file atomically.
pub fn write_text(path: &Path, text: &str) -> Result<()> {
    inlay_io::write_atomic(path, |w| {
        std::io::Write::write_all(w, text.as_bytes()).map_err(|e| inlay_io::IoError::new(path, e))
    })?;
    Ok(())
}

/// Runs the project's pipeline; returns one report per stage.
pub fn run_project(a: &Args) -> Result<Vec<StageReport>> {
    let dir = &a.project;
    let p = load_project(dir)?;
    let out = dir.join(&p.out);
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    let rel = |s: &str| dir.join(s);
    let mut reports = Vec::new();

    // 1. calibrate: chessboard photos -> camera.json (world = the reference view's board).
    let camera = out.join("camera.json");
    let c = &p.calibrate;
    let images: Vec<PathBuf> = c.images.iter().map(|s| rel(s)).collect();
    let stage = Stage {
        name: "calibrate".into(),
        inputs: images.clone(),
        options: serde_json::to_string(c)?,
        artifacts: vec![camera.clone()],
    };
    reports.push(run_stage(&out, stage, a.force, || {
        super::calibrate::run(super::calibrate::Args {
            images: images.clone(),
            board: c.board.clone(),
            square: c.square,
            out: camera.clone(),
            reference: Some(rel(&c.reference)),
            fix_k3: c.fix_k3,
            zero_tangent: c.zero_tangent,
            fix_aspect: c.fix_aspect,
            overlay: None,
            json: false,
        })
    })?);

    // 2. hdr: each ball view's bracket -> ball_N.exr.
    let mut balls = Vec::new();
    for (i, b) in p.ball.iter().enumerate() {
        let exr = out.join(format!("ball_{i}.exr"));
        let imgs: Vec<PathBuf> = b.images.iter().map(|s| rel(s)).collect();
        let mut inputs = imgs.clone();
        inputs.push(rel(&b.times));
        let stage = Stage {
            name: format!("hdr_{i}"),
            inputs,
            options: serde_json::to_string(b)?,
            artifacts: vec![exr.clone()],
        };
        reports.push(run_stage(&out, stage, a.force, || {
            super::hdr::run(super::hdr::Args {
                images: imgs.clone(),
                out: exr.clone(),
                times: vec![rel(&b.times).to_string_lossy().into_owned()],
                response: None,
                response_out: None,
                method: "debevec".into(),
                lambda: inlay_hdr::response::DEFAULT_LAMBDA,
                samples: inlay_hdr::response::DEFAULT_SAMPLES,
                iterations: inlay_hdr::response::DEFAULT_ROBERTSON_ITERATIONS,
                weighting: "noise".into(),
                align: false,
                deghost: false,
                reference: None,
                plot: None,
                json: false,
            })
        })?);
        balls.push(exr);
    }

    // 3. probe: unwrap (and merge the second view) -> env.exr in the world frame.
    let env = out.join("env.exr");
    let pr = &p.probe;
    let stage = Stage {
        name: "probe".into(),
        inputs: balls.clone(),
        options: serde_json::to_string(pr)?,
        artifacts: vec![env.clone()],
    };
    reports.push(run_stage(&out, stage, a.force, || {
        super::probe::run(super::probe::Args {
            input: balls[0].clone(),
            out: env.clone(),
            circle: Some(pr.circle.clone()),
            second: balls.get(1).cloned(),
            second_angle: pr.second_angle,
            second_circle: None,
            camera: None,
            focal_px: None,
            from: "latlong".into(),
            format: "latlong".into(),
            width: Some(pr.width),
            rotate: pr.rotate,
            supersample: inlay_probe::resample::DEFAULT_SUPERSAMPLE,
            lights: None,
            sun_illuminance: None,
            keep_lights: false,
            json: false,
        })
    })?);

    // 4. scene: camera + env + ground + objects -> scene.json (paths relative to it).
    let scene = out.join("scene.json");
    let s = &p.scene;
    let up = "../".repeat(Path::new(&p.out).components().count());
    let mut objects = Vec::new();
    let mut object_files = Vec::new();
    for o in &s.objects {
        let mut v = serde_json::to_value(o)?;
        if let Some(path) = v.get("path").and_then(|x| x.as_str()).map(str::to_string) {
            if Path::new(&path).is_relative() {
                object_files.push(rel(&path));
                v["path"] = serde_json::Value::String(format!("{up}{path}"));
            }
        }
        objects.push(v);
    }
    let spp = a.spp.unwrap_or(s.spp);
    let mut inputs = vec![camera.clone(), env.clone(), rel(&p.plate)];
    inputs.extend(object_files);
    let stage = Stage {
        name: "scene".into(),
        inputs,
        options: format!("{}|{}", serde_json::to_string(s)?, p.plate),
        artifacts: vec![scene.clone()],
    };
    reports.push(run_stage(&out, stage, a.force, || {
        let json = serde_json::json!({
            "version": 1,
            "camera": "camera.json",
            "plate": format!("{up}{}", p.plate),
            "environment": {"path": "env.exr", "rotation_deg": 0.0, "intensity": 1.0},
            "ground": {"z": 0.0, "size": s.ground_size, "albedo": s.ground_albedo, "shadow_catcher": true},
            "objects": objects,
            "render": {"spp": s.spp, "max_depth": s.max_depth, "seed": s.seed, "filter": "box"}
        });
        write_text(&scene, &(serde_json::to_string_pretty(&json)? + "\n"))?;
        // Load it once so that a bad object is reported by this stage, with its key.
        inlay_scene::load_scene(&scene)?;
        Ok(())
    })?);

    // 5. insert: render local + objects, composite over the plate -> final.exr/.png.
    let fin = out.join("final.exr");
    let passes = out.join("passes");
    let board = s.exposure.trim().eq_ignore_ascii_case("board");
    let mut argv: Vec<std::ffi::OsString> =
        vec!["insert".into(), scene.clone().into(), "--out".into(), fin.clone().into()];
    let mut flag = |k: &str, v: std::ffi::OsString| {
        argv.push(format!("--{k}").into());
        argv.push(v);
    };
    flag("spp", spp.to_string().into());
    flag("seed", s.seed.to_string().into());
    if let Some(t) = a.threads {
        flag("threads", t.to_string().into());
    }
    flag("passes", passes.clone().into());
    flag("mode", "differential".into());
    flag("exposure", s.exposure.clone().into());
    flag("smooth", inlay_composite::DEFAULT_CHANGE_SIGMA_PX.to_string().into());
    let mut artifacts = vec![fin.clone(), fin.with_extension("png")];
    if board {
        flag("reference", rel(&c.reference).into());
        flag("board", c.board.clone().into());
        flag("square", c.square.to_string().into());
        flag("reflectance", s.board_reflectance.to_string().into());
        artifacts.push(super::board_exposure::record_path(&fin));
    }
    let stage = Stage {
        name: "insert".into(),
        inputs: {
            let mut v = vec![scene.clone(), camera.clone(), env.clone(), rel(&p.plate)];
            v.extend(s.objects.iter().filter_map(|o| o.get("path")?.as_str().map(&rel)));
            if board {
                v.push(rel(&c.reference));
            }
            v
        },
        options: format!(
            "spp {spp} seed {} exposure {} reflectance {}",
            s.seed, s.exposure, s.board_reflectance
        ),
        artifacts,
    };
    reports.push(run_stage(&out, stage, a.force, || {
        // Through insert's own flag parser, so the stage passes exactly what a user would type.
        let cmd = <super::insert::Args as clap::Args>::augment_args(clap::Command::new("insert"));
        let m = cmd.try_get_matches_from(&argv).context("insert stage: building its arguments")?;
        let args = <super::insert::Args as clap::FromArgMatches>::from_arg_matches(&m)
            .context("insert stage: building its arguments")?;
        super::insert::run(args)
    })?);

    let summary = serde_json::to_string_pretty(&reports)?;
    write_text(&out.join("run.json"), &(summary + "\n"))?;
    Ok(reports)
}

/// Runs `inlay run`.
pub fn run(a: Args) -> Result<()> {
    let reports = run_project(&a)?;
    let ran = reports.iter().filter(|r| r.status == "ran").count();
    if ran == 0 {
        println!("run: every stage skipped (nothing changed); artifacts in {}", a.project.display());
    } else {
        let total: f64 = reports.iter().map(|r| r.seconds).sum();
        println!("run: {ran} of {} stages ran in {total:.2} s", reports.len());
    }
    Ok(())
}
