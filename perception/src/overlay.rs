//! The overlay a caregiver looks at: object boxes, risks in their level's
//! colour *and* shape (triangle High, diamond Medium, circle Low), passages
//! with their widths, and the planned path, drawn on the photo.

use image::{Rgb, RgbImage};
use mars_core::Report;
use mars_core::optics::projection::PhotoCamera;
use mars_core::risk::Level;

const OBJECT: Rgb<u8> = Rgb([200, 200, 200]);
const PASSAGE: Rgb<u8> = Rgb([0, 200, 220]);
const PATH: Rgb<u8> = Rgb([40, 90, 255]);

fn level_colour(l: Level) -> Rgb<u8> {
    match l {
        Level::High => Rgb([220, 30, 30]),
        Level::Medium => Rgb([245, 150, 0]),
        Level::Low => Rgb([60, 170, 60]),
    }
}

fn put(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, c);
    }
}

fn line(img: &mut RgbImage, (x0, y0): (f64, f64), (x1, y1): (f64, f64), c: Rgb<u8>, width: i64) {
    let steps = (x1 - x0)
        .abs()
        .max((y1 - y0).abs())
        .ceil()
        .clamp(1.0, 20_000.0) as i64;
    for i in 0..=steps {
        let t = i as f64 / steps as f64;
        let (x, y) = ((x0 + (x1 - x0) * t) as i64, (y0 + (y1 - y0) * t) as i64);
        for dx in -(width / 2)..=(width / 2) {
            for dy in -(width / 2)..=(width / 2) {
                put(img, x + dx, y + dy, c);
            }
        }
    }
}

fn rect(img: &mut RgbImage, b: [f64; 4], c: Rgb<u8>, width: i64) {
    let [x0, y0, x1, y1] = b;
    line(img, (x0, y0), (x1, y0), c, width);
    line(img, (x1, y0), (x1, y1), c, width);
    line(img, (x1, y1), (x0, y1), c, width);
    line(img, (x0, y1), (x0, y0), c, width);
}

/// A filled marker of the level's shape, 14 px, centred at (x, y).
fn marker(img: &mut RgbImage, x: i64, y: i64, l: Level) {
    let c = level_colour(l);
    for dy in -7i64..=7 {
        for dx in -7i64..=7 {
            let inside = match l {
                Level::High => dy >= -7 && dx.abs() * 2 <= dy + 7,
                Level::Medium => dx.abs() + dy.abs() <= 7,
                Level::Low => dx * dx + dy * dy <= 49,
            };
            if inside {
                put(img, x + dx, y + dy, c);
            }
        }
    }
}

/// 3x5 glyphs for widths: digits, point and `m`.
fn glyph(ch: char) -> Option<[u8; 5]> {
    Some(match ch {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        '.' => [0, 0, 0, 0, 2],
        'm' => [0, 0, 7, 7, 5],
        _ => return None,
    })
}

/// Text at 3x scale on a dark backing, top-left at (x, y).
fn text(img: &mut RgbImage, x: i64, y: i64, s: &str, c: Rgb<u8>) {
    let k = 3i64;
    let w = s.chars().count() as i64 * 4 * k;
    for yy in y - 2..y + 5 * k + 2 {
        for xx in x - 2..x + w + 2 {
            put(img, xx, yy, Rgb([0, 0, 0]));
        }
    }
    for (i, ch) in s.chars().enumerate() {
        let Some(g) = glyph(ch) else { continue };
        for (row, bits) in g.iter().enumerate() {
            for col in 0..3 {
                if bits & (4 >> col) != 0 {
                    for dy in 0..k {
                        for dx in 0..k {
                            put(
                                img,
                                x + i as i64 * 4 * k + col * k + dx,
                                y + row as i64 * k + dy,
                                c,
                            );
                        }
                    }
                }
            }
        }
    }
}

/// Draws the report over the photo, floor points projected with the camera
/// perception recorded in the scene.
pub fn draw(photo: &RgbImage, report: &Report) -> RgbImage {
    let mut img = photo.clone();
    let scene = &report.scene;
    let (w, h) = photo.dimensions();
    let camera = PhotoCamera::of_scene(scene).unwrap_or(PhotoCamera::assumed(w, h));
    let projection = &camera;
    for o in &scene.objects {
        if let Some(b) = o.box_px {
            rect(&mut img, b.into(), OBJECT, 1);
        }
    }
    for p in &scene.passages {
        // A passage with a risk takes the risk's colour and marker.
        let level = report.risks.as_ref().and_then(|r| {
            r.risks
                .iter()
                .find(|k| k.location.passage.as_ref() == Some(&p.id))
                .map(|k| k.level)
        });
        let colour = level.map_or(PASSAGE, level_colour);
        let poly = p.centerline.corridor(p.nominal_width_m.get());
        let pts: Vec<(f64, f64)> = poly.0.iter().filter_map(|q| projection.pixel(*q)).collect();
        if pts.len() == poly.0.len() {
            for i in 0..pts.len() {
                line(&mut img, pts[i], pts[(i + 1) % pts.len()], colour, 3);
            }
        }
        if let Some((u, v)) = projection.pixel(p.centerline.from.lerp(p.centerline.to, 0.5)) {
            text(
                &mut img,
                u as i64,
                v as i64,
                &format!("{:.2}m", p.width_m.get()),
                colour,
            );
            if let Some(l) = level {
                marker(&mut img, u as i64 - 12, v as i64 + 7, l);
            }
        }
    }
    if let Some(plan) = report.proposed().and_then(|it| it.plan.path.as_ref()) {
        let pts: Vec<(f64, f64)> = plan
            .waypoints
            .iter()
            .filter_map(|q| projection.pixel(*q))
            .collect();
        for w in pts.windows(2) {
            line(&mut img, w[0], w[1], PATH, 3);
        }
    }
    if let Some(risks) = &report.risks {
        for r in risks.risks.iter().rev() {
            let boxes: Vec<[f64; 4]> = r
                .location
                .image_px
                .map(Into::into)
                .into_iter()
                .chain(
                    r.location
                        .objects
                        .iter()
                        .filter_map(|id| scene.object(id)?.box_px.map(Into::into)),
                )
                .collect();
            for b in &boxes {
                rect(&mut img, *b, level_colour(r.level), 3);
            }
            if let Some(b) = boxes.first() {
                marker(&mut img, b[0] as i64 + 9, b[1] as i64 + 9, r.level);
            }
        }
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;
    use mars_core::{Ablation, RobotProfile, UserProfile, analyze, parse_json};

    #[test]
    fn risks_are_drawn_in_colour_and_shape() {
        let scene = parse_json(
            r#"{"image": {"width_px": 200, "height_px": 150},
                "objects": [{"id": "fire", "category": "fire", "label": "fire", "confidence": 0.9,
                             "box_px": [20, 20, 80, 80]}]}"#,
        )
        .unwrap();
        let report = analyze(
            &scene,
            &UserProfile::default(),
            &RobotProfile::default(),
            Ablation::default(),
        );
        let photo = RgbImage::from_pixel(200, 150, Rgb([255, 255, 255]));
        let out = draw(&photo, &report);
        // The box edge in High red, and the triangle marker inside its corner.
        assert_eq!(*out.get_pixel(50, 20), level_colour(Level::High));
        assert_eq!(*out.get_pixel(29, 25), level_colour(Level::High));
        // Outside the box the photo is untouched.
        assert_eq!(*out.get_pixel(150, 120), Rgb([255, 255, 255]));
    }
}
