//! The public listener in front of the Foxglove WebSocket server: the subprotocol bridge.
//!
//! The `foxglove` crate 0.30's server negotiates only `foxglove.sdk.v1`/`foxglove.sdk.v1.1` and
//! answers 400 to Lichtblick and Foxglove Studio 1.x, which offer only the legacy name
//! `foxglove.websocket.v1` of the same v1 wire format. So the server is bound on loopback on an
//! ephemeral port, and this listener (on `--host:--port`) reads each client's upgrade request,
//! lets `srs_view::handshake` check and, for a legacy client, rename it (and rename the server's
//! answer back), then copies the bytes both ways unchanged until either side closes.
//!
//! Bounded: at most [`MAX_CONNECTIONS`] connections (one more is answered 503), a request head of
//! at most `MAX_HEAD` bytes read within [`HANDSHAKE_TIMEOUT`] (else 400), and a peer that does
//! not read what it is sent for [`WRITE_TIMEOUT`] is dropped, and one that sends a message over
//! 64 KiB (the view is read-only: clients only subscribe) is closed (`srs_view::frames`).

use srs_view::frames::FrameGuard;
use srs_view::handshake::{self, BAD_REQUEST, BUSY, MAX_HEAD, Mode};
use std::io::{self, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

/// Most client connections served at once.
pub const MAX_CONNECTIONS: usize = 32;
/// Time a client has to send its whole upgrade request (and the server to answer it).
pub const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(5);
/// A peer that takes no bytes for this long is dropped.
pub const WRITE_TIMEOUT: Duration = Duration::from_secs(30);

/// Accepts connections on `listener` forever, bridging each to the server at `inner`.
pub fn serve(listener: TcpListener, inner: SocketAddr) {
    let active = Arc::new(AtomicUsize::new(0));
    for conn in listener.incoming() {
        let mut client = match conn {
            Ok(c) => c,
            Err(e) => {
                tracing::warn!(error = %e, "accepting a connection");
                std::thread::sleep(Duration::from_millis(10));
                continue;
            }
        };
        let peer = client
            .peer_addr()
            .map_or_else(|_| "?".to_owned(), |a| a.to_string());
        if active.fetch_add(1, Ordering::AcqRel) >= MAX_CONNECTIONS {
            active.fetch_sub(1, Ordering::AcqRel);
            tracing::warn!(%peer, "refused: already {MAX_CONNECTIONS} connections");
            let _ = client.set_write_timeout(Some(HANDSHAKE_TIMEOUT));
            let _ = client.write_all(BUSY);
            let _ = client.shutdown(Shutdown::Both);
            continue;
        }
        let active = Arc::clone(&active);
        let spawned = std::thread::Builder::new()
            .name("view-conn".into())
            .spawn(move || {
                match connection(client, inner, &peer) {
                    Ok(()) => tracing::info!(%peer, "viewer disconnected"),
                    Err(e) => tracing::info!(%peer, error = %e, "viewer connection ended"),
                }
                active.fetch_sub(1, Ordering::AcqRel);
            });
        if let Err(e) = spawned {
            tracing::warn!(error = %e, "no thread for a connection");
        }
    }
}

/// Reads a head (up to the blank line) from `s`; returns it and any bytes read past it, or `None`
/// if the peer closed first or sent more than `MAX_HEAD` bytes without one.
fn read_head(s: &mut TcpStream) -> io::Result<Option<(Vec<u8>, Vec<u8>)>> {
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 2048];
    loop {
        let n = s.read(&mut chunk)?;
        if n == 0 {
            return Ok(None);
        }
        buf.extend_from_slice(&chunk[..n]);
        if let Some(end) = handshake::head_end(&buf) {
            if end > MAX_HEAD {
                return Ok(None);
            }
            let rest = buf.split_off(end);
            return Ok(Some((buf, rest)));
        }
        if buf.len() > MAX_HEAD {
            return Ok(None);
        }
    }
}

/// Answers 400 and closes; what the client still sends is read and dropped for a moment (at
/// most 64 KiB, 1 s), so that closing with unread bytes does not reset the connection before
/// the client has read the answer.
fn refuse(client: &mut TcpStream, why: &str, peer: &str) -> io::Result<()> {
    tracing::info!(%peer, why, "refused a viewer: 400");
    client.write_all(BAD_REQUEST)?;
    client.shutdown(Shutdown::Write)?;
    client.set_read_timeout(Some(Duration::from_secs(1)))?;
    let _ = io::copy(&mut client.take(64 * 1024), &mut io::sink());
    Ok(())
}

/// Copies the client's bytes to the server as they come, until the client closes or sends what
/// `guard` refuses (a message over 64 KiB, an unmasked or malformed frame).
fn copy_guarded(
    client: &mut TcpStream,
    server: &mut TcpStream,
    guard: &mut FrameGuard,
) -> io::Result<u64> {
    let mut buf = [0u8; 16 * 1024];
    let mut total = 0;
    loop {
        let n = match client.read(&mut buf) {
            Ok(0) => return Ok(total),
            Ok(n) => n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        };
        guard
            .feed(&buf[..n])
            .map_err(|e| io::Error::other(format!("closed: {e}")))?;
        server.write_all(&buf[..n])?;
        total += n as u64;
    }
}

fn connection(mut client: TcpStream, inner: SocketAddr, peer: &str) -> io::Result<()> {
    client.set_read_timeout(Some(HANDSHAKE_TIMEOUT))?;
    client.set_write_timeout(Some(HANDSHAKE_TIMEOUT))?;
    client.set_nodelay(true)?;
    let (head, rest) = match read_head(&mut client) {
        Ok(Some(h)) => h,
        Ok(None) => return refuse(&mut client, "no request head", peer),
        Err(e)
            if matches!(
                e.kind(),
                io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
            ) =>
        {
            return refuse(&mut client, "request head timed out", peer);
        }
        Err(e) => return Err(e),
    };
    let (request, mode) = match handshake::rewrite_request(&head) {
        Ok(r) => r,
        Err(e) => return refuse(&mut client, &e.to_string(), peer),
    };
    let mut server = TcpStream::connect_timeout(&inner, HANDSHAKE_TIMEOUT)?;
    server.set_nodelay(true)?;
    server.set_read_timeout(Some(HANDSHAKE_TIMEOUT))?;
    server.set_write_timeout(Some(WRITE_TIMEOUT))?;
    let mut guard = FrameGuard::new();
    server.write_all(&request)?;
    guard
        .feed(&rest)
        .map_err(|e| io::Error::other(format!("closed: {e}")))?;
    server.write_all(&rest)?;
    if mode == Mode::Legacy {
        let Some((head, rest)) = read_head(&mut server)? else {
            return Err(io::Error::other("the server closed during the handshake"));
        };
        let head = handshake::rewrite_response(&head, mode)
            .map_err(|e| io::Error::other(format!("the server's answer: {e}")))?;
        client.write_all(&head)?;
        client.write_all(&rest)?;
    }
    tracing::info!(%peer, legacy = (mode == Mode::Legacy), "viewer connected");
    client.set_read_timeout(None)?;
    client.set_write_timeout(Some(WRITE_TIMEOUT))?;
    server.set_read_timeout(None)?;
    let (mut c2, mut s2) = (client.try_clone()?, server.try_clone()?);
    let back = std::thread::Builder::new()
        .name("view-copy".into())
        .spawn(move || {
            let r = io::copy(&mut s2, &mut c2);
            let _ = c2.shutdown(Shutdown::Both);
            let _ = s2.shutdown(Shutdown::Both);
            r
        })?;
    let r = copy_guarded(&mut client, &mut server, &mut guard);
    let _ = client.shutdown(Shutdown::Both);
    let _ = server.shutdown(Shutdown::Both);
    let back = back
        .join()
        .unwrap_or_else(|_| Err(io::Error::other("copy thread panicked")));
    r.and(back).map(|_| ())
}
