//! A map on a local web page (`slidemap explore`): the map of any
//! observable in the figures' colours, every cell's parameters and values
//! on hover, a reference trace of a cell on click, and a zoom (a sweep of
//! the dragged rectangle) with its progress streamed, cancellable. The
//! page calls the library's studies and holds every map in memory, so it
//! writes nothing but its exports, which the browser downloads.
//!
//! Safe by default: the server listens on 127.0.0.1, every request must
//! carry the random token printed in its URL (else 403, before any body
//! is read), no client can hold what another needs ([`http`]'s limits),
//! it serves no file outside its map folder, a bad request gets a 4xx
//! with a message, one zoom runs at a time, and the maps it holds stay
//! within a memory budget that counts what they really take.

mod http;
mod maps;
mod model;
mod runs;

use crate::core::progress::Progress;
use crate::error::{Error, Result};
use crate::io::disk;
use crate::io::style::{FigureFormat, FigureStyle};
use crate::study::model::ModelMapConfig;
use crate::study::sweep::{compute, open as open_map, SweepConfig};
use http::{Connections, Gate, Request, Response};
use maps::{Browsed, Held};
use runs::Runs;
use serde_json::{json, Value};
use std::net::{IpAddr, Ipv4Addr, SocketAddr, TcpListener};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// The page: its HTML, with its style and script put in when served.
const PAGE: &str = include_str!("page/index.html");
const STYLE: &str = include_str!("page/explore.css");
const SCRIPT: &str = include_str!("page/explore.js");

/// The ports tried in turn when none is asked for.
const PORTS: std::ops::RangeInclusive<u16> = 8750..=8759;

/// The most maps a server holds (the first, and the latest zooms): past
/// it, or past the memory budget, the oldest zooms are let go (the latest
/// is always held).
const MAX_MAPS: usize = 64;

/// The largest file of the map folder the page serves (its figures and
/// run.json are far smaller).
const MAX_FILE: u64 = 64 << 20;

/// The memory budget of a server's maps when none is asked for: 4 GiB,
/// or half of what the machine has available if that is less.
pub const DEFAULT_MEMORY: u64 = 4 << 30;

/// The most cells a side of a zoom that the page draws.
pub const MAX_ZOOM_SIDE: usize = 4096;

/// What `slidemap explore` is asked to do.
#[derive(Debug, Clone)]
pub struct ExploreConfig {
    /// A map folder written by `sweep` (a model file's included) or
    /// `merge`; without one, `model` or `sweep` is computed first.
    pub dir: Option<PathBuf>,
    /// The map computed without `dir` (by default the paper's).
    pub sweep: SweepConfig,
    /// A model file's map, computed without `dir` in place of `sweep`.
    pub model: Option<ModelMapConfig>,
    /// A `boundary` result (its folder or its boundary.csv) whose points
    /// are drawn over the maps.
    pub boundary: Option<PathBuf>,
    /// The address to listen on.
    pub host: IpAddr,
    /// The port; none tries 8750 to 8759, 0 takes any free one.
    pub port: Option<u16>,
    /// The exported figures' width.
    pub figures: FigureStyle,
    /// The bytes the maps the page holds may take, zooms and what their
    /// answers are built in together; none: [`DEFAULT_MEMORY`].
    pub memory: Option<u64>,
}

impl Default for ExploreConfig {
    fn default() -> Self {
        Self {
            dir: None,
            model: None,
            sweep: SweepConfig::default(),
            boundary: None,
            host: IpAddr::V4(Ipv4Addr::LOCALHOST),
            port: None,
            figures: FigureStyle::default(),
            memory: None,
        }
    }
}

/// A served page.
pub struct Explorer {
    listener: TcpListener,
    connections: Connections,
    state: Arc<State>,
    url: String,
}

/// What every request of a server shares.
struct State {
    token: String,
    /// The map folder, held open: its files are opened beneath it.
    folder: Option<std::fs::File>,
    /// Map `id` is entry `id` (none once it has been let go).
    maps: Mutex<Vec<Option<Arc<dyn Browsed>>>>,
    boundary: Vec<(f64, f64)>,
    runs: Runs,
    /// Traces run one after another, and so do Parquet exports.
    traces: Mutex<()>,
    exports: Mutex<()>,
    figures: FigureStyle,
    /// The bytes the maps may take (see [`State::room`]).
    memory: u64,
    /// The requests answered at once ([`Explorer::serve`]'s workers).
    workers: std::sync::atomic::AtomicUsize,
}

impl Explorer {
    /// Opens the map (or computes it, `progress` watching), reads the
    /// boundary points, and listens.
    pub fn open(config: &ExploreConfig, progress: &dyn Progress) -> Result<Self> {
        let (held, folder): (Arc<dyn Browsed>, _) = match &config.dir {
            Some(dir) => {
                let folder = std::fs::File::open(dir).map_err(|e| {
                    Error::Conflict(format!("the folder {} cannot be read: {e}", dir.display()))
                })?;
                let record = crate::io::output::RunRecord::read(dir).ok().flatten();
                let held: Arc<dyn Browsed> = match record.map(|r| r.command) {
                    Some(c) if c.kind() == crate::io::output::Command::ModelSweep => Arc::new(
                        model::ModelHeld::new(crate::study::model_map::open(dir)?, None),
                    ),
                    _ => {
                        let (map, table) = open_map(dir)?;
                        Arc::new(Held::new(map, table, None))
                    }
                };
                (held, Some(folder))
            }
            None => match &config.model {
                Some(model) => {
                    let computed = crate::study::model_map::compute(model, progress)?;
                    (
                        Arc::new(model::ModelHeld::new(computed, None)) as Arc<dyn Browsed>,
                        None,
                    )
                }
                None => {
                    let computed = compute(&config.sweep, progress)?;
                    (
                        Arc::new(Held::new(computed.config, computed.table, None))
                            as Arc<dyn Browsed>,
                        None,
                    )
                }
            },
        };
        let (x, y) = held.axes();
        let boundary = match &config.boundary {
            Some(path) => read_boundary(path, (&x.name, &y.name))?,
            None => Vec::new(),
        };
        let memory = match config.memory {
            Some(bytes) => bytes,
            None => crate::core::size::available_memory()
                .map_or(DEFAULT_MEMORY, |a| DEFAULT_MEMORY.min(a / 2)),
        };
        let listener = listen(config.host, config.port)?;
        let token = token()?;
        let addr = listener
            .local_addr()
            .map_err(|e| Error::Conflict(format!("the server has no address: {e}")))?;
        let url = format!("http://{addr}/?token={token}");
        Ok(Self {
            listener,
            connections: Connections::default(),
            state: Arc::new(State {
                token,
                folder,
                maps: Mutex::new(vec![Some(held)]),
                boundary,
                runs: Runs::default(),
                traces: Mutex::new(()),
                exports: Mutex::new(()),
                figures: config.figures,
                memory,
                workers: std::sync::atomic::AtomicUsize::new(2),
            }),
            url,
        })
    }

    /// The page's address, with its token.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// What a front end warns of when the page listens beyond this
    /// machine (not on a loopback address); none when it does not.
    pub fn exposure(&self) -> Option<String> {
        let ip = self.listener.local_addr().ok()?.ip();
        (!ip.is_loopback()).then(|| {
            format!(
                "listening on {ip}: any machine that can reach it and knows the token can drive it"
            )
        })
    }

    /// Answers requests until `stop` is set: each connection is read on
    /// a thread of its own under [`http`]'s limits, and at most `workers`
    /// requests are answered at once (a progress stream, which mostly
    /// waits, takes no worker).
    pub fn serve(&self, workers: usize, stop: &AtomicBool) {
        let workers = workers.max(2);
        self.state.workers.store(workers, Ordering::Relaxed);
        let gate = Gate::new(workers);
        std::thread::scope(|scope| {
            while !stop.load(Ordering::Relaxed) {
                if !http::ready(&self.listener, Duration::from_millis(100)) {
                    continue;
                }
                let Ok((stream, _)) = self.listener.accept() else {
                    continue;
                };
                let _ = stream.set_nonblocking(false);
                let Some(place) = self.connections.admit(&stream) else {
                    // Every open connection has shown the token.
                    http::busy(stream);
                    continue;
                };
                let (state, gate) = (&self.state, &gate);
                let _ = std::thread::Builder::new()
                    .name("explore connection".into())
                    .spawn_scoped(scope, move || {
                        let trusted = |target: &str| state.token_in(&split_url(target).1);
                        if let Some(request) = http::read(stream, &place, trusted) {
                            // A panic loses its request, never the server.
                            let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                                answer(state, gate, request)
                            }));
                        }
                        drop(place);
                    });
            }
            self.connections.close_all();
        });
    }
}

/// Listens on `host` at `port`, or the first free of [`PORTS`].
fn listen(host: IpAddr, port: Option<u16>) -> Result<TcpListener> {
    let ports: Vec<u16> = match port {
        Some(p) => vec![p],
        None => PORTS.collect(),
    };
    let mut last = String::new();
    for p in &ports {
        match TcpListener::bind(SocketAddr::new(host, *p)) {
            Ok(listener) => {
                listener.set_nonblocking(true).map_err(|e| {
                    Error::Conflict(format!("cannot listen on {host} at port {p}: {e}"))
                })?;
                return Ok(listener);
            }
            Err(e) => last = e.to_string(),
        }
    }
    let tried = match port {
        Some(p) => format!("port {p}"),
        None => format!(
            "ports {} to {} (ask for another with `port`, or 0 for any free one)",
            PORTS.start(),
            PORTS.end()
        ),
    };
    Err(Error::Conflict(format!(
        "cannot listen on {host} at {tried}: {last}"
    )))
}

/// 128 random bits as hex, from the operating system.
fn token() -> Result<String> {
    let mut bytes = [0u8; 16];
    getrandom::fill(&mut bytes)
        .map_err(|e| Error::Conflict(format!("no random token could be made: {e}")))?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// A library message as the page shows it: settings named plainly.
pub(crate) fn plain(message: &str) -> String {
    crate::error::respell(message, |name| Some(format!("'{name}'")))
}

/// The boundary points of a `boundary` result over a map: its
/// boundary.csv's columns named after the map's two axes.
fn read_boundary(path: &Path, (x, y): (&str, &str)) -> Result<Vec<(f64, f64)>> {
    let file = if path.is_dir() {
        path.join("boundary.csv")
    } else {
        path.to_path_buf()
    };
    let bad = |why: String| Error::Conflict(format!("boundary {}: {why}", file.display()));
    let mut reader = csv::Reader::from_path(&file).map_err(|e| bad(e.to_string()))?;
    let headers = reader.headers().map_err(|e| bad(e.to_string()))?.clone();
    let column = |name: &str| {
        headers.iter().position(|h| h == name).ok_or_else(|| {
            bad(format!(
                "it has no column '{name}' (its columns: {}); the map sweeps {x} and {y}",
                headers.iter().collect::<Vec<_>>().join(", ")
            ))
        })
    };
    let (cx, cy) = (column(x)?, column(y)?);
    let mut points = Vec::new();
    for (line, row) in reader.records().enumerate() {
        let row = row.map_err(|e| bad(e.to_string()))?;
        let number = |c: usize| {
            row.get(c)
                .and_then(|v| v.parse::<f64>().ok())
                .filter(|v| v.is_finite())
                .ok_or_else(|| bad(format!("row {} has no number in column {c}", line + 1)))
        };
        points.push((number(cx)?, number(cy)?));
    }
    Ok(points)
}

/// What a page's memory holds, in bytes, against its budget.
#[derive(Debug, Clone, Copy, serde::Serialize)]
struct Memory {
    budget: u64,
    /// The maps held.
    held: u64,
    /// The zoom under way, at its peak.
    running: u64,
    /// What answers being built at once may take.
    answers: u64,
}

/// What a request gets back.
enum Reply {
    Json(Value),
    Html(String),
    File {
        bytes: Vec<u8>,
        kind: &'static str,
        /// The name a download is saved under; none for a file shown.
        download: Option<String>,
    },
}

/// A refused request: its status and the message it gets.
struct Refusal(u16, String);

impl From<Error> for Refusal {
    fn from(e: Error) -> Self {
        Refusal(400, plain(&e.to_string()))
    }
}

fn refuse<T>(status: u16, message: impl Into<String>) -> std::result::Result<T, Refusal> {
    Err(Refusal(status, message.into()))
}

/// Answers one request whose token was checked (the progress stream
/// takes the connection itself); at most `gate`'s workers at once.
fn answer(state: &Arc<State>, gate: &Gate, request: Request) {
    let (path, query) = split_url(&request.target);
    if request.method == "GET" && path == "/api/progress" {
        match number(&query, "run").map(|id| state.runs.get(id)) {
            Ok(Some(run)) => runs::stream(&run, &mut request.into_stream()),
            Ok(None) => respond(
                request,
                refuse(404, "no such zoom (only the latest is kept)"),
            ),
            Err(refusal) => respond(request, Err(refusal)),
        }
        return;
    }
    let reply = {
        // A trace waits for the one before it without holding a worker,
        // and so does a line's diagram.
        let _one = (path == "/api/trace" || path == "/api/line")
            .then(|| state.traces.lock().unwrap_or_else(|e| e.into_inner()));
        let _worker = gate.enter();
        route(state, &request.method, &path, &query)
    };
    respond(request, reply);
}

fn respond(request: Request, reply: std::result::Result<Reply, Refusal>) {
    let response = match reply {
        Ok(Reply::Json(v)) => Response::new(200, "application/json", v.to_string()),
        Ok(Reply::Html(page)) => Response::new(200, "text/html; charset=utf-8", page).with(
            "Content-Security-Policy",
            "default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; img-src data: blob:; connect-src 'self'",
        ),
        Ok(Reply::File {
            bytes,
            kind,
            download,
        }) => {
            let mut r = Response::new(200, kind, bytes)
                .with("X-Content-Type-Options", "nosniff")
                // A file of the folder is shown, never run in the page's origin.
                .with("Content-Security-Policy", "sandbox");
            if let Some(name) = download {
                r = r.with(
                    "Content-Disposition",
                    format!("attachment; filename=\"{name}\""),
                );
            }
            r
        }
        Err(Refusal(status, message)) => Response::new(
            status,
            "application/json",
            json!({ "error": message }).to_string(),
        ),
    };
    request.respond(response.with("Cache-Control", "no-store"));
}

/// The routes of the page and its API.
fn route(
    state: &Arc<State>,
    method: &str,
    path: &str,
    q: &[(String, String)],
) -> std::result::Result<Reply, Refusal> {
    match (method, path) {
        ("GET", "/") => Ok(Reply::Html(
            PAGE.replace("/*STYLE*/", STYLE)
                .replace("/*SCRIPT*/", SCRIPT),
        )),
        ("GET", "/api/map") => {
            let id = number(q, "id")?;
            // The boundary points were located over the opened map's
            // plane on their own grid: a zoom, finer, is not drawn with
            // them (the page hides the overlay's toggle there).
            let boundary: &[(f64, f64)] = if id == 0 { &state.boundary } else { &[] };
            Ok(Reply::Json(state.map(id)?.describe(id, boundary)))
        }
        ("GET", "/api/view") => Ok(Reply::Json(
            state.map(number(q, "id")?)?.picture(text(q, "obs")?)?,
        )),
        ("GET", "/api/cell") => Ok(Reply::Json(
            state
                .map(number(q, "id")?)?
                .cell(number(q, "ix")?, number(q, "iy")?)?,
        )),
        ("GET", "/api/trace") => {
            let map = state.map(number(q, "id")?)?;
            let (ix, iy) = (number(q, "ix")?, number(q, "iy")?);
            Ok(Reply::Json(map.trace(ix, iy, &state.figures)?))
        }
        ("POST", "/api/zoom") => state.zoom(q),
        ("GET", "/api/line") => state.line(q),
        ("POST", "/api/cancel") => {
            let id = number(q, "run")?;
            match state.runs.get(id) {
                Some(run) => {
                    run.cancel();
                    Ok(Reply::Json(
                        json!({"run": id, "cancelled": run.outcome().is_none()}),
                    ))
                }
                None => refuse(404, format!("no zoom {id} (only the latest is kept)")),
            }
        }
        ("GET", "/api/status") => Ok(Reply::Json(json!({
            "running": state.runs.busy(),
            "maps": state.maps.lock().expect("not poisoned").iter().flatten().count(),
            "memory": state.memory(),
        }))),
        ("GET", "/api/export") => state.export(q),
        ("GET", p) if p.starts_with("/files/") => state.file(&p["/files/".len()..]),
        ("GET" | "POST", _) => refuse(404, format!("no such page: {path}")),
        (m, _) => refuse(405, format!("{m} is not a method this server takes")),
    }
}

impl State {
    /// Whether the query carries the token (compared in constant time).
    fn token_in(&self, q: &[(String, String)]) -> bool {
        q.iter().any(|(k, v)| {
            k == "token"
                && v.len() == self.token.len()
                && v.bytes()
                    .zip(self.token.bytes())
                    .fold(0u8, |d, (a, b)| d | (a ^ b))
                    == 0
        })
    }

    fn map(&self, id: usize) -> std::result::Result<Arc<dyn Browsed>, Refusal> {
        let maps = self.maps.lock().expect("not poisoned");
        match maps.get(id) {
            Some(Some(map)) => Ok(map.clone()),
            Some(None) => refuse(
                410,
                format!(
                    "map {id} was let go (the page keeps the latest {MAX_MAPS} zooms, within its memory budget of {:.0} MB); zoom again",
                    self.memory as f64 / 1e6
                ),
            ),
            None => refuse(
                404,
                format!(
                    "no map {id}: this page has made maps 0 to {}",
                    maps.len() - 1
                ),
            ),
        }
    }

    /// Keeps a new map, letting the oldest zooms go past [`MAX_MAPS`];
    /// its id. (Room for it was made when its zoom started.)
    fn keep(&self, map: Box<dyn Browsed>) -> usize {
        let mut maps = self.maps.lock().expect("not poisoned");
        maps.push(Some(Arc::from(map)));
        let mut held: Vec<usize> = (1..maps.len()).filter(|&k| maps[k].is_some()).collect();
        while held.len() > 1 && held.len() + 1 > MAX_MAPS {
            maps[held.remove(0)] = None;
        }
        maps.len() - 1
    }

    /// What the page's memory holds now, in bytes: its maps, the zoom
    /// under way (what it takes at its peak), and what the answers being
    /// built may take at once (a picture in every worker, one Parquet
    /// export) for the largest of them.
    fn memory(&self) -> Memory {
        let maps = self.maps.lock().expect("not poisoned");
        Memory {
            budget: self.memory,
            held: maps.iter().flatten().map(|m| m.bytes()).sum(),
            running: self.runs.bytes(),
            answers: self.answers(&maps).max(self.runs.answer_bytes()),
        }
    }

    /// What the answers about the largest of `maps` may take at once.
    fn answers(&self, maps: &[Option<Arc<dyn Browsed>>]) -> u64 {
        let workers = self.workers();
        maps.iter()
            .flatten()
            .map(|m| m.reply_bytes(workers))
            .max()
            .unwrap_or(0)
    }

    fn workers(&self) -> usize {
        self.workers.load(Ordering::Relaxed)
    }

    /// Makes room for a zoom that takes `need` bytes at its peak and
    /// whose answers take `answers`: the oldest zooms are let go until it
    /// fits the budget with the first map and the rest; refused where it
    /// cannot fit even alone.
    fn room(&self, need: u64, answers: u64) -> std::result::Result<(), Refusal> {
        let mut maps = self.maps.lock().expect("not poisoned");
        let bytes = |m: &Option<Arc<dyn Browsed>>| m.as_ref().map_or(0, |m| m.bytes());
        let first = bytes(&maps[0]);
        let answers = answers.max(self.answers(&maps));
        let fixed = first.saturating_add(answers);
        let mb = |b: u64| format!("{:.0} MB", b as f64 / 1e6);
        if fixed.saturating_add(need) > self.memory {
            return refuse(
                413,
                format!(
                    "the zoom needs {} of memory and its answers {}, and the page has {} of its {} budget left beside its first map ({}); zoom into fewer cells, or start the page with a larger --memory",
                    mb(need),
                    mb(answers),
                    mb(self.memory.saturating_sub(first)),
                    mb(self.memory),
                    mb(first)
                ),
            );
        }
        let mut held: Vec<usize> = (1..maps.len()).filter(|&k| maps[k].is_some()).collect();
        while !held.is_empty()
            && fixed + need + held.iter().map(|&k| bytes(&maps[k])).sum::<u64>() > self.memory
        {
            maps[held.remove(0)] = None;
        }
        Ok(())
    }

    /// Starts a zoom of map `id` over x0..x1 by y0..y1 at nx by ny: the
    /// map's sweep with new axes, checked as `sweep` checks it.
    fn zoom(self: &Arc<Self>, q: &[(String, String)]) -> std::result::Result<Reply, Refusal> {
        let id = number(q, "id")?;
        let map = self.map(id)?;
        // An axis as the command line's text, so a bad one is refused as
        // `sweep` refuses it.
        let axis = |a: &crate::core::grid::Axis, (lo, hi, n): (&str, &str, &str)| {
            let text = format!(
                "{}={}:{}:{}",
                a.name,
                text(q, lo)?,
                text(q, hi)?,
                text(q, n)?
            );
            // The name is the map's own; the map checks the rest.
            crate::core::grid::Axis::parse_with(&text, |_| true)
                .map_err(|e| Refusal(400, format!("the zoom's {n}: {e}")))
        };
        let (x, y) = map.axes();
        let (x, y) = (axis(x, ("x0", "x1", "nx"))?, axis(y, ("y0", "y1", "ny"))?);
        let again = maps::Again {
            set: settings(q, (&x.name, &y.name))?,
            times: horizon(q)?,
            x0: start(q)?,
        };
        // The checks and size limits of `slidemap sweep` first, then what
        // the page draws.
        let zoom = map.zoom(x, y, &again, id, self.workers())?;
        let (x, y) = (number::<usize>(q, "nx")?, number::<usize>(q, "ny")?);
        for (n, count) in [("nx", x), ("ny", y)] {
            if count > MAX_ZOOM_SIDE {
                return refuse(
                    400,
                    format!(
                        "{n} {count} is more cells a side than the page draws ({MAX_ZOOM_SIDE}); sweep it with `slidemap sweep`"
                    ),
                );
            }
        }
        let command = zoom.command.clone();
        // Refused before room is made for it, so no zoom is let go in vain.
        if let Some(why) = self.runs.refusal() {
            return refuse(409, why);
        }
        self.room(zoom.bytes.0, zoom.bytes.1)?;
        let state = self.clone();
        let run = self
            .runs
            .start(zoom.work, zoom.bytes, move |map| state.keep(map))
            .or_else(|busy| refuse(409, busy))?;
        Ok(Reply::Json(json!({"run": run.id, "command": command})))
    }

    /// The orbit diagram of map `id` along the segment from (x0, y0) to
    /// (x1, y1), in its axes' values, at `n` points, of state `var`.
    fn line(&self, q: &[(String, String)]) -> std::result::Result<Reply, Refusal> {
        let map = self.map(number(q, "id")?)?;
        let value = |name: &str| -> std::result::Result<f64, Refusal> {
            let v = text(q, name)?;
            crate::core::parse::number(v)
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| Refusal(400, format!("'{name}' is '{v}', not a finite number")))
        };
        let count: usize = number(q, "n")?;
        if !(2..=maps::MAX_LINE).contains(&count) {
            return refuse(
                400,
                format!(
                    "'n' {count} is not between 2 and {} points a line; run a longer diagram with `slidemap bifurcation`",
                    maps::MAX_LINE
                ),
            );
        }
        let line = maps::Line {
            from: [value("x0")?, value("y0")?],
            to: [value("x1")?, value("y1")?],
            count,
            var: number(q, "var")?,
        };
        Ok(Reply::Json(map.line(&line)?))
    }

    /// A download of map `id`: its figure of `obs` (`png` or `svg`), its
    /// table (`parquet`) or its command line (`command`).
    fn export(&self, q: &[(String, String)]) -> std::result::Result<Reply, Refusal> {
        let id = number(q, "id")?;
        let map = self.map(id)?;
        let format = text(q, "format")?;
        let stem = format!("slidemap-map{id}");
        let (bytes, kind, name) = match format {
            "png" | "svg" => {
                let obs = text(q, "obs")?;
                let (figure, kind) = match format {
                    "png" => (FigureFormat::Png, "image/png"),
                    _ => (FigureFormat::Svg, "image/svg+xml"),
                };
                let style = FigureStyle {
                    format: figure,
                    ..self.figures
                };
                (
                    map.figure(obs, &style)?,
                    kind,
                    format!("{stem}-{obs}.{format}"),
                )
            }
            "parquet" => {
                let _one = self.exports.lock().unwrap_or_else(|e| e.into_inner());
                // A folder of its own, made here and removed whole: nothing
                // that was there before is touched.
                let scratch = std::env::temp_dir().join(format!("slidemap-explore-{}", token()?));
                std::fs::create_dir(&scratch).map_err(|e| {
                    Refusal(500, format!("no scratch folder {}: {e}", scratch.display()))
                })?;
                let bytes = map.parquet(&scratch);
                let _ = std::fs::remove_dir_all(&scratch);
                (
                    bytes?,
                    "application/vnd.apache.parquet",
                    format!("{stem}.parquet"),
                )
            }
            "command" => (
                format!("{}\n", map.command()).into_bytes(),
                "text/plain; charset=utf-8",
                format!("{stem}.sh"),
            ),
            other => {
                return refuse(
                    400,
                    format!("format '{other}' is not one of png, svg, parquet, command"),
                )
            }
        };
        Ok(Reply::File {
            bytes,
            kind,
            download: Some(name),
        })
    }

    /// A file of the map folder (its figures, run.json), and nothing
    /// outside it: no `..`, no absolute path, and no link, each name
    /// opened beneath the folder's own handle ([`disk::open_beneath`]),
    /// what was opened checked to be a regular file of at most
    /// [`MAX_FILE`] bytes.
    fn file(&self, raw: &str) -> std::result::Result<Reply, Refusal> {
        let Some(folder) = &self.folder else {
            return refuse(404, "this page computed its map and has no folder");
        };
        let rel = decode(raw).ok_or_else(|| Refusal(400, "the path is not valid UTF-8".into()))?;
        let path = Path::new(&rel);
        let plain = path
            .components()
            .all(|c| matches!(c, std::path::Component::Normal(_)));
        if rel.is_empty() || !plain || rel.contains('\\') || rel.contains('\0') {
            return refuse(403, format!("'{rel}' is not a path inside the map folder"));
        }
        let file = disk::open_beneath(folder, path).map_err(|e| match e.raw_os_error() {
            Some(libc::ELOOP | libc::ENOTDIR) => {
                Refusal(403, format!("'{rel}' is a link, or leads through one; only the folder's own files are served"))
            }
            _ => Refusal(404, format!("no file '{rel}' in the map folder")),
        })?;
        let meta = file
            .metadata()
            .map_err(|e| Refusal(500, format!("'{rel}' could not be read: {e}")))?;
        if !meta.is_file() {
            return refuse(404, format!("'{rel}' is not a file"));
        }
        if meta.len() > MAX_FILE {
            return refuse(
                413,
                format!(
                    "'{rel}' has {} bytes, more than the page serves ({MAX_FILE})",
                    meta.len()
                ),
            );
        }
        let mut bytes = Vec::with_capacity(meta.len() as usize);
        std::io::Read::read_to_end(&mut std::io::Read::take(&file, MAX_FILE + 1), &mut bytes)
            .map_err(|e| Refusal(500, format!("'{rel}' could not be read: {e}")))?;
        if bytes.len() as u64 > MAX_FILE {
            return refuse(
                413,
                format!("'{rel}' grew past what the page serves ({MAX_FILE} bytes)"),
            );
        }
        let kind = match path.extension().and_then(|e| e.to_str()) {
            Some("png") => "image/png",
            Some("svg") => "image/svg+xml",
            Some("json") => "application/json",
            Some("csv") => "text/csv; charset=utf-8",
            Some("txt" | "md") => "text/plain; charset=utf-8",
            _ => "application/octet-stream",
        };
        Ok(Reply::File {
            bytes,
            kind,
            download: None,
        })
    }
}

/// The fixed parameters a zoom sets (each `set` of the query, as
/// `NAME=VALUE`), none of them on the map's axes `swept`.
fn settings(
    q: &[(String, String)],
    swept: (&str, &str),
) -> std::result::Result<Vec<(String, f64)>, Refusal> {
    q.iter()
        .filter(|(k, _)| k == "set")
        .map(|(_, v)| {
            let (name, value) = crate::core::parse::any_assignment(v)
                .map_err(|e| Refusal(400, format!("'set' {v}: {e}")))?;
            if name == swept.0 || name == swept.1 {
                return refuse(
                    400,
                    format!("'set' {v}: {name} is on the map's axes, which give its values"),
                );
            }
            Ok((name, value))
        })
        .collect()
}

/// A zoom's new transient and window, in time units (`transient` and
/// `window`, both or neither).
fn horizon(
    q: &[(String, String)],
) -> std::result::Result<Option<crate::study::setup::Times>, Refusal> {
    let has = |n: &str| q.iter().any(|(k, _)| k == n);
    if !has("transient") && !has("window") {
        return Ok(None);
    }
    let value = |name: &str| -> std::result::Result<f64, Refusal> {
        let v = text(q, name)?;
        crate::core::parse::number(v).map_err(|e| Refusal(400, format!("'{name}' {v}: {e}")))
    };
    Ok(Some(crate::study::setup::Times {
        transient: value("transient")?,
        window: value("window")?,
    }))
}

/// A zoom's new initial state (`start`, its values joined by commas; `x0`
/// is the zoom's first x).
fn start(q: &[(String, String)]) -> std::result::Result<Option<Vec<f64>>, Refusal> {
    let Some((_, v)) = q.iter().find(|(k, _)| k == "start") else {
        return Ok(None);
    };
    v.split(',')
        .map(|part| {
            crate::core::parse::number(part).map_err(|e| Refusal(400, format!("'start' {v}: {e}")))
        })
        .collect::<std::result::Result<Vec<f64>, Refusal>>()
        .map(Some)
}

/// A URL's path and its query's (name, value) pairs, decoded.
fn split_url(url: &str) -> (String, Vec<(String, String)>) {
    let (path, query) = url.split_once('?').unwrap_or((url, ""));
    let pairs = query
        .split('&')
        .filter(|p| !p.is_empty())
        .map(|p| {
            let (k, v) = p.split_once('=').unwrap_or((p, ""));
            let d = |s: &str| decode(&s.replace('+', " ")).unwrap_or_default();
            (d(k), d(v))
        })
        .collect();
    (path.to_string(), pairs)
}

/// Percent-decoding; none where the bytes are not UTF-8.
fn decode(text: &str) -> Option<String> {
    let b = text.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = |c: u8| (c as char).to_digit(16);
        match (
            b[i],
            b.get(i + 1).and_then(|&c| hex(c)),
            b.get(i + 2).and_then(|&c| hex(c)),
        ) {
            (b'%', Some(h), Some(l)) => {
                out.push((h * 16 + l) as u8);
                i += 3;
            }
            (c, _, _) => {
                out.push(c);
                i += 1;
            }
        }
    }
    String::from_utf8(out).ok()
}

fn text<'a>(q: &'a [(String, String)], name: &str) -> std::result::Result<&'a str, Refusal> {
    q.iter()
        .find(|(k, _)| k == name)
        .map(|(_, v)| v.as_str())
        .ok_or_else(|| Refusal(400, format!("the request has no '{name}'")))
}

fn number<T: std::str::FromStr>(
    q: &[(String, String)],
    name: &str,
) -> std::result::Result<T, Refusal> {
    let v = text(q, name)?;
    v.parse()
        .map_err(|_| Refusal(400, format!("'{name}' is '{v}', not a whole number ≥ 0")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_are_split_and_decoded() {
        let (path, q) = split_url("/files/a%20b.png?token=ab&x=1%2B2&y=a+b&flag");
        assert_eq!(path, "/files/a%20b.png");
        assert_eq!(
            q,
            [
                ("token".into(), "ab".into()),
                ("x".into(), "1+2".into()),
                ("y".into(), "a b".into()),
                ("flag".into(), String::new())
            ]
        );
        assert_eq!(decode("%2e%2E/x").as_deref(), Some("../x"));
        assert_eq!(decode("%zz%4").as_deref(), Some("%zz%4"));
        assert_eq!(decode("%ff"), None);
    }

    #[test]
    fn a_token_is_128_random_bits_in_hex() {
        let (a, b) = (token().unwrap(), token().unwrap());
        assert_eq!(a.len(), 32);
        assert!(a.bytes().all(|c| c.is_ascii_hexdigit()));
        assert_ne!(a, b);
    }
}
