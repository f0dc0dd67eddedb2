//! The WebSocket subprotocol bridge: the handshake parsing and rewriting (the sockets are the
//! shell's).
//!
//! The Foxglove WebSocket protocol has two names for the same v1 wire format: the legacy
//! `foxglove.websocket.v1`, which Lichtblick and Foxglove Studio 1.x offer, and
//! `foxglove.sdk.v1`, which the current Foxglove app offers. The `foxglove` crate 0.30's server
//! accepts only `foxglove.sdk.v1` and `foxglove.sdk.v1.1` and answers 400 to anyone else. The view
//! therefore puts its own listener in front of that server (bound on loopback, on an ephemeral
//! port) and, per connection, reads the client's HTTP upgrade request:
//!
//! - it offers a `foxglove.sdk.*` name: the request goes through unchanged ([`Mode::Pass`]);
//! - it offers `foxglove.websocket.v1` only: the request is rewritten to offer `foxglove.sdk.v1`
//!   (not `v1.1`, whose `advertise` differs), and the server's `101` response is rewritten back to
//!   `foxglove.websocket.v1` ([`Mode::Legacy`]), so the client sees the name it asked for;
//! - anything else, or a request that is not a well-formed HTTP/1.1 `GET` within
//!   [`MAX_HEAD`] bytes: `400 Bad Request`, and the connection is closed.
//!
//! After the handshake the bytes are copied both ways unchanged.

/// Most bytes of a request or response head (request line or status line and headers).
pub const MAX_HEAD: usize = 16 * 1024;
/// Most header lines accepted in a head.
pub const MAX_HEADERS: usize = 64;
/// The subprotocol of the current Foxglove SDK and app.
pub const SDK_V1: &str = "foxglove.sdk.v1";
/// The legacy subprotocol (Lichtblick, Foxglove Studio 1.x): the same wire format.
pub const LEGACY_V1: &str = "foxglove.websocket.v1";
/// The subprotocols the inner server negotiates (exact tokens).
pub const SDK_PROTOCOLS: [&str; 2] = ["foxglove.sdk.v1", "foxglove.sdk.v1.1"];

/// The answer to a rejected request.
pub const BAD_REQUEST: &[u8] = b"HTTP/1.1 400 Bad Request\r\nConnection: close\r\nContent-Type: text/plain\r\nContent-Length: 79\r\n\r\nexpected a WebSocket upgrade offering foxglove.sdk.v1 or foxglove.websocket.v1\n";
/// The answer when the listener already serves its most connections.
pub const BUSY: &[u8] =
    b"HTTP/1.1 503 Service Unavailable\r\nConnection: close\r\nContent-Length: 0\r\n\r\n";

/// How a connection is bridged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// The client offered a name the server knows: nothing is rewritten.
    Pass,
    /// The client offered only the legacy name: request and response are renamed.
    Legacy,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum HandshakeError {
    #[error("the head is longer than {MAX_HEAD} bytes")]
    TooLong,
    #[error("more than {MAX_HEADERS} header lines")]
    TooManyHeaders,
    #[error("not UTF-8 text")]
    NotText,
    #[error("malformed request line {0:?}")]
    RequestLine(String),
    #[error("malformed header line {0:?}")]
    HeaderLine(String),
    #[error("malformed status line {0:?}")]
    StatusLine(String),
    #[error("no supported subprotocol offered (got {0:?})")]
    NoProtocol(Vec<String>),
}

/// Where the head of `buf` ends (the index just past the blank line), if it is complete.
pub fn head_end(buf: &[u8]) -> Option<usize> {
    buf.windows(4).position(|w| w == b"\r\n\r\n").map(|i| i + 4)
}

/// Splits a complete head (with its final blank line) into its first line and header lines.
fn lines(head: &[u8]) -> Result<(&str, Vec<&str>), HandshakeError> {
    if head.len() > MAX_HEAD {
        return Err(HandshakeError::TooLong);
    }
    let text = std::str::from_utf8(head).map_err(|_| HandshakeError::NotText)?;
    let text = text.strip_suffix("\r\n\r\n").unwrap_or(text);
    let mut it = text.split("\r\n");
    let first = it.next().unwrap_or_default();
    let headers: Vec<&str> = it.collect();
    if headers.len() > MAX_HEADERS {
        return Err(HandshakeError::TooManyHeaders);
    }
    for h in &headers {
        let ok = h.split_once(':').is_some_and(|(n, _)| {
            !n.is_empty() && n.bytes().all(|b| b.is_ascii_graphic() && b != b':')
        }) && !h.bytes().any(|b| b == b'\r' || b == b'\n' || b == 0);
        if !ok {
            return Err(HandshakeError::HeaderLine(clip(h)));
        }
    }
    Ok((first, headers))
}

fn clip(s: &str) -> String {
    s.chars().take(80).collect()
}

fn is_protocol_header(h: &str) -> bool {
    h.split_once(':')
        .is_some_and(|(n, _)| n.trim().eq_ignore_ascii_case("sec-websocket-protocol"))
}

fn offered<'a>(headers: &[&'a str]) -> Vec<&'a str> {
    headers
        .iter()
        .filter(|h| is_protocol_header(h))
        .filter_map(|h| h.split_once(':').map(|(_, v)| v))
        .flat_map(|v| v.split(','))
        .map(str::trim)
        .filter(|t| !t.is_empty())
        .collect()
}

/// Checks a client's upgrade request head and gives what to send to the inner server.
pub fn rewrite_request(head: &[u8]) -> Result<(Vec<u8>, Mode), HandshakeError> {
    let (first, headers) = lines(head)?;
    let parts: Vec<&str> = first.split(' ').collect();
    let ok = matches!(parts.as_slice(), ["GET", target, "HTTP/1.1"]
        if target.starts_with('/') && target.bytes().all(|b| b.is_ascii_graphic()));
    if !ok {
        return Err(HandshakeError::RequestLine(clip(first)));
    }
    let offered = offered(&headers);
    if offered.iter().any(|t| SDK_PROTOCOLS.contains(t)) {
        return Ok((head.to_vec(), Mode::Pass));
    }
    if !offered.contains(&LEGACY_V1) {
        return Err(HandshakeError::NoProtocol(
            offered.iter().take(8).map(|s| clip(s)).collect(),
        ));
    }
    let mut out = String::with_capacity(head.len() + 16);
    out.push_str(first);
    out.push_str("\r\n");
    for h in headers.iter().filter(|h| !is_protocol_header(h)) {
        out.push_str(h);
        out.push_str("\r\n");
    }
    out.push_str("Sec-WebSocket-Protocol: ");
    out.push_str(SDK_V1);
    out.push_str("\r\n\r\n");
    Ok((out.into_bytes(), Mode::Legacy))
}

/// The inner server's response head as the client of `mode` must see it: in legacy mode the
/// negotiated `foxglove.sdk.v1` is renamed `foxglove.websocket.v1`; other responses (a 400) pass.
pub fn rewrite_response(head: &[u8], mode: Mode) -> Result<Vec<u8>, HandshakeError> {
    if mode == Mode::Pass {
        return Ok(head.to_vec());
    }
    let (first, headers) = lines(head)?;
    if !first.starts_with("HTTP/1.1 ") {
        return Err(HandshakeError::StatusLine(clip(first)));
    }
    let mut out = String::with_capacity(head.len() + 8);
    out.push_str(first);
    out.push_str("\r\n");
    for h in &headers {
        if is_protocol_header(h) && h.split_once(':').is_some_and(|(_, v)| v.trim() == SDK_V1) {
            out.push_str("Sec-WebSocket-Protocol: ");
            out.push_str(LEGACY_V1);
        } else {
            out.push_str(h);
        }
        out.push_str("\r\n");
    }
    out.push_str("\r\n");
    Ok(out.into_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn req(protocols: &[&str]) -> Vec<u8> {
        let mut s = String::from(
            "GET / HTTP/1.1\r\nHost: 127.0.0.1:8765\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n",
        );
        for p in protocols {
            s.push_str(&format!("Sec-WebSocket-Protocol: {p}\r\n"));
        }
        s.push_str("\r\n");
        s.into_bytes()
    }

    #[test]
    fn sdk_offers_pass_unchanged() {
        for offer in [
            &["foxglove.sdk.v1"][..],
            &["foxglove.sdk.v1.1, foxglove.sdk.v1"],
            &["foxglove.websocket.v1", "foxglove.sdk.v1"],
        ] {
            let r = req(offer);
            assert_eq!(
                rewrite_request(&r),
                Ok((r.clone(), Mode::Pass)),
                "{offer:?}"
            );
        }
    }

    #[test]
    fn legacy_offer_is_renamed_both_ways() {
        let r = req(&["foxglove.websocket.v1"]);
        let (out, mode) = rewrite_request(&r).unwrap();
        assert_eq!(mode, Mode::Legacy);
        let out = String::from_utf8(out).unwrap();
        assert!(
            out.ends_with("Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n"),
            "{out}"
        );
        assert_eq!(out.matches("Sec-WebSocket-Protocol").count(), 1);
        assert!(out.contains("Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"));
        assert!(!out.contains("websocket.v1"));
        let resp = b"HTTP/1.1 101 Switching Protocols\r\nupgrade: websocket\r\nsec-websocket-protocol: foxglove.sdk.v1\r\nsec-websocket-accept: x\r\n\r\n";
        let back = String::from_utf8(rewrite_response(resp, Mode::Legacy).unwrap()).unwrap();
        assert_eq!(
            back,
            "HTTP/1.1 101 Switching Protocols\r\nupgrade: websocket\r\nSec-WebSocket-Protocol: foxglove.websocket.v1\r\nsec-websocket-accept: x\r\n\r\n"
        );
        assert_eq!(rewrite_response(resp, Mode::Pass).unwrap(), resp.to_vec());
    }

    #[test]
    fn other_offers_and_malformed_heads_are_refused() {
        assert!(matches!(
            rewrite_request(&req(&["foxglove.sdk.v1.10", "foxglove.sdk.v2"])),
            Err(HandshakeError::NoProtocol(_))
        ));
        assert!(matches!(
            rewrite_request(&req(&[])),
            Err(HandshakeError::NoProtocol(_))
        ));
        for bad in [
            &b"POST / HTTP/1.1\r\n\r\n"[..],
            b"GET / HTTP/1.0\r\n\r\n",
            b"GET  / HTTP/1.1\r\n\r\n",
            b"GET / HTTP/1.1\r\nno colon\r\n\r\n",
            b"GET / HTTP/1.1\r\n: empty name\r\n\r\n",
            b"GET / HTTP/1.1\r\nX: \xff\r\n\r\n",
            b"GET / HTTP/1.1\r\nX: a\nSec-WebSocket-Protocol: foxglove.websocket.v1\r\n\r\n",
        ] {
            assert!(
                rewrite_request(bad).is_err(),
                "{:?}",
                String::from_utf8_lossy(bad)
            );
        }
        let long = [b'a'; MAX_HEAD + 1];
        assert_eq!(rewrite_request(&long), Err(HandshakeError::TooLong));
        let many = format!(
            "GET / HTTP/1.1\r\n{}\r\n",
            "X: y\r\n".repeat(MAX_HEADERS + 1)
        );
        assert_eq!(
            rewrite_request(many.as_bytes()),
            Err(HandshakeError::TooManyHeaders)
        );
    }

    #[test]
    fn canned_answers_are_well_formed() {
        for a in [BAD_REQUEST, BUSY] {
            let end = head_end(a).unwrap();
            let head = std::str::from_utf8(&a[..end]).unwrap();
            let len: usize = head
                .lines()
                .find_map(|l| l.strip_prefix("Content-Length: "))
                .unwrap()
                .parse()
                .unwrap();
            assert_eq!(a.len() - end, len, "{head}");
        }
    }

    #[test]
    fn head_end_finds_the_blank_line() {
        assert_eq!(head_end(b"GET / HTTP/1.1\r\n\r\nrest"), Some(18));
        assert_eq!(head_end(b"GET / HTTP/1.1\r\n"), None);
        assert_eq!(head_end(b""), None);
    }

    proptest! {
        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..2048)) {
            let _ = head_end(&bytes);
            let _ = rewrite_request(&bytes);
            let _ = rewrite_response(&bytes, Mode::Legacy);
        }

        #[test]
        fn arbitrary_headers_never_panic(lines in proptest::collection::vec("[ -~\t]{0,40}", 0..20)) {
            let head = format!("GET / HTTP/1.1\r\n{}\r\n\r\n", lines.join("\r\n"));
            if let Ok((out, _)) = rewrite_request(head.as_bytes()) {
                prop_assert!(out.len() <= head.len() + 64);
                prop_assert!(head_end(&out) == Some(out.len()));
            }
            let _ = rewrite_response(head.as_bytes(), Mode::Legacy);
        }
    }
}
