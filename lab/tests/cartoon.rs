//! `mars-lab cartoon` as a researcher runs it: a photo in, a new PNG of the
//! same size out, the same picture for the same seed; a file there already
//! is never written over, and a file that is not a photo is refused by name.

use std::path::PathBuf;
use std::process::Command;

/// A new empty folder for one test.
fn folder(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mars-lab-cartoon-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("folder");
    dir
}

fn cartoon(photo: &std::path::Path, out: &std::path::Path, seed: &str) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_mars-lab"))
        .args(["cartoon", "--seed", seed])
        .arg(photo)
        .arg(out)
        .output()
        .expect("mars-lab runs")
}

#[test]
fn a_photo_is_drawn_the_same_for_a_seed_and_nothing_is_written_over() {
    let dir = folder("draw");
    let photo = dir.join("room.png");
    image::RgbImage::from_fn(90, 60, |x, y| {
        image::Rgb([(x * 2) as u8, (y * 4) as u8, 120])
    })
    .save(&photo)
    .expect("photo");
    let (a, b) = (dir.join("a.png"), dir.join("b.png"));
    for out in [&a, &b] {
        let o = cartoon(&photo, out, "5");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(String::from_utf8_lossy(&o.stdout).contains("seed 5"));
    }
    let drawn = image::open(&a).expect("a PNG").to_rgb8();
    assert_eq!(drawn.dimensions(), (90, 60));
    assert_eq!(std::fs::read(&a).expect("a"), std::fs::read(&b).expect("b"));

    let before = std::fs::read(&a).expect("a");
    let o = cartoon(&photo, &a, "6");
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("never written over"));
    assert_eq!(std::fs::read(&a).expect("a"), before, "the drawing stays");

    let text = dir.join("notes.jpg");
    std::fs::write(&text, "not a photo").expect("text");
    let o = cartoon(&text, &dir.join("c.png"), "5");
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("notes.jpg"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        !dir.join("c.png").exists(),
        "nothing is written for a bad photo"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
