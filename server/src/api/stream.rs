//! `GET /api/stream`: Server-Sent Events with `telemetry` (50 Hz) and `job` events.
//!
//! The server counts the open streams of each session. When the last stream of the session
//! that controls the rig closes (the tab closed, the network dropped) and none reopens within
//! [`GRACE`], the rig stops the motor and disarms. A reload reopens within the grace time.

use std::collections::HashMap;
use std::convert::Infallible;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use axum::Extension;
use axum::extract::State;
use axum::response::sse::{Event, KeepAlive, Sse};
use futures::{Stream, StreamExt};
use tokio_stream::wrappers::BroadcastStream;

use crate::AppState;
use crate::rig::RigHandle;
use crate::security::Session;

/// How long a controlling session may be without a stream before the motor stops.
pub const GRACE: Duration = Duration::from_secs(2);

/// Open SSE streams per session.
#[derive(Debug, Default)]
pub struct StreamTracker {
    open: Mutex<HashMap<String, usize>>,
}

impl StreamTracker {
    /// Number of open streams of `session`.
    pub fn count(&self, session: &str) -> usize {
        self.lock().get(session).copied().unwrap_or(0)
    }

    /// Number of open streams in total.
    pub fn total(&self) -> usize {
        self.lock().values().sum()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<String, usize>> {
        self.open.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn open(self: &Arc<Self>, session: &str, rig: RigHandle) -> StreamGuard {
        *self.lock().entry(session.to_owned()).or_insert(0) += 1;
        StreamGuard {
            tracker: self.clone(),
            session: session.to_owned(),
            rig,
        }
    }
}

/// Decrements the count when the stream is dropped, and arms the grace timer at zero.
struct StreamGuard {
    tracker: Arc<StreamTracker>,
    session: String,
    rig: RigHandle,
}

impl Drop for StreamGuard {
    fn drop(&mut self) {
        let now_zero = {
            let mut g = self.tracker.lock();
            let n = g.entry(self.session.clone()).or_insert(1);
            *n = n.saturating_sub(1);
            let zero = *n == 0;
            if zero {
                g.remove(&self.session);
            }
            zero
        };
        if !now_zero {
            return;
        }
        let Ok(rt) = tokio::runtime::Handle::try_current() else {
            return;
        };
        let tracker = self.tracker.clone();
        let session = self.session.clone();
        let rig = self.rig.clone();
        rt.spawn(async move {
            tokio::time::sleep(GRACE).await;
            if tracker.count(&session) == 0 {
                rig.session_gone(&session).await;
            }
        });
    }
}

/// `GET /api/stream`.
pub async fn stream(
    State(state): State<AppState>,
    Extension(s): Extension<Session>,
) -> Sse<impl Stream<Item = Result<Event, Infallible>>> {
    let guard = state.streams.open(&s.0, state.rig.clone());
    let telemetry = BroadcastStream::new(state.rig.subscribe()).filter_map(|m| async move {
        // A lagging client skips records: the gap shows in `seq`.
        let t = m.ok()?;
        Event::default().event("telemetry").json_data(t).ok()
    });
    let jobs = BroadcastStream::new(state.jobs.subscribe()).filter_map(|m| async move {
        let j = m.ok()?;
        Event::default().event("job").json_data(j).ok()
    });
    // Jobs already running are announced first, so a reloaded page picks them up.
    let snapshot: Vec<Event> = state
        .jobs
        .active()
        .into_iter()
        .filter_map(|j| Event::default().event("job").json_data(j).ok())
        .collect();
    let merged = futures::stream::iter(snapshot)
        .chain(futures::stream::select(telemetry, jobs))
        .map(move |e| {
            let _keep = &guard;
            Ok(e)
        });
    Sse::new(merged).keep_alive(KeepAlive::new().interval(Duration::from_secs(10)))
}
