//! `crowdspec lsp`: a language server for `.crowd` files over stdio, built on the
//! `lsp-server` and `lsp-types` crates (as rust-analyzer is).
//!
//! - diagnostics on open and on every change: the checks of `crowdspec compile`
//!   ([`crate::lang::compile::compile_buffer`] on the unsaved text), as the library's
//!   [`Diagnostics`];
//! - formatting: `crowdspec fmt` ([`crate::lang::format_str`]);
//! - hover: the documentation of every key, named value and unit ([`schema`]);
//! - completion of keys, units, distributions, constraints and other named values;
//! - go-to-definition of `extends` targets and `import` paths.
//!
//! [`serve`] runs on any [`Connection`], so tests drive it in memory
//! ([`Connection::memory`]); [`run_stdio`] is the command.

pub mod analysis;
pub mod schema;
pub mod text;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use lsp_server::{Connection, ErrorCode, Message, Notification, Request, Response};
use lsp_types::notification::{
    DidChangeTextDocument, DidCloseTextDocument, DidOpenTextDocument, Notification as _,
    PublishDiagnostics,
};
use lsp_types::request::{Completion, Formatting, GotoDefinition, HoverRequest, Request as _};
use lsp_types::{
    CompletionItem, CompletionItemKind, CompletionOptions, CompletionResponse,
    DiagnosticRelatedInformation, DiagnosticSeverity, Documentation, GotoDefinitionResponse, Hover,
    HoverContents, HoverProviderCapability, Location, MarkupContent, MarkupKind, OneOf, Position,
    PublishDiagnosticsParams, Range, ServerCapabilities, TextDocumentSyncCapability,
    TextDocumentSyncKind, TextEdit, Url,
};

use crate::lang::{CompileOptions, Diagnostics, compile, parser};
use analysis::Target;
use text::LineIndex;

/// Why the server stopped abnormally.
#[derive(Debug, thiserror::Error)]
pub enum LspError {
    #[error("language server protocol: {0}")]
    Protocol(#[from] lsp_server::ProtocolError),
    #[error("language server I/O: {0}")]
    Io(#[from] std::io::Error),
    #[error("language server: cannot encode a message: {0}")]
    Json(#[from] serde_json::Error),
    #[error("language server: the client went away")]
    Disconnected,
}

/// Serve on standard input and output until the client says `exit` (or goes away).
/// Once the client has asked for `shutdown`, a client that closes the pipes early is no
/// error.
pub fn run_stdio(opts: CompileOptions) -> Result<(), LspError> {
    let (conn, io) = Connection::stdio();
    let shut_down = serve(&conn, opts)?;
    drop(conn);
    match io.join() {
        Err(_) if shut_down => Ok(()),
        r => Ok(r?),
    }
}

/// What the server offers.
pub fn capabilities() -> ServerCapabilities {
    ServerCapabilities {
        text_document_sync: Some(TextDocumentSyncCapability::Kind(TextDocumentSyncKind::FULL)),
        hover_provider: Some(HoverProviderCapability::Simple(true)),
        completion_provider: Some(CompletionOptions {
            trigger_characters: Some(vec![" ".into(), "(".into()]),
            ..Default::default()
        }),
        definition_provider: Some(OneOf::Left(true)),
        document_formatting_provider: Some(OneOf::Left(true)),
        ..Default::default()
    }
}

/// Initialise and run the main loop on `conn` until `exit` or until the client goes
/// away. Returns whether the client asked for `shutdown` first.
pub fn serve(conn: &Connection, opts: CompileOptions) -> Result<bool, LspError> {
    conn.initialize(serde_json::to_value(capabilities())?)?;
    let mut server = Server {
        conn,
        opts,
        docs: HashMap::new(),
    };
    // after `shutdown` only `exit` matters (clients may still send, e.g. `didClose`)
    let mut shut_down = false;
    for msg in &conn.receiver {
        match msg {
            Message::Notification(n) if n.method == "exit" => return Ok(shut_down),
            Message::Request(req) if req.method == "shutdown" => {
                shut_down = true;
                send(conn, Response::new_ok(req.id, ()).into())?;
            }
            Message::Request(req) if shut_down => {
                let resp = Response::new_err(
                    req.id,
                    ErrorCode::InvalidRequest as i32,
                    "the server is shutting down".into(),
                );
                send(conn, resp.into())?;
            }
            Message::Request(req) => {
                let resp = server.request(req);
                send(conn, resp.into())?;
            }
            Message::Notification(_) if shut_down => {}
            Message::Notification(n) => server.notification(n)?,
            Message::Response(_) => {}
        }
    }
    Ok(shut_down)
}

fn send(conn: &Connection, msg: Message) -> Result<(), LspError> {
    conn.sender.send(msg).map_err(|_| LspError::Disconnected)
}

struct Server<'c> {
    conn: &'c Connection,
    opts: CompileOptions,
    /// The open documents' current text.
    docs: HashMap<Url, String>,
}

impl Server<'_> {
    fn notification(&mut self, n: Notification) -> Result<(), LspError> {
        match n.method.as_str() {
            DidOpenTextDocument::METHOD => {
                if let Ok(p) =
                    n.extract::<lsp_types::DidOpenTextDocumentParams>(DidOpenTextDocument::METHOD)
                {
                    let uri = p.text_document.uri;
                    self.docs.insert(uri.clone(), p.text_document.text);
                    self.publish(&uri)?;
                }
            }
            DidChangeTextDocument::METHOD => {
                if let Ok(p) = n.extract::<lsp_types::DidChangeTextDocumentParams>(
                    DidChangeTextDocument::METHOD,
                ) && let Some(change) = p.content_changes.into_iter().last()
                {
                    let uri = p.text_document.uri;
                    self.docs.insert(uri.clone(), change.text);
                    self.publish(&uri)?;
                }
            }
            DidCloseTextDocument::METHOD => {
                if let Ok(p) =
                    n.extract::<lsp_types::DidCloseTextDocumentParams>(DidCloseTextDocument::METHOD)
                {
                    self.docs.remove(&p.text_document.uri);
                    self.send_diagnostics(p.text_document.uri, Vec::new())?;
                }
            }
            _ => {}
        }
        Ok(())
    }

    fn request(&mut self, req: Request) -> Response {
        let id = req.id.clone();
        let result = match req.method.as_str() {
            HoverRequest::METHOD => self.with(req, |s, p: lsp_types::HoverParams| {
                s.hover(&p.text_document_position_params)
            }),
            Completion::METHOD => self.with(req, |s, p: lsp_types::CompletionParams| {
                s.completion(&p.text_document_position)
            }),
            GotoDefinition::METHOD => self.with(req, |s, p: lsp_types::GotoDefinitionParams| {
                s.definition(&p.text_document_position_params)
            }),
            Formatting::METHOD => self.with(req, |s, p: lsp_types::DocumentFormattingParams| {
                s.format(&p.text_document.uri)
            }),
            other => Err((
                ErrorCode::MethodNotFound,
                format!("crowdspec lsp does not answer `{other}`"),
            )),
        };
        match result {
            Ok(v) => Response::new_ok(id, v),
            Err((code, msg)) => Response::new_err(id, code as i32, msg),
        }
    }

    /// Decode the parameters of `req`, answer with `f`.
    fn with<P, R>(
        &mut self,
        req: Request,
        f: impl FnOnce(&mut Self, P) -> Option<R>,
    ) -> Result<serde_json::Value, (ErrorCode, String)>
    where
        P: serde::de::DeserializeOwned,
        R: serde::Serialize,
    {
        let p: P = serde_json::from_value(req.params)
            .map_err(|e| (ErrorCode::InvalidParams, e.to_string()))?;
        serde_json::to_value(f(self, p)).map_err(|e| (ErrorCode::InternalError, e.to_string()))
    }

    fn text(&self, uri: &Url) -> Option<String> {
        self.docs.get(uri).cloned().or_else(|| {
            let path = uri.to_file_path().ok()?;
            std::fs::read_to_string(path).ok()
        })
    }

    /// The document's text and the byte offset of `pos` in it.
    fn at(&self, p: &lsp_types::TextDocumentPositionParams) -> Option<(String, usize)> {
        let text = self.text(&p.text_document.uri)?;
        let offset = LineIndex::new(&text).offset(p.position);
        Some((text, offset))
    }

    fn hover(&self, p: &lsp_types::TextDocumentPositionParams) -> Option<Hover> {
        let (text, offset) = self.at(p)?;
        let (doc, (s, e)) = analysis::hover(&text, offset)?;
        Some(Hover {
            contents: HoverContents::Markup(MarkupContent {
                kind: MarkupKind::Markdown,
                value: doc,
            }),
            range: Some(LineIndex::new(&text).range(s..e)),
        })
    }

    fn completion(&self, p: &lsp_types::TextDocumentPositionParams) -> Option<CompletionResponse> {
        let (text, offset) = self.at(p)?;
        let items = analysis::complete(&text, offset)
            .into_iter()
            .map(|c| CompletionItem {
                kind: Some(match c.what {
                    analysis::Completion::Key => CompletionItemKind::PROPERTY,
                    analysis::Completion::Unit => CompletionItemKind::UNIT,
                    analysis::Completion::Name(_) => CompletionItemKind::ENUM_MEMBER,
                }),
                detail: Some(c.detail),
                documentation: Some(Documentation::MarkupContent(MarkupContent {
                    kind: MarkupKind::Markdown,
                    value: c.doc,
                })),
                label: c.label,
                ..Default::default()
            })
            .collect();
        Some(CompletionResponse::Array(items))
    }

    fn definition(
        &self,
        p: &lsp_types::TextDocumentPositionParams,
    ) -> Option<GotoDefinitionResponse> {
        let uri = &p.text_document.uri;
        let (text, offset) = self.at(p)?;
        let dir = || -> Option<PathBuf> { Some(uri.to_file_path().ok()?.parent()?.to_path_buf()) };
        let loc = match analysis::definition(&text, offset)? {
            Target::Local(s, e) => Location::new(uri.clone(), LineIndex::new(&text).range(s..e)),
            Target::File(path) => {
                let target = Url::from_file_path(dir()?.join(path)).ok()?;
                Location::new(target, Range::default())
            }
            Target::Imported { path, name } => {
                let target = Url::from_file_path(dir()?.join(path)).ok()?;
                let other = self.text(&target)?;
                let (file, _) = parser::parse(crate::lang::FileId(0), &other);
                let (s, e) = analysis::decl_span(&file, &name)?;
                Location::new(target, LineIndex::new(&other).range(s..e))
            }
        };
        Some(GotoDefinitionResponse::Scalar(loc))
    }

    fn format(&self, uri: &Url) -> Option<Vec<TextEdit>> {
        let text = self.text(uri)?;
        let formatted = crate::lang::format_str(&text).ok()?;
        if formatted == text {
            return Some(Vec::new());
        }
        Some(vec![TextEdit::new(
            LineIndex::new(&text).whole(),
            formatted,
        )])
    }

    /// Compile the document and publish its diagnostics (an empty list when it is clean).
    fn publish(&self, uri: &Url) -> Result<(), LspError> {
        let Some(text) = self.docs.get(uri) else {
            return Ok(());
        };
        let result = match uri.to_file_path() {
            Ok(path) => compile::compile_buffer(&path, text, &self.opts),
            Err(()) => crate::lang::compile_str(uri.as_str(), text, &self.opts),
        };
        let diags = match result {
            Ok(_) => Vec::new(),
            Err(d) => to_lsp(&d, uri, text),
        };
        self.send_diagnostics(uri.clone(), diags)
    }

    fn send_diagnostics(
        &self,
        uri: Url,
        diagnostics: Vec<lsp_types::Diagnostic>,
    ) -> Result<(), LspError> {
        let params = PublishDiagnosticsParams::new(uri, diagnostics, None);
        send(
            self.conn,
            Notification::new(PublishDiagnostics::METHOD.into(), params).into(),
        )
    }
}

/// The library's diagnostics as LSP diagnostics of the document `uri`. A diagnostic in
/// another file (an import) is shown on the document's first line and names that file.
pub fn to_lsp(d: &Diagnostics, uri: &Url, text: &str) -> Vec<lsp_types::Diagnostic> {
    let own = LineIndex::new(text);
    let own_name = uri
        .to_file_path()
        .map(|p| p.to_string_lossy().replace('\\', "/"))
        .unwrap_or_else(|()| uri.as_str().to_string());
    d.iter()
        .map(|x| {
            let mine = x.file == own_name;
            let range = if mine {
                own.range(x.span.clone())
            } else {
                Range::new(Position::new(0, 0), Position::new(0, 0))
            };
            let mut message = if mine {
                x.message.clone()
            } else {
                format!("in `{}` at {}:{}: {}", x.file, x.line, x.column, x.message)
            };
            if let Some(h) = &x.hint {
                message.push_str("\nhint: ");
                message.push_str(h);
            }
            let related = x
                .labels
                .iter()
                .filter_map(|l| {
                    let (target, range) = if l.file == own_name {
                        (uri.clone(), own.range(l.span.clone()))
                    } else {
                        let pos = Position::new(l.line as u32 - 1, l.column as u32 - 1);
                        (label_uri(&l.file)?, Range::new(pos, pos))
                    };
                    Some(DiagnosticRelatedInformation {
                        location: Location::new(target, range),
                        message: l.message.clone(),
                    })
                })
                .collect::<Vec<_>>();
            lsp_types::Diagnostic {
                range,
                severity: Some(DiagnosticSeverity::ERROR),
                code: Some(lsp_types::NumberOrString::String(x.code.as_str().into())),
                source: Some("crowdspec".into()),
                message,
                related_information: (!related.is_empty()).then_some(related),
                ..Default::default()
            }
        })
        .collect()
}

/// The URI of another file named in a diagnostic (when its name is an absolute path).
fn label_uri(file: &str) -> Option<Url> {
    Url::from_file_path(Path::new(file)).ok()
}
