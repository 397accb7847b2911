//! Stage runs from the page: `POST /api/run` runs the project's changed stages on a thread,
//! their progress and status lines stream to the page as server-sent events, a second run
//! while one is under way is refused, and `POST /api/cancel` stops a run at the next stage.

mod common;

use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use inlay_studio::{Studio, StudioSettings};

/// Subscribes to `/api/events`; every `data:` line arrives on the channel as JSON.
fn subscribe(port: u16, token: &str) -> mpsc::Receiver<serde_json::Value> {
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    let raw = format!("GET /api/events HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nCookie: inlay_token={token}\r\nAccept: text/event-stream\r\n\r\n");
    s.write_all(raw.as_bytes()).unwrap();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(s).lines() {
            let Ok(line) = line else { break };
            if let Some(data) = line.strip_prefix("data: ").or_else(|| line.strip_prefix("data:")) {
                if let Ok(v) = serde_json::from_str(data) {
                    if tx.send(v).is_err() {
                        break;
                    }
                }
            }
        }
    });
    rx
}

fn post(port: u16, token: &str, path: &str) -> u16 {
    let raw = format!("POST {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nCookie: inlay_token={token}\r\nContent-Length: 0\r\nConnection: close\r\n\r\n");
    common::request(port, raw.as_bytes()).0
}

/// Events until one of kind `done` or `error` (or the timeout).
fn until_end(rx: &mpsc::Receiver<serde_json::Value>, timeout: Duration) -> Vec<serde_json::Value> {
    let t0 = Instant::now();
    let mut seen = Vec::new();
    while t0.elapsed() < timeout {
        if let Ok(v) = rx.recv_timeout(Duration::from_millis(200)) {
            let end = v["kind"] == "done" || v["kind"] == "error";
            seen.push(v);
            if end {
                break;
            }
        }
    }
    seen
}

#[test]
fn a_run_streams_its_stages_and_can_be_stopped() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("studio/runs");
    let _ = std::fs::remove_dir_all(&dir);
    let demo = common::demo_settings(dir.clone());
    inlay_pipeline::demo::run(&demo, &inlay_pipeline::Quiet::default()).unwrap();
    let studio = Studio::start(&StudioSettings::new(dir.clone(), 0).unwrap()).unwrap();
    let (port, t) = (studio.port, studio.token.clone());

    // The insert stage's record removed: a run from the page runs it again, skips the rest.
    std::fs::remove_file(dir.join("out/insert.stage.json")).unwrap();
    let events = subscribe(port, &t);
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(post(port, &t, "/api/run"), 202);
    let seen = until_end(&events, Duration::from_secs(120));
    let lines: Vec<String> = seen.iter().filter_map(|e| e["line"].as_str().map(str::to_string)).collect();
    println!(
        "{} events; status lines: {:?}",
        seen.len(),
        lines.iter().filter(|l| l.starts_with("stage")).collect::<Vec<_>>()
    );
    assert_eq!(seen.last().map(|e| e["kind"].clone()), Some("done".into()), "{seen:?}");
    assert!(lines.iter().any(|l| l.starts_with("stage insert: ran")), "{lines:?}");
    assert!(lines.iter().any(|l| l.starts_with("stage probe: skipped")), "{lines:?}");
    assert!(seen.iter().any(|e| e["kind"] == "progress"), "progress events");
    // The stage records the pipeline says a project has are those its run reports, in order.
    let reported: Vec<String> = seen.last().unwrap()["stages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["stage"].as_str().unwrap().to_string())
        .collect();
    let project = inlay_pipeline::project::Project::load(&dir).unwrap();
    let listed: Vec<String> = project.stage_records().into_iter().map(|(_, n)| n).collect();
    assert_eq!(reported, listed);
    let (_, _, state) = common::get(port, "/api/state", &format!("Cookie: inlay_token={t}\r\n"));
    let state: serde_json::Value = serde_json::from_slice(&state).unwrap();
    assert!(state["stages"].as_array().unwrap().iter().all(|s| s["status"] == "done"), "{}", state["stages"]);

    // Every stage to run again; a second run is refused while it goes; stop it.
    for entry in std::fs::read_dir(dir.join("out")).unwrap().flatten() {
        if entry.file_name().to_string_lossy().ends_with(".stage.json") {
            std::fs::remove_file(entry.path()).unwrap();
        }
    }
    assert_eq!(post(port, &t, "/api/run"), 202);
    assert_eq!(post(port, &t, "/api/run"), 409);
    assert_eq!(post(port, &t, "/api/cancel"), 200);
    let seen = until_end(&events, Duration::from_secs(120));
    let last = seen.last().cloned().unwrap_or_default();
    println!("after the stop: {last}");
    assert_eq!(last["kind"], "error", "{seen:?}");
    assert_eq!(last["cancelled"], true, "{last}");
    // The server takes runs again.
    assert_eq!(post(port, &t, "/api/run"), 202);
    let seen = until_end(&events, Duration::from_secs(120));
    assert_eq!(seen.last().map(|e| e["kind"].clone()), Some("done".into()));

    // The live preview after an object moves: its first picture soon, then its refinements;
    // the objects' region changes and the table far from them does not.
    let body = r#"{"pixel": [120.0, 100.0]}"#;
    let raw = format!(
        "PUT /api/objects/0 HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nCookie: inlay_token={t}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    );
    let t_move = Instant::now();
    assert_eq!(common::request(port, raw.as_bytes()).0, 200);
    assert_eq!(post(port, &t, "/api/preview"), 202);
    let mut previews = Vec::new();
    while previews.len() < inlay_studio::PREVIEW_PASSES.len() && t_move.elapsed() < Duration::from_secs(120) {
        if let Ok(e) = events.recv_timeout(Duration::from_millis(100)) {
            assert_ne!(e["kind"], "preview-error", "{e}");
            if e["kind"] == "preview" {
                previews.push((t_move.elapsed().as_secs_f64(), e));
            }
        }
    }
    let times: Vec<String> = previews.iter().map(|(s, e)| format!("{} spp at {s:.2} s", e["spp"])).collect();
    println!("preview after the move: {}", times.join(", "));
    assert_eq!(previews.len(), inlay_studio::PREVIEW_PASSES.len());
    let (_, last) = previews.last().unwrap();
    // Each refinement holds the samples of the passes so far.
    let mut sum = 0;
    for ((_, e), n) in previews.iter().zip(inlay_studio::PREVIEW_PASSES) {
        sum += n;
        assert_eq!(e["spp"], sum, "{e}");
    }
    let (covered, on, far, off) = common::preview_change(
        &dir.join(last["final"].as_str().unwrap()),
        &dir.join(last["passes"].as_str().unwrap()).join("mask.png"),
        &dir.join("capture/plate.png"),
    );
    println!(
        "objects' pixels {covered} (mean change {on:.1} levels), far pixels {far} (mean change {off:.2})"
    );
    assert!(covered > 100 && on > 10.0);
    assert!(far > 1000 && off < 1.0);
    studio.stop().unwrap();
}
