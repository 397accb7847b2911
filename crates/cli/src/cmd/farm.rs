//! `inlay farm`: a sequence spread over a batch scheduler (Slurm job arrays, Kubernetes
//! Indexed Jobs): the plan, the scripts or manifests, one task, the finishing step.

use std::path::{Path, PathBuf};

use anyhow::Result;
use inlay_pipeline::farm::{self, FarmSettings, Plan};

/// Render a sequence on a batch scheduler: a task per frame (or per frame × tile), then a
/// finishing step that merges the tiles, composites and encodes the MP4.
///
/// `inlay farm slurm SCENE --frames A-B [--tiles N]` writes, under `--out` (default `farm/`
/// beside the scene), the plan `plan.json` (frames, tiles, scene, binary, folders, read by every
/// task), `render.sbatch` (a job array of the tasks, a log per task in `logs/`),
/// `finish.sbatch` (the finishing job) and `submit.sh`; `--submit` submits both (the second
/// with `--dependency=afterok:<array id>`) and prints the job ids. `inlay farm k8s` writes the
/// matching Indexed Job manifests instead. Each task is `inlay farm task plan.json --index I`
/// and the finishing step `inlay farm finish plan.json`; both are idempotent (a rerun writes
/// the same bytes, and one whose outputs are complete and unchanged exits at once). See
/// docs/farm.md.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    command: Farm,
}

#[derive(clap::Subcommand, Debug)]
enum Farm {
    /// Write the plan and the Slurm batch scripts (job array + finishing job); --submit runs sbatch.
    Slurm(SlurmArgs),
    /// Write the plan and the Kubernetes Indexed Job manifests (render Job + finishing Job).
    K8s(K8sArgs),
    /// Run one task of a plan (what each array task or pod runs): its frame or tile.
    Task(TaskArgs),
    /// The finishing step of a plan: merge each frame's tiles, composite, encode final.mp4.
    Finish(FinishArgs),
}

/// What the plan is made of (shared by `slurm` and `k8s`).
#[derive(clap::Args, Debug)]
struct PlanArgs {
    /// The scene file (a sequence: its `sequence` key gives plates and cameras), or a project
    /// folder (its out/scene.json after `inlay run`).
    scene: PathBuf,
    /// The frames, A-B[:STEP].
    #[arg(long, value_name = "A-B[:STEP]")]
    frames: String,
    /// Split every frame into N bands, one task each (merged and composited by the finishing step).
    #[arg(long, default_value_t = 1, value_name = "N")]
    tiles: u32,
    /// The farm folder: plan, scripts, logs/, done/, frames/ (the finals), tiles/ (default:
    /// farm/ beside the scene).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// CPUs (render threads) of each task.
    #[arg(long, default_value_t = 1, value_name = "C")]
    cpus_per_task: usize,
    /// Frames per second of final.mp4.
    #[arg(long, default_value_t = farm::DEFAULT_FPS)]
    fps: f64,
    /// Do not encode final.mp4 in the finishing step.
    #[arg(long)]
    no_video: bool,
    /// The inlay binary the tasks run, a path every node sees (default: this one).
    #[arg(long, value_name = "PATH")]
    binary: Option<PathBuf>,
}

#[derive(clap::Args, Debug)]
struct SlurmArgs {
    #[command(flatten)]
    plan: PlanArgs,
    /// The Slurm partition (default: the cluster's default).
    #[arg(long)]
    partition: Option<String>,
    /// Submit with sbatch (the render array, then the finishing job after it) and print the job ids.
    #[arg(long)]
    submit: bool,
}

#[derive(clap::Args, Debug)]
struct K8sArgs {
    #[command(flatten)]
    plan: PlanArgs,
    /// The container image (inlay on its PATH).
    #[arg(long, default_value = "inlay:latest")]
    image: String,
    /// The persistent volume claim holding the project; mounted at the scene's folder.
    #[arg(long, default_value = "inlay-project")]
    claim: String,
    /// Pods of the render Job at once.
    #[arg(long, default_value_t = 8)]
    parallelism: usize,
}

#[derive(clap::Args, Debug)]
struct TaskArgs {
    /// The plan (farm/plan.json).
    plan: PathBuf,
    /// The task's index, 0..T-1 ($SLURM_ARRAY_TASK_ID, $JOB_COMPLETION_INDEX).
    #[arg(long)]
    index: usize,
}

#[derive(clap::Args, Debug)]
struct FinishArgs {
    /// The plan (farm/plan.json).
    plan: PathBuf,
}

impl PlanArgs {
    /// The validated plan.
    fn plan(&self) -> Result<Plan> {
        let frames =
            inlay_scene::FrameRange::parse(&self.frames).map_err(|e| anyhow::anyhow!("--frames {e}"))?;
        let binary = match &self.binary {
            Some(b) => b.clone(),
            None => std::env::current_exe()?,
        };
        let s = FarmSettings {
            input: self.scene.clone(),
            frames,
            tiles: self.tiles,
            out: self.out.clone(),
            threads: self.cpus_per_task,
            fps: self.fps,
            video: !self.no_video,
            binary,
        };
        let plan = farm::plan(&s)?;
        inlay_pipeline::check_outputs([plan.path().as_path()], [plan.dir.as_path()])?;
        Ok(plan)
    }
}

/// Runs `inlay farm`.
pub fn run(a: Args) -> Result<()> {
    match a.command {
        Farm::Slurm(s) => slurm(s),
        Farm::K8s(k) => k8s(k),
        Farm::Task(t) => task(t),
        Farm::Finish(f) => finish(f),
    }
}

fn tasks_line(plan: &Plan) -> String {
    let tiles = if plan.tiles > 1 { format!(" × {} tiles", plan.tiles) } else { String::new() };
    format!("{} frame(s) {}{tiles} = {} tasks", plan.frames.len(), plan.range, plan.task_count())
}

fn slurm(a: SlurmArgs) -> Result<()> {
    let plan = a.plan.plan()?;
    let path = plan.write()?;
    let o = farm::SlurmOptions { partition: a.partition.clone() };
    let files = farm::write_slurm(&plan, &o)?;
    eprintln!(
        "planned {}: wrote {}, {}, {}, {}",
        tasks_line(&plan),
        path.display(),
        files.render.display(),
        files.finish.display(),
        files.submit.display()
    );
    if a.submit {
        let ids = farm::submit_slurm(&plan, &files)?;
        println!("render array: job {} ({} tasks)", ids.render, ids.tasks);
        println!("finishing job: job {} (after ok of {})", ids.finish, ids.render);
        eprintln!(
            "logs in {}; finals in {}; job ids in {}",
            plan.logs_dir.display(),
            plan.frames_dir.display(),
            plan.dir.join("jobs.json").display()
        );
    } else {
        eprintln!("submit with: sh {}   (or give --submit)", files.submit.display());
    }
    Ok(())
}

fn k8s(a: K8sArgs) -> Result<()> {
    let plan = a.plan.plan()?;
    let o = farm::K8sOptions { image: a.image.clone(), claim: a.claim.clone(), parallelism: a.parallelism };
    // The manifests are checked (the farm folder inside the mounted one) before anything is written.
    farm::k8s_render_manifest(&plan, &o)?;
    let path = plan.write()?;
    let files = farm::write_k8s(&plan, &o)?;
    eprintln!(
        "planned {}: wrote {}, {}, {}",
        tasks_line(&plan),
        path.display(),
        files.render.display(),
        files.finish.display()
    );
    eprintln!(
        "run with: kubectl apply -f {} && kubectl wait --for=condition=complete job/inlay-render --timeout=24h \
         && kubectl apply -f {}",
        files.render.display(),
        files.finish.display()
    );
    Ok(())
}

fn task(a: TaskArgs) -> Result<()> {
    let plan = Plan::read(&a.plan)?;
    let observer = crate::util::Terminal::new();
    farm::run_task(&plan, a.index, &observer)?;
    Ok(())
}

fn finish(a: FinishArgs) -> Result<()> {
    let plan = Plan::read(&a.plan)?;
    let observer = crate::util::Terminal::new();
    let merge = |tiles: &[PathBuf], out: &Path| -> inlay_pipeline::Result<()> {
        crate::cmd::merge::run(crate::cmd::merge::Args { tiles: tiles.to_vec(), out: out.to_path_buf() })
            .map_err(|e| inlay_pipeline::invalid!("{}", chain(&e)))
    };
    let r = farm::finish(&plan, &merge, &observer)?;
    let list = |v: &[u32]| v.iter().map(u32::to_string).collect::<Vec<_>>().join(", ");
    if r.composited.is_empty() && plan.tiles > 1 {
        eprintln!("finish: every frame was already composited and unchanged ({})", list(&r.already_done));
    } else if plan.tiles > 1 {
        eprintln!("finish: composited frame(s) {}", list(&r.composited));
    }
    match &r.mp4 {
        Some(p) => eprintln!(
            "finish: {} frames in {}, video {}",
            plan.frames.len(),
            plan.frames_dir.display(),
            p.display()
        ),
        None => eprintln!("finish: {} frames in {}", plan.frames.len(), plan.frames_dir.display()),
    }
    Ok(())
}

/// An error chain as one line.
fn chain(e: &anyhow::Error) -> String {
    e.chain().map(|c| c.to_string()).collect::<Vec<_>>().join(": ")
}
