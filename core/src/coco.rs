//! How the 80 COCO classes (and, past them, the hazard vocabulary's labels)
//! map to MARS safety categories and hazard families, and which of them a
//! person typically needs within reach.

use crate::hazard::{Category, HazardFamily, term_of};

/// The MARS category of a COCO class name, and whether the person needs it within reach.
pub fn category_of(label: &str) -> (Category, bool) {
    use Category::*;
    match label {
        "person" => (Person, false),
        // MARS's own fire-colour detector.
        "fire" => (Fire, false),
        "cat" | "dog" | "bird" | "horse" | "sheep" | "cow" => (Pet, false),
        "chair" | "couch" | "sofa" | "bed" | "dining table" | "diningtable" | "bench"
        | "toilet" => (Furniture, false),
        "knife" | "scissors" | "fork" => (Sharp, false),
        "oven" | "microwave" | "toaster" | "refrigerator" | "tv" | "tvmonitor" | "laptop"
        | "hair drier" | "sink" => (Appliance, false),
        "cell phone" | "remote" | "cup" | "bottle" | "wine glass" | "bowl" | "clock" => {
            (Essential, true)
        }
        "book" | "teddy bear" | "sports ball" | "toothbrush" | "spoon" | "banana" | "apple"
        | "orange" | "sandwich" | "mouse" | "keyboard" | "vase" | "frisbee" | "kite" | "skis"
        | "snowboard" | "baseball glove" | "tennis racket" | "baseball bat" => (Clutter, false),
        "backpack" | "handbag" | "suitcase" | "umbrella" | "potted plant" | "pottedplant"
        | "skateboard" | "surfboard" | "fire hydrant" | "bicycle" | "motorcycle" | "motorbike" => {
            (Obstacle, false)
        }
        "broccoli" | "carrot" | "hot dog" | "pizza" | "donut" | "cake" | "tie" => (Item, false),
        "car" | "bus" | "truck" | "train" | "airplane" | "aeroplane" | "boat" | "traffic light"
        | "stop sign" | "parking meter" | "elephant" | "bear" | "zebra" | "giraffe" => {
            (Unknown, false)
        }
        // Not a COCO class: the hazard vocabulary's (shoes, box, stairs, ...).
        _ => term_of(label).map_or((Unknown, false), |t| (t.category, t.needed)),
    }
}

/// The family of an object's label, from the vocabulary or the detector's classes.
pub fn family_of_label(label: &str) -> Option<HazardFamily> {
    if let Some(t) = term_of(label) {
        return t.family;
    }
    match category_of(label).0 {
        Category::Sharp => Some(HazardFamily::Sharp),
        Category::Fire => Some(HazardFamily::Fire),
        Category::Pet => Some(HazardFamily::ChildrenPets),
        Category::Person => Some(HazardFamily::People),
        _ => None,
    }
}

/// Whether objects of this class stand on the floor, so that the lowest row
/// of their box touches it (the flat-floor assumption holds). Small things
/// usually stand on tables and shelves: without depth their height is unknown.
pub fn stands_on_floor(label: &str) -> bool {
    matches!(
        category_of(label).0,
        Category::Person
            | Category::Pet
            | Category::Furniture
            | Category::Obstacle
            | Category::MobilityAid
    ) || matches!(label, "refrigerator" | "oven")
        // The vocabulary's floor things (shoes, boxes, rugs, stairs): its
        // COCO classes (person, chair, bed, ...) are already above.
        || term_of(label).is_some_and(|t| t.on_floor)
}

/// Whether a class belongs to someone (moving it needs their consent).
pub fn is_belonging(label: &str) -> bool {
    matches!(
        label,
        "cell phone"
            | "remote"
            | "cup"
            | "bottle"
            | "book"
            | "handbag"
            | "backpack"
            | "suitcase"
            | "laptop"
            | "teddy bear"
            | "wine glass"
            | "umbrella"
            | "vase"
            | "toothbrush"
    )
}

/// Outdoor classes: their presence suggests the photo is not of a room.
pub fn is_outdoor(label: &str) -> bool {
    matches!(
        label,
        "car"
            | "bus"
            | "truck"
            | "train"
            | "airplane"
            | "boat"
            | "traffic light"
            | "stop sign"
            | "parking meter"
            | "fire hydrant"
            | "elephant"
            | "bear"
            | "zebra"
            | "giraffe"
            | "horse"
            | "cow"
            | "sheep"
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn household_classes_map_to_safety_categories() {
        assert_eq!(category_of("chair").0, Category::Furniture);
        assert_eq!(category_of("knife").0, Category::Sharp);
        assert_eq!(category_of("dog").0, Category::Pet);
        assert_eq!(category_of("cup"), (Category::Essential, true));
        assert_eq!(category_of("zeppelin").0, Category::Unknown);
        assert_eq!(category_of("sofa").0, Category::Furniture);
        assert_eq!(category_of("diningtable").0, Category::Furniture);
        assert_eq!(category_of("pottedplant").0, Category::Obstacle);
        assert_eq!(category_of("cake").0, Category::Item);
        assert!(stands_on_floor("chair") && !stands_on_floor("cup"));
        assert!(is_belonging("handbag") && !is_belonging("chair"));
    }
}
