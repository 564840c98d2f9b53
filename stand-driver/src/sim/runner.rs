//! [`VirtualRig`]: serves one [`Rig`] on two links (the rig board and the ESC) in real time.
//!
//! Each link gets its own thread running a current-thread tokio runtime, so the rig works
//! the same whether the caller is async or not, and pacing can sleep precisely without
//! stalling anybody else. Both threads share the rig behind one mutex; the physics is
//! advanced lazily to the wall-clock time (measured from [`VirtualRig::spawn`]) whenever a
//! link touches it, and every millisecond on the board link to stream its samples.
//!
//! A link is either an in-process `tokio::io::duplex` pair ([`VirtualRig::connect_esc`],
//! [`VirtualRig::connect_board`]) or a pseudo-terminal ([`VirtualRig::serve_esc_pty`],
//! [`VirtualRig::serve_board_pty`]). A new connection to a port replaces the previous one
//! (which then sees end of stream), like re-plugging a cable.

use std::io;
use std::path::PathBuf;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use tokio::io::{AsyncReadExt, AsyncWrite, AsyncWriteExt, DuplexStream};
use tokio::sync::mpsc;

use super::SimError;
use super::pace::Pacer;
use super::pty::{PtyIo, PtyPair, is_hangup};
use super::rig::{Rig, RigConfig};
use super::truth::TrueParams;
use crate::transport::Link;

/// Bytes buffered in each direction of an in-process link.
const DUPLEX_BUFFER: usize = 64 * 1024;
/// Output that cannot be written for this long is dropped (nobody is reading).
const WRITE_STALL: Duration = Duration::from_millis(200);
/// Period at which an idle link keeps the physics current.
const IDLE_TICK: Duration = Duration::from_millis(50);
/// Bytes released per paced write: a VESC reply or a rig-board line arrives whole, when its
/// last byte would have (the host cannot use part of a frame).
const PACE_CHUNK: usize = 96;

/// Baud rates at which the links are paced (bytes no faster than baud / 10 per second).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pacing {
    /// ESC link, baud (the VESC UART default is 115200).
    pub esc_baud: u32,
    /// Rig-board link, baud (the protocol is sized for 921600).
    pub board_baud: u32,
}

/// How to run a virtual rig.
#[derive(Debug, Clone, PartialEq)]
pub struct VirtualRigConfig {
    /// The rig.
    pub rig: RigConfig,
    /// Pacing of the links; `None` delivers bytes as fast as the host takes them.
    pub pacing: Option<Pacing>,
}

impl VirtualRigConfig {
    /// A preset rig (`15x8`, `21x10`) seeded with `seed`, unpaced.
    pub fn preset(name: &str, seed: u64) -> Result<Self, SimError> {
        let rig = RigConfig::preset(name, seed).ok_or_else(|| SimError::UnknownPreset {
            name: name.to_owned(),
        })?;
        Ok(Self { rig, pacing: None })
    }
}

/// One of the rig's two links.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Port {
    /// The VESC's UART.
    Esc,
    /// The rig board's UART.
    Board,
}

enum Endpoint {
    Duplex(DuplexStream),
    Pty(PtyPair),
}

enum Conn {
    Duplex(DuplexStream),
    Pty(PtyIo),
}

impl Conn {
    async fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        match self {
            Conn::Duplex(d) => d.read(buf).await,
            Conn::Pty(p) => p.read(buf).await,
        }
    }

    async fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        match self {
            Conn::Duplex(d) => write_flush(d, bytes).await,
            Conn::Pty(p) => write_flush(p, bytes).await,
        }
    }

    fn discard_unread(&self) {
        if let Conn::Pty(p) = self {
            p.discard_unread();
        }
    }
}

async fn write_flush<W: AsyncWrite + Unpin>(w: &mut W, bytes: &[u8]) -> io::Result<()> {
    w.write_all(bytes).await?;
    w.flush().await
}

struct Shared {
    rig: Mutex<Rig>,
    epoch: Instant,
}

impl Shared {
    fn now_s(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }

    fn lock(&self) -> MutexGuard<'_, Rig> {
        // A panic elsewhere while holding the lock leaves a usable rig: keep serving.
        self.rig.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// A running virtual rig. Dropping it stops the service threads and closes the links.
pub struct VirtualRig {
    shared: Arc<Shared>,
    esc_tx: mpsc::UnboundedSender<Endpoint>,
    board_tx: mpsc::UnboundedSender<Endpoint>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl std::fmt::Debug for VirtualRig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VirtualRig")
            .field("now_s", &self.shared.now_s())
            .finish_non_exhaustive()
    }
}

impl VirtualRig {
    /// Starts the rig (simulated time 0 is now) and its two service threads. Nothing is
    /// connected yet: use `connect_*` or `serve_*_pty`.
    pub fn spawn(cfg: VirtualRigConfig) -> Result<Self, SimError> {
        let shared = Arc::new(Shared {
            rig: Mutex::new(Rig::new(cfg.rig)),
            epoch: Instant::now(),
        });
        let (esc_tx, esc_rx) = mpsc::unbounded_channel();
        let (board_tx, board_rx) = mpsc::unbounded_channel();
        let mut threads = Vec::new();
        for (port, rx, baud) in [
            (Port::Esc, esc_rx, cfg.pacing.map(|p| p.esc_baud)),
            (Port::Board, board_rx, cfg.pacing.map(|p| p.board_baud)),
        ] {
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .map_err(SimError::Runtime)?;
            let shared = Arc::clone(&shared);
            let name = match port {
                Port::Esc => "virtual-esc",
                Port::Board => "virtual-rig-board",
            };
            let handle = std::thread::Builder::new()
                .name(name.to_owned())
                .spawn(move || rt.block_on(serve(port, shared, rx, baud)))
                .map_err(SimError::Runtime)?;
            threads.push(handle);
        }
        Ok(Self {
            shared,
            esc_tx,
            board_tx,
            threads,
        })
    }

    /// Spawns a preset rig (see [`VirtualRigConfig::preset`]).
    pub fn preset(name: &str, seed: u64) -> Result<Self, SimError> {
        Self::spawn(VirtualRigConfig::preset(name, seed)?)
    }

    fn sender(&self, port: Port) -> &mpsc::UnboundedSender<Endpoint> {
        match port {
            Port::Esc => &self.esc_tx,
            Port::Board => &self.board_tx,
        }
    }

    /// An in-process link to `port` (replacing any previous connection to it).
    pub fn connect(&self, port: Port) -> Result<Link, SimError> {
        let (host, device) = tokio::io::duplex(DUPLEX_BUFFER);
        self.sender(port)
            .send(Endpoint::Duplex(device))
            .map_err(|_| SimError::Stopped)?;
        let label = match port {
            Port::Esc => "virtual:esc",
            Port::Board => "virtual:rig",
        };
        Ok(Link::new(label, host))
    }

    /// An in-process link to the ESC.
    pub fn connect_esc(&self) -> Result<Link, SimError> {
        self.connect(Port::Esc)
    }

    /// An in-process link to the rig board.
    pub fn connect_board(&self) -> Result<Link, SimError> {
        self.connect(Port::Board)
    }

    /// Serves `port` on a new pseudo-terminal and returns the slave path to open.
    pub fn serve_pty(&self, port: Port) -> Result<PathBuf, SimError> {
        let pair = PtyPair::open()?;
        let path = pair.path().to_path_buf();
        self.sender(port)
            .send(Endpoint::Pty(pair))
            .map_err(|_| SimError::Stopped)?;
        Ok(path)
    }

    /// Serves the ESC on a new pseudo-terminal; returns its slave path.
    pub fn serve_esc_pty(&self) -> Result<PathBuf, SimError> {
        self.serve_pty(Port::Esc)
    }

    /// Serves the rig board on a new pseudo-terminal; returns its slave path.
    pub fn serve_board_pty(&self) -> Result<PathBuf, SimError> {
        self.serve_pty(Port::Board)
    }

    /// Simulated (= wall-clock) time since spawn, s.
    pub fn now_s(&self) -> f64 {
        self.shared.now_s()
    }

    /// The true parameters.
    pub fn truth(&self) -> TrueParams {
        self.shared.lock().truth()
    }

    /// Runs `f` on the rig, first advanced to the present time (to inspect the ESC's last
    /// command, the bench's speed, or to jam the rotor in a test).
    pub fn with_rig<R>(&self, f: impl FnOnce(&mut Rig) -> R) -> R {
        let now = self.shared.now_s();
        let mut rig = self.shared.lock();
        rig.advance_to(now);
        f(&mut rig)
    }

    /// Stops the service threads and waits for them; the links see end of stream.
    pub fn shutdown(mut self) {
        self.stop();
    }

    fn stop(&mut self) {
        // Closing the channels ends the service loops.
        let (dead_esc, _) = mpsc::unbounded_channel();
        let (dead_board, _) = mpsc::unbounded_channel();
        self.esc_tx = dead_esc;
        self.board_tx = dead_board;
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl Drop for VirtualRig {
    fn drop(&mut self) {
        self.stop();
    }
}

enum Event {
    Endpoint(Option<Endpoint>),
    Read(io::Result<usize>),
    Tick,
    /// Paced output has reached the far end of the line.
    Delivered,
}

/// Output on its way down a paced line: each chunk is handed over when its last byte has
/// left, while the thread goes on taking input (a UART is full duplex: a reply goes out as
/// the next command comes in).
#[derive(Debug, Default)]
struct Outbox {
    queue: std::collections::VecDeque<(f64, Vec<u8>)>,
}

impl Outbox {
    /// Queues `bytes` behind what is on the line, from `now_s`.
    fn push(&mut self, pacer: &mut Pacer, now_s: f64, bytes: &[u8]) {
        for chunk in bytes.chunks(PACE_CHUNK) {
            let done = pacer.schedule(now_s, chunk.len());
            self.queue.push_back((done, chunk.to_vec()));
        }
    }

    /// When the next chunk is due.
    fn next_due(&self) -> Option<f64> {
        self.queue.front().map(|(t, _)| *t)
    }

    /// Hands over every chunk due by now; false if the connection stalled (then the rest
    /// is dropped, like a UART with no listener).
    async fn deliver(&mut self, shared: &Shared, conn: Option<&mut Conn>) -> bool {
        let Some(c) = conn else {
            self.queue.clear();
            return true;
        };
        while let Some((due, _)) = self.queue.front() {
            if *due > shared.now_s() {
                break;
            }
            let Some((_, chunk)) = self.queue.pop_front() else {
                break;
            };
            if !matches!(
                tokio::time::timeout(WRITE_STALL, c.write_all(&chunk)).await,
                Ok(Ok(()))
            ) {
                self.queue.clear();
                c.discard_unread();
                return false;
            }
        }
        true
    }

    /// Sleeps until `t_s`, handing over the chunks that fall due on the way.
    async fn wait_until(&mut self, shared: &Shared, conn: &mut Option<Conn>, t_s: f64) {
        while let Some(due) = self.next_due().filter(|d| *d < t_s) {
            sleep_until(shared, due).await;
            self.deliver(shared, conn.as_mut()).await;
        }
        sleep_until(shared, t_s).await;
    }
}

/// Time the pacer spins instead of sleeping: a thread's sleep overshoots by the kernel's
/// timer slack (50 µs by default) plus the wake-up, several times per cycle.
const SPIN_S: f64 = 100e-6;

/// Sleeps until `t_s` on the shared clock: tokio's timer for the bulk, a short blocking
/// sleep for the sub-millisecond rest and a spin for the last [`SPIN_S`] (this thread
/// serves only one link).
async fn sleep_until(shared: &Shared, t_s: f64) {
    let remaining = t_s - shared.now_s();
    if remaining <= 0.0 {
        return;
    }
    if remaining > 0.002 {
        tokio::time::sleep(Duration::from_secs_f64(remaining - 0.0015)).await;
    }
    let rest = t_s - shared.now_s() - SPIN_S;
    if rest > 0.0 {
        std::thread::sleep(Duration::from_secs_f64(rest));
    }
    while shared.now_s() < t_s {
        std::hint::spin_loop();
    }
}

async fn serve(
    port: Port,
    shared: Arc<Shared>,
    mut rx: mpsc::UnboundedReceiver<Endpoint>,
    baud: Option<u32>,
) {
    let mut conn: Option<Conn> = None;
    let mut fast = tokio::time::interval(Duration::from_millis(1));
    fast.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut slow = tokio::time::interval(IDLE_TICK);
    slow.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut pace_in = baud.map(Pacer::new);
    let mut pace_out = baud.map(Pacer::new);
    let mut buf = vec![0u8; 4096];
    let mut out = Vec::new();
    let mut outbox = Outbox::default();
    loop {
        // A streaming or armed board needs time to pass every millisecond (samples, the PWM
        // watchdog); otherwise the physics is kept current at a slow pace, so that a
        // request after a long idle does not have hours of steps to catch up.
        let ticking = port == Port::Board && shared.lock().board_active();
        let event = tokio::select! {
            ep = rx.recv() => Event::Endpoint(ep),
            r = async {
                match conn.as_mut() {
                    Some(c) => c.read(&mut buf).await,
                    None => std::future::pending().await,
                }
            } => Event::Read(r),
            _ = fast.tick(), if ticking => Event::Tick,
            _ = slow.tick() => Event::Tick,
            _ = sleep_until(&shared, outbox.next_due().unwrap_or(0.0)),
                if outbox.next_due().is_some() => Event::Delivered,
        };
        match event {
            Event::Endpoint(None) => return,
            Event::Endpoint(Some(ep)) => {
                conn = match ep {
                    Endpoint::Duplex(d) => Some(Conn::Duplex(d)),
                    // Registration fails only if the runtime is gone; skip that endpoint.
                    Endpoint::Pty(p) => p.into_io().ok().map(Conn::Pty),
                };
                continue;
            }
            Event::Read(Ok(0)) => {
                conn = None;
                continue;
            }
            Event::Read(Ok(n)) => {
                let mut now = shared.now_s();
                if let Some(p) = pace_in.as_mut() {
                    now = p.schedule(now, n);
                    outbox.wait_until(&shared, &mut conn, now).await;
                }
                let bytes = buf.get(..n).unwrap_or(&[]);
                let mut rig = shared.lock();
                match port {
                    Port::Esc => rig.feed_esc(now, bytes, &mut out),
                    Port::Board => rig.feed_board(now, bytes, &mut out),
                }
            }
            Event::Read(Err(e)) if is_hangup(&e) => {
                // No client on the pty: wait for one.
                tokio::time::sleep(Duration::from_millis(50)).await;
                continue;
            }
            Event::Read(Err(_)) => {
                conn = None;
                continue;
            }
            Event::Delivered => {
                outbox.deliver(&shared, conn.as_mut()).await;
                continue;
            }
            Event::Tick => {
                let now = shared.now_s();
                let mut rig = shared.lock();
                rig.advance_to(now);
                if port == Port::Board {
                    rig.take_board_output(&mut out);
                }
            }
        }
        if out.is_empty() {
            continue;
        }
        match (pace_out.as_mut(), conn.as_mut()) {
            (Some(p), Some(_)) => outbox.push(p, shared.now_s(), &out),
            (None, Some(c)) => {
                if !matches!(
                    tokio::time::timeout(WRITE_STALL, c.write_all(&out)).await,
                    Ok(Ok(()))
                ) {
                    // Nobody reads: drop what is queued, like a UART with no listener.
                    c.discard_unread();
                }
            }
            (_, None) => {}
        }
        out.clear();
    }
}
