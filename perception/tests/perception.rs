//! Perception on real photos through the real models, and every kind of bad
//! upload. The models come from `./scripts/setup-models.sh`; the photos from
//! Debian's `darknet` package (`/usr/share/darknet/data`), which
//! `./scripts/test.sh` installs. Without them these tests say so and skip,
//! unless `MARS_REQUIRE_MODELS=1` (set by the test script), which makes a
//! missing model a failure. The labelled household photos of
//! `../shared/data` are required whenever that folder is there; under CI
//! every skip is a failure (`tests/support/skip.rs`). The labelled photos
//! of people (`tests/people`, their sources and licences in its labels)
//! are in the repository; the tests here use its reporting half.

#[path = "../../tests/support/skip.rs"]
mod skip;

use mars_perception::{ImageError, Perception, PerceptionError, decode_image};
use std::path::{Path, PathBuf};

const PHOTOS: &str = "/usr/share/darknet/data";

fn models() -> Option<PathBuf> {
    let dir = std::env::var_os("MARS_MODELS_DIR")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models"));
    let ok = dir.join("yolov3-tiny.onnx").is_file()
        && dir.join("onnxruntime/libonnxruntime.so").is_file();
    if ok {
        return Some(dir);
    }
    skip::skip_unless_required(
        "MARS_REQUIRE_MODELS",
        &format!(
            "models missing in {} (run ./scripts/setup-models.sh)",
            dir.display()
        ),
    );
    None
}

/// A model a test needs is missing: a failure under `MARS_REQUIRE_MODELS=1`,
/// else the test says it skipped and why.
fn skip_missing(what: &str, fix: &str) {
    skip::skip_unless_required("MARS_REQUIRE_MODELS", &format!("{what} missing ({fix})"));
}

/// The models with the pose model loaded, or `None` (skipped, or a failure
/// under `MARS_REQUIRE_MODELS=1`) when it is missing.
fn with_pose() -> Option<Perception> {
    let dir = models()?;
    let p = Perception::load(&dir).expect("models load");
    if !p.has_pose() {
        skip_missing(
            &format!("pose model in {}", dir.display()),
            "run ./scripts/setup-models.sh",
        );
        return None;
    }
    Some(p)
}

/// A photo of the shared household set (development data, not in the
/// repository); `None`, saying it skipped, when the set is not present.
fn household(name: &str) -> Option<Vec<u8>> {
    skip::shared_file("household", name)
}

/// The scene of a shared household photo with the pose model on; `None`
/// (said) when the model or the photo is not there.
fn posed_household(name: &str) -> Option<mars_core::scene::SceneDescription> {
    let mut p = with_pose()?;
    let bytes = household(name)?;
    Some(p.perceive(&bytes).expect("perceive").scene)
}

/// The scene's first person object.
fn first_person(scene: &mars_core::scene::SceneDescription) -> &mars_core::scene::SceneObject {
    scene
        .objects
        .iter()
        .find(|o| o.label == "person")
        .expect("a person")
}

fn photo(name: &str) -> Option<Vec<u8>> {
    let p = Path::new(PHOTOS).join(name);
    match std::fs::read(&p) {
        Ok(b) => Some(b),
        Err(_) => {
            skip::skip_unless_required(
                "MARS_REQUIRE_MODELS",
                &format!("{} missing (apt-get install darknet)", p.display()),
            );
            None
        }
    }
}

fn labels(p: &mut Perception, bytes: &[u8]) -> Vec<(String, f64)> {
    let out = p.perceive(bytes).expect("perceive");
    out.detections
        .iter()
        .map(|d| (d.label.clone(), d.confidence.get()))
        .collect()
}

fn has(found: &[(String, f64)], label: &str, min: f64) -> bool {
    found.iter().any(|(l, c)| l == label && *c >= min)
}

#[test]
fn real_photos_show_what_a_person_sees() {
    let Some(dir) = models() else { return };
    let mut p = Perception::load(&dir).expect("models load");
    if let Some(b) = photo("person.jpg") {
        let f = labels(&mut p, &b);
        // A woman with her dog and her horse.
        assert!(
            has(&f, "person", 0.8) && has(&f, "dog", 0.6) && has(&f, "horse", 0.6),
            "{f:?}"
        );
        let scene = p.perceive(&b).expect("perceive").scene;
        let user = scene.user.as_ref().expect("the person is the user");
        assert!(
            user.position_m.is_some_and(|u| u.y_m > 0.5 && u.y_m < 10.0),
            "{user:?}"
        );
        let person = scene
            .object(user.object.as_ref().expect("object"))
            .expect("person");
        let [x0, y0, x1, y1]: [f64; 4] = person.box_px.expect("box").into();
        // The person stands in the left-middle of the 640 x 424 photo.
        assert!(
            x0 > 100.0 && x1 < 350.0 && y0 < 200.0 && y1 > 300.0,
            "{x0} {y0} {x1} {y1}"
        );
        assert!(scene.notes.iter().any(|n| n.contains("flat-floor")));
        // The photo's EXIF says 75 mm (35 mm equivalent): a 27 degree view, not the assumed 60.
        assert!(
            scene
                .notes
                .iter()
                .any(|n| n.contains("EXIF focal length 75 mm")),
            "{:?}",
            scene.notes
        );
    }
    if let Some(b) = photo("dog.jpg") {
        let f = labels(&mut p, &b);
        assert!(has(&f, "dog", 0.4) && has(&f, "bicycle", 0.3), "{f:?}");
    }
    if let Some(b) = photo("horses.jpg") {
        let f = labels(&mut p, &b);
        assert!(has(&f, "horse", 0.4), "{f:?}");
        assert!(
            !has(&f, "person", 0.5),
            "no people in the horses photo: {f:?}"
        );
    }
}

/// A phone-sized photo (the same picture at 2560 x 1696: large enough
/// that every model's input is first averaged down in blocks,
/// `mars_perception::resize`) gives what the photo gives: the same sure
/// objects at nearly the same confidence, where they are in its pixels.
#[test]
fn a_phone_sized_photo_gives_what_the_small_one_gives() {
    let Some(dir) = models() else { return };
    let Some(bytes) = photo("person.jpg") else {
        return;
    };
    let mut p = Perception::load(&dir).expect("models load");
    let small = decode_image(&bytes).expect("decode");
    let (w, h) = small.dimensions();
    let factor = 4;
    let large = image::imageops::resize(
        &small,
        w * factor,
        h * factor,
        image::imageops::FilterType::Triangle,
    );
    let mut jpeg = std::io::Cursor::new(Vec::new());
    large
        .write_to(&mut jpeg, image::ImageFormat::Jpeg)
        .expect("encode");
    let found = |p: &mut Perception, bytes: &[u8]| {
        let mut v: Vec<(String, f64, [f64; 4])> = p
            .perceive(bytes)
            .expect("perceive")
            .detections
            .iter()
            .map(|d| (d.label.clone(), d.confidence.get(), d.box_px.into()))
            .collect();
        v.sort_by(|a, b| a.0.cmp(&b.0).then(b.1.total_cmp(&a.1)));
        v
    };
    let (a, b) = (found(&mut p, &bytes), found(&mut p, &jpeg.into_inner()));
    let f = f64::from(factor);
    // Each sure find of either photo is in the other (a borderline class,
    // the horse's "sheep" at 0.43 and 0.55, may fall either side of 0.5).
    for (from, to, scale) in [(&a, &b, f), (&b, &a, 1.0 / f)] {
        for (label, conf, bx) in from.iter().filter(|d| d.1 >= 0.6) {
            let twin = to
                .iter()
                .filter(|d| &d.0 == label)
                .min_by(|x, y| (x.1 - conf).abs().total_cmp(&(y.1 - conf).abs()))
                .unwrap_or_else(|| panic!("{label} {conf} in one photo only:\n{a:?}\n{b:?}"));
            assert!(
                (twin.1 - conf).abs() < 0.1,
                "{label}: {conf} against {}",
                twin.1
            );
            for k in 0..4 {
                assert!(
                    (twin.2[k] - bx[k] * scale).abs() < 8.0 * f.max(scale),
                    "{label}: {bx:?} x {scale} against {:?}",
                    twin.2
                );
            }
        }
    }
}

fn png_header(width: u32, height: u32) -> Vec<u8> {
    fn crc32(data: &[u8]) -> u32 {
        let mut c = 0xFFFF_FFFFu32;
        for b in data {
            c ^= u32::from(*b);
            for _ in 0..8 {
                c = if c & 1 != 0 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
        }
        !c
    }
    let mut ihdr = b"IHDR".to_vec();
    ihdr.extend(width.to_be_bytes());
    ihdr.extend(height.to_be_bytes());
    ihdr.extend([8, 2, 0, 0, 0]);
    let mut out = vec![0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'];
    out.extend(13u32.to_be_bytes());
    out.extend(&ihdr);
    out.extend(crc32(&ihdr).to_be_bytes());
    // An empty IDAT and the IEND chunk, so the header can be read to its end.
    for chunk in [&b"IDAT"[..], &b"IEND"[..]] {
        out.extend(0u32.to_be_bytes());
        out.extend(chunk);
        out.extend(crc32(chunk).to_be_bytes());
    }
    out
}

fn small_jpeg() -> Vec<u8> {
    let img = image::RgbImage::from_fn(64, 48, |x, y| {
        image::Rgb([(x * 4) as u8, (y * 5) as u8, 90])
    });
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Jpeg)
        .expect("encode");
    out.into_inner()
}

#[test]
fn bad_uploads_get_clear_errors() {
    assert!(matches!(decode_image(&[]), Err(ImageError::Empty)));
    let text = decode_image(b"hello, this is not a photo").unwrap_err();
    assert!(matches!(text, ImageError::Unsupported(_)), "{text}");
    assert!(text.to_string().contains("JPEG, PNG or WebP"));
    let gif = decode_image(b"GIF89a\x01\x00\x01\x00\x00\x00\x00;").unwrap_err();
    assert!(matches!(gif, ImageError::Unsupported(Some(_))), "{gif}");
    // A 20000 x 20000 PNG is refused from its header, before any pixel is allocated.
    let huge = decode_image(&png_header(20000, 20000)).unwrap_err();
    assert!(
        matches!(
            huge,
            ImageError::TooLarge {
                width: 20000,
                height: 20000
            }
        ),
        "{huge}"
    );
    let zero = decode_image(&png_header(0, 10)).unwrap_err();
    assert!(
        matches!(zero, ImageError::NoPixels { .. } | ImageError::Corrupt(_)),
        "{zero}"
    );
    // A truncated JPEG and random bytes behind a JPEG signature.
    let jpeg = small_jpeg();
    assert!(decode_image(&jpeg).is_ok());
    let cut = decode_image(&jpeg[..jpeg.len() / 2]);
    assert!(matches!(cut, Err(ImageError::Corrupt(_))), "{cut:?}");
    let mut noise = vec![0xFF, 0xD8, 0xFF, 0xE0];
    noise.extend((0..5000u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 24) as u8));
    assert!(matches!(decode_image(&noise), Err(ImageError::Corrupt(_))));
    // Too many bytes.
    let big = vec![0u8; mars_perception::image_input::MAX_BYTES + 1];
    assert!(matches!(
        decode_image(&big),
        Err(ImageError::TooManyBytes(_))
    ));
}

#[test]
fn bad_uploads_through_the_whole_agent_lose_nothing() {
    let Some(dir) = models() else { return };
    let mut p = Perception::load(&dir).expect("models load");
    let err = p
        .perceive(b"not an image")
        .expect_err("a text is not a photo");
    assert!(matches!(err, PerceptionError::Image(_)), "{err}");
    // The agent keeps working after a bad upload.
    assert!(p.perceive(&small_jpeg()).is_ok());
}

#[test]
fn a_missing_model_names_the_fix() {
    let empty = std::env::temp_dir().join(format!("mars-no-models-{}", std::process::id()));
    std::fs::create_dir_all(&empty).expect("dir");
    let err = Perception::load(&empty).err().expect("error");
    let text = err.to_string();
    assert!(
        text.contains("missing") && text.contains("setup-models.sh"),
        "{text}"
    );
}

/// Optional: the fire rule on the development photos in ../shared/data (not on a
/// user's machine; skipped with a message when absent).
#[test]
fn fire_rule_on_the_development_photos() {
    let Some(dir) = skip::shared_set("household") else {
        return;
    };
    let fires = ["10.jpg", "217.jpg", "307.jpg", "334.jpg"];
    let mut flagged = Vec::new();
    for entry in std::fs::read_dir(&dir).expect("read dir") {
        let path = entry.expect("entry").path();
        let image = decode_image(&std::fs::read(&path).expect("read")).expect("decode");
        let (w, h) = image.dimensions();
        if !mars_core::perception::fire::detect_fire(image.as_raw(), w, h).is_empty() {
            flagged.push(
                path.file_name()
                    .expect("name")
                    .to_string_lossy()
                    .into_owned(),
            );
        }
    }
    flagged.sort();
    let mut want: Vec<String> = fires.iter().map(|s| s.to_string()).collect();
    want.sort();
    assert_eq!(flagged, want);
}

#[test]
fn the_fall_detector_marks_a_person_on_the_floor_as_lying() {
    let Some(dir) = models() else { return };
    if !dir.join(mars_perception::fall::MODEL).is_file() {
        skip_missing("fall model", "./scripts/setup-models.sh --fall");
        return;
    }
    let Some(bytes) = photo("person.jpg") else {
        return;
    };
    let mut p = Perception::load(&dir)
        .expect("models")
        .with_fall_detector(&dir)
        .expect("fall model");
    // Standing: nobody lies.
    let upright = p.perceive(&bytes).expect("perceive").scene;
    assert_ne!(upright.user_posture(), mars_core::scene::Posture::Lying);
    // The same woman turned on her side: lying, and the risk agent ranks it High.
    let img = image::load_from_memory(&bytes).expect("decode").rotate90();
    let mut rotated = std::io::Cursor::new(Vec::new());
    img.write_to(&mut rotated, image::ImageFormat::Jpeg)
        .expect("encode");
    let scene = p.perceive(rotated.get_ref()).expect("perceive").scene;
    assert_eq!(
        scene.user_posture(),
        mars_core::scene::Posture::Lying,
        "{:?}",
        scene.objects
    );
    assert!(scene.notes.iter().any(|n| n.contains("AGPL-3.0")));
    let report = mars_core::risk::rules::assess(
        &scene,
        &mars_core::UserProfile::default(),
        &mars_core::RobotProfile::default(),
    );
    assert_eq!(report.risks[0].level, mars_core::risk::Level::High);
    assert_eq!(
        report.risks[0].findings[0].rule,
        mars_core::risk::RuleId::PersonLying
    );
}

/// Living-room photos from the development set in ../shared/data (present
/// beside the checkout on the project's machines and in CI, not on a user's;
/// skipped with a message when absent).
#[test]
fn living_room_photos_show_chairs_a_couch_and_people() {
    let Some(models) = models() else { return };
    let Some(dir) = skip::shared_set("household") else {
        return;
    };
    let mut p = Perception::load(&models).expect("models");
    let f = labels(
        &mut p,
        &std::fs::read(dir.join("388.jpg")).expect("388.jpg"),
    );
    assert!(
        has(&f, "chair", 0.6) && has(&f, "person", 0.5),
        "388: {f:?}"
    );
    let f = labels(
        &mut p,
        &std::fs::read(dir.join("370.jpg")).expect("370.jpg"),
    );
    assert!(has(&f, "sofa", 0.8), "370: {f:?}");
    let scene = p
        .perceive(&std::fs::read(dir.join("370.jpg")).expect("370.jpg"))
        .expect("scene")
        .scene;
    let room = scene.room();
    assert_eq!(
        room.room_type,
        mars_core::scene::RoomType::LivingRoom,
        "{room:?}"
    );
    assert_eq!(room.source, mars_core::scene::RoomSource::DetectedObjects);
}

/// The image-encoder slot, with the tiny test encoder from
/// `./scripts/setup-models.sh --test-encoder` (no CLIP can be had offline).
#[test]
fn an_image_encoder_sets_the_room_type_and_f_global() {
    let Some(dir) = models() else { return };
    let model = dir.join("test/tiny-encoder.onnx");
    if !model.is_file() {
        skip_missing("test encoder", "./scripts/setup-models.sh --test-encoder");
        return;
    }
    let protos = std::env::temp_dir().join(format!("mars-protos-{}.json", std::process::id()));
    std::fs::write(
        &protos,
        r#"{"kitchen": [1, 0, 0, 0, 0, 0, 0, 0], "bathroom": [0, 0, 1, 0, 0, 0, 0, 0]}"#,
    )
    .expect("write");
    let mut p = Perception::load(&dir)
        .expect("models")
        .with_image_encoder(&dir, &model, &protos)
        .expect("encoder");
    let encode = |c: [u8; 3]| {
        let img = image::RgbImage::from_pixel(320, 240, image::Rgb(c));
        let mut out = std::io::Cursor::new(Vec::new());
        img.write_to(&mut out, image::ImageFormat::Png)
            .expect("encode");
        out.into_inner()
    };
    let red = p.perceive(&encode([255, 0, 0])).expect("perceive").scene;
    let room = red.room.expect("room set");
    assert_eq!(room.room_type, mars_core::scene::RoomType::Kitchen);
    assert_eq!(room.source, mars_core::scene::RoomSource::ImageModel);
    let e = red.global_embedding.as_ref().expect("F_global");
    assert_eq!(e.len(), 8);
    assert!((e.iter().map(|x| x * x).sum::<f32>() - 1.0).abs() < 1e-4);
    let blue = p.perceive(&encode([0, 0, 255])).expect("perceive").scene;
    assert_eq!(
        blue.room.expect("room").room_type,
        mars_core::scene::RoomType::Bathroom
    );
    assert!(blue.notes.iter().any(|n| n.contains("image encoder")));
    // Prototypes of another length than the embedding are refused with the reason.
    std::fs::write(&protos, r#"{"kitchen": [1, 0, 0]}"#).expect("write");
    let mut bad = Perception::load(&dir)
        .expect("models")
        .with_image_encoder(&dir, &model, &protos)
        .expect("loads; the length is checked on use");
    let err = bad
        .perceive(&encode([1, 2, 3]))
        .expect_err("dimension mismatch");
    assert!(err.to_string().contains("embedding has 8 values"), "{err}");
}

/// The risk of a scene, analysed for the child preset, with a finding of `rule`.
fn child_risk(
    scene: &mars_core::scene::SceneDescription,
    rule: mars_core::risk::RuleId,
) -> mars_core::risk::Risk {
    let child = mars_core::UserProfile::preset("child").expect("child preset");
    let report = mars_core::analyze(
        scene,
        &child,
        &mars_core::RobotProfile::default(),
        mars_core::Ablation::default(),
    );
    let risks = report.risks.expect("risks").risks;
    risks
        .into_iter()
        .find(|r| r.findings.iter().any(|f| f.rule == rule))
        .unwrap_or_else(|| panic!("a risk of {rule:?}"))
}

/// FNV-1a, 64 bits: names a model input's exact bytes in the reference file.
fn fnv1a64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The converted classifier computes what the published model computes: on
/// each of the crops it is given for Debian's photos, its 1000 outputs are
/// within rounding of TensorFlow Lite's interpreter running the source
/// TFLite file on the same bytes (`tests/classifier_reference.json`, made by
/// `scripts/classifier_reference.py`): at most 4/256 apart on any class and
/// 10/256 over all of them (the uint8 graph: 2 and 4; the int8 one: 31 and 77). ONNX
/// Runtime's int8 kernels on x86 without VNNI overflow 16-bit sums; the
/// setup's `--uint8` rewrite avoids them (the int8 graph was up to 32/256
/// off on household photos and changed the top class of 22% of crops).
///
/// `MARS_CLASSIFIER_DUMP=DIR` writes the crops to DIR for the script instead.
#[test]
fn the_classifier_gives_what_tensorflow_lite_gives_on_the_same_crops() {
    let Some(dir) = models() else { return };
    if !dir.join(mars_perception::classifier::MODEL).is_file() {
        skip_missing(
            &format!("classifier in {}", dir.display()),
            "run ./scripts/setup-models.sh",
        );
        return;
    }
    let reference: serde_json::Value =
        serde_json::from_str(include_str!("classifier_reference.json"))
            .expect("the reference file is JSON");
    let dump = std::env::var_os("MARS_CLASSIFIER_DUMP").map(PathBuf::from);
    let mut classifier = mars_perception::classifier::Classifier::load(&dir).expect("classifier");
    let mut listed = Vec::new();
    let mut checked = 0;
    for name in ["dog.jpg", "person.jpg"] {
        let Some(bytes) = photo(name) else { return };
        let image = decode_image(&bytes).expect("decode");
        let inputs = mars_perception::classifier::model_inputs(&image);
        let outputs = classifier.raw_scores(&image).expect("classify");
        for (k, ((region, input), output)) in inputs.iter().zip(&outputs).enumerate() {
            let hash = format!("{:016x}", fnv1a64(input.as_raw()));
            if let Some(out) = &dump {
                let file = format!("{name}-{k}.rgb");
                std::fs::create_dir_all(out).expect("dump folder");
                std::fs::write(out.join(&file), input.as_raw()).expect("dump");
                listed.push(serde_json::json!({"photo": name, "region": region, "fnv1a64": hash, "file": file}));
                continue;
            }
            let expected = reference["crops"]
                .as_array()
                .expect("crops")
                .iter()
                .find(|c| c["photo"] == name && c["region"] == *region)
                .unwrap_or_else(|| panic!("no reference for {name}, {region}"));
            assert_eq!(
                expected["fnv1a64"], hash,
                "{name}, {region}: the crop's bytes changed (JPEG decoding or resizing): \
                 re-make tests/classifier_reference.json with scripts/classifier_reference.py"
            );
            let mut want = [0u8; 1000];
            for (class, v) in expected["scores"].as_object().expect("scores") {
                want[class.parse::<usize>().expect("class")] =
                    u8::try_from(v.as_u64().expect("u8")).expect("u8");
            }
            let diffs: Vec<u32> = want
                .iter()
                .zip(output)
                .map(|(&a, &b)| u32::from(a.abs_diff(b)))
                .collect();
            let (max, total) = (
                diffs.iter().max().copied().unwrap_or(0),
                diffs.iter().sum::<u32>(),
            );
            assert!(
                max <= 4 && total <= 10,
                "{name}, {region}: up to {max}/256 from TensorFlow Lite, {total}/256 over all classes"
            );
            checked += 1;
        }
    }
    if let Some(out) = &dump {
        std::fs::write(
            out.join("crops.json"),
            serde_json::to_string_pretty(&listed).expect("json"),
        )
        .expect("dump");
        eprintln!("wrote {} crops to {}", listed.len(), out.display());
        return;
    }
    assert_eq!(checked, 10, "two photos, five crops each");
}

/// The household-hazard classifier through the whole of perception: a stove
/// on a kitchen photo and the bannister of a staircase (the shared household
/// photos, when present) become hazard objects carrying the class and score
/// behind them, and a child's analysis ranks the stove High with that
/// evidence in its finding, and so cleaning products' bottles (as
/// toiletries); Debian's ordinary photos get none of them.
#[test]
fn the_classifier_names_a_stove_and_stairs_and_nothing_on_ordinary_photos() {
    use mars_core::risk::{Level, RuleId};
    use mars_core::scene::Category;
    let Some(dir) = models() else { return };
    let mut p = Perception::load(&dir).expect("models load");
    if !p.has_classifier() {
        skip_missing(
            &format!("classifier in {}", dir.display()),
            "run ./scripts/setup-models.sh",
        );
        return;
    }
    // The setup prepares it to take a photo's five crops in one run.
    assert!(
        mars_perception::classifier::Classifier::load(&dir)
            .expect("classifier")
            .batched(),
        "the classifier in {} takes one crop a run: re-run ./scripts/setup-models.sh",
        dir.display()
    );
    for name in [
        "dog.jpg",
        "person.jpg",
        "horses.jpg",
        "eagle.jpg",
        "giraffe.jpg",
        "kite.jpg",
        "scream.jpg",
    ] {
        let Some(b) = photo(name) else { return };
        let scene = p.perceive(&b).expect("perceive").scene;
        let named: Vec<&str> = scene
            .objects
            .iter()
            .filter(|o| {
                o.evidence
                    .as_ref()
                    .is_some_and(|e| e.model == mars_perception::classifier::NAME)
            })
            .map(|o| o.label.as_str())
            .collect();
        assert!(named.is_empty(), "{name}: {named:?}");
        let sensing = scene.sensing.as_ref().expect("sensing");
        assert!(
            sensing
                .signals
                .iter()
                .any(|s| s.kind == mars_core::sensing::SignalKind::Classifier),
            "{sensing:?}"
        );
    }
    let Some(household) = skip::shared_set("household") else {
        return;
    };
    let read = |f: &str| std::fs::read(household.join(f)).expect("household photo");
    // A baby reaching for a pan's handle on the hob: the pan says "stove".
    let scene = p.perceive(&read("226.jpg")).expect("perceive").scene;
    let stove = scene
        .objects
        .iter()
        .find(|o| o.label == "stove")
        .expect("a stove");
    let e = stove.evidence.as_ref().expect("evidence");
    assert_eq!(stove.category, Category::Appliance);
    assert!(e.class == "frying pan" && e.score.get() >= 0.35, "{e:?}");
    assert!(
        stove.footprint.is_none(),
        "a class says what, not where: {stove:?}"
    );
    let hot = child_risk(&scene, RuleId::HotSurface);
    assert_eq!(hot.level, Level::High, "{hot:?}");
    assert!(hot.assumed_distance_m.is_some(), "{hot:?}");
    assert!(
        hot.findings[0].text.contains("EfficientNet-Lite3")
            && hot.findings[0].text.contains("mostly \"frying pan\""),
        "{:?}",
        hot.findings[0].text
    );
    // Children sliding down a staircase in a box.
    let scene = p.perceive(&read("181.jpg")).expect("perceive").scene;
    let stairs = scene
        .objects
        .iter()
        .find(|o| o.category == Category::Stairs)
        .expect("stairs");
    assert_eq!(
        stairs.evidence.as_ref().expect("evidence").class,
        "bannister"
    );
    // Stair spindles are not knives, at any confidence: the staircase
    // above, and a woman fallen at the top of the stairs.
    for name in ["181.jpg", "298.jpg"] {
        let scene = p.perceive(&read(name)).expect("perceive").scene;
        let sharp: Vec<_> = scene
            .objects
            .iter()
            .filter(|o| o.category == Category::Sharp)
            .map(|o| (o.id.to_string(), o.confidence.get()))
            .collect();
        assert!(sharp.is_empty(), "{name}: {sharp:?}");
    }
    // A kitchen knife on a table's edge by a baby: the detector gives it
    // 0.27 (below what the rules take); the classifier's blade class is
    // surer and stands beside it.
    let scene = p.perceive(&read("271.jpg")).expect("perceive").scene;
    let knife = scene
        .objects
        .iter()
        .find(|o| o.label == "knife" && o.evidence.is_some())
        .expect("a knife by the classifier");
    let e = knife.evidence.as_ref().expect("evidence");
    assert!(e.class == "letter opener" && e.score.get() >= 0.3, "{e:?}");
    // A baby among cleaning products' bottles: ImageNet has no detergent,
    // their bottles score as lotion; for a child that is High (swallowed),
    // with the class in the finding.
    let scene = p.perceive(&read("154.jpg")).expect("perceive").scene;
    let bottles = scene
        .objects
        .iter()
        .find(|o| o.label == "toiletries")
        .expect("toiletries by the classifier");
    assert_eq!(bottles.category, Category::Chemical);
    let e = bottles.evidence.as_ref().expect("evidence");
    assert!(e.class == "lotion" && e.score.get() >= 0.35, "{e:?}");
    let chem = child_risk(&scene, RuleId::Chemical);
    assert_eq!(chem.level, Level::High, "{chem:?}");
    assert!(
        chem.findings[0].text.contains("lotion"),
        "{:?}",
        chem.findings[0].text
    );
}

/// The Open Images detector: shoes on a messy living room's floor (a
/// shared household photo, when present) become clutter with the model,
/// class and score behind them, and a trip-hazard risk quoting them; the
/// shoes on the feet of the woman in Debian's person.jpg are worn, not
/// clutter, and said so.
#[test]
fn shoes_on_the_floor_are_clutter_and_shoes_on_feet_are_not() {
    use mars_core::scene::Category;
    let Some(dir) = models() else { return };
    let mut p = Perception::load(&dir).expect("models load");
    if !p.has_open_images() {
        skip_missing(
            &format!("Open Images detector in {}", dir.display()),
            "run ./scripts/setup-models.sh",
        );
        return;
    }
    let Some(b) = photo("person.jpg") else { return };
    let scene = p.perceive(&b).expect("perceive").scene;
    assert!(
        !scene.objects.iter().any(|o| o.label == "shoes"),
        "{:?}",
        scene.objects
    );
    assert!(
        scene
            .notes
            .iter()
            .any(|n| n.contains("Footwear") && n.contains("worn")),
        "{:?}",
        scene.notes
    );
    let sensing = scene.sensing.as_ref().expect("sensing");
    assert!(
        sensing
            .signals
            .iter()
            .any(|s| s.kind == mars_core::sensing::SignalKind::HouseholdDetector),
        "{sensing:?}"
    );
    let Some(b) = household("370.jpg") else {
        return;
    };
    let scene = p.perceive(&b).expect("perceive").scene;
    let shoes: Vec<_> = scene
        .objects
        .iter()
        .filter(|o| o.label == "shoes")
        .collect();
    assert!(!shoes.is_empty(), "{:?}", scene.objects);
    for s in &shoes {
        assert_eq!(s.category, Category::Clutter);
        let e = s.evidence.as_ref().expect("evidence");
        assert_eq!(e.model, mars_perception::open_images::NAME);
        assert_eq!(e.class, "Footwear");
        assert!(s.footprint.is_some(), "on the floor: {s:?}");
    }
    let report = mars_core::analyze(
        &scene,
        &mars_core::UserProfile::default(),
        &mars_core::RobotProfile::default(),
        mars_core::Ablation::default(),
    );
    let risks = report.risks.expect("risks").risks;
    assert!(
        risks.iter().any(|r| r
            .findings
            .iter()
            .any(|f| f.text.contains("Footwear") && f.text.contains("Open Images"))),
        "{risks:?}"
    );
}

/// Posture from BlazePose's joints: the woman in Debian's person.jpg stands
/// (no request to look at her); the same photo turned a quarter either way
/// shows her lying by the rule, surely posed, so she is lying and the
/// analysis says she may have fallen, High. Her box is turned with the
/// photo, as a fall detector or a caregiver's placement would give it (the
/// whole path, finding her too, is the next test).
#[test]
fn an_upright_person_stands_and_one_turned_sideways_is_lying() {
    use mars_core::scene::Posture;
    use mars_perception::pose::{PoseEstimator, apply_poses};
    let Some(dir) = models() else { return };
    let Ok(mut pose) = PoseEstimator::load(&dir) else {
        skip_missing(
            &format!("pose model in {}", dir.display()),
            "run ./scripts/setup-models.sh",
        );
        return;
    };
    let Some(bytes) = photo("person.jpg") else {
        return;
    };
    let mut p = Perception::load(&dir).expect("models load");
    let perceived = p.perceive(&bytes).expect("perceive");
    let user = perceived.scene.user.as_ref().expect("user");
    assert_eq!(
        user.posture,
        Posture::Standing,
        "{:?}",
        perceived.scene.notes
    );
    let person = perceived
        .scene
        .object(user.object.as_ref().expect("object"))
        .expect("person");
    assert_eq!(person.attributes.posture, Some(Posture::Standing));
    assert!(
        perceived
            .scene
            .notes
            .iter()
            .any(|n| n.starts_with("person-1: standing by BlazePose full") && n.contains("torso")),
        "{:?}",
        perceived.scene.notes
    );
    // No request to look at her: her posture is known. Yet people lying
    // on the floor are often missed: the family stays asked, and says whom it saw.
    let report = mars_core::analyze(
        &perceived.scene,
        &mars_core::UserProfile::default(),
        &mars_core::RobotProfile::default(),
        mars_core::Ablation::default(),
    );
    assert!(
        !report
            .risks
            .as_ref()
            .expect("risks")
            .risks
            .iter()
            .any(|r| r.id.to_string() == "others:unsure-people"),
        "{:?}",
        report.risks
    );
    let people = report
        .risks
        .as_ref()
        .expect("risks")
        .coverage
        .family(mars_core::hazard::HazardFamily::People)
        .expect("people")
        .clone();
    assert_eq!(
        people.status,
        mars_core::coverage::CoverageStatus::NotCheckable
    );
    assert!(
        people
            .detail
            .contains("saw person-1 standing and no one lying"),
        "{}",
        people.detail
    );
    let image = decode_image(&bytes).expect("decode");
    let (w, h) = image.dimensions();
    let [x0, y0, x1, y1]: [f64; 4] = person.box_px.expect("box").into();
    let h_f = f64::from(h);
    let w_f = f64::from(w);
    // Turned clockwise, a pixel (x, y) goes to (h - y, x); anticlockwise to (y, w - x).
    let turned = [
        (
            image::imageops::rotate90(&image),
            [h_f - y1, x0, h_f - y0, x1],
        ),
        (
            image::imageops::rotate270(&image),
            [y0, w_f - x1, y1, w_f - x0],
        ),
    ];
    for (img, b) in turned {
        let b = mars_core::geometry::PixelBox::new(b[0], b[1], b[2], b[3]).expect("box");
        let est = pose.estimate(&img, b).expect("pose").expect("a pose");
        assert_eq!(
            est.estimate.posture,
            Posture::Lying,
            "{}",
            est.estimate.reason
        );
        let det = mars_core::perception::detection::Detection {
            label: "person".into(),
            confidence: mars_core::units::Confidence::new(0.9).expect("confidence"),
            box_px: b,
            mask: None,
        };
        let (tw, th) = img.dimensions();
        let camera = mars_perception::camera_input::camera_for(
            &[],
            tw,
            th,
            &mars_perception::camera_input::CameraOptions::default(),
        );
        let mut scene = mars_perception::scene_for(&img, vec![det.clone()], None, "test", camera)
            .expect("scene")
            .scene;
        apply_poses(&mut scene, &img, &mut pose, &Default::default(), &[], None).expect("poses");
        assert!(est.score >= 0.95, "pose score {}", est.score);
        assert_eq!(scene.user.as_ref().expect("user").posture, Posture::Lying);
        assert!(
            scene
                .notes
                .iter()
                .any(|n| n.starts_with("person-1: lying by BlazePose full") && n.contains("torso")),
            "{:?}",
            scene.notes
        );
        let report = mars_core::analyze(
            &scene,
            &mars_core::UserProfile::default(),
            &mars_core::RobotProfile::default(),
            mars_core::Ablation::default(),
        );
        let top = &report.risks.as_ref().expect("risks").risks[0];
        assert_eq!(top.level, mars_core::risk::Level::High, "{top:?}");
        assert_eq!(top.id.to_string(), "safety:user", "{top:?}");
        // The same body with a bed under her torso, surely seen: she lies
        // on the bed, not on the floor: resting, no fall and no question.
        let bed = mars_core::perception::detection::Detection {
            label: "bed".into(),
            confidence: mars_core::units::Confidence::new(0.8).expect("confidence"),
            box_px: mars_core::geometry::PixelBox::new(
                0.0,
                (b.ymin() - 0.5 * (b.ymax() - b.ymin())).max(0.0),
                f64::from(tw),
                (b.ymax() + 1.5 * (b.ymax() - b.ymin())).min(f64::from(th)),
            )
            .expect("bed box"),
            mask: None,
        };
        let mut scene =
            mars_perception::scene_for(&img, vec![det.clone(), bed], None, "test", camera)
                .expect("scene")
                .scene;
        apply_poses(&mut scene, &img, &mut pose, &Default::default(), &[], None).expect("poses");
        assert_eq!(scene.user.as_ref().expect("user").posture, Posture::Resting);
        let report = mars_core::analyze(
            &scene,
            &mars_core::UserProfile::default(),
            &mars_core::RobotProfile::default(),
            mars_core::Ablation::default(),
        );
        assert!(
            !report.risks.as_ref().expect("risks").risks.iter().any(|r| {
                r.findings.iter().any(|f| {
                    matches!(
                        f.rule,
                        mars_core::risk::RuleId::PersonLying
                            | mars_core::risk::RuleId::UnsurePerson
                    )
                })
            }),
            "{:?}",
            report.risks
        );
        assert!(
            scene
                .notes
                .iter()
                .any(|n| n.contains("the torso on bed-1") && n.contains("not on the floor")),
            "{:?}",
            scene.notes
        );
    }
}

/// The whole path for a person the object detector misses: Debian's
/// person.jpg turned a quarter either way. YOLOv3-tiny finds no one
/// sideways; BlazePose's person detector finds her, the landmark model
/// confirms her on a crop turned upright, and she is lying: the analysis
/// says she may have fallen, High, and names the model that saw her.
#[test]
fn a_person_on_her_side_is_found_by_the_person_detector_and_is_lying() {
    use mars_core::scene::Posture;
    let Some(mut p) = with_pose() else { return };
    if !p.has_person_detector() {
        skip_missing("the person detector", "run ./scripts/setup-models.sh");
        return;
    }
    let Some(bytes) = photo("person.jpg") else {
        return;
    };
    let image = decode_image(&bytes).expect("decode");
    for img in [
        image::imageops::rotate90(&image),
        image::imageops::rotate270(&image),
    ] {
        let scene = p.perceive_image(&img, &[], None).expect("perceive").scene;
        let user = scene.user.as_ref().expect("a person");
        assert_eq!(user.posture, Posture::Lying, "{:?}", scene.notes);
        let person = scene
            .object(user.object.as_ref().expect("object"))
            .expect("person");
        let evidence = person.evidence.as_ref().expect("who saw her");
        assert_eq!(evidence.model, mars_perception::person_detector::NAME);
        assert!(
            scene
                .notes
                .iter()
                .any(|n| n.contains("found by BlazePose person detector")
                    && n.contains("saw no one")),
            "{:?}",
            scene.notes
        );
        let report = mars_core::analyze(
            &scene,
            &mars_core::UserProfile::default(),
            &mars_core::RobotProfile::default(),
            mars_core::Ablation::default(),
        );
        let top = &report.risks.as_ref().expect("risks").risks[0];
        assert_eq!(top.id.to_string(), "safety:user", "{top:?}");
        assert_eq!(top.level, mars_core::risk::Level::High, "{top:?}");
        // The finding gives what the posture rests on: model, score, angles, who found her.
        let text = &top.findings[0].text;
        for part in [
            "BlazePose full, pose score",
            "deg from vertical",
            "found by BlazePose person detector at",
        ] {
            assert!(text.contains(part), "{part}: {text}");
        }
    }
    // Photos without people get no one from the person detector.
    for name in ["dog.jpg", "horses.jpg", "eagle.jpg", "giraffe.jpg"] {
        let Some(b) = photo(name) else { return };
        let scene = p.perceive(&b).expect("perceive").scene;
        let people: Vec<&str> = scene
            .objects
            .iter()
            .filter(|o| o.category == mars_core::scene::Category::Person)
            .map(|o| o.id.as_str())
            .collect();
        assert!(people.is_empty(), "{name}: {people:?} {:?}", scene.notes);
    }
}

/// Fallen people YOLOv3-tiny does not see, in the shared household photos
/// (skipped when they are not present): a woman head down on a staircase
/// (1.jpg) and one fallen at the top of the stairs (298.jpg) are found by
/// the person detector and lying.
#[test]
fn fallen_women_on_stairs_are_found_and_lying() {
    use mars_core::scene::Posture;
    let Some(mut p) = with_pose() else { return };
    if !p.has_person_detector() {
        skip_missing("the person detector", "run ./scripts/setup-models.sh");
        return;
    }
    for name in ["1.jpg", "298.jpg"] {
        let Some(bytes) = household(name) else { return };
        let scene = p.perceive(&bytes).expect("perceive").scene;
        let user = scene.user.as_ref().expect("a person");
        assert_eq!(user.posture, Posture::Lying, "{name}: {:?}", scene.notes);
        let person = scene
            .object(user.object.as_ref().expect("object"))
            .expect("person");
        assert_eq!(
            person.evidence.as_ref().map(|e| e.model.as_str()),
            Some(mars_perception::person_detector::NAME),
            "{name}"
        );
    }
}

/// People down on the floor but not lying (shared household photos, skipped
/// when not present): the elderly man sitting on the floor after a fall,
/// his cane beside him (289.jpg), and the woman sitting on the floor
/// hugging her knees (532.jpg) are on the floor by their 3-D joints (the
/// feet at the hips' height), which is High for the default adult profile
/// and says why. Children off the floor are not put there: standing on a
/// chair (118.jpg), kneeling on a counter (91.jpg), climbing the kitchen
/// cabinets (280.jpg), by a sofa (388.jpg), and a baby sitting with her legs
/// out on a sofa the detector did not see (163.jpg: the classifier sees a
/// studio couch in the quarter holding her hips, so she is asked about).
#[test]
fn people_sitting_on_the_floor_are_on_the_floor() {
    use mars_core::risk::RuleId;
    use mars_core::scene::Posture;
    let Some(mut p) = with_pose() else { return };
    for name in ["289.jpg", "532.jpg"] {
        let Some(bytes) = household(name) else { return };
        let scene = p.perceive(&bytes).expect("perceive").scene;
        let user = scene.user.as_ref().expect("a person");
        assert_eq!(user.posture, Posture::OnFloor, "{name}: {:?}", scene.notes);
        let report = mars_core::analyze(
            &scene,
            &mars_core::UserProfile::default(),
            &mars_core::RobotProfile::default(),
            mars_core::Ablation::default(),
        );
        let risks = report.risks.expect("risks").risks;
        let down = risks
            .iter()
            .find(|r| r.findings.iter().any(|f| f.rule == RuleId::PersonOnFloor))
            .unwrap_or_else(|| panic!("{name}: no on-the-floor risk in {risks:?}"));
        assert_eq!(down.level, mars_core::risk::Level::High, "{name}");
        assert!(
            down.findings[0]
                .text
                .contains("torso lengths below the hips (<= 0.45"),
            "{name}: {}",
            down.findings[0].text
        );
    }
    if let Some(scene) = posed_household("163.jpg") {
        assert_ne!(
            first_person(&scene).attributes.posture,
            Some(Posture::OnFloor)
        );
        assert!(
            scene
                .notes
                .iter()
                .any(|n| n.contains("\"studio couch\"")
                    && n.contains("maybe on it, not on the floor")),
            "{:?}",
            scene.notes
        );
    }
    for name in ["118.jpg", "91.jpg", "280.jpg", "388.jpg"] {
        let Some(bytes) = household(name) else { return };
        let scene = p.perceive(&bytes).expect("perceive").scene;
        for o in scene.objects.iter().filter(|o| o.label == "person") {
            assert_ne!(
                o.attributes.posture,
                Some(Posture::OnFloor),
                "{name}: {:?}",
                scene.notes
            );
        }
    }
}

/// A child sitting among toys (household 388.jpg, of the reporting half;
/// skipped when not present): not standing, so a standing body's
/// proportions say nothing, but the head is 0.64 of the shoulders' breadth
/// (an adult's is 0.40-0.45): a child, and the child's hazards are High
/// for them under the default adult profile.
#[test]
fn a_child_sitting_is_told_by_the_breadth_of_the_head() {
    // Without the face model, which reads one of these faces as a child's
    // too, the head's breadth alone tells.
    let Some(p) = with_pose() else {
        return;
    };
    let Some(bytes) = household("388.jpg") else {
        return;
    };
    let scene = p
        .without_face_age()
        .perceive(&bytes)
        .expect("perceive")
        .scene;
    let child = scene
        .objects
        .iter()
        .find(|o| o.label == "person" && o.attributes.child)
        .unwrap_or_else(|| panic!("no child in {:?}", scene.notes));
    assert_ne!(
        child.attributes.posture,
        Some(mars_core::scene::Posture::Standing)
    );
    assert!(
        scene
            .notes
            .iter()
            .any(|n| n.starts_with(&format!("{}:", child.id))
                && n.contains("a child: ear to ear")
                && n.contains(">= 0.55")),
        "{:?}",
        scene.notes
    );
}

/// Upright on a seat or the floor (household 145.jpg, a baby sitting by
/// cleaning bottles, and 388.jpg, children among toys; both of the
/// reporting half, skipped when not present): the torso upright over bent
/// legs in the photo and in 3-D. No fall for a child, so no question; for
/// an adult it stays a Medium question that says why.
#[test]
fn an_upright_child_is_no_question_and_an_upright_adult_is_one() {
    use mars_core::scene::Posture;
    let unsure = |scene: &mars_core::scene::SceneDescription, profile: &str| {
        let profile = mars_core::UserProfile::preset(profile).expect("preset");
        mars_core::analyze(
            scene,
            &profile,
            &mars_core::RobotProfile::default(),
            mars_core::Ablation::default(),
        )
        .risks
        .expect("risks")
        .risks
        .into_iter()
        .find(|r| r.id.to_string() == "others:unsure-people")
    };
    if let Some(scene) = posed_household("145.jpg") {
        let baby = first_person(&scene);
        assert_eq!(
            baby.attributes.posture,
            Some(Posture::Upright),
            "{:?}",
            scene.notes
        );
        assert!(unsure(&scene, "child").is_none());
        let asked = unsure(&scene, "default").expect("a question for an adult");
        assert_eq!(asked.level, mars_core::risk::Level::Medium);
        assert!(
            asked.findings[0]
                .text
                .contains("upright (sitting, kneeling or crouching)"),
            "{}",
            asked.findings[0].text
        );
    }
    if let Some(scene) = posed_household("388.jpg") {
        let people: Vec<_> = scene
            .objects
            .iter()
            .filter(|o| o.label == "person")
            .collect();
        assert!(
            people
                .iter()
                .all(|o| o.attributes.posture == Some(Posture::Upright) && o.attributes.child),
            "{:?}",
            scene.notes
        );
        // Children seen: no question even under the adult profile.
        assert!(unsure(&scene, "default").is_none());
    }
}

/// A close-up of a baby's head and shoulders (household 244.jpg, skipped
/// when not present): the pose model guesses straight legs below the photo,
/// which in the photo would be "standing", but its 3-D torso points along
/// the line of sight; the posture stays unknown and the reason says why.
#[test]
fn a_body_upright_only_in_the_photo_is_not_said_standing() {
    use mars_core::scene::Posture;
    let Some(scene) = posed_household("244.jpg") else {
        return;
    };
    let person = first_person(&scene);
    assert_ne!(person.attributes.posture, Some(Posture::Standing));
    assert!(
        scene
            .notes
            .iter()
            .any(|n| n.contains("along the line of sight")),
        "{:?}",
        scene.notes
    );
}

/// Two models agreeing someone is there: the detector gives the toddler
/// standing on a chair (household 118.jpg) 0.29, below the 0.5 the rules
/// take for people, and BlazePose finds a whole standing body in the box;
/// the person then counts at 0.6, so the analysis does not ask about a
/// person it has seen standing. The reason is in the notes.
#[test]
fn a_surely_posed_body_lifts_an_unsure_person_box() {
    use mars_core::scene::Posture;
    let Some(scene) = posed_household("118.jpg") else {
        return;
    };
    let person = first_person(&scene);
    assert_eq!(person.attributes.posture, Some(Posture::Standing));
    assert_eq!(person.confidence.get(), mars_perception::pose::SURE_PERSON);
    assert!(
        scene
            .notes
            .iter()
            .any(|n| n.contains("confidence 0.29 -> 0.60")),
        "{:?}",
        scene.notes
    );
    let report = mars_core::analyze(
        &scene,
        &mars_core::UserProfile::preset("child").expect("child"),
        &mars_core::RobotProfile::default(),
        mars_core::Ablation::default(),
    );
    assert!(
        !report
            .risks
            .expect("risks")
            .risks
            .iter()
            .any(|r| r.id.to_string() == "others:unsure-people"),
        "a person seen standing is not asked about"
    );
}

/// A child from body proportions: the woman standing in Debian's
/// person.jpg is not a child; the toddler standing on the dishwasher door
/// in household 199.jpg (development data, when present) is, so with the
/// default adult profile the oven beside him is High by the child rule, and
/// the risk says which person made it so.
#[test]
fn a_standing_toddler_is_seen_as_a_child_and_a_standing_woman_is_not() {
    let Some(mut p) = with_pose() else { return };
    let Some(bytes) = photo("person.jpg") else {
        return;
    };
    let scene = p.perceive(&bytes).expect("perceive").scene;
    let woman = scene.object(
        scene
            .user
            .as_ref()
            .and_then(|u| u.object.as_ref())
            .expect("user"),
    );
    assert!(
        !woman.expect("person").attributes.child,
        "{:?}",
        scene.notes
    );
    assert!(
        scene
            .notes
            .iter()
            .any(|n| n.starts_with("person-1: standing")
                && n.contains("(< 0.19: not a small child's)")),
        "{:?}",
        scene.notes
    );
    let Some(bytes) = household("199.jpg") else {
        return;
    };
    let scene = p.perceive(&bytes).expect("perceive").scene;
    let children: Vec<&str> = scene
        .objects
        .iter()
        .filter(|o| o.attributes.child)
        .map(|o| o.id.as_str())
        .collect();
    assert_eq!(children, ["person-1"], "{:?}", scene.notes);
    assert!(
        scene
            .notes
            .iter()
            .any(|n| n.starts_with("person-1: standing")
                && n.contains("; a child: nose to shoulders")),
        "{:?}",
        scene.notes
    );
    let report = mars_core::analyze(
        &scene,
        &mars_core::UserProfile::default(),
        &mars_core::RobotProfile::default(),
        mars_core::Ablation::default(),
    );
    let risks = report.risks.expect("risks").risks;
    let hot = risks
        .iter()
        .find(|r| r.findings[0].text.contains("can be hot"))
        .expect("a hot surface");
    assert_eq!(hot.level, mars_core::risk::Level::High, "{hot:?}");
    assert!(
        hot.findings[0].text.contains("(person-1 is a child)"),
        "{hot:?}"
    );
}

/// The scene of a photo of the labelled people set (`tests/people`, in
/// the repository) with the pose model on; `None` (said) when the model
/// is not there.
fn posed_people(name: &str) -> Option<mars_core::scene::SceneDescription> {
    let mut p = with_pose()?;
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/people/photos")
        .join(name);
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    Some(p.perceive(&bytes).expect("perceive").scene)
}

/// The risks the built-in agents find in `scene` for an adult.
fn adult_risks(scene: &mars_core::scene::SceneDescription) -> Vec<mars_core::risk::Risk> {
    mars_core::analyze(
        scene,
        &mars_core::UserProfile::default(),
        &mars_core::RobotProfile::default(),
        mars_core::Ablation::default(),
    )
    .risks
    .expect("risks")
    .risks
}

/// The High risk of an adult down on the floor in `scene` (photo `name`).
fn high_on_the_floor(
    scene: &mars_core::scene::SceneDescription,
    name: &str,
) -> mars_core::risk::Risk {
    use mars_core::risk::{Level, RuleId};
    let risks = adult_risks(scene);
    let down = risks
        .into_iter()
        .find(|r| r.findings.iter().any(|f| f.rule == RuleId::PersonOnFloor))
        .unwrap_or_else(|| panic!("{name}: no on-the-floor risk in {:?}", scene.notes));
    assert_eq!(down.level, Level::High, "{name}");
    down
}

/// People down on their knees or low on the floor, from the reporting
/// half of the people set: an elderly man down on one knee and a hand
/// (fall076.jpg), a person on hands and knees (fall188.jpg) and a man
/// curled on his side with his knees bent (fall179.jpg). The photo leaves
/// each "bent over" (a torso across an upright thigh); in 3-D the shins
/// lie along the floor, which on one's feet they never do: on the floor,
/// High for an adult, with the angles.
#[test]
fn people_on_their_knees_or_curled_on_the_floor_are_on_the_floor() {
    use mars_core::scene::Posture;
    for name in ["fall076.jpg", "fall188.jpg", "fall179.jpg"] {
        let Some(scene) = posed_people(name) else {
            return;
        };
        let user = scene.user.as_ref().expect("a person");
        assert_eq!(user.posture, Posture::OnFloor, "{name}: {:?}", scene.notes);
        let down = high_on_the_floor(&scene, name);
        let text = &down.findings[0].text;
        assert!(
            text.contains("bent over; in 3-D the torso")
                && text.contains("over shins across (> 45 deg), on hands and knees or lying with the knees bent, on the floor"),
            "{name}: {text}"
        );
    }
}

/// Ordinary photos of the reporting half: a man standing at his door
/// (not-fallen071.jpg) and one standing with a vacuum cleaner
/// (not-fallen116.jpg) stand; a man on a chair at a table (rgb_1429.jpg)
/// sits on it, and so does one on a chair he hides, seen at under 0.5,
/// with his feet a seat's height below his hips in 3-D (rgb_0471.jpg).
/// None is asked about or given a risk as a person.
#[test]
fn people_standing_or_on_a_chair_are_neither_asked_about_nor_at_risk() {
    use mars_core::risk::RuleId;
    use mars_core::scene::Posture;
    for (name, posture) in [
        ("not-fallen071.jpg", Posture::Standing),
        ("not-fallen116.jpg", Posture::Standing),
        ("rgb_1429.jpg", Posture::Sitting),
        ("rgb_0471.jpg", Posture::Sitting),
    ] {
        let Some(scene) = posed_people(name) else {
            return;
        };
        let user = scene.user.as_ref().expect("a person");
        assert_eq!(user.posture, posture, "{name}: {:?}", scene.notes);
        let person_rules = [
            RuleId::PersonLying,
            RuleId::PersonOnFloor,
            RuleId::UnsurePerson,
        ];
        let risks = adult_risks(&scene);
        assert!(
            !risks
                .iter()
                .any(|r| r.findings.iter().any(|f| person_rules.contains(&f.rule))),
            "{name}: {risks:?}"
        );
    }
    let Some(scene) = posed_people("rgb_0471.jpg") else {
        return;
    };
    let basis = first_person(&scene).attributes.posture_basis.clone();
    assert!(
        basis.as_deref().is_some_and(
            |b| b.contains("seen unsurely (a person sitting hides it); in 3-D the ankles are")
        ),
        "{basis:?}"
    );
}

/// The note perception wrote on `person` ("person-1: ...").
fn note_on<'a>(
    scene: &'a mars_core::scene::SceneDescription,
    person: &mars_core::scene::SceneObject,
) -> &'a str {
    scene
        .notes
        .iter()
        .find(|n| n.starts_with(&format!("{}:", person.id)))
        .unwrap_or_else(|| panic!("no note on {} in {:?}", person.id, scene.notes))
}

/// The models with the pose and face age models loaded, or `None` (skipped,
/// or a failure under `MARS_REQUIRE_MODELS=1`) when one is missing.
fn with_faces() -> Option<Perception> {
    let p = with_pose()?;
    if !p.has_face_age() {
        skip_missing("the face age model", "run ./scripts/setup-models.sh");
        return None;
    }
    Some(p)
}

/// A baby on hands and knees on a rug (household 226.jpg, of the reporting
/// half; skipped when not present). The detector's box around her is cut
/// short and its own crop gives no pose; BlazePose's person detector finds
/// her body whole, and its crop aligned to the body poses her. Her face
/// reads under 13 years: a child, so on the floor is no fall, while a
/// child's hazards are High for her under the default adult profile.
#[test]
fn a_baby_on_the_floor_is_posed_in_her_body_s_own_crop_and_told_by_her_face() {
    use mars_core::risk::RuleId;
    use mars_core::scene::Posture;
    let Some(mut p) = with_faces() else {
        return;
    };
    let Some(bytes) = household("226.jpg") else {
        return;
    };
    let scene = p.perceive(&bytes).expect("perceive").scene;
    let baby = first_person(&scene);
    assert!(baby.attributes.child, "{:?}", scene.notes);
    assert_eq!(
        baby.attributes.posture,
        Some(Posture::OnFloor),
        "{:?}",
        scene.notes
    );
    let note = note_on(&scene, baby);
    assert!(
        note.contains("posed in the crop BlazePose person detector aligned to the body")
            && note.contains("a child: the face")
            && note.contains("(< 13: a child's face)"),
        "{note}"
    );
    let risks = adult_risks(&scene);
    assert!(
        !risks.iter().any(|r| r
            .findings
            .iter()
            .any(|f| matches!(f.rule, RuleId::PersonOnFloor | RuleId::PersonLying))),
        "{risks:?}"
    );
}

/// Fallen women of the people set's reporting half whose heads look wide
/// for their shoulders in the photo, as a child's do: one lying on a tiled
/// floor at the foot of stairs (fall046.jpg), one on an office floor by
/// the chairs (fall204.jpg). Their faces read as adults', which sets the
/// ratio aside: adults on the floor, High, where a child there would be no
/// risk.
#[test]
fn fallen_adults_whose_heads_look_a_child_s_are_told_by_their_faces() {
    if with_faces().is_none() {
        return;
    }
    for name in ["fall046.jpg", "fall204.jpg"] {
        let Some(scene) = posed_people(name) else {
            return;
        };
        let person = first_person(&scene);
        assert!(!person.attributes.child, "{name}: {:?}", scene.notes);
        let note = note_on(&scene, person);
        assert!(
            note.contains("(>= 0.55: a small child's head), set aside: the face")
                && note.contains("(>= 18: an adult's face)"),
            "{name}: {note}"
        );
        high_on_the_floor(&scene, name);
    }
}
