use super::*;

fn default_box() -> ObjectGeometry {
    ObjectGeometry::upright_box(Vector3::new(0.45, 0.0, 0.125), [0.30, 0.40, 0.25], 0.0)
        .expect("box")
}

#[test]
fn palms_face_each_other_on_opposite_faces_below_the_top_edge() {
    let rules = GraspRules::default();
    let [left, right] = palm_poses(&default_box(), &rules);
    assert!((left.translation.vector.y - 0.21).abs() < 1e-12);
    assert!((right.translation.vector.y + 0.21).abs() < 1e-12);
    assert!((left.translation.vector.z - 0.238).abs() < 1e-12);
    let left_normal = left.rotation * Vector3::z();
    let right_normal = right.rotation * Vector3::z();
    assert!((left_normal + Vector3::y()).norm() < 1e-12);
    assert!((right_normal - Vector3::y()).norm() < 1e-12);
    let fingers = left.rotation * Vector3::x();
    assert!(fingers.x > 0.7 && fingers.z < -0.7);
}

#[test]
fn the_palms_of_a_30_degree_box_lie_on_its_faces_along_its_normals() {
    let rules = GraspRules::default();
    let yaw = 30f64.to_radians();
    let centre = Vector3::new(0.45, 0.02, 0.125);
    let geometry = ObjectGeometry::upright_box(centre, [0.30, 0.40, 0.25], yaw).expect("box");
    // The box's own y axis (its 0.40 m extent) is the one nearer the torso's y.
    let face_normal = Vector3::new(-yaw.sin(), yaw.cos(), 0.0);
    let [left, right] = palm_poses(&geometry, &rules);
    for (palm, outward) in [(left, face_normal), (right, -face_normal)] {
        let normal = palm.rotation * Vector3::z();
        assert!((normal + outward).norm() < 1e-9, "normal {normal:?}");
        // Centred on the face, a clearance outside it.
        let offset = palm.translation.vector - centre;
        assert!((offset.dot(&outward) - 0.21).abs() < 1e-9, "{offset:?}");
        let along = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
        assert!(offset.dot(&along).abs() < 1e-9, "{offset:?}");
        // Fingers along the face, tilted down.
        let fingers = palm.rotation * Vector3::x();
        assert!(fingers.dot(&outward).abs() < 1e-9 && fingers.z < -0.7);
    }
    // The arms reach palms on those faces, at whichever tilt each arm reached.
    let model = RobotModel::own().expect("own model loads");
    let grasp = analytic_grasp(&model, &geometry, &rules).expect("reachable");
    for (side, outward) in [(Side::Left, face_normal), (Side::Right, -face_normal)] {
        let reached = model
            .arm(side)
            .palm_pose(&crate::arm_q(side, &grasp.joints_rad));
        let chosen = grasp.palms_in_torso[side.index()];
        let position_error = (reached.translation.vector - chosen.translation.vector).norm();
        assert!(position_error < 1e-3, "{side:?}: {position_error} m");
        let normal = reached.rotation * Vector3::z();
        assert!(
            normal.angle(&-outward) < 0.01,
            "{side:?}: normal {normal:?}"
        );
        let offset = chosen.translation.vector - centre;
        assert!((offset.dot(&outward) - 0.21).abs() < 1e-9, "{offset:?}");
    }
}

/// Corners of the thumb links' collision boxes, hand open, in `side`'s palm frame, that
/// stand proud of the palm plane (toward the object).
fn proud_thumb_corners(model: &RobotModel, side: Side) -> Vec<Vector3<f64>> {
    let q = [0.0; DOF];
    let palm = model.arm(side).palm_pose(&crate::arm_q(side, &q));
    let poses = model.all_link_poses(&RobotModel::joint_map_26(&q));
    let mut corners = Vec::new();
    for link in &model.urdf().links {
        if !(link.name.starts_with(side.prefix()) && link.name.contains("thumb")) {
            continue;
        }
        let link_in_torso = poses[&link.name];
        for collision in &link.collision {
            let urdf_rs::Geometry::Box { size } = &collision.geometry else {
                continue;
            };
            let [x, y, z] = collision.origin.xyz.0;
            let [roll, pitch, yaw] = collision.origin.rpy.0;
            let origin = Isometry3::from_parts(
                Translation3::new(x, y, z),
                UnitQuaternion::from_euler_angles(roll, pitch, yaw),
            );
            for corner in 0..8 {
                let sign = |bit: usize| if corner & bit == 0 { -0.5 } else { 0.5 };
                let local =
                    nalgebra::Point3::new(sign(1) * size[0], sign(2) * size[1], sign(4) * size[2]);
                let in_palm = palm.inverse() * (link_in_torso * (origin * local));
                if in_palm.z > 0.002 {
                    corners.push(in_palm.coords);
                }
            }
        }
    }
    corners
}

#[test]
fn each_tilts_palm_height_puts_the_thumb_just_over_the_top_edge() {
    let model = RobotModel::own().expect("own model loads");
    let geometry = default_box();
    for side in Side::BOTH {
        let corners = proud_thumb_corners(&model, side);
        assert!(
            corners.len() >= 8,
            "{side:?}: {} thumb corners",
            corners.len()
        );
        for tilt in PalmTilt::THUMB_OVER_TOP {
            let palm =
                palm_poses_across(&geometry, &GraspRules::default(), 1, [tilt; 2])[side.index()];
            let lowest_m = corners
                .iter()
                .map(|c| (palm * nalgebra::Point3::from(*c)).z)
                .fold(f64::INFINITY, f64::min);
            let above_top_m = lowest_m - geometry.top_z_m;
            assert!(
                (above_top_m - PalmTilt::THUMB_MARGIN_M).abs() < 5e-4,
                "{side:?} fingers {:.0}° down: thumb {above_top_m:.4} m above the top edge",
                tilt.fingers_down_rad.to_degrees()
            );
        }
    }
}

#[test]
fn a_balls_palms_are_at_its_centre_height_and_its_fingers_curl() {
    let rules = GraspRules::default();
    let geometry = ObjectGeometry::ball(Vector3::new(0.45, 0.0, 0.15), 0.15).expect("ball");
    let [left, right] = palm_poses(&geometry, &rules);
    for palm in [left, right] {
        assert!((palm.translation.vector.z - 0.15).abs() < 1e-12);
        assert!((palm.translation.vector.y.abs() - 0.16).abs() < 1e-12);
    }
    let model = RobotModel::own().expect("own model loads");
    let goal = analytic_grasp(&model, &geometry, &rules)
        .expect("reachable")
        .joints_rad;
    for side in Side::BOTH {
        let fingers = &goal[side.hand()][..4];
        assert!(fingers.iter().all(|q| *q > 0.1), "{fingers:?}");
    }
}

#[test]
fn a_walls_palms_are_as_far_apart_as_the_wall_at_their_height() {
    let rules = GraspRules::default();
    let geometry = ObjectGeometry {
        centroid_in_torso: Vector3::new(0.45, 0.05, 0.13),
        support_z_m: 0.0,
        top_z_m: 0.26,
        yaw_rad: 0.0,
        half_extent_m: [0.16; 2],
        profile: Profile::RoundWalled {
            top_radius_m: 0.16,
            bottom_radius_m: 0.13,
        },
    };
    let [left, right] = palm_poses(&geometry, &rules);
    let z = 0.26 - rules.tilts[0].palm_below_top_m;
    let radius = 0.13 + 0.03 * z / 0.26;
    assert!((left.translation.vector.y - 0.05 - radius - 0.01).abs() < 1e-12);
    assert!((right.translation.vector.y - 0.05 + radius + 0.01).abs() < 1e-12);
    assert!((left.translation.vector.z - z).abs() < 1e-12);
}

#[test]
fn nan_geometry_or_rules_are_rejected() {
    let model = RobotModel::own().expect("own model loads");
    let mut geometry = default_box();
    geometry.centroid_in_torso.x = f64::NAN;
    assert!(matches!(
        analytic_grasp(&model, &geometry, &GraspRules::default()),
        Err(GraspError::Geometry(_))
    ));
    let mut geometry = default_box();
    geometry.half_extent_m[1] = 0.0;
    assert!(matches!(
        analytic_grasp(&model, &geometry, &GraspRules::default()),
        Err(GraspError::Geometry(_))
    ));
    let rules = GraspRules {
        clearance_m: f64::NAN,
        ..GraspRules::default()
    };
    assert!(matches!(
        analytic_grasp(&model, &default_box(), &rules),
        Err(GraspError::InvalidRule { .. })
    ));
}
