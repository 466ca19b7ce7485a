//! A small HTTP/1.1 client for the console's tests: one request per connection
//! (`Connection: close`), the status, headers and body back; and a reader of server-sent events.
//! Enough to test a server without trusting a client library's own rules.

use std::net::SocketAddr;
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

/// One response.
#[derive(Debug, Clone)]
pub struct Response {
    pub status: u16,
    /// Header names in lower case.
    pub headers: Vec<(String, String)>,
    pub body: String,
}

impl Response {
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_str())
    }

    /// The body as JSON (`Value::Null` if it is not JSON).
    pub fn json(&self) -> serde_json::Value {
        serde_json::from_str(&self.body).unwrap_or(serde_json::Value::Null)
    }

    /// The `error` of a JSON error body, or "".
    pub fn error(&self) -> String {
        self.json()["error"].as_str().unwrap_or("").to_string()
    }
}

fn head(
    method: &str,
    addr: SocketAddr,
    path: &str,
    headers: &[(&str, &str)],
    len: usize,
) -> String {
    let mut req = format!("{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n");
    for (name, value) in headers {
        req.push_str(&format!("{name}: {value}\r\n"));
    }
    if len > 0 || method == "POST" {
        req.push_str(&format!("Content-Length: {len}\r\n"));
    }
    req.push_str("\r\n");
    req
}

/// Send one request and read the whole response (10 s at most).
pub async fn request(
    addr: SocketAddr,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: &[u8],
) -> Response {
    let exchange = async {
        let mut stream = TcpStream::connect(addr).await.expect("connect");
        let head = head(method, addr, path, headers, body.len());
        stream.write_all(head.as_bytes()).await.expect("write");
        // A server may answer (413, 415) before it reads a large body: a failed write of the rest
        // is not the test's concern, the answer is.
        let _ = stream.write_all(body).await;
        let mut raw = Vec::new();
        let _ = stream.read_to_end(&mut raw).await;
        raw
    };
    let raw = tokio::time::timeout(Duration::from_secs(10), exchange)
        .await
        .unwrap_or_else(|_| panic!("{method} {path}: no answer within 10 s"));
    parse(&raw).unwrap_or_else(|| {
        panic!(
            "{method} {path}: not an HTTP response: {:?}",
            String::from_utf8_lossy(&raw)
        )
    })
}

fn parse(raw: &[u8]) -> Option<Response> {
    let text = String::from_utf8_lossy(raw);
    let (head, body) = text.split_once("\r\n\r\n")?;
    let mut lines = head.split("\r\n");
    let status = lines.next()?.split(' ').nth(1)?.parse().ok()?;
    let headers: Vec<(String, String)> = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(n, v)| (n.trim().to_ascii_lowercase(), v.trim().to_string()))
        .collect();
    let chunked = headers
        .iter()
        .any(|(n, v)| n == "transfer-encoding" && v.contains("chunked"));
    let body = if chunked {
        dechunk(body)?
    } else {
        body.to_string()
    };
    Some(Response {
        status,
        headers,
        body,
    })
}

fn dechunk(mut body: &str) -> Option<String> {
    let mut out = String::new();
    loop {
        let (size, rest) = body.split_once("\r\n")?;
        let size = usize::from_str_radix(size.trim(), 16).ok()?;
        if size == 0 {
            return Some(out);
        }
        out.push_str(rest.get(..size)?);
        body = rest.get(size + 2..)?;
    }
}

pub async fn get(addr: SocketAddr, path: &str) -> Response {
    request(addr, "GET", path, &[], b"").await
}

/// `POST path` with a JSON body.
pub async fn post_json(addr: SocketAddr, path: &str, body: &str) -> Response {
    let headers = [("Content-Type", "application/json")];
    request(addr, "POST", path, &headers, body.as_bytes()).await
}

/// The `data` of the first `n` `state` events of `GET path` (server-sent events), each with the
/// time it arrived since the request, within `timeout`; fewer if the time runs out.
pub async fn events(
    addr: SocketAddr,
    path: &str,
    headers: &[(&str, &str)],
    n: usize,
    timeout: Duration,
) -> (u16, Vec<(Duration, String)>) {
    let start = std::time::Instant::now();
    let mut stream = TcpStream::connect(addr).await.expect("connect");
    let head = head("GET", addr, path, headers, 0);
    stream.write_all(head.as_bytes()).await.expect("write");
    let mut text = String::new();
    let mut buf = vec![0u8; 1 << 16];
    let mut status = 0;
    let mut got = Vec::new();
    let read = async {
        while got.len() < n {
            let k = stream.read(&mut buf).await.unwrap_or(0);
            if k == 0 {
                break;
            }
            text.push_str(&String::from_utf8_lossy(&buf[..k]));
            if status == 0
                && let Some((head, rest)) = text.split_once("\r\n\r\n")
            {
                status = head
                    .split(' ')
                    .nth(1)
                    .and_then(|s| s.parse().ok())
                    .unwrap_or(0);
                text = rest.to_string();
                if status != 200 {
                    break;
                }
            }
            // Chunk sizes interleave with the events: keep only the event lines.
            while let Some(end) = text.find("\n\n") {
                let block: String = text[..end].to_string();
                text = text[end + 2..].to_string();
                if block.lines().any(|l| l == "event: state") {
                    let data: Vec<&str> = block
                        .lines()
                        .filter_map(|l| l.strip_prefix("data: ").or(l.strip_prefix("data:")))
                        .collect();
                    got.push((start.elapsed(), data.join("\n")));
                }
            }
        }
    };
    let _ = tokio::time::timeout(timeout, read).await;
    (status, got)
}
