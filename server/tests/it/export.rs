//! Exporting a home, through the API and the service the command line calls, on both
//! backends: one tar holding `home.json` (rooms, analyses, alerts, robots
//! without tokens, accounts without passwords, the audit log) and every
//! photo still kept, byte for byte; a photo erased before is listed, not
//! archived; the export is audited without its content, and never writes
//! over a file.

use crate::alerts::{analyse_in, make_room};
use crate::caregiver_api::{Client, PASSWORD, png, worlds};
use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use http_body_util::BodyExt;
use serde_json::{Value, json};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::io::Read;
use tower::ServiceExt;

/// The archive's entries: name to bytes.
fn entries(tar_bytes: &[u8]) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut archive = tar::Archive::new(tar_bytes);
    for e in archive.entries().expect("a tar") {
        let mut e = e.expect("an entry");
        let name = e.path().expect("path").display().to_string();
        let mut bytes = Vec::new();
        e.read_to_end(&mut bytes).expect("bytes");
        out.insert(name, bytes);
    }
    out
}

#[tokio::test]
async fn an_export_holds_the_homes_records_and_its_kept_photos_byte_for_byte() {
    for w in worlds().await {
        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        let (kept, erased) = (png(64, 48), png(40, 30));
        let mut hashes = Vec::new();
        for bytes in [&kept, &erased] {
            let up = carol
                .raw(
                    "POST",
                    "/api/v1/photos",
                    Some("image/png"),
                    bytes.clone(),
                    true,
                )
                .await;
            assert_eq!(up.status, StatusCode::CREATED, "{}: {}", w.name, up.json);
            hashes.push(up.json["hash"].as_str().expect("hash").to_owned());
        }
        let r = carol
            .post(&format!("/api/v1/photos/{}/erase", hashes[1]), json!({}))
            .await;
        assert_eq!(r.status, StatusCode::OK, "{}: {}", w.name, r.json);
        let room = make_room(&carol, "hall").await;
        let fall = analyse_in(&carol, "person-lying-on-floor", room).await;
        let robot = Client::login(&w.app, "admin", PASSWORD)
            .await
            .post("/api/v1/robots", json!({ "name": "robo" }))
            .await;
        let token = robot.json["token"].as_str().expect("token").to_owned();

        let admin = Client::login(&w.app, "ivan", PASSWORD).await;
        let res = w
            .app
            .clone()
            .oneshot(
                Request::get("/api/v1/export")
                    .header(header::COOKIE, admin.cookie.clone().expect("cookie"))
                    .body(Body::empty())
                    .expect("request"),
            )
            .await
            .expect("response");
        assert_eq!(res.status(), StatusCode::OK, "{}", w.name);
        assert_eq!(res.headers()[header::CONTENT_TYPE], "application/x-tar");
        assert!(
            res.headers()[header::CONTENT_DISPOSITION]
                .to_str()
                .is_ok_and(|d| d.starts_with("attachment;")),
            "{}",
            w.name
        );
        let bytes = res.into_body().collect().await.expect("body").to_bytes();
        let files = entries(&bytes);
        let home: Value =
            serde_json::from_slice(files.get("mars-export/home.json").expect("home.json"))
                .expect("json");
        assert_eq!(home["format"], "mars-export 1");
        assert!(
            home["analyses"]
                .as_array()
                .is_some_and(|a| a.iter().any(|x| x["id"] == fall)),
            "{}: the analysis is in it",
            w.name
        );
        assert!(
            home["alerts"].as_array().is_some_and(|a| !a.is_empty()),
            "{}: the fall's alert is in it",
            w.name
        );
        assert!(home["rooms"].to_string().contains("hall"));
        assert!(home["audit"].as_array().is_some_and(|a| a.len() > 3));
        // The kept photo byte for byte, the erased one listed only.
        let name = format!("mars-export/photos/{}.png", hashes[0]);
        let archived = files.get(&name).expect("the kept photo");
        assert_eq!(hex::encode(Sha256::digest(archived)), hashes[0]);
        assert_eq!(archived, &kept);
        assert!(
            !files.keys().any(|k| k.contains(&hashes[1])),
            "{}: an erased photo is not archived",
            w.name
        );
        let listed = home["photos"]
            .as_array()
            .and_then(|p| p.iter().find(|p| p["hash"] == hashes[1].as_str()))
            .expect("the erased photo listed");
        assert!(listed["removed_ms"].as_i64().is_some(), "{listed}");
        assert_eq!(listed["file"], Value::Null);
        // No secret is in it: tokens, password hashes.
        let text = String::from_utf8_lossy(&bytes);
        assert!(!text.contains(&token), "{}: a robot's token", w.name);
        assert!(!text.contains("$argon2"), "{}: a password hash", w.name);
        // Audited with what it held.
        let audit = admin.get("/api/v1/audit?limit=5").await.json;
        let line = audit
            .as_array()
            .and_then(|a| a.iter().find(|e| e["action"] == "export").cloned())
            .expect("an export line");
        assert_eq!(line["actor"], "user:ivan");
        assert!(
            line["detail"]
                .as_str()
                .is_some_and(|d| d.contains("1 photos")),
            "{line}"
        );
    }
}

#[tokio::test]
async fn an_export_is_a_new_file_for_its_owner_only_and_never_written_over() {
    for w in worlds().await {
        let dir = std::env::temp_dir().join(format!(
            "mars-export-{}",
            mars_storage::testing::rand_suffix()
        ));
        std::fs::create_dir_all(&dir).expect("dir");
        let to = dir.join("home.tar");
        let done = mars_server::service::export::export(
            &w.store,
            &to,
            30_000,
            &mars_wire::Actor::from("test"),
        )
        .await
        .expect("export");
        assert_eq!(done.bytes, std::fs::metadata(&to).expect("file").len());
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(&to).expect("meta").permissions().mode();
            assert_eq!(mode & 0o777, 0o600, "{}: the owner's only", w.name);
        }
        let files = entries(&std::fs::read(&to).expect("read"));
        assert!(files.contains_key("mars-export/home.json"), "{}", w.name);
        let again = mars_server::service::export::export(
            &w.store,
            &to,
            30_000,
            &mars_wire::Actor::from("test"),
        )
        .await;
        assert!(
            matches!(
                again,
                Err(mars_server::service::export::ExportError::Exists(_))
            ),
            "{}: {again:?}",
            w.name
        );
        assert_eq!(
            std::fs::read(&to).expect("read").len() as u64,
            done.bytes,
            "{}: the first archive is untouched",
            w.name
        );
    }
}

/// A photo of noise, `side` pixels square: a PNG that hardly compresses.
fn noise(side: u32, seed: u32) -> Vec<u8> {
    let mut state = seed.wrapping_mul(2_654_435_761).max(1);
    let img = image::RgbImage::from_fn(side, side, |_, _| {
        // xorshift32: a different byte each time, the same each run.
        state ^= state << 13;
        state ^= state >> 17;
        state ^= state << 5;
        let [a, b, c, _] = state.to_le_bytes();
        image::Rgb([a, b, c])
    });
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)
        .expect("png");
    out.into_inner()
}

#[tokio::test]
async fn a_download_left_part_way_is_audited_as_stopped_and_the_server_goes_on() {
    for w in worlds().await {
        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        // Three photos of about 1 MB each: more than the download holds
        // waiting for a client that has stopped reading.
        for seed in 1..=3 {
            let up = carol
                .raw(
                    "POST",
                    "/api/v1/photos",
                    Some("image/png"),
                    noise(600, seed),
                    true,
                )
                .await;
            assert_eq!(up.status, StatusCode::CREATED, "{}: {}", w.name, up.json);
        }
        let admin = Client::login(&w.app, "ivan", PASSWORD).await;
        let download = || {
            Request::get("/api/v1/export")
                .header(header::COOKIE, admin.cookie.clone().expect("cookie"))
                .body(Body::empty())
                .expect("request")
        };
        let res = w.app.clone().oneshot(download()).await.expect("response");
        assert_eq!(res.status(), StatusCode::OK, "{}", w.name);
        // The first piece arrives before the archive is done; then the
        // client goes.
        let mut body = res.into_body();
        let first = body.frame().await.expect("a piece").expect("bytes");
        assert!(
            first.data_ref().is_some_and(|d| !d.is_empty()),
            "{}",
            w.name
        );
        drop(body);
        let said = async |action: &str| -> Vec<String> {
            let audit = admin.get("/api/v1/audit?limit=20").await.json;
            audit
                .as_array()
                .into_iter()
                .flatten()
                .filter(|e| e["action"] == action)
                .filter_map(|e| e["detail"].as_str().map(str::to_owned))
                .collect()
        };
        let mut stopped = Vec::new();
        for _ in 0..200 {
            stopped = said("export_stopped").await;
            if !stopped.is_empty() {
                break;
            }
            tokio::time::sleep(std::time::Duration::from_millis(50)).await;
        }
        assert_eq!(stopped.len(), 1, "{}: the stop is audited", w.name);
        assert!(
            stopped[0].contains("Broken pipe") || stopped[0].contains("broken pipe"),
            "{}: {stopped:?}",
            w.name
        );
        assert!(
            said("export").await.is_empty(),
            "{}: not audited as whole",
            w.name
        );
        // A whole download afterwards holds the three photos, and is audited.
        let res = w.app.clone().oneshot(download()).await.expect("response");
        let bytes = res.into_body().collect().await.expect("body").to_bytes();
        let photos = entries(&bytes)
            .keys()
            .filter(|k| k.starts_with("mars-export/photos/"))
            .count();
        assert_eq!(photos, 3, "{}", w.name);
        assert_eq!(
            said("export").await.len(),
            1,
            "{}: audited before it ended",
            w.name
        );
    }
}
