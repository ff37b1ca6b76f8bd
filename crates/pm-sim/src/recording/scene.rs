//! `/scene`: Foxglove's well-known `foxglove.SceneUpdate` message and the
//! types it is made of, field for field as Foxglove publishes them
//! (foxglove-sdk `schemas/jsonschema/SceneUpdate.json`, MIT; a copy is
//! vendored in `crates/pm-sim/tests/foxglove/`, against which the tests
//! validate every message written).
//!
//! Unlike the other channels these messages hold arrays (of entities, of
//! primitives, of points): that is Foxglove's definition, and the 3D panel
//! reads them, not the plot panel. What the recordings draw with them is
//! [`SceneUpdate::mechanism`] (module [`mechanism`](super::mechanism)).
//!
//! Two spellings differ from Rust's: the field `type` of
//! [`LinePrimitive`] and [`SceneEntityDeletion`] is `r#type` here, and
//! [`ModelPrimitive::data`] is the base64 string JSON carries.

use super::messages::{Message, Quaternion, Time, Topic, Vector3, json_struct};

json_struct! {
    /// `/scene` (`foxglove.SceneUpdate`, Foxglove's well-known schema): an
    /// update to the entities of a 3D scene. An entity replaces any earlier
    /// one on the topic with the same `id`.
    pub struct SceneUpdate {
        /// Entities to delete (before `entities` are added).
        pub deletions: Vec<SceneEntityDeletion>,
        /// Entities to add or replace.
        pub entities: Vec<SceneEntity>,
    }
}

impl Message for SceneUpdate {
    const TOPIC: Topic = Topic::Scene;
}

json_struct! {
    /// `foxglove.SceneEntityDeletion`: removes earlier entities.
    pub struct SceneEntityDeletion {
        /// Only matching entities earlier than this are deleted.
        pub timestamp: Time,
        /// [`SceneEntityDeletion::MATCHING_ID`] or [`SceneEntityDeletion::ALL`].
        #[schemars(range(max = 1))]
        pub r#type: u32,
        /// The entity to delete, for `MATCHING_ID`.
        pub id: String,
    }
}

impl SceneEntityDeletion {
    /// `type`: delete the entity of the topic with this `id`.
    pub const MATCHING_ID: u32 = 0;
    /// `type`: delete every entity of the topic.
    pub const ALL: u32 = 1;
}

json_struct! {
    /// `foxglove.Duration`: a signed span of time.
    pub struct Duration {
        /// Whole seconds (s).
        pub sec: i32,
        /// Nanoseconds, 0 to 999 999 999, added to `sec` (ns).
        #[schemars(range(max = 999_999_999))]
        pub nsec: u32,
    }
}

json_struct! {
    /// `foxglove.KeyValuePair`: one entry of an entity's metadata.
    pub struct KeyValuePair {
        /// Key.
        pub key: String,
        /// Value.
        pub value: String,
    }
}

json_struct! {
    /// `foxglove.SceneEntity`: a visual element of a 3D scene, made of
    /// primitives that share one frame of reference.
    pub struct SceneEntity {
        /// Time of the entity; with `frame_locked` false, the time at which
        /// its frame is looked up.
        pub timestamp: Time,
        /// Frame of reference of every primitive.
        pub frame_id: String,
        /// Identifier: the entity replaces any earlier one on the topic with
        /// the same `id`.
        pub id: String,
        /// Time after `timestamp` at which the entity is removed (zero:
        /// never, until replaced or deleted).
        pub lifetime: Duration,
        /// True: the entity follows its frame as later transforms arrive;
        /// false: it keeps the place its frame had at `timestamp`.
        pub frame_locked: bool,
        /// Additional metadata, keys unique.
        pub metadata: Vec<KeyValuePair>,
        /// Arrows.
        pub arrows: Vec<ArrowPrimitive>,
        /// Cubes.
        pub cubes: Vec<CubePrimitive>,
        /// Spheres.
        pub spheres: Vec<SpherePrimitive>,
        /// Cylinders.
        pub cylinders: Vec<CylinderPrimitive>,
        /// Lines.
        pub lines: Vec<LinePrimitive>,
        /// Triangles.
        pub triangles: Vec<TriangleListPrimitive>,
        /// Texts.
        pub texts: Vec<TextPrimitive>,
        /// Models.
        pub models: Vec<ModelPrimitive>,
    }
}

json_struct! {
    /// `foxglove.Pose`: a position and orientation in the entity's frame.
    pub struct Pose {
        /// Position (m).
        pub position: Vector3,
        /// Orientation.
        pub orientation: Quaternion,
    }
}

json_struct! {
    /// `foxglove.Point3`: a point in the entity's frame.
    pub struct Point3 {
        /// x (m).
        pub x: f64,
        /// y (m).
        pub y: f64,
        /// z (m).
        pub z: f64,
    }
}

json_struct! {
    /// `foxglove.Color`: RGBA, each 0 to 1.
    pub struct Color {
        /// Red, 0 to 1.
        pub r: f64,
        /// Green, 0 to 1.
        pub g: f64,
        /// Blue, 0 to 1.
        pub b: f64,
        /// Alpha (opacity), 0 to 1.
        pub a: f64,
    }
}

json_struct! {
    /// `foxglove.ArrowPrimitive`: an arrow; at the identity orientation it
    /// points along +x from its tail at `pose.position`.
    pub struct ArrowPrimitive {
        /// Position of the tail and orientation of the arrow.
        pub pose: Pose,
        /// Length of the shaft (m).
        pub shaft_length: f64,
        /// Diameter of the shaft (m).
        pub shaft_diameter: f64,
        /// Length of the head (m).
        pub head_length: f64,
        /// Diameter of the head (m).
        pub head_diameter: f64,
        /// Colour.
        pub color: Color,
    }
}

json_struct! {
    /// `foxglove.CubePrimitive`: a box.
    pub struct CubePrimitive {
        /// Position of the centre and orientation.
        pub pose: Pose,
        /// Size along each axis (m).
        pub size: Vector3,
        /// Colour.
        pub color: Color,
    }
}

json_struct! {
    /// `foxglove.SpherePrimitive`: an ellipsoid.
    pub struct SpherePrimitive {
        /// Position of the centre and orientation.
        pub pose: Pose,
        /// Diameter along each axis (m).
        pub size: Vector3,
        /// Colour.
        pub color: Color,
    }
}

json_struct! {
    /// `foxglove.CylinderPrimitive`: a cylinder or cone along its z axis.
    pub struct CylinderPrimitive {
        /// Position of the centre and orientation; the flat faces are
        /// normal to z.
        pub pose: Pose,
        /// Bounding box (m): diameters along x and y, height along z.
        pub size: Vector3,
        /// Bottom face diameter as a fraction of `size` (1: a cylinder).
        pub bottom_scale: f64,
        /// Top face diameter as a fraction of `size` (1: a cylinder).
        pub top_scale: f64,
        /// Colour.
        pub color: Color,
    }
}

json_struct! {
    /// `foxglove.LinePrimitive`: a polyline, a closed loop or segments.
    pub struct LinePrimitive {
        /// [`LinePrimitive::LINE_STRIP`], [`LinePrimitive::LINE_LOOP`] or
        /// [`LinePrimitive::LINE_LIST`].
        #[schemars(range(max = 2))]
        pub r#type: u32,
        /// Origin and orientation of the points' frame.
        pub pose: Pose,
        /// Width (m, or pixels if `scale_invariant`).
        pub thickness: f64,
        /// Thickness in pixels instead of metres.
        pub scale_invariant: bool,
        /// Points (m), in `pose`'s frame.
        pub points: Vec<Point3>,
        /// Colour of the whole line (if `colors` is empty).
        pub color: Color,
        /// Per-point colours, as many as `points`, or empty.
        pub colors: Vec<Color>,
        /// Order in which `points` are drawn, or empty (in order).
        pub indices: Vec<u32>,
    }
}

impl LinePrimitive {
    /// `type`: points 0-1-2-…-n joined.
    pub const LINE_STRIP: u32 = 0;
    /// `type`: a strip closed back to point 0.
    pub const LINE_LOOP: u32 = 1;
    /// `type`: separate segments 0-1, 2-3, ….
    pub const LINE_LIST: u32 = 2;
}

json_struct! {
    /// `foxglove.TriangleListPrimitive`: triangles.
    pub struct TriangleListPrimitive {
        /// Origin and orientation of the points' frame.
        pub pose: Pose,
        /// Vertices (m), three per triangle.
        pub points: Vec<Point3>,
        /// Colour of every triangle (if `colors` is empty).
        pub color: Color,
        /// Per-vertex colours, as many as `points`, or empty.
        pub colors: Vec<Color>,
        /// Order in which `points` are drawn, or empty (in order).
        pub indices: Vec<u32>,
    }
}

json_struct! {
    /// `foxglove.TextPrimitive`: a text label.
    pub struct TextPrimitive {
        /// Position of the text's centre and orientation.
        pub pose: Pose,
        /// Always face the camera.
        pub billboard: bool,
        /// Font size (m, or pixels if `scale_invariant`).
        pub font_size: f64,
        /// Font size in pixels instead of metres (with `billboard` only).
        pub scale_invariant: bool,
        /// Colour.
        pub color: Color,
        /// The text.
        pub text: String,
    }
}

json_struct! {
    /// `foxglove.ModelPrimitive`: a 3D model from a URL or inline data.
    pub struct ModelPrimitive {
        /// Origin and orientation of the model.
        pub pose: Pose,
        /// Scale along each axis.
        pub scale: Vector3,
        /// Solid colour for the whole model if `override_color`.
        pub color: Color,
        /// Use `color` instead of the model's own colours.
        pub override_color: bool,
        /// URL of the model (or empty, with `data`).
        pub url: String,
        /// Media type of `data`, e.g. `model/gltf-binary`.
        pub media_type: String,
        /// The model's bytes, base64-encoded (or empty, with `url`).
        #[schemars(extend("contentEncoding" = "base64"))]
        pub data: String,
    }
}
