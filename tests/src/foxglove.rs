//! For the Foxglove tests: a check of a JSON message against Foxglove's JSON Schema (the subset
//! its schemas use: objects and their properties, arrays, numbers, integers with bounds,
//! strings, booleans, enums), and a client of Foxglove's WebSocket protocol.

use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

/// Whether `value` is what `schema` describes: every property the schema names is present with
/// its type (recursively), none it does not name; an error names the first path that is not.
pub fn conforms(schema: &Value, value: &Value) -> Result<(), String> {
    at(schema, value, "$")
}

fn at(schema: &Value, value: &Value, path: &str) -> Result<(), String> {
    if let Some(options) = schema["oneOf"].as_array().or(schema["anyOf"].as_array()) {
        return if options.iter().any(|s| at(s, value, path).is_ok()) {
            Ok(())
        } else {
            Err(format!("{path}: {value} is none of the schema's options"))
        };
    }
    if let Some(c) = schema.get("const")
        && c != value
    {
        return Err(format!("{path}: {value} is not {c}"));
    }
    if let Some(allowed) = schema["enum"].as_array()
        && !allowed.contains(value)
    {
        return Err(format!("{path}: {value} is not one of {allowed:?}"));
    }
    let kind = schema["type"].as_str().unwrap_or("");
    let fits = match kind {
        "object" => value.is_object(),
        "array" => value.is_array(),
        "number" => value.is_number(),
        "integer" => value.is_u64() || value.is_i64(),
        "string" => value.is_string(),
        "boolean" => value.is_boolean(),
        "" => true,
        other => {
            return Err(format!(
                "{path}: the schema's type {other} is not checked here"
            ));
        }
    };
    if !fits {
        return Err(format!("{path}: {value} is not of type {kind}"));
    }
    if let Some(n) = value.as_f64() {
        if let Some(min) = schema["minimum"].as_f64()
            && n < min
        {
            return Err(format!("{path}: {n} < {min}"));
        }
        if let Some(max) = schema["maximum"].as_f64()
            && n > max
        {
            return Err(format!("{path}: {n} > {max}"));
        }
    }
    if let (Some(props), Some(obj)) = (schema["properties"].as_object(), value.as_object()) {
        for (name, sub) in props {
            let Some(v) = obj.get(name) else {
                return Err(format!("{path}.{name}: missing"));
            };
            at(sub, v, &format!("{path}.{name}"))?;
        }
        if let Some(extra) = obj.keys().find(|k| !props.contains_key(*k)) {
            return Err(format!("{path}.{extra}: not in the schema"));
        }
    }
    if let (Some(items), Some(list)) = (schema.get("items"), value.as_array()) {
        for (i, v) in list.iter().enumerate() {
            at(items, v, &format!("{path}[{i}]"))?;
        }
    }
    Ok(())
}

type Socket =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// A client of a Foxglove WebSocket server.
#[derive(Debug)]
pub struct Client {
    socket: Socket,
    /// The subprotocol the server chose.
    pub protocol: Option<String>,
}

/// One Message Data frame.
#[derive(Debug, Clone)]
pub struct Data {
    pub subscription: u32,
    pub stamp_ns: u64,
    pub payload: Vec<u8>,
}

/// What the server sent: a JSON message (`op` and the rest) or data.
#[derive(Debug, Clone)]
pub enum Received {
    Json(Value),
    Data(Data),
}

impl Client {
    /// Connect to `ws://{addr}` offering `foxglove.websocket.v1`.
    pub async fn connect(addr: std::net::SocketAddr) -> Client {
        let mut req = format!("ws://{addr}").into_client_request().unwrap();
        req.headers_mut().insert(
            "Sec-WebSocket-Protocol",
            "foxglove.websocket.v1".parse().unwrap(),
        );
        let (socket, response) = tokio_tungstenite::connect_async(req).await.unwrap();
        let protocol = response
            .headers()
            .get("sec-websocket-protocol")
            .and_then(|v| v.to_str().ok())
            .map(str::to_string);
        Client { socket, protocol }
    }

    /// The next message within `timeout`, or `None`.
    pub async fn next(&mut self, timeout: Duration) -> Option<Received> {
        loop {
            let m = tokio::time::timeout(timeout, self.socket.next())
                .await
                .ok()??;
            match m.ok()? {
                Message::Text(t) => return Some(Received::Json(serde_json::from_str(&t).unwrap())),
                Message::Binary(b) => {
                    assert!(b.len() >= 13 && b[0] == 0x01, "not a Message Data: {b:?}");
                    return Some(Received::Data(Data {
                        subscription: u32::from_le_bytes(b[1..5].try_into().unwrap()),
                        stamp_ns: u64::from_le_bytes(b[5..13].try_into().unwrap()),
                        payload: b[13..].to_vec(),
                    }));
                }
                Message::Close(_) => return None,
                _ => {}
            }
        }
    }

    /// Send a JSON request.
    pub async fn send(&mut self, request: Value) {
        self.socket
            .send(Message::Text(request.to_string().into()))
            .await
            .unwrap();
    }

    /// Subscribe `id` to `channel`.
    pub async fn subscribe(&mut self, id: u32, channel: u64) {
        self.send(json!({"op": "subscribe", "subscriptions": [{"id": id, "channelId": channel}]}))
            .await;
    }

    /// Unsubscribe `id`.
    pub async fn unsubscribe(&mut self, id: u32) {
        self.send(json!({"op": "unsubscribe", "subscriptionIds": [id]}))
            .await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_message_conforms_only_with_every_field_of_the_right_type_and_no_other() {
        let schema = json!({"type": "object", "properties": {
            "a": {"type": "integer", "minimum": 0},
            "b": {"type": "array", "items": {"type": "object", "properties": {"x": {"type": "number"}}}},
            "c": {"type": "integer", "enum": [0, 1]},
            "d": {"oneOf": [{"const": 0}, {"const": 2}]},
        }});
        let good = json!({"a": 1, "b": [{"x": 1.5}], "c": 1, "d": 2});
        assert_eq!(conforms(&schema, &good), Ok(()));
        let e = conforms(
            &schema,
            &json!({"a": 1, "b": [{"x": "no"}], "c": 0, "d": 0}),
        )
        .unwrap_err();
        assert!(e.starts_with("$.b[0].x"), "{e}");
        assert!(conforms(&schema, &json!({"a": -1, "b": [], "c": 0, "d": 0})).is_err());
        assert!(conforms(&schema, &json!({"a": 1, "b": [], "c": 2, "d": 0})).is_err());
        assert!(conforms(&schema, &json!({"a": 1, "b": [], "c": 0, "d": 1})).is_err());
        let e = conforms(&schema, &json!({"a": 1, "b": [], "d": 0})).unwrap_err();
        assert!(e.contains("missing"), "{e}");
        let e = conforms(&schema, &json!({"a": 1, "b": [], "c": 0, "d": 0, "e": 0})).unwrap_err();
        assert!(e.contains("not in the schema"), "{e}");
    }
}
