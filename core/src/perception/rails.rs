//! Stair rails read as knives. A detector trained on tabletop knives sees
//! a knife in every thin upright bar: the spindles of a banister, the
//! rails of a stair gate or a cot. A knife needs the shape and context of
//! one: an upright "knife" beside others like it in a row, or on a photo
//! where stairs are seen, with no kitchen in view, is more likely a rail.
//! Such a detection counts less in proportion, and the reason is kept in
//! the scene's notes, so the caregiver still sees it and can confirm it.

use crate::coco::family_of_label;
use crate::geometry::PixelBox;
use crate::hazard::HazardFamily;
use crate::scene::SceneDescription;
use crate::units::Confidence;

/// A box at least this many times as tall as wide is upright and thin.
pub const RAIL_ASPECT: f64 = 3.0;
/// Two upright boxes stand side by side when their vertical spans overlap
/// by at least this share of the shorter one.
pub const ROW_OVERLAP: f64 = 0.5;
/// ... and the shorter is at least this share of the taller's height.
pub const ROW_HEIGHT_RATIO: f64 = 0.6;
/// What a rail-like knife's confidence is multiplied by.
pub const RAIL_FACTOR: f64 = 0.3;
/// Labels that put a knife in a kitchen, where a row of upright knives (on
/// a magnetic strip, in a block) is what it looks like.
pub const KITCHEN: &[&str] = &["oven", "microwave", "sink", "refrigerator", "toaster"];

fn upright(b: &PixelBox) -> Option<f64> {
    let (w, h) = (b.xmax() - b.xmin(), b.ymax() - b.ymin());
    let aspect = h / w.max(1e-9);
    (aspect >= RAIL_ASPECT).then_some(aspect)
}

/// Whether two upright boxes stand side by side: similar heights over the
/// same rows, not the same box.
fn side_by_side(a: &PixelBox, b: &PixelBox) -> bool {
    let (ha, hb) = (a.ymax() - a.ymin(), b.ymax() - b.ymin());
    let overlap = (a.ymax().min(b.ymax()) - a.ymin().max(b.ymin())).max(0.0);
    let apart = a.xmax() <= b.xmin() || b.xmax() <= a.xmin();
    apart && overlap >= ROW_OVERLAP * ha.min(hb) && ha.min(hb) >= ROW_HEIGHT_RATIO * ha.max(hb)
}

/// Demotes the "knives" that are rails: upright and thin, and either in a
/// row of two or more such boxes or on a photo where stairs are seen, with
/// no kitchen appliance in view. Returns how many were demoted.
pub fn demote_rails(scene: &mut SceneDescription) -> usize {
    let kitchen = scene
        .objects
        .iter()
        .find(|o| KITCHEN.contains(&o.label.as_str()))
        .map(|o| o.id.clone());
    if let Some(k) = kitchen {
        let upright_knives = scene
            .objects
            .iter()
            .filter(|o| o.label == "knife" && o.box_px.as_ref().and_then(upright).is_some())
            .count();
        if upright_knives > 0 {
            scene.notes.push(format!(
                "{upright_knives} upright knife box(es) kept as knives: {k} puts them in a kitchen"
            ));
        }
        return 0;
    }
    let stairs = scene
        .objects
        .iter()
        .find(|o| family_of_label(&o.label) == Some(HazardFamily::Stairs))
        .map(|o| o.id.clone());
    let knives: Vec<(usize, PixelBox, f64)> = scene
        .objects
        .iter()
        .enumerate()
        .filter(|(_, o)| o.label == "knife")
        .filter_map(|(i, o)| {
            let b = o.box_px?;
            Some((i, b, upright(&b)?))
        })
        .collect();
    let mut demoted = 0;
    for (i, b, aspect) in &knives {
        let row = knives
            .iter()
            .filter(|(j, other, _)| j != i && side_by_side(b, other))
            .count();
        let why = if row > 0 {
            format!("beside {row} other upright box(es) like it in a row")
        } else if let Some(s) = &stairs {
            format!("on a photo where {s} is seen")
        } else {
            continue;
        };
        let o = &mut scene.objects[*i];
        let before = o.confidence.get();
        let Ok(c) = Confidence::new(before * RAIL_FACTOR) else {
            continue;
        };
        scene.notes.push(format!(
            "{}: {aspect:.1} times as tall as wide (upright and thin: at least {RAIL_ASPECT:.1}), {why}, no kitchen in view: a stair rail or spindle more likely than a knife; confidence {before:.2} -> {:.2}",
            o.id,
            c.get()
        ));
        o.confidence = c;
        demoted += 1;
    }
    demoted
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optics::camera::CameraModel;
    use crate::perception::detection::{Detection, scene_from_detections};
    use crate::scene::ImageInfo;

    fn scene(dets: &[(&str, [f64; 4])]) -> SceneDescription {
        let dets: Vec<Detection> = dets
            .iter()
            .map(|(l, b)| Detection {
                label: (*l).into(),
                confidence: Confidence::new(0.6).expect("confidence"),
                box_px: PixelBox::new(b[0], b[1], b[2], b[3]).expect("box"),
                mask: None,
            })
            .collect();
        scene_from_detections(
            ImageInfo {
                width_px: 640,
                height_px: 480,
            },
            &dets,
            &CameraModel::assumed(640, 480),
            "test",
        )
    }

    fn conf(s: &SceneDescription, id: &str) -> f64 {
        s.objects
            .iter()
            .find(|o| o.id.as_str() == id)
            .expect("object")
            .confidence
            .get()
    }

    #[test]
    fn a_row_of_upright_knives_is_a_banister() {
        // Three spindles, 20 px wide and 200 px tall, side by side.
        let mut s = scene(&[
            ("knife", [100.0, 100.0, 120.0, 300.0]),
            ("knife", [160.0, 110.0, 180.0, 305.0]),
            ("knife", [220.0, 105.0, 240.0, 300.0]),
        ]);
        assert_eq!(demote_rails(&mut s), 3);
        assert!((conf(&s, "knife-1") - 0.18).abs() < 1e-9);
        assert!(
            s.notes.iter().any(|n| n.contains("in a row")),
            "{:?}",
            s.notes
        );
    }

    #[test]
    fn a_knife_lying_or_alone_or_in_a_kitchen_stays_a_knife() {
        // A knife lying on a table: wider than tall.
        let mut s = scene(&[("knife", [100.0, 300.0, 220.0, 330.0])]);
        assert_eq!(demote_rails(&mut s), 0);
        // One upright knife, held: nothing says it is a rail.
        let mut s = scene(&[("knife", [100.0, 100.0, 120.0, 300.0])]);
        assert_eq!(demote_rails(&mut s), 0);
        assert_eq!(conf(&s, "knife-1"), 0.6);
        // Knives on a magnetic strip by an oven: a row, in a kitchen.
        let mut s = scene(&[
            ("knife", [100.0, 100.0, 115.0, 200.0]),
            ("knife", [130.0, 100.0, 145.0, 195.0]),
            ("oven", [300.0, 250.0, 500.0, 470.0]),
        ]);
        assert_eq!(demote_rails(&mut s), 0);
        assert!(
            s.notes.iter().any(|n| n.contains("oven-1")),
            "{:?}",
            s.notes
        );
    }

    #[test]
    fn one_upright_knife_where_stairs_are_seen_is_a_rail() {
        let mut s = scene(&[
            ("knife", [100.0, 100.0, 120.0, 300.0]),
            ("stairs", [0.0, 0.0, 640.0, 480.0]),
        ]);
        assert_eq!(demote_rails(&mut s), 1);
        assert!(
            s.notes.iter().any(|n| n.contains("stairs-1")),
            "{:?}",
            s.notes
        );
        // Knives one above the other are not a row.
        let mut s = scene(&[
            ("knife", [100.0, 0.0, 120.0, 100.0]),
            ("knife", [100.0, 300.0, 120.0, 400.0]),
        ]);
        assert_eq!(demote_rails(&mut s), 0);
    }
}
