//! Resuming from a checkpoint: a render "killed" after N finished units (the checkpoint keeps
//! exactly those N, as a process killed then would have saved them) and run again with that
//! checkpoint renders only the rest, and its passes equal an uninterrupted render's bit for
//! bit: the plain tile loop, the fused differential render and the adaptive one.

mod common;

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

use inlay_render::{
    render, render_differential, render_differential_adaptive, AdaptiveOptions, Checkpoint,
    DifferentialScene, Passes, RenderOptions, RenderScene, UnitData, Visibility, WorkUnit,
};

/// A checkpoint in memory that keeps the first `keep` units finished and then stops the render
/// (sets `cancel`); units finished after that are lost, as in a killed process.
struct Killing {
    kept: Mutex<HashMap<WorkUnit, UnitData>>,
    keep: usize,
    finished: AtomicUsize,
    restored: AtomicUsize,
    cancel: AtomicBool,
}

impl Killing {
    fn new(keep: usize, kept: HashMap<WorkUnit, UnitData>) -> Self {
        Self {
            kept: Mutex::new(kept),
            keep,
            finished: AtomicUsize::new(0),
            restored: AtomicUsize::new(0),
            cancel: AtomicBool::new(false),
        }
    }
}

impl Checkpoint for Killing {
    fn restore(&self, unit: &WorkUnit) -> Option<UnitData> {
        let d = self.kept.lock().unwrap().get(unit).cloned();
        if d.is_some() {
            self.restored.fetch_add(1, Ordering::Relaxed);
        }
        d
    }

    fn finished(&self, unit: &WorkUnit, data: UnitData) {
        let n = self.finished.fetch_add(1, Ordering::Relaxed);
        if n < self.keep {
            self.kept.lock().unwrap().insert(*unit, data);
        }
        if n + 1 >= self.keep {
            self.cancel.store(true, Ordering::Relaxed);
        }
    }
}

fn scene() -> inlay_scene::LoadedScene {
    // 80×56 pixels: 5×4 = 20 tiles, one of them partial in y.
    let cam = inlay_core::PinholeCamera::look_at(
        80,
        56,
        90.0,
        glam::DVec3::new(0.0, -4.0, 1.6),
        glam::DVec3::new(0.0, 0.0, 0.6),
        glam::DVec3::Z,
    );
    let cam = serde_json::to_string(&cam).unwrap();
    common::scene(&format!(
        r#"{{"camera": {cam}, "environment": {{"radiance": [0.3, 0.3, 0.35]}},
            "lights": [{{"type": "distant", "direction": [0.2, 0.9, 0.4], "solid_angle_sr": 0.0005, "radiance": [3000, 3000, 3000]}}],
            "objects": [{{"type": "sphere", "center": [0, 0.6, 0.6], "radius": 0.5,
                          "material": {{"type": "roughplastic", "albedo": [0.8, 0.3, 0.2], "alpha": 0.2}}}},
                        {{"type": "sphere", "center": [0.9, -0.2, 0.3], "radius": 0.3, "proxy": true,
                          "material": {{"type": "diffuse", "albedo": [0.6, 0.6, 0.6]}}}}],
            "render": {{"max_depth": 4}}}}"#
    ))
}

/// Every pass of `a` and `b`, bit for bit.
fn assert_bitwise(a: &Passes, b: &Passes, what: &str) {
    let bits3 =
        |v: &[glam::Vec3]| v.iter().flat_map(|p| p.to_array().map(f32::to_bits)).collect::<Vec<u32>>();
    let bits = |v: &[f32]| v.iter().map(|p| p.to_bits()).collect::<Vec<u32>>();
    assert!(a.complete && b.complete, "{what}: both complete");
    assert_eq!(bits3(&a.beauty), bits3(&b.beauty), "{what}: beauty");
    assert_eq!(bits(&a.alpha), bits(&b.alpha), "{what}: alpha");
    assert_eq!(bits(&a.mask), bits(&b.mask), "{what}: mask");
    assert_eq!(bits(&a.depth), bits(&b.depth), "{what}: depth");
    assert_eq!(bits3(&a.normal), bits3(&b.normal), "{what}: normal");
    assert_eq!(bits3(&a.albedo), bits3(&b.albedo), "{what}: albedo");
}

/// Runs `go` killed after each of `kills` units, then resumed; checks the resumed run renders
/// only the units not kept and that its result (compared by `same`) equals `reference`.
fn kill_and_resume<T>(
    total: usize,
    kills: &[usize],
    go: impl Fn(&RenderOptions) -> T,
    same: impl Fn(&T, &str),
    complete: impl Fn(&T) -> bool,
) {
    for &keep in kills {
        let killer = Killing::new(keep, HashMap::new());
        // One worker, so that no unit is in flight when the kill comes; the resumed run uses
        // every core (the result does not depend on it).
        let opts = RenderOptions {
            spp: 8,
            seed: 7,
            threads: Some(1),
            checkpoint: Some(&killer),
            cancel: Some(&killer.cancel),
            ..Default::default()
        };
        let killed = go(&opts);
        assert_eq!(complete(&killed), keep >= total, "killed after {keep} of {total} units");
        let kept = killer.kept.into_inner().unwrap();
        assert_eq!(kept.len(), keep.min(total), "units kept");
        let resume = Killing::new(usize::MAX, kept);
        let opts = RenderOptions { spp: 8, seed: 7, checkpoint: Some(&resume), ..Default::default() };
        let resumed = go(&opts);
        assert_eq!(resume.restored.load(Ordering::Relaxed), keep.min(total), "units restored after {keep}");
        assert_eq!(
            resume.finished.load(Ordering::Relaxed),
            total - keep.min(total),
            "units rendered after {keep}"
        );
        same(&resumed, &format!("killed after {keep} of {total} units"));
    }
}

#[test]
fn a_render_killed_after_n_tiles_resumes_to_the_same_bits() {
    let s = scene();
    let rs = RenderScene::build(&s, Visibility::All);
    let reference = render(&rs, &RenderOptions { spp: 8, seed: 7, ..Default::default() }).unwrap();
    kill_and_resume(
        20,
        &[0, 1, 7, 19, 20],
        |o| render(&rs, o).unwrap(),
        |p, what| assert_bitwise(p, &reference, what),
        |p| p.complete,
    );
}

#[test]
fn a_differential_render_killed_after_n_tiles_resumes_both_layers_to_the_same_bits() {
    let s = scene();
    let d = DifferentialScene::build(&s);
    let (rf, rl) = render_differential(&d, &RenderOptions { spp: 8, seed: 7, ..Default::default() }).unwrap();
    // The layers differ (the check below could fail on swapped layers).
    assert_ne!(rf.beauty, rl.beauty);
    kill_and_resume(
        20,
        &[1, 5, 13, 19],
        |o| render_differential(&d, o).unwrap(),
        |(f, l), what| {
            assert_bitwise(f, &rf, &format!("{what}, objects"));
            assert_bitwise(l, &rl, &format!("{what}, local"));
        },
        |(f, _)| f.complete,
    );
}

fn rs_height(d: &DifferentialScene) -> usize {
    d.full.camera.height as usize
}

#[test]
fn an_adaptive_render_killed_in_any_pass_resumes_to_the_same_bits_and_counts() {
    let s = scene();
    let d = DifferentialScene::build(&s);
    let adaptive = AdaptiveOptions { min_spp: 2, noise: 0.01 };
    let (rf, rl, rn) =
        render_differential_adaptive(&d, &RenderOptions { spp: 8, seed: 7, ..Default::default() }, &adaptive)
            .unwrap();
    // Adaptive really: some pixels stop early, some take every sample.
    assert!(rn.contains(&8) && rn.iter().any(|&n| n < 8), "sample counts {:?}", &rn[..8]);
    // The units a whole run keeps: every row of pass 1 (the whole image: its margin falls
    // outside), and the rows of passes 2 and 3 where some pixel doubled its samples.
    let counter = Killing::new(usize::MAX, HashMap::new());
    let counted = RenderOptions { spp: 8, seed: 7, checkpoint: Some(&counter), ..Default::default() };
    render_differential_adaptive(&d, &counted, &adaptive).unwrap();
    let total = counter.finished.load(Ordering::Relaxed);
    let kept = counter.kept.into_inner().unwrap();
    let rows1 = kept.keys().filter(|u| matches!(u, WorkUnit::AdaptiveRow { pass: 1, .. })).count();
    let rows3 = kept.keys().filter(|u| matches!(u, WorkUnit::AdaptiveRow { pass: 3, .. })).count();
    assert_eq!(rows1, rs_height(&d), "pass-1 rows");
    assert!(rows3 > 0 && total > rows1 + rows3, "{total} units, {rows1} of pass 1, {rows3} of pass 3");
    // A pass-1 row keeps every pixel; a later one only the pixels it sampled (fewer, in some
    // row, than the row's pixels, which they are in pass 1).
    let width = |u: &WorkUnit| match kept.get(u) {
        Some(UnitData::Row(px)) => px.len(),
        _ => 0,
    };
    let row_len = kept.keys().filter(|u| matches!(u, WorkUnit::AdaptiveRow { pass: 1, .. })).map(width).max();
    let later = kept.keys().filter(|u| matches!(u, WorkUnit::AdaptiveRow { pass: 2.., .. }));
    assert!(
        later.clone().all(|u| Some(width(u)) <= row_len && width(u) > 0),
        "later rows hold at most a row"
    );
    assert!(later.map(width).min() < row_len, "every later row kept whole");
    // Killed in pass 1, at its end, in pass 2 and in the last.
    kill_and_resume(
        total,
        &[3, rows1 - 1, rows1, rows1 + 1, total - rows3 + 1, total - 1],
        |o| render_differential_adaptive(&d, o, &adaptive).unwrap(),
        |(f, l, n), what| {
            assert_bitwise(f, &rf, &format!("{what}, objects"));
            assert_bitwise(l, &rl, &format!("{what}, local"));
            assert_eq!(n, &rn, "{what}: sample counts");
        },
        |(f, _, _)| f.complete,
    );
}
