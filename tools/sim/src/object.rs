//! The table and the object: compound convex shapes with a mass spread by volume.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rapier3d::math::{Pose, Rotation, Vector};
use rapier3d::prelude::{
    ColliderBuilder, ColliderHandle, Group, InteractionGroups, InteractionTestMode, PhysicsWorld,
    RigidBodyBuilder, RigidBodyHandle, SharedShape,
};

use crate::convert::{from_pose, to_pose};
use crate::error::SimError;
use crate::mesh::LoadedMesh;
use crate::robot::{ColliderRole, OBJECT_GROUP, ROBOT_GROUP, TABLE_GROUP};
use crate::scene::{ObjectShape, ObjectSpec, TableSpec, VesselSpec};

/// Gap left under an object placed on the table, so it starts just free of it, m.
const REST_GAP_M: f64 = 1e-4;

/// The object in the physics world.
#[derive(Clone, Debug)]
pub(crate) struct ObjectBody {
    /// Its rigid body; the body frame is the object frame (centre of its bounding box).
    pub body: RigidBodyHandle,
    /// Pose at the start of the trial, torso frame.
    pub initial_pose: Isometry3<f64>,
    /// Extent of its bounding box in its own frame, m.
    pub extent_m: [f64; 3],
    /// Its surface as triangles, object frame, m: a mesh's own triangles, or those of the
    /// collision parts of the other shapes.
    pub surface: Vec<[Vector3<f64>; 3]>,
}

/// Convex collision parts, each with its pose in the object frame.
type Parts = Vec<(SharedShape, Pose)>;

/// The parts of a shape, each with its pose in the object frame, and the mesh when the shape
/// is one.
fn parts(shape: &ObjectShape) -> Result<(Parts, Option<LoadedMesh>), SimError> {
    let f = |v: f64| v as f32;
    Ok((
        match shape {
            ObjectShape::Box { size_m } => vec![(
                SharedShape::cuboid(f(size_m[0] / 2.0), f(size_m[1] / 2.0), f(size_m[2] / 2.0)),
                Pose::IDENTITY,
            )],
            ObjectShape::Ball { radius_m } => {
                vec![(SharedShape::ball(f(*radius_m)), Pose::IDENTITY)]
            }
            ObjectShape::Barrel { radius_m, height_m } => vec![(
                SharedShape::cylinder(f(height_m / 2.0), f(*radius_m)),
                z_up_cylinder(0.0),
            )],
            ObjectShape::Bucket(vessel) | ObjectShape::Basin(vessel) => vessel_parts(vessel)?,
            ObjectShape::Mesh(spec) => {
                let field = "object.shape";
                let mesh = spec.load(field)?;
                let parts = mesh.parts(spec.pieces, field, &spec.path)?;
                return Ok((parts, Some(mesh)));
            }
        },
        None,
    ))
}

/// The surface triangles of convex parts (a ball and a cylinder faceted finely enough that
/// points on them lie within 0.3 mm of the true surface at these sizes), object frame.
fn part_triangles(parts: &[(SharedShape, Pose)]) -> Vec<[Vector3<f64>; 3]> {
    let mut triangles = Vec::new();
    for (shape, pose) in parts {
        let (vertices, indices) = if let Some(cuboid) = shape.as_cuboid() {
            cuboid.to_trimesh()
        } else if let Some(ball) = shape.as_ball() {
            ball.to_trimesh(64, 32)
        } else if let Some(cylinder) = shape.as_cylinder() {
            cylinder.to_trimesh(64)
        } else if let Some(hull) = shape.as_convex_polyhedron() {
            hull.to_trimesh()
        } else {
            continue;
        };
        let pose = from_pose(pose);
        let corner = |i: u32| {
            let v = vertices[i as usize];
            pose * nalgebra::Point3::new(f64::from(v.x), f64::from(v.y), f64::from(v.z))
        };
        for t in indices {
            triangles.push(t.map(|i| corner(i).coords));
        }
    }
    triangles
}

/// Extent of the parts' bounding box in the object frame, m.
fn parts_extent_m(parts: &[(SharedShape, Pose)]) -> [f64; 3] {
    let (mut low, mut high) = (
        Vector::splat(f32::INFINITY),
        Vector::splat(f32::NEG_INFINITY),
    );
    for (shape, pose) in parts {
        let aabb = shape.compute_aabb(pose);
        low = low.min(aabb.mins);
        high = high.max(aabb.maxs);
    }
    let extent = high - low;
    [extent.x, extent.y, extent.z].map(f64::from)
}

/// Parry's cylinders stand along y; the object's axis is z.
fn z_up_cylinder(z: f32) -> Pose {
    Pose::from_parts(
        Vector::new(0.0, 0.0, z),
        Rotation::from_rotation_x(std::f32::consts::FRAC_PI_2),
    )
}

/// A bottom disc and a ring of convex wall segments (annular sectors, flared when the radii
/// differ).
fn vessel_parts(v: &VesselSpec) -> Result<Vec<(SharedShape, Pose)>, SimError> {
    let (h, t) = (v.height_m, v.wall_thickness_m);
    let mut parts = vec![(
        SharedShape::cylinder((t / 2.0) as f32, v.bottom_radius_m as f32),
        z_up_cylinder((-h / 2.0 + t / 2.0) as f32),
    )];
    let n = v.wall_segments as usize;
    for k in 0..n {
        let a0 = std::f64::consts::TAU * k as f64 / n as f64;
        let a1 = std::f64::consts::TAU * (k + 1) as f64 / n as f64;
        let mut points = Vec::with_capacity(8);
        for (z, outer) in [(-h / 2.0, v.bottom_radius_m), (h / 2.0, v.top_radius_m)] {
            for radius in [outer, outer - t] {
                for a in [a0, a1] {
                    points.push(Vector::new(
                        (radius * a.cos()) as f32,
                        (radius * a.sin()) as f32,
                        z as f32,
                    ));
                }
            }
        }
        let segment = SharedShape::convex_hull(&points).ok_or_else(|| SimError::BadScene {
            field: "object.shape".to_owned(),
            value: k as f64,
            reason: "wall segment is degenerate",
        })?;
        parts.push((segment, Pose::IDENTITY));
    }
    Ok(parts)
}

/// Rotation from roll, pitch, yaw (URDF convention).
fn rpy(rpy_rad: &[f64; 3]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(rpy_rad[0], rpy_rad[1], rpy_rad[2])
}

impl ObjectBody {
    /// Builds the object into `world`, resting on `table` if the spec asks for it.
    pub fn build(
        world: &mut PhysicsWorld,
        spec: &ObjectSpec,
        table: &TableSpec,
        roles: &mut Vec<ColliderRole>,
    ) -> Result<ObjectBody, SimError> {
        let (parts, mesh) = parts(&spec.shape)?;
        // The analytic shapes' own figures (the bounding box of a faceted wall is a little
        // smaller); a mesh's from its vertices.
        let extent_m = match (&mesh, spec.shape.extent_m()) {
            (Some(mesh), _) => mesh.extent_m,
            (None, Some(extent)) => extent,
            (None, None) => parts_extent_m(&parts),
        };
        let surface = match &mesh {
            Some(mesh) => mesh.triangle_corners(),
            None => part_triangles(&parts),
        };
        let rotation = rpy(&spec.rpy_rad);
        let mut position = spec.position_m;
        if spec.rest_on_table {
            let oriented = to_pose(&Isometry3::from_parts(Translation3::identity(), rotation));
            let lowest = parts
                .iter()
                .map(|(shape, pose)| shape.compute_aabb(&(oriented * *pose)).mins.z)
                .fold(f32::INFINITY, f32::min);
            position[2] = table.top_z_m - f64::from(lowest) + REST_GAP_M;
        }
        let pose = Isometry3::from_parts(
            Translation3::new(position[0], position[1], position[2]),
            rotation,
        );
        let body = world.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(to_pose(&pose))
                .can_sleep(false),
        );
        let volumes: Vec<f32> = parts
            .iter()
            .map(|(shape, _)| shape.mass_properties(1.0).mass())
            .collect();
        let total: f32 = volumes.iter().sum();
        let groups = InteractionGroups::new(OBJECT_GROUP, Group::ALL, InteractionTestMode::And);
        for ((shape, part_pose), volume) in parts.into_iter().zip(volumes) {
            roles.push(ColliderRole::Object);
            let collider = ColliderBuilder::new(shape)
                .position(part_pose)
                .mass(spec.mass_kg as f32 * volume / total)
                .friction(spec.friction as f32)
                .restitution(0.0)
                .collision_groups(groups)
                .user_data((roles.len() - 1) as u128);
            world.insert_collider(collider, Some(body));
        }
        Ok(ObjectBody {
            body,
            initial_pose: pose,
            extent_m,
            surface,
        })
    }
}

/// Builds the table (a fixed box whose top face is at `table.top_z_m`).
pub(crate) fn build_table(
    world: &mut PhysicsWorld,
    table: &TableSpec,
    roles: &mut Vec<ColliderRole>,
) -> ColliderHandle {
    let [sx, sy, sz] = table.size_m;
    roles.push(ColliderRole::Table);
    let groups = InteractionGroups::new(
        TABLE_GROUP,
        ROBOT_GROUP | OBJECT_GROUP,
        InteractionTestMode::And,
    );
    let centre = Isometry3::translation(
        table.center_xy_m[0],
        table.center_xy_m[1],
        table.top_z_m - sz / 2.0,
    );
    world.insert_collider(
        ColliderBuilder::cuboid((sx / 2.0) as f32, (sy / 2.0) as f32, (sz / 2.0) as f32)
            .position(to_pose(&centre))
            .friction(table.friction as f32)
            .collision_groups(groups)
            .user_data((roles.len() - 1) as u128),
        None,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vessel() -> VesselSpec {
        VesselSpec {
            top_radius_m: 0.16,
            bottom_radius_m: 0.13,
            height_m: 0.26,
            wall_thickness_m: 0.008,
            wall_segments: 12,
        }
    }

    #[test]
    fn a_bucket_is_a_bottom_and_a_ring_of_wall_segments() {
        let (parts, _) = parts(&ObjectShape::Bucket(vessel())).expect("builds");
        assert_eq!(parts.len(), 13);
        // The rim is as wide as asked.
        let widest = parts
            .iter()
            .map(|(s, p)| s.compute_aabb(p).maxs.x)
            .fold(0.0f32, f32::max);
        assert!((widest - 0.16).abs() < 1e-3, "{widest}");
    }

    #[test]
    fn masses_add_up_and_objects_rest_on_the_table() {
        for shape in [
            ObjectShape::Box {
                size_m: [0.3, 0.4, 0.25],
            },
            ObjectShape::Ball { radius_m: 0.12 },
            ObjectShape::Barrel {
                radius_m: 0.15,
                height_m: 0.4,
            },
            ObjectShape::Basin(VesselSpec {
                top_radius_m: 0.22,
                bottom_radius_m: 0.16,
                height_m: 0.12,
                wall_thickness_m: 0.006,
                wall_segments: 20,
            }),
        ] {
            let mut world = PhysicsWorld::new();
            let mut roles = Vec::new();
            let spec = ObjectSpec {
                shape: shape.clone(),
                mass_kg: 1.5,
                ..ObjectSpec::default()
            };
            let table = TableSpec::default();
            let object = ObjectBody::build(&mut world, &spec, &table, &mut roles).expect("builds");
            let mass = world.bodies[object.body].mass();
            assert!((mass - 1.5).abs() < 1e-3, "{shape:?}: {mass}");
            let lowest = world.bodies[object.body]
                .colliders()
                .iter()
                .map(|h| world.colliders[*h].compute_aabb().mins.z)
                .fold(f32::INFINITY, f32::min);
            assert!(
                (f64::from(lowest) - table.top_z_m).abs() < 1e-3,
                "{shape:?}: {lowest}"
            );
        }
    }
}
