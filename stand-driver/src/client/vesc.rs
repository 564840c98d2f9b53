//! [`VescClient`]: the host side of the VESC protocol over a link.

use std::time::Duration;

use futures::FutureExt;
use tokio::time::Instant;

use super::ClientError;
use crate::protocol::vesc::{
    Command, FrameDecoder, FwVersion, Reply, Values, decode_reply, encode_command,
};
use crate::transport::Link;

/// Default reply timeout. A full GET_VALUES round trip at 115200 baud takes ≈ 8 ms.
const DEFAULT_TIMEOUT: Duration = Duration::from_millis(200);

/// Diagnostics of a client.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct VescStats {
    /// Frames received that were not the awaited reply, or did not parse.
    pub skipped_frames: u64,
    /// Bytes the framer rejected (noise, bad CRC).
    pub rejected_bytes: u64,
    /// Replies received and used.
    pub replies: u64,
    /// Commands sent.
    pub commands: u64,
}

/// A VESC spoken to over a [`Link`].
#[derive(Debug)]
pub struct VescClient {
    link: Link,
    decoder: FrameDecoder,
    read_buf: Vec<u8>,
    out: Vec<u8>,
    timeout: Duration,
    stats: VescStats,
}

impl VescClient {
    /// A client on `link` with the default 200 ms reply timeout.
    pub fn new(link: Link) -> Self {
        Self {
            link,
            decoder: FrameDecoder::new(),
            read_buf: vec![0; 4096],
            out: Vec::with_capacity(32),
            timeout: DEFAULT_TIMEOUT,
            stats: VescStats::default(),
        }
    }

    /// Sets the reply timeout.
    pub fn with_timeout(mut self, timeout: Duration) -> Self {
        self.timeout = timeout;
        self
    }

    /// The link's label.
    pub fn label(&self) -> &str {
        self.link.label()
    }

    /// Diagnostics so far.
    pub fn stats(&self) -> VescStats {
        VescStats {
            rejected_bytes: self.decoder.rejected_bytes(),
            ..self.stats
        }
    }

    /// Sends one command (no reply awaited).
    pub async fn send(&mut self, cmd: &Command) -> Result<(), ClientError> {
        self.out.clear();
        encode_command(cmd, &mut self.out);
        self.link.send(&self.out).await?;
        self.stats.commands += 1;
        Ok(())
    }

    /// Sends `cmds` in one write (no reply awaited): the commands leave back to back, as a
    /// pipelined control cycle wants them (SET_DUTY, then the request for the next reading).
    pub async fn send_all(&mut self, cmds: &[Command]) -> Result<(), ClientError> {
        self.out.clear();
        for cmd in cmds {
            encode_command(cmd, &mut self.out);
        }
        self.link.send(&self.out).await?;
        self.stats.commands += cmds.len() as u64;
        Ok(())
    }

    /// One pipelined control cycle's write: SET_DUTY(`duty`) and GET_VALUES_SELECTIVE(`mask`)
    /// together, without waiting; collect the reply with [`receive_values_selective`]
    /// (typically at the next tick, while the wire carries it back). With `fresh`, whatever
    /// the link already holds is dropped first as the answer to an abandoned request; pass
    /// `false` while earlier replies are still awaited.
    ///
    /// [`receive_values_selective`]: Self::receive_values_selective
    pub async fn set_duty_and_request(
        &mut self,
        duty: f64,
        mask: u32,
        fresh: bool,
    ) -> Result<(), ClientError> {
        if fresh {
            self.drain_stale()?;
        }
        self.send_all(&[Command::SetDuty(duty), Command::GetValuesSelective { mask }])
            .await
    }

    /// Waits for the next GET_VALUES_SELECTIVE reply (of a request sent earlier) within the
    /// reply timeout; other frames are skipped and counted.
    pub async fn receive_values_selective(&mut self) -> Result<(u32, Values), ClientError> {
        self.receive("GET_VALUES_SELECTIVE", pick_values_selective)
            .await
    }

    /// SET_DUTY (−1..1; armature voltage = duty × input voltage). Feeds the ESC's timeout.
    pub async fn set_duty(&mut self, duty: f64) -> Result<(), ClientError> {
        self.send(&Command::SetDuty(duty)).await
    }

    /// SET_CURRENT, A (0 releases the motor). Feeds the ESC's timeout.
    pub async fn set_current(&mut self, amps: f64) -> Result<(), ClientError> {
        self.send(&Command::SetCurrent(amps)).await
    }

    /// ALIVE: feeds the ESC's timeout without changing the set-point.
    pub async fn alive(&mut self) -> Result<(), ClientError> {
        self.send(&Command::Alive).await
    }

    /// GET_VALUES: every realtime value (the fields the firmware sends).
    pub async fn get_values(&mut self) -> Result<Values, ClientError> {
        self.request(&Command::GetValues, "GET_VALUES", |r| match r {
            Reply::Values(v) => Some(v),
            _ => None,
        })
        .await
    }

    /// GET_VALUES_SELECTIVE: the fields in `mask` (bits of
    /// [`fields`](crate::protocol::vesc::fields)); returns the echoed mask and the values.
    pub async fn get_values_selective(&mut self, mask: u32) -> Result<(u32, Values), ClientError> {
        self.request(
            &Command::GetValuesSelective { mask },
            "GET_VALUES_SELECTIVE",
            pick_values_selective,
        )
        .await
    }

    /// FW_VERSION.
    pub async fn fw_version(&mut self) -> Result<FwVersion, ClientError> {
        self.request(&Command::FwVersion, "FW_VERSION", |r| match r {
            Reply::FwVersion(f) => Some(f),
            _ => None,
        })
        .await
    }

    /// The next GET_VALUES_SELECTIVE reply if it has already arrived; never waits (other
    /// frames are skipped and counted). For a control loop that must not miss its tick.
    pub fn try_receive_values_selective(&mut self) -> Result<Option<(u32, Values)>, ClientError> {
        self.pump()?;
        Ok(self.next_reply(pick_values_selective))
    }

    /// Moves what the link already holds into the framer, without waiting.
    fn pump(&mut self) -> Result<(), ClientError> {
        // Reading is cancel-safe, so polling once and dropping the future loses nothing.
        while let Some(read) = self.link.read_some(&mut self.read_buf).now_or_never() {
            let n = read?;
            let bytes = self.read_buf.get(..n).unwrap_or_default();
            self.decoder.push(bytes);
        }
        Ok(())
    }

    /// The first framed reply `pick` accepts; frames before it are skipped and counted.
    fn next_reply<T>(&mut self, pick: impl Fn(Reply) -> Option<T>) -> Option<T> {
        while let Some(payload) = self.decoder.next_frame() {
            match decode_reply(payload).ok().and_then(&pick) {
                Some(v) => {
                    self.stats.replies += 1;
                    return Some(v);
                }
                None => self.stats.skipped_frames += 1,
            }
        }
        None
    }

    /// Reads what the link already holds (without waiting) and drops every complete
    /// frame in it, counted as skipped.
    fn drain_stale(&mut self) -> Result<(), ClientError> {
        self.pump()?;
        while self.decoder.next_frame().is_some() {
            self.stats.skipped_frames += 1;
        }
        Ok(())
    }

    /// Sends `cmd` and waits for the first reply `pick` accepts; every other frame is
    /// skipped and counted.
    async fn request<T>(
        &mut self,
        cmd: &Command,
        what: &'static str,
        pick: impl Fn(Reply) -> Option<T>,
    ) -> Result<T, ClientError> {
        // Whatever already arrived answers an earlier, abandoned request: stale.
        self.drain_stale()?;
        self.send(cmd).await?;
        self.receive(what, pick).await
    }

    /// Waits for the first reply `pick` accepts; every other frame is skipped and counted.
    async fn receive<T>(
        &mut self,
        what: &'static str,
        pick: impl Fn(Reply) -> Option<T>,
    ) -> Result<T, ClientError> {
        let deadline = Instant::now() + self.timeout;
        loop {
            if let Some(v) = self.next_reply(&pick) {
                return Ok(v);
            }
            let read = tokio::time::timeout_at(deadline, self.link.read_some(&mut self.read_buf));
            match read.await {
                Ok(Ok(n)) => {
                    let bytes = self.read_buf.get(..n).unwrap_or_default();
                    self.decoder.push(bytes);
                }
                Ok(Err(e)) => return Err(e.into()),
                Err(_) => {
                    return Err(ClientError::Timeout {
                        link: self.link.label().to_owned(),
                        what,
                        timeout_ms: self.timeout.as_millis() as u64,
                    });
                }
            }
        }
    }
}

fn pick_values_selective(r: Reply) -> Option<(u32, Values)> {
    match r {
        Reply::ValuesSelective { mask, values } => Some((mask, values)),
        _ => None,
    }
}
