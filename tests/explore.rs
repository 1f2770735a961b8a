//! `slidemap explore`: its server's guards over plain HTTP, and its page in
//! a real headless Chromium driven through WebDriver (chromedriver). The
//! page's pixels are checked against the map's values through the
//! documented palettes, its hover against the map's parameters, its trace
//! against `slidemap trace` and its zoom against `slidemap sweep`, value
//! for value. Without Chromium and chromedriver the browser test says
//! SKIPPED (SLIDEMAP_REQUIRE_BROWSER=1 makes that a failure).
//!
//! By hand: SLIDEMAP_EXPLORE_MAP=DIR runs the browser test on a map folder
//! of one's own (the book's latencies are of the default 256² map),
//! SLIDEMAP_EXPLORE_BOUNDARY=DIR overlays a `boundary` result of its plane,
//! SLIDEMAP_EXPLORE_ZOOM=N zooms at N cells a side, and
//! SLIDEMAP_EXPLORE_SHOTS=DIR saves screenshots there.

use crate::common;
use serde_json::{json, Value};
use slidemap::{MapTable, Values};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// One HTTP/1.1 request on a connection of its own: the status and the
/// body (by its length, a chunked one decoded, or else up to the close).
/// The page's API and chromedriver both answer with whole bodies, so this
/// is all the client the tests need.
pub(crate) fn http(method: &str, url: &str, body: &str) -> std::io::Result<(u16, Vec<u8>)> {
    let bad = |what: &str| std::io::Error::other(format!("{url}: {what}"));
    let rest = url.strip_prefix("http://").ok_or_else(|| bad("not http"))?;
    let (host, target) = rest.split_at(rest.find('/').unwrap_or(rest.len()));
    let target = if target.is_empty() { "/" } else { target };
    let mut s = TcpStream::connect(host)?;
    s.set_read_timeout(Some(Duration::from_secs(120)))?;
    write!(
        s,
        "{method} {target} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\
         Content-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    )?;
    let mut answer = Vec::new();
    let mut buf = [0u8; 1 << 16];
    loop {
        let n = s.read(&mut buf)?;
        answer.extend_from_slice(&buf[..n]);
        let Some(end) = answer.windows(4).position(|w| w == b"\r\n\r\n") else {
            if n == 0 {
                return Err(bad("no end of the headers"));
            }
            continue;
        };
        let head = String::from_utf8_lossy(&answer[..end]).to_ascii_lowercase();
        let status = head
            .get(9..12)
            .and_then(|c| c.parse().ok())
            .ok_or_else(|| bad("no status"))?;
        let payload = &answer[end + 4..];
        let length = head
            .lines()
            .find_map(|l| l.strip_prefix("content-length:"))
            .and_then(|v| v.trim().parse::<usize>().ok());
        if let Some(length) = length {
            if payload.len() >= length {
                return Ok((status, payload[..length].to_vec()));
            }
        } else if head.contains("transfer-encoding: chunked") {
            if let Some(body) = dechunk(payload) {
                return Ok((status, body));
            }
        } else if n == 0 {
            return Ok((status, payload.to_vec()));
        }
        if n == 0 {
            return Err(bad("the answer was cut short"));
        }
    }
}

/// A chunked body decoded, or `None` while its last chunk has not come.
fn dechunk(mut rest: &[u8]) -> Option<Vec<u8>> {
    let mut body = Vec::new();
    loop {
        let line = rest.windows(2).position(|w| w == b"\r\n")?;
        let size = std::str::from_utf8(&rest[..line]).ok()?;
        let size = usize::from_str_radix(size.split(';').next()?.trim(), 16).ok()?;
        if size == 0 {
            return Some(body);
        }
        body.extend_from_slice(rest.get(line + 2..line + 2 + size)?);
        rest = rest.get(line + 4 + size..)?;
    }
}

/// The body as text.
fn text(body: Vec<u8>) -> String {
    String::from_utf8(body).expect("a UTF-8 body")
}

/// A small map, quick to zoom into on two cores.
fn small_map(dir: &Path) -> PathBuf {
    let out = dir.join("map");
    common::slidemap()
        .args(["sweep", "--x", "fs=0:3:24", "--y", "f0=2:5:20"])
        .args(["--transient", "20", "--window", "10", "--backend", "cpu"])
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    out
}

/// A running `slidemap explore`, stopped when dropped.
pub(crate) struct Served {
    pub(crate) child: Child,
    /// http://127.0.0.1:PORT
    pub(crate) base: String,
    pub(crate) token: String,
}

impl Served {
    pub(crate) fn start(dir: &Path, extra: &[&std::ffi::OsStr]) -> Self {
        Self::start_with_tmp(dir, extra, &std::env::temp_dir())
    }

    /// Started with `tmp` as its temporary folder (TMPDIR).
    fn start_with_tmp(dir: &Path, extra: &[&std::ffi::OsStr], tmp: &Path) -> Self {
        Self::spawn(&[dir.as_os_str()], extra, tmp)
    }

    /// Started without a folder: the map `extra` asks for, computed first.
    pub(crate) fn computing(extra: &[&std::ffi::OsStr]) -> Self {
        Self::spawn(&[], extra, &std::env::temp_dir())
    }

    fn spawn(dir: &[&std::ffi::OsStr], extra: &[&std::ffi::OsStr], tmp: &Path) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_slidemap"))
            .arg("explore")
            .args(dir)
            .args(["--port", "0", "--no-open"])
            .args(extra)
            .env("XDG_RUNTIME_DIR", std::env::temp_dir())
            .env("TMPDIR", tmp)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let url = line.trim();
        let (base, token) = url.split_once("/?token=").expect("the URL on stdout");
        Self {
            base: base.to_string(),
            token: token.to_string(),
            child,
        }
    }

    pub(crate) fn url(&self, path: &str, query: &str) -> String {
        format!("{}{path}?token={}&{query}", self.base, self.token)
    }

    /// GET `path` with the token: the status and the body.
    pub(crate) fn get(&self, path: &str, query: &str) -> (u16, String) {
        let (status, body) = http("GET", &self.url(path, query), "").unwrap();
        (status, String::from_utf8_lossy(&body).into_owned())
    }

    /// GET `path` with the token: the body's bytes, of a 200.
    fn bytes(&self, path: &str, query: &str) -> Vec<u8> {
        let (status, body) = http("GET", &self.url(path, query), "").unwrap();
        assert_eq!(status, 200, "{path}?{query}");
        body
    }

    pub(crate) fn json(&self, path: &str, query: &str) -> Value {
        let (status, body) = self.get(path, query);
        assert_eq!(status, 200, "{path}?{query}: {body}");
        serde_json::from_str(&body).unwrap()
    }

    /// The status and body of `target` sent as it is (the client here
    /// tidies no dots away).
    fn raw(&self, method: &str, target: &str) -> (u16, String) {
        let (status, body) = http(method, &format!("{}{target}", self.base), "").unwrap();
        (status, String::from_utf8_lossy(&body).into_owned())
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[test]
fn the_server_answers_only_its_token_and_only_its_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let map = small_map(tmp.path());
    std::os::unix::fs::symlink("/etc/passwd", map.join("leak")).unwrap();
    let served = Served::start(&map, &[]);
    let plain = |target: &str| served.raw("GET", target);

    // No token, a wrong one, one a character short: 403, whatever the path.
    for target in [
        "/".to_string(),
        "/api/map?id=0".into(),
        format!("/api/map?id=0&token={}", "0".repeat(32)),
        format!("/api/map?id=0&token={}", &served.token[1..]),
        "/files/run.json".into(),
    ] {
        let (status, body) = plain(&target);
        assert_eq!(status, 403, "{target}: {body}");
        assert!(body.contains("token"), "{body}");
    }
    // With it, the page and its map.
    let (status, page) = served.get("/", "");
    assert_eq!(status, 200);
    assert!(page.contains("<canvas id=\"map\"") && !page.contains("/*SCRIPT*/"));
    // Everything it needs is in it: it works offline.
    for outside in ["http:", "https:", "src=\"//", "@import"] {
        assert!(!page.contains(outside), "the page names {outside}");
    }
    assert_eq!(served.json("/api/map", "id=0")["instances"], 480);

    // The folder's files, and nothing outside it.
    let t = &served.token;
    assert_eq!(plain(&format!("/files/run.json?token={t}")).0, 200);
    for (target, refused) in [
        (format!("/files/../../../../etc/passwd?token={t}"), 403),
        (
            format!("/files/%2e%2e/%2e%2e/%2e%2e/etc/passwd?token={t}"),
            403,
        ),
        (format!("/files/%2Fetc%2Fpasswd?token={t}"), 403),
        (format!("/files//etc/passwd?token={t}"), 403),
        (format!("/files/leak?token={t}"), 403),
        (format!("/files/missing.png?token={t}"), 404),
    ] {
        let (status, body) = plain(&target);
        assert_eq!(status, refused, "{target}: {body}");
        assert!(!body.contains("root:"), "{target} leaked {body}");
    }

    // Bad requests get a 4xx with a message, and the server goes on.
    for (method, query, status) in [
        ("GET", "/api/map?id=7", 404),
        ("GET", "/api/map?id=x", 400),
        ("GET", "/api/view?id=0&obs=nonsense", 400),
        ("GET", "/api/cell?id=0&ix=24&iy=0", 400),
        ("GET", "/api/export?id=0&format=exe", 400),
        ("GET", "/api/nowhere?x=1", 404),
        ("DELETE", "/api/map?id=0", 405),
        (
            "POST",
            "/api/zoom?id=0&x0=1&x1=2&y0=3&y1=4&nx=abc&ny=8",
            400,
        ),
        ("POST", "/api/zoom?id=0&x0=-1&x1=2&y0=3&y1=4&nx=8&ny=8", 400),
        (
            "POST",
            "/api/zoom?id=0&x0=1&x1=2&y0=3&y1=4&nx=5000&ny=8",
            400,
        ),
        // A fixed parameter set on an axis, or to a value the model
        // refuses, or not a parameter at all.
        (
            "POST",
            "/api/zoom?id=0&x0=1&x1=2&y0=3&y1=4&nx=8&ny=8&set=fs%3D1",
            400,
        ),
        (
            "POST",
            "/api/zoom?id=0&x0=1&x1=2&y0=3&y1=4&nx=8&ny=8&set=rl%3D0",
            400,
        ),
        (
            "POST",
            "/api/zoom?id=0&x0=1&x1=2&y0=3&y1=4&nx=8&ny=8&set=zeta%3D1",
            400,
        ),
        (
            "POST",
            "/api/zoom?id=0&x0=1&x1=2&y0=3&y1=4&nx=8&ny=8&set=f1",
            400,
        ),
        // A horizon without its window, or negative; a start of two states.
        (
            "POST",
            "/api/zoom?id=0&x0=1&x1=2&y0=3&y1=4&nx=8&ny=8&transient=5",
            400,
        ),
        (
            "POST",
            "/api/zoom?id=0&x0=1&x1=2&y0=3&y1=4&nx=8&ny=8&transient=-1&window=5",
            400,
        ),
        (
            "POST",
            "/api/zoom?id=0&x0=1&x1=2&y0=3&y1=4&nx=8&ny=8&start=1,2",
            400,
        ),
        // Lines: too few or too many points, no number, out of the model's
        // range, a state it has not.
        ("GET", "/api/line?id=0&x0=1&y0=3&x1=2&y1=4&n=1&var=0", 400),
        (
            "GET",
            "/api/line?id=0&x0=1&y0=3&x1=2&y1=4&n=9999&var=0",
            400,
        ),
        ("GET", "/api/line?id=0&x0=NaN&y0=3&x1=2&y1=4&n=8&var=0", 400),
        ("GET", "/api/line?id=0&x0=-1&y0=3&x1=2&y1=4&n=8&var=0", 400),
        ("GET", "/api/line?id=0&x0=1&y0=3&x1=2&y1=4&n=8&var=3", 400),
        ("GET", "/api/line?id=0&x0=1&y0=3&x1=2&y1=4&n=8", 400),
        // More instances than any machine holds: refused by sweep's own
        // size limits, before the page's.
        (
            "POST",
            "/api/zoom?id=0&x0=1&x1=2&y0=3&y1=4&nx=100000&ny=100000",
            400,
        ),
    ] {
        let target = format!("{query}&token={t}");
        let (got, body) = served.raw(method, &target);
        assert_eq!(got, status, "{method} {query}: {body}");
        let message: Value = serde_json::from_str(&body).unwrap();
        let message = message["error"].as_str().unwrap_or_default().to_string();
        assert!(message.len() > 10, "{body}");
        if query.contains("nx=100000") {
            assert!(message.contains("GiB"), "not sweep's limit: {message}");
        }
    }
    assert_eq!(served.json("/api/status", "")["running"], Value::Null);

    // Its exports: the figure as `sweep` drew it, the command.
    let png = served.bytes("/api/export", "id=0&format=png&obs=duty");
    assert_eq!(png, std::fs::read(map.join("duty.png")).unwrap());
    let (status, command) = served.get("/api/export", "id=0&format=command");
    assert_eq!(status, 200);
    assert!(
        command
            .starts_with("slidemap sweep --x fs=0:3:24 --y f0=2:5:20 --transient 20 --window 10 "),
        "{command}"
    );
}

#[test]
fn explore_writes_nothing_but_its_own_scratch_and_removes_that() {
    let tmp = tempfile::tempdir().unwrap();
    let map = small_map(tmp.path());
    // A temporary folder with what others left there, some of it named as
    // explore names its scratch folders.
    let scratch = tmp.path().join("tmp");
    std::fs::create_dir_all(scratch.join("slidemap-explore-0")).unwrap();
    std::fs::write(scratch.join("slidemap-explore-0/theirs.txt"), b"theirs").unwrap();
    std::fs::write(scratch.join("slidemap-explore-1"), b"a file").unwrap();
    std::os::unix::fs::symlink(&map, scratch.join("slidemap-explore-2")).unwrap();
    let before = (common::hash_tree(&map), common::hash_tree(&scratch));
    {
        let served = Served::start_with_tmp(&map, &[], &scratch);
        for query in [
            "id=0&format=parquet",
            "id=0&format=png&obs=duty",
            "id=0&format=svg&obs=regime",
            "id=0&format=command",
            "id=0&format=parquet",
        ] {
            assert!(!served.bytes("/api/export", query).is_empty(), "{query}");
        }
        served.json("/api/trace", "id=0&ix=3&iy=4");
        let (status, _) = served.raw(
            "POST",
            &format!(
                "/api/zoom?id=0&x0=1&x1=2&y0=3&y1=4&nx=6&ny=5&token={}",
                served.token
            ),
        );
        assert_eq!(status, 200);
        let started = Instant::now();
        while served.json("/api/status", "")["maps"] != 2 {
            assert!(started.elapsed() < Duration::from_secs(60), "no zoom");
            std::thread::sleep(Duration::from_millis(20));
        }
        served.bytes("/api/export", "id=1&format=parquet");
    }
    assert_eq!(
        (common::hash_tree(&map), common::hash_tree(&scratch)),
        before,
        "explore changed a file it did not write"
    );
}

#[test]
fn explore_refuses_a_folder_without_a_map_in_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    let o = common::slidemap()
        .arg("explore")
        .arg(tmp.path())
        .args(["--port", "0", "--no-open"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    common::one_error(&String::from_utf8_lossy(&o.stderr), &["map.parquet"]);

    // A boundary result of another plane.
    let map = small_map(tmp.path());
    let other = tmp.path().join("boundary.csv");
    std::fs::write(&other, "omega,f0,param\n10,3,omega\n").unwrap();
    let o = common::slidemap()
        .arg("explore")
        .arg(&map)
        .arg("--boundary")
        .arg(&other)
        .args(["--port", "0", "--no-open"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    common::one_error(&String::from_utf8_lossy(&o.stderr), &["'fs'", "omega, f0"]);
}

/// A chromedriver with one headless Chromium session.
struct Browser {
    driver: Child,
    base: String,
    session: String,
}

fn on_path(names: &[&str]) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .flat_map(|d| names.iter().map(move |n| d.join(n)))
        .find(|p| p.is_file())
}

impl Browser {
    /// Starts one, or says SKIPPED (a failure with SLIDEMAP_REQUIRE_BROWSER).
    fn start() -> Option<Self> {
        let chromium = on_path(&["chromium", "chromium-browser", "google-chrome"]);
        let driver = on_path(&["chromedriver"]);
        let (Some(chromium), Some(driver)) = (chromium, driver) else {
            let what = "the explore page in Chromium: no chromium and chromedriver on PATH (scripts/setup.sh --tests installs them)";
            if std::env::var_os("SLIDEMAP_REQUIRE_BROWSER").is_some() {
                panic!("SLIDEMAP_REQUIRE_BROWSER is set, but {what}");
            }
            common::skipped(what);
            return None;
        };
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let child = Command::new(driver)
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let base = format!("http://127.0.0.1:{port}");
        let profile = tempfile::tempdir().unwrap().keep();
        let started = Instant::now();
        let capabilities = json!({"capabilities": {"alwaysMatch": {
            "browserName": "chrome",
            "goog:chromeOptions": {
                "binary": chromium,
                "args": ["--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                         "--disable-background-networking", "--disable-component-update",
                         "--disable-sync", "--no-first-run", "--window-size=1400,1100",
                         format!("--user-data-dir={}", profile.display())],
            },
            "goog:loggingPrefs": {"browser": "ALL"},
        }}});
        let session = loop {
            let answer = http(
                "POST",
                &format!("{base}/session"),
                &capabilities.to_string(),
            );
            if let Ok((_, body)) = answer {
                let v: Value = serde_json::from_str(&text(body)).unwrap();
                match v["value"]["sessionId"].as_str() {
                    Some(id) => break id.to_string(),
                    None => panic!("chromedriver made no session: {v}"),
                }
            }
            assert!(
                started.elapsed() < Duration::from_secs(30),
                "no chromedriver"
            );
            std::thread::sleep(Duration::from_millis(100));
        };
        Some(Self {
            driver: child,
            base,
            session,
        })
    }

    /// A WebDriver command: its value.
    fn call(&self, method: &str, path: &str, body: Value) -> Value {
        let url = format!("{}/session/{}{path}", self.base, self.session);
        let body = if method == "POST" {
            body.to_string()
        } else {
            String::new()
        };
        let (_, answer) = http(method, &url, &body).unwrap();
        let v: Value = serde_json::from_str(&text(answer)).unwrap();
        assert!(
            v["value"].get("error").is_none(),
            "WebDriver {path}: {}",
            v["value"]
        );
        v["value"].clone()
    }

    fn go(&self, url: &str) {
        self.call("POST", "/url", json!({ "url": url }));
    }

    fn script(&self, js: &str) -> Value {
        self.call("POST", "/execute/sync", json!({"script": js, "args": []}))
    }

    /// Waits until `js` (an expression) is truthy; its value.
    fn wait(&self, js: &str, seconds: u64) -> Value {
        let started = Instant::now();
        loop {
            let v = self.script(&format!("return {js};"));
            if !(v.is_null() || v == false || v == "" || v == 0) {
                return v;
            }
            assert!(
                started.elapsed() < Duration::from_secs(seconds),
                "waited {seconds} s for {js}; the page says: {}",
                self.script("return document.getElementById('status').textContent")
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    fn pointer(&self, moves: Vec<Value>) {
        self.call(
            "POST",
            "/actions",
            json!({"actions": [{"type": "pointer", "id": "mouse",
                "parameters": {"pointerType": "mouse"}, "actions": moves}]}),
        );
        self.call("DELETE", "/actions", Value::Null);
    }

    fn console(&self) -> Vec<Value> {
        self.call("POST", "/se/log", json!({"type": "browser"}))
            .as_array()
            .cloned()
            .unwrap_or_default()
    }

    /// The colour drawn at cell (`ix`, `iy`) of the map's canvas.
    fn pixel(&self, (ix, iy): (usize, usize)) -> [u8; 3] {
        let v = self.script(&format!(
            "const c = document.getElementById('map'); const p = JSON.parse(c.dataset.plot);
             const d = window.devicePixelRatio;
             const x = Math.floor((p.left + ({ix} + 0.5) * p.width / p.nx) * d);
             const y = Math.floor((p.top + (p.ny - 1 - {iy} + 0.5) * p.height / p.ny) * d);
             return Array.from(c.getContext('2d').getImageData(x, y, 1, 1).data);"
        ));
        let v: Vec<u8> = v
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_u64().unwrap() as u8)
            .collect();
        [v[0], v[1], v[2]]
    }

    /// Shows observable `obs` of map `id`, and waits until it is drawn.
    fn choose(&self, id: usize, obs: &str) {
        self.script(&format!(
            "const s = document.getElementById('observable'); s.value = '{obs}';
             s.dispatchEvent(new Event('change'));"
        ));
        self.wait(&format!("document.body.dataset.drawn === '{id}:{obs}'"), 30);
    }

    /// Cell (`ix`, `iy`)'s centre on the page, in viewport pixels.
    fn centre(&self, (ix, iy): (usize, usize)) -> (i64, i64) {
        let v = self.script(&format!("return {CELL_CENTRE}({ix}, {iy});"));
        (v[0].as_i64().unwrap(), v[1].as_i64().unwrap())
    }

    /// A drag from cell `from` (or `beyond` pixels past it) to cell `to`,
    /// zooming at `side` cells a side.
    fn drag(&self, from: (usize, usize), beyond: i64, to: (usize, usize), side: usize) {
        self.script(&format!(
            "document.getElementById('resolution').innerHTML = '<option>{side}</option>';"
        ));
        let (a, b) = (self.centre(from), self.centre(to));
        self.press_drag((a.0 - beyond, a.1 + beyond), b);
    }

    /// The pointer pressed at viewport pixel `a`, moved to `b` and let go.
    fn press_drag(&self, a: (i64, i64), b: (i64, i64)) {
        self.pointer(vec![
            json!({"type": "pointerMove", "duration": 0, "origin": "viewport", "x": a.0, "y": a.1}),
            json!({"type": "pointerDown", "button": 0}),
            json!({"type": "pointerMove", "duration": 200, "origin": "viewport", "x": b.0, "y": b.1}),
            json!({"type": "pointerUp", "button": 0}),
        ]);
    }

    /// Points at cell `cell` and, with `click`, clicks it.
    fn point(&self, (x, y): (i64, i64), click: bool) {
        let mut moves = vec![
            json!({"type": "pointerMove", "duration": 0, "origin": "viewport", "x": x, "y": y}),
        ];
        if click {
            moves.push(json!({"type": "pointerDown", "button": 0}));
            moves.push(json!({"type": "pointerUp", "button": 0}));
        }
        self.pointer(moves);
    }

    /// Hovers cell `cell`, waits for its values, and gives the rows of
    /// the hover's tables that `rows` selects, as [label, value].
    fn hover(&self, cell: (usize, usize), rows: &str) -> Value {
        self.point(self.centre(cell), false);
        self.wait(
            &format!(
                "document.getElementById('hover').dataset.cell === '{},{}'",
                cell.0, cell.1
            ),
            30,
        );
        self.script(&format!(
            "return Array.from(document.querySelectorAll('{rows}'))
                    .map(r => [r.cells[0].textContent, r.cells[1].textContent]);"
        ))
    }

    /// Console errors since the last look.
    fn errors(&self) -> Vec<Value> {
        self.console()
            .into_iter()
            .filter(|e| e["level"] == "SEVERE")
            .collect()
    }

    fn screenshot(&self, path: &Path) {
        let v = self.call("GET", "/screenshot", Value::Null);
        let bytes = decode_base64(v.as_str().unwrap());
        std::fs::write(path, bytes).unwrap();
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        let url = format!("{}/session/{}", self.base, self.session);
        let _ = http("DELETE", &url, "");
        let _ = self.driver.kill();
        let _ = self.driver.wait();
    }
}

fn decode_base64(text: &str) -> Vec<u8> {
    let value = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        _ => 63,
    };
    let clean: Vec<u8> = text.bytes().filter(|&c| c != b'=' && c != b'\n').collect();
    let mut out = Vec::with_capacity(clean.len() * 3 / 4);
    for chunk in clean.chunks(4) {
        let n = chunk
            .iter()
            .enumerate()
            .fold(0u32, |n, (i, &c)| n | (value(c) as u32) << (18 - 6 * i));
        out.extend(&n.to_be_bytes()[1..chunk.len()]);
    }
    out
}

fn column<'a>(table: &'a MapTable, name: &str) -> &'a Values {
    &table.columns.iter().find(|c| c.0 == name).unwrap().1
}

fn real(table: &MapTable, name: &str, k: usize) -> f64 {
    match column(table, name) {
        Values::Real(v) => v[k],
        other => panic!("{name} is {other:?}"),
    }
}

fn text_of(table: &MapTable, name: &str, k: usize) -> String {
    match column(table, name) {
        Values::Text { codes, categories } => categories[codes[k] as usize].clone(),
        other => panic!("{name} is {other:?}"),
    }
}

/// Two tables with the same columns and the same values, bit for bit.
fn same_values(a: &MapTable, b: &MapTable) {
    assert_eq!(a.rows(), b.rows());
    let names: Vec<&str> = a.columns.iter().map(|c| c.0).collect();
    assert_eq!(names, b.columns.iter().map(|c| c.0).collect::<Vec<_>>());
    for ((name, x), (_, y)) in a.columns.iter().zip(&b.columns) {
        match (x, y) {
            (Values::Real(x), Values::Real(y)) => {
                let bits = |v: &Vec<f64>| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(x), bits(y), "column {name}");
            }
            _ => assert_eq!(x, y, "column {name}"),
        }
    }
}

/// The regime colours the book documents (the Okabe–Ito palette).
fn regime_colour(regime: &str) -> [u8; 3] {
    match regime {
        "no_contact" => [187, 187, 187],
        "slip" => [0, 114, 178],
        "stick_slip" => [230, 159, 0],
        "stick" => [213, 94, 0],
        "diverged" => [0, 0, 0],
        other => panic!("regime {other}"),
    }
}

/// Runs `command` (a `slidemap …` line the page shows) with `extra`
/// arguments; its stdout.
fn run_shown(command: &str, extra: &[&str]) -> String {
    let words: Vec<&str> = command.split_whitespace().collect();
    assert_eq!(words[0], "slidemap", "{command}");
    let o = common::slidemap()
        .args(&words[1..])
        .args(extra)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{command}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout).unwrap()
}

const CELL_CENTRE: &str = "(function (ix, iy) {
    const c = document.getElementById('map');
    const p = JSON.parse(c.dataset.plot);
    const r = document.getElementById('overlay').getBoundingClientRect();
    return [Math.round(r.left + p.left + (ix + 0.5) * p.width / p.nx),
            Math.round(r.top + p.top + (p.ny - 1 - iy + 0.5) * p.height / p.ny)];
})";

#[test]
fn the_page_in_chromium_draws_hovers_traces_and_zooms() {
    let Some(browser) = Browser::start() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let map_dir = match std::env::var_os("SLIDEMAP_EXPLORE_MAP") {
        Some(dir) => PathBuf::from(dir),
        None => small_map(tmp.path()),
    };
    let zoom_side: usize = std::env::var("SLIDEMAP_EXPLORE_ZOOM")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(32);
    let shots = std::env::var_os("SLIDEMAP_EXPLORE_SHOTS").map(PathBuf::from);
    let (config, table) = slidemap::open_map(&map_dir).unwrap();
    let (nx, ny) = (config.grid.x.count, config.grid.y.count);
    // Boundaries located on a coarser grid of the same plane.
    let given = std::env::var_os("SLIDEMAP_EXPLORE_BOUNDARY").map(PathBuf::from);
    let boundary = given.clone().unwrap_or(tmp.path().join("boundary"));
    if given.is_none() {
        common::slidemap()
            .args(["boundary", "--x"])
            .arg(format!(
                "{}={}:{}:12",
                config.grid.x.name, config.grid.x.start, config.grid.x.end
            ))
            .arg("--y")
            .arg(format!(
                "{}={}:{}:10",
                config.grid.y.name, config.grid.y.start, config.grid.y.end
            ))
            .args([
                "--transient",
                "20",
                "--window",
                "10",
                "--tol",
                "1e-3",
                "--backend",
                "cpu",
                "--out",
            ])
            .arg(&boundary)
            .assert()
            .success();
    }
    let served = Served::start(&map_dir, &["--boundary".as_ref(), boundary.as_os_str()]);

    // Loads, with no console errors.
    browser.go(&format!("{}/?token={}", served.base, served.token));
    browser.wait("document.body.dataset.ready", 120);
    let first_paint = browser.script("return window.slidemap.times.firstPaint");
    let errors = browser.errors();
    assert!(errors.is_empty(), "console errors: {errors:?}");

    // The boundary points are drawn over the map, and can be hidden.
    let points: Vec<(f64, f64)> = {
        let mut r = csv::Reader::from_path(boundary.join("boundary.csv")).unwrap();
        r.records()
            .map(|row| {
                let row = row.unwrap();
                (row[0].parse().unwrap(), row[1].parse().unwrap())
            })
            .collect()
    };
    assert!(points.len() > 5, "{} boundary points", points.len());
    let dots = |points: &[(f64, f64)]| -> Vec<u64> {
        let at: Vec<[f64; 2]> = points.iter().map(|p| [p.0, p.1]).collect();
        let (x, y) = (&config.grid.x, &config.grid.y);
        let v = browser.script(&format!(
            "const c = document.getElementById('overlay');
             const p = JSON.parse(document.getElementById('map').dataset.plot);
             const d = window.devicePixelRatio, h = c.getContext('2d');
             const hx = 0.5 * ({x1} - {x0}) / ({nx} - 1), hy = 0.5 * ({y1} - {y0}) / ({ny} - 1);
             return {at:?}.map(([u, v]) => {{
               const px = p.left + (u - ({x0} - hx)) / ({x1} - {x0} + 2 * hx) * p.width;
               const py = p.top + p.height - (v - ({y0} - hy)) / ({y1} - {y0} + 2 * hy) * p.height;
               return h.getImageData(Math.floor(px * d), Math.floor(py * d), 1, 1).data[3];
             }});",
            x0 = x.start,
            x1 = x.end,
            y0 = y.start,
            y1 = y.end,
            nx = x.count,
            ny = y.count
        ));
        v.as_array()
            .unwrap()
            .iter()
            .map(|a| a.as_u64().unwrap())
            .collect()
    };
    assert!(
        dots(&points).iter().all(|&alpha| alpha > 200),
        "{:?}",
        dots(&points)
    );
    browser.script("document.getElementById('boundary').click()");
    assert!(dots(&points).iter().all(|&alpha| alpha == 0));
    browser.script("document.getElementById('boundary').click()");

    // The canvas's pixels are the colours of the cells' values.
    let cells: Vec<(usize, usize)> = {
        let mut c = vec![(0, 0), (nx - 1, 0), (0, ny - 1), (nx - 1, ny - 1)];
        for regime in ["no_contact", "slip", "stick_slip", "stick"] {
            if let Some(k) = (0..nx * ny).find(|&k| text_of(&table, "regime", k) == regime) {
                c.push((k % nx, k / nx));
            }
        }
        c
    };
    let pixel = |cell| browser.pixel(cell);
    let choose = |obs: &str| browser.choose(0, obs);
    choose("regime");
    for &(ix, iy) in &cells {
        let regime = text_of(&table, "regime", iy * nx + ix);
        assert_eq!(
            pixel((ix, iy)),
            regime_colour(&regime),
            "cell ({ix}, {iy}), {regime}"
        );
    }
    choose("duty");
    for &(ix, iy) in &cells {
        let duty = real(&table, "duty", iy * nx + ix);
        let c = plotters::style::colors::colormaps::ViridisRGB::get_color(duty.clamp(0.0, 1.0));
        assert_eq!(
            pixel((ix, iy)),
            [c.0, c.1, c.2],
            "cell ({ix}, {iy}), duty {duty}"
        );
    }

    // Hovering a cell shows its parameters.
    let centre = |cell| browser.centre(cell);
    let stick_slip = (0..nx * ny)
        .find(|&k| text_of(&table, "regime", k) == "stick_slip")
        .expect("a stick-slip cell");
    let cell = (stick_slip % nx, stick_slip / nx);
    let (x, y) = centre(cell);
    let shown = browser.hover(cell, "#hover-params tr");
    for (k, axis) in [&config.grid.x.name, &config.grid.y.name]
        .iter()
        .enumerate()
    {
        let row = &shown[k];
        assert!(
            row[0].as_str().unwrap().contains(&format!("({axis})")),
            "{row}"
        );
        let value: f64 = row[1].as_str().unwrap().parse().unwrap();
        assert_eq!(value, real(&table, axis, stick_slip), "{axis} of {cell:?}");
    }
    if let Some(dir) = &shots {
        std::fs::create_dir_all(dir).unwrap();
        browser.screenshot(&dir.join("explore-map.png"));
    }

    // Clicking it gives the trace `slidemap trace` gives at its parameters.
    browser.point((x, y), true);
    browser.wait(
        &format!(
            "document.getElementById('trace').dataset.cell === '{},{}'",
            cell.0, cell.1
        ),
        120,
    );
    let page_duty: f64 = browser
        .script("return document.getElementById('trace-summary').dataset.duty")
        .as_str()
        .unwrap()
        .parse()
        .unwrap();
    let command = browser.script("return document.getElementById('trace-command').textContent");
    let out = tmp.path().join("trace");
    let report: Value = serde_json::from_str(&run_shown(
        command.as_str().unwrap(),
        &["--json", "--out", out.to_str().unwrap()],
    ))
    .unwrap();
    assert_eq!(page_duty, report["duty"].as_f64().unwrap(), "{command}");
    assert!(
        page_duty > 0.0 && page_duty < 1.0,
        "a stick-slip duty: {page_duty}"
    );
    let trace_ms = browser.script("return window.slidemap.times.trace");
    browser.script("window.scrollTo(0, 0)");
    if let Some(dir) = &shots {
        browser.script("document.getElementById('trace').scrollIntoView()");
        browser.screenshot(&dir.join("explore-trace.png"));
        browser.script("window.scrollTo(0, 0)");
    }

    // Dragging a rectangle sweeps it again, as `slidemap sweep` would.
    // A drag from cell `from` (or `beyond` pixels past it) to cell `to`.
    let drag_beyond = |from, beyond, to, side| browser.drag(from, beyond, to, side);
    let drag = |from, to, side| drag_beyond(from, 0, to, side);
    let (from, to) = ((nx / 5, ny / 5), (nx * 3 / 5, ny * 3 / 5));
    drag(from, to, zoom_side);
    browser.wait("document.body.dataset.drawn === '1:duty'", 300);
    let zoom_ms = browser.script("return window.slidemap.times.zoom");
    let zoomed = served.json("/api/map", "id=1");
    assert_eq!(zoomed["parent"], 0);
    assert_eq!(zoomed["x"]["count"], zoom_side);
    // The opened map's boundary points are not drawn over the zoom.
    assert_eq!(zoomed["boundary"], serde_json::json!([]));
    assert_eq!(
        browser.script("return document.getElementById('boundary-toggle').hidden"),
        true
    );
    // Its edges are where the pointer went down and up (the dragged
    // cells' centres, to a pixel), to 4 significant digits of the span.
    let plot: Value = serde_json::from_str(
        browser
            .script("return document.getElementById('map').dataset.plot")
            .as_str()
            .unwrap(),
    )
    .unwrap();
    for (axis, parent, (a, b), pixels) in [
        (
            "x",
            &config.grid.x,
            (from.0, to.0),
            plot["width"].as_f64().unwrap(),
        ),
        (
            "y",
            &config.grid.y,
            (from.1, to.1),
            plot["height"].as_f64().unwrap(),
        ),
    ] {
        let cells = parent.count as f64;
        let pixel = (parent.end - parent.start) / (cells - 1.0) * cells / pixels;
        let value = |i: usize| {
            parent.start + (parent.end - parent.start) * i as f64 / (parent.count - 1) as f64
        };
        let span = value(b) - value(a);
        for (end, i) in [("start", a), ("end", b)] {
            let got = zoomed[axis][end].as_f64().unwrap();
            assert!(
                (got - value(i)).abs() <= pixel + 1e-3 * span,
                "{axis} {end} {got}, the cell's {}",
                value(i)
            );
        }
    }
    let exported = {
        let bytes = served.bytes("/api/export", "id=1&format=parquet");
        let dir = tmp.path().join("exported");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("map.parquet"), bytes).unwrap();
        slidemap::open_map(&dir).unwrap()
    };
    let swept = tmp.path().join("swept");
    run_shown(
        zoomed["command"].as_str().unwrap(),
        &["--out", swept.to_str().unwrap()],
    );
    let (swept_config, swept_table) = slidemap::open_map(&swept).unwrap();
    assert_eq!(swept_config.grid, exported.0.grid);
    same_values(&exported.1, &swept_table);

    // The trail goes back to the map and forward to the zoom again.
    browser.script("document.getElementById('back').click()");
    browser.wait("document.body.dataset.drawn === '0:duty'", 30);
    browser.script("document.getElementById('forward').click()");
    browser.wait("document.body.dataset.drawn === '1:duty'", 30);
    let crumbs = browser.script("return document.querySelectorAll('#crumbs button').length");
    assert_eq!(crumbs, 2);
    // The browser's own back stays on the page and shows the map.
    browser.call("POST", "/back", json!({}));
    browser.wait("document.body.dataset.drawn === '0:duty'", 30);
    assert_eq!(browser.script("return document.body.dataset.ready"), "1");

    // A zoom can be cancelled; a second one is refused while it runs; and
    // closing the page cancels its zoom.
    let (big_from, big_to) = ((1, 1), (nx - 2, ny - 2));
    drag(big_from, big_to, 1024);
    browser.wait("document.body.dataset.running", 60);
    browser.wait("document.getElementById('run-progress').value > 0", 120);
    if let Some(dir) = &shots {
        browser.wait("document.getElementById('run-progress').value > 0.2", 300);
        browser.screenshot(&dir.join("explore-zoom.png"));
    }
    browser.script("document.getElementById('cancel').click()");
    browser.wait("!document.body.dataset.running", 60);
    let status = browser.script("return document.getElementById('status').textContent");
    assert!(status.as_str().unwrap().contains("cancelled"), "{status}");
    assert_eq!(served.json("/api/status", "")["running"], Value::Null);

    // From beyond the map's corner: the zoom starts at its first cells.
    drag_beyond((0, 0), 40, big_to, 1024);
    let run = browser.wait("document.body.dataset.running", 60);
    let region = browser.script("return window.slidemap.run.region");
    for (end, axis) in [("x0", &config.grid.x), ("y0", &config.grid.y)] {
        let got = region[end].as_f64().unwrap();
        assert!(
            (got - axis.start).abs() <= 1e-3 * (axis.end - axis.start).abs(),
            "{end} {got}, the map's first cell {}",
            axis.start
        );
    }
    let second = served.raw(
        "POST",
        &format!(
            "/api/zoom?id=0&x0=1&x1=2&y0=3&y1=4&nx=8&ny=8&token={}",
            served.token
        ),
    );
    assert_eq!(second.0, 409, "{}", second.1);
    assert!(second.1.contains("still running"), "{}", second.1);
    let closed = Instant::now();
    browser.go("about:blank");
    while served.json("/api/status", "")["running"] != Value::Null {
        assert!(
            closed.elapsed() < Duration::from_secs(20),
            "zoom {run} still runs after its page closed"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let cancelled_after = closed.elapsed().as_secs_f64();
    eprintln!(
        "explore latency ({nx}x{ny} map): first paint {first_paint} ms, click to trace {trace_ms} ms, {zoom_side}x{zoom_side} zoom {zoom_ms} ms; closing the page cancelled its zoom in {cancelled_after:.2} s"
    );
}

/// The page on a model file's map, the Stribeck belt (model B): each
/// cell drawn in its regime's colour of the model's words, a hover that
/// shows the model's symbols and the cell's values, a click whose trace
/// `slidemap trace --model` gives again, and a zoom that `slidemap sweep
/// --model` computes again, cell for cell.
#[test]
fn the_page_in_chromium_browses_a_model_files_map() {
    let Some(browser) = Browser::start() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let map_dir = tmp.path().join("belt");
    common::slidemap()
        .args([
            "sweep",
            "--model",
            "stribeck_belt",
            "--x",
            "A=1:20:24",
            "--y",
            "v_s=0.1:2:20",
        ])
        .args([
            "--transient",
            "30",
            "--window",
            "20",
            "--backend",
            "cpu",
            "--out",
        ])
        .arg(&map_dir)
        .assert()
        .success();
    let map = slidemap::study::model_map::open(&map_dir).unwrap();
    let (nx, ny) = (24, 20);
    let columns = map.columns();
    let column = |name: &str| &columns.iter().find(|c| c.0 == name).unwrap().1;
    let regime = |k: usize| slidemap::io::export::cell_text(column("regime").cell(k));
    let served = Served::start(&map_dir, &[]);
    browser.go(&format!("{}/?token={}", served.base, served.token));
    browser.wait("document.body.dataset.ready", 120);
    let errors = browser.errors();
    assert!(errors.is_empty(), "console errors: {errors:?}");
    let described = served.json("/api/map", "id=0");
    assert_eq!(described["x"]["label"], "A");
    assert_eq!(described["y"]["label"], "vₛ (m/s)");

    // Each regime's cells in the colour its legend gives it, in the
    // model's words: three regimes on this plane.
    browser.choose(0, "regime");
    let legend = served.json("/api/view", "id=0&obs=regime")["legend"]["classes"].clone();
    let colour = |name: &str| -> [u8; 3] {
        let hex = legend
            .as_array()
            .unwrap()
            .iter()
            // Named with the share of cells: "stick (4.0 %)".
            .find(|c| {
                c["name"]
                    .as_str()
                    .unwrap()
                    .starts_with(&format!("{name} ("))
            })
            .unwrap_or_else(|| panic!("no legend entry {name}: {legend}"))["colour"]
            .as_str()
            .unwrap()
            .to_string();
        let byte = |i: usize| u8::from_str_radix(&hex[1 + 2 * i..3 + 2 * i], 16).unwrap();
        [byte(0), byte(1), byte(2)]
    };
    let mut seen = std::collections::BTreeSet::new();
    for k in (0..nx * ny).step_by(7) {
        let name = regime(k);
        assert_eq!(
            browser.pixel((k % nx, k / nx)),
            colour(&name),
            "cell {k}, {name}"
        );
        seen.insert(name);
    }
    assert_eq!(
        seen.into_iter().collect::<Vec<_>>(),
        ["slow slip", "slow slip + stick", "stick"]
    );

    // Hovering a cell that sticks for part of the window shows its
    // parameters by the model's symbols, and its values.
    let k = (0..nx * ny)
        .find(|&k| regime(k) == "slow slip + stick")
        .unwrap();
    let cell = (k % nx, k / nx);
    let at = browser.centre(cell);
    let shown = browser.hover(cell, "#hover-params tr, #hover-values tr");
    let row = |label: &str| -> String {
        shown
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r[0] == label)
            .unwrap_or_else(|| panic!("no row {label}: {shown}"))[1]
            .as_str()
            .unwrap()
            .to_string()
    };
    let real = |name: &str| match column(name) {
        slidemap::Values::Real(v) => v[k],
        _ => unreachable!(),
    };
    assert_eq!(row("A (A)").parse::<f64>().unwrap(), real("A"));
    assert_eq!(row("vₛ (v_s)").parse::<f64>().unwrap(), real("v_s"));
    assert_eq!(row("γ (gamma)"), "3");
    assert_eq!(row("regime"), "slow slip + stick");
    // Values to the digits of the map's f32 ensemble, flags in words.
    assert_eq!(
        row("share_sliding").parse::<f32>().unwrap(),
        real("share_sliding") as f32
    );
    assert_eq!(row("diverged"), "no");

    // Clicking it traces it by the reference; `slidemap trace --model`
    // at the command the page shows gives the same share of stick.
    browser.point(at, true);
    browser.wait(
        &format!(
            "document.getElementById('trace').dataset.cell === '{},{}'",
            cell.0, cell.1
        ),
        120,
    );
    let page_share: f64 = browser
        .script("return document.getElementById('trace-summary').dataset.duty")
        .as_str()
        .unwrap()
        .parse()
        .unwrap();
    let command = browser.script("return document.getElementById('trace-command').textContent");
    let report: Value = serde_json::from_str(&run_shown(
        command.as_str().unwrap(),
        &[
            "--json",
            "--out",
            tmp.path().join("trace").to_str().unwrap(),
        ],
    ))
    .unwrap();
    assert_eq!(
        page_share,
        report["shares"]["stick"].as_f64().unwrap(),
        "{command}"
    );
    // The ensemble's f32 share of the window agrees with it.
    assert!(
        (page_share - real("share_sliding")).abs() < 1e-2,
        "{page_share}"
    );
    // The trace is brought into view, with the word on why it may differ
    // from the map.
    let top = browser.script("return document.getElementById('trace').getBoundingClientRect().top");
    let height = browser.script("return window.innerHeight");
    assert!(
        top.as_f64().unwrap() < height.as_f64().unwrap(),
        "{top} {height}"
    );
    let note = browser.script("return document.getElementById('trace-note').textContent");
    assert!(
        note.as_str().unwrap().contains("Near a bifurcation"),
        "{note}"
    );
    browser.script("window.scrollTo(0, 0)");
    for figure in ["trace-history", "trace-phase"] {
        let svg = browser.script(&format!("return document.getElementById('{figure}').src"));
        assert!(
            svg.as_str().unwrap().starts_with("blob:"),
            "{figure}: {svg}"
        );
    }

    // A zoom is the map `slidemap sweep --model` computes at its command.
    browser.drag((nx / 5, ny / 5), 0, (nx * 3 / 5, ny * 3 / 5), 12);
    browser.wait("document.body.dataset.drawn === '1:regime'", 300);
    let zoomed = served.json("/api/map", "id=1");
    assert_eq!(zoomed["parent"], 0);
    assert_eq!(zoomed["x"]["count"], 12);
    let exported = tmp.path().join("exported.parquet");
    std::fs::write(
        &exported,
        served.bytes("/api/export", "id=1&format=parquet"),
    )
    .unwrap();
    let swept = tmp.path().join("swept");
    run_shown(
        zoomed["command"].as_str().unwrap(),
        &["--out", swept.to_str().unwrap()],
    );
    let rows = |path: &Path| {
        let t = slidemap::io::dataset::read(path).unwrap();
        let names: Vec<(String, slidemap::core::observe::Kind)> =
            slidemap::study::model_map::open(&swept)
                .unwrap()
                .columns()
                .iter()
                .map(|(n, v)| (n.clone(), v.kind()))
                .collect();
        let kinds: Vec<(&str, slidemap::core::observe::Kind)> =
            names.iter().map(|(n, k)| (n.as_str(), *k)).collect();
        let mut out = Vec::new();
        t.for_each_row(&kinds, |cells| {
            out.push(
                cells
                    .iter()
                    .map(|c| slidemap::io::export::cell_text(*c))
                    .collect::<Vec<_>>(),
            );
            Ok(())
        })
        .unwrap();
        (t.metadata.get("model_hash").cloned(), out)
    };
    let (hash, got) = rows(&exported);
    assert_eq!(hash.as_deref(), Some(map.system().hash.as_str()));
    assert_eq!(got.len(), 12 * 12);
    assert_eq!(got, rows(&swept.join("map.parquet")).1);

    // A line's orbit diagram on a model's map: the section points that
    // `slidemap bifurcation --model` gives over the same range, bit for bit.
    let v_s = 0.1 + 1.9 * 10.0 / 19.0;
    let answer = served.json(
        "/api/line",
        &format!("id=0&x0=5&y0={v_s}&x1=15&y1={v_s}&n=6&var=0"),
    );
    assert!(
        answer["method"].as_str().unwrap().contains("reference"),
        "{answer}"
    );
    let out = tmp.path().join("bifurcation");
    run_shown(
        &format!(
            "slidemap bifurcation --model stribeck_belt --param A=5:15:6 --set v_s={v_s} --transient 30 --window 20 --out {}",
            out.display()
        ),
        &[],
    );
    let mut sections: Vec<(f64, f64)> = Vec::new();
    let mut r = csv::Reader::from_path(out.join("bifurcation.csv")).unwrap();
    for row in r.records() {
        let row = row.unwrap();
        sections.push((row[0].parse().unwrap(), row[2].parse().unwrap()));
    }
    let numbers = |v: &Value| -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let page: Vec<(f64, f64)> = numbers(&answer["s"])
        .iter()
        .zip(numbers(&answer["v"]))
        .map(|(s, v)| (5.0 + 10.0 * (s * 5.0).round() / 5.0, v))
        .collect();
    assert!(!page.is_empty());
    assert_eq!(page, sections);

    // A fixed parameter moved in its number box: the map again, in the
    // model's words, with the setting in its command.
    browser.script(
        "window.scrollTo(0, 0);
         const b = document.querySelector('#fixed input[type=number][data-name=gamma]');
         b.value = '2'; b.dispatchEvent(new Event('change'));",
    );
    browser.wait("document.body.dataset.drawn === '2:regime'", 300);
    let moved = served.json("/api/map", "id=2");
    let gamma = fixed(&moved, "gamma");
    assert_eq!(gamma["value"], 2.0);
    assert_eq!(gamma["symbol"], "γ");
    let command = moved["command"].as_str().unwrap();
    assert!(command.contains("--set gamma=2"), "{command}");
    let errors = browser.errors();
    assert!(errors.is_empty(), "console errors: {errors:?}");
}

/// The fixed parameter `name` of a map's description, as its slider has it.
fn fixed(map: &Value, name: &str) -> Value {
    map["fixed"]
        .as_array()
        .unwrap()
        .iter()
        .find(|f| f["name"] == name)
        .unwrap_or_else(|| panic!("no fixed {name}: {map}"))
        .clone()
}

/// Map `id` of `served`, exported as Parquet, holds the values that
/// `command` (the `slidemap sweep …` the page shows for it) computes, bit
/// for bit; `dir` holds both.
fn is_its_command(served: &Served, id: usize, command: &str, dir: &Path) {
    let exported = dir.join("exported");
    std::fs::create_dir_all(&exported).unwrap();
    std::fs::write(
        exported.join("map.parquet"),
        served.bytes("/api/export", &format!("id={id}&format=parquet")),
    )
    .unwrap();
    let swept = dir.join("swept");
    run_shown(command, &["--out", swept.to_str().unwrap()]);
    same_values(
        &slidemap::open_map(&exported).unwrap().1,
        &slidemap::open_map(&swept).unwrap().1,
    );
}

/// The page's sliders and its orbit diagram on the paper's map: a line
/// dragged along the map's fₛ axis gives the stroboscopic points that
/// `slidemap bifurcation` gives over the same range, number for number;
/// a drag across the diagram computes it again over that part of the
/// line, and "whole line" goes back; a fixed parameter's slider sweeps
/// the map again at its new value, the map `slidemap sweep` computes at
/// the command the page shows, cell for cell.
#[test]
fn the_page_in_chromium_moves_a_fixed_parameter_and_draws_an_orbit_diagram() {
    let Some(browser) = Browser::start() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let map_dir = small_map(tmp.path());
    let (config, _) = slidemap::open_map(&map_dir).unwrap();
    let (nx, ny) = (config.grid.x.count, config.grid.y.count);
    let shots = std::env::var_os("SLIDEMAP_EXPLORE_SHOTS").map(PathBuf::from);
    let served = Served::start(&map_dir, &[]);
    browser.go(&format!("{}/?token={}", served.base, served.token));
    browser.wait("document.body.dataset.ready", 120);

    // A line along one row of cells, at 25 points.
    browser.script(
        "document.getElementById('orbit-count').innerHTML = '<option>25</option>';
         document.getElementById('drag').value = 'line';",
    );
    let row = ny / 2;
    let (a, b) = (browser.centre((1, row)), browser.centre((nx - 2, row)));
    browser.press_drag(a, b);
    browser.wait("document.getElementById('orbit').dataset.drawn", 120);
    let line = browser.script("return window.slidemap.line.data");
    let (from, to) = (&line["from"], &line["to"]);
    let end = |p: &Value, i: usize| p[i].as_f64().unwrap();
    // The line's ends are the dragged cells' centres, to a pixel; one row
    // of cells keeps f0.
    let cell_width = (config.grid.x.end - config.grid.x.start) / (nx - 1) as f64;
    let centre = |i: usize| config.grid.x.start + cell_width * i as f64;
    assert!(
        (end(from, 0) - centre(1)).abs() < 0.2 * cell_width,
        "{line}"
    );
    assert!(
        (end(to, 0) - centre(nx - 2)).abs() < 0.2 * cell_width,
        "{line}"
    );
    assert_eq!(end(from, 1), end(to, 1));
    let f0 = end(from, 1);
    assert_eq!(line["count"], 25);
    assert!(
        line["method"].as_str().unwrap().contains("ensemble"),
        "{line}"
    );
    // The server's answer at those ends (the page's numbers come through
    // WebDriver, which prints them to 16 digits) is what the page drew.
    let (xa, xb) = (end(from, 0), end(to, 0));
    let answer = served.json(
        "/api/line",
        &format!("id=0&x0={xa}&y0={f0}&x1={xb}&y1={f0}&n=25&var=0"),
    );
    let numbers = |v: &Value| -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap_or(f64::NAN))
            .collect()
    };
    let (drawn, served_v) = (numbers(&line["v"]), numbers(&answer["v"]));
    assert_eq!(drawn.len(), served_v.len());
    for (a, b) in drawn.iter().zip(&served_v) {
        assert!((a - b).abs() <= 1e-12 * b.abs().max(1.0), "{a} {b}");
    }
    // `slidemap bifurcation` over the same range, at the map's settings,
    // gives the same stroboscopic points, bit for bit.
    let out = tmp.path().join("bifurcation");
    common::slidemap()
        .args(["bifurcation", "--param"])
        .arg(format!("fs={xa}:{xb}:25"))
        .args(["--set", &format!("f0={f0}")])
        .args(["--transient", "20", "--window", "10", "--backend", "cpu"])
        .args(["--precision", "f32", "--out"])
        .arg(&out)
        .assert()
        .success();
    let mut strobes: Vec<(f64, f64)> = Vec::new();
    let mut values: Vec<f64> = Vec::new();
    let mut r = csv::Reader::from_path(out.join("bifurcation.csv")).unwrap();
    for row in r.records() {
        let row = row.unwrap();
        let fs: f64 = row[0].parse().unwrap();
        if values.last() != Some(&fs) {
            values.push(fs);
        }
        if &row[2] == "strobe" {
            strobes.push((fs, row[3].parse().unwrap()));
        }
    }
    assert_eq!(values.len(), 25);
    let page: Vec<(f64, f64)> = numbers(&answer["s"])
        .iter()
        .zip(&served_v)
        .map(|(s, v)| (values[(s * 24.0).round() as usize], *v))
        .collect();
    assert!(page.len() >= 25, "{} points", page.len());
    assert_eq!(page.len(), strobes.len());
    if let Some(k) = (0..page.len()).find(|&k| page[k] != strobes[k]) {
        panic!(
            "point {k}: the page's {:?}, bifurcation's {:?}",
            page[k], strobes[k]
        );
    }
    let v = &drawn;
    // Every finite point is drawn, and the line over the map.
    let plot: Value = serde_json::from_str(
        browser
            .script("return document.getElementById('orbit-canvas').dataset.plot")
            .as_str()
            .unwrap(),
    )
    .unwrap();
    let finite = v.iter().filter(|x| x.is_finite()).count();
    assert_eq!(plot["drawn"], finite);
    // (The diagram was scrolled into view: the cells' centres now.)
    let (a, b) = (browser.centre((1, row)), browser.centre((nx - 2, row)));
    let alpha = browser.script(&format!(
        "const c = document.getElementById('overlay'), d = window.devicePixelRatio;
         const r = c.getBoundingClientRect();
         return c.getContext('2d').getImageData(Math.floor(({x} - r.left) * d), Math.floor(({y} - r.top) * d), 1, 1).data[3];",
        x = (a.0 + b.0) / 2,
        y = a.1
    ));
    assert!(
        alpha.as_u64().unwrap() > 200,
        "the line over the map: {alpha}"
    );
    if let Some(dir) = &shots {
        std::fs::create_dir_all(dir).unwrap();
        browser.screenshot(&dir.join("explore-orbit.png"));
    }

    // A drag across the middle half of the diagram: that part of the line.
    let rect = browser.script(
        "const c = document.getElementById('orbit-canvas'); const r = c.getBoundingClientRect();
         const p = JSON.parse(c.dataset.plot); return [r.left + p.left, r.top + p.top, p.width, p.height, p.pad];",
    );
    let px = |i: usize| rect[i].as_f64().unwrap();
    let (left, top, width, pad) = (px(0), px(1) + px(3) / 2.0, px(2), px(4));
    // Place s along the line is drawn at this pixel.
    let at = |s: f64| (left + (s + pad) / (1.0 + 2.0 * pad) * width).round() as i64;
    let first = browser.script("return document.getElementById('orbit').dataset.drawn");
    browser.press_drag((at(0.25), top as i64), (at(0.75), top as i64));
    browser.wait(
        &format!("document.getElementById('orbit').dataset.drawn !== {first}"),
        120,
    );
    let part = browser.script("return window.slidemap.line.data");
    let span = end(to, 0) - end(from, 0);
    for (at, place) in [("from", 0.25), ("to", 0.75)] {
        let got = end(&part[at], 0);
        let want = end(from, 0) + place * span;
        assert!(
            (got - want).abs() < 2.0 / width * span,
            "{at} {got}, {want}"
        );
        assert_eq!(end(&part[at], 1), f0);
    }
    assert_eq!(
        browser.script("return document.getElementById('orbit-whole').disabled"),
        false
    );
    browser.script("document.getElementById('orbit-whole').click()");
    browser.wait(
        &format!("document.getElementById('orbit').dataset.drawn === {first}"),
        120,
    );
    assert_eq!(
        browser.script("return window.slidemap.line.data.from"),
        *from
    );

    // A fixed parameter's slider: f₁ moved to a value on the slider's scale.
    let f1 = fixed(&served.json("/api/map", "id=0"), "f1");
    assert_eq!(f1["value"].as_f64(), Some(slidemap::Params::default().f1));
    let moved = 0.6 * f1["hi"].as_f64().unwrap();
    browser.script(&format!(
        "window.scrollTo(0, 0);
         const s = document.querySelector('#fixed input[type=range][data-name=f1]');
         s.value = '{moved}'; s.dispatchEvent(new Event('input')); s.dispatchEvent(new Event('change'));"
    ));
    browser.wait("document.body.dataset.drawn === '1:duty'", 300);
    let resweep = served.json("/api/map", "id=1");
    let now = fixed(&resweep, "f1")["value"].as_f64().unwrap();
    let shown: f64 = browser
        .script("return document.querySelector('#fixed input[type=number][data-name=f1]').value")
        .as_str()
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(now, shown);
    assert!(
        (now - moved).abs() <= 1e-3 * f1["hi"].as_f64().unwrap(),
        "{now}"
    );
    assert_eq!(resweep["x"], served.json("/api/map", "id=0")["x"]);
    let command = resweep["command"].as_str().unwrap();
    assert!(command.contains(&format!("--set f1={now}")), "{command}");
    let crumb = browser.script("return document.querySelector('#crumbs button.here').textContent");
    assert!(
        crumb.as_str().unwrap().contains(&format!("f₁ = {now}")),
        "{crumb}"
    );
    is_its_command(&served, 1, command, &tmp.path().join("resweep"));
    // The horizon and the start, changed in their boxes: the map again,
    // as `slidemap sweep` computes it at the command the page shows.
    browser.script(
        "document.getElementById('transient').value = '10';
         document.getElementById('window').value = '5';
         document.getElementById('x0').value = '0.5, 1, 0';
         document.getElementById('again').click();",
    );
    browser.wait("document.body.dataset.drawn === '2:duty'", 300);
    let again = served.json("/api/map", "id=2");
    assert_eq!(again["times"], json!({"transient": 10.0, "window": 5.0}));
    assert_eq!(again["x0"], json!([0.5, 1.0, 0.0]));
    let command = again["command"].as_str().unwrap();
    assert!(
        command.contains("--transient 10 --window 5") && command.contains("--x0 0.5,1,0"),
        "{command}"
    );
    is_its_command(&served, 2, command, &tmp.path().join("again"));
    let crumb = browser.script("return document.querySelector('#crumbs button.here').textContent");
    assert!(
        crumb
            .as_str()
            .unwrap()
            .ends_with("transient 10, window 5, x(0) = 0.5,1,0"),
        "{crumb}"
    );
    let errors = browser.errors();
    assert!(errors.is_empty(), "console errors: {errors:?}");
    // A value the model refuses is said in words, and no map is made
    // (the refusal is the console's one error).
    browser.script(
        "const b = document.querySelector('#fixed input[type=number][data-name=omega]');
         b.value = '-1'; b.dispatchEvent(new Event('change'));",
    );
    let status = browser.wait(
        "document.getElementById('status').textContent.includes('omega')",
        60,
    );
    assert_eq!(status, true);
    assert_eq!(served.json("/api/status", "")["maps"], 3);
    if let Some(dir) = &shots {
        browser.screenshot(&dir.join("explore-slider.png"));
    }
    let errors = browser.errors();
    assert!(
        errors.len() == 1 && errors[0]["message"].as_str().unwrap().contains("400"),
        "console errors: {errors:?}"
    );
}
