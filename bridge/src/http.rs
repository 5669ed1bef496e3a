//! The `/metrics` endpoint: a minimal HTTP/1.x server on a std [`TcpListener`] in one thread
//! of its own. One connection at a time, `Connection: close`, bounded request head and read /
//! write timeouts (a slow or stuck client holds the server for at most those, and never the
//! subscription loop, which only shares the store's short lock). The body is rendered into one
//! `String` reused across scrapes.
//!
//! Routes: `GET /metrics` (also `HEAD`) the exposition, `Content-Type: text/plain;
//! version=0.0.4`; `GET /` a pointer to it; other paths 404; other methods 405.

use std::fmt::Write as _;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use crate::error::BridgeError;
use crate::store::MetricsStore;

/// Content type of the text exposition format.
pub const METRICS_CONTENT_TYPE: &str = "text/plain; version=0.0.4; charset=utf-8";
/// Largest request head read [bytes]; a longer one is answered 431.
pub const MAX_REQUEST_HEAD: usize = 8192;
/// Read and write timeout of a connection.
pub const IO_TIMEOUT: Duration = Duration::from_secs(2);

/// What a request asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Route {
    /// `GET|HEAD /metrics`.
    Metrics,
    /// `GET|HEAD /`.
    Index,
    /// Another path.
    NotFound,
    /// Another method.
    MethodNotAllowed,
    /// Not an HTTP request line.
    BadRequest,
    /// The head did not fit [`MAX_REQUEST_HEAD`].
    HeadTooLarge,
}

/// The route of a request head (the bytes up to the blank line, or all that was read), and
/// whether the answer carries a body (not for `HEAD`).
pub fn route(head: &[u8]) -> (Route, bool) {
    let line_end = head
        .windows(2)
        .position(|pair| pair == b"\r\n")
        .unwrap_or(head.len());
    let Ok(line) = std::str::from_utf8(&head[..line_end]) else {
        return (Route::BadRequest, true);
    };
    let mut parts = line.split(' ');
    let (Some(method), Some(target), Some(version), None) =
        (parts.next(), parts.next(), parts.next(), parts.next())
    else {
        return (Route::BadRequest, true);
    };
    if !version.starts_with("HTTP/1.") || !target.starts_with('/') {
        return (Route::BadRequest, true);
    }
    let body = method != "HEAD";
    if method != "GET" && method != "HEAD" {
        return (Route::MethodNotAllowed, true);
    }
    let path = target.split_once('?').map_or(target, |(path, _)| path);
    let route = match path {
        "/metrics" => Route::Metrics,
        "/" => Route::Index,
        _ => Route::NotFound,
    };
    (route, body)
}

/// The bound listener, before its thread starts.
#[derive(Debug)]
pub struct MetricsServer {
    listener: TcpListener,
}

impl MetricsServer {
    /// Binds `addr` (port 0: any free port; see [`Self::local_addr`]).
    pub fn bind(addr: SocketAddr) -> Result<Self, BridgeError> {
        let listener =
            TcpListener::bind(addr).map_err(|source| BridgeError::Bind { addr, source })?;
        Ok(Self { listener })
    }

    /// The address bound.
    pub fn local_addr(&self) -> Result<SocketAddr, BridgeError> {
        self.listener
            .local_addr()
            .map_err(|source| BridgeError::Bind {
                addr: SocketAddr::from(([0, 0, 0, 0], 0)),
                source,
            })
    }

    /// Serves `store` in a thread of its own (named `metrics-http`) for the rest of the
    /// process's life.
    pub fn spawn(self, store: Arc<MetricsStore>) -> Result<JoinHandle<()>, BridgeError> {
        std::thread::Builder::new()
            .name("metrics-http".into())
            .spawn(move || self.serve(&store))
            .map_err(BridgeError::Thread)
    }

    fn serve(self, store: &MetricsStore) {
        let mut head = vec![0u8; MAX_REQUEST_HEAD];
        let mut body = String::with_capacity(16 * 1024);
        let mut response_head = String::with_capacity(256);
        for connection in self.listener.incoming() {
            let result = connection.and_then(|mut stream| {
                answer(&mut stream, store, &mut head, &mut body, &mut response_head)
            });
            if let Err(error) = result {
                tracing::debug!(%error, "metrics connection failed");
            }
        }
    }
}

/// Reads the request head into `buffer` until the blank line, the buffer is full, or EOF;
/// returns how many bytes it holds and whether the head was complete.
fn read_head(stream: &mut TcpStream, buffer: &mut [u8]) -> std::io::Result<(usize, bool)> {
    let mut filled = 0;
    while filled < buffer.len() {
        let n = stream.read(&mut buffer[filled..])?;
        if n == 0 {
            break;
        }
        filled += n;
        if buffer[..filled].windows(4).any(|w| w == b"\r\n\r\n") {
            return Ok((filled, true));
        }
    }
    Ok((filled, false))
}

fn answer(
    stream: &mut TcpStream,
    store: &MetricsStore,
    head: &mut [u8],
    body: &mut String,
    response_head: &mut String,
) -> std::io::Result<()> {
    stream.set_read_timeout(Some(IO_TIMEOUT))?;
    stream.set_write_timeout(Some(IO_TIMEOUT))?;
    let (filled, complete) = read_head(stream, head)?;
    let (route, with_body) = if !complete && filled == head.len() {
        (Route::HeadTooLarge, true)
    } else {
        route(&head[..filled])
    };
    body.clear();
    let (status, content_type) = match route {
        Route::Metrics => {
            store.render_into(body);
            ("200 OK", METRICS_CONTENT_TYPE)
        }
        Route::Index => {
            body.push_str("pneuma-bridge: Prometheus metrics at /metrics\n");
            ("200 OK", "text/plain; charset=utf-8")
        }
        Route::NotFound => {
            body.push_str("not found; the metrics are at /metrics\n");
            ("404 Not Found", "text/plain; charset=utf-8")
        }
        Route::MethodNotAllowed => {
            body.push_str("only GET and HEAD\n");
            ("405 Method Not Allowed", "text/plain; charset=utf-8")
        }
        Route::BadRequest => {
            body.push_str("not an HTTP/1.x request\n");
            ("400 Bad Request", "text/plain; charset=utf-8")
        }
        Route::HeadTooLarge => {
            body.push_str("request head too large\n");
            (
                "431 Request Header Fields Too Large",
                "text/plain; charset=utf-8",
            )
        }
    };
    response_head.clear();
    let _ = write!(
        response_head,
        "HTTP/1.1 {status}\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\nConnection: close\r\n",
        body.len()
    );
    if route == Route::MethodNotAllowed {
        response_head.push_str("Allow: GET, HEAD\r\n");
    }
    response_head.push_str("\r\n");
    stream.write_all(response_head.as_bytes())?;
    if with_body {
        stream.write_all(body.as_bytes())?;
    }
    stream.flush()?;
    let _ = stream.shutdown(std::net::Shutdown::Write);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::LatencyBounds;

    #[test]
    fn requests_are_routed() {
        let cases: [(&[u8], Route, bool); 8] = [
            (
                b"GET /metrics HTTP/1.1\r\nHost: x\r\n\r\n",
                Route::Metrics,
                true,
            ),
            (b"HEAD /metrics HTTP/1.0\r\n\r\n", Route::Metrics, false),
            (
                b"GET /metrics?name[]=x HTTP/1.1\r\n\r\n",
                Route::Metrics,
                true,
            ),
            (b"GET / HTTP/1.1\r\n\r\n", Route::Index, true),
            (b"GET /other HTTP/1.1\r\n\r\n", Route::NotFound, true),
            (
                b"POST /metrics HTTP/1.1\r\n\r\n",
                Route::MethodNotAllowed,
                true,
            ),
            (b"GET /metrics\r\n\r\n", Route::BadRequest, true),
            (b"\xff\xfe junk", Route::BadRequest, true),
        ];
        for (head, expected, body) in cases {
            assert_eq!(
                route(head),
                (expected, body),
                "{:?}",
                String::from_utf8_lossy(head)
            );
        }
    }

    fn exchange(addr: SocketAddr, request: &[u8]) -> String {
        let mut stream = TcpStream::connect(addr).unwrap();
        stream.write_all(request).unwrap();
        let mut response = String::new();
        stream.read_to_string(&mut response).unwrap();
        response
    }

    #[test]
    fn the_server_answers_with_the_exposition_and_its_length() {
        let server = MetricsServer::bind("127.0.0.1:0".parse().unwrap()).unwrap();
        let addr = server.local_addr().unwrap();
        let store = Arc::new(MetricsStore::new("ax", LatencyBounds::default()));
        server.spawn(Arc::clone(&store)).unwrap();
        let response = exchange(addr, b"GET /metrics HTTP/1.1\r\nHost: t\r\n\r\n");
        let (head, body) = response.split_once("\r\n\r\n").unwrap();
        assert!(head.starts_with("HTTP/1.1 200 OK\r\n"), "{head}");
        assert!(head.contains(&format!("Content-Type: {METRICS_CONTENT_TYPE}")));
        assert!(head.contains(&format!("Content-Length: {}", body.len())));
        assert!(
            body.contains("pneuma_bridge_daemon_connected{axis=\"ax\"} 0\n"),
            "{body}"
        );
        let response = exchange(addr, b"HEAD /metrics HTTP/1.1\r\n\r\n");
        assert!(
            response.ends_with("\r\n\r\n"),
            "HEAD has no body: {response}"
        );
        let response = exchange(addr, b"DELETE / HTTP/1.1\r\n\r\n");
        assert!(response.starts_with("HTTP/1.1 405") && response.contains("Allow: GET, HEAD"));
    }
}
