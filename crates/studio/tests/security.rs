//! The studio is a server: loopback only, the token on every request, no foreign Host or
//! Origin, no file outside the project, bounded bodies, and malformed requests answered with
//! a 4xx while the server keeps answering.

mod common;

use common::{get, request};
use inlay_studio::{Studio, StudioSettings};

fn start(name: &str) -> (Studio, std::path::PathBuf) {
    let dir = common::project(name);
    let studio = Studio::start(&StudioSettings::new(dir.clone(), 0).unwrap()).unwrap();
    (studio, dir)
}

#[test]
fn requests_without_the_token_or_from_elsewhere_are_refused() {
    let (st, _) = start("security_token");
    let (port, t) = (st.port, st.token.clone());
    assert!(st.url.starts_with(&format!("http://127.0.0.1:{port}/?token=")));
    // No token, a wrong one, then the right one (which sets the cookie).
    assert_eq!(get(port, "/", "").0, 403);
    assert_eq!(get(port, "/api/state", "").0, 403);
    assert_eq!(get(port, "/?token=0000", "").0, 403);
    let (status, head, _) = get(port, &format!("/?token={t}"), "");
    assert_eq!(status, 200);
    assert!(head.contains(&format!("inlay_token={t}")) && head.contains("HttpOnly"), "{head}");
    assert_eq!(get(port, "/api/state", &format!("Cookie: inlay_token={t}\r\n")).0, 200);
    // A foreign Host (DNS rebinding) and a foreign Origin, even with the token.
    let raw = format!("GET /api/state HTTP/1.1\r\nHost: evil.example:{port}\r\nCookie: inlay_token={t}\r\nConnection: close\r\n\r\n");
    assert_eq!(request(port, raw.as_bytes()).0, 403);
    let raw = format!("GET /api/state HTTP/1.1\r\nHost: localhost:{}\r\nCookie: inlay_token={t}\r\nConnection: close\r\n\r\n", port + 1);
    assert_eq!(request(port, raw.as_bytes()).0, 403, "another port is another origin");
    let (s, _, body) =
        get(port, "/api/state", &format!("Cookie: inlay_token={t}\r\nOrigin: http://evil.example\r\n"));
    assert_eq!(s, 403, "{}", String::from_utf8_lossy(&body));
    assert_eq!(
        get(port, "/api/state", &format!("Cookie: inlay_token={t}\r\nOrigin: http://localhost:{port}\r\n")).0,
        200
    );
    // The server listens on loopback only: this machine's other address does not answer.
    let probe = std::net::UdpSocket::bind("0.0.0.0:0").unwrap();
    let other = probe.connect("10.255.255.255:1").ok().and_then(|_| probe.local_addr().ok()).map(|a| a.ip());
    match other.filter(|ip| !ip.is_loopback() && !ip.is_unspecified()) {
        Some(ip) => assert!(std::net::TcpStream::connect((ip, port)).is_err(), "answers on {ip}"),
        None => println!("skipped the other-address check: this machine has no address but loopback"),
    }
    st.stop().unwrap();
}

#[test]
fn only_files_inside_the_project_are_served() {
    let (st, dir) = start("security_files");
    let (port, c) = (st.port, format!("Cookie: inlay_token={}\r\n", st.token));
    let (s, head, body) = get(port, "/files/capture/plate.png", &c);
    assert_eq!(s, 200);
    assert!(
        head.to_ascii_lowercase().contains("content-type: image/png") && body.starts_with(b"\x89PNG"),
        "{head}"
    );
    // A secret beside the project, reached by `..`, an absolute path, an encoded `..`, and
    // a symlink inside the project that leads out of it.
    let secret = dir.parent().unwrap().join("secret.txt");
    std::fs::write(&secret, "secret").unwrap();
    std::os::unix::fs::symlink(&secret, dir.join("capture/link.txt")).unwrap();
    for path in [
        "/files/../secret.txt",
        "/files/capture/../../secret.txt",
        "/files/%2e%2e/secret.txt",
        &format!("/files/{}", secret.display()),
        "/files//etc/passwd",
        "/files/capture/link.txt",
        "/files/project.toml/../../secret.txt",
    ] {
        let (s, _, body) = get(port, path, &c);
        assert!((400..500).contains(&s), "{path}: {s}");
        assert!(!String::from_utf8_lossy(&body).contains("secret\n") && body != b"secret", "{path}");
    }
    // Only pictures and text files.
    std::fs::write(dir.join("capture/raw.bin"), [1u8, 2, 3]).unwrap();
    assert_eq!(get(port, "/files/capture/raw.bin", &c).0, 403);
    assert_eq!(get(port, "/files/capture/missing.png", &c).0, 403);
    st.stop().unwrap();
}

#[test]
fn bodies_are_bounded_and_malformed_requests_leave_the_server_answering() {
    let (st, _) = start("security_bodies");
    let (port, t) = (st.port, st.token.clone());
    // An oversized body: 413.
    let body = format!("{{\"pixels\": [{}]}}", vec!["[1.0, 2.0]"; 40_000].join(","));
    assert!(body.len() > inlay_studio::MAX_BODY_BYTES);
    let raw = format!(
        "PUT /api/polygon HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nCookie: inlay_token={t}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    );
    assert_eq!(request(port, raw.as_bytes()).0, 413);
    // Bad JSON, a wrong shape, points off the plate: 4xx with a message.
    for (body, want) in [
        ("{\"pixels\": [[1, 2], ", 400),
        ("{\"pixel\": []}", 422),
        ("{\"pixels\": [[1e9, 2], [3, 4], [5, 6]]}", 400),
    ] {
        let raw = format!(
            "PUT /api/polygon HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nCookie: inlay_token={t}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
            body.len()
        );
        let (s, _, reply) = request(port, raw.as_bytes());
        assert_eq!(s, want, "{body}: {}", String::from_utf8_lossy(&reply));
        assert!(!reply.is_empty());
    }
    // 500 malformed requests: garbage, cut-off headers, bad methods, huge header lines.
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    for i in 0..500 {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        let garbage: Vec<u8> = match i % 5 {
            0 => (0..(seed % 300) as usize).map(|k| (seed >> (k % 56)) as u8).collect(),
            1 => format!("GET /api/state HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nCookie: inlay_token={t}\r\nContent-Length: 99\r\n\r\nabc").into_bytes(),
            2 => b"BREW /coffee HTCPCP/1.0\r\n\r\n".to_vec(),
            3 => format!("GET /{} HTTP/1.1\r\n\r\n", "a".repeat(20_000)).into_bytes(),
            _ => format!("PUT /api/polygon HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nCookie: inlay_token={t}\r\nTransfer-Encoding: chunked\r\n\r\nzz\r\n").into_bytes(),
        };
        let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
        s.set_read_timeout(Some(std::time::Duration::from_millis(300))).unwrap();
        use std::io::{Read, Write};
        let _ = s.write_all(&garbage);
        let _ = s.shutdown(std::net::Shutdown::Write);
        let mut sink = Vec::new();
        let _ = s.read_to_end(&mut sink);
    }
    assert_eq!(get(port, "/api/state", &format!("Cookie: inlay_token={t}\r\n")).0, 200, "still answering");
    st.stop().unwrap();
}
