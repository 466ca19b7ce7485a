//! The declarations and sends every role makes: publishers (express, optionally at real-time
//! priority), puts, queryables (a fixed JSON document, or queries handed to the role), JSON and
//! error replies, the liveliness token, and bounded queries.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use zenoh::Session;
use zenoh::bytes::Encoding;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::query::{Query, Queryable};

use super::{Intake, NetError};
use crate::codec::{JSON_ENCODING, JsonMessage, POSTCARD_ENCODING, WireMessage};
use crate::keys::{self, Role};
use crate::messages::AgentCounters;

/// How a publisher's messages travel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Urgency {
    /// Sent at once, not batched (observations, ground truth).
    Express,
    /// Express, at real-time priority, dropped rather than queued when the link is congested:
    /// a late wheel message is worse than a lost one (odometry, setpoints).
    RealTime,
    /// Large and droppable, at low priority, batched (camera frames): never in the way of the
    /// pipeline's own messages.
    Bulk,
}

/// Declare a postcard publisher on `key`.
pub async fn publisher(
    session: &Session,
    key: String,
    urgency: Urgency,
) -> Result<Publisher<'static>, NetError> {
    let builder = session
        .declare_publisher(key.clone())
        .encoding(Encoding::from(POSTCARD_ENCODING))
        .express(true);
    let declared = match urgency {
        Urgency::Express => builder.await,
        Urgency::Bulk => {
            builder
                .express(false)
                .congestion_control(CongestionControl::Drop)
                .priority(Priority::DataLow)
                .await
        }
        Urgency::RealTime => {
            builder
                .congestion_control(CongestionControl::Drop)
                .priority(Priority::RealTime)
                .await
        }
    };
    declared.map_err(|e| NetError::declare("publisher", &key, e))
}

/// Whether anyone subscribes to `publisher`'s key, kept up to date by Zenoh for as long as the
/// returned listener lives (a publisher of large data sends only while it is watched).
/// Undeclare (or drop) the listener before the publisher, and both before the session closes: a
/// publisher undeclared first takes its listeners with it, and the listener's own undeclaration
/// then fails (Zenoh logs `ERROR ... Unable to find MatchingListener`).
pub async fn watched(
    publisher: &Publisher<'_>,
) -> Result<(Arc<AtomicBool>, zenoh::matching::MatchingListener<()>), NetError> {
    let flag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    let listener = publisher
        .matching_listener()
        .callback(move |s| f.store(s.matching(), Ordering::Relaxed))
        .await
        .map_err(|e| NetError::declare("matching listener", publisher.key_expr().as_str(), e))?;
    Ok((flag, listener))
}

/// Encode `msg` (postcard) and put it on `publisher`.
pub async fn publish<T: WireMessage>(publisher: &Publisher<'_>, msg: &T) -> Result<(), NetError> {
    let key = || publisher.key_expr().as_str().to_string();
    let bytes = crate::codec::encode(msg).map_err(|e| NetError::Encode {
        key: key(),
        message: e.to_string(),
    })?;
    publisher.put(bytes).await.map_err(|e| NetError::Put {
        key: key(),
        message: e.to_string(),
    })
}

/// Encode `msg` (postcard) and put it on `key` without a declared publisher (occasional
/// messages on many keys, such as the fleet's predictions).
pub async fn put<T: WireMessage>(session: &Session, key: &str, msg: &T) -> Result<(), NetError> {
    let bytes = crate::codec::encode(msg).map_err(|e| NetError::Encode {
        key: key.to_string(),
        message: e.to_string(),
    })?;
    session
        .put(key, bytes)
        .encoding(Encoding::from(POSTCARD_ENCODING))
        .await
        .map_err(|e| NetError::Put {
            key: key.to_string(),
            message: e.to_string(),
        })
}

/// Declare a queryable on `key` that answers every query with the JSON document `json`
/// (a camera file, a beacon advert). The reply is local to the query: it does not wait on the
/// network, so it is sent from the callback.
pub async fn serve_json(
    session: &Session,
    key: String,
    json: Vec<u8>,
) -> Result<Queryable<()>, NetError> {
    let reply_key = key.clone();
    session
        .declare_queryable(key.clone())
        .callback(move |q| reply_json_now(&q, &reply_key, json.clone()))
        .await
        .map_err(|e| NetError::declare("queryable", &key, e))
}

/// Declare a queryable on `key` answering each query with `intake`'s counters as they are then
/// ([`AgentCounters`] of `role` and `id`, JSON).
pub async fn serve_counters(
    session: &Session,
    key: String,
    role: Role,
    id: &str,
    intake: Arc<Intake>,
) -> Result<Queryable<()>, NetError> {
    let (reply_key, role, id) = (key.clone(), role.as_str().to_string(), id.to_string());
    session
        .declare_queryable(key.clone())
        .callback(move |q| {
            let msg = AgentCounters {
                role: role.clone(),
                id: id.clone(),
                counters: intake.counters(),
            };
            match crate::codec::encode_json(&msg) {
                Ok(bytes) => reply_json_now(&q, &reply_key, bytes),
                Err(e) => reply_error(&q, &e.to_string()),
            }
        })
        .await
        .map_err(|e| NetError::declare("queryable", &key, e))
}

/// Declare a queryable on `key` answering each query with the message `now` gives then, JSON
/// (an edge's frame source's state). `now` runs in Zenoh's callback: it only reads memory.
pub async fn serve_json_of<T: JsonMessage>(
    session: &Session,
    key: String,
    now: impl Fn() -> T + Send + Sync + 'static,
) -> Result<Queryable<()>, NetError> {
    let reply_key = key.clone();
    session
        .declare_queryable(key.clone())
        .callback(move |q| match crate::codec::encode_json(&now()) {
            Ok(bytes) => reply_json_now(&q, &reply_key, bytes),
            Err(e) => reply_error(&q, &e.to_string()),
        })
        .await
        .map_err(|e| NetError::declare("queryable", &key, e))
}

/// Declare a queryable on `key_expr` that hands each query to `handle` (which must not make
/// network calls: queue the query instead).
pub async fn queryable(
    session: &Session,
    key_expr: &str,
    handle: impl Fn(Query) + Send + Sync + 'static,
) -> Result<Queryable<()>, NetError> {
    session
        .declare_queryable(key_expr)
        .callback(handle)
        .await
        .map_err(|e| NetError::declare("queryable", key_expr, e))
}

/// Answer `query` with `msg` in JSON on `key`; a failure is logged (the client times out).
pub async fn reply_json<T: JsonMessage>(query: &Query, key: &str, msg: &T) {
    match crate::codec::encode_json(msg) {
        Ok(bytes) => {
            let sent = query
                .reply(key, bytes)
                .encoding(Encoding::from(JSON_ENCODING))
                .await;
            if let Err(e) = sent {
                tracing::debug!("reply on {key} failed: {e}");
            }
        }
        Err(e) => tracing::warn!("reply on {key} not encodable: {e}"),
    }
}

/// Answer `query` with the JSON `bytes` on `key` from inside a queryable's callback (local to
/// the query); a failure is logged (the client times out).
fn reply_json_now(query: &Query, key: &str, bytes: Vec<u8>) {
    let sent = zenoh::Wait::wait(
        query
            .reply(key, bytes)
            .encoding(Encoding::from(JSON_ENCODING)),
    );
    if let Err(e) = sent {
        tracing::debug!("reply on {key} failed: {e}");
    }
}

/// Answer `query` with an error saying `reason`, so the client learns at once why it gets no
/// data instead of waiting for its timeout. Sent from a callback too (local to the query).
pub fn reply_error(query: &Query, reason: &str) {
    let sent = zenoh::Wait::wait(query.reply_err(reason.as_bytes().to_vec()));
    if let Err(e) = sent {
        tracing::debug!("error reply on {} failed: {e}", query.key_expr());
    }
}

/// Declare the liveliness token `lps/alive/{role}/{id}`.
pub async fn token(session: &Session, role: Role, id: &str) -> Result<LivelinessToken, NetError> {
    let key = keys::alive(role, id);
    session
        .liveliness()
        .declare_token(key.clone())
        .await
        .map_err(|e| NetError::declare("liveliness token", &key, e))
}

/// Query `selector` and hand every reply's key and payload to `handle`, until the replies end
/// or `timeout` passes. Error replies are skipped.
pub async fn get_each(
    session: &Session,
    selector: &str,
    timeout: Duration,
    mut handle: impl FnMut(&str, &[u8]),
) -> Result<(), NetError> {
    let replies = session
        .get(selector)
        .timeout(timeout)
        .await
        .map_err(|e| NetError::Get {
            selector: selector.to_string(),
            message: e.to_string(),
        })?;
    while let Ok(reply) = replies.recv_async().await {
        if let Ok(sample) = reply.result() {
            handle(sample.key_expr().as_str(), &sample.payload().to_bytes());
        }
    }
    Ok(())
}

/// Subscribe to `key_expr`, decode every payload as a `T` (postcard) through `intake` under
/// `stream`, and hand each good message with its key to `handle`. Runs on Zenoh's runtime: the
/// handler must not make network calls (queue the message instead).
pub async fn subscribe<T, F>(
    session: &Session,
    key_expr: &str,
    stream: &'static str,
    intake: &Arc<Intake>,
    handle: F,
) -> Result<Subscriber<()>, NetError>
where
    T: WireMessage + Send + 'static,
    F: Fn(&str, T) + Send + Sync + 'static,
{
    subscribe_with(session, key_expr, intake, handle, move |i, k, b| {
        i.decode::<T>(stream, k, b)
    })
    .await
}

/// [`subscribe`] for a message that names its camera or robot: one whose payload names another
/// than its key is refused by the intake ([`Intake::decode_owned`]) before `handle` sees it.
pub async fn subscribe_owned<T, F>(
    session: &Session,
    key_expr: &str,
    stream: &'static str,
    intake: &Arc<Intake>,
    owner: fn(&T) -> crate::keys::Owner<'_>,
    handle: F,
) -> Result<Subscriber<()>, NetError>
where
    T: WireMessage + Send + 'static,
    F: Fn(&str, T) + Send + Sync + 'static,
{
    subscribe_with(session, key_expr, intake, handle, move |i, k, b| {
        i.decode_owned::<T>(stream, k, b, owner)
    })
    .await
}

/// [`subscribe`] for JSON messages.
pub async fn subscribe_json<T, F>(
    session: &Session,
    key_expr: &str,
    stream: &'static str,
    intake: &Arc<Intake>,
    handle: F,
) -> Result<Subscriber<()>, NetError>
where
    T: JsonMessage + Send + 'static,
    F: Fn(&str, T) + Send + Sync + 'static,
{
    subscribe_with(session, key_expr, intake, handle, move |i, k, b| {
        i.decode_json::<T>(stream, k, b)
    })
    .await
}

async fn subscribe_with<T, F, D>(
    session: &Session,
    key_expr: &str,
    intake: &Arc<Intake>,
    handle: F,
    decode: D,
) -> Result<Subscriber<()>, NetError>
where
    T: Send + 'static,
    F: Fn(&str, T) + Send + Sync + 'static,
    D: Fn(&Intake, &str, &[u8]) -> Option<T> + Send + Sync + 'static,
{
    let intake = intake.clone();
    session
        .declare_subscriber(key_expr)
        .callback(move |s| {
            let key = s.key_expr().as_str();
            if let Some(msg) = decode(&intake, key, &s.payload().to_bytes()) {
                handle(key, msg);
            }
        })
        .await
        .map_err(|e| NetError::declare("subscriber", key_expr, e))
}
