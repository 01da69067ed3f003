//! Photos and depth maps that are not what they should be, and what each
//! gets: every refusal of `depth_input` with its reason, and a photo within
//! the pixel limits whose decoding would still need more memory than
//! `image_input::MAX_ALLOC`.

use mars_perception::depth_input::{
    DepthEncoding, DepthFileError, depth_from_bytes, read_depth, read_intrinsics,
};
use mars_perception::image_input::{self, ImageError, MAX_ALLOC, MAX_PIXELS};

/// A PNG of `w` x `h` pixels of one value, written a row at a time (so a
/// test never holds the image): `colour` and `depth` as the png crate says.
fn uniform_png(w: u32, h: u32, colour: png::ColorType, depth: png::BitDepth) -> Vec<u8> {
    let mut out = Vec::new();
    {
        let mut e = png::Encoder::new(&mut out, w, h);
        e.set_color(colour);
        e.set_depth(depth);
        e.set_compression(png::Compression::Fast);
        let mut writer = e.write_header().expect("header");
        let samples = match colour {
            png::ColorType::Grayscale => 1,
            png::ColorType::Rgb => 3,
            png::ColorType::Rgba => 4,
            _ => unreachable!("not used here"),
        };
        let bytes = match depth {
            png::BitDepth::Sixteen => 2,
            _ => 1,
        };
        let row = vec![0x55u8; w as usize * samples * bytes];
        let mut stream = writer.stream_writer().expect("stream");
        for _ in 0..h {
            std::io::Write::write_all(&mut stream, &row).expect("row");
        }
        stream.finish().expect("finish");
    }
    out
}

/// A 16-bit greyscale PNG of millimetres, `w` x `h`.
fn depth_png(w: u32, h: u32, mm: &[u16]) -> Vec<u8> {
    let mut out = Vec::new();
    {
        let mut e = png::Encoder::new(&mut out, w, h);
        e.set_color(png::ColorType::Grayscale);
        e.set_depth(png::BitDepth::Sixteen);
        let mut writer = e.write_header().expect("header");
        let data: Vec<u8> = mm.iter().flat_map(|v| v.to_be_bytes()).collect();
        writer.write_image_data(&data).expect("data");
    }
    out
}

#[test]
fn a_photo_within_the_pixel_limits_that_needs_more_memory_than_allowed_is_refused() {
    // 6000 x 6000 is 36 MP, under the 40 MP limit; as 16-bit RGBA it
    // decodes into 288 MB, over the 256 MiB allowed. The file itself is small.
    let (w, h) = (6000u32, 6000u32);
    assert!(u64::from(w) * u64::from(h) <= MAX_PIXELS);
    assert!(u64::from(w) * u64::from(h) * 8 > MAX_ALLOC);
    let bomb = uniform_png(w, h, png::ColorType::Rgba, png::BitDepth::Sixteen);
    assert!(bomb.len() < 4 * 1024 * 1024, "{} bytes", bomb.len());
    match image_input::decode_image(&bomb) {
        Err(e @ ImageError::NeedsTooMuchMemory { width, height }) => {
            assert_eq!((width, height), (w, h));
            assert!(e.to_string().contains("more than 256 MiB"), "{e}");
        }
        other => panic!(
            "expected NeedsTooMuchMemory, got {:?}",
            other.map(|i| i.dimensions())
        ),
    }
    assert!(matches!(
        image_input::probe(&bomb),
        Err(ImageError::NeedsTooMuchMemory { .. })
    ));
    // The same size in 8-bit RGB (108 MB) is within the limit and decodes.
    let fine = uniform_png(w, h, png::ColorType::Rgb, png::BitDepth::Eight);
    assert_eq!(
        image_input::decode_image(&fine)
            .expect("decodes")
            .dimensions(),
        (w, h)
    );
}

#[test]
fn depth_maps_decode_as_their_encoding_says() {
    // Millimetres as they are, and SUN RGB-D's (rotated left by 3 bits).
    let mm = depth_png(2, 1, &[1500, 0]);
    let d = depth_from_bytes(&mm, "d.png", DepthEncoding::Mm, (2, 1)).expect("mm");
    assert_eq!(d.at(0, 0), Some(1.5));
    assert_eq!(d.at(1, 0), None, "0 is unknown");
    let sun = depth_png(1, 1, &[1500u16.rotate_left(3)]);
    let d = depth_from_bytes(&sun, "d.png", DepthEncoding::Sunrgbd, (1, 1)).expect("sunrgbd");
    assert_eq!(d.at(0, 0), Some(1.5));
    // Raw float32 metres at the photo's size; NaN and negatives are unknown.
    let raw: Vec<u8> = [2.0f32, f32::NAN, -1.0, 0.5]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let d = depth_from_bytes(&raw, "d.f32", DepthEncoding::F32, (2, 2)).expect("f32");
    assert_eq!(
        (d.at(0, 0), d.at(1, 0), d.at(0, 1), d.at(1, 1)),
        (Some(2.0), None, None, Some(0.5))
    );
}

#[test]
fn every_depth_refusal_names_its_reason() {
    let said = |e: DepthFileError| e.to_string();
    // Raw float32 of the wrong length for the photo.
    let e = depth_from_bytes(&[0u8; 12], "d.f32", DepthEncoding::F32, (2, 2)).unwrap_err();
    assert!(
        matches!(e, DepthFileError::Depth(_)) && said(e).contains("3 values for 2x2"),
        "raw length"
    );
    // Not a PNG at all.
    let e = depth_from_bytes(b"not a png", "d.png", DepthEncoding::Mm, (1, 1)).unwrap_err();
    assert!(matches!(e, DepthFileError::Corrupt { .. }), "{e}");
    assert!(said(e).starts_with("depth d.png is damaged"));
    // A PNG cut off in its data.
    let whole = depth_png(64, 64, &[1000; 64 * 64]);
    let cut = &whole[..whole.len() / 2];
    let e = depth_from_bytes(cut, "d.png", DepthEncoding::Mm, (64, 64)).unwrap_err();
    assert!(matches!(e, DepthFileError::Corrupt { .. }), "{e}");
    // A small file whose header claims more pixels than a photo may have.
    let huge = uniform_png(9000, 10, png::ColorType::Grayscale, png::BitDepth::Sixteen);
    let e = depth_from_bytes(&huge, "d.png", DepthEncoding::Mm, (1, 1)).unwrap_err();
    assert!(matches!(e, DepthFileError::TooLarge { .. }), "{e}");
    assert!(said(e).contains("the image is 9000x10 pixels"), "too large");
    // 8-bit greyscale and colour are not depth.
    for (colour, name) in [
        (png::ColorType::Grayscale, "grey8.png"),
        (png::ColorType::Rgb, "rgb.png"),
    ] {
        let png8 = uniform_png(4, 4, colour, png::BitDepth::Eight);
        let e = depth_from_bytes(&png8, name, DepthEncoding::Mm, (4, 4)).unwrap_err();
        assert!(matches!(e, DepthFileError::NotDepth(_)), "{name}: {e}");
        assert_eq!(
            said(e),
            format!("depth {name} must be a 16-bit greyscale PNG")
        );
    }
    // Files that are not there, and intrinsics that are not a camera matrix.
    let dir = std::env::temp_dir().join(format!("mars-depth-input-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let missing = dir.join("missing.png");
    let e = read_depth(&missing, DepthEncoding::Mm, (1, 1)).unwrap_err();
    assert!(matches!(e, DepthFileError::Io { .. }) && said(e).contains("missing.png"));
    let e = read_intrinsics(&dir.join("missing.txt")).unwrap_err();
    assert!(matches!(e, DepthFileError::Io { .. }));
    for (text, why) in [
        ("1 2 3", "found 3 numbers"),
        ("525 0 319.5 0 525 x 0 0 1", "\"x\""),
        ("0 0 319.5 0 525 239.5 0 0 1", "focal"),
    ] {
        let f = dir.join("intrinsics.txt");
        std::fs::write(&f, text).expect("write");
        let e = read_intrinsics(&f).unwrap_err();
        assert!(
            matches!(e, DepthFileError::Depth(_)) && said(e).contains(why),
            "{text}: {why}"
        );
    }
    let f = dir.join("intrinsics.txt");
    std::fs::write(&f, "525 0 319.5\n0 525 239.5\n0 0 1\n").expect("write");
    assert!(read_intrinsics(&f).is_ok(), "a camera matrix row by row");
    let _ = std::fs::remove_dir_all(&dir);
}
