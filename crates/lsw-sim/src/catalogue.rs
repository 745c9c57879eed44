//! The catalogue: link materials ("robots"), obstacle objects, and the factors for
//! where and from which angle an obstacle approaches.
//!
//! The amplitude of an obstacle's standing-wave term is
//!
//! ```text
//! a = contact_ripple * leakage(material) * reflectivity(object) * size_factor(object)
//!       * angle_factor(angle) * position_factor(position)
//! ```
//!
//! All factors are 1 for the reference: the 4.5 cm wooden rod approaching the Jaco's
//! carbon-fibre link perpendicular to the piezo plane (0 deg) over the receiver.
//!
//! Where the paper gives a detection range `D` (lsw-physics.md), the factor was set
//! through the model's decay law so that the same CUSUM threshold on the ripple
//! amplitude is reached at `D`: with `decay(d) = (d0 / (d0 + d))^2`, `d0` = 2 cm and the
//! reference range 18.3 cm, `factor = ((d0 + D) / (d0 + 18.3 cm))^2`. Where the paper
//! gives no number (the other angles, positions and materials) a plausible range was
//! chosen and converted the same way; docs/simulator.md lists every value.

use serde::{Deserialize, Serialize};

use crate::error::{Result, SimError};

/// A link material ("robot") the piezo pair is glued to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Material {
    /// Identifier (kebab-case), as used in datasets and on the command line.
    pub name: &'static str,
    /// The paper's number in the material sweep (1-17); 0 for the robot arm itself.
    pub paper_number: u8,
    /// Leakage efficiency relative to carbon fibre: how much of the surface wave
    /// couples into the air (and how strongly an echo couples back).
    pub leakage: f64,
    /// Received carrier level relative to the reference link.
    pub carrier_gain: f64,
    /// `true` for the robot arm (modal response, pose dependence, motor noise);
    /// `false` for the bench "dummy robots" of the material sweep.
    pub is_robot: bool,
}

/// The reference link, the Jaco's carbon-fibre forearm.
pub const CARBON_FIBRE: &str = "carbon-fibre";
/// The aluminium test pipe of the paper's first experiments.
pub const ALUMINIUM_PIPE: &str = "aluminium-pipe";

const fn mat(
    name: &'static str,
    paper_number: u8,
    leakage: f64,
    carrier_gain: f64,
    is_robot: bool,
) -> Material {
    Material {
        name,
        paper_number,
        leakage,
        carrier_gain,
        is_robot,
    }
}

/// The robot arm's link and the 17 dummy "robots" of the paper's material sweep, in
/// the paper's numbering. Materials 4 (floppy thin foil), 7 (stick) and 12 (wooden
/// plate) leak nothing: the paper could not detect an approach on them.
pub const MATERIALS: [Material; 18] = [
    mat(CARBON_FIBRE, 0, 1.0, 1.0, true),
    mat(ALUMINIUM_PIPE, 1, 0.442, 1.6, false),
    mat("pvc-pipe", 2, 0.175, 0.5, false),
    mat("brass-pipe", 3, 0.786, 1.4, false),
    mat("floppy-thin-foil", 4, 0.0, 0.6, false),
    mat("galvanised-steel-pipe", 5, 0.621, 1.3, false),
    mat("aluminium-square-tube", 6, 1.122, 1.5, false),
    mat("stick", 7, 0.0, 0.5, false),
    mat("aluminium-u-channel", 8, 1.398, 1.5, false),
    mat("copper-pipe", 9, 0.701, 1.4, false),
    mat("wooden-pipe", 10, 0.294, 0.4, false),
    mat("galvanised-steel-sheet", 11, 1.769, 1.3, false),
    mat("wooden-plate", 12, 0.0, 0.6, false),
    mat("thin-aluminium-plate", 13, 3.748, 1.7, false),
    mat("aluminium-angle-profile", 14, 1.229, 1.5, false),
    mat("acrylic-tube", 15, 0.349, 0.6, false),
    mat("steel-box-section", 16, 0.876, 1.2, false),
    mat("thick-aluminium-plate", 17, 2.184, 1.6, false),
];

/// All link materials (the arm's and the 17 dummies).
pub fn materials() -> &'static [Material] {
    &MATERIALS
}

/// Looks a material up by name.
///
/// # Errors
/// [`SimError::UnknownMaterial`] listing the valid names.
pub fn material(name: &str) -> Result<&'static Material> {
    MATERIALS
        .iter()
        .find(|m| m.name == name)
        .ok_or_else(|| SimError::UnknownMaterial {
            name: name.to_string(),
            valid: MATERIALS
                .iter()
                .map(|m| m.name)
                .collect::<Vec<_>>()
                .join(", "),
        })
}

/// An obstacle: its reflectivity, size and behaviour at contact.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Object {
    /// Identifier (kebab-case).
    pub name: &'static str,
    /// Acoustic reflectivity at the carrier (1 = rigid, 0 = fully absorbing).
    pub reflectivity: f64,
    /// Characteristic cross-section facing the link, m.
    pub size_m: f64,
    /// Relative drop of the carrier while touching the link.
    pub contact_damping: f64,
    /// Hardness (0-1), scales the impact click.
    pub hardness: f64,
    /// Part of the paper's 24 field-study objects.
    pub field_study: bool,
}

/// The motorised wooden rod (4.5 cm) of the micro-benchmarks: the reference reflector.
pub const WOODEN_ROD: &str = "wooden-rod";
/// The cardboard box on a string of the moving-arm, static-object study.
pub const CARDBOARD_BOX: &str = "cardboard-box";
/// The human hand.
pub const HUMAN_HAND: &str = "human-hand";

const fn obj(
    name: &'static str,
    reflectivity: f64,
    size_m: f64,
    contact_damping: f64,
    hardness: f64,
) -> Object {
    Object {
        name,
        reflectivity,
        size_m,
        contact_damping,
        hardness,
        field_study: true,
    }
}

/// The rod and the paper's 24 field-study objects.
pub const OBJECTS: [Object; 25] = [
    Object {
        name: WOODEN_ROD,
        reflectivity: 1.0,
        size_m: 0.045,
        contact_damping: 0.35,
        hardness: 0.7,
        field_study: false,
    },
    obj("book-end", 0.9, 0.15, 0.30, 0.8),
    obj("keyboard-box", 0.6, 0.45, 0.25, 0.4),
    obj("transformer", 0.95, 0.10, 0.30, 1.0),
    obj("notebook", 0.6, 0.25, 0.30, 0.5),
    obj("pvc-pipe", 0.8, 0.05, 0.30, 0.7),
    obj("steel-pipe", 0.95, 0.04, 0.30, 1.0),
    obj("plastic-box", 0.75, 0.30, 0.25, 0.6),
    obj("sound-absorber", 0.25, 0.30, 0.45, 0.2),
    obj("aluminium-box", 0.95, 0.25, 0.30, 0.9),
    obj("acid-battery", 0.9, 0.18, 0.35, 0.8),
    obj("stick", 0.7, 0.02, 0.25, 0.6),
    obj(HUMAN_HAND, 0.55, 0.09, 0.50, 0.3),
    obj("cellphone", 0.85, 0.07, 0.30, 0.8),
    obj(CARDBOARD_BOX, 0.5, 0.35, 0.30, 0.3),
    obj("paper-towels", 0.3, 0.20, 0.45, 0.2),
    obj("rope-bundle", 0.35, 0.15, 0.40, 0.3),
    obj("painted-pipe", 0.85, 0.05, 0.30, 0.9),
    obj("foil-duct", 0.7, 0.15, 0.30, 0.4),
    obj("aluminium-pipe", 0.9, 0.05, 0.30, 0.9),
    obj("aluminium-plate", 1.0, 0.30, 0.30, 1.0),
    obj("headphones", 0.5, 0.18, 0.40, 0.5),
    obj("box-with-contents", 0.7, 0.35, 0.35, 0.6),
    obj("ventilation-duct", 0.8, 0.20, 0.30, 0.6),
    obj("wooden-statue", 0.7, 0.15, 0.30, 0.7),
];

/// All objects (the rod first, then the 24 of the field study).
pub fn objects() -> &'static [Object] {
    &OBJECTS
}

/// The 24 field-study objects, in the paper's order.
pub fn field_objects() -> impl Iterator<Item = &'static Object> {
    OBJECTS.iter().filter(|o| o.field_study)
}

/// Looks an object up by name.
///
/// # Errors
/// [`SimError::UnknownObject`] listing the valid names.
pub fn object(name: &str) -> Result<&'static Object> {
    OBJECTS
        .iter()
        .find(|o| o.name == name)
        .ok_or_else(|| SimError::UnknownObject {
            name: name.to_string(),
            valid: OBJECTS
                .iter()
                .map(|o| o.name)
                .collect::<Vec<_>>()
                .join(", "),
        })
}

impl Object {
    /// Amplitude factor of the object's cross-section, 1 for the 4.5 cm rod:
    /// `s / (s + 3 cm)` normalised (a reflector much larger than the leaky aura's
    /// footprint saturates).
    pub fn size_factor(&self) -> f64 {
        let s = self.size_m.max(0.0);
        let r = WOODEN_ROD_SIZE_M;
        (s / (s + SIZE_SATURATION_M)) / (r / (r + SIZE_SATURATION_M))
    }

    /// `reflectivity * size_factor`.
    pub fn echo_factor(&self) -> f64 {
        self.reflectivity * self.size_factor()
    }
}

const WOODEN_ROD_SIZE_M: f64 = 0.045;
const SIZE_SATURATION_M: f64 = 0.03;

/// Amplitude factor versus approach angle (deg, 0 = perpendicular to the piezo plane on
/// the piezos' side), at the paper's six angles; linear in between, periodic.
/// Paper: 18.3 cm at 0 deg, 10.9 cm at 120 deg (the shortest).
pub const ANGLE_FACTORS: [(f64, f64); 6] = [
    (0.0, 1.0),
    (60.0, 0.718),
    (120.0, 0.404),
    (180.0, 0.503),
    (240.0, 0.476),
    (300.0, 0.701),
];

/// Amplitude factor versus position along the link (m from the receiver towards the
/// transmitter; the piezos are 20 cm apart); linear in between, clamped outside.
/// Paper: 18.3 cm over the receiver, 12.9 cm at the transmitter end (the shortest).
pub const POSITION_FACTORS: [(f64, f64); 7] = [
    (-0.10, 0.80),
    (0.0, 1.0),
    (0.05, 1.0),
    (0.10, 1.0),
    (0.15, 0.80),
    (0.20, 0.539),
    (0.30, 0.45),
];

/// The angle factor at `angle_deg` (any real angle; wrapped to [0, 360)).
pub fn angle_factor(angle_deg: f64) -> f64 {
    let a = angle_deg.rem_euclid(360.0);
    let n = ANGLE_FACTORS.len();
    for i in 0..n {
        let (a0, f0) = ANGLE_FACTORS[i];
        let (a1, f1) = if i + 1 < n {
            ANGLE_FACTORS[i + 1]
        } else {
            (360.0, ANGLE_FACTORS[0].1)
        };
        if a >= a0 && a <= a1 {
            let t = (a - a0) / (a1 - a0);
            return f0 + t * (f1 - f0);
        }
    }
    ANGLE_FACTORS[0].1
}

/// The position factor at `position_m` (m from the receiver), clamped to the table.
pub fn position_factor(position_m: f64) -> f64 {
    let t = &POSITION_FACTORS;
    if position_m <= t[0].0 {
        return t[0].1;
    }
    for w in t.windows(2) {
        let ((x0, f0), (x1, f1)) = (w[0], w[1]);
        if position_m <= x1 {
            return f0 + (position_m - x0) / (x1 - x0) * (f1 - f0);
        }
    }
    t[t.len() - 1].1
}
