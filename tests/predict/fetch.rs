//! `data fetch` against a server on 127.0.0.1 started by the test, serving an archive the
//! test builds.
use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::net::TcpListener;

use crowdspec::data::fetch::{EXPECTED_SHA256, download, expected_sums, fetch, install_archive};
use sha2::{Digest, Sha256};

/// Serve `body` to `n` requests (chunked when `chunked`); returns the base URL.
fn serve(body: Vec<u8>, n: usize, chunked: bool) -> String {
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = listener.local_addr().expect("addr");
    std::thread::spawn(move || {
        for stream in listener.incoming().take(n) {
            let Ok(mut s) = stream else { continue };
            // Read the whole request head: answering and closing with unread request bytes
            // makes the kernel reset the connection.
            let mut req = Vec::new();
            let mut chunk = [0u8; 1024];
            while !req.windows(4).any(|w| w == b"\r\n\r\n") {
                match s.read(&mut chunk) {
                    Ok(0) | Err(_) => break,
                    Ok(k) => req.extend_from_slice(&chunk[..k]),
                }
            }
            let path = String::from_utf8_lossy(&req)
                .split_whitespace()
                .nth(1)
                .unwrap_or("/")
                .to_string();
            if path == "/moved" {
                let _ = write!(
                    s,
                    "HTTP/1.1 302 Found\r\nLocation: /archive.tar.gz\r\nContent-Length: 0\r\n\r\n"
                );
                continue;
            }
            if chunked {
                let _ = write!(s, "HTTP/1.1 200 OK\r\nTransfer-Encoding: chunked\r\n\r\n");
                for c in body.chunks(1000) {
                    let _ = write!(s, "{:x}\r\n", c.len());
                    let _ = s.write_all(c);
                    let _ = write!(s, "\r\n");
                }
                let _ = write!(s, "0\r\n\r\n");
            } else {
                let _ = write!(
                    s,
                    "HTTP/1.1 200 OK\r\nContent-Length: {}\r\n\r\n",
                    body.len()
                );
                let _ = s.write_all(&body);
            }
        }
    });
    format!("http://{addr}")
}

fn tar_gz(files: &[(String, Vec<u8>)]) -> Vec<u8> {
    let enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    let mut b = tar::Builder::new(enc);
    for (path, bytes) in files {
        let mut h = tar::Header::new_gnu();
        h.set_size(bytes.len() as u64);
        h.set_mode(0o644);
        h.set_cksum();
        b.append_data(&mut h, path, bytes.as_slice())
            .expect("append");
    }
    b.into_inner().expect("tar").finish().expect("gzip")
}

#[test]
fn fetch_installs_and_verifies_a_synthetic_archive() {
    let a = b"0\t1\t0.0\t0.0\n".to_vec();
    let b = b"10\t2\t1.0\t1.0\n".to_vec();
    let sum = |x: &[u8]| hex::encode(Sha256::digest(x));
    let expected: BTreeMap<String, String> = [
        ("zara1/test/a.txt".to_string(), sum(&a)),
        ("raw/all_data/b.txt".to_string(), sum(&b)),
    ]
    .into();
    let archive = tar_gz(&[
        ("repo-abc/datasets/zara1/test/a.txt".into(), a.clone()),
        ("repo-abc/datasets/raw/all_data/b.txt".into(), b.clone()),
        ("repo-abc/README.md".into(), b"ignored".to_vec()),
    ]);
    let url = serve(archive.clone(), 2, true);
    let bytes = download(&format!("{url}/moved")).expect("downloads through a redirect");
    assert_eq!(bytes, archive);
    let out = tempfile::tempdir().expect("temp dir");
    let r = install_archive(&bytes, out.path(), &expected).expect("installs");
    assert_eq!(r.files, 2);
    assert_eq!(
        std::fs::read(out.path().join("ethucy/zara1/test/a.txt")).unwrap(),
        a
    );
    // a tampered file is rejected and nothing is written
    let bad = tar_gz(&[
        (
            "repo-abc/datasets/zara1/test/a.txt".into(),
            b"tampered".to_vec(),
        ),
        ("repo-abc/datasets/raw/all_data/b.txt".into(), b.clone()),
    ]);
    let out2 = tempfile::tempdir().expect("temp dir");
    let msg = install_archive(&bad, out2.path(), &expected)
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("zara1/test/a.txt") && msg.contains("SHA-256"),
        "{msg}"
    );
    assert!(!out2.path().join("ethucy").exists());
    // a missing file is an error too
    let short = tar_gz(&[("repo-abc/datasets/zara1/test/a.txt".into(), a)]);
    let msg = install_archive(&short, out2.path(), &expected)
        .unwrap_err()
        .to_string();
    assert!(msg.contains("lacks datasets/raw/all_data/b.txt"), "{msg}");
}

#[test]
fn fetch_of_the_real_layout_matches_the_shipped_sums() {
    let Some(dir) = super::known_answer::data_dir() else {
        return;
    };
    let sums = expected_sums(EXPECTED_SHA256);
    assert_eq!(sums.len(), 98);
    let files: Vec<(String, Vec<u8>)> = sums
        .keys()
        .map(|rel| {
            let bytes = std::fs::read(dir.join("ethucy").join(rel)).expect("data file");
            (format!("Social-STGCNN-333d3a5/datasets/{rel}"), bytes)
        })
        .collect();
    let url = serve(tar_gz(&files), 1, false);
    let out = tempfile::tempdir().expect("temp dir");
    let r = fetch(Some(&format!("{url}/archive.tar.gz")), out.path()).expect("fetches");
    assert_eq!(r.files, 98);
    // the fetched folder is a usable data directory
    let w = crowdspec::data::load_split_windows(
        out.path(),
        "eth",
        crowdspec::data::Split::Test,
        &Default::default(),
    )
    .expect("loads");
    assert_eq!(w.iter().map(|w| w.num_peds()).sum::<usize>(), 181);
}
