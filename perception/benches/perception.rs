//! Cost of photo -> scene on a 640 x 480 photo: decode, detect (letterbox,
//! ONNX Runtime, decoding, NMS), the household-hazard classifier, the pose
//! model on one person, BlazePose's person detector, geometry, and all of it
//! together, with and without the classifier, the person detector and the
//! pose model; and a phone-sized photo (4032 x 3024) through decode, one
//! model input's resize and the whole of it.
//!
//! `cargo bench -p mars-perception --bench perception` after
//! `./scripts/setup-models.sh`; the photo is Debian darknet's person.jpg
//! resized to 640 x 480 and encoded as JPEG. Without models or photo it says
//! so and measures nothing.

use criterion::{Criterion, criterion_group, criterion_main};
use mars_core::optics::camera::CameraModel;
use mars_core::perception::detection::scene_from_detections;
use mars_core::scene::ImageInfo;
use mars_perception::{Detector, Perception, decode_image};
use std::hint::black_box;
use std::path::PathBuf;

fn photo_640x480() -> Option<Vec<u8>> {
    photo(640, 480)
}

/// Debian darknet's person.jpg resized to `width` x `height`, as JPEG.
fn photo(width: u32, height: u32) -> Option<Vec<u8>> {
    let src = std::fs::read("/usr/share/darknet/data/person.jpg").ok()?;
    let img = image::load_from_memory(&src).ok()?.resize_exact(
        width,
        height,
        image::imageops::FilterType::Triangle,
    );
    let mut out = std::io::Cursor::new(Vec::new());
    img.to_rgb8()
        .write_to(&mut out, image::ImageFormat::Jpeg)
        .ok()?;
    Some(out.into_inner())
}

fn bench(c: &mut Criterion) {
    let dir = std::env::var_os("MARS_MODELS_DIR")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models"));
    let (Some(bytes), Ok(mut perception), Ok(mut detector)) = (
        photo_640x480(),
        Perception::load(&dir),
        Detector::load(&dir),
    ) else {
        eprintln!(
            "SKIPPED: needs ./scripts/setup-models.sh and /usr/share/darknet/data/person.jpg"
        );
        return;
    };
    let mut g = c.benchmark_group("perception_640x480");
    g.bench_function("decode_jpeg", |b| {
        b.iter(|| decode_image(black_box(&bytes)))
    });
    let image = decode_image(&bytes).expect("decode");
    g.bench_function("detect", |b| b.iter(|| detector.detect(black_box(&image))));
    let dets = detector.detect(&image).expect("detect");
    let cam = CameraModel::assumed(640, 480);
    let info = ImageInfo {
        width_px: 640,
        height_px: 480,
    };
    g.bench_function("geometry", |b| {
        b.iter(|| scene_from_detections(info, black_box(&dets), &cam, "bench"))
    });
    if let Ok(mut classifier) = mars_perception::classifier::Classifier::load(&dir) {
        // The household-hazard classifier: the photo and its four quarters.
        g.bench_function("classify", |b| {
            b.iter(|| classifier.classify(black_box(&image)))
        });
    }
    // What the dashboard runs: detector, fire rule, classifier, pose, Open Images detector, geometry.
    g.bench_function("photo_to_scene", |b| {
        b.iter(|| perception.perceive(black_box(&bytes)))
    });
    if let Ok(p) = Perception::load(&dir) {
        let mut detector_only = p.without_classifier().without_pose().without_open_images();
        g.bench_function("photo_to_scene_detector_only", |b| {
            b.iter(|| detector_only.perceive(black_box(&bytes)))
        });
    }
    // Each default model's share of the whole: the pipeline without it.
    if let Ok(p) = Perception::load(&dir) {
        let mut no_classifier = p.without_classifier();
        g.bench_function("photo_to_scene_without_classifier", |b| {
            b.iter(|| no_classifier.perceive(black_box(&bytes)))
        });
    }
    if let Ok(p) = Perception::load(&dir) {
        let mut no_pose = p.without_pose();
        g.bench_function("photo_to_scene_without_pose", |b| {
            b.iter(|| no_pose.perceive(black_box(&bytes)))
        });
    }
    if let Ok(p) = Perception::load(&dir) {
        let mut no_finder = p.without_person_detector();
        g.bench_function("photo_to_scene_without_person_detector", |b| {
            b.iter(|| no_finder.perceive(black_box(&bytes)))
        });
    }
    if let Ok(p) = Perception::load(&dir) {
        let mut no_open_images = p.without_open_images();
        g.bench_function("photo_to_scene_without_open_images", |b| {
            b.iter(|| no_open_images.perceive(black_box(&bytes)))
        });
    }
    if let Ok(mut oi) = mars_perception::open_images::OpenImagesDetector::load(&dir) {
        // The Open Images detector (footwear, boxes, bottles) on the whole photo.
        g.bench_function("open_images", |b| b.iter(|| oi.detect(black_box(&image))));
    }
    if let Ok(mut finder) = mars_perception::person_detector::PersonDetector::load(&dir) {
        // BlazePose's person detector on the whole photo.
        g.bench_function("find_people", |b| {
            b.iter(|| finder.detect(black_box(&image)))
        });
    }
    if let (Ok(mut pose), Some(person)) = (
        mars_perception::pose::PoseEstimator::load(&dir),
        dets.iter().find(|d| d.label == "person"),
    ) {
        // One person standing: the upright crop is sure, the turns are skipped.
        g.bench_function("pose_one_person", |b| {
            b.iter(|| pose.estimate(black_box(&image), person.box_px))
        });
        // That person's face read for an age: one run a surely posed person.
        if let (Ok(mut faces), Ok(Some(posed))) = (
            mars_perception::face_age::FaceAgeModel::load(&dir),
            pose.estimate(&image, person.box_px),
        ) && matches!(faces.age(&image, &posed.face), Ok(Some(_)))
        {
            g.bench_function("face_age_one_person", |b| {
                b.iter(|| faces.age(black_box(&image), &posed.face))
            });
        }
    }
    g.finish();
    phone_photo(c, &mut perception);
}

/// A phone's photo (4032 x 3024, the same picture): how cost grows with
/// the image's size. `resize_*`: one model input (YOLO's 416 x 312) made by
/// [`mars_perception::resize`] (a block average first) against the image
/// crate's filter alone.
fn phone_photo(c: &mut Criterion, perception: &mut Perception) {
    let Some(bytes) = photo(4032, 3024) else {
        return;
    };
    let image = decode_image(&bytes).expect("decode");
    let mut g = c.benchmark_group("perception_4032x3024");
    g.sample_size(10);
    g.bench_function("decode_jpeg", |b| {
        b.iter(|| decode_image(black_box(&bytes)))
    });
    use mars_perception::resize::{FilterType, resize};
    g.bench_function("resize_to_416", |b| {
        b.iter(|| resize(black_box(&image), 416, 312, FilterType::Triangle))
    });
    g.bench_function("resize_to_416_filter_only", |b| {
        b.iter(|| image::imageops::resize(black_box(&image), 416, 312, FilterType::Triangle))
    });
    g.bench_function("photo_to_scene", |b| {
        b.iter(|| perception.perceive(black_box(&bytes)))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
