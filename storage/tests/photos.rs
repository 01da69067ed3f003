//! Stored photos read back a piece at a time, against SQLite always and
//! PostgreSQL when it is reachable (see `queue.rs` for how).

use mars_storage::testing::stores;

#[tokio::test]
async fn a_photo_read_in_pieces_is_the_photo() {
    // Bytes that differ at every offset, 3.5 MiB: three whole pieces and a part.
    let bytes: Vec<u8> = (0..3_670_016u32).map(|i| (i % 251) as u8).collect();
    const PIECE: u32 = 1024 * 1024;
    for (name, s) in stores().await {
        let info = s
            .photos()
            .put_photo(&bytes, "image/png", 10, 10)
            .await
            .expect("stored");
        let mut back = Vec::new();
        let mut at = 0u32;
        while (at as usize) < bytes.len() {
            let piece = s
                .photos()
                .photo_piece(&info.hash, at, PIECE)
                .await
                .expect("read")
                .expect("known");
            assert!(!piece.is_empty(), "{name}: piece at {at}");
            at += piece.len() as u32;
            back.extend(piece);
        }
        assert!(back == bytes, "{name}: the pieces are the photo");
        let past = s
            .photos()
            .photo_piece(&info.hash, at, PIECE)
            .await
            .expect("read")
            .expect("known");
        assert!(past.is_empty(), "{name}: nothing past the end");
        assert!(
            s.photos()
                .photo_piece("0".repeat(64).as_str(), 0, PIECE)
                .await
                .expect("read")
                .is_none(),
            "{name}: an unknown hash"
        );
    }
}

#[tokio::test]
async fn retention_removes_old_photos_bytes_keeps_their_rows_and_audits_what_went() {
    for (name, s) in stores().await {
        let old = s
            .photos()
            .put_photo(b"old photo", "image/png", 4, 3)
            .await
            .expect("stored");
        let now = mars_storage::now_ms();
        let system = mars_wire::Actor::from("system");
        // Nothing was stored before an hour ago: nothing goes.
        let gone = s
            .photos()
            .remove_photos_before(now - 3_600_000, now, &system, "test")
            .await
            .expect("sweep");
        assert!(gone.is_empty(), "{name}: {gone:?}");
        assert!(
            s.photos()
                .photo_info(&old.hash)
                .await
                .expect("info")
                .is_some(),
            "{name}"
        );

        // An hour on, it was stored before the cutoff: its bytes go, once.
        let later = now + 3_600_000;
        let gone = s
            .photos()
            .remove_photos_before(later - 60_000, later, &system, "stored more than a day ago")
            .await
            .expect("sweep");
        assert_eq!(gone.as_slice(), std::slice::from_ref(&old.hash), "{name}");
        assert!(
            s.photos()
                .photo_info(&old.hash)
                .await
                .expect("info")
                .is_none(),
            "{name}"
        );
        assert!(
            s.photos()
                .photo_bytes(&old.hash)
                .await
                .expect("bytes")
                .is_none(),
            "{name}"
        );
        assert!(
            s.photos()
                .photo_piece(&old.hash, 0, 1024)
                .await
                .expect("piece")
                .is_none(),
            "{name}"
        );
        assert_eq!(
            s.photos().removed_ms(&old.hash).await.expect("removed"),
            Some(later),
            "{name}"
        );
        let again = s
            .photos()
            .remove_photos_before(later, later, &system, "again")
            .await
            .expect("sweep");
        assert!(
            again.is_empty(),
            "{name}: a removed photo is not removed twice"
        );
        let audit = s.audit_log().await.expect("audit");
        let rows: Vec<_> = audit
            .iter()
            .filter(|e| e.action == "photos_removed")
            .collect();
        assert_eq!(rows.len(), 1, "{name}: {rows:?}");
        assert_eq!(rows[0].actor.to_string(), "system", "{name}");
        assert_eq!(
            rows[0].detail,
            format!("1 photo(s) stored more than a day ago: {}", old.hash),
            "{name}"
        );

        // The same bytes uploaded again bring the photo back.
        s.photos()
            .put_photo(b"old photo", "image/png", 4, 3)
            .await
            .expect("stored again");
        let (_, bytes) = s
            .photos()
            .photo_bytes(&old.hash)
            .await
            .expect("bytes")
            .expect("back");
        assert_eq!(bytes, b"old photo", "{name}");
        assert_eq!(
            s.photos().removed_ms(&old.hash).await.expect("removed"),
            None,
            "{name}"
        );
    }
}
