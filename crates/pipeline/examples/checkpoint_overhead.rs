//! What checkpointing costs on the bench scenes: each scene rendered without and with a
//! checkpoint, alternately, and the checkpoint's own work timed directly — the time the render
//! threads spend handing finished units over, the writer thread's CPU time, opening (fingerprint,
//! header) and finishing (joining the writer, removing the folder) — against the render's CPU
//! time. The direct sum is what a busy machine cannot hide; the wall times beside it are as
//! noisy as the machine.
//!
//! `cargo run --release -p inlay-pipeline --example checkpoint_overhead -- SCENES_DIR [SPP] [REPS]`

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use inlay_pipeline::checkpoint::{Fingerprint, Store};
use inlay_render::{Checkpoint, RenderOptions, UnitData, WorkUnit};

/// A checkpoint that times the calls the render threads make.
struct Timed<'a> {
    inner: &'a Store,
    ns: AtomicU64,
}

impl Checkpoint for Timed<'_> {
    fn restore(&self, unit: &WorkUnit) -> Option<UnitData> {
        let t = Instant::now();
        let r = self.inner.restore(unit);
        self.ns.fetch_add(t.elapsed().as_nanos() as u64, Ordering::Relaxed);
        r
    }
    fn finished(&self, unit: &WorkUnit, data: UnitData) {
        let t = Instant::now();
        self.inner.finished(unit, data);
        self.ns.fetch_add(t.elapsed().as_nanos() as u64, Ordering::Relaxed);
    }
}

/// This process's CPU seconds (user + system, Linux `/proc/self/stat`, 10 ms ticks).
fn process_cpu_s() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let rest = stat.rsplit_once(')').map(|(_, r)| r).unwrap_or("");
    let f: Vec<f64> = rest.split_whitespace().filter_map(|v| v.parse().ok()).collect();
    // After the name: state (not a number, skipped), ppid … cmajflt, then utime and stime.
    if f.len() > 12 {
        (f[10] + f[11]) / 100.0
    } else {
        0.0
    }
}

enum Work {
    Render(Box<inlay_render::RenderScene>),
    Differential(Box<inlay_render::DifferentialScene>, Option<inlay_render::AdaptiveOptions>),
}

fn run(work: &Work, opts: &RenderOptions) -> bool {
    match work {
        Work::Render(rs) => inlay_render::render(rs, opts).unwrap().complete,
        Work::Differential(ds, None) => inlay_render::render_differential(ds, opts).unwrap().0.complete,
        Work::Differential(ds, Some(a)) => {
            inlay_render::render_differential_adaptive(ds, opts, a).unwrap().0.complete
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let dir = PathBuf::from(args.get(1).map(String::as_str).unwrap_or("../shared/bench/scenes"));
    let spp: u32 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(32);
    let reps: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(2);
    let tmp = std::env::temp_dir().join(format!("inlay_ckpt_overhead_{}", std::process::id()));
    let cases: Vec<(&str, &str, Option<inlay_render::AdaptiveOptions>, bool)> = vec![
        ("bunny_sky", "bunny_sky.json", None, false),
        ("sphere_sun", "sphere_sun.json", None, false),
        ("teapot_mirror", "teapot_mirror.json", None, false),
        ("insert_bunny (fixed)", "insert_bunny.json", None, true),
        (
            "insert_bunny (adaptive 0.01)",
            "insert_bunny.json",
            Some(inlay_render::AdaptiveOptions { min_spp: 16, noise: 0.02 }),
            true,
        ),
    ];
    println!(
        "| scene | spp | render CPU s | handing over s | writer CPU s | open + finish s | direct overhead | saved MB (batches) | wall off s | wall on s |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for (name, file, adaptive, differential) in cases {
        let path = dir.join(file);
        let scene = inlay_scene::load_scene(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let work = if differential {
            Work::Differential(Box::new(inlay_render::DifferentialScene::build(&scene)), adaptive)
        } else {
            Work::Render(Box::new(inlay_render::RenderScene::build(&scene, inlay_render::Visibility::All)))
        };
        let opts = RenderOptions { spp, seed: scene.file.render.seed, ..Default::default() };
        let (mut cpu_off, mut wall_off, mut wall_on) = (Vec::new(), Vec::new(), Vec::new());
        let (mut hand, mut writer, mut sync, mut mb, mut batches) = (0.0, 0.0, 0.0, 0.0, 0);
        for _ in 0..reps {
            // Without.
            let (c0, t0) = (process_cpu_s(), Instant::now());
            assert!(run(&work, &opts));
            wall_off.push(t0.elapsed().as_secs_f64());
            cpu_off.push(process_cpu_s() - c0);
            // With: what `inlay render` does (fingerprint, open, render, finish, remove).
            let t0 = Instant::now();
            let ckpt = tmp.join(format!("{name}.checkpoint"));
            let t_open = Instant::now();
            let mut fp = Fingerprint::new("render");
            fp.bytes("the scene file", &std::fs::read(&path).unwrap())
                .bytes("the scene", serde_json::to_string(&scene.file).unwrap().as_bytes())
                .referenced_files(&serde_json::to_value(&scene.file).unwrap())
                .setting("spp", spp);
            let (store, _) = Store::open(&ckpt, &fp).unwrap();
            let open_s = t_open.elapsed().as_secs_f64();
            let timed = Timed { inner: &store, ns: AtomicU64::new(0) };
            assert!(run(&work, &RenderOptions { checkpoint: Some(&timed), ..opts_copy(&opts) }));
            let t_fin = Instant::now();
            let saved = store.finish(false).unwrap();
            inlay_pipeline::checkpoint::remove(&ckpt).unwrap();
            let fin_s = t_fin.elapsed().as_secs_f64();
            wall_on.push(t0.elapsed().as_secs_f64());
            hand += timed.ns.load(Ordering::Relaxed) as f64 * 1e-9 / reps as f64;
            writer += saved.writer_cpu_s / reps as f64;
            sync += (open_s + fin_s) / reps as f64;
            mb += saved.bytes as f64 / 1e6 / reps as f64;
            batches += saved.batches;
        }
        let med = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let cpu = med(&mut cpu_off);
        let direct = hand + writer + sync;
        println!(
            "| {name} | {spp} | {cpu:.2} | {hand:.3} | {writer:.3} | {sync:.3} | {:.2} % | {mb:.1} ({}) | {:.2} | {:.2} |",
            100.0 * direct / cpu,
            batches / reps,
            med(&mut wall_off),
            med(&mut wall_on)
        );
    }
    let _ = std::fs::remove_dir_all(Path::new(&tmp));
}

/// The options without the borrowed hooks (a copy to add a checkpoint to).
fn opts_copy<'a>(o: &RenderOptions) -> RenderOptions<'a> {
    RenderOptions {
        spp: o.spp,
        seed: o.seed,
        frame: o.frame,
        threads: o.threads,
        region: o.region,
        ..Default::default()
    }
}
