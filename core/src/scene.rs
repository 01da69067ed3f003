//! The scene description D that perception produces and every other agent
//! reads: objects, passages, the assisted person and the robot.

use crate::geometry::{FloorPoint, FloorRect, PixelBox, PixelPoint, Segment};
pub use crate::hazard::Category;
use crate::hazard::HazardFamily;
use crate::measure::Measured;
use crate::optics::projection::PhotoCamera;
use crate::units::{Confidence, Kilograms, Metres};
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::fmt;

/// A non-empty identifier of letters, digits and `-_.:`, at most 64 bytes.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Id(String);

/// An identifier that is empty, too long or has other characters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("an id is 1 to 64 letters, digits or -_.: characters, got {0:?}")]
pub struct InvalidId(pub String);

impl Id {
    /// Parses an identifier.
    pub fn new(s: impl Into<String>) -> Result<Self, InvalidId> {
        let s = s.into();
        let ok = !s.is_empty()
            && s.len() <= 64
            && s.chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.' | ':'));
        if ok { Ok(Id(s)) } else { Err(InvalidId(s)) }
    }

    /// The identifier text.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl TryFrom<String> for Id {
    type Error = InvalidId;
    fn try_from(s: String) -> Result<Self, InvalidId> {
        Id::new(s)
    }
}

impl From<Id> for String {
    fn from(id: Id) -> String {
        id.0
    }
}

impl fmt::Display for Id {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// Facts about an object that change what is safe.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Attributes {
    /// It moves (a pet walking, a person passing).
    pub moving: bool,
    /// It may tip or fall (a leaning shelf, a stacked box).
    pub unstable: bool,
    /// A drawer, door or lid stands open.
    pub open: bool,
    /// It belongs to someone: moving it needs their consent.
    pub belonging: bool,
    /// The assisted person needs it within reach.
    pub needed: bool,
    /// Posture of a person object.
    pub posture: Option<Posture>,
    /// What the posture rests on, in words: the model, its score and the
    /// rule's numbers (e.g. `BlazePose full, pose score 1.00: torso 98 deg
    /// from vertical (>= 60) ...`), or that the caregiver said so.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub posture_basis: Option<String>,
    /// A person object seen as (or said by the caregiver to be) a child:
    /// the child rules apply to the hazards around them.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub child: bool,
}

/// The object's place and size on the floor, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Footprint {
    /// Centre on the floor plane.
    pub centre_m: FloorPoint,
    /// Extent along `x`, metres.
    pub width_m: Measured,
    /// Extent along `y`, metres.
    pub depth_m: Measured,
}

impl Footprint {
    /// The axis-aligned rectangle it covers.
    pub fn rect(&self) -> FloorRect {
        FloorRect::centred(self.centre_m, self.width_m.get(), self.depth_m.get())
    }
}

/// One object o_i of the scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneObject {
    /// Unique within the scene.
    pub id: Id,
    /// Safety category c_i.
    pub category: Category,
    /// The detector's class name, e.g. `chair`.
    pub label: String,
    /// Detection confidence conf_i.
    pub confidence: Confidence,
    /// Bounding box B_i in pixels, when it came from an image.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub box_px: Option<PixelBox>,
    /// Centroid (x_i, y_i) of the pixel set S_i; the box centre when only a box exists.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub centroid_px: Option<PixelPoint>,
    /// Number of pixels in the mask S_i, when a mask exists.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mask_pixels: Option<u64>,
    /// Place and size on the floor.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub footprint: Option<Footprint>,
    /// The object's own height, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height_m: Option<Measured>,
    /// Height of the object's base above the floor (0 when it stands on it), metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub elevation_m: Option<Measured>,
    /// Distance from the camera, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distance_m: Option<Measured>,
    /// Mass, kilograms; a class prior is used when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass_kg: Option<Kilograms>,
    /// Safety-relevant facts.
    #[serde(default)]
    pub attributes: Attributes,
    /// Set when a caregiver added, confirmed or relabelled it: their
    /// measurement outranks the model's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub caregiver: Option<Provenance>,
    /// Which model said so, when the label is not the detector's own class
    /// (a classifier's class mapped to a hazard label).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub evidence: Option<Evidence>,
}

/// The model output behind an object that a classifier named: its own
/// class, its score and where in the photo it looked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Evidence {
    /// The model, e.g. `EfficientNet-Lite3 (ImageNet-1k)`.
    pub model: String,
    /// The strongest of the model's classes behind the label, e.g. `frying pan`.
    pub class: String,
    /// The model's score for the label (the summed probability of its classes), 0..1.
    pub score: Confidence,
    /// Where in the photo it looked, e.g. `the upper-left quarter`.
    pub region: String,
}

impl Evidence {
    /// In words: `EfficientNet-Lite3 (ImageNet-1k) scored 0.39 on the whole photo, mostly "frying pan"`.
    pub fn text(&self) -> String {
        format!(
            "{} scored {:.2} on {}, mostly \"{}\"",
            self.model,
            self.score.get(),
            self.region,
            self.class
        )
    }
}

impl SceneObject {
    /// An object a model saw at `box_px` in the photo, with nothing measured
    /// of it (no floor position, size or distance) and default attributes.
    pub fn in_photo(
        id: Id,
        category: Category,
        label: impl Into<String>,
        confidence: Confidence,
        box_px: PixelBox,
    ) -> Self {
        SceneObject {
            id,
            category,
            label: label.into(),
            confidence,
            box_px: Some(box_px),
            centroid_px: Some(box_px.centre()),
            mask_pixels: None,
            footprint: None,
            height_m: None,
            elevation_m: None,
            distance_m: None,
            mass_kg: None,
            attributes: Attributes::default(),
            caregiver: None,
            evidence: None,
        }
    }

    /// Mass in kilograms and whether it was assumed from the category.
    pub fn mass(&self) -> (f64, bool) {
        match self.mass_kg {
            Some(m) => (m.get(), false),
            None => (self.category.typical_mass_kg(), true),
        }
    }

    /// Floor position of the centre, when known.
    pub fn position(&self) -> Option<FloorPoint> {
        self.footprint.map(|f| f.centre_m)
    }

    /// Whether it stands on the floor (base below 5 cm or unknown elevation).
    pub fn on_floor(&self) -> bool {
        self.elevation_m.is_none_or(|e| e.get() < 0.05)
    }

    /// The centroid in pixels: the given one, or the box centre.
    pub fn centroid(&self) -> Option<PixelPoint> {
        self.centroid_px.or_else(|| self.box_px.map(|b| b.centre()))
    }
}

/// What kind of free corridor a passage is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PassageKind {
    /// A door opening.
    Doorway,
    /// A hallway or walkway.
    Corridor,
    /// A gap between pieces of furniture.
    Gap,
}

/// A free walkable corridor c on the floor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Passage {
    /// Unique within the scene.
    pub id: Id,
    /// Doorway, corridor or gap.
    pub kind: PassageKind,
    /// The walking line through the passage, metres; its direction is the heading.
    pub centerline: Segment,
    /// Width of the corridor with nothing in it, metres.
    pub nominal_width_m: Metres,
    /// Narrowest free width width_c, metres, with objects in place.
    pub width_m: Measured,
    /// Objects that intrude into it.
    #[serde(default)]
    pub obstacles: Vec<Id>,
    /// The main route or doorway of the room.
    #[serde(default)]
    pub main: bool,
    /// Another route to the same place exists.
    #[serde(default)]
    pub alternative_route: bool,
    /// The passage's region in the image, pixels, when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub region_px: Option<PixelBox>,
}

impl Passage {
    /// Heading direction_c in degrees, counter-clockwise from the floor `x` axis.
    pub fn heading_deg(&self) -> f64 {
        self.centerline.heading_deg()
    }

    /// Floor area of the corridor with nothing in it, square metres.
    pub fn area_m2(&self) -> f64 {
        self.centerline.length() * self.nominal_width_m.get()
    }
}

/// How the assisted person is positioned.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Posture {
    /// On their feet.
    Standing,
    /// In a chair or wheelchair.
    Sitting,
    /// Lying on the floor.
    Lying,
    /// Down on the floor but not lying: sitting, kneeling or crouching
    /// there, the hips at the feet's height.
    OnFloor,
    /// Lying on a bed, sofa or bench, not the floor: resting.
    Resting,
    /// The torso upright over bent or unseen legs, in the photo and in the
    /// pose model's 3-D joints: sitting, kneeling or crouching, on a seat
    /// or the floor, not lying. Not a fall for a child; for anyone else
    /// still a question (on the floor or not).
    Upright,
    /// Not seen well enough to tell.
    #[default]
    Unknown,
}

/// A mobility aid seen with the person.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MobilityAid {
    /// Wheelchair.
    Wheelchair,
    /// Walker or rollator.
    Walker,
    /// Cane.
    Cane,
}

/// The user state U.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UserState {
    /// Where the person is on the floor, when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position_m: Option<FloorPoint>,
    /// Where the person is in the image, when seen.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position_px: Option<PixelPoint>,
    /// Posture.
    #[serde(default)]
    pub posture: Posture,
    /// Mobility aid seen with them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mobility_aid: Option<MobilityAid>,
    /// The person object in `objects` that is the user, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub object: Option<Id>,
    /// Where the person wants to go, when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal_m: Option<FloorPoint>,
}

impl UserState {
    /// A person known to be there, nothing else known yet.
    pub fn unknown() -> Self {
        UserState {
            position_m: None,
            position_px: None,
            posture: Posture::Unknown,
            mobility_aid: None,
            object: None,
            goal_m: None,
        }
    }
}

/// Where the robot is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotState {
    /// Position on the floor.
    pub position_m: FloorPoint,
}

/// A wall on the floor plan.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Wall {
    /// Start of the wall's centre line.
    pub from: FloorPoint,
    /// End of the wall's centre line.
    pub to: FloorPoint,
    /// Thickness, metres.
    #[serde(default = "default_wall_thickness")]
    pub thickness_m: Metres,
}

fn default_wall_thickness() -> Metres {
    Metres::of(0.1)
}

/// What is known of the floor's layout.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FloorPlan {
    /// The part of the floor that was observed, metres; outside it is unknown.
    pub extent_m: Option<FloorRect>,
    /// Walls.
    pub walls: Vec<Wall>,
}

/// The kind of room.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RoomType {
    /// Living room.
    LivingRoom,
    /// Bedroom.
    Bedroom,
    /// Kitchen.
    Kitchen,
    /// Bathroom.
    Bathroom,
    /// Hallway or corridor.
    Hallway,
    /// Dining room.
    DiningRoom,
    /// Outside.
    Outdoor,
    /// Not known.
    Unknown,
}

impl fmt::Display for RoomType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            RoomType::LivingRoom => "living room",
            RoomType::Bedroom => "bedroom",
            RoomType::Kitchen => "kitchen",
            RoomType::Bathroom => "bathroom",
            RoomType::Hallway => "hallway",
            RoomType::DiningRoom => "dining room",
            RoomType::Outdoor => "outdoors",
            RoomType::Unknown => "room not known",
        })
    }
}

/// Where the room type came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RoomSource {
    /// Entered by a person or a scene file.
    Given,
    /// From an image-text model's global embedding.
    ImageModel,
    /// Inferred from the detected objects (no image-text model).
    DetectedObjects,
}

/// The global scene type.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Room {
    /// Room type.
    #[serde(rename = "type")]
    pub room_type: RoomType,
    /// Where it came from.
    pub source: RoomSource,
}

/// Size of the source image in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImageInfo {
    /// Width, pixels.
    pub width_px: u32,
    /// Height, pixels.
    pub height_px: u32,
}

/// The scene description D. Cross-references are checked when it is parsed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "UncheckedScene")]
pub struct SceneDescription {
    /// The source image, when there was one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub image: Option<ImageInfo>,
    /// The room type.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub room: Option<Room>,
    /// What is known of the floor's layout.
    pub floor: FloorPlan,
    /// The objects O.
    pub objects: Vec<SceneObject>,
    /// The passages C.
    pub passages: Vec<Passage>,
    /// The assisted person U, when seen or known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub user: Option<UserState>,
    /// The robot, when its position is known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub robot: Option<RobotState>,
    /// What perception wants a reader to know (skipped steps, assumptions).
    #[serde(default)]
    pub notes: Vec<String>,
    /// F_global: the image embedding, unit length, when an image encoder is configured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub global_embedding: Option<Vec<f32>>,
    /// The camera perception measured the photo with, when there was a photo.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<PhotoCamera>,
    /// What perception looked with, when a photo was perceived; `None` for
    /// a scene described by hand, whose author stands for everything in it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensing: Option<crate::sensing::Sensing>,
    /// The caregiver's answers to the questions of unchecked hazard families.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub answers: Vec<FamilyAnswer>,
    /// Detections a caregiver dismissed, kept with who dismissed them and why.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub dismissed: Vec<Dismissed>,
    /// Where the view was taken from in a robot's map, when a robot filed it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub viewpoint: Option<crate::viewpoint::Viewpoint>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct UncheckedScene {
    #[serde(default)]
    image: Option<ImageInfo>,
    #[serde(default)]
    room: Option<Room>,
    #[serde(default)]
    floor: FloorPlan,
    #[serde(default)]
    objects: Vec<SceneObject>,
    #[serde(default)]
    passages: Vec<Passage>,
    #[serde(default)]
    user: Option<UserState>,
    #[serde(default)]
    robot: Option<RobotState>,
    #[serde(default)]
    notes: Vec<String>,
    #[serde(default)]
    global_embedding: Option<Vec<f32>>,
    #[serde(default)]
    camera: Option<PhotoCamera>,
    #[serde(default)]
    sensing: Option<crate::sensing::Sensing>,
    #[serde(default)]
    answers: Vec<FamilyAnswer>,
    #[serde(default)]
    dismissed: Vec<Dismissed>,
    #[serde(default)]
    viewpoint: Option<crate::viewpoint::Viewpoint>,
}

/// A scene whose parts contradict each other.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneError {
    /// Two objects or two passages share an id.
    #[error("the id {0:?} is used twice")]
    DuplicateId(String),
    /// A reference to an object that is not in `objects`.
    #[error("{place} refers to object {id:?}, which is not in objects")]
    UnknownObject {
        /// Where the reference is.
        place: String,
        /// The missing id.
        id: String,
    },
    /// A box that lies outside the image.
    #[error("object {id:?} has box {bbox:?} outside the {width}x{height} image")]
    BoxOutsideImage {
        /// The object.
        id: String,
        /// Its box.
        bbox: [f64; 4],
        /// Image width, pixels.
        width: u32,
        /// Image height, pixels.
        height: u32,
    },
    /// A passage with no length.
    #[error("passage {0:?} has a centerline of zero length")]
    EmptyPassage(String),
    /// A floor extent with its corners swapped.
    #[error("floor.extent_m must have min below max")]
    BadExtent,
    /// A viewpoint with a frame name too long or empty, or a pose not finite or off the map.
    #[error("viewpoint: {0}")]
    BadViewpoint(String),
    /// More parts than a room holds; refused so one upload cannot stall the agents.
    #[error("{what}: {count} given, at most {max} are accepted")]
    TooMany {
        /// objects, passages or walls.
        what: &'static str,
        /// How many were given.
        count: usize,
        /// The limit.
        max: usize,
    },
}

/// Most objects a scene may hold.
pub const MAX_OBJECTS: usize = 1000;
/// Most passages a scene may hold.
pub const MAX_PASSAGES: usize = 100;
/// Most walls a scene may hold.
pub const MAX_WALLS: usize = 500;

impl TryFrom<UncheckedScene> for SceneDescription {
    type Error = SceneError;
    fn try_from(s: UncheckedScene) -> Result<Self, SceneError> {
        let scene = SceneDescription {
            image: s.image,
            room: s.room,
            floor: s.floor,
            objects: s.objects,
            passages: s.passages,
            user: s.user,
            robot: s.robot,
            notes: s.notes,
            global_embedding: s.global_embedding,
            camera: s.camera,
            sensing: s.sensing,
            answers: s.answers,
            dismissed: s.dismissed,
            viewpoint: s.viewpoint,
        };
        scene.check()?;
        Ok(scene)
    }
}

impl SceneDescription {
    /// An empty scene.
    pub fn empty() -> Self {
        SceneDescription {
            image: None,
            room: None,
            floor: FloorPlan::default(),
            objects: Vec::new(),
            passages: Vec::new(),
            user: None,
            robot: None,
            notes: Vec::new(),
            global_embedding: None,
            camera: None,
            sensing: None,
            answers: Vec::new(),
            dismissed: Vec::new(),
            viewpoint: None,
        }
    }

    /// Checks cross-references: unique ids, known obstacles, boxes inside the image.
    pub fn check(&self) -> Result<(), SceneError> {
        if let Some(v) = &self.viewpoint {
            v.check().map_err(SceneError::BadViewpoint)?;
        }
        for (what, count, max) in [
            ("objects", self.objects.len(), MAX_OBJECTS),
            ("passages", self.passages.len(), MAX_PASSAGES),
            ("floor.walls", self.floor.walls.len(), MAX_WALLS),
        ] {
            if count > max {
                return Err(SceneError::TooMany { what, count, max });
            }
        }
        let mut seen = HashSet::new();
        for o in &self.objects {
            if !seen.insert(o.id.as_str()) {
                return Err(SceneError::DuplicateId(o.id.to_string()));
            }
            if let (Some(img), Some(b)) = (self.image, o.box_px)
                && !b.within(img.width_px, img.height_px)
            {
                return Err(SceneError::BoxOutsideImage {
                    id: o.id.to_string(),
                    bbox: b.into(),
                    width: img.width_px,
                    height: img.height_px,
                });
            }
        }
        let mut passages = HashSet::new();
        for p in &self.passages {
            if !passages.insert(p.id.as_str()) {
                return Err(SceneError::DuplicateId(p.id.to_string()));
            }
            if p.centerline.length() <= 1e-9 {
                return Err(SceneError::EmptyPassage(p.id.to_string()));
            }
            for ob in &p.obstacles {
                if !seen.contains(ob.as_str()) {
                    return Err(SceneError::UnknownObject {
                        place: format!("passage {:?}", p.id.as_str()),
                        id: ob.to_string(),
                    });
                }
            }
        }
        if let Some(id) = self.user.as_ref().and_then(|u| u.object.as_ref())
            && !seen.contains(id.as_str())
        {
            return Err(SceneError::UnknownObject {
                place: "user.object".into(),
                id: id.to_string(),
            });
        }
        if let Some(e) = self.floor.extent_m
            && !(e.min_x < e.max_x && e.min_y < e.max_y)
        {
            return Err(SceneError::BadExtent);
        }
        Ok(())
    }

    /// The object with this id.
    pub fn object(&self, id: &Id) -> Option<&SceneObject> {
        self.objects.iter().find(|o| &o.id == id)
    }

    /// The user's floor position, from the user state or their person object.
    pub fn user_position(&self) -> Option<FloorPoint> {
        let u = self.user.as_ref()?;
        u.position_m
            .or_else(|| u.object.as_ref().and_then(|id| self.object(id)?.position()))
    }

    /// The first person seen as a child (body proportions, or the
    /// caregiver's word) at `min_confidence` or more.
    pub fn seen_child(&self, min_confidence: f64) -> Option<&Id> {
        self.objects
            .iter()
            .find(|o| {
                o.category == Category::Person
                    && o.attributes.child
                    && o.confidence.get() >= min_confidence
            })
            .map(|o| &o.id)
    }

    /// The user's posture, from the user state or their person object.
    pub fn user_posture(&self) -> Posture {
        let Some(u) = self.user.as_ref() else {
            return Posture::Unknown;
        };
        if u.posture != Posture::Unknown {
            return u.posture;
        }
        u.object
            .as_ref()
            .and_then(|id| self.object(id)?.attributes.posture)
            .unwrap_or(Posture::Unknown)
    }

    /// The user's own object and the mobility aids within half a metre of
    /// them: what a route for or to the user does not treat as obstacles.
    pub fn user_and_aids(&self) -> Vec<Id> {
        let mut ids: Vec<Id> = self
            .user
            .as_ref()
            .and_then(|u| u.object.clone())
            .into_iter()
            .collect();
        if let Some(at) = self.user_position() {
            ids.extend(
                self.objects
                    .iter()
                    .filter(|o| o.category == Category::MobilityAid)
                    .filter(|o| o.footprint.is_some_and(|f| f.rect().distance_to(at) < 0.5))
                    .map(|o| o.id.clone()),
            );
        }
        ids
    }

    /// People in the scene other than the user.
    pub fn other_people(&self) -> impl Iterator<Item = &SceneObject> {
        let me = self.user.as_ref().and_then(|u| u.object.clone());
        self.objects
            .iter()
            .filter(move |o| o.category == Category::Person && Some(&o.id) != me.as_ref())
    }

    /// The room type, as given or inferred from the objects.
    pub fn room(&self) -> Room {
        self.room.unwrap_or_else(|| infer_room(&self.objects))
    }
}

/// Infers the room type from detector labels (used when no image-text model is configured).
pub fn infer_room(objects: &[SceneObject]) -> Room {
    const CUES: &[(&str, RoomType)] = &[
        ("bed", RoomType::Bedroom),
        ("toilet", RoomType::Bathroom),
        ("sink", RoomType::Bathroom),
        ("oven", RoomType::Kitchen),
        ("refrigerator", RoomType::Kitchen),
        ("microwave", RoomType::Kitchen),
        ("toaster", RoomType::Kitchen),
        ("dining table", RoomType::DiningRoom),
        ("couch", RoomType::LivingRoom),
        ("sofa", RoomType::LivingRoom),
        ("tv", RoomType::LivingRoom),
    ];
    let mut votes: Vec<(RoomType, usize)> = Vec::new();
    for o in objects {
        let label = o.label.to_ascii_lowercase();
        for (cue, room) in CUES {
            if label == *cue {
                match votes.iter_mut().find(|(r, _)| r == room) {
                    Some((_, n)) => *n += 1,
                    None => votes.push((*room, 1)),
                }
            }
        }
    }
    // The first room type to reach the highest count wins, so ties are stable.
    let best = votes
        .iter()
        .fold(None::<(RoomType, usize)>, |best, &(r, n)| match best {
            Some((_, bn)) if bn >= n => best,
            _ => Some((r, n)),
        });
    Room {
        room_type: best.map_or(RoomType::Unknown, |(r, _)| r),
        source: RoomSource::DetectedObjects,
    }
}

/// Who stands for a measurement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// A caregiver, on the dashboard or through the API.
    Caregiver,
}

impl std::fmt::Display for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("caregiver")
    }
}

/// Who made a correction, when, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// Always `caregiver` for now.
    pub source: Source,
    /// The caregiver's user name.
    pub by: String,
    /// When, milliseconds since the Unix epoch.
    pub at_ms: i64,
    /// The reason they gave, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Set when it came from a standing fact of the photo's room, not from
    /// this photo: the fact's id.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub room_fact: Option<i64>,
}

/// A caregiver's answer to an unchecked family's question.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FamilyAnswer {
    /// The family.
    pub family: HazardFamily,
    /// Whether the hazard is there.
    pub present: bool,
    /// Who answered, when.
    pub by: Provenance,
}

/// A detection the caregiver dismissed, kept for the record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dismissed {
    /// The object as it was perceived.
    pub object: SceneObject,
    /// Who dismissed it, when, why.
    pub by: Provenance,
}

impl PhotoCamera {
    /// The camera of a scene's photo: the one perception recorded, else
    /// (a scene stored before cameras were recorded, or written by hand)
    /// the assumed flat-floor camera for the photo's size. `None` without a photo.
    pub fn of_scene(scene: &SceneDescription) -> Option<PhotoCamera> {
        scene.camera.or_else(|| {
            let image = scene.image?;
            Some(PhotoCamera::assumed(image.width_px, image.height_px))
        })
    }
}

/// Parses a scene from JSON, naming the path of the first bad field.
pub fn parse_scene(json: &str) -> Result<SceneDescription, crate::ParseError> {
    crate::parse_json(json)
}

#[cfg(test)]
mod tests {
    use super::*;

    const DOOR: &str = r#"{
        "objects": [{"id": "chair-1", "category": "furniture", "label": "chair", "confidence": 0.9,
                     "footprint": {"centre_m": [0, 3], "width_m": 0.5, "depth_m": 0.5}}],
        "passages": [{"id": "door", "kind": "doorway",
                      "centerline": {"from": [0, 2.8], "to": [0, 3.2]},
                      "nominal_width_m": 0.9, "width_m": 0.35, "obstacles": ["chair-1"], "main": true}]
    }"#;

    #[test]
    fn scene_round_trips_through_json() {
        let s = parse_scene(DOOR).unwrap();
        let again = parse_scene(&serde_json::to_string(&s).unwrap()).unwrap();
        assert_eq!(s, again);
        assert!((s.passages[0].heading_deg() - 90.0).abs() < 1e-9);
    }

    #[test]
    fn unknown_obstacle_is_refused_with_its_name() {
        let bad = DOOR.replace("\"obstacles\": [\"chair-1\"]", "\"obstacles\": [\"sofa\"]");
        let err = parse_scene(&bad).unwrap_err().to_string();
        assert!(err.contains("sofa"), "{err}");
    }

    #[test]
    fn negative_width_names_its_path() {
        let bad = DOOR.replace("\"width_m\": 0.35", "\"width_m\": -0.35");
        let err = parse_scene(&bad).unwrap_err().to_string();
        assert!(err.contains("passages[0].width_m"), "{err}");
    }

    #[test]
    fn too_many_objects_are_refused() {
        let objects: Vec<String> = (0..=MAX_OBJECTS)
            .map(|i| {
                format!(
                    r#"{{"id": "o{i}", "category": "clutter", "label": "x", "confidence": 0.5}}"#
                )
            })
            .collect();
        let err = parse_scene(&format!(r#"{{"objects": [{}]}}"#, objects.join(","))).unwrap_err();
        assert!(err.to_string().contains("at most 1000"), "{err}");
    }

    #[test]
    fn room_is_inferred_from_objects() {
        let mut s = parse_scene(DOOR).unwrap();
        s.objects[0].label = "bed".into();
        let r = s.room();
        assert_eq!(r.room_type, RoomType::Bedroom);
        assert_eq!(r.source, RoomSource::DetectedObjects);
    }
}
