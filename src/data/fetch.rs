//! `crowdspec data fetch`: download the ETH/UCY files (Social-GAN layout) and verify them.
//!
//! The default source is the public copy in GitHub `abduallahmohamed/Social-STGCNN`, folder
//! `datasets/`, at commit `333d3a57b4d2705e129b21aefefa09c79b2b9ae1`, as the GitHub tarball
//! of that commit. Every `datasets/**.txt` member of the archive is written to
//! `<out>/ethucy/**` after its SHA-256 is checked against [`EXPECTED_SHA256`] (98 files; the
//! eight `raw/all_data` sums are the ones published in the data's SOURCE.md, the others were
//! computed from the byte-identical copy the project uses). A missing file or a wrong sum is
//! an error and nothing of a failing archive is kept.
//!
//! Transport: `http://` URLs are fetched by a small built-in HTTP/1.1 client (std only);
//! `https://` URLs by the system `curl`, which keeps TLS out of the crate's dependencies.
//! The archive may be a `.tar` or a gzip-compressed `.tar.gz`.

use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

use super::DataError;

/// The default archive.
pub const DEFAULT_URL: &str = "https://codeload.github.com/abduallahmohamed/Social-STGCNN/tar.gz/333d3a57b4d2705e129b21aefefa09c79b2b9ae1";

/// `sha256  path` for every data file, path relative to `ethucy/`.
pub const EXPECTED_SHA256: &str = include_str!("ethucy_sha256.txt");

/// Parsed [`EXPECTED_SHA256`] (or any table in that format).
pub fn expected_sums(table: &str) -> BTreeMap<String, String> {
    table
        .lines()
        .filter_map(|l| {
            let mut it = l.split_whitespace();
            let sum = it.next()?;
            let path = it.next()?;
            Some((path.to_string(), sum.to_lowercase()))
        })
        .collect()
}

fn fetch_err(msg: impl Into<String>) -> DataError {
    DataError::Fetch(msg.into())
}

/// Download `url` into memory.
pub fn download(url: &str) -> Result<Vec<u8>, DataError> {
    if let Some(rest) = url.strip_prefix("http://") {
        http_get(rest, 5)
    } else if url.starts_with("https://") {
        let out = std::process::Command::new("curl")
            .args(["--fail", "--location", "--silent", "--show-error", url])
            .output()
            .map_err(|e| fetch_err(format!("https needs the `curl` program: {e}")))?;
        if !out.status.success() {
            return Err(fetch_err(format!(
                "curl {url}: {}",
                String::from_utf8_lossy(&out.stderr).trim()
            )));
        }
        Ok(out.stdout)
    } else {
        Err(fetch_err(format!(
            "unsupported URL `{url}` (http:// or https://)"
        )))
    }
}

/// Minimal HTTP/1.1 GET (`host[:port]/path`), following up to `redirects` redirects.
fn http_get(rest: &str, redirects: usize) -> Result<Vec<u8>, DataError> {
    let (hostport, path) = match rest.find('/') {
        Some(i) => (&rest[..i], &rest[i..]),
        None => (rest, "/"),
    };
    let addr = if hostport.contains(':') {
        hostport.to_string()
    } else {
        format!("{hostport}:80")
    };
    let mut s = std::net::TcpStream::connect(&addr)
        .map_err(|e| fetch_err(format!("connect {addr}: {e}")))?;
    let _ = s.set_read_timeout(Some(std::time::Duration::from_secs(60)));
    let request = format!(
        "GET {path} HTTP/1.1\r\nHost: {hostport}\r\nUser-Agent: crowdspec\r\nConnection: close\r\n\r\n"
    );
    s.write_all(request.as_bytes())
        .map_err(|e| fetch_err(format!("send to {addr}: {e}")))?;
    let mut buf = Vec::new();
    s.read_to_end(&mut buf)
        .map_err(|e| fetch_err(format!("read from {addr}: {e}")))?;
    let head_end = buf
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .ok_or_else(|| fetch_err("malformed HTTP response"))?;
    let head = String::from_utf8_lossy(&buf[..head_end]).into_owned();
    let body = buf[head_end + 4..].to_vec();
    let mut lines = head.lines();
    let status: u16 = lines
        .next()
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|c| c.parse().ok())
        .ok_or_else(|| fetch_err("malformed HTTP status line"))?;
    let headers: BTreeMap<String, String> = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_lowercase(), v.trim().to_string()))
        .collect();
    if (300..400).contains(&status) {
        let loc = headers
            .get("location")
            .ok_or_else(|| fetch_err("redirect without location"))?;
        if redirects == 0 {
            return Err(fetch_err("too many redirects"));
        }
        return match loc.strip_prefix("http://") {
            Some(r) => http_get(r, redirects - 1),
            None if loc.starts_with('/') => http_get(&format!("{hostport}{loc}"), redirects - 1),
            None => download(loc),
        };
    }
    if status != 200 {
        return Err(fetch_err(format!("HTTP {status} for {path}")));
    }
    if headers
        .get("transfer-encoding")
        .is_some_and(|v| v.eq_ignore_ascii_case("chunked"))
    {
        return dechunk(&body);
    }
    Ok(body)
}

fn dechunk(mut b: &[u8]) -> Result<Vec<u8>, DataError> {
    let mut out = Vec::new();
    loop {
        let i = b
            .windows(2)
            .position(|w| w == b"\r\n")
            .ok_or_else(|| fetch_err("bad chunked encoding"))?;
        let size_text = String::from_utf8_lossy(&b[..i]);
        let size = usize::from_str_radix(size_text.split(';').next().unwrap_or("").trim(), 16)
            .map_err(|_| fetch_err("bad chunk size"))?;
        b = &b[i + 2..];
        if size == 0 {
            return Ok(out);
        }
        if b.len() < size + 2 {
            return Err(fetch_err("truncated chunk"));
        }
        out.extend_from_slice(&b[..size]);
        b = &b[size + 2..];
    }
}

/// What `fetch` wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct FetchReport {
    pub files: usize,
    pub out_dir: PathBuf,
}

/// Extract the `datasets/**.txt` members of a (possibly gzipped) tar archive, verify them
/// against `expected` (path relative to `ethucy/` -> sha256) and write them under
/// `out/ethucy/`. Everything is verified before anything is written.
pub fn install_archive(
    archive: &[u8],
    out: &Path,
    expected: &BTreeMap<String, String>,
) -> Result<FetchReport, DataError> {
    let reader: Box<dyn Read + '_> = if archive.starts_with(&[0x1f, 0x8b]) {
        Box::new(flate2::read::GzDecoder::new(archive))
    } else {
        Box::new(archive)
    };
    let mut tar = tar::Archive::new(reader);
    let mut found: BTreeMap<String, Vec<u8>> = BTreeMap::new();
    let entries = tar
        .entries()
        .map_err(|e| fetch_err(format!("not a tar archive: {e}")))?;
    for entry in entries {
        let mut entry = entry.map_err(|e| fetch_err(format!("bad tar entry: {e}")))?;
        let path = entry
            .path()
            .map_err(|e| fetch_err(format!("bad tar path: {e}")))?
            .to_string_lossy()
            .into_owned();
        let Some(i) = path.find("datasets/") else {
            continue;
        };
        let rel = path[i + "datasets/".len()..].to_string();
        if !expected.contains_key(&rel) {
            continue;
        }
        let mut bytes = Vec::new();
        entry
            .read_to_end(&mut bytes)
            .map_err(|e| fetch_err(format!("{path}: {e}")))?;
        found.insert(rel, bytes);
    }
    for (rel, sum) in expected {
        let bytes = found
            .get(rel)
            .ok_or_else(|| fetch_err(format!("archive lacks datasets/{rel}")))?;
        let got = hex::encode(Sha256::digest(bytes));
        if &got != sum {
            return Err(fetch_err(format!(
                "datasets/{rel}: SHA-256 {got}, expected {sum}"
            )));
        }
    }
    let base = out.join("ethucy");
    for (rel, bytes) in &found {
        let p = base.join(rel);
        if let Some(parent) = p.parent() {
            std::fs::create_dir_all(parent).map_err(|source| DataError::Io {
                path: parent.to_path_buf(),
                source,
            })?;
        }
        std::fs::write(&p, bytes).map_err(|source| DataError::Io { path: p, source })?;
    }
    Ok(FetchReport {
        files: found.len(),
        out_dir: out.to_path_buf(),
    })
}

/// Download `url` (default [`DEFAULT_URL`]) and install it under `out` (see
/// [`install_archive`]) with the shipped checksums.
pub fn fetch(url: Option<&str>, out: &Path) -> Result<FetchReport, DataError> {
    let bytes = download(url.unwrap_or(DEFAULT_URL))?;
    install_archive(&bytes, out, &expected_sums(EXPECTED_SHA256))
}
