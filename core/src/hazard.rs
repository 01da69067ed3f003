//! Hazard families (what an analysis must say it looked for) and the hazard
//! vocabulary a caregiver picks labels from, each label mapped to the
//! safety category the risk table judges and to its family.

use serde::{Deserialize, Serialize};
use std::fmt;

/// What kind of thing an object is, as far as safety is concerned.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Category {
    /// Chairs, tables, sofas, beds.
    Furniture,
    /// Boxes, bags and other things on the floor that can be moved.
    Obstacle,
    /// A person.
    Person,
    /// A pet.
    Pet,
    /// Wheelchair, walker, cane.
    MobilityAid,
    /// Knives, scissors, broken glass.
    Sharp,
    /// Ovens, heaters, kettles, televisions.
    Appliance,
    /// Things the person needs within reach: medication, phone, cup, light switch.
    Essential,
    /// Water or another liquid on the floor.
    Liquid,
    /// Flames or smoke.
    Fire,
    /// Small loose items.
    Clutter,
    /// A door.
    Door,
    /// A known object of no safety concern (food on a plate, a tie).
    Item,
    /// Stairs or steps.
    Stairs,
    /// Something flat on the floor a foot catches: a cable, a loose rug.
    Trip,
    /// Medication, cleaning products and other chemicals.
    Chemical,
    /// Sockets, power strips and other live parts.
    Electrical,
    /// Recognised as present but not as anything known.
    Unknown,
}

impl Category {
    /// Whether the category stands on the floor and blocks movement.
    pub fn blocks_floor(self) -> bool {
        !matches!(
            self,
            Category::Person
                | Category::Pet
                | Category::Liquid
                | Category::Essential
                | Category::Item
                | Category::Trip
                | Category::Chemical
                | Category::Electrical
        )
    }

    /// Whether it moves by itself.
    pub fn moves_by_itself(self) -> bool {
        matches!(self, Category::Person | Category::Pet)
    }

    /// A typical mass in kilograms for planning when none is given.
    pub fn typical_mass_kg(self) -> f64 {
        match self {
            Category::Furniture => 8.0,
            Category::Obstacle => 3.0,
            Category::Appliance => 6.0,
            Category::MobilityAid => 10.0,
            Category::Door => 25.0,
            Category::Clutter
            | Category::Sharp
            | Category::Essential
            | Category::Item
            | Category::Chemical => 0.3,
            Category::Trip | Category::Electrical => 0.5,
            // Not something a robot moves.
            Category::Stairs => 1000.0,
            Category::Person => 70.0,
            Category::Pet => 10.0,
            Category::Liquid | Category::Fire | Category::Unknown => 0.0,
        }
    }
}

impl fmt::Display for Category {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = serde_json::to_value(self)
            .ok()
            .and_then(|v| v.as_str().map(str::to_owned))
            .unwrap_or_default();
        f.write_str(&s.replace('_', " "))
    }
}

/// A family of household hazards. Every analysis states for each whether
/// it was checked, found, not checkable from the input, or answered by the
/// caregiver (behaviour.md §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HazardFamily {
    /// People and their posture: a fall, a person on the floor.
    People,
    /// Flames and smoke.
    Fire,
    /// Stairs and steps.
    Stairs,
    /// Passages and doorways: narrow, blocked, no route.
    Passages,
    /// Floor clutter and trip hazards: toys, shoes, rugs, bags.
    Clutter,
    /// Cables and cords across the floor.
    Cables,
    /// Wet floors and spills.
    WetFloor,
    /// Knives, scissors, broken glass.
    Sharp,
    /// Medication and chemicals: pills, cleaning products.
    Medication,
    /// Hot surfaces and appliances: stoves, heaters, irons, candles.
    HotSurfaces,
    /// Electrical sockets and power strips.
    Electrical,
    /// Things the person needs that are out of their reach.
    OutOfReach,
    /// Pets underfoot and hazards to children.
    ChildrenPets,
}

impl HazardFamily {
    /// Every family, in the order an analysis lists them.
    pub const ALL: [HazardFamily; 13] = [
        HazardFamily::People,
        HazardFamily::Fire,
        HazardFamily::Stairs,
        HazardFamily::Passages,
        HazardFamily::Clutter,
        HazardFamily::Cables,
        HazardFamily::WetFloor,
        HazardFamily::Sharp,
        HazardFamily::Medication,
        HazardFamily::HotSurfaces,
        HazardFamily::Electrical,
        HazardFamily::OutOfReach,
        HazardFamily::ChildrenPets,
    ];

    /// The wire name, e.g. `wet_floor`.
    pub fn slug(self) -> &'static str {
        match self {
            HazardFamily::People => "people",
            HazardFamily::Fire => "fire",
            HazardFamily::Stairs => "stairs",
            HazardFamily::Passages => "passages",
            HazardFamily::Clutter => "clutter",
            HazardFamily::Cables => "cables",
            HazardFamily::WetFloor => "wet_floor",
            HazardFamily::Sharp => "sharp",
            HazardFamily::Medication => "medication",
            HazardFamily::HotSurfaces => "hot_surfaces",
            HazardFamily::Electrical => "electrical",
            HazardFamily::OutOfReach => "out_of_reach",
            HazardFamily::ChildrenPets => "children_pets",
        }
    }

    /// The family of a wire name.
    pub fn from_slug(s: &str) -> Option<HazardFamily> {
        HazardFamily::ALL.into_iter().find(|f| f.slug() == s)
    }

    /// The highest s_sev the risk rules give a hazard of this family, for
    /// a child or not: what an unchecked family could cost, by which an
    /// unresolved item weighs in the evaluation (behaviour.md §5).
    pub fn worst_severity(self, child: bool) -> f64 {
        // (for anyone, for a child)
        let (anyone, for_child) = match self {
            HazardFamily::People | HazardFamily::Fire | HazardFamily::Stairs => (1.0, 1.0),
            HazardFamily::Passages | HazardFamily::WetFloor => (0.9, 0.9),
            HazardFamily::Sharp => (0.8, 1.0),
            HazardFamily::OutOfReach | HazardFamily::Cables => (0.8, 0.8),
            HazardFamily::Medication => (0.4, 1.0),
            HazardFamily::HotSurfaces => (0.5, 1.0),
            HazardFamily::Electrical => (0.3, 1.0),
            HazardFamily::Clutter | HazardFamily::ChildrenPets => (0.2, 0.2),
        };
        if child { for_child } else { anyone }
    }

    /// Whether only someone in the room can check the family when the
    /// photo could not: a width or a height to measure, a floor that is
    /// wet without showing it, an appliance that may be on. Such a check
    /// may go to a robot as `request_human`; every other question is
    /// asked on the page, where the caregiver answers it from the photo.
    pub fn needs_room(self) -> bool {
        matches!(
            self,
            HazardFamily::Passages
                | HazardFamily::OutOfReach
                | HazardFamily::WetFloor
                | HazardFamily::HotSurfaces
        )
    }

    /// What the dashboard asks the caregiver when the family could not be checked.
    pub fn question(self) -> &'static str {
        match self {
            HazardFamily::People => "Is anyone in the photo on the floor or in trouble?",
            HazardFamily::Fire => "Is there fire or smoke?",
            HazardFamily::Stairs => "Are there stairs or steps in this room?",
            HazardFamily::Passages => "Is a doorway or passage narrow or blocked?",
            HazardFamily::Clutter => "Are there toys, shoes, bags or loose rugs on the floor?",
            HazardFamily::Cables => "Do cables or cords cross the floor?",
            HazardFamily::WetFloor => "Is the floor wet, or is something spilt?",
            HazardFamily::Sharp => "Are knives, scissors or broken glass within reach?",
            HazardFamily::Medication => "Are medication or cleaning products within reach?",
            HazardFamily::HotSurfaces => "Is a stove, heater, iron or candle on?",
            HazardFamily::Electrical => "Are sockets or power strips exposed or overloaded?",
            HazardFamily::OutOfReach => "Is something the person needs out of their reach?",
            HazardFamily::ChildrenPets => {
                "Is a pet underfoot, or something a child could get hurt on?"
            }
        }
    }

    /// The vocabulary label a "yes" answer adds to the scene, when the
    /// family has one hazard that stands for it (stairs, a cable, a spill).
    /// Families without one are answered "yes" by drawing the hazard or
    /// setting the person's posture.
    pub fn canonical_label(self) -> Option<&'static str> {
        match self {
            HazardFamily::Fire => Some("fire"),
            HazardFamily::Stairs => Some("stairs"),
            HazardFamily::Clutter => Some("clutter"),
            HazardFamily::Cables => Some("cable"),
            HazardFamily::WetFloor => Some("spill"),
            HazardFamily::Sharp => Some("knife"),
            HazardFamily::Medication => Some("medication"),
            HazardFamily::HotSurfaces => Some("stove"),
            HazardFamily::Electrical => Some("power strip"),
            HazardFamily::ChildrenPets => Some("toy"),
            HazardFamily::People | HazardFamily::Passages | HazardFamily::OutOfReach => None,
        }
    }
}

impl fmt::Display for HazardFamily {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            HazardFamily::People => "people and falls",
            HazardFamily::Fire => "fire and smoke",
            HazardFamily::Stairs => "stairs and steps",
            HazardFamily::Passages => "passages and doorways",
            HazardFamily::Clutter => "floor clutter and trip hazards",
            HazardFamily::Cables => "cables",
            HazardFamily::WetFloor => "wet floors and spills",
            HazardFamily::Sharp => "sharp objects",
            HazardFamily::Medication => "medication and chemicals",
            HazardFamily::HotSurfaces => "hot surfaces and appliances",
            HazardFamily::Electrical => "sockets and power strips",
            HazardFamily::OutOfReach => "things out of reach",
            HazardFamily::ChildrenPets => "children's and pets' hazards",
        })
    }
}

/// One label of the hazard vocabulary.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Term {
    /// The label, as the caregiver picks it and the risk names it.
    pub label: &'static str,
    /// The risk table's category for it.
    pub category: Category,
    /// Its hazard family, when it has one.
    pub family: Option<HazardFamily>,
    /// Whether it lies or stands on the floor, so that the bottom of its box
    /// gives its floor position (flat-floor assumption).
    pub on_floor: bool,
    /// Whether the person needs it within reach.
    pub needed: bool,
}

const fn term(
    label: &'static str,
    category: Category,
    family: Option<HazardFamily>,
    on_floor: bool,
    needed: bool,
) -> Term {
    Term {
        label,
        category,
        family,
        on_floor,
        needed,
    }
}

/// The hazard vocabulary: what a caregiver can draw or relabel a detection
/// to, besides the detector's own classes.
pub const VOCABULARY: &[Term] = {
    use Category as C;
    use HazardFamily as F;
    &[
        term("stairs", C::Stairs, Some(F::Stairs), true, false),
        term("steps", C::Stairs, Some(F::Stairs), true, false),
        term("stair gate", C::Item, Some(F::Stairs), true, false),
        term("cable", C::Trip, Some(F::Cables), true, false),
        term("extension cord", C::Trip, Some(F::Cables), true, false),
        term("rug", C::Trip, Some(F::Clutter), true, false),
        term("clutter", C::Clutter, Some(F::Clutter), true, false),
        term("shoes", C::Clutter, Some(F::Clutter), true, false),
        term("toy", C::Clutter, Some(F::ChildrenPets), true, false),
        term("box", C::Obstacle, None, true, false),
        term("bag", C::Obstacle, None, true, false),
        term("spill", C::Liquid, Some(F::WetFloor), true, false),
        term("wet floor", C::Liquid, Some(F::WetFloor), true, false),
        term("knife", C::Sharp, Some(F::Sharp), false, false),
        term("scissors", C::Sharp, Some(F::Sharp), false, false),
        term("broken glass", C::Sharp, Some(F::Sharp), true, false),
        term("medication", C::Chemical, Some(F::Medication), false, true),
        term(
            "cleaning product",
            C::Chemical,
            Some(F::Medication),
            false,
            false,
        ),
        term("toiletries", C::Chemical, Some(F::Medication), false, false),
        term("stove", C::Appliance, Some(F::HotSurfaces), true, false),
        term("oven", C::Appliance, Some(F::HotSurfaces), true, false),
        term("heater", C::Appliance, Some(F::HotSurfaces), true, false),
        term("iron", C::Appliance, Some(F::HotSurfaces), false, false),
        term("kettle", C::Appliance, Some(F::HotSurfaces), false, false),
        term("candle", C::Appliance, Some(F::HotSurfaces), false, false),
        term("matches", C::Appliance, Some(F::HotSurfaces), false, false),
        term("toaster", C::Appliance, Some(F::HotSurfaces), false, false),
        term(
            "microwave",
            C::Appliance,
            Some(F::HotSurfaces),
            false,
            false,
        ),
        term(
            "power strip",
            C::Electrical,
            Some(F::Electrical),
            true,
            false,
        ),
        term("socket", C::Electrical, Some(F::Electrical), false, false),
        term("fire", C::Fire, Some(F::Fire), false, false),
        term("smoke", C::Fire, Some(F::Fire), false, false),
        term("person", C::Person, Some(F::People), true, false),
        term("dog", C::Pet, Some(F::ChildrenPets), true, false),
        term("cat", C::Pet, Some(F::ChildrenPets), true, false),
        term("chair", C::Furniture, None, true, false),
        term("table", C::Furniture, None, true, false),
        term("sofa", C::Furniture, None, true, false),
        term("bed", C::Furniture, None, true, false),
        term("wheelchair", C::MobilityAid, None, true, false),
        term("walker", C::MobilityAid, None, true, false),
        term("phone", C::Essential, None, false, true),
        term("cup", C::Essential, None, false, true),
    ]
};

/// The vocabulary term of a label (case and surrounding spaces ignored).
pub fn term_of(label: &str) -> Option<&'static Term> {
    let l = label.trim().to_ascii_lowercase();
    VOCABULARY.iter().find(|t| t.label == l)
}

/// Labels that are hot when in use: the hot-surface rule's appliances.
pub fn is_hot(label: &str) -> bool {
    term_of(label).is_some_and(|t| t.family == Some(HazardFamily::HotSurfaces))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::coco::family_of_label;
    use crate::profile::{Mobility, UserProfile};

    #[test]
    fn every_family_has_a_slug_that_parses_back() {
        for f in HazardFamily::ALL {
            assert_eq!(HazardFamily::from_slug(f.slug()), Some(f));
            let json = serde_json::to_string(&f).unwrap();
            assert_eq!(json, format!("\"{}\"", f.slug()));
        }
    }

    #[test]
    fn canonical_labels_are_in_the_vocabulary_with_their_family() {
        for f in HazardFamily::ALL {
            if let Some(l) = f.canonical_label() {
                let t = term_of(l).unwrap();
                assert_eq!(family_of_label(t.label), Some(f), "{l}");
            }
        }
        assert_eq!(
            term_of(" Power Strip ").unwrap().category,
            Category::Electrical
        );
        assert!(term_of("spaceship").is_none());
    }

    #[test]
    fn medication_is_high_only_for_a_child() {
        let adult = UserProfile::default();
        let child = UserProfile {
            mobility: Mobility::Child,
            ..UserProfile::default()
        };
        assert!(!HazardFamily::Medication.can_be_high(&adult, false));
        assert!(HazardFamily::Medication.can_be_high(&child, false));
        assert!(HazardFamily::Stairs.can_be_high(&adult, false));
        // A child seen in the photo makes the child's families High-capable
        // for any profile.
        for f in [
            HazardFamily::Medication,
            HazardFamily::Electrical,
            HazardFamily::HotSurfaces,
        ] {
            assert!(!f.can_be_high(&adult, false), "{f}");
            assert!(f.can_be_high(&adult, true), "{f}");
        }
        assert!(!HazardFamily::Clutter.can_be_high(&adult, true));
    }
}
