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
