//! The connection loop of `thrustlab serve`: hyper's HTTP/1.1 server under the app, with
//! the limits a server on a lab network needs and `axum::serve` does not set: a bounded
//! number of connections, a deadline for a request's headers (also the idle time between
//! requests on a kept-alive connection), a deadline for its body ([`BODY_TIMEOUT_S`], in
//! the body extractor) and an idle timeout while an answer is being sent (a client that
//! stops reading, such as a frozen page on the event stream). The event stream sends a
//! keep-alive every 10 s, well inside the idle timeout.
//!
//! [`BODY_TIMEOUT_S`]: crate::error::BODY_TIMEOUT_S

use std::future::Future;
use std::io;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;

use axum::Router;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::time::{Instant, Sleep};

/// The limits of the connection loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServeOptions {
    /// Time a client has to send a request's headers (from the connection, or from the end
    /// of the previous answer).
    pub header_timeout: Duration,
    /// Time without any byte read or written after which a connection is closed.
    pub idle_timeout: Duration,
    /// Connections served at once; beyond, new ones wait in the listen queue.
    pub max_connections: usize,
}

impl Default for ServeOptions {
    /// 10 s for the headers, 60 s idle, 512 connections.
    fn default() -> Self {
        Self {
            header_timeout: Duration::from_secs(10),
            idle_timeout: Duration::from_secs(60),
            max_connections: 512,
        }
    }
}

/// Serves `app` on `listener` until `shutdown` completes (then returns at once: open
/// event streams never end by themselves).
pub async fn serve(
    listener: TcpListener,
    app: Router,
    opts: ServeOptions,
    shutdown: impl Future<Output = ()>,
) -> io::Result<()> {
    let slots = Arc::new(tokio::sync::Semaphore::new(opts.max_connections));
    let accept = async {
        loop {
            let Ok(slot) = slots.clone().acquire_owned().await else {
                return Ok(());
            };
            let stream = match listener.accept().await {
                Ok((s, _)) => s,
                // Out of file descriptors and the like: wait a moment, keep serving.
                Err(e) if is_transient(&e) => {
                    tokio::time::sleep(Duration::from_millis(100)).await;
                    continue;
                }
                Err(e) => return Err(e),
            };
            let _ = stream.set_nodelay(true);
            let service = TowerToHyperService::new(app.clone());
            tokio::spawn(async move {
                let io = TokioIo::new(IdleTimeout::new(stream, opts.idle_timeout));
                let conn = hyper::server::conn::http1::Builder::new()
                    .timer(TokioTimer::new())
                    .header_read_timeout(opts.header_timeout)
                    .keep_alive(true)
                    .serve_connection(io, service);
                // A client that goes away or times out is not the server's error.
                let _ = conn.await;
                drop(slot);
            });
        }
    };
    tokio::select! {
        r = accept => r,
        () = shutdown => Ok(()),
    }
}

fn is_transient(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::ConnectionAborted
            | io::ErrorKind::ConnectionReset
            | io::ErrorKind::Interrupted
            | io::ErrorKind::WouldBlock
    ) || e.raw_os_error().is_some_and(|c| c == 24 || c == 23) // EMFILE, ENFILE
}

/// A TCP stream that fails with `TimedOut` once nothing has been read or written for
/// `idle`.
struct IdleTimeout {
    inner: TcpStream,
    idle: Duration,
    deadline: Pin<Box<Sleep>>,
}

impl IdleTimeout {
    fn new(inner: TcpStream, idle: Duration) -> Self {
        Self {
            inner,
            idle,
            deadline: Box::pin(tokio::time::sleep(idle)),
        }
    }

    fn active(&mut self) {
        self.deadline.as_mut().reset(Instant::now() + self.idle);
    }

    /// `Pending` from the stream: still pending, or the timeout.
    fn pending<T>(&mut self, cx: &mut Context<'_>) -> Poll<io::Result<T>> {
        match self.deadline.as_mut().poll(cx) {
            Poll::Ready(()) => Poll::Ready(Err(io::Error::new(
                io::ErrorKind::TimedOut,
                "connection idle",
            ))),
            Poll::Pending => Poll::Pending,
        }
    }
}

impl AsyncRead for IdleTimeout {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let before = buf.filled().len();
        match Pin::new(&mut self.inner).poll_read(cx, buf) {
            Poll::Ready(r) => {
                if buf.filled().len() > before {
                    self.active();
                }
                Poll::Ready(r)
            }
            Poll::Pending => self.pending(cx),
        }
    }
}

impl AsyncWrite for IdleTimeout {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        match Pin::new(&mut self.inner).poll_write(cx, buf) {
            Poll::Ready(r) => {
                if matches!(r, Ok(n) if n > 0) {
                    self.active();
                }
                Poll::Ready(r)
            }
            Poll::Pending => self.pending(cx),
        }
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        match Pin::new(&mut self.inner).poll_flush(cx) {
            Poll::Pending => self.pending(cx),
            r => r,
        }
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tokio::io::{AsyncReadExt, AsyncWriteExt};

    async fn server(opts: ServeOptions) -> std::net::SocketAddr {
        let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
        let addr = listener.local_addr().expect("addr");
        let app = Router::new().route("/", axum::routing::get(|| async { "ok" }));
        tokio::spawn(serve(listener, app, opts, std::future::pending()));
        addr
    }

    /// Reads until the server closes; the time it took (virtual).
    async fn closed_after(mut c: TcpStream) -> Duration {
        let t0 = Instant::now();
        let mut buf = [0u8; 1024];
        while c.read(&mut buf).await.is_ok_and(|n| n > 0) {}
        t0.elapsed()
    }

    #[tokio::test(start_paused = true)]
    async fn half_sent_headers_are_closed_at_the_header_deadline() {
        let addr = server(ServeOptions::default()).await;
        let mut clients = Vec::new();
        for _ in 0..200 {
            let mut c = TcpStream::connect(addr).await.expect("connect");
            c.write_all(b"GET / HTTP/1.1\r\nHost: x\r\nX-Slow: ")
                .await
                .expect("write");
            clients.push(c);
        }
        for c in clients {
            let t = closed_after(c).await;
            assert!(t <= Duration::from_secs(11), "closed after {t:?}");
        }
    }

    #[tokio::test(start_paused = true)]
    async fn a_whole_request_is_answered_and_an_idle_connection_closed() {
        let addr = server(ServeOptions::default()).await;
        let mut c = TcpStream::connect(addr).await.expect("connect");
        c.write_all(b"GET / HTTP/1.1\r\nHost: x\r\n\r\n")
            .await
            .expect("write");
        let mut buf = vec![0u8; 512];
        let n = c.read(&mut buf).await.expect("read");
        assert!(
            String::from_utf8_lossy(&buf[..n]).starts_with("HTTP/1.1 200"),
            "{}",
            String::from_utf8_lossy(&buf[..n])
        );
        let t = closed_after(c).await;
        assert!(t <= Duration::from_secs(11), "kept-alive idle {t:?}");
    }

    #[tokio::test(start_paused = true)]
    async fn connections_beyond_the_cap_wait_for_a_slot() {
        let opts = ServeOptions {
            max_connections: 2,
            ..ServeOptions::default()
        };
        let addr = server(opts).await;
        let _a = TcpStream::connect(addr).await.expect("connect");
        let _b = TcpStream::connect(addr).await.expect("connect");
        let t0 = Instant::now();
        let mut c = TcpStream::connect(addr)
            .await
            .expect("connect (listen queue)");
        c.write_all(b"GET / HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
            .await
            .expect("write");
        let mut out = String::new();
        c.read_to_string(&mut out).await.expect("read");
        assert!(out.starts_with("HTTP/1.1 200"), "{out}");
        // Served once the two silent connections hit their header deadline.
        let waited = t0.elapsed();
        assert!(
            waited >= Duration::from_secs(9) && waited <= Duration::from_secs(11),
            "{waited:?}"
        );
    }
}
