//! The studio in headless Chromium, driven through WebDriver (Debian's `chromium` and
//! `chromium-driver`; `.ci/run` installs them): four points clicked on the plate are saved to
//! the pixel, a dragged point moves by the drag, a selected point is deleted with the Delete
//! key, a reload shows the saved outline, and the metric grid drawn back on the table; the
//! captures panel draws the board corners where the calibrate stage's detector finds them and
//! the world axes through each view's pose; a dragged ball circle is saved and used by the
//! next probe stage; the rotation control saves `probe.rotate` and previews; a mesh of the
//! project is added as an object.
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
        self.wait_for_within(js, what, Duration::from_secs(20));
    }

    fn wait_for_within(&self, js: &str, what: &str, limit: Duration) {
        let t0 = Instant::now();
        while self.script(js) != json!(true) {
            if t0.elapsed() > limit {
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
    open_at(common::project(name))
}

/// [`open`] on the project folder `dir`.
fn open_at(dir: std::path::PathBuf) -> Option<(Studio, Driver, std::path::PathBuf)> {
    if !(Path::new(CHROMIUM).exists() && Path::new(DRIVER).exists()) {
        println!("skipped: {CHROMIUM} or {DRIVER} is missing (apt-get install chromium chromium-driver)");
        return None;
    }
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

/// The camera of a 1.2 × 0.9 m rug on the floor: a pinhole (what camera match assumes), oblique
/// enough for the focal length to follow from the rug's corners at 320 pixels.
fn rug_camera() -> inlay_core::PinholeCamera {
    inlay_core::PinholeCamera::look_at(
        common::W,
        common::H,
        200.0,
        glam::DVec3::new(0.1, -0.5, 0.55),
        glam::DVec3::new(0.6, 0.45, 0.0),
        glam::DVec3::Z,
    )
}

/// Where `camera` sees floor points (x, y, 0), pixels.
fn seen_on_floor(camera: &inlay_core::PinholeCamera, points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    points
        .iter()
        .map(|p| {
            let q = camera.project(glam::DVec3::new(p[0], p[1], 0.0)).unwrap();
            [q.x, q.y]
        })
        .collect()
}

/// The camera the camera-match stage gives the project's plate for `target`, checked equal to
/// the one the page saved in `camera_match.json`.
fn matched_as_the_command_does(
    dir: &Path,
    target: inlay_pipeline::camera_match::Target,
) -> inlay_core::PinholeCamera {
    use inlay_pipeline::camera_match as cm;
    let s = cm::CameraMatchSettings::new(dir.join("capture/plate.png"), target, cm::FocalSetting::Auto, None)
        .unwrap();
    let command = cm::run(&s, &inlay_pipeline::Quiet::default()).unwrap();
    let saved = inlay_io::read_camera(&dir.join("camera_match.json")).unwrap();
    assert_eq!(serde_json::to_value(&saved).unwrap(), serde_json::to_value(&command.file.camera).unwrap());
    command.file.camera
}

#[test]
fn a_rectangle_clicked_on_the_page_matches_the_camera_as_the_command_does() {
    let truth = rug_camera();
    let sheet = [[0.0, 0.0], [1.2, 0.0], [1.2, 0.9], [0.0, 0.9]];
    let corners = seen_on_floor(&truth, &sheet);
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
    let rect = inlay_calibrate::camera_match::Rectangle {
        corners_px: [page[0], page[1], page[2], page[3]],
        size_m: [1.2, 0.9],
    };
    let cam = &matched_as_the_command_does(&dir, inlay_pipeline::camera_match::Target::Rectangle(rect));
    // And it is the true camera, within what half-pixel clicks allow.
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

#[test]
fn lines_dragged_on_the_page_match_the_camera_as_the_command_does() {
    // Two pairs of floor lines on the rug, an origin and a scale segment, each point clicked
    // where the camera sees it.
    let truth = rug_camera();
    let world = [
        [0.0, 0.0],
        [1.2, 0.0],
        [0.0, 0.9],
        [1.2, 0.9],
        [0.3, 0.15],
        [0.3, 0.75],
        [0.9, 0.15],
        [0.9, 0.75],
        [0.6, 0.45],
        [0.45, 0.6],
        [0.75, 0.6],
    ];
    let points = seen_on_floor(&truth, &world);
    for (i, a) in points.iter().enumerate() {
        for b in &points[i + 1..] {
            assert!((a[0] - b[0]).hypot(a[1] - b[1]) > 9.0, "points too close to click apart: {a:?} {b:?}");
        }
    }
    let Some((studio, d, dir)) = open("browser_match_lines") else { return };
    let shots = shots();
    d.click("input[name=mode][value=camera]");
    d.script(
        "const s = document.getElementById('match-method'); s.value = 'lines'; s.dispatchEvent(new Event('change')); return true",
    );
    d.cmd("POST", &format!("/element/{}/clear", d.element("#line-scale")), Some(json!({})));
    d.cmd("POST", &format!("/element/{}/value", d.element("#line-scale")), Some(json!({"text": "0.3"})));
    let canvas = d.element("#overlay");
    let (cx, cy) = ((common::W / 2) as i64, (common::H / 2) as i64);
    let aim: Vec<(i64, i64)> =
        points.iter().map(|c| ((c[0] + 0.5).round() as i64, (c[1] + 0.5).round() as i64)).collect();
    // The origin is placed 4 px off, then dragged onto its place: the grid follows the drag.
    for (k, &(x, y)) in aim.iter().enumerate() {
        let dx = if k == 8 { 4 } else { 0 };
        d.pointer(&canvas, &[(x - cx + dx, y - cy, Some(true)), (x - cx + dx, y - cy, Some(false))]);
    }
    let step = d.text("return document.getElementById('match-step').textContent");
    assert!(step.contains("all placed"), "{step}");
    d.click("#match");
    d.wait_for("return document.body.dataset.matched !== undefined", "the first match");
    let first = d.script("return document.body.dataset.matched");
    let (ox, oy) = aim[8];
    d.pointer(
        &canvas,
        &[(ox - cx + 4, oy - cy, Some(true)), (ox - cx, oy - cy, None), (ox - cx, oy - cy, Some(false))],
    );
    d.wait_for(&format!("return document.body.dataset.matched !== {first}"), "the match after the drag");
    d.click("#match-save");
    d.wait_for(
        "return document.getElementById('match-note').textContent.includes('saved')",
        "the saved camera",
    );
    d.screenshot(&shots.join("camera_match_lines.png"));
    let page: Vec<[f64; 2]> =
        serde_json::from_str(d.script("return document.body.dataset.corners").as_str().unwrap()).unwrap();
    assert_eq!(page.len(), 11);
    for (p, c) in page.iter().zip(&points) {
        assert!((p[0] - c[0]).abs() <= 0.5 && (p[1] - c[1]).abs() <= 0.5, "{p:?} vs {c:?}");
    }
    // The same points as a `--lines` file through the command's stage: the same camera.
    use inlay_calibrate::camera_match::{Lines, ScaleSegment};
    let lines = Lines {
        x_lines: [[page[0], page[1]], [page[2], page[3]]],
        y_lines: [[page[4], page[5]], [page[6], page[7]]],
        origin_px: page[8],
        scale: ScaleSegment { from_px: page[9], to_px: page[10], length_m: 0.3 },
    };
    let cam = &matched_as_the_command_does(&dir, inlay_pipeline::camera_match::Target::Lines(lines));
    // And it is the true camera in the lines' frame (origin at the clicked origin), within
    // what half-pixel clicks allow.
    let f_err = (cam.focal().x - truth.focal().x).abs() / truth.focal().x;
    let c_err = (cam.center_world() - (truth.center_world() - glam::DVec3::new(0.6, 0.45, 0.0))).length();
    println!(
        "lines: focal {:.2} px (true {:.2}, {:.2} %), centre off by {:.1} mm",
        cam.focal().x,
        truth.focal().x,
        100.0 * f_err,
        1e3 * c_err
    );
    assert!(f_err < 0.05 && c_err < 0.05, "{f_err} {c_err}");
    drop(d);
    studio.stop().unwrap();
}

/// The demo project from its raw captures to the final, run from the page: every output is
/// the one `inlay run` (the same library call) then makes of the same captures in the same
/// folder, byte for byte.
#[test]
fn the_whole_demo_project_run_from_the_page_gives_inlay_runs_outputs() {
    let dir = common::demo("browser_whole");
    let outputs = ["out/camera.json", "out/env.exr", "out/scene.json", "out/final.exr", "out/final.png"];
    // Only the raw captures and project.toml are left.
    std::fs::remove_dir_all(dir.join("out")).unwrap();
    let Some((studio, d, dir)) = open_at(dir) else { return };
    d.wait_for(
        "return document.querySelector('#stage-insert td:nth-child(2)')?.textContent === 'to do'",
        "the stages to do",
    );
    let t0 = Instant::now();
    d.click("#run");
    d.wait_for_within(
        "return document.getElementById('log').textContent.includes('run finished')",
        "the run",
        Duration::from_secs(120),
    );
    println!("the demo project ran from the page in {:.1} s", t0.elapsed().as_secs_f64());
    let by_page: Vec<Vec<u8>> = outputs.iter().map(|p| std::fs::read(dir.join(p)).unwrap()).collect();
    // The stage table is redrawn from the project's state after the log's last line: a read
    // in between sees a row without its state.
    d.wait_for(
        "return [...document.querySelectorAll('#stages td:nth-child(2)')].every(t => t.textContent === 'done')",
        "every stage done",
    );
    let states = d.text(
        "return [...document.querySelectorAll('#stages td:nth-child(2)')].map(t => t.textContent).join(',')",
    );
    assert!(states.split(',').all(|s| s == "done"), "{states}");
    d.screenshot(&shots().join("whole_demo.png"));
    drop(d);
    studio.stop().unwrap();
    // `inlay run` on the same captures.
    std::fs::remove_dir_all(dir.join("out")).unwrap();
    let settings = inlay_pipeline::project::RunSettings::default();
    inlay_pipeline::project::run_project(&dir, &settings, &inlay_pipeline::Quiet::default()).unwrap();
    for (p, bytes) in outputs.iter().zip(&by_page) {
        assert!(std::fs::read(dir.join(p)).unwrap() == *bytes, "{p}: the page's differs from inlay run's");
    }
}

/// Moving an object on the demo project's plate starts the live preview: its refinements
/// arrive on the page, and the last one (32 spp) changes the object's region and leaves the
/// table far from it as the plate.
#[test]
fn a_moved_object_previews_its_region_and_leaves_the_rest_as_the_plate() {
    let dir = common::demo("browser_preview");
    let Some((studio, d, dir)) = open_at(dir) else { return };
    d.click("input[name=mode][value=objects]");
    d.wait_for("return document.querySelectorAll('#objects tbody tr').length >= 1", "the objects");
    d.click("#object-0");
    let canvas = d.element("#overlay");
    let (w, h) = d
        .script(
            "return [document.getElementById('overlay').width, document.getElementById('overlay').height]",
        )
        .as_array()
        .map(|v| (v[0].as_i64().unwrap(), v[1].as_i64().unwrap()))
        .unwrap();
    let t0 = Instant::now();
    // Drag it a little way across the table.
    d.pointer(&canvas, &[(0, 10, Some(true)), (10, 12, None), (18, 14, None), (18, 14, Some(false))]);
    let last = inlay_studio::PREVIEW_PASSES.len() - 1;
    d.wait_for_within(
        &format!("return document.body.dataset.previewLevel === '{last}'"),
        "the last refinement",
        Duration::from_secs(60),
    );
    let note = d.text("return document.getElementById('preview-note').textContent");
    println!("the page after {:.2} s: {note}", t0.elapsed().as_secs_f64());
    d.wait_for("return document.getElementById('preview-image').naturalWidth > 0", "the picture");
    d.screenshot(&shots().join("preview.png"));
    let (covered, on, far, off) = common::preview_change(
        &dir.join(format!("out/preview/final_{last}.png")),
        &dir.join(format!("out/preview/passes_{last}/mask.png")),
        &dir.join("capture/plate.png"),
    );
    let size = inlay_io::read_rgb8(&dir.join(format!("out/preview/final_{last}.png"))).unwrap();
    assert_eq!((size.width as i64, size.height as i64), (w, h), "the preview is the page's size");
    println!("objects' pixels {covered} (mean change {on:.1}), far pixels {far} (mean change {off:.2})");
    assert!(covered > 100 && on > 10.0);
    assert!(far > 1000 && off < 1.0);
    drop(d);
    studio.stop().unwrap();
}

impl Driver {
    fn click(&self, css: &str) {
        self.cmd("POST", &format!("/element/{}/click", self.element(css)), Some(json!({})));
    }

    fn text(&self, js: &str) -> String {
        self.script(js).as_str().unwrap_or_default().to_string()
    }
}

/// The RGBA of canvas `id` at each canvas position, read back from the page.
fn canvas_pixels(d: &Driver, id: &str, at: &[[f64; 2]]) -> Vec<[u8; 4]> {
    let js = format!(
        "const g = document.getElementById('{id}').getContext('2d'); \
         return {}.map(p => Array.from(g.getImageData(Math.floor(p[0]), Math.floor(p[1]), 1, 1).data));",
        serde_json::to_string(at).unwrap()
    );
    serde_json::from_value(d.script(&js)).unwrap()
}

#[test]
fn the_captures_panel_draws_the_corners_where_the_calibrate_stage_finds_them() {
    let dir = common::demo("browser_captures");
    let Some((studio, d, dir)) = open_at(dir) else { return };
    let shots = shots();
    let p = inlay_pipeline::project::Project::load(&dir).unwrap();
    d.click("#tabs button[data-panel=captures]");
    d.wait_for("return document.body.dataset.boardView !== undefined", "the first board view");
    let rows = d.script("return Array.from(document.querySelectorAll('#board-views tbody tr')).map(r => r.cells[2].textContent)");
    assert_eq!(rows, json!(vec!["used"; 7]), "every view used by the calibration");
    // The brackets with their exposure times from the times file.
    let times = d.script("return Array.from(document.querySelectorAll('#brackets .bracket:first-child figcaption')).map(f => f.textContent)");
    assert_eq!(times, json!(["1/64 s", "1/16 s", "1/4 s", "1 s", "4 s", "merged"]));

    let board =
        inlay_pipeline::calibrate::parse_board(&p.calibrate.board, p.calibrate.square, "board").unwrap();
    let cal: inlay_calibrate::Calibration =
        serde_json::from_str(&std::fs::read_to_string(dir.join("out/camera.json")).unwrap()).unwrap();
    let mut worst_origin = 0.0f64;
    for view in [0usize, 3, 6] {
        d.script("delete document.body.dataset.boardView; return true");
        d.click(&format!("#board-view-{view}"));
        d.wait_for(
            &format!("return document.body.dataset.boardView !== undefined && JSON.parse(document.body.dataset.boardView).index === {view}"),
            "the board view",
        );
        let shown: Value = serde_json::from_str(&d.text("return document.body.dataset.boardView")).unwrap();
        let k = shown["k"].as_f64().unwrap();
        let corners: Vec<[f64; 2]> = serde_json::from_value(shown["corners"].clone()).unwrap();
        // The corners drawn are the stage's detector's (to 1e-9 px: JSON's decimal round trip) …
        let found =
            inlay_pipeline::calibrate::detect_view(&dir.join(&p.calibrate.images[view]), board).unwrap();
        let want: Vec<[f64; 2]> = found.pixels.iter().map(|q| [q.x, q.y]).collect();
        assert_eq!(corners.len(), 54);
        for (a, b) in corners.iter().zip(&want) {
            assert!((a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9, "view {view}: {a:?} vs {b:?}");
        }
        // … and on the canvas each one's pixel is the corner's colour: drawn there, to the pixel.
        let at: Vec<[f64; 2]> = corners.iter().map(|c| [(c[0] + 0.5) * k, (c[1] + 0.5) * k]).collect();
        for (c, px) in corners.iter().zip(canvas_pixels(&d, "capture-canvas", &at)) {
            assert_eq!(px, [255, 234, 0, 255], "view {view}: corner {c:?}");
        }
        // The axes through the stage's pose of this view: the origin is the board's first
        // corner (world (0, 0, 0)), each axis drawn in its colour.
        let axes: Vec<[[f64; 2]; 2]> = serde_json::from_value(shown["axes"].clone()).unwrap();
        let v = &cal.views[view];
        let cam = inlay_core::PinholeCamera { r: v.r.unwrap(), t: v.t.unwrap(), ..cal.camera.clone() };
        let o = cam.project(glam::DVec3::ZERO).unwrap();
        assert!((axes[0][0][0] - o.x).abs() < 1e-9 && (axes[0][0][1] - o.y).abs() < 1e-9);
        let off = ((o.x - corners[0][0]).powi(2) + (o.y - corners[0][1]).powi(2)).sqrt();
        worst_origin = worst_origin.max(off);
        assert!(off < 0.5, "view {view}: the axes' origin is {off} px from the first corner");
        let mids: Vec<[f64; 2]> = axes
            .iter()
            .map(|s| [(0.5 * (s[0][0] + s[1][0]) + 0.5) * k, (0.5 * (s[0][1] + s[1][1]) + 0.5) * k])
            .collect();
        let colours = canvas_pixels(&d, "capture-canvas", &mids);
        assert_eq!(colours, vec![[255, 23, 68, 255], [0, 230, 118, 255], [41, 121, 255, 255]], "view {view}");
        if view == 6 {
            d.screenshot(&shots.join("captures.png"));
        }
    }
    println!(
        "corners drawn as detected in views 0, 3, 6; axes' origin within {worst_origin:.3} px of corner 0"
    );

    // A stage run from its button: the calibrate stage's record removed, the views are "to
    // do"; its "Run to" runs it (and nothing after it), its row then says done.
    std::fs::remove_file(dir.join("out/calibrate.stage.json")).unwrap();
    let hdr_record = std::fs::read(dir.join("out/hdr_0.stage.json")).unwrap();
    d.cmd("POST", "/refresh", Some(json!({})));
    d.wait_for("return document.body.dataset.ready === '1'", "the page after a reload");
    d.click("#tabs button[data-panel=captures]");
    d.wait_for(
        "return document.querySelector('#board-view-0 td:nth-child(3)')?.textContent === 'to do'",
        "views to do",
    );
    d.click("#stage-calibrate button");
    d.wait_for(
        "return document.querySelector('#stage-calibrate td:nth-child(2)').textContent === 'done'",
        "the calibrate stage",
    );
    d.wait_for(
        "return document.querySelector('#board-view-0 td:nth-child(3)')?.textContent === 'used'",
        "the views used",
    );
    assert_eq!(std::fs::read(dir.join("out/hdr_0.stage.json")).unwrap(), hdr_record, "hdr not run");
    d.click("#stage-calibrate td.stage-name");
    let log = d.text("return document.querySelector('#stages tr.stage-log').textContent");
    assert!(log.contains("stage calibrate: ran in"), "{log}");

    // A failing stage: its row shows the CLI's one line.
    std::fs::write(dir.join("capture/ball_a/times.txt"), "exp_0.png fast\n").unwrap();
    let settings = inlay_pipeline::project::RunSettings {
        until: Some(inlay_pipeline::Stage::Hdr),
        ..Default::default()
    };
    let err =
        inlay_pipeline::project::run_project(&dir, &settings, &inlay_pipeline::Quiet::default()).unwrap_err();
    let cli = format!("error: {}", inlay_pipeline::error_line(&err));
    d.click("#stage-hdr_0 button");
    d.wait_for("return document.querySelector('#stages tr.stage-error') !== null", "the error");
    let shown = d.text("return document.querySelector('#stages tr.stage-error').textContent");
    println!("the page: {shown}\nthe CLI:  {cli}");
    assert_eq!(shown, cli);
    assert!(shown.starts_with("error: stage hdr_0: "), "{shown}");
    d.screenshot(&shots.join("stage_error.png"));
    drop(d);
    studio.stop().unwrap();
}

#[test]
fn a_dragged_circle_is_saved_the_probe_stage_uses_it_and_the_rotation_previews() {
    let dir = common::demo("browser_light");
    let Some((studio, d, dir)) = open_at(dir) else { return };
    let shots = shots();
    d.click("#tabs button[data-panel=light]");
    d.wait_for("return document.body.dataset.light !== undefined", "the light panel");
    let shown: Value = serde_json::from_str(&d.text("return document.body.dataset.light")).unwrap();
    let circle: Vec<f64> = ["cx", "cy", "r"].iter().map(|k| shown["circle"][k].as_f64().unwrap()).collect();
    assert_eq!(circle, [79.5, 79.5, 72.0]);
    d.screenshot(&shots.join("light_before.png"));
    // The photo is 160 px at 3×, so the canvas is 480 CSS px and its centre the circle's.
    let canvas = d.element("#ball-canvas");
    let size = d.script("const c = document.getElementById('ball-canvas'); return [c.width, c.height]");
    assert_eq!(size, json!([480, 480]));
    // The centre dragged by (+12, −9) CSS px = (+4, −3) photo px.
    d.pointer(&canvas, &[(0, 0, Some(true)), (6, -4, None), (12, -9, None), (12, -9, Some(false))]);
    d.wait_for("return document.body.dataset.circleSaved !== undefined", "the saved circle");
    let p = inlay_pipeline::project::Project::load(&dir).unwrap();
    assert_eq!(p.probe.circle, "83.5,76.5,72");
    // The edge (x = (83.5 + 0.5 + 72) · 3 = 468 CSS px) dragged 6 px out: the pointer at
    // (474, 231) is photo pixel (157.5, 76.5), 74 px from the centre.
    d.script("delete document.body.dataset.circleSaved; return true");
    d.pointer(&canvas, &[(228, -9, Some(true)), (231, -9, None), (234, -9, None), (234, -9, Some(false))]);
    d.wait_for("return document.body.dataset.circleSaved !== undefined", "the resized circle");
    let p = inlay_pipeline::project::Project::load(&dir).unwrap();
    let at: [f64; 2] = serde_json::from_str(&d.text("return document.body.dataset.ballPointer")).unwrap();
    assert_eq!(at, [157.5, 76.5], "the pointer let go at (474, 231) CSS px");
    assert_eq!(p.probe.circle, "83.5,76.5,74");

    // The probe stage from the panel's button reruns with it: its picture of the circle has
    // the new ring, not the old one.
    d.script("delete document.body.dataset.light; return true");
    d.click("#run-probe");
    d.wait_for(
        "return document.getElementById('log').textContent.includes('stage probe: ran')",
        "the probe stage",
    );
    d.wait_for(
        "return document.querySelector('#stage-probe td:nth-child(2)').textContent === 'done'",
        "its row",
    );
    let pic = inlay_io::read_rgb8(&dir.join("out/circle.png")).unwrap();
    // Points every 10° round a ring, those farther than 3 px from the other ring only: of
    // them, how many are drawn green, and how many there are.
    let ring = |c: [f64; 3], other: [f64; 3]| -> (usize, usize) {
        let pts: Vec<(usize, usize)> = (0..36)
            .map(|k| k as f64 * std::f64::consts::TAU / 36.0)
            .map(|a| (c[0] + c[2] * a.cos(), c[1] + c[2] * a.sin()))
            .filter(|&(x, y)| ((x - other[0]).hypot(y - other[1]) - other[2]).abs() > 3.0)
            .map(|(x, y)| (x.round() as usize, y.round() as usize))
            .filter(|&(x, y)| x < pic.width && y < pic.height)
            .collect();
        (pts.iter().filter(|&&(x, y)| *pic.get(x, y) == [0, 255, 64]).count(), pts.len())
    };
    let (new_c, old_c) = ([83.5, 76.5, 74.0], [79.5, 79.5, 72.0]);
    let ((new, n_new), (old, n_old)) = (ring(new_c, old_c), ring(old_c, new_c));
    println!("circle.png: {new} of {n_new} points of the new ring drawn green, {old} of {n_old} of the old");
    assert!(n_new >= 12 && new == n_new && n_old >= 12 && old == 0, "{new}/{n_new} {old}/{n_old}");

    // The rotation: typed, saved as probe.rotate, and the live preview starts (its stages
    // unwrap the probe again with it).
    d.wait_for("return document.body.dataset.light !== undefined", "the panel after the run");
    let lights_before = serde_json::from_str::<Value>(&d.text("return document.body.dataset.light")).unwrap()
        ["lights"]
        .clone();
    let env_before = std::fs::read(dir.join("out/env.exr")).unwrap();
    d.script("delete document.body.dataset.previewLevel; return true");
    d.cmd("POST", &format!("/element/{}/clear", d.element("#rotate")), Some(json!({})));
    d.cmd("POST", &format!("/element/{}/value", d.element("#rotate")), Some(json!({"text": "245"})));
    d.click("#light-side h2");
    d.wait_for("return document.body.dataset.rotationSaved === '245'", "the saved rotation");
    assert_eq!(inlay_pipeline::project::Project::load(&dir).unwrap().probe.rotate, 245.0);
    d.wait_for("return document.body.dataset.previewLevel !== undefined", "the preview");
    d.wait_for("return document.getElementById('light-preview').naturalWidth > 0", "the preview's picture");
    assert_ne!(std::fs::read(dir.join("out/env.exr")).unwrap(), env_before, "the probe unwrapped again");
    d.wait_for(
        "return JSON.parse(document.body.dataset.light).rotate === 245",
        "the panel after the preview",
    );
    // The lights extracted from the re-unwrapped probe turned with it: 45° further round.
    let after: Value = serde_json::from_str(&d.text("return document.body.dataset.light")).unwrap();
    let (a, b) = (&lights_before[0], &after["lights"][0]);
    let turn = (b["azimuth_deg"].as_f64().unwrap() - a["azimuth_deg"].as_f64().unwrap()).rem_euclid(360.0);
    println!("the first light: {a} before, {b} after: turned {turn:.2}° for 45°");
    assert!((turn - 45.0).abs() < 2.0, "{turn}");
    assert!((a["elevation_deg"].as_f64().unwrap() - b["elevation_deg"].as_f64().unwrap()).abs() < 1.0);
    d.script("window.scrollTo(0, 0); return true");
    d.screenshot(&shots.join("light.png"));
    drop(d);
    studio.stop().unwrap();
}

#[test]
fn a_mesh_of_the_project_is_added_as_an_object() {
    let dir = common::project("browser_mesh");
    std::fs::create_dir_all(dir.join("models/props")).unwrap();
    // An 8 cm crate modelled off its origin: its footprint's centre is (0.14, −0.06).
    let cube = inlay_core::pattern::box_obj([0.04, 0.04, 0.04]);
    let shifted: String = cube
        .lines()
        .map(|l| match l.strip_prefix("v ") {
            Some(v) => {
                let q: Vec<f64> = v.split_whitespace().map(|x| x.parse().unwrap()).collect();
                format!("v {} {} {}\n", q[0] + 0.14, q[1] - 0.06, q[2])
            }
            None => format!("{l}\n"),
        })
        .collect();
    std::fs::write(dir.join("models/props/crate.obj"), shifted).unwrap();
    std::fs::write(dir.join("models/notes.txt"), "not a mesh\n").unwrap();
    let Some((studio, d, dir)) = open_at(dir) else { return };
    d.click("input[name=mode][value=objects]");
    d.wait_for("return document.getElementById('add-mesh').disabled === false", "the project's meshes");
    let options =
        d.script("return Array.from(document.querySelectorAll('#mesh-file option')).map(o => o.value)");
    assert_eq!(options, json!(["models/props/crate.obj"]));
    d.click("#add-mesh");
    d.wait_for("return document.querySelectorAll('#objects tbody tr').length === 1", "the mesh object");
    let p = inlay_pipeline::project::Project::load(&dir).unwrap();
    let o = &p.scene.objects[0];
    assert_eq!(o.get("type").and_then(|v| v.as_str()), Some("mesh"));
    assert_eq!(o.get("path").and_then(|v| v.as_str()), Some("models/props/crate.obj"));
    let floats = |v: &toml::Value| -> Vec<f64> {
        v.as_array().unwrap().iter().map(|x| x.as_float().unwrap()).collect()
    };
    let t = o.get("transform").unwrap();
    assert_eq!(t.get("scale").and_then(|v| v.as_float()), Some(1.0), "a table-top size keeps its scale");
    let tr = floats(t.get("translate").unwrap());
    assert!((tr[0] + 0.14).abs() < 1e-6 && (tr[1] - 0.06).abs() < 1e-6 && tr[2].abs() < 1e-12, "{tr:?}");
    // Dragged like a built-in: its footprint's centre lands where the pointer's ray meets the
    // table.
    let canvas = d.element("#overlay");
    d.script("delete document.body.dataset.moved; return true");
    d.pointer(&canvas, &[(10, 20, Some(true)), (25, 30, None), (25, 30, Some(false))]);
    d.wait_for("return document.body.dataset.moved !== undefined", "the move");
    let last: [f64; 2] =
        serde_json::from_str(d.script("return document.body.dataset.lastPixel").as_str().unwrap()).unwrap();
    let cam = common::camera();
    let n = cam.dist.undistort(cam.normalized_from_pixel(glam::DVec2::from_array(last))).unwrap();
    let ray = cam.world_from_camera_dir(glam::DVec3::new(n.x, n.y, 1.0));
    let eye = cam.center_world();
    let hit = eye + ray * (-eye.z / ray.z);
    let p = inlay_pipeline::project::Project::load(&dir).unwrap();
    let tr = floats(p.scene.objects[0].get("transform").and_then(|t| t.get("translate")).unwrap());
    let centre = [tr[0] + 0.14, tr[1] - 0.06];
    let err_mm = 1e3 * (centre[0] - hit.x).hypot(centre[1] - hit.y);
    println!(
        "the crate's footprint centre {centre:?}, the ray meets the table at ({:.4}, {:.4}): {err_mm:.4} mm",
        hit.x, hit.y
    );
    assert!(err_mm < 1.0 && tr[2] == 0.0, "{err_mm} mm, {tr:?}");
    d.screenshot(&shots().join("mesh.png"));
    drop(d);
    studio.stop().unwrap();
}
