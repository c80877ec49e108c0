//! The hands' collision geometry the table clearance is measured on: the corners of every
//! collision box below each hand's base link (its palm and fingers), found once per model.

use std::collections::HashMap;

use bdg_model::{hand_base_link, RobotModel};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};
use shm_schema::Side;

/// A collision-box corner of a hand link, in that link's frame.
#[derive(Debug, Clone)]
pub(super) struct HandCorner {
    /// The link it is fixed to.
    pub link: String,
    /// The corner in that link's frame, m.
    pub corner_in_link: Point3<f64>,
}

/// The corners of every collision box of the links below `side`'s hand base (its palm and
/// fingers), in their own link frames. A mesh-only URDF gives none (the hand clearance is then
/// that of the palm origin).
pub(super) fn hand_corners(model: &RobotModel, side: Side) -> Vec<HandCorner> {
    let urdf = model.urdf();
    let parent: HashMap<&str, &str> = urdf
        .joints
        .iter()
        .map(|j| (j.child.link.as_str(), j.parent.link.as_str()))
        .collect();
    let base = hand_base_link(side);
    let mut corners = Vec::new();
    for link in urdf
        .links
        .iter()
        .filter(|link| descends_from(&parent, &link.name, base))
    {
        for collision in &link.collision {
            let urdf_rs::Geometry::Box { size } = &collision.geometry else {
                continue;
            };
            let [x, y, z] = collision.origin.xyz.0;
            let [roll, pitch, yaw] = collision.origin.rpy.0;
            let box_in_link = Isometry3::from_parts(
                Translation3::new(x, y, z),
                UnitQuaternion::from_euler_angles(roll, pitch, yaw),
            );
            for corner in 0..8 {
                let sign = |bit: usize| if corner & bit == 0 { -0.5 } else { 0.5 };
                let local = Point3::new(sign(1) * size[0], sign(2) * size[1], sign(4) * size[2]);
                corners.push(HandCorner {
                    link: link.name.clone(),
                    corner_in_link: box_in_link * local,
                });
            }
        }
    }
    corners
}

/// Whether `link` is `ancestor` or below it, walking up `parent` (child → parent link).
fn descends_from<'u>(parent: &HashMap<&'u str, &'u str>, link: &'u str, ancestor: &str) -> bool {
    let mut name = link;
    loop {
        if name == ancestor {
            return true;
        }
        match parent.get(name) {
            Some(up) => name = up,
            None => return false,
        }
    }
}
