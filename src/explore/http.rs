//! The explore server's HTTP/1.1, on std's sockets and bounded in every
//! way a client could stretch it: each connection is read on a thread of
//! its own, with a deadline and a size limit for its head and for its
//! body; the token is checked on the request line, before any body is
//! read; a body past [`MAX_BODY`] is refused with 413 before a byte of it
//! is held; and past [`MAX_CONNECTIONS`] the oldest connection that has
//! not shown the token is dropped for the new one. One request a
//! connection (`Connection: close`), so no idle client keeps a thread.

use std::io::{Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// The most bytes of a request's line and headers.
pub(crate) const MAX_HEAD: usize = 16 << 10;
/// The most bytes of a request's body (the page sends none).
pub(crate) const MAX_BODY: u64 = 64 << 10;
/// How long a client has to send its head, and then its body.
pub(crate) const HEAD_TIME: Duration = Duration::from_secs(5);
pub(crate) const BODY_TIME: Duration = Duration::from_secs(10);
/// How long one write may wait for a client that does not read.
pub(crate) const WRITE_TIME: Duration = Duration::from_secs(20);
/// The most connections open at once.
pub(crate) const MAX_CONNECTIONS: usize = 256;

/// A request whose head was read in full and whose token was shown; its
/// body (if any, at most [`MAX_BODY`]) was read and dropped.
pub(crate) struct Request {
    pub method: String,
    /// The request target as sent: the path and the query.
    pub target: String,
    stream: TcpStream,
}

/// A reply: status, headers and body, sent with its length.
pub(crate) struct Response {
    pub status: u16,
    pub headers: Vec<(&'static str, String)>,
    pub body: Vec<u8>,
}

impl Response {
    pub(crate) fn new(status: u16, kind: &str, body: impl Into<Vec<u8>>) -> Self {
        Self {
            status,
            headers: vec![("Content-Type", kind.to_string())],
            body: body.into(),
        }
    }

    pub(crate) fn with(mut self, name: &'static str, value: impl Into<String>) -> Self {
        self.headers.push((name, value.into()));
        self
    }

    fn send(&self, out: &mut impl Write) -> std::io::Result<()> {
        let mut head = format!("HTTP/1.1 {} {}\r\n", self.status, reason(self.status));
        for (name, value) in &self.headers {
            head.push_str(&format!("{name}: {value}\r\n"));
        }
        head.push_str(&format!(
            "Content-Length: {}\r\nConnection: close\r\n\r\n",
            self.body.len()
        ));
        out.write_all(head.as_bytes())?;
        out.write_all(&self.body)?;
        out.flush()
    }
}

impl Request {
    /// Sends `response` and closes the connection.
    pub(crate) fn respond(mut self, response: Response) {
        let _ = response.send(&mut self.stream);
        let _ = self.stream.shutdown(Shutdown::Write);
    }

    /// The connection, to stream an answer of its own (the progress of a zoom).
    pub(crate) fn into_stream(self) -> TcpStream {
        self.stream
    }
}

fn reason(status: u16) -> &'static str {
    match status {
        200 => "OK",
        400 => "Bad Request",
        403 => "Forbidden",
        404 => "Not Found",
        405 => "Method Not Allowed",
        408 => "Request Timeout",
        409 => "Conflict",
        410 => "Gone",
        411 => "Length Required",
        413 => "Content Too Large",
        431 => "Request Header Fields Too Large",
        500 => "Internal Server Error",
        501 => "Not Implemented",
        503 => "Service Unavailable",
        505 => "HTTP Version Not Supported",
        _ => "",
    }
}

/// The connections open now, so that a new one can take the place of
/// the oldest that has not shown the token, and so that all can be closed
/// when the server stops.
#[derive(Default)]
pub(crate) struct Connections {
    open: Mutex<Vec<Open>>,
    count: AtomicU64,
}

struct Open {
    id: u64,
    trusted: Arc<AtomicBool>,
    stream: TcpStream,
}

/// A connection's place among the open ones, given back when dropped.
pub(crate) struct Place<'c> {
    connections: &'c Connections,
    id: u64,
    trusted: Arc<AtomicBool>,
}

impl Connections {
    /// A place for `stream`: past [`MAX_CONNECTIONS`] the oldest
    /// connection without the token is closed for it; none when every
    /// open one has shown the token.
    pub(crate) fn admit(&self, stream: &TcpStream) -> Option<Place<'_>> {
        let mut open = self.open.lock().unwrap_or_else(|e| e.into_inner());
        if open.len() >= MAX_CONNECTIONS {
            let oldest = open
                .iter()
                .position(|o| !o.trusted.load(Ordering::Relaxed))?;
            let _ = open.remove(oldest).stream.shutdown(Shutdown::Both);
        }
        let clone = stream.try_clone().ok()?;
        let id = self.count.fetch_add(1, Ordering::Relaxed);
        let trusted = Arc::new(AtomicBool::new(false));
        open.push(Open {
            id,
            trusted: trusted.clone(),
            stream: clone,
        });
        Some(Place {
            connections: self,
            id,
            trusted,
        })
    }

    /// Closes every open connection (the server stops).
    pub(crate) fn close_all(&self) {
        for o in self.open.lock().unwrap_or_else(|e| e.into_inner()).iter() {
            let _ = o.stream.shutdown(Shutdown::Both);
        }
    }
}

impl Drop for Place<'_> {
    fn drop(&mut self) {
        let mut open = self
            .connections
            .open
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        open.retain(|o| o.id != self.id);
    }
}

/// Reads one request from `stream` under the limits above; `trusted`
/// says whether a request target carries the token. A request refused on
/// the way (malformed, too large, too slow, without the token) is
/// answered here and gives none.
pub(crate) fn read(
    mut stream: TcpStream,
    place: &Place<'_>,
    trusted: impl Fn(&str) -> bool,
) -> Option<Request> {
    let _ = stream.set_write_timeout(Some(WRITE_TIME));
    let deadline = Instant::now() + HEAD_TIME;
    let mut head = Vec::with_capacity(1024);
    let mut buf = [0u8; 4096];
    let end = loop {
        let end = head.windows(4).position(|w| w == b"\r\n\r\n");
        if end.unwrap_or(head.len()) > MAX_HEAD {
            let why = format!("the request's head is over {MAX_HEAD} bytes");
            return refuse(stream, 431, &why);
        }
        if let Some(end) = end {
            break end;
        }
        match read_before(&mut stream, &mut buf, deadline) {
            Ok(0) => return None,
            Ok(n) => head.extend_from_slice(&buf[..n]),
            Err(Late) => {
                let why = format!(
                    "the request's head did not come within {} s",
                    HEAD_TIME.as_secs()
                );
                return refuse(stream, 408, &why);
            }
            Err(Gone) => return None,
        }
    };
    let Ok(text) = std::str::from_utf8(&head[..end]) else {
        return refuse(stream, 400, "the request's head is not UTF-8");
    };
    let mut lines = text.split("\r\n");
    let line = lines.next().unwrap_or_default();
    let mut words = line.split(' ');
    let (Some(method), Some(target), Some(version), None) =
        (words.next(), words.next(), words.next(), words.next())
    else {
        return refuse(
            stream,
            400,
            "the request line is not 'METHOD TARGET HTTP/1.1'",
        );
    };
    if !version.starts_with("HTTP/1.") {
        return refuse(stream, 505, &format!("{version} is not HTTP/1.x"));
    }
    if !target.starts_with('/') || method.is_empty() {
        return refuse(
            stream,
            400,
            "the request line is not 'METHOD /PATH HTTP/1.1'",
        );
    }
    if !trusted(target) {
        let message = "403 forbidden: this server answers only requests that carry the token of the URL `slidemap explore` printed (…/?token=…)";
        return refuse(stream, 403, message);
    }
    place.trusted.store(true, Ordering::Relaxed);
    let mut length: Option<u64> = None;
    for header in lines {
        let Some((name, value)) = header.split_once(':') else {
            return refuse(
                stream,
                400,
                &format!("the header line '{header}' has no ':'"),
            );
        };
        let value = value.trim();
        if name.eq_ignore_ascii_case("transfer-encoding") {
            return refuse(
                stream,
                501,
                "this server takes no request bodies in chunks (Transfer-Encoding)",
            );
        }
        if name.eq_ignore_ascii_case("content-length") {
            let n = match value.parse::<u64>() {
                Ok(n) if length.is_none_or(|l| l == n) => n,
                _ => {
                    return refuse(
                        stream,
                        400,
                        &format!("Content-Length '{value}' is not one whole number"),
                    )
                }
            };
            if n > MAX_BODY {
                let why = format!("a request body of {n} bytes is over this server's {MAX_BODY}");
                return refuse(stream, 413, &why);
            }
            length = Some(n);
        }
    }
    // The body (the page sends none) is read and dropped.
    let mut left = length
        .unwrap_or(0)
        .saturating_sub((head.len() - end - 4) as u64);
    let deadline = Instant::now() + BODY_TIME;
    while left > 0 {
        match read_before(&mut stream, &mut buf, deadline) {
            Ok(0) | Err(Gone) => return None,
            Ok(n) => left = left.saturating_sub(n as u64),
            Err(Late) => {
                let why = format!(
                    "the request's body did not come within {} s",
                    BODY_TIME.as_secs()
                );
                return refuse(stream, 408, &why);
            }
        }
    }
    Some(Request {
        method: method.to_string(),
        target: target.to_string(),
        stream,
    })
}

/// Why a read gave nothing.
enum Cut {
    Late,
    Gone,
}
use Cut::{Gone, Late};

/// One read, waiting at most until `deadline`.
fn read_before(stream: &mut TcpStream, buf: &mut [u8], deadline: Instant) -> Result<usize, Cut> {
    let left = deadline.saturating_duration_since(Instant::now());
    if left.is_zero() {
        return Err(Late);
    }
    stream.set_read_timeout(Some(left)).map_err(|_| Gone)?;
    match stream.read(buf) {
        Ok(n) => Ok(n),
        Err(e)
            if matches!(
                e.kind(),
                std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
            ) =>
        {
            Err(Late)
        }
        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {
            Ok(read_before(stream, buf, deadline)?)
        }
        Err(_) => Err(Gone),
    }
}

/// Answers a refused request with `status` and `message` (JSON, as every
/// refusal of the API), and closes the connection.
fn refuse(mut stream: TcpStream, status: u16, message: &str) -> Option<Request> {
    let body = serde_json::json!({ "error": message }).to_string();
    let response =
        Response::new(status, "application/json", body).with("Cache-Control", "no-store");
    let _ = response.send(&mut stream);
    let _ = stream.shutdown(Shutdown::Write);
    // What the client still sends is drained briefly, so that closing
    // with unread bytes does not reset the connection before it reads
    // the answer.
    let _ = stream.set_read_timeout(Some(Duration::from_millis(100)));
    let mut buf = [0u8; 4096];
    let mut drained = 0;
    while drained < MAX_BODY as usize {
        match stream.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => drained += n,
        }
    }
    None
}

/// Answers a connection there is no place for: 503.
pub(crate) fn busy(stream: TcpStream) {
    let why = format!("the server has {MAX_CONNECTIONS} connections open, each with its token; try again when one closes");
    let _ = refuse(stream, 503, &why);
}

/// A counting gate: at most `permits` holders at once.
pub(crate) struct Gate {
    free: Mutex<usize>,
    freed: Condvar,
}

/// A permit of a [`Gate`], given back when dropped.
pub(crate) struct Permit<'g>(&'g Gate);

impl Gate {
    pub(crate) fn new(permits: usize) -> Self {
        Self {
            free: Mutex::new(permits.max(1)),
            freed: Condvar::new(),
        }
    }

    pub(crate) fn enter(&self) -> Permit<'_> {
        let mut free = self.free.lock().unwrap_or_else(|e| e.into_inner());
        while *free == 0 {
            free = self.freed.wait(free).unwrap_or_else(|e| e.into_inner());
        }
        *free -= 1;
        Permit(self)
    }
}

impl Drop for Permit<'_> {
    fn drop(&mut self) {
        *self.0.free.lock().unwrap_or_else(|e| e.into_inner()) += 1;
        self.0.freed.notify_one();
    }
}

/// Waits until `listener` has a connection to accept or `wait` has
/// passed; whether one is waiting.
pub(crate) fn ready(listener: &TcpListener, wait: Duration) -> bool {
    use std::os::fd::AsRawFd;
    let mut fd = libc::pollfd {
        fd: listener.as_raw_fd(),
        events: libc::POLLIN,
        revents: 0,
    };
    let ms = wait.as_millis().min(i32::MAX as u128) as i32;
    // SAFETY: one pollfd that lives across the call.
    let n = unsafe { libc::poll(&mut fd, 1, ms) };
    n > 0 && fd.revents & libc::POLLIN != 0
}
