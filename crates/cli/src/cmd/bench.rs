//! `inlay bench`: render the benchmark scenes against their Mitsuba references.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use inlay_core::{Image, Rgb};
use inlay_render::{RenderOptions, RenderScene, Visibility};

/// RMSE that defines "equal quality".
const TARGET_RMSE: f64 = 0.01;

/// Render each benchmark scene that has a reference at a fixed spp and report time, samples/s,
/// RMSE against the reference and the equal-quality time t·(RMSE/0.01)², beside the peers'
/// figures from `peers.json`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The benchmark kit (scenes/, refs/, peers.json).
    #[arg(long, default_value = "../shared/bench")]
    pub bench_dir: PathBuf,
    /// Samples per pixel.
    #[arg(long, default_value_t = 64)]
    pub spp: u32,
    /// Runs per scene (seeds S, S + 1, …); the median time and mean RMSE are reported.
    #[arg(long, default_value_t = 1)]
    pub runs: u32,
    /// First seed S.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Only scenes whose name contains this.
    #[arg(long)]
    pub scene: Option<String>,
    /// Worker threads (default: all cores).
    #[arg(long, value_parser = crate::util::parse_threads)]
    pub threads: Option<usize>,
    /// Write each render here as `<scene>_seed<N>.exr`.
    #[arg(long)]
    pub out_dir: Option<PathBuf>,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// One scene's figures.
#[derive(serde::Serialize, Debug)]
pub struct SceneResult {
    scene: String,
    spp: u32,
    runs: u32,
    render_s_median: f64,
    render_s_runs: Vec<f64>,
    samples_per_s: f64,
    rmse: f64,
    rmse_runs: Vec<f64>,
    mean_rel_diff: f64,
    p999_abs_err: f64,
    time_for_rmse_0_01_s: f64,
    mitsuba_multijitter_time_for_rmse_0_01_s: Option<f64>,
    speedup_vs_mitsuba_multijitter: Option<f64>,
}

fn rmse(a: &Image<Rgb>, b: &Image<Rgb>) -> f64 {
    let se: f64 = a.data.iter().zip(&b.data).map(|(x, y)| (*x - *y).as_dvec3().length_squared()).sum();
    (se / (3.0 * a.data.len() as f64)).sqrt()
}

fn p999(a: &Image<Rgb>, b: &Image<Rgb>) -> f64 {
    let mut e: Vec<f64> =
        a.data.iter().zip(&b.data).map(|(x, y)| (*x - *y).as_dvec3().abs().element_sum() / 3.0).collect();
    e.sort_by(f64::total_cmp);
    e[((e.len() as f64 * 0.999) as usize).min(e.len() - 1)]
}

fn peer_time(peers: &serde_json::Value, scene: &str) -> Option<f64> {
    peers.get("scenes")?.get(scene)?.get("mitsuba_multijitter")?.get("time_for_rmse_0.01_s")?.as_f64()
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[s.len() / 2]
}

/// Peak resident memory of this process in MB (Linux `VmHWM`), if known.
pub fn peak_rss_mb() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Benchmark scenes of `dir` that have references, sorted by name.
pub fn bench_scenes(dir: &Path) -> Result<Vec<(String, PathBuf, PathBuf)>> {
    let scenes = dir.join("scenes");
    let mut out = Vec::new();
    let entries = std::fs::read_dir(&scenes)
        .with_context(|| format!("{}: no benchmark kit here (give --bench-dir)", scenes.display()))?;
    for e in entries {
        let p = e?.path();
        if p.extension().and_then(|x| x.to_str()) != Some("json") {
            continue;
        }
        let name = p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let r = dir.join("refs").join(format!("{name}.exr"));
        if r.is_file() {
            out.push((name, p, r));
        }
    }
    out.sort();
    Ok(out)
}

/// Runs `inlay bench`.
pub fn run(a: Args) -> Result<()> {
    if a.spp == 0 || a.runs == 0 {
        bail!("--spp and --runs must be at least 1");
    }
    let peers: serde_json::Value = std::fs::read_to_string(a.bench_dir.join("peers.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(serde_json::Value::Null);
    let mut results = Vec::new();
    for (name, scene_path, ref_path) in bench_scenes(&a.bench_dir)? {
        if a.scene.as_ref().is_some_and(|f| !name.contains(f.as_str())) {
            continue;
        }
        let scene = inlay_scene::load_scene(&scene_path)?;
        let reference = inlay_io::read_rgb(&ref_path)?;
        let rs = RenderScene::build(&scene, Visibility::All);
        let mut times = Vec::new();
        let mut errs = Vec::new();
        let mut last = None;
        for seed in a.seed..a.seed + a.runs as u64 {
            let opts = RenderOptions { spp: a.spp, seed, threads: a.threads, ..Default::default() };
            let (passes, secs) =
                inlay_pipeline::render::render_observed(&rs, opts, &name, &crate::util::Terminal::new())?;
            if !passes.complete {
                bail!("interrupted");
            }
            let img = passes.beauty_image();
            if (img.width, img.height) != (reference.width, reference.height) {
                bail!(
                    "{}: reference is {}x{}, render {}x{}",
                    ref_path.display(),
                    reference.width,
                    reference.height,
                    img.width,
                    img.height
                );
            }
            times.push(secs);
            errs.push(rmse(&img, &reference));
            if let Some(d) = &a.out_dir {
                let look =
                    inlay_pipeline::preview::Look::Radiance(inlay_composite::PreviewExposure::Scale(1.0));
                inlay_pipeline::preview::write_rgb_and_picture(
                    &d.join(format!("{name}_seed{seed}.exr")),
                    &img,
                    look,
                )?;
            }
            last = Some(img);
        }
        let img = last.context("no run")?;
        let t = median(&times);
        let e = errs.iter().sum::<f64>() / errs.len() as f64;
        let eq = t * (e / TARGET_RMSE).powi(2);
        let mean = img.mean().as_dvec3().element_sum();
        let mean_ref = reference.mean().as_dvec3().element_sum();
        let peer = peer_time(&peers, &name);
        results.push(SceneResult {
            scene: name,
            spp: a.spp,
            runs: a.runs,
            render_s_median: t,
            render_s_runs: times,
            samples_per_s: (img.width * img.height) as f64 * a.spp as f64 / t,
            rmse: e,
            rmse_runs: errs,
            mean_rel_diff: mean / mean_ref - 1.0,
            p999_abs_err: p999(&img, &reference),
            time_for_rmse_0_01_s: eq,
            mitsuba_multijitter_time_for_rmse_0_01_s: peer,
            speedup_vs_mitsuba_multijitter: peer.map(|p| p / eq),
        });
    }
    if results.is_empty() {
        bail!("{}: no scene with a reference matched", a.bench_dir.display());
    }
    let mem = peak_rss_mb();
    if a.json {
        println!(
            "{}",
            serde_json::json!({ "results": results, "peak_rss_mb": mem, "threads": rayon::current_num_threads() })
        );
        return Ok(());
    }
    println!(
        "{:<15} {:>5} {:>9} {:>11} {:>8} {:>9} {:>9} {:>10} {:>10} {:>8}",
        "scene", "spp", "time s", "Msamples/s", "RMSE", "mean %", "p99.9", "t@0.01 s", "Mitsuba s", "speedup"
    );
    for r in &results {
        println!(
            "{:<15} {:>5} {:>9.3} {:>11.2} {:>8.5} {:>+9.3} {:>9.5} {:>10.3} {:>10} {:>8}",
            r.scene,
            r.spp,
            r.render_s_median,
            r.samples_per_s / 1e6,
            r.rmse,
            r.mean_rel_diff * 100.0,
            r.p999_abs_err,
            r.time_for_rmse_0_01_s,
            r.mitsuba_multijitter_time_for_rmse_0_01_s
                .map(|v| format!("{v:.3}"))
                .unwrap_or_else(|| "-".into()),
            r.speedup_vs_mitsuba_multijitter.map(|v| format!("{v:.2}x")).unwrap_or_else(|| "-".into()),
        );
    }
    if let Some(m) = mem {
        println!("peak memory {m:.0} MB; threads {}", rayon::current_num_threads());
    }
    if results.iter().any(|r| r.mitsuba_multijitter_time_for_rmse_0_01_s.is_some()) {
        println!(
            "Mitsuba s: its t@0.01 at 64 spp from peers.json, measured on another day and machine; \
             benches/side_by_side.sh times both in one sitting"
        );
    }
    Ok(())
}
