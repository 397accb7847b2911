//! Ctrl-C during `inlay run`: the stage under way stops, the finished stages keep their
//! records, nothing half-done is left, and the next run resumes from the first unfinished stage
//! with a final identical to an uninterrupted run's.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn inlay(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_inlay")).args(args).output().expect("running inlay")
}

fn s(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

#[test]
fn sigint_keeps_finished_stages_and_a_rerun_resumes() {
    let dir =
        PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("run_interrupt_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    // A small demo project, run once whole: its final is the reference.
    let o = inlay(&["demo", "--out", &s(&dir), "--width", "240", "--spp", "8", "--seed", "1"]);
    assert!(o.status.success(), "demo failed: {}", String::from_utf8_lossy(&o.stderr));
    let out = dir.join("out");
    let reference = std::fs::read(out.join("final.exr")).unwrap();

    // Rerun every stage and stop it with SIGINT as soon as the insert stage starts rendering.
    let mut child = Command::new(env!("CARGO_BIN_EXE_inlay"))
        .args(["run", &s(&dir), "--force", "--spp", "256"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = BufReader::new(child.stdout.take().unwrap());
    let mut seen = Vec::new();
    for line in stdout.lines().map_while(Result::ok) {
        let scene_done = line.starts_with("stage scene: ran");
        seen.push(line);
        if scene_done {
            let status = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
            assert!(status.success());
            break;
        }
    }
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "exit status of the interrupted run; its lines: {seen:?}");
    for stage in ["calibrate", "hdr_0", "hdr_1", "probe", "scene"] {
        assert!(out.join(format!("{stage}.stage.json")).is_file(), "{stage}'s record was lost");
    }
    // A record of the insert may stay only if the signal came before the insert began (it
    // checks for a stop before it removes the old record): then the final on disk is still
    // the one that record describes. A started insert never leaves one.
    if out.join("insert.stage.json").exists() {
        assert!(
            std::fs::read(out.join("final.exr")).unwrap() == reference,
            "an interrupted insert left a record beside a final it did not make"
        );
    }
    let leftovers: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "half-written files: {leftovers:?}");

    // The rerun skips the finished stages and makes the same final as the uninterrupted run.
    let o = inlay(&["run", &s(&dir)]);
    assert!(o.status.success(), "rerun failed: {}", String::from_utf8_lossy(&o.stderr));
    let log = String::from_utf8_lossy(&o.stdout);
    for stage in ["calibrate", "hdr_0", "hdr_1", "probe", "scene"] {
        assert!(log.contains(&format!("stage {stage}: skipped")), "{stage} ran again:\n{log}");
    }
    assert!(log.contains("stage insert: ran"), "{log}");
    assert_eq!(std::fs::read(out.join("final.exr")).unwrap(), reference, "the resumed final differs");
    let _ = std::fs::remove_dir_all(&dir);
}
