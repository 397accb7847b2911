//! How fast the studio's live preview refines on a scene: the progressive insertion the page
//! runs (`inlay_studio::PREVIEW_PASSES` at `PREVIEW_WIDTH` pixels), timed from its start to
//! each refinement.
//!
//! `cargo run --release -p inlay-studio --example preview_rate -- [SCENE] [RUNS]` (default
//! `../shared/bench/scenes/insert_bunny.json`, 3 runs).

use std::path::PathBuf;

fn main() {
    let mut args = std::env::args().skip(1);
    let scene = args.next().map(PathBuf::from).unwrap_or_else(|| {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/bench/scenes/insert_bunny.json")
    });
    let runs: usize = args.next().and_then(|r| r.parse().ok()).unwrap_or(3);
    if !scene.is_file() {
        println!("skipped: {} is missing (../shared/bench)", scene.display());
        return;
    }
    let dir = std::env::temp_dir().join(format!("inlay_preview_rate_{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a temporary folder");
    for run in 0..runs {
        let mut is = inlay_pipeline::insert::InsertSettings::new(scene.clone(), dir.join("final_0.png"));
        is.resize =
            inlay_pipeline::insert::Resize::new(Some(inlay_studio::PREVIEW_WIDTH), None, None).unwrap();
        is.checkpoint = inlay_pipeline::checkpoint::Checkpointing::Off;
        let mut times = Vec::new();
        let out = |k: usize| dir.join(format!("final_{k}.png"));
        let passes = |k: usize| Some(dir.join(format!("passes_{k}")));
        inlay_pipeline::insert::progressive(
            &is,
            &inlay_studio::PREVIEW_PASSES,
            &out,
            &passes,
            &inlay_pipeline::Quiet::default(),
            &mut |r| times.push((r.spp, r.seconds)),
        )
        .unwrap_or_else(|e| panic!("{}", inlay_pipeline::error_line(&e)));
        let first = times[0].1;
        let rest = times.last().unwrap().1 - first;
        let rate = (times.len() - 1) as f64 / rest.max(1e-9);
        let line: Vec<String> = times.iter().map(|(n, t)| format!("{n} spp {t:.2} s")).collect();
        println!(
            "run {run}: first refinement {first:.2} s, then {rate:.1} refinements/s ({})",
            line.join(", ")
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
