//! The scene: table, object, initial robot pose, physics and servo settings, loadable from TOML.
//!
//! Every section has defaults, so a file only names what it changes:
//!
//! ```toml
//! name = "bucket-left"
//! [object]
//! mass_kg = 1.2
//! position_m = [0.45, 0.05, 0.0]   # z is ignored while rest_on_table = true
//! [object.shape]
//! kind = "bucket"
//! top_radius_m = 0.16
//! bottom_radius_m = 0.13
//! height_m = 0.26
//! ```
//!
//! All poses are in the torso frame (`torso_link`: x forward, y left, z up). The `[camera]`
//! section sets the head camera ([`CameraConfig`]: intrinsics, mount, noise, colours, and a
//! calibration error, `calibration_error_xyz_m` / `calibration_error_rpy_rad`: the image is
//! rendered from a mount that is off while the published `camera_in_torso` stays calibrated).

use std::path::Path;

use serde::{Deserialize, Serialize};
use shm_schema::{check_positions, DOF};

use crate::camera::CameraConfig;
use crate::error::SimError;
use crate::mesh::MeshSpec;

/// Everything that defines one trial's world.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SceneConfig {
    /// Name for logs and the start-up line.
    pub name: String,
    /// The static table.
    pub table: TableSpec,
    /// The dynamic object to grasp.
    pub object: ObjectSpec,
    /// Robot joint positions (and servo targets) at the start, rad, 26-vector layout.
    pub initial_joint_positions: [f64; DOF],
    /// Physics rate and solver settings.
    pub physics: PhysicsConfig,
    /// Servo gains, limits, masses and frictions of the robot.
    pub robot: RobotConfig,
    /// The head RGB-D camera.
    pub camera: CameraConfig,
}

/// A static box whose top face is the support surface.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TableSpec {
    /// Height of the top face, torso frame, m.
    pub top_z_m: f64,
    /// Extent along x, y and the slab thickness along z, m.
    pub size_m: [f64; 3],
    /// Centre of the top face in x and y, torso frame, m.
    pub center_xy_m: [f64; 2],
    /// Coulomb friction coefficient of the table surface.
    pub friction: f64,
}

/// The object: shape, mass, surface and where it starts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObjectSpec {
    /// Geometry (and kind) of the object.
    pub shape: ObjectShape,
    /// Total mass, kg, spread over the parts by volume.
    pub mass_kg: f64,
    /// Coulomb friction coefficient of the object's surface.
    pub friction: f64,
    /// Position of the object's frame (centre of its bounding box), torso frame, m.
    pub position_m: [f64; 3],
    /// Orientation as roll, pitch, yaw (URDF convention: R = Rz(yaw)·Ry(pitch)·Rx(roll)), rad.
    pub rpy_rad: [f64; 3],
    /// When true, `position_m[2]` is replaced so that the object rests on the table top.
    pub rest_on_table: bool,
}

/// Geometry of the object, in its own frame (z up, origin at the centre of its bounding box).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ObjectShape {
    /// A solid box.
    Box {
        /// Extent along x, y, z, m.
        size_m: [f64; 3],
    },
    /// A solid ball.
    Ball {
        /// Radius, m.
        radius_m: f64,
    },
    /// A closed cylinder standing on its base (one convex collider).
    Barrel {
        /// Radius, m.
        radius_m: f64,
        /// Height, m.
        height_m: f64,
    },
    /// An open vessel: a disc bottom and a ring of convex wall segments, possibly flared.
    Bucket(VesselSpec),
    /// Like a bucket, typically wide and shallow.
    Basin(VesselSpec),
    /// A triangle mesh from an OBJ or STL file, made of convex pieces (see [`crate::mesh`]).
    Mesh(MeshSpec),
}

/// Dimensions of an open vessel (bucket or basin).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VesselSpec {
    /// Outer radius at the rim, m.
    pub top_radius_m: f64,
    /// Outer radius at the bottom, m.
    pub bottom_radius_m: f64,
    /// Total height, m.
    pub height_m: f64,
    /// Thickness of the wall and of the bottom, m.
    #[serde(default = "default_wall_thickness_m")]
    pub wall_thickness_m: f64,
    /// Number of convex segments the wall is made of.
    #[serde(default = "default_wall_segments")]
    pub wall_segments: u32,
}

fn default_wall_thickness_m() -> f64 {
    0.008
}

fn default_wall_segments() -> u32 {
    16
}

/// Physics rate and solver settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PhysicsConfig {
    /// Physics steps per second; the 20 ms control period must hold a whole number of them.
    pub rate_hz: f64,
    /// Rapier solver iterations (substeps) per physics step.
    pub solver_iterations: usize,
    /// Gravity along z for everything that is not robot, m/s².
    pub gravity_z_mps2: f64,
}

/// Servo, mass and surface settings of the robot model.
///
/// The arm servos are position controllers with the URDF effort limits as torque limits, so a
/// palm pushed against the object is really stopped by it and presses with a force that grows
/// with how far the command is inside the object (≈ 1.5 kN/m at the palm with the defaults, so
/// the executor's 1–3 cm squeeze gives 20–45 N). The finger servos have torque limits that give
/// about 10 N at a fingertip.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotConfig {
    /// Arm joint stiffness, shoulder pitch … wrist yaw, N·m/rad.
    pub arm_stiffness_nm_per_rad: [f64; 7],
    /// Arm joint damping, N·m·s/rad.
    pub arm_damping_nms_per_rad: [f64; 7],
    /// Reflected rotor inertia of the arm actuators, kg·m² (steadies the light wrist links).
    pub arm_armature_kg_m2: [f64; 7],
    /// Stiffness of the six actuated hand joints (and of the thumb's mimic phalanges), N·m/rad.
    pub finger_stiffness_nm_per_rad: f64,
    /// Damping of the actuated hand joints, N·m·s/rad.
    pub finger_damping_nms_per_rad: f64,
    /// Torque limit of the actuated hand joints, N·m (≈ 10 N at a fingertip 9 cm out).
    pub finger_max_torque_nm: f64,
    /// Stiffness of the distal (mimic) finger joints, N·m/rad.
    pub distal_stiffness_nm_per_rad: f64,
    /// Damping of the distal (mimic) finger joints, N·m·s/rad.
    pub distal_damping_nms_per_rad: f64,
    /// Torque limit of the distal (mimic) finger joints, N·m (≈ 10 N at a fingertip 5 cm out).
    pub distal_max_torque_nm: f64,
    /// Reflected inertia of the finger linkages, kg·m².
    pub finger_armature_kg_m2: f64,
    /// Mass of each hand's base (palm) body, kg. The vendor URDF says 3.02 kg, but the whole
    /// RH56DFTP weighs about 0.6 kg and the vendor's own inertia tensor fits a body of well under
    /// 1 kg, so 0.6 kg is the physical value (it only shapes the arm's dynamics: gravity on the
    /// robot is compensated).
    pub hand_base_mass_kg: f64,
    /// Friction coefficient of the palms, fingers and tactile pads (rubber skin).
    pub hand_friction: f64,
    /// Friction coefficient of the torso and arm links.
    pub arm_friction: f64,
}

/// Arms hanging at the sides: elbows bent 90° so the forearms point down (at all-zero the
/// H1-2's forearms point forward and the palms sit where the default box is), hands open.
pub const HANGING_POSE: [f64; DOF] = {
    let mut q = [0.0; DOF];
    q[3] = 1.57; // left elbow
    q[10] = 1.57; // right elbow
    q
};

impl Default for SceneConfig {
    fn default() -> Self {
        SceneConfig {
            name: "default-box".to_owned(),
            table: TableSpec::default(),
            object: ObjectSpec::default(),
            initial_joint_positions: HANGING_POSE,
            physics: PhysicsConfig::default(),
            robot: RobotConfig::default(),
            camera: CameraConfig::default(),
        }
    }
}

impl Default for TableSpec {
    /// A 0.6 × 1.2 m slab whose top is at the torso origin's height; its near edge is 0.2 m in
    /// front of the torso, clear of the hanging hands.
    fn default() -> Self {
        TableSpec {
            top_z_m: 0.0,
            size_m: [0.60, 1.20, 0.05],
            center_xy_m: [0.50, 0.0],
            friction: 0.5,
        }
    }
}

impl Default for ObjectSpec {
    /// A 2 kg box, 0.30 (x) × 0.40 (y, between the palms) × 0.25 (z) m, centred 0.45 m in front
    /// of the torso, resting on the table (centre at z = 0.125 m).
    fn default() -> Self {
        ObjectSpec {
            shape: ObjectShape::Box {
                size_m: [0.30, 0.40, 0.25],
            },
            mass_kg: 2.0,
            friction: 0.6,
            position_m: [0.45, 0.0, 0.125],
            rpy_rad: [0.0; 3],
            rest_on_table: true,
        }
    }
}

impl Default for ObjectShape {
    fn default() -> Self {
        ObjectShape::Box {
            size_m: [0.30, 0.40, 0.25],
        }
    }
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        PhysicsConfig {
            rate_hz: 1000.0,
            solver_iterations: 2,
            gravity_z_mps2: -9.81,
        }
    }
}

impl Default for RobotConfig {
    fn default() -> Self {
        RobotConfig {
            arm_stiffness_nm_per_rad: [600.0, 600.0, 400.0, 400.0, 100.0, 100.0, 100.0],
            arm_damping_nms_per_rad: [60.0, 60.0, 30.0, 30.0, 5.0, 5.0, 5.0],
            arm_armature_kg_m2: [0.03, 0.03, 0.02, 0.02, 0.005, 0.005, 0.005],
            finger_stiffness_nm_per_rad: 3.0,
            finger_damping_nms_per_rad: 0.05,
            finger_max_torque_nm: 0.9,
            distal_stiffness_nm_per_rad: 1.5,
            distal_damping_nms_per_rad: 0.02,
            distal_max_torque_nm: 0.5,
            finger_armature_kg_m2: 2e-4,
            hand_base_mass_kg: 0.6,
            hand_friction: 0.8,
            arm_friction: 0.4,
        }
    }
}

impl SceneConfig {
    /// A scene from TOML text, validated.
    pub fn from_toml_str(text: &str) -> Result<Self, SimError> {
        Self::parse(text, "<string>")
    }

    /// A scene from a TOML file, validated.
    pub fn from_toml_file(path: &Path) -> Result<Self, SimError> {
        let text = std::fs::read_to_string(path).map_err(|source| SimError::ReadScene {
            path: path.to_path_buf(),
            source,
        })?;
        let base_dir = path.parent().unwrap_or(Path::new("."));
        Self::parse_in(&text, &path.display().to_string(), base_dir)
    }

    /// A scene from a TOML file, validated; a mesh's relative path is taken relative to the
    /// file's folder (from a string, relative to the working directory).
    fn parse_in(text: &str, origin: &str, base_dir: &Path) -> Result<Self, SimError> {
        let mut scene: SceneConfig =
            toml::from_str(text).map_err(|source| SimError::ParseScene {
                origin: origin.to_owned(),
                source,
            })?;
        scene.object.shape.resolve_paths(base_dir);
        scene.validate()?;
        Ok(scene)
    }

    fn parse(text: &str, origin: &str) -> Result<Self, SimError> {
        Self::parse_in(text, origin, Path::new("."))
    }

    /// The scene as TOML (e.g. to write a template with `bdg-sim --print-scene`).
    pub fn to_toml_string(&self) -> String {
        // Serialising plain numbers, strings and arrays cannot fail.
        toml::to_string_pretty(self).unwrap_or_default()
    }

    /// Every value finite and in range.
    pub fn validate(&self) -> Result<(), SimError> {
        let t = &self.table;
        finite_all("table.top_z_m", &[t.top_z_m])?;
        positive_all("table.size_m", &t.size_m)?;
        finite_all("table.center_xy_m", &t.center_xy_m)?;
        non_negative("table.friction", t.friction)?;

        self.object.validate_as("object.")?;

        check_positions(
            "initial_joint_positions",
            &self.initial_joint_positions,
            0.0,
        )
        .map_err(|error| SimError::BadScene {
            field: format!("initial_joint_positions ({error})"),
            value: f64::NAN,
            reason: "must be finite and within the joint limits",
        })?;

        let p = &self.physics;
        if !(p.rate_hz.is_finite() && (100.0..=20_000.0).contains(&p.rate_hz)) {
            return Err(bad(
                "physics.rate_hz",
                p.rate_hz,
                "must be within 100..=20000 Hz",
            ));
        }
        if !(1..=64).contains(&p.solver_iterations) {
            return Err(bad(
                "physics.solver_iterations",
                p.solver_iterations as f64,
                "must be within 1..=64",
            ));
        }
        finite_all("physics.gravity_z_mps2", &[p.gravity_z_mps2])?;

        let r = &self.robot;
        positive_all(
            "robot.arm_stiffness_nm_per_rad",
            &r.arm_stiffness_nm_per_rad,
        )?;
        for (i, v) in r.arm_damping_nms_per_rad.iter().enumerate() {
            non_negative(&format!("robot.arm_damping_nms_per_rad[{i}]"), *v)?;
        }
        for (i, v) in r.arm_armature_kg_m2.iter().enumerate() {
            non_negative(&format!("robot.arm_armature_kg_m2[{i}]"), *v)?;
        }
        positive_all(
            "robot.finger_stiffness_nm_per_rad",
            &[r.finger_stiffness_nm_per_rad],
        )?;
        positive_all(
            "robot.distal_stiffness_nm_per_rad",
            &[r.distal_stiffness_nm_per_rad],
        )?;
        positive_all("robot.finger_max_torque_nm", &[r.finger_max_torque_nm])?;
        positive_all("robot.distal_max_torque_nm", &[r.distal_max_torque_nm])?;
        positive_all("robot.hand_base_mass_kg", &[r.hand_base_mass_kg])?;
        non_negative(
            "robot.finger_damping_nms_per_rad",
            r.finger_damping_nms_per_rad,
        )?;
        non_negative(
            "robot.distal_damping_nms_per_rad",
            r.distal_damping_nms_per_rad,
        )?;
        non_negative("robot.finger_armature_kg_m2", r.finger_armature_kg_m2)?;
        non_negative("robot.hand_friction", r.hand_friction)?;
        non_negative("robot.arm_friction", r.arm_friction)?;
        self.camera.validate()?;
        Ok(())
    }
}

impl ObjectSpec {
    /// Every value finite and in range (a mesh's file loads), each error naming its field as
    /// `prefix` + the field's name (`object.mass_kg` in a scene, `mass_kg` in a catalogue).
    pub fn validate_as(&self, prefix: &str) -> Result<(), SimError> {
        positive_all(&format!("{prefix}mass_kg"), &[self.mass_kg])?;
        non_negative(&format!("{prefix}friction"), self.friction)?;
        finite_all(&format!("{prefix}position_m"), &self.position_m)?;
        finite_all(&format!("{prefix}rpy_rad"), &self.rpy_rad)?;
        self.shape.validate_as(&format!("{prefix}shape"))
    }
}

impl ObjectShape {
    /// Every dimension finite and positive; `field` is the shape's dotted path.
    pub fn validate_as(&self, field: &str) -> Result<(), SimError> {
        let name = |part: &str| format!("{field}.{part}");
        match self {
            ObjectShape::Box { size_m } => positive_all(&name("size_m"), size_m),
            ObjectShape::Ball { radius_m } => positive_all(&name("radius_m"), &[*radius_m]),
            ObjectShape::Barrel { radius_m, height_m } => {
                positive_all(&name("radius_m"), &[*radius_m])?;
                positive_all(&name("height_m"), &[*height_m])
            }
            ObjectShape::Bucket(v) | ObjectShape::Basin(v) => v.validate(field),
            ObjectShape::Mesh(mesh) => mesh.validate(field),
        }
    }

    /// A mesh's relative path taken relative to `base_dir` (the folder of the file naming it).
    pub fn resolve_paths(&mut self, base_dir: &Path) {
        if let ObjectShape::Mesh(mesh) = self {
            mesh.resolve_path(base_dir);
        }
    }

    /// Extent of the bounding box in the object's frame (x, y, z), m; `None` for a mesh, whose
    /// extent is known once its file is loaded ([`crate::SimWorld::object_extent_m`]).
    pub fn extent_m(&self) -> Option<[f64; 3]> {
        Some(match self {
            ObjectShape::Mesh(_) => return None,
            ObjectShape::Box { size_m } => *size_m,
            ObjectShape::Ball { radius_m } => [2.0 * radius_m; 3],
            ObjectShape::Barrel { radius_m, height_m } => {
                [2.0 * radius_m, 2.0 * radius_m, *height_m]
            }
            ObjectShape::Bucket(v) | ObjectShape::Basin(v) => {
                let d = 2.0 * v.top_radius_m.max(v.bottom_radius_m);
                [d, d, v.height_m]
            }
        })
    }

    /// Outer radii at the top and at the bottom of a round object (`ObjectTruth`'s
    /// `object_top_radius_m`, `object_bottom_radius_m`), m; `[0, 0]` for a box or a mesh.
    pub fn top_bottom_radii_m(&self) -> [f64; 2] {
        match self {
            ObjectShape::Box { .. } | ObjectShape::Mesh(_) => [0.0, 0.0],
            ObjectShape::Ball { radius_m } | ObjectShape::Barrel { radius_m, .. } => {
                [*radius_m, *radius_m]
            }
            ObjectShape::Bucket(v) | ObjectShape::Basin(v) => [v.top_radius_m, v.bottom_radius_m],
        }
    }

    /// The kind as `ObjectTruth::object_kind`: 1 box, 2 ball, 3 bucket, 4 basin, 5 barrel,
    /// 6 mesh.
    pub fn wire_kind(&self) -> u32 {
        match self {
            ObjectShape::Mesh(_) => 6,
            ObjectShape::Box { .. } => 1,
            ObjectShape::Ball { .. } => 2,
            ObjectShape::Bucket(_) => 3,
            ObjectShape::Basin(_) => 4,
            ObjectShape::Barrel { .. } => 5,
        }
    }
}

impl VesselSpec {
    fn validate(&self, field: &str) -> Result<(), SimError> {
        let name = |part: &str| format!("{field}.{part}");
        positive_all(&name("top_radius_m"), &[self.top_radius_m])?;
        positive_all(&name("bottom_radius_m"), &[self.bottom_radius_m])?;
        positive_all(&name("height_m"), &[self.height_m])?;
        positive_all(&name("wall_thickness_m"), &[self.wall_thickness_m])?;
        let thinnest = self.top_radius_m.min(self.bottom_radius_m);
        if self.wall_thickness_m * 2.0 >= thinnest || self.wall_thickness_m >= self.height_m {
            return Err(bad(
                &name("wall_thickness_m"),
                self.wall_thickness_m,
                "must be less than half the smaller radius and less than the height",
            ));
        }
        if !(3..=128).contains(&self.wall_segments) {
            return Err(bad(
                &name("wall_segments"),
                f64::from(self.wall_segments),
                "must be within 3..=128",
            ));
        }
        Ok(())
    }
}

pub(crate) fn bad(field: &str, value: f64, reason: &'static str) -> SimError {
    SimError::BadScene {
        field: field.to_owned(),
        value,
        reason,
    }
}

pub(crate) fn finite_all(field: &str, values: &[f64]) -> Result<(), SimError> {
    match values.iter().find(|v| !v.is_finite()) {
        Some(v) => Err(bad(field, *v, "must be finite")),
        None => Ok(()),
    }
}

pub(crate) fn positive_all(field: &str, values: &[f64]) -> Result<(), SimError> {
    match values.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
        Some(v) => Err(bad(field, *v, "must be finite and positive")),
        None => Ok(()),
    }
}

pub(crate) fn non_negative(field: &str, value: f64) -> Result<(), SimError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(bad(field, value, "must be finite and not negative"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_scene_round_trips_through_toml() {
        let scene = SceneConfig::default();
        scene.validate().expect("default scene is valid");
        let text = scene.to_toml_string();
        let back = SceneConfig::from_toml_str(&text).expect("round trip parses");
        assert_eq!(back, scene);
    }

    #[test]
    fn a_partial_file_keeps_the_other_defaults() {
        let scene = SceneConfig::from_toml_str(
            r#"
            name = "bucket"
            [object]
            mass_kg = 1.2
            [object.shape]
            kind = "bucket"
            top_radius_m = 0.16
            bottom_radius_m = 0.13
            height_m = 0.26
            "#,
        )
        .expect("parses");
        assert_eq!(scene.name, "bucket");
        assert_eq!(scene.object.mass_kg, 1.2);
        assert_eq!(scene.table, TableSpec::default());
        match scene.object.shape {
            ObjectShape::Bucket(v) => {
                assert_eq!(v.wall_segments, 16);
                assert_eq!(v.height_m, 0.26);
            }
            other => panic!("expected a bucket, got {other:?}"),
        }
    }

    #[test]
    fn the_shipped_scene_files_load() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
        let mut loaded = 0;
        for entry in std::fs::read_dir(&dir).expect("scenes/ exists") {
            let path = entry.expect("entry").path();
            if path.extension().is_some_and(|e| e == "toml") {
                SceneConfig::from_toml_file(&path)
                    .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                loaded += 1;
            }
        }
        assert!(loaded >= 2, "{loaded} scene files");
    }

    #[test]
    fn bad_values_are_named_in_the_error() {
        let error = SceneConfig::from_toml_str("[object]\nmass_kg = -1.0\n").unwrap_err();
        assert!(error.to_string().contains("object.mass_kg = -1"), "{error}");
        let error = SceneConfig::from_toml_str("[tabel]\ntop_z_m = 0.1\n").unwrap_err();
        assert!(error.to_string().contains("tabel"), "{error}");
        let mut scene = SceneConfig::default();
        scene.initial_joint_positions[3] = 9.0;
        let error = scene.validate().unwrap_err();
        assert!(error.to_string().contains("left_elbow_joint"), "{error}");
    }
}
