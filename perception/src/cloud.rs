//! Back-projection of the masked pixels into the torso frame.

use nalgebra::Vector3;

use crate::camera::{depth_range_mm, FrameView};
use crate::config::DepthConfig;
use crate::mask::Mask;

/// The masked pixels with a valid depth, back-projected (`p = D(u,v) · K⁻¹ [u v 1]ᵀ`, mm → m)
/// into the camera optical frame and moved into the torso frame with the frame's
/// `camera_in_torso`. Pixels outside the mask's or the view's size are ignored.
pub fn back_project_mask(view: &FrameView<'_>, mask: &Mask, depth: &DepthConfig) -> Vec<[f32; 3]> {
    let (width, height) = (
        view.width().min(mask.width()),
        view.height().min(mask.height()),
    );
    let (min_mm, max_mm) = depth_range_mm(depth);
    let depth_mm = view.depth_mm();
    // f32 rotation and translation: the points are stored as f32 anyway.
    let rotation = view
        .camera_in_torso
        .rotation
        .to_rotation_matrix()
        .matrix()
        .cast::<f32>();
    let translation = view.camera_in_torso.translation.vector.cast::<f32>();
    let column_rays = view.camera.column_rays();
    let row_rays = view.camera.row_rays();
    let mut points_in_torso = Vec::new();
    for (v, &row_ray) in row_rays.iter().enumerate().take(height) {
        let mask_row = &mask.pixels()[v * mask.width()..v * mask.width() + width];
        let depth_row = &depth_mm[v * view.width()..v * view.width() + width];
        for (u, (&masked, &d)) in mask_row.iter().zip(depth_row).enumerate() {
            if !masked || d < min_mm || d > max_mm {
                continue;
            }
            let z = d as f32 * 1e-3;
            let p = rotation * Vector3::new(column_rays[u] * z, row_ray * z, z) + translation;
            points_in_torso.push([p.x, p.y, p.z]);
        }
    }
    points_in_torso
}
