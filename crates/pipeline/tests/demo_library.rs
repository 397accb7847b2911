//! The whole pipeline as a library: the demo's synthetic shoot through `pipeline` calls (no
//! subprocess), its figures against the truth it knows, and a cancelled rerun that keeps the
//! finished stages.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

use inlay_pipeline::demo::DemoSettings;
use inlay_pipeline::project::{run_project, RunSettings};
use inlay_pipeline::{Observer, Quiet};

/// Bounds from the figures measured at 240 px, 8 spp, seed 1 (see `cli/tests/demo_pipeline.rs`,
/// which checks the same shoot through the binary), with margin.
const FINAL_RMSE_MAX: f64 = 0.028;
const FINAL_OVER_PLATE_MAX: f64 = 0.55;
const FOCAL_REL_ERROR_MAX: f64 = 0.02;
const PROBE_REL_RMSE_NO_SUN_MAX: f64 = 0.2;

/// Cancels the run at the first progress report after the stage named `after` finished: in
/// the middle of the next stage's work.
struct CancelAfterStage {
    after: &'static str,
    armed: AtomicBool,
    flag: AtomicBool,
}

impl Observer for CancelAfterStage {
    fn progress(&self, _what: &str, _done: usize, _total: usize) {
        if self.armed.load(Ordering::SeqCst) {
            self.flag.store(true, Ordering::SeqCst);
        }
    }
    fn note(&self, _line: &str) {}
    fn status(&self, line: &str) {
        if line.starts_with(&format!("stage {}:", self.after)) {
            self.armed.store(true, Ordering::SeqCst);
        }
    }
    fn cancel_flag(&self) -> &AtomicBool {
        &self.flag
    }
}

#[test]
fn demo_shoot_through_the_library_matches_its_truth_and_resumes_after_a_cancel() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("demo_library");
    let _ = std::fs::remove_dir_all(&dir);
    let settings = DemoSettings {
        out: dir.clone(),
        spp: Some(8),
        width: 240,
        seed: 1,
        threads: None,
        frames: 24,
        real_box: Default::default(),
        interpolate: None,
    };
    let report = inlay_pipeline::demo::run(&settings, &Quiet::default()).unwrap();
    let f = |k: &str| report.pointer(k).and_then(|v| v.as_f64()).unwrap_or(f64::NAN);
    let (fin, plate) = (f("/final/rmse"), f("/final/plate_rmse"));
    assert!(fin < FINAL_RMSE_MAX, "final-vs-truth RMSE {fin}");
    assert!(fin < FINAL_OVER_PLATE_MAX * plate, "final {fin} against the plate's {plate}");
    assert!(f("/calibration/focal_rel_error") < FOCAL_REL_ERROR_MAX);
    assert!(f("/probe/relative_rmse_without_sun") < PROBE_REL_RMSE_NO_SUN_MAX);
    let stages = report["stages"].as_array().unwrap();
    assert_eq!(stages.len(), 6);
    assert!(stages.iter().all(|s| s["status"] == "ran"));
    let reference = std::fs::read(dir.join("out/final.exr")).unwrap();

    // Forced again and cancelled in the middle of the insert stage's render.
    let observer =
        CancelAfterStage { after: "scene", armed: AtomicBool::new(false), flag: AtomicBool::new(false) };
    let forced = RunSettings { force: true, ..Default::default() };
    let err = run_project(&dir, &forced, &observer).unwrap_err();
    assert!(err.is_cancelled(), "{err}");
    assert!(!dir.join("out/insert.stage.json").exists(), "the cancelled insert left a record");
    for stage in ["calibrate", "hdr_0", "hdr_1", "probe", "scene"] {
        assert!(dir.join(format!("out/{stage}.stage.json")).is_file(), "{stage}'s record was lost");
    }
    // The next run does only the insert, and its final is the same bytes.
    let reports = run_project(&dir, &RunSettings::default(), &Quiet::default()).unwrap();
    let ran: Vec<&str> = reports.iter().filter(|r| r.status == "ran").map(|r| r.stage.as_str()).collect();
    assert_eq!(ran, ["insert"]);
    assert_eq!(std::fs::read(dir.join("out/final.exr")).unwrap(), reference);
    let _ = std::fs::remove_dir_all(&dir);
}
