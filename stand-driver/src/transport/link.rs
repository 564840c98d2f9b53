//! [`Link`]: one async byte stream to a stand, whatever carries it.

use std::pin::Pin;
use std::task::{Context, Poll};

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt, ReadBuf};

use super::TransportError;

/// Anything a link can run over: a serial port, a TCP socket, a duplex pipe.
pub trait LinkIo: AsyncRead + AsyncWrite + Send + Unpin {}
impl<T: AsyncRead + AsyncWrite + Send + Unpin> LinkIo for T {}

/// An open, bidirectional byte link to a rig board or an ESC.
///
/// It implements [`AsyncRead`] and [`AsyncWrite`] (so `tokio::io::split` works on it); the
/// helpers [`Link::read_some`] and [`Link::send`] turn end-of-stream and I/O errors into
/// [`TransportError::LinkLost`] naming the link.
pub struct Link {
    io: Box<dyn LinkIo>,
    label: String,
}

impl std::fmt::Debug for Link {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Link").field("label", &self.label).finish()
    }
}

impl Link {
    /// Wraps any async byte stream; `label` names it in errors (usually its address).
    pub fn new(label: impl Into<String>, io: impl LinkIo + 'static) -> Self {
        Self {
            io: Box::new(io),
            label: label.into(),
        }
    }

    /// The label given at creation (the address string for opened links).
    pub fn label(&self) -> &str {
        &self.label
    }

    /// Reads at least one byte into `buf` (waits until some arrive). End of stream or an I/O
    /// error is [`TransportError::LinkLost`].
    pub async fn read_some(&mut self, buf: &mut [u8]) -> Result<usize, TransportError> {
        if buf.is_empty() {
            return Ok(0);
        }
        match self.io.read(buf).await {
            Ok(0) => Err(TransportError::eof(&self.label)),
            Ok(n) => Ok(n),
            Err(e) => Err(TransportError::lost(&self.label, &e)),
        }
    }

    /// Writes all of `bytes` and flushes. An I/O error is [`TransportError::LinkLost`].
    pub async fn send(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        let label = &self.label;
        self.io
            .write_all(bytes)
            .await
            .map_err(|e| TransportError::lost(label, &e))?;
        self.io
            .flush()
            .await
            .map_err(|e| TransportError::lost(label, &e))
    }
}

impl AsyncRead for Link {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        Pin::new(&mut *self.io).poll_read(cx, buf)
    }
}

impl AsyncWrite for Link {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut *self.io).poll_write(cx, buf)
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut *self.io).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut *self.io).poll_shutdown(cx)
    }
}
