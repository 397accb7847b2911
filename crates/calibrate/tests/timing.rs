//! Timing of detection plus calibration of the 13 OpenCV left views (a test binary of its own,
//! so no other test of this crate competes for the two cores). Skips, printing why, when
//! `shared/data/calib/` is absent.

use std::path::PathBuf;
use std::time::Instant;

use inlay_calibrate::{calibrate, detect_chessboard, BoardSize, CalibrationFlags, Chessboard, ViewInput};
use rayon::prelude::*;

fn left_views() -> Option<Vec<PathBuf>> {
    let dir = inlay_testkit::shared::find_or_skip("data/calib/opencv_stereo_9x6")?;
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("left") && n.ends_with(".jpg"))
        })
        .collect();
    v.sort();
    Some(v)
}

fn detect_all(paths: &[PathBuf], size: BoardSize) -> Vec<ViewInput> {
    paths
        .par_iter()
        .map(|p| {
            let img = inlay_io::read_luma8(p).expect("readable image");
            ViewInput {
                image: p.display().to_string(),
                width: img.width,
                height: img.height,
                corners: detect_chessboard(&img, size).map_err(|e| e.to_string()),
                ids: None,
            }
        })
        .collect()
}

#[test]
fn thirteen_left_views_detect_and_calibrate_in_under_half_a_second() {
    let Some(paths) = left_views() else { return };
    assert_eq!(paths.len(), 13);
    let size = BoardSize { cols: 9, rows: 6 };
    // Best of three runs (the shared CI machine may be busy), decoding included.
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let t = Instant::now();
        let views = detect_all(&paths, size);
        let cal =
            calibrate(&views, Chessboard::of(size, 0.025), CalibrationFlags::default(), None).expect("cal");
        best = best.min(t.elapsed().as_secs_f64());
        assert!(cal.rms_px < 0.41);
    }
    println!("13 left views: {best:.3} s on {} threads", rayon::current_num_threads());
    assert!(best < 0.5, "{best} s");
}
