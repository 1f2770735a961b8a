//! `slidemap explore`'s server against any client on 127.0.0.1, as a
//! shared login node's other users could be: bodies it must not read,
//! clients that never finish, a file swapped for a link while it is
//! served, and fifty clients at once (slow, malformed and good) while a
//! zoom runs, with the server's memory held to the budget it reports.

use crate::common;
use crate::explore::{http, Served};
use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A map of `n` by `n` cells, quick to compute: a window of one forcing
/// period (2π/10, as its shortest decimal) after a short transient.
fn one_period_map(dir: &Path, n: usize) -> PathBuf {
    let out = dir.join("map");
    common::slidemap()
        .args([
            "sweep",
            "--x",
            &format!("fs=0:3:{n}"),
            "--y",
            &format!("f0=2:5:{n}"),
        ])
        .args(["--transient", "6", "--window", "0.6283185307179586"])
        .args(["--backend", "cpu", "--out"])
        .arg(&out)
        .assert()
        .success();
    out
}

/// `bytes` sent on a connection of their own, then the answer up to the
/// close (at most 10 s): its status line and body, as text.
fn raw(base: &str, bytes: &[u8]) -> String {
    let mut s = TcpStream::connect(base.trim_start_matches("http://")).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let _ = s.write_all(bytes);
    let mut answer = Vec::new();
    let _ = s.read_to_end(&mut answer);
    String::from_utf8_lossy(&answer).into_owned()
}

/// The status of an answer `raw` gave (0 if none came).
fn status(answer: &str) -> u16 {
    answer.get(9..12).and_then(|c| c.parse().ok()).unwrap_or(0)
}

/// A process's resident memory now and at its peak, in bytes.
fn memory(pid: u32) -> (u64, u64) {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let kib = |key: &str| -> u64 {
        let line = text.lines().find(|l| l.starts_with(key)).unwrap();
        line.split_whitespace()
            .nth(1)
            .unwrap()
            .parse::<u64>()
            .unwrap()
            * 1024
    };
    (kib("VmRSS:"), kib("VmHWM:"))
}

#[test]
fn a_request_without_the_token_never_reaches_its_body() {
    let dir = tempfile::tempdir().unwrap();
    let map = one_period_map(dir.path(), 8);
    let served = Served::start(&map, &["--memory".as_ref(), "64M".as_ref()]);
    let t = &served.token;
    for length in ["100000000000", "1000000000000000000"] {
        // Without the token: 403, before a byte of the body is awaited.
        let head = format!("POST /api/zoom HTTP/1.1\r\nContent-Length: {length}\r\n\r\n");
        let answer = raw(&served.base, head.as_bytes());
        assert_eq!(status(&answer), 403, "{answer}");
        // With it: 413, before anything is allocated for it.
        let head = format!("POST /api/zoom?token={t} HTTP/1.1\r\nContent-Length: {length}\r\n\r\n");
        let answer = raw(&served.base, head.as_bytes());
        assert_eq!(status(&answer), 413, "{answer}");
        assert!(answer.contains(&format!("{length} bytes")), "{answer}");
    }
    // 50 MB of a body announced and sent: refused at its head.
    let mut big = format!("POST /api/zoom?token={t} HTTP/1.1\r\nContent-Length: 50000000\r\n\r\n")
        .into_bytes();
    big.resize(big.len() + (4 << 20), b'x');
    assert_eq!(status(&raw(&served.base, &big)), 413);
    let chunked =
        format!("POST /api/cancel?token={t} HTTP/1.1\r\nTransfer-Encoding: chunked\r\n\r\n");
    assert_eq!(status(&raw(&served.base, chunked.as_bytes())), 501);
    for junk in [
        &b"\r\n\r\n"[..],
        b"GET\r\n\r\n",
        b"GET / HTTP/9.9\r\n\r\n",
        b"GET nopath HTTP/1.1\r\n\r\n",
        b"\xff\xfe HTTP/1.1\r\n\r\n",
    ] {
        let answer = raw(&served.base, junk);
        assert!(
            [400, 403, 505].contains(&status(&answer)),
            "{junk:?}: {answer}"
        );
    }
    let long = format!(
        "GET /?token={t} HTTP/1.1\r\nX: {}\r\n\r\n",
        "y".repeat(20_000)
    );
    assert_eq!(status(&raw(&served.base, long.as_bytes())), 431);
    // A zoom whose map the budget cannot hold is refused, naming it.
    let (code, body) = served.get_post("/api/zoom", "id=0&x0=0&x1=3&nx=1024&y0=2&y1=5&ny=1024");
    assert_eq!(code, 413, "{body}");
    assert!(
        body.contains("--memory") && body.contains("67 MB"),
        "{body}"
    );
    // The server is still there, and none the bigger for it.
    let status_now = served.json("/api/status", "");
    assert_eq!(status_now["maps"], 1);
    let (rss, _) = memory(served.child.id());
    assert!(rss < 400 << 20, "the server holds {rss} bytes");
}

#[test]
fn idle_clients_hold_nothing_that_another_request_needs() {
    let dir = tempfile::tempdir().unwrap();
    let map = one_period_map(dir.path(), 8);
    let served = Served::start(&map, &[]);
    let host = served.base.trim_start_matches("http://").to_string();
    // More than the server's connections (256) and workers (8): heads
    // that never end, and heads with the token whose body never comes.
    let mut idle = Vec::new();
    for k in 0..300 {
        let mut s = TcpStream::connect(&host).unwrap();
        let _ = s.write_all(format!("POST /api/zoom HTTP/1.1\r\nX-{k}: 1\r\n").as_bytes());
        idle.push(s);
    }
    for _ in 0..20 {
        let mut s = TcpStream::connect(&host).unwrap();
        let head = format!(
            "POST /api/cancel?token={} HTTP/1.1\r\nContent-Length: 10\r\n\r\n",
            served.token
        );
        s.write_all(head.as_bytes()).unwrap();
        idle.push(s);
    }
    for _ in 0..20 {
        let started = Instant::now();
        let (code, body) = served.get("/api/map", "id=0");
        assert_eq!(code, 200, "{body}");
        assert!(
            started.elapsed() < Duration::from_secs(1),
            "{:?}",
            started.elapsed()
        );
    }
    // An unfinished head is answered 408 and closed in time (or was
    // closed for a newer connection).
    let mut last = idle.remove(299);
    last.set_read_timeout(Some(Duration::from_secs(8))).unwrap();
    let mut answer = Vec::new();
    let started = Instant::now();
    let _ = last.read_to_end(&mut answer);
    assert!(started.elapsed() < Duration::from_secs(8));
    let answer = String::from_utf8_lossy(&answer);
    assert!(answer.is_empty() || status(&answer) == 408, "{answer}");
}

#[test]
fn a_file_swapped_for_a_link_is_never_served() {
    let dir = tempfile::tempdir().unwrap();
    let map = one_period_map(dir.path(), 4);
    let outside = dir.path().join("secret.txt");
    std::fs::write(&outside, "SECRET outside the map folder").unwrap();
    std::fs::write(map.join("swap.txt"), "inside").unwrap();
    let served = Served::start(&map, &[]);
    let stop = Arc::new(AtomicBool::new(false));
    let swapper = {
        let (map, stop) = (map.clone(), stop.clone());
        std::thread::spawn(move || {
            let (link, file) = (map.join(".link"), map.join(".file"));
            let mut swaps = 0u64;
            while !stop.load(Ordering::Relaxed) {
                let _ = std::fs::remove_file(&link);
                std::os::unix::fs::symlink(&outside, &link).unwrap();
                std::fs::rename(&link, map.join("swap.txt")).unwrap();
                std::fs::write(&file, "inside").unwrap();
                std::fs::rename(&file, map.join("swap.txt")).unwrap();
                swaps += 1;
            }
            swaps
        })
    };
    let (mut inside, mut refused) = (0, 0);
    let started = Instant::now();
    while started.elapsed() < Duration::from_secs(3) {
        let (code, body) = served.get("/files/swap.txt", "");
        assert!(!body.contains("SECRET"), "served the outside file: {body}");
        match code {
            200 => inside += 1,
            _ => refused += 1,
        }
    }
    stop.store(true, Ordering::Relaxed);
    let swaps = swapper.join().unwrap();
    assert!(
        swaps > 100 && inside > 10 && refused > 0,
        "{swaps} swaps, {inside} served, {refused} refused"
    );
    // A link to a file inside is refused as well: links are not followed.
    std::os::unix::fs::symlink(map.join("run.json"), map.join("alias.json")).unwrap();
    assert_eq!(served.get("/files/alias.json", "").0, 403);
}

#[test]
fn under_load_the_good_are_answered_within_a_second_and_memory_keeps_to_its_budget() {
    let dir = tempfile::tempdir().unwrap();
    let map = one_period_map(dir.path(), 16);
    let served = Arc::new(Served::start(&map, &["--memory".as_ref(), "3G".as_ref()]));
    let pid = served.child.id();
    let before = served.json("/api/status", "")["memory"].clone();
    let (rss_before, _) = memory(pid);
    // A map of one forcing period is zoomed and its cells traced.
    let (code, body) = served.get_post("/api/zoom", "id=0&x0=0&x1=3&nx=640&y0=2&y1=5&ny=640");
    assert_eq!(code, 200, "{body}");
    let (code, body) = served.get("/api/trace", "id=0&ix=3&iy=4");
    assert_eq!(code, 200, "{body}");
    let stop = Arc::new(AtomicBool::new(false));
    let worst = Arc::new(Mutex::new((Duration::ZERO, 0usize)));
    let host = served.base.trim_start_matches("http://").to_string();
    let mut clients = Vec::new();
    for k in 0..50 {
        let (stop, worst, served, host) =
            (stop.clone(), worst.clone(), served.clone(), host.clone());
        clients.push(std::thread::spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                match k % 3 {
                    // Slow: a head a byte every 100 ms, without the token.
                    0 => {
                        let Ok(mut s) = TcpStream::connect(&host) else {
                            continue;
                        };
                        for b in b"GET /api/status HTTP/1.1\r\nHost: x\r\n" {
                            if stop.load(Ordering::Relaxed) || s.write_all(&[*b]).is_err() {
                                break;
                            }
                            std::thread::sleep(Duration::from_millis(100));
                        }
                    }
                    // Malformed, in turn.
                    1 => {
                        let junk: &[&[u8]] = &[
                            b"POST /api/zoom HTTP/1.1\r\nContent-Length: 100000000000\r\n\r\n",
                            b"\x00\x01\x02\r\n\r\n",
                            b"GET /files/../../etc/passwd HTTP/1.1\r\n\r\n",
                            b"GET / HTTP/1.1\r\nContent-Length: -1\r\n\r\n",
                        ];
                        let Ok(mut s) = TcpStream::connect(&host) else {
                            continue;
                        };
                        let _ = s.write_all(junk[k % junk.len()]);
                        let _ = s.set_read_timeout(Some(Duration::from_secs(5)));
                        let _ = s.read_to_end(&mut Vec::new());
                    }
                    // Good, with the token.
                    _ => {
                        let (path, query) = [
                            ("/api/status", ""),
                            ("/api/view", "id=0&obs=duty"),
                            ("/api/cell", "id=0&ix=1&iy=2"),
                        ][k % 3];
                        let started = Instant::now();
                        let (code, body) = http("GET", &served.url(path, query), "").unwrap();
                        let took = started.elapsed();
                        assert_eq!(code, 200, "{path}: {}", String::from_utf8_lossy(&body));
                        let mut w = worst.lock().unwrap();
                        *w = (w.0.max(took), w.1 + 1);
                    }
                }
            }
        }));
    }
    // The zoom runs under the load; its memory is watched as it goes.
    let started = Instant::now();
    let mut accounted = 0u64;
    let zoomed = loop {
        let s = served.json("/api/status", "");
        let m = &s["memory"];
        let sum = ["held", "running", "answers"]
            .iter()
            .map(|k| m[k].as_u64().unwrap())
            .sum();
        accounted = accounted.max(sum);
        if s["running"].is_null() {
            break s["maps"].as_u64().unwrap();
        }
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "the zoom did not end"
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    assert_eq!(zoomed, 2, "the zoom was not kept");
    // Its picture and a Parquet export, the largest answers, once each.
    let (code, _) = served.get("/api/view", "id=1&obs=duty");
    assert_eq!(code, 200);
    let (code, _) = served.get("/api/export", "id=1&format=parquet");
    assert_eq!(code, 200);
    std::thread::sleep(Duration::from_secs(1));
    stop.store(true, Ordering::Relaxed);
    for c in clients {
        c.join().unwrap();
    }
    let (worst, good) = *worst.lock().unwrap();
    assert!(good > 50, "only {good} good answers");
    assert!(
        worst < Duration::from_secs(1),
        "a good request waited {worst:?}"
    );
    // What the process grew by, at its peak, is within what the server
    // counted (beyond what it held at the start), with 96 MB for the
    // threads and the allocator's slack.
    let (_, peak) = memory(pid);
    let held_before = before["held"].as_u64().unwrap();
    let grown = peak.saturating_sub(rss_before);
    let counted = accounted - held_before;
    eprintln!(
        "server: grew {} MB at its peak, counted {} MB",
        grown >> 20,
        counted >> 20
    );
    assert!(
        grown <= counted + (96 << 20),
        "grew {grown} bytes, counted {counted}"
    );
}

impl Served {
    /// POST `path` with the token: the status and the body.
    pub(crate) fn get_post(&self, path: &str, query: &str) -> (u16, String) {
        let (status, body) = http("POST", &self.url(path, query), "").unwrap();
        (status, String::from_utf8_lossy(&body).into_owned())
    }
}
