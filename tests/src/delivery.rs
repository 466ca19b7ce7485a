//! What a router lets through: a session's inbox under `lps/**`, and whether a put reached it
//! (the router tests, TCP and TLS).
#![allow(clippy::unwrap_used)]

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use zenoh::Session;

/// Everything a session receives, as (key, payload).
pub type Inbox = Arc<Mutex<Vec<(String, String)>>>;

/// What `session` receives under `lps/**`.
pub async fn listen(session: &Session) -> (Inbox, zenoh::pubsub::Subscriber<()>) {
    let inbox: Inbox = Arc::default();
    let sub = subscribe(session, "lps/**", inbox.clone()).await;
    (inbox, sub)
}

/// What `session` receives on each of `keys`, into one inbox.
pub async fn listen_on(
    session: &Session,
    keys: &[&str],
) -> (Inbox, Vec<zenoh::pubsub::Subscriber<()>>) {
    let inbox: Inbox = Arc::default();
    let mut subs = Vec::new();
    for key in keys {
        subs.push(subscribe(session, key, inbox.clone()).await);
    }
    (inbox, subs)
}

async fn subscribe(session: &Session, key: &str, sink: Inbox) -> zenoh::pubsub::Subscriber<()> {
    session
        .declare_subscriber(key.to_string())
        .callback(move |s| {
            sink.lock().unwrap().push((
                s.key_expr().to_string(),
                s.payload().try_to_string().unwrap_or_default().to_string(),
            ))
        })
        .await
        .unwrap()
}

/// Put a tagged payload on `key` from `from`, then a marker on a key `from` may put; once the
/// marker has arrived in `inbox` (another session's: one session's puts reach a subscriber in
/// order), whether the payload did.
pub async fn delivered(from: &Session, key: &str, marker_key: &str, inbox: &Inbox) -> bool {
    let tag = format!("{key}@{:?}", Instant::now());
    from.put(key, tag.clone()).await.unwrap();
    let marker = format!("marker {tag}");
    from.put(marker_key, marker.clone()).await.unwrap();
    let t0 = Instant::now();
    loop {
        {
            let got = inbox.lock().unwrap();
            if got.iter().any(|(_, p)| *p == marker) {
                return got.iter().any(|(k, p)| k == key && *p == tag);
            }
        }
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "the marker on {marker_key} never arrived"
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}
