//! The clock exchange on `lps/fleet/clock` ([`crate::timesync`]): the fleet answers each query
//! with its clock's reading, taken in the queryable's callback so that no queue sits between
//! the query's arrival and the reading; every other role of a distributed deployment asks
//! [`BURST`] times in quick succession when it starts (and until a fleet answers), then every
//! [`PERIOD`], and tells the fleet its estimate in each query.

use std::sync::Arc;
use std::time::Duration;

use zenoh::Session;
use zenoh::bytes::Encoding;
use zenoh::query::{Query, Queryable};

use super::{Intake, NetError};
use crate::clock::Clock;
use crate::codec::POSTCARD_ENCODING;
use crate::keys::{self, Role};
use crate::messages::{ClockQuery, ClockReply};
use crate::timesync::{Exchange, RoleTime};

/// The counters' stream of the clock queries (fleet) and replies (roles).
pub const CLOCK_STREAM: &str = "clock";
/// Exchanges at start, [`BURST_GAP`] apart, for a first estimate within half a second.
pub const BURST: u32 = 8;
pub const BURST_GAP: Duration = Duration::from_millis(50);
/// Then one exchange every this long.
pub const PERIOD: Duration = Duration::from_secs(1);
/// A query unanswered this long is dropped (no fleet yet, or a cut link).
pub const TIMEOUT: Duration = Duration::from_millis(500);

/// Declare the fleet's clock queryable: each query is answered with `clock`'s reading as the
/// callback takes it, and its payload (a [`ClockQuery`], counted under [`CLOCK_STREAM`] in
/// `intake`) handed to `heard` with that reading. A query without a readable payload is still
/// answered.
pub async fn serve_fleet_clock(
    session: &Session,
    clock: Arc<dyn Clock>,
    intake: Arc<Intake>,
    heard: impl Fn(ClockQuery, u64) + Send + Sync + 'static,
) -> Result<Queryable<()>, NetError> {
    session
        .declare_queryable(keys::FLEET_CLOCK)
        .callback(move |q: Query| {
            let fleet_ns = clock.now_ns();
            reply_now(&q, fleet_ns);
            let asked = q.payload().map(|p| p.to_bytes());
            let key = q.key_expr().as_str();
            match asked {
                Some(bytes) => {
                    if let Some(query) = intake.decode::<ClockQuery>(CLOCK_STREAM, key, &bytes) {
                        heard(query, fleet_ns);
                    }
                }
                None => intake.refuse(CLOCK_STREAM, key, "a clock query without a payload"),
            }
        })
        .await
        .map_err(|e| NetError::declare("queryable", keys::FLEET_CLOCK, e))
}

fn reply_now(q: &Query, fleet_ns: u64) {
    let bytes = match crate::encode(&ClockReply { fleet_ns }) {
        Ok(b) => b,
        Err(e) => {
            tracing::warn!("clock reply not encodable: {e}");
            return;
        }
    };
    let sent = zenoh::Wait::wait(
        q.reply(keys::FLEET_CLOCK, bytes)
            .encoding(Encoding::from(POSTCARD_ENCODING)),
    );
    if let Err(e) = sent {
        tracing::debug!("clock reply failed: {e}");
    }
}

/// The exchanges of one role, stopped when dropped.
#[derive(Debug)]
pub struct ClockSync(tokio::task::JoinHandle<()>);

impl Drop for ClockSync {
    fn drop(&mut self) {
        self.0.abort();
    }
}

/// Exchange with the fleet's clock until the returned [`ClockSync`] is dropped: `clock` is the role's true time (the host clock; the physics' clock in the
/// simulated world), `time` the role's times, which take each exchange. Replies that do not
/// decode are counted under [`CLOCK_STREAM`] in `intake`.
pub fn spawn_clock_sync(
    session: &Session,
    role: Role,
    id: &str,
    clock: Arc<dyn Clock>,
    time: Arc<RoleTime>,
    intake: Arc<Intake>,
) -> ClockSync {
    let (session, id) = (session.clone(), id.to_string());
    ClockSync(tokio::spawn(async move {
        // Quick exchanges for the first estimate, and again when a fleet first answers after a
        // silence; one a period otherwise.
        let (mut taken, mut unanswered): (u32, u32) = (0, 0);
        let host_now = {
            let (clock, time) = (clock.clone(), time.clone());
            move || time.host_ns(clock.now_ns())
        };
        loop {
            let query = ClockQuery {
                role: role.as_str().to_string(),
                id: id.clone(),
                report: time.report(),
            };
            let answered = match exchange(&session, &query, host_now.clone(), &intake).await {
                Some(ex) => match time.add(ex) {
                    Ok(()) => true,
                    Err(e) => {
                        tracing::debug!("clock exchange dropped: {e}");
                        false
                    }
                },
                None => false,
            };
            if answered {
                (taken, unanswered) = (taken.saturating_add(1), 0);
            } else {
                unanswered = unanswered.saturating_add(1);
                if unanswered >= BURST {
                    // A silence: the next fleet to answer gets a burst again.
                    taken = 0;
                }
            }
            let quick = if answered {
                taken < BURST
            } else {
                unanswered < BURST
            };
            let wait = if quick { BURST_GAP } else { PERIOD };
            tokio::time::sleep(wait).await;
        }
    }))
}

/// One exchange: `None` when no fleet answered in time or its reply did not decode. The reply
/// is stamped in Zenoh's callback, as the fleet stamps the query: a task's wake-up after the
/// reply arrived would lengthen the return leg alone, and half of that asymmetry would be
/// taken for clock offset (on a loaded host, tens of microseconds, all of one sign).
async fn exchange(
    session: &Session,
    query: &ClockQuery,
    stamp: impl Fn() -> u64 + Clone + Send + Sync + 'static,
    intake: &Intake,
) -> Option<Exchange> {
    let payload = crate::encode(query).ok()?;
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
    let on_reply = {
        let stamp = stamp.clone();
        move |reply: zenoh::query::Reply| {
            let received_ns = stamp();
            // The receiver is gone only once an answer was taken.
            let _ = tx.send((received_ns, reply));
        }
    };
    let sent_ns = stamp();
    session
        .get(keys::FLEET_CLOCK)
        .payload(payload)
        .encoding(Encoding::from(POSTCARD_ENCODING))
        .timeout(TIMEOUT)
        .callback(on_reply)
        .await
        .ok()?;
    // The callback, and with it the sender, is dropped when the query ends (answered or timed
    // out), which ends this loop.
    while let Some((received_ns, reply)) = rx.recv().await {
        let Ok(sample) = reply.result() else {
            continue;
        };
        let key = sample.key_expr().as_str();
        let bytes = sample.payload().to_bytes();
        if let Some(r) = intake.decode::<ClockReply>(CLOCK_STREAM, key, &bytes) {
            return Some(Exchange {
                sent_ns,
                fleet_ns: r.fleet_ns,
                received_ns,
            });
        }
    }
    None
}
