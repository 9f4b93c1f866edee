//! A minimal LSP client over an in-memory connection to [`crowdspec::lsp::serve`].

use std::thread::JoinHandle;
use std::time::Duration;

use crowdspec::lang::CompileOptions;
use lsp_server::{Connection, Message, Notification, Request, RequestId, Response};
use serde_json::{Value, json};

pub struct Client {
    conn: Connection,
    server: Option<JoinHandle<Result<bool, String>>>,
    next_id: i32,
    /// Notifications received while waiting for responses.
    pub notifications: Vec<Notification>,
    /// The server's answer to `initialize`.
    pub init: Value,
}

const WAIT: Duration = Duration::from_secs(30);

impl Client {
    /// Start a server thread and initialise it.
    pub fn start() -> Client {
        let (server_side, client_side) = Connection::memory();
        let server = std::thread::spawn(move || {
            crowdspec::lsp::serve(&server_side, CompileOptions::default())
                .map_err(|e| e.to_string())
        });
        let mut c = Client {
            conn: client_side,
            server: Some(server),
            next_id: 1,
            notifications: Vec::new(),
            init: Value::Null,
        };
        let init = c
            .request("initialize", json!({ "capabilities": {} }))
            .response_result
            .expect("initialize answers");
        c.notify("initialized", json!({}));
        c.init = init;
        c
    }

    pub fn notify(&mut self, method: &str, params: Value) {
        self.conn
            .sender
            .send(Message::Notification(Notification::new(
                method.into(),
                params,
            )))
            .expect("server alive");
    }

    pub fn request(&mut self, method: &str, params: Value) -> Response {
        let id = RequestId::from(self.next_id);
        self.next_id += 1;
        self.conn
            .sender
            .send(Message::Request(Request::new(
                id.clone(),
                method.into(),
                params,
            )))
            .expect("server alive");
        loop {
            let msg = self.conn.receiver.recv_timeout(WAIT);
            match msg.expect("an answer in time") {
                Message::Response(r) if r.id == id => return r,
                Message::Notification(n) => self.notifications.push(n),
                _ => {}
            }
        }
    }

    /// The result of a request that must succeed.
    pub fn ok(&mut self, method: &str, params: Value) -> Value {
        let r = self.request(method, params);
        match r.response_result {
            Ok(v) => v,
            Err(e) => panic!("{method} failed: {e:?}"),
        }
    }

    /// The next `publishDiagnostics` for `uri` (its `diagnostics` array).
    pub fn diagnostics(&mut self, uri: &str) -> Vec<Value> {
        let take = |n: &Notification| {
            (n.method == "textDocument/publishDiagnostics" && n.params["uri"] == uri).then(|| {
                n.params["diagnostics"]
                    .as_array()
                    .cloned()
                    .unwrap_or_default()
            })
        };
        if let Some(i) = self.notifications.iter().position(|n| take(n).is_some()) {
            let n = self.notifications.remove(i);
            return take(&n).unwrap_or_default();
        }
        loop {
            let msg = self.conn.receiver.recv_timeout(WAIT);
            if let Message::Notification(n) = msg.expect("diagnostics in time") {
                match take(&n) {
                    Some(d) => return d,
                    None => self.notifications.push(n),
                }
            }
        }
    }

    pub fn open(&mut self, uri: &str, text: &str) {
        self.notify(
            "textDocument/didOpen",
            json!({ "textDocument": { "uri": uri, "languageId": "crowd", "version": 1, "text": text } }),
        );
    }

    pub fn change(&mut self, uri: &str, version: i32, text: &str) {
        self.notify(
            "textDocument/didChange",
            json!({ "textDocument": { "uri": uri, "version": version }, "contentChanges": [{ "text": text }] }),
        );
    }

    /// `shutdown` then `exit`; the server must return cleanly.
    pub fn stop(mut self) {
        let r = self.request("shutdown", Value::Null);
        assert!(r.response_result.is_ok());
        self.notify("exit", Value::Null);
        let server = self.server.take().expect("started");
        assert_eq!(server.join().expect("server thread"), Ok(true));
    }
}

/// `{ textDocument, position }` for a request.
pub fn at(uri: &str, line: u32, character: u32) -> Value {
    json!({ "textDocument": { "uri": uri }, "position": { "line": line, "character": character } })
}

/// The 0-based line and UTF-16 column of the first occurrence of `needle` in `text`
/// (plus `shift` characters).
pub fn find(text: &str, needle: &str, shift: u32) -> (u32, u32) {
    let off = text
        .find(needle)
        .unwrap_or_else(|| panic!("`{needle}` in the text"));
    let line = text[..off].matches('\n').count() as u32;
    let start = text[..off].rfind('\n').map(|i| i + 1).unwrap_or(0);
    let col = text[start..off].encode_utf16().count() as u32;
    (line, col + shift)
}
