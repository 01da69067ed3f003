//! Photo downloads that stall: `mars serve` sends a stored photo a piece at
//! a time as the client reads it, so clients that stop reading hold a piece
//! each, not the photo, and a download that reads on gets the photo whole.

use super::serve::{Caregiver, Server, start_with, temp_db};
use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::Duration;

/// Downloads started and left unread.
const STALLED: usize = 20;

/// The resident memory of process `pid`, bytes.
fn resident_bytes(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).expect("status");
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        .expect("VmRSS")
        * 1024
}

/// A PNG of noise (it does not compress): about 20 MB.
fn big_png() -> Vec<u8> {
    let mut seed = 11u32;
    let img = image::RgbImage::from_fn(2600, 2600, |_, _| {
        seed = seed.wrapping_mul(1_103_515_245).wrapping_add(12_345);
        let v = seed.to_le_bytes();
        image::Rgb([v[1], v[2], v[3]])
    });
    let mut png = Vec::new();
    image::codecs::png::PngEncoder::new_with_quality(
        &mut png,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::NoFilter,
    )
    .write_image(img.as_raw(), 2600, 2600, image::ExtendedColorType::Rgb8)
    .expect("png");
    png
}

use image::ImageEncoder as _;

#[test]
fn stalled_photo_downloads_hold_a_piece_each_and_a_reader_gets_the_whole_photo() {
    let (_dir, db) = temp_db("downloads");
    let (server, addr) = start_with(&db, &[]);
    let pid = server.id();
    let _server = Server(server);
    let carol = Caregiver::login_from(&addr, &db, None);
    let png = big_png();
    let hash = carol.post("/photos", png.clone().into(), "image/png")["hash"]
        .as_str()
        .expect("hash")
        .to_owned();
    let request = format!(
        "GET /api/v1/photos/{hash} HTTP/1.1\r\nHost: {addr}\r\nCookie: {}\r\nConnection: close\r\n\r\n",
        carol.cookie
    );
    let download = || {
        let mut s = TcpStream::connect(&addr).expect("connect");
        s.set_read_timeout(Some(Duration::from_secs(30)))
            .expect("timeout");
        s.write_all(request.as_bytes()).expect("request");
        let mut all = Vec::new();
        s.read_to_end(&mut all).expect("read");
        let at = all
            .windows(4)
            .position(|w| w == b"\r\n\r\n")
            .expect("a head")
            + 4;
        (
            String::from_utf8_lossy(&all[..at]).into_owned(),
            all[at..].to_vec(),
        )
    };
    // Once, whole, before anything stalls (and to warm the allocator).
    let (head, body) = download();
    assert!(head.starts_with("HTTP/1.1 200"), "{head}");
    assert!(
        head.to_ascii_lowercase()
            .contains(&format!("content-length: {}", png.len())),
        "{head}"
    );
    assert!(body == png, "the photo comes back byte for byte");
    let before = resident_bytes(pid);

    // Downloads whose clients read the head and then nothing.
    let stalled: Vec<TcpStream> = (0..STALLED)
        .map(|_| {
            let mut s = TcpStream::connect(&addr).expect("connect");
            s.write_all(request.as_bytes()).expect("request");
            let mut head = [0u8; 64];
            s.set_read_timeout(Some(Duration::from_secs(10)))
                .expect("timeout");
            let n = s.read(&mut head).expect("a first answer");
            assert!(head[..n].starts_with(b"HTTP/1.1 200"));
            s
        })
        .collect();
    // The server sends until each socket's buffers are full, then waits.
    std::thread::sleep(Duration::from_secs(3));
    let grown = resident_bytes(pid).saturating_sub(before);
    // Holding the photo per download would be 20 x 20 MB = 400 MB.
    assert!(
        grown < 100 * 1024 * 1024,
        "{STALLED} stalled downloads of a {} MB photo grew the server by {} MB",
        png.len() / 1_000_000,
        grown / 1_000_000
    );
    // A download that reads on while they stall gets the photo whole.
    let (head, body) = download();
    assert!(head.starts_with("HTTP/1.1 200"), "{head}");
    assert!(body == png, "the photo comes back byte for byte");
    drop(stalled);
}
