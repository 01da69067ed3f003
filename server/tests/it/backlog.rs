//! `mars serve` under a flood of analyses whose clients give up at once:
//! the analysis line takes a few and answers the rest 429 or 503 with a
//! time to retry, so another caregiver still signs in within 2 s and has
//! their own analysis served soon after, not after the flood's work.

use super::serve::{Caregiver, Server, models_and, start_with, temp_db};
use std::io::{Read, Write};
use std::net::{IpAddr, TcpStream};
use std::time::Duration;

/// Analyses sent and abandoned.
const FLOOD: usize = 700;
/// Threads sending them.
const SENDERS: usize = 25;

/// Sends one analysis request on its own connection, waits at most a
/// second for an answer and hangs up: the answer's head, if one came.
fn abandon(addr: &str, cookie: &str, csrf: &str, body: &str) -> Option<String> {
    let mut s = TcpStream::connect(addr).ok()?;
    let req = format!(
        "POST /api/v1/analyses HTTP/1.1\r\nHost: {addr}\r\nCookie: {cookie}\r\nX-CSRF-Token: {csrf}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    );
    s.write_all(req.as_bytes()).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(1))).ok()?;
    let mut head = [0u8; 1024];
    let n = s.read(&mut head).ok()?;
    Some(String::from_utf8_lossy(&head[..n]).into_owned())
}

#[test]
fn abandoned_analyses_leave_sign_in_and_other_analyses_served() {
    let person = std::path::Path::new("/usr/share/darknet/data/person.jpg");
    let Some(models) = models_and(person, false) else {
        return;
    };
    let (_dir, db) = temp_db("backlog");
    let models = models.display().to_string();
    let (server, addr) = start_with(&db, &["--models", &models]);
    let _server = Server(server);
    let carol = Caregiver::login_from(&addr, &db, None);
    let jpeg = std::fs::read(person).expect("photo");
    let hash = carol.post("/photos", jpeg.into(), "image/jpeg")["hash"]
        .as_str()
        .expect("hash")
        .to_owned();
    carol.post(
        "/users",
        serde_json::json!({"username": "dave", "password": "another good one", "roles": ["caregiver"]})
            .to_string()
            .into(),
        "application/json",
    );

    let body = serde_json::json!({ "photo": hash }).to_string();
    let heads: Vec<String> = std::thread::scope(|s| {
        let senders: Vec<_> = (0..SENDERS)
            .map(|_| {
                let (addr, carol, body) = (&addr, &carol, &body);
                s.spawn(move || {
                    (0..FLOOD / SENDERS)
                        .filter_map(|_| abandon(addr, &carol.cookie, &carol.csrf, body))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        senders
            .into_iter()
            .flat_map(|t| t.join().expect("sender"))
            .collect()
    });
    // Beyond the line's places the flood was refused at once, with a time
    // to retry.
    let refused = heads
        .iter()
        .filter(|h| {
            (h.starts_with("HTTP/1.1 429") || h.starts_with("HTTP/1.1 503"))
                && h.to_ascii_lowercase().contains("\r\nretry-after: ")
        })
        .count();
    assert!(
        refused >= FLOOD / 2,
        "{refused} of {FLOOD} refused at once; answers: {:?}",
        heads.iter().take(3).collect::<Vec<_>>()
    );

    // Another caregiver, from another address, signs in within 2 s.
    let http = reqwest::blocking::Client::builder()
        .timeout(Duration::from_secs(2))
        .local_address("127.0.0.2".parse::<IpAddr>().expect("ip"))
        .build()
        .expect("client");
    let (cookie, csrf) = Caregiver::sign_in(&http, &addr, "dave", "another good one");

    // Their own analysis waits behind the few the line took, not behind
    // the abandoned flood (700 times a fifth of a second of perception),
    // retried as its answer says while those few finish.
    let http = reqwest::blocking::Client::builder()
        .timeout(Duration::from_secs(30))
        .local_address("127.0.0.2".parse::<IpAddr>().expect("ip"))
        .build()
        .expect("client");
    let mut tries = 0;
    let status = loop {
        tries += 1;
        let r = http
            .post(format!("http://{addr}/api/v1/analyses"))
            .header("cookie", &cookie)
            .header("x-csrf-token", &csrf)
            .json(&serde_json::json!({ "photo": hash }))
            .send()
            .expect("an analysis answered");
        let busy = r.status() == 503;
        if !busy || tries == 10 {
            break r.status();
        }
        let wait: u64 = r
            .headers()
            .get("retry-after")
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.parse().ok())
            .expect("a 503 says when to retry");
        std::thread::sleep(Duration::from_secs(wait.min(5)));
    };
    assert_eq!(status, 201, "after {tries} tries");
}
