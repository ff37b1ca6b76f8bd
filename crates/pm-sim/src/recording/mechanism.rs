//! What `/scene` draws: the mechanism at one pose, as a
//! [`SceneUpdate`] for Foxglove's 3D panel ([`SceneUpdate::mechanism`]).
//!
//! The geometry is the model's ([`Params`]: the joint squares of SPEC §2;
//! [`Tool`]: the tool length of SPEC §7), the pose the sample's, the limbs
//! [`inverse_kinematics`]' joint points; nothing else is measured or
//! stored. The sizes below (plate thickness, joint and limb diameters) only
//! make the drawing legible.
//!
//! | entity `id` | frame | `frame_locked` | primitives |
//! |---|---|---|---|
//! | `base` | `base` | true | a disc of radius `r_B` (plus a joint radius) whose top face is the plane z = 0; the joint centres `b_i` as spheres; the limb numbers as labels |
//! | `platform` | `platform` | false | a disc of radius `r_A` (plus a joint radius) centred on A, normal to w; the joint centres `ᴬa_i` as spheres |
//! | `tool` | `platform` | false | an arrow from A along w, `L` long: its point is the tool tip `t = p + L R e_z` |
//! | `limb1` … `limb4` | `base` | true | a line from `b_i` to `p + R ᴬa_i`, [`LimbGeometry`]'s joint points |
//!
//! * **Ids** are the same in every message, so each message replaces the
//!   previous drawing in place, and each message holds the whole scene (the
//!   3D panel shows the last message before the playback time after a seek).
//! * **`frame_locked`.** The limbs are drawn in `base` from the pose of the
//!   scene's sample. The platform and the tool are not locked, so the 3D
//!   panel places them at the `/tf` of the entity's timestamp (that same
//!   sample) and keeps them there until the next scene: the limbs end on the
//!   platform's joints even though `/tf` runs 20 times faster than `/scene`.
//!   The base never moves; locking it costs nothing.
//! * **Colours** (one per limb, shared by its line, its two joints and its
//!   label; grey base, blue platform, teal tool) are opaque and each has a
//!   WCAG contrast of at least 3:1 against both backdrops of the 3D panel,
//!   `#ececec` (light theme) and `#121217` (dark theme).

use pm_core::inverse_kinematics::{LimbGeometry, inverse_kinematics};
use pm_core::tool::Tool;
use pm_core::{KinematicsError, LIMBS, Params, TaskVector, Vec3};

use super::messages::{BASE_FRAME, PLATFORM_FRAME, Quaternion, Time, Vector3};
use super::scene::{
    ArrowPrimitive, Color, CylinderPrimitive, Duration, KeyValuePair, LinePrimitive, Point3, Pose,
    SceneEntity, SceneUpdate, SpherePrimitive, TextPrimitive,
};

/// Thickness of the base and platform discs (m).
const PLATE_THICKNESS: f64 = 0.02;
/// Diameter of a joint sphere (m).
const JOINT_DIAMETER: f64 = 0.04;
/// Width of a limb line (m).
const LIMB_THICKNESS: f64 = 0.02;
/// The tool arrow's shaft and head diameters (m), and its head's share of
/// the tool length.
const TOOL_SHAFT_DIAMETER: f64 = 0.012;
const TOOL_HEAD_DIAMETER: f64 = 0.03;
const TOOL_HEAD_FRACTION: f64 = 0.25;
/// How far beyond its base joint a limb's label sits (m, radially).
const LABEL_OFFSET: f64 = 0.06;
/// Label font size (pixels).
const LABEL_SIZE: f64 = 14.0;

/// Colours as `0xRRGGBB`, opaque: limbs 1–4, base, platform, tool.
const LIMB_COLORS: [u32; LIMBS] = [0x00cc_6600, 0x003d_8f3d, 0x00d6_3f3f, 0x009b_5fc0];
const BASE_COLOR: u32 = 0x0080_8080;
const PLATFORM_COLOR: u32 = 0x004e_79a7;
const TOOL_COLOR: u32 = 0x0017_918a;

/// Joint types of limbs 1–4 (SPEC §2), as entity metadata.
const LIMB_KINDS: [&str; LIMBS] = ["RPU", "SPR", "RPU", "SPR"];

impl SceneUpdate {
    /// The mechanism of `params` with `tool` at the pose `x = [z, α, β]`
    /// (m, rad), every entity stamped `timestamp` (the sample's time, as
    /// its `/tf`): the entities of the [module docs](self), no deletions.
    ///
    /// # Errors
    /// Those of [`inverse_kinematics`] (no pose, a degenerate limb): a
    /// diverged sample has no scene.
    pub fn mechanism(
        timestamp: Time,
        params: &Params,
        tool: &Tool,
        x: &TaskVector,
    ) -> Result<Self, KinematicsError> {
        let limbs = inverse_kinematics(params, x)?;
        let entity = |id: &str, frame_id: &str, frame_locked: bool| SceneEntity {
            timestamp: timestamp.clone(),
            frame_id: frame_id.into(),
            id: id.into(),
            lifetime: Duration::default(),
            frame_locked,
            ..SceneEntity::default()
        };
        let values = params.values();
        let mut base = SceneEntity {
            metadata: vec![metadata("base_radius_m", values.base_radius)],
            cylinders: vec![plate(
                values.base_radius,
                -PLATE_THICKNESS / 2.0,
                BASE_COLOR,
            )],
            ..entity("base", BASE_FRAME, true)
        };
        let mut platform = SceneEntity {
            metadata: vec![metadata("platform_radius_m", values.platform_radius)],
            cylinders: vec![plate(values.platform_radius, 0.0, PLATFORM_COLOR)],
            ..entity("platform", PLATFORM_FRAME, false)
        };
        let mut entities = Vec::with_capacity(3 + LIMBS);
        let joints = params.base_points().iter().zip(params.platform_points());
        for (i, ((b, a), colour)) in joints.zip(LIMB_COLORS).enumerate() {
            base.spheres.push(joint(b, colour));
            base.texts.push(label(b, i + 1, colour));
            platform.spheres.push(joint(a, colour));
        }
        entities.push(base);
        entities.push(platform);
        entities.push(SceneEntity {
            metadata: vec![metadata("tool_length_m", tool.length())],
            arrows: vec![tool_arrow(tool)],
            ..entity("tool", PLATFORM_FRAME, false)
        });
        for (i, (colour, kind)) in LIMB_COLORS.into_iter().zip(LIMB_KINDS).enumerate() {
            let (b, a) = joint_points(&limbs, i);
            entities.push(SceneEntity {
                metadata: vec![
                    KeyValuePair {
                        key: "limb".into(),
                        value: (i + 1).to_string(),
                    },
                    KeyValuePair {
                        key: "joints".into(),
                        value: kind.into(),
                    },
                ],
                lines: vec![LinePrimitive {
                    r#type: LinePrimitive::LINE_STRIP,
                    pose: identity(),
                    thickness: LIMB_THICKNESS,
                    scale_invariant: false,
                    points: vec![point(&b), point(&a)],
                    color: rgb(colour),
                    colors: Vec::new(),
                    indices: Vec::new(),
                }],
                ..entity(&format!("limb{}", i + 1), BASE_FRAME, true)
            });
        }
        Ok(Self {
            deletions: Vec::new(),
            entities,
        })
    }
}

/// Limb `i`'s joint centres in the base frame: `b_i` and `p + R ᴬa_i`.
fn joint_points(limbs: &LimbGeometry, i: usize) -> (Vec3, Vec3) {
    (
        limbs.base_points[i],
        limbs.pose.position + limbs.platform_offsets[i],
    )
}

/// An opaque colour from `0xRRGGBB`.
fn rgb(hex: u32) -> Color {
    let channel = |shift: u32| f64::from((hex >> shift) & 0xff) / 255.0;
    Color {
        r: channel(16),
        g: channel(8),
        b: channel(0),
        a: 1.0,
    }
}

fn identity() -> Pose {
    Pose {
        position: Vector3::default(),
        orientation: Quaternion {
            w: 1.0,
            ..Quaternion::default()
        },
    }
}

fn at(p: &Vec3) -> Pose {
    Pose {
        position: Vector3 {
            x: p.x,
            y: p.y,
            z: p.z,
        },
        ..identity()
    }
}

fn point(p: &Vec3) -> Point3 {
    Point3 {
        x: p.x,
        y: p.y,
        z: p.z,
    }
}

fn metadata(key: &str, value: f64) -> KeyValuePair {
    KeyValuePair {
        key: key.into(),
        value: value.to_string(),
    }
}

/// A disc normal to z through the joint square of `radius`, centred at
/// height `z` of its frame, wide enough to hold the joint spheres.
fn plate(radius: f64, z: f64, color: u32) -> CylinderPrimitive {
    let diameter = 2.0 * radius + JOINT_DIAMETER;
    CylinderPrimitive {
        pose: at(&Vec3::new(0.0, 0.0, z)),
        size: Vector3 {
            x: diameter,
            y: diameter,
            z: PLATE_THICKNESS,
        },
        bottom_scale: 1.0,
        top_scale: 1.0,
        color: rgb(color),
    }
}

fn joint(centre: &Vec3, color: u32) -> SpherePrimitive {
    SpherePrimitive {
        pose: at(centre),
        size: Vector3 {
            x: JOINT_DIAMETER,
            y: JOINT_DIAMETER,
            z: JOINT_DIAMETER,
        },
        color: rgb(color),
    }
}

/// Limb `number`'s label beside its base joint `b`, outwards.
fn label(b: &Vec3, number: usize, color: u32) -> TextPrimitive {
    let outwards = b.try_normalize(0.0).unwrap_or_else(Vec3::zeros);
    TextPrimitive {
        pose: at(&(b + outwards * LABEL_OFFSET)),
        billboard: true,
        font_size: LABEL_SIZE,
        scale_invariant: true,
        color: rgb(color),
        text: number.to_string(),
    }
}

/// The tool axis in the platform frame: from A along w (an arrow points
/// along its +x, turned onto +z by −90° about y), shaft and head together
/// the tool length, so the point is the tool tip.
fn tool_arrow(tool: &Tool) -> ArrowPrimitive {
    let half = core::f64::consts::FRAC_1_SQRT_2;
    let head = TOOL_HEAD_FRACTION * tool.length();
    ArrowPrimitive {
        pose: Pose {
            position: Vector3::default(),
            orientation: Quaternion {
                x: 0.0,
                y: -half,
                z: 0.0,
                w: half,
            },
        },
        shaft_length: tool.length() - head,
        shaft_diameter: TOOL_SHAFT_DIAMETER,
        head_length: head,
        head_diameter: TOOL_HEAD_DIAMETER,
        color: rgb(TOOL_COLOR),
    }
}
