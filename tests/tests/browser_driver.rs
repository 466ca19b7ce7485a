//! The headless-Chromium driver of `lps_tests::browser` against a page served here: evaluation,
//! exceptions, clicks, drags, the console's errors and screenshots. Without a Chromium this
//! fails with the launch error (CI installs one).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::{BufRead, BufReader, Write};
use std::net::TcpListener;
use std::time::Duration;

use lps_tests::browser::Browser;
use serde_json::json;

/// A full-window pad recording the mouse, and a function that logs an error when called.
const PAGE: &str = r#"<!doctype html>
<html><head><meta charset="utf-8"><link rel="icon" href="data:,">
<style>html, body { margin: 0; padding: 0 } #pad { width: 100vw; height: 100vh }</style>
</head><body><div id="pad"></div><script>
window.clicks = []; window.downs = []; window.ups = []; window.heldMoves = 0;
addEventListener('click', e => clicks.push([e.clientX, e.clientY]));
addEventListener('mousedown', e => downs.push([e.clientX, e.clientY]));
addEventListener('mouseup', e => ups.push([e.clientX, e.clientY]));
addEventListener('mousemove', e => { if (e.buttons & 1) heldMoves++; });
function boom() { console.error('boom'); }
</script></body></html>"#;

/// Serves [`PAGE`] for any request on a loopback port, from a thread; returns its URL.
fn serve_page() -> String {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}/", listener.local_addr().unwrap());
    std::thread::spawn(move || {
        for stream in listener.incoming() {
            let Ok(mut stream) = stream else { continue };
            let mut reader = BufReader::new(stream.try_clone().unwrap());
            let mut line = String::new();
            while reader.read_line(&mut line).is_ok_and(|n| n > 0) && line != "\r\n" {
                line.clear();
            }
            let reply = format!(
                "HTTP/1.1 200 OK\r\nContent-Type: text/html; charset=utf-8\r\n\
                 Content-Length: {}\r\nConnection: close\r\n\r\n{PAGE}",
                PAGE.len()
            );
            let _ = stream.write_all(reply.as_bytes());
        }
    });
    url
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn drives_a_headless_chromium() {
    let url = serve_page();
    let browser = Browser::launch(800, 600)
        .await
        .unwrap_or_else(|e| panic!("{e}"));
    let mut page = browser.open(&url).await.unwrap_or_else(|e| panic!("{e}"));

    assert_eq!(page.eval("1 + 2").await.unwrap(), json!(3));
    assert_eq!(
        page.eval("Promise.resolve('later')").await.unwrap(),
        json!("later")
    );
    assert_eq!(page.eval("undefined").await.unwrap(), json!(null));
    assert_eq!(page.eval("location.href").await.unwrap(), json!(url));

    page.click(10.0, 20.0).await.unwrap();
    assert_eq!(page.eval("clicks").await.unwrap(), json!([[10, 20]]));

    page.eval("downs = []; ups = []; heldMoves = 0")
        .await
        .unwrap();
    page.drag((100.0, 100.0), (300.0, 250.0)).await.unwrap();
    assert_eq!(page.eval("downs").await.unwrap(), json!([[100, 100]]));
    assert_eq!(page.eval("ups").await.unwrap(), json!([[300, 250]]));
    let held = page.eval("heldMoves").await.unwrap();
    assert!(
        held.as_u64().unwrap() >= 4,
        "moves with the button held: {held}"
    );

    assert_eq!(page.console_errors(), Vec::<String>::new());
    page.eval("boom()").await.unwrap();
    let errors = page.console_errors();
    assert!(errors.iter().any(|e| e.contains("boom")), "{errors:?}");

    let thrown = page.eval("throw new Error('kaput')").await.unwrap_err();
    assert!(thrown.0.contains("kaput"), "{thrown}");
    page.eval("setTimeout(() => { throw new Error('uncaught later') }, 0)")
        .await
        .unwrap();
    page.wait_for(
        "new Promise(r => setTimeout(() => r(true), 100))",
        Duration::from_secs(5),
    )
    .await
    .unwrap();
    let errors = page.console_errors();
    assert!(
        errors.iter().any(|e| e.contains("uncaught later")),
        "{errors:?}"
    );

    page.eval("setTimeout(() => { window.ready = 'yes' }, 300)")
        .await
        .unwrap();
    let ready = page
        .wait_for("window.ready", Duration::from_secs(5))
        .await
        .unwrap();
    assert_eq!(ready, json!("yes"));
    let late = page
        .wait_for("window.never", Duration::from_millis(200))
        .await
        .unwrap_err();
    assert!(late.0.contains("window.never"), "{late}");

    let png = page.screenshot_png().await.unwrap();
    assert!(
        png.starts_with(b"\x89PNG\r\n\x1a\n"),
        "not a PNG: {:?}",
        &png[..png.len().min(8)]
    );
}
