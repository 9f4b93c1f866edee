//! Each request of the server, over the protocol (in memory, and once as a child process).

use std::io::BufReader;
use std::process::{Command, Stdio};

use crowdspec::lang::{CompileOptions, compile, format_str};
use lsp_server::{Message, Notification, Request, RequestId};
use lsp_types::Url;
use serde_json::{Value, json};

use super::client::{Client, at, find};

/// A scenario with an error: `width 3` has no unit.
fn broken() -> String {
    crate::lang::scenario_with("").replace("width 3 m", "width 3")
}

fn uri_of(path: &std::path::Path) -> String {
    Url::from_file_path(path)
        .expect("absolute path")
        .to_string()
}

fn labels(items: &Value) -> Vec<String> {
    let list = items.as_array().cloned().unwrap_or_default();
    list.iter()
        .map(|i| i["label"].as_str().unwrap_or_default().to_string())
        .collect()
}

#[test]
fn initialize_announces_every_feature() {
    let c = Client::start();
    let caps = &c.init["capabilities"];
    assert_eq!(caps["textDocumentSync"], json!(1), "full sync");
    for k in [
        "hoverProvider",
        "definitionProvider",
        "documentFormattingProvider",
    ] {
        assert_eq!(caps[k], json!(true), "{k}");
    }
    assert!(caps["completionProvider"].is_object());
    c.stop();
}

#[test]
fn diagnostics_as_you_type_are_the_compilers() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("hallway.crowd");
    let uri = uri_of(&path);
    let mut c = Client::start();
    let text = broken();
    c.open(&uri, &text);
    let got = c.diagnostics(&uri);
    // the library's diagnostics of the same unsaved text, converted by hand
    let lib = compile::compile_buffer(&path, &text, &CompileOptions::default()).unwrap_err();
    assert_eq!(got.len(), lib.len());
    assert!(!got.is_empty());
    for (g, d) in got.iter().zip(lib.iter()) {
        assert_eq!(g["range"]["start"]["line"], json!(d.line - 1));
        assert_eq!(g["range"]["start"]["character"], json!(d.column - 1));
        let want = match &d.hint {
            Some(h) => format!("{}\nhint: {h}", d.message),
            None => d.message.clone(),
        };
        assert_eq!(g["message"], json!(want));
        assert_eq!(g["severity"], json!(1));
        assert_eq!(g["source"], json!("crowdspec"));
        assert_eq!(g["code"], json!(d.code.as_str()));
    }
    assert_eq!(got[0]["code"], json!("E0016"), "a unit error");
    // the known answer (as in the library's doc example)
    let (line, col) = find(&text, "width 3", 6);
    assert_eq!(
        got[0]["range"]["start"],
        json!({ "line": line, "character": col })
    );
    assert!(
        got[0]["message"]
            .as_str()
            .unwrap()
            .starts_with("`width` needs a unit: it is a length (m)")
    );
    // fixing it clears the diagnostics; breaking it again brings them back
    c.change(&uri, 2, &crate::lang::scenario_with(""));
    assert_eq!(c.diagnostics(&uri), Vec::<Value>::new());
    c.change(&uri, 3, &text.replace("runs 100", "runs 0"));
    let again = c.diagnostics(&uri);
    assert_eq!(again.len(), 2, "{again:?}");
    c.stop();
}

#[test]
fn diagnostics_of_an_unsaved_buffer_resolve_imports_next_to_it() {
    let dir = tempfile::tempdir().unwrap();
    let base = crate::lang::scenario_with("").replace("scenario s", "base b");
    std::fs::write(dir.path().join("b.crowd"), &base).unwrap();
    let path = dir.path().join("main.crowd");
    let uri = uri_of(&path);
    let mut c = Client::start();
    let good = "crowdspec 1\nimport \"b.crowd\" as lib\nscenario s extends lib.b {\n}\n";
    c.open(&uri, good);
    assert_eq!(c.diagnostics(&uri), Vec::<Value>::new());
    let bad = good.replace("lib.b", "lib.c");
    c.change(&uri, 2, &bad);
    let d = c.diagnostics(&uri);
    assert_eq!(d.len(), 1);
    assert!(
        d[0]["message"]
            .as_str()
            .unwrap()
            .starts_with("unknown scenario or base `lib.c`"),
        "{d:?}"
    );
    assert_eq!(
        d[0]["range"]["start"],
        json!({ "line": 2, "character": 19 })
    );
    c.stop();
}

#[test]
fn formatting_is_fmt() {
    let uri = "file:///nowhere/f.crowd";
    let mut c = Client::start();
    let messy = "crowdspec 1\nscenario s {\n world { corridor { length 12 m; width 3 m } }\n   robot { start (1 m,0 m)\n goal (11 m, 0 m) }\nruns 100\n  expect collision below 5 percent\n}\n";
    c.open(uri, messy);
    let params = json!({ "textDocument": { "uri": uri }, "options": { "tabSize": 2, "insertSpaces": true } });
    let edits = c.ok("textDocument/formatting", params.clone());
    let edits = edits.as_array().expect("edits");
    assert_eq!(edits.len(), 1);
    let want = format_str(messy).unwrap();
    assert_eq!(edits[0]["newText"], json!(want));
    assert_eq!(
        edits[0]["range"]["start"],
        json!({ "line": 0, "character": 0 })
    );
    assert_eq!(
        edits[0]["range"]["end"],
        json!({ "line": 8, "character": 0 })
    );
    // formatted text: no edits; text that does not parse: no answer
    c.change(uri, 2, &want);
    assert_eq!(c.ok("textDocument/formatting", params.clone()), json!([]));
    c.change(uri, 3, "crowdspec 1\nscenario s {\n");
    assert_eq!(c.ok("textDocument/formatting", params), Value::Null);
    c.stop();
}

fn hover_text(c: &mut Client, uri: &str, text: &str, needle: &str, shift: u32) -> String {
    let (l, ch) = find(text, needle, shift);
    let h = c.ok("textDocument/hover", at(uri, l, ch));
    h["contents"]["value"]
        .as_str()
        .unwrap_or("<none>")
        .to_string()
}

#[test]
fn hover_documents_keys_names_and_units() {
    let uri = "file:///nowhere/h.crowd";
    let text = crate::lang::scenario_with(
        "  planner { constraint chance(5 percent)\n mode rti }\n  predictor { kind kalman }\n  pedestrian p {\n    waypoints [(2 m, 0 m), (9 m, 0 m)]\n    speed uniform(1 m/s, 1.4 m/s)\n  }",
    );
    let mut c = Client::start();
    c.open(uri, &text);
    let cases = [
        ("width", 1, "Corridor width"),
        ("corridor", 0, "A corridor x in [0, L]"),
        ("goal ", 0, "Goal position"),
        ("runs", 0, "Monte Carlo runs"),
        ("constraint", 2, "How pedestrians constrain"),
        ("chance", 1, "planner constraint"),
        ("rti", 0, "solver mode"),
        ("kalman", 3, "Kalman filter"),
        ("waypoints", 0, "the first is the start"),
        ("uniform", 0, "Uniform on [low, high]"),
        ("collision", 0, "(expectation)"),
        ("m/s,", 0, "`m/s`: a speed (m/s)"),
        ("m/s,", 2, "`m/s`: a speed (m/s)"),
        (
            "percent)",
            0,
            "`percent`: dimensionless (a plain number or percent); 1 percent = 0.01",
        ),
    ];
    for (needle, shift, want) in cases {
        let got = hover_text(&mut c, uri, &text, needle, shift);
        assert!(got.contains(want), "hover on `{needle}`: {got}");
    }
    // hover range is the word
    let (l, ch) = find(&text, "kalman", 2);
    let h = c.ok("textDocument/hover", at(uri, l, ch));
    assert_eq!(h["range"]["start"]["character"], json!(ch - 2));
    assert_eq!(h["range"]["end"]["character"], json!(ch + 4));
    // nothing to say about a number or a name the schema does not know
    let (l, ch) = find(&text, "100", 1);
    assert_eq!(c.ok("textDocument/hover", at(uri, l, ch)), Value::Null);
    let (l, ch) = find(&text, " p {", 1);
    assert_eq!(c.ok("textDocument/hover", at(uri, l, ch)), Value::Null);
    c.stop();
}

#[test]
fn hover_on_units_after_numbers() {
    let uri = "file:///nowhere/u.crowd";
    let text = "crowdspec 1\nscenario s {\n  robot { heading 90 deg\n limits { max_steer_rate 30 deg/s\n max_force 4 N } }\n}\n";
    let mut c = Client::start();
    c.open(uri, text);
    let deg = hover_text(&mut c, uri, text, "deg\n", 1);
    assert!(
        deg.contains("`deg`: an angle (rad or deg); 1 deg = 0.017453 rad"),
        "{deg}"
    );
    let rate = hover_text(&mut c, uri, text, "deg/s", 4);
    assert!(
        rate.contains("`deg/s`: an angular rate (rad/s or deg/s); 1 deg/s = 0.017453 rad/s"),
        "{rate}"
    );
    let n = hover_text(&mut c, uri, text, "N }", 0);
    assert!(n.contains("`N`: a force (N)"), "{n}");
    c.stop();
}

#[test]
fn completion_offers_keys_units_and_names_by_place() {
    let uri = "file:///nowhere/c.crowd";
    let mut c = Client::start();
    // while typing: the file does not parse
    let text = "crowdspec 1\nscenario s {\n  planner {\n    con\n    constraint \n  }\n  robot {\n    radius 0.3 \n  }\n  pedestrian p {\n    speed \n  }\n  expect \n  \n";
    c.open(uri, text);
    let complete = |c: &mut Client, needle: &str, shift: u32| {
        let (l, ch) = find(text, needle, shift);
        labels(&c.ok("textDocument/completion", at(uri, l, ch)))
    };
    assert_eq!(complete(&mut c, "con\n", 3), vec!["constraint"]);
    let planner = complete(&mut c, "con\n", 0);
    assert_eq!(
        planner,
        vec![
            "constraint",
            "horizon",
            "mode",
            "max_pedestrians",
            "weights"
        ]
    );
    assert_eq!(
        complete(&mut c, "constraint \n", 11),
        vec!["hard", "chance", "cbf"]
    );
    let units = complete(&mut c, "0.3 \n", 4);
    assert!(
        units.contains(&"m".to_string()) && units.contains(&"m/s^2".to_string()),
        "{units:?}"
    );
    assert_eq!(
        complete(&mut c, "speed \n", 6),
        vec!["uniform", "normal", "truncated_normal", "choice"]
    );
    assert_eq!(
        complete(&mut c, "expect \n", 7),
        vec!["collision", "goal_reached", "min_distance", "time_to_goal"]
    );
    let scenario_keys = complete(&mut c, "  \n", 2);
    assert!(
        scenario_keys.contains(&"pedestrian".to_string()),
        "{scenario_keys:?}"
    );
    assert!(!scenario_keys.contains(&"waypoints".to_string()));
    assert_eq!(complete(&mut c, "crowdspec", 9), vec!["crowdspec"]);
    let top = complete(&mut c, "scenario", 0);
    assert_eq!(top, vec!["crowdspec", "import", "scenario", "base"]);
    c.stop();
}

#[test]
fn definition_of_extends_and_import() {
    let root = crate::lang::root();
    let crossing = root.join("scenarios/crossing.crowd");
    let base = root.join("scenarios/base.crowd");
    let text = std::fs::read_to_string(&crossing).unwrap();
    let base_text = std::fs::read_to_string(&base).unwrap();
    let uri = uri_of(&crossing);
    let mut c = Client::start();
    c.open(&uri, &text);
    let (l, ch) = find(&text, "base.corridor", 6);
    let loc = c.ok("textDocument/definition", at(&uri, l, ch));
    assert_eq!(loc["uri"], json!(uri_of(&base)));
    let (bl, bc) = find(&base_text, "base corridor", 5);
    assert_eq!(
        loc["range"]["start"],
        json!({ "line": bl, "character": bc })
    );
    assert_eq!(
        loc["range"]["end"],
        json!({ "line": bl, "character": bc + 8 })
    );
    let (l, ch) = find(&text, "\"base.crowd\"", 3);
    let file = c.ok("textDocument/definition", at(&uri, l, ch));
    assert_eq!(file["uri"], json!(uri_of(&base)));
    assert_eq!(file["range"]["start"], json!({ "line": 0, "character": 0 }));
    // a local `extends`
    let local = "crowdspec 1\nbase a {\n}\nscenario s extends a {\n}\n";
    c.change(&uri, 2, local);
    let loc = c.ok("textDocument/definition", at(&uri, 3, 20));
    assert_eq!(loc["uri"], json!(uri));
    assert_eq!(loc["range"]["start"], json!({ "line": 1, "character": 5 }));
    // nothing to go to
    assert_eq!(c.ok("textDocument/definition", at(&uri, 0, 2)), Value::Null);
    c.stop();
}

#[test]
fn an_unknown_request_is_method_not_found() {
    let mut c = Client::start();
    let r = c.request("textDocument/rename", json!({}));
    assert_eq!(
        r.response_result.err().map(|e| e.code),
        Some(lsp_server::ErrorCode::MethodNotFound as i32)
    );
    let r = c.request("textDocument/hover", json!({ "bad": 1 }));
    assert_eq!(
        r.response_result.err().map(|e| e.code),
        Some(lsp_server::ErrorCode::InvalidParams as i32)
    );
    c.stop();
}

/// The command itself: `crowdspec lsp` as a child speaking JSON-RPC on stdio.
#[test]
fn the_command_serves_over_stdio() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_crowdspec"))
        .arg("lsp")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start crowdspec lsp");
    let mut stdin = child.stdin.take().unwrap();
    let mut stdout = BufReader::new(child.stdout.take().unwrap());
    let mut send = |m: Message| m.write(&mut stdin).expect("write");
    let uri = "file:///nowhere/child.crowd";
    send(
        Request::new(
            RequestId::from(1),
            "initialize".into(),
            json!({ "capabilities": {} }),
        )
        .into(),
    );
    send(Notification::new("initialized".into(), json!({})).into());
    send(
        Notification::new(
            "textDocument/didOpen".into(),
            json!({ "textDocument": { "uri": uri, "languageId": "crowd", "version": 1, "text": broken() } }),
        )
        .into(),
    );
    send(Request::new(RequestId::from(2), "shutdown".into(), Value::Null).into());
    send(Notification::new("exit".into(), Value::Null).into());
    let mut seen = Vec::new();
    while let Ok(Some(m)) = Message::read(&mut stdout) {
        seen.push(m);
    }
    let status = child.wait().expect("exit");
    assert!(status.success(), "{status:?}");
    let diags: Vec<&Notification> = seen
        .iter()
        .filter_map(|m| match m {
            Message::Notification(n) if n.method == "textDocument/publishDiagnostics" => Some(n),
            _ => None,
        })
        .collect();
    assert_eq!(diags.len(), 1);
    assert!(
        diags[0].params["diagnostics"][0]["message"]
            .as_str()
            .unwrap()
            .starts_with("`width` needs a unit")
    );
    let responses = seen
        .iter()
        .filter(|m| matches!(m, Message::Response(_)))
        .count();
    assert_eq!(responses, 2, "initialize and shutdown answered");
}
