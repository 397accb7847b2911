//! The studio in headless Chromium, driven through WebDriver (Debian's `chromium` and
//! `chromium-driver`; `.ci/run` installs them): four points clicked on the plate are saved to
//! the pixel, a dragged point moves by the drag, a selected point is deleted with the Delete
//! key, a reload shows the saved outline, and the metric grid drawn back on the table.
//! Screenshots go to `target/studio/` for a person to look at.

mod common;

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use inlay_studio::{Studio, StudioSettings};
use serde_json::{json, Value};

const CHROMIUM: &str = "/usr/bin/chromium";
const DRIVER: &str = "/usr/bin/chromedriver";

/// A W3C WebDriver session over plain HTTP/1.1.
struct Driver {
    child: Child,
    port: u16,
    session: String,
}

impl Driver {
    fn call(port: u16, method: &str, path: &str, body: Option<&Value>) -> Value {
        let body = body.map(|b| b.to_string()).unwrap_or_default();
        let mut s = TcpStream::connect(("127.0.0.1", port)).expect("chromedriver");
        s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
        let raw = format!(
            "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
            body.len()
        );
        s.write_all(raw.as_bytes()).unwrap();
        // Read the head, then as many body bytes as it announces (the driver keeps the
        // connection open).
        let mut buf = Vec::new();
        let mut chunk = [0u8; 65536];
        let (head_end, length) = loop {
            let n = s.read(&mut chunk).expect("reply");
            assert!(n > 0, "{method} {path}: connection closed");
            buf.extend_from_slice(&chunk[..n]);
            if let Some(i) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
                let head = String::from_utf8_lossy(&buf[..i]).to_ascii_lowercase();
                let length = head
                    .lines()
                    .find_map(|l| {
                        l.strip_prefix("content-length:").map(|v| v.trim().parse::<usize>().unwrap())
                    })
                    .expect("a Content-Length");
                break (i + 4, length);
            }
        };
        while buf.len() < head_end + length {
            let n = s.read(&mut chunk).expect("reply body");
            assert!(n > 0, "{method} {path}: reply cut short");
            buf.extend_from_slice(&chunk[..n]);
        }
        let payload = String::from_utf8_lossy(&buf[head_end..head_end + length]).to_string();
        let payload = payload.as_str();
        serde_json::from_str(payload).unwrap_or_else(|e| panic!("{method} {path}: {e}: {payload}"))
    }

    fn start(profile: &Path) -> Self {
        let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        let child = Command::new(DRIVER)
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("{DRIVER}: {e}"));
        let t0 = Instant::now();
        while TcpStream::connect(("127.0.0.1", port)).is_err() {
            assert!(t0.elapsed() < Duration::from_secs(20), "chromedriver did not start");
            std::thread::sleep(Duration::from_millis(100));
        }
        let args = [
            "--headless=new".to_string(),
            "--no-sandbox".into(),
            "--disable-gpu".into(),
            "--disable-quic".into(),
            "--no-first-run".into(),
            "--disable-background-networking".into(),
            "--disable-component-update".into(),
            "--disable-sync".into(),
            "--window-size=1200,800".into(),
            format!("--user-data-dir={}", profile.display()),
        ];
        let caps = json!({"capabilities": {"alwaysMatch": {"browserName": "chrome",
            "goog:chromeOptions": {"binary": CHROMIUM, "args": args}}}});
        // Owned before the session is asked for, so that a failure stops the driver too.
        let mut d = Self { child, port, session: String::new() };
        let r = Self::call(port, "POST", "/session", Some(&caps));
        d.session = r["value"]["sessionId"].as_str().unwrap_or_else(|| panic!("no session: {r}")).to_string();
        d
    }

    fn cmd(&self, method: &str, what: &str, body: Option<Value>) -> Value {
        let path = format!("/session/{}{what}", self.session);
        let r = Self::call(self.port, method, &path, body.as_ref());
        assert!(r["value"].get("error").is_none(), "{what}: {r}");
        r["value"].clone()
    }

    fn script(&self, js: &str) -> Value {
        self.cmd("POST", "/execute/sync", Some(json!({"script": js, "args": []})))
    }

    fn wait_for(&self, js: &str, what: &str) {
        let t0 = Instant::now();
        while self.script(js) != json!(true) {
            if t0.elapsed() > Duration::from_secs(20) {
                let log = self.script("return document.getElementById('log').textContent");
                panic!("timed out waiting for {what}; the page's log: {log}");
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    fn element(&self, css: &str) -> String {
        let v = self.cmd("POST", "/element", Some(json!({"using": "css selector", "value": css})));
        v.as_object().and_then(|o| o.values().next()).and_then(|e| e.as_str()).expect("element").to_string()
    }

    /// Pointer actions on `element`: each step (dx, dy, press) relative to its centre.
    fn pointer(&self, element: &str, steps: &[(i64, i64, Option<bool>)]) {
        let mut actions = Vec::new();
        for &(x, y, press) in steps {
            actions.push(json!({"type": "pointerMove", "duration": 0, "x": x, "y": y,
                                "origin": {"element-6066-11e4-a52e-4f735466cecf": element}}));
            match press {
                Some(true) => actions.push(json!({"type": "pointerDown", "button": 0})),
                Some(false) => actions.push(json!({"type": "pointerUp", "button": 0})),
                None => {}
            }
        }
        let body = json!({"actions": [{"type": "pointer", "id": "mouse", "parameters": {"pointerType": "mouse"}, "actions": actions}]});
        self.cmd("POST", "/actions", Some(body));
        self.cmd("DELETE", "/actions", None);
    }

    fn key(&self, key: &str) {
        let body = json!({"actions": [{"type": "key", "id": "keyboard", "actions": [
            {"type": "keyDown", "value": key}, {"type": "keyUp", "value": key}]}]});
        self.cmd("POST", "/actions", Some(body));
    }

    fn screenshot(&self, path: &Path) {
        let b64 = self.cmd("GET", "/screenshot", None);
        let png = base64::decode(b64.as_str().unwrap()).unwrap();
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, png).unwrap();
        println!("screenshot: {}", path.display());
    }
}

impl Drop for Driver {
    fn drop(&mut self) {
        // Also while a failed test unwinds: a second panic here would abort the test run.
        if !self.session.is_empty() {
            let (port, path) = (self.port, format!("/session/{}", self.session));
            let _ = std::panic::catch_unwind(move || Self::call(port, "DELETE", &path, None));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn saved_polygon(dir: &Path) -> Vec<[f64; 2]> {
    let p = inlay_pipeline::project::Project::load(dir).unwrap();
    p.scene.local.and_then(|l| l.ground_pixels).unwrap_or_default()
}

/// A studio on a fresh project `name` and a browser on its page with the plate loaded; `None`
/// (with the reason printed) when Chromium or its driver is not installed.
fn open(name: &str) -> Option<(Studio, Driver, std::path::PathBuf)> {
    if !(Path::new(CHROMIUM).exists() && Path::new(DRIVER).exists()) {
        println!("skipped: {CHROMIUM} or {DRIVER} is missing (apt-get install chromium chromium-driver)");
        return None;
    }
    let dir = common::project(name);
    let studio = Studio::start(&StudioSettings::new(dir.clone(), 0).unwrap()).unwrap();
    let d = Driver::start(&dir.join("chrome-profile"));
    d.cmd("POST", "/url", Some(json!({"url": studio.url})));
    d.wait_for("return document.body.dataset.ready === '1'", "the plate");
    Some((studio, d, dir))
}

/// Where the screenshots go.
fn shots() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/studio")
}

#[test]
fn clicked_dragged_and_deleted_points_are_saved_to_the_pixel() {
    let Some((studio, d, dir)) = open("browser") else { return };
    let shots = shots();
    let canvas = d.element("#overlay");
    let (cx, cy) = ((common::W / 2) as i64, (common::H / 2) as i64);
    // Four clicks at known plate pixels: the pointer at CSS offset (x, y) is plate pixel
    // (x − 0.5, y − 0.5).
    let clicks = [(60i64, 200i64), (270, 205), (240, 90), (90, 95)];
    for &(x, y) in &clicks {
        d.pointer(&canvas, &[(x - cx, y - cy, Some(true)), (x - cx, y - cy, Some(false))]);
    }
    d.cmd("POST", &format!("/element/{}/click", d.element("#save")), Some(json!({})));
    d.wait_for("return document.getElementById('saved').textContent.startsWith('saved 4')", "the save");
    // WebDriver places the pointer on whole CSS pixels of the window, the plate may sit at a
    // fraction of one: the saved points are within half a pixel of the aimed ones.
    let aimed: Vec<[f64; 2]> = clicks.iter().map(|&(x, y)| [x as f64 - 0.5, y as f64 - 0.5]).collect();
    let want = saved_polygon(&dir);
    assert_eq!(want.len(), 4, "{want:?}");
    for (a, b) in want.iter().zip(&aimed) {
        assert!((a[0] - b[0]).abs() <= 0.5 && (a[1] - b[1]).abs() <= 0.5, "saved {a:?}, aimed at {b:?}");
    }
    println!("saved {want:?} (aimed at {aimed:?})");
    d.wait_for("return document.getElementById('grid-note').textContent.includes('m²')", "the grid");
    d.screenshot(&shots.join("polygon.png"));

    // Drag the third point by (+15, −10).
    let (x, y) = clicks[2];
    d.pointer(
        &canvas,
        &[
            (x - cx, y - cy, Some(true)),
            (x - cx + 15, y - cy - 10, None),
            (x - cx + 15, y - cy - 10, Some(false)),
        ],
    );
    // Select the fourth and delete it with the Delete key.
    let (x, y) = clicks[3];
    d.pointer(&canvas, &[(x - cx, y - cy, Some(true)), (x - cx, y - cy, Some(false))]);
    d.key("\u{E017}");
    d.cmd("POST", &format!("/element/{}/click", d.element("#save")), Some(json!({})));
    d.wait_for(
        "return document.getElementById('saved').textContent.startsWith('saved 3')",
        "the second save",
    );
    let got = saved_polygon(&dir);
    assert_eq!(
        got,
        vec![want[0], want[1], [want[2][0] + 15.0, want[2][1] - 10.0]],
        "after the drag and the delete"
    );

    // A reload shows the outline from the project's files; so does an edit by hand.
    let shown = |d: &Driver| -> Vec<[f64; 2]> {
        serde_json::from_str(d.script("return document.body.dataset.points").as_str().unwrap()).unwrap()
    };
    d.cmd("POST", "/refresh", Some(json!({})));
    d.wait_for("return document.body.dataset.ready === '1'", "the plate after a reload");
    assert_eq!(shown(&d), got);
    let n = d.script("return document.querySelectorAll('#stages tbody tr').length");
    assert!(n.as_u64().unwrap_or(0) >= 5, "{n}");
    let mut p = inlay_pipeline::project::Project::load(&dir).unwrap();
    let edited = vec![[10.5, 230.5], [300.5, 230.5], [160.5, 60.5]];
    p.scene.local.as_mut().unwrap().ground_pixels = Some(edited.clone());
    p.save(&dir).unwrap();
    d.cmd("POST", "/refresh", Some(json!({})));
    d.wait_for("return document.body.dataset.ready === '1'", "the plate after the edit");
    assert_eq!(shown(&d), edited);
    d.wait_for("return document.getElementById('grid-note').textContent.includes('m²')", "the edited grid");
    d.screenshot(&shots.join("after_edit.png"));
    drop(d);
    studio.stop().unwrap();
}

#[test]
fn a_dragged_object_lands_where_the_pointer_ray_meets_the_table() {
    let Some((studio, d, dir)) = open("browser_objects") else { return };
    let shots = shots();
    d.cmd(
        "POST",
        &format!("/element/{}/click", d.element("input[name=mode][value=objects]")),
        Some(json!({})),
    );
    d.cmd("POST", &format!("/element/{}/click", d.element("#add-sphere")), Some(json!({})));
    d.wait_for("return document.querySelectorAll('#objects tbody tr').length === 1", "the new sphere");
    let canvas = d.element("#overlay");
    let (cx, cy) = ((common::W / 2) as i64, (common::H / 2) as i64);
    // Press on the plate, drag through two places, let go at (210, 150).
    d.script("delete document.body.dataset.moved; return true");
    d.pointer(
        &canvas,
        &[(0, 0, Some(true)), (20, 10, None), (210 - cx, 150 - cy, None), (210 - cx, 150 - cy, Some(false))],
    );
    d.wait_for("return document.body.dataset.moved !== undefined", "the move");
    let last: [f64; 2] =
        serde_json::from_str(d.script("return document.body.dataset.lastPixel").as_str().unwrap()).unwrap();
    assert!((last[0] - 209.5).abs() <= 0.5 && (last[1] - 149.5).abs() <= 0.5, "{last:?}");
    let p = inlay_pipeline::project::Project::load(&dir).unwrap();
    let c = p.scene.objects[0].get("center").unwrap().as_array().unwrap();
    let centre: Vec<f64> = c.iter().map(|v| v.as_float().unwrap()).collect();
    // The known answer: the ray through the pixel, undistorted, met with Z = 0 …
    let cam = common::camera();
    let n = cam.dist.undistort(cam.normalized_from_pixel(glam::DVec2::from_array(last))).unwrap();
    let dir_w = cam.world_from_camera_dir(glam::DVec3::new(n.x, n.y, 1.0));
    let o = cam.center_world();
    let hit = o + dir_w * (-o.z / dir_w.z);
    let err_mm = 1e3 * ((centre[0] - hit.x).powi(2) + (centre[1] - hit.y).powi(2)).sqrt();
    println!("sphere at {centre:?}, ray–plane {hit:?}: {err_mm:.4} mm");
    assert!(err_mm < 1.0, "{err_mm} mm");
    assert!((centre[2] - 0.05).abs() < 1e-12, "it stays on the table");
    // … and that point seen through the lens is the pixel under the pointer.
    let back = cam.project(glam::DVec3::new(centre[0], centre[1], 0.0)).unwrap();
    assert!((back.x - last[0]).abs() < 1e-3 && (back.y - last[1]).abs() < 1e-3, "{back:?} vs {last:?}");
    // Turn, size, proxy and material from the panel.
    d.cmd("POST", &format!("/element/{}/clear", d.element("#obj-size")), Some(json!({})));
    d.cmd("POST", &format!("/element/{}/value", d.element("#obj-size")), Some(json!({"text": "0.07"})));
    d.cmd("POST", &format!("/element/{}/click", d.element("#obj-proxy")), Some(json!({})));
    d.cmd("POST", &format!("/element/{}/click", d.element("#obj-apply")), Some(json!({})));
    d.wait_for(
        "return document.querySelector('#objects tbody tr td:last-child').textContent === 'yes'",
        "the edit",
    );
    let p = inlay_pipeline::project::Project::load(&dir).unwrap();
    let o = &p.scene.objects[0];
    assert_eq!(o.get("radius").and_then(|v| v.as_float()), Some(0.07));
    assert_eq!(o.get("proxy").and_then(|v| v.as_bool()), Some(true));
    let z = o.get("center").unwrap().as_array().unwrap()[2].as_float().unwrap();
    assert!((z - 0.07).abs() < 1e-12, "{z}");
    d.screenshot(&shots.join("objects.png"));
    drop(d);
    studio.stop().unwrap();
}

#[test]
fn a_rectangle_clicked_on_the_page_matches_the_camera_as_the_command_does() {
    // A 1.2 × 0.9 m rug on the floor seen by a pinhole camera (what camera match assumes),
    // obliquely enough for the focal length to follow from its corners at 320 pixels.
    let truth = inlay_core::PinholeCamera::look_at(
        common::W,
        common::H,
        200.0,
        glam::DVec3::new(0.1, -0.5, 0.55),
        glam::DVec3::new(0.6, 0.45, 0.0),
        glam::DVec3::Z,
    );
    let sheet = [[0.0, 0.0], [1.2, 0.0], [1.2, 0.9], [0.0, 0.9]];
    let corners: Vec<[f64; 2]> = sheet
        .iter()
        .map(|p| {
            let q = truth.project(glam::DVec3::new(p[0], p[1], 0.0)).unwrap();
            [q.x, q.y]
        })
        .collect();
    let Some((studio, d, dir)) = open("browser_match") else { return };
    let shots = shots();
    d.cmd(
        "POST",
        &format!("/element/{}/click", d.element("input[name=mode][value=camera]")),
        Some(json!({})),
    );
    for (id, v) in [("#rect-w", "1.2"), ("#rect-h", "0.9")] {
        d.cmd("POST", &format!("/element/{}/clear", d.element(id)), Some(json!({})));
        d.cmd("POST", &format!("/element/{}/value", d.element(id)), Some(json!({"text": v})));
    }
    let canvas = d.element("#overlay");
    let (cx, cy) = ((common::W / 2) as i64, (common::H / 2) as i64);
    // Aim at the nearest whole pointer position of each corner, the first 3 px off, then drag
    // it onto its place: the grid follows the drag.
    let aim: Vec<(i64, i64)> =
        corners.iter().map(|c| ((c[0] + 0.5).round() as i64, (c[1] + 0.5).round() as i64)).collect();
    d.pointer(
        &canvas,
        &[(aim[0].0 - cx - 3, aim[0].1 - cy, Some(true)), (aim[0].0 - cx - 3, aim[0].1 - cy, Some(false))],
    );
    for &(x, y) in &aim[1..] {
        d.pointer(&canvas, &[(x - cx, y - cy, Some(true)), (x - cx, y - cy, Some(false))]);
    }
    d.cmd("POST", &format!("/element/{}/click", d.element("#match")), Some(json!({})));
    d.wait_for("return document.body.dataset.matched !== undefined", "the first match");
    let first = d.script("return document.body.dataset.matched");
    d.pointer(
        &canvas,
        &[
            (aim[0].0 - cx - 3, aim[0].1 - cy, Some(true)),
            (aim[0].0 - cx, aim[0].1 - cy, None),
            (aim[0].0 - cx, aim[0].1 - cy, Some(false)),
        ],
    );
    d.wait_for(&format!("return document.body.dataset.matched !== {first}"), "the match after the drag");
    d.cmd("POST", &format!("/element/{}/click", d.element("#match-save")), Some(json!({})));
    d.wait_for(
        "return document.getElementById('match-note').textContent.includes('saved')",
        "the saved camera",
    );
    d.screenshot(&shots.join("camera_match.png"));
    let page: Vec<[f64; 2]> =
        serde_json::from_str(d.script("return document.body.dataset.corners").as_str().unwrap()).unwrap();
    for (p, c) in page.iter().zip(&corners) {
        assert!((p[0] - c[0]).abs() <= 0.5 && (p[1] - c[1]).abs() <= 0.5, "{p:?} vs {c:?}");
    }
    // The same points through the command's stage give the same camera file's camera.
    let saved = inlay_io::read_camera(&dir.join("camera_match.json")).unwrap();
    use inlay_pipeline::camera_match as cm;
    let rect = inlay_calibrate::camera_match::Rectangle {
        corners_px: [page[0], page[1], page[2], page[3]],
        size_m: [1.2, 0.9],
    };
    let s = cm::CameraMatchSettings::new(
        dir.join("capture/plate.png"),
        cm::Target::Rectangle(rect),
        cm::FocalSetting::Auto,
        None,
    )
    .unwrap();
    let command = cm::run(&s, &inlay_pipeline::Quiet::default()).unwrap();
    assert_eq!(serde_json::to_value(&saved).unwrap(), serde_json::to_value(&command.file.camera).unwrap());
    // And it is the true camera, within what half-pixel clicks allow.
    let cam = &command.file.camera;
    let f_err = (cam.focal().x - truth.focal().x).abs() / truth.focal().x;
    let c_err = (cam.center_world() - truth.center_world()).length();
    println!(
        "focal {:.2} px (true {:.2}, {:.2} %), centre off by {:.1} mm",
        cam.focal().x,
        truth.focal().x,
        100.0 * f_err,
        1e3 * c_err
    );
    assert!(f_err < 0.03 && c_err < 0.03, "{f_err} {c_err}");
    assert!(dir.join("camera_match.match.png").is_file());
    drop(d);
    studio.stop().unwrap();
}
