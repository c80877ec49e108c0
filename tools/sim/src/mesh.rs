//! Objects from triangle meshes: an OBJ (`tobj`) or STL (`stl_io`) file, scaled to metres and
//! re-centred so the object's frame is the centre of its bounding box, as for the other shapes.
//!
//! The collision shape is made of convex pieces: by default each OBJ object or group (`o`,
//! `g`) — or a whole STL file — is one convex hull, so a concave object is modelled by
//! splitting it into convex groups in the file; `pieces = "decomposition"` runs rapier's
//! convex decomposition (VHACD) over the whole mesh instead. The triangles themselves are kept
//! as the object's surface ([`crate::SimWorld::object_surface_points_in_torso`]).

use std::path::{Path, PathBuf};

use nalgebra::{UnitQuaternion, Vector3};
use rapier3d::math::{Pose, Vector};
use rapier3d::prelude::SharedShape;
use serde::{Deserialize, Serialize};

use crate::error::SimError;

/// A mesh object (`kind = "mesh"` in a scene or catalogue).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshSpec {
    /// An `.obj` or `.stl` file (by its extension); a relative path is taken relative to the
    /// file that names it (the scene or the catalogue).
    pub path: PathBuf,
    /// Uniform scale from the file's units to metres (0.001 for a file in millimetres).
    #[serde(default = "default_scale")]
    pub scale: f64,
    /// Rotation from the file's frame to the object's (z up), roll, pitch, yaw (URDF
    /// convention), rad: `[1.5707963, 0, 0]` for a file whose up axis is y.
    #[serde(default)]
    pub rpy_rad: [f64; 3],
    /// How the collision shape is made of convex pieces.
    #[serde(default)]
    pub pieces: MeshPieces,
}

fn default_scale() -> f64 {
    1.0
}

/// How a mesh becomes convex collision pieces.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MeshPieces {
    /// Each OBJ object or group (a whole STL) is one convex hull.
    #[default]
    Hulls,
    /// rapier's convex decomposition (VHACD) of the whole mesh: slower to build, follows
    /// concavities without splitting the file.
    Decomposition,
}

/// A mesh loaded, in the object's frame (metres, centred on its bounding box).
#[derive(Clone, Debug)]
pub(crate) struct LoadedMesh {
    /// Vertices of each OBJ object or group (an STL is one), m.
    pub groups: Vec<Vec<Vector3<f64>>>,
    /// Triangles of each group, indices into its vertices.
    pub triangles: Vec<Vec<[u32; 3]>>,
    /// Extent of the bounding box, m.
    pub extent_m: [f64; 3],
}

/// `field` is the dotted path of the spec (`object.shape`), for the errors.
fn error(field: &str, path: &Path, reason: String) -> SimError {
    SimError::Mesh {
        field: format!("{field}.path"),
        path: path.to_path_buf(),
        reason,
    }
}

impl MeshSpec {
    /// Checks the numbers and that the file loads into a solid of positive extent.
    pub(crate) fn validate(&self, field: &str) -> Result<(), SimError> {
        if !(self.scale.is_finite() && self.scale > 0.0) {
            return Err(SimError::BadScene {
                field: format!("{field}.scale"),
                value: self.scale,
                reason: "must be finite and positive",
            });
        }
        if let Some(v) = self.rpy_rad.iter().find(|v| !v.is_finite()) {
            return Err(SimError::BadScene {
                field: format!("{field}.rpy_rad"),
                value: *v,
                reason: "must be finite",
            });
        }
        self.load(field).map(|_| ())
    }

    /// A relative path taken relative to `base_dir`.
    pub(crate) fn resolve_path(&mut self, base_dir: &Path) {
        if self.path.is_relative() {
            let joined = base_dir.join(&self.path);
            self.path = std::path::absolute(&joined).unwrap_or(joined);
        }
    }

    /// Reads the file, scales, rotates and centres it.
    pub(crate) fn load(&self, field: &str) -> Result<LoadedMesh, SimError> {
        let extension = self
            .path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        let (raw_groups, triangles) = match extension.as_deref() {
            Some("obj") => read_obj(&self.path).map_err(|r| error(field, &self.path, r))?,
            Some("stl") => read_stl(&self.path).map_err(|r| error(field, &self.path, r))?,
            _ => {
                return Err(error(
                    field,
                    &self.path,
                    "must end in .obj or .stl".to_owned(),
                ))
            }
        };
        let rotation =
            UnitQuaternion::from_euler_angles(self.rpy_rad[0], self.rpy_rad[1], self.rpy_rad[2]);
        let mut groups: Vec<Vec<Vector3<f64>>> = raw_groups
            .iter()
            .map(|g| g.iter().map(|v| rotation * (v * self.scale)).collect())
            .collect();
        let mut low = Vector3::repeat(f64::INFINITY);
        let mut high = Vector3::repeat(f64::NEG_INFINITY);
        for v in groups.iter().flatten() {
            if !(v.x.is_finite() && v.y.is_finite() && v.z.is_finite()) {
                return Err(error(
                    field,
                    &self.path,
                    format!("has a vertex that is not finite: {v:?}"),
                ));
            }
            low = low.inf(v);
            high = high.sup(v);
        }
        let extent = high - low;
        // Every vertex is finite here (an empty mesh gives −∞).
        if extent.min() <= 1e-4 {
            return Err(error(
                field,
                &self.path,
                format!(
                    "spans no volume: extent {:.4} × {:.4} × {:.4} m",
                    extent.x, extent.y, extent.z
                ),
            ));
        }
        let centre = (low + high) / 2.0;
        for v in groups.iter_mut().flatten() {
            *v -= centre;
        }
        Ok(LoadedMesh {
            groups,
            triangles,
            extent_m: [extent.x, extent.y, extent.z],
        })
    }
}

type Groups = (Vec<Vec<Vector3<f64>>>, Vec<Vec<[u32; 3]>>);

fn read_obj(path: &Path) -> Result<Groups, String> {
    let file = std::fs::File::open(path).map_err(|e| format!("cannot be read: {e}"))?;
    let options = tobj::LoadOptions {
        single_index: true,
        triangulate: true,
        ignore_points: true,
        ignore_lines: true,
    };
    // Materials do not matter to the physics: never read them.
    let (models, _) = tobj::load_obj_buf(&mut std::io::BufReader::new(file), &options, |_| {
        Err(tobj::LoadError::OpenFileFailed)
    })
    .map_err(|e| format!("is not a valid OBJ file: {e}"))?;
    let mut groups = Vec::new();
    let mut triangles = Vec::new();
    for model in models.iter().filter(|m| !m.mesh.indices.is_empty()) {
        let vertices: Vec<Vector3<f64>> = model
            .mesh
            .positions
            .chunks_exact(3)
            .map(|p| Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
            .collect();
        let count = vertices.len() as u32;
        let faces: Vec<[u32; 3]> = model
            .mesh
            .indices
            .chunks_exact(3)
            .map(|t| [t[0], t[1], t[2]])
            .collect();
        if let Some(face) = faces.iter().find(|f| f.iter().any(|i| *i >= count)) {
            return Err(format!("has a face {face:?} past its {count} vertices"));
        }
        groups.push(vertices);
        triangles.push(faces);
    }
    if groups.is_empty() {
        return Err("has no faces".to_owned());
    }
    Ok((groups, triangles))
}

fn read_stl(path: &Path) -> Result<Groups, String> {
    let mut file = std::fs::File::open(path).map_err(|e| format!("cannot be read: {e}"))?;
    let mesh = stl_io::read_stl(&mut file).map_err(|e| format!("is not a valid STL file: {e}"))?;
    let vertices: Vec<Vector3<f64>> = mesh
        .vertices
        .iter()
        .map(|v| Vector3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2])))
        .collect();
    let count = vertices.len();
    let mut faces = Vec::with_capacity(mesh.faces.len());
    for face in &mesh.faces {
        if face.vertices.iter().any(|i| *i >= count) {
            return Err(format!("has a face past its {count} vertices"));
        }
        faces.push(face.vertices.map(|i| i as u32));
    }
    if faces.is_empty() {
        return Err("has no faces".to_owned());
    }
    Ok((vec![vertices], vec![faces]))
}

fn to_f32(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

impl LoadedMesh {
    /// The convex collision pieces, each with its pose in the object frame.
    pub(crate) fn parts(
        &self,
        pieces: MeshPieces,
        field: &str,
        path: &Path,
    ) -> Result<Vec<(SharedShape, Pose)>, SimError> {
        match pieces {
            MeshPieces::Hulls => self
                .groups
                .iter()
                .enumerate()
                .map(|(index, group)| {
                    let points: Vec<Vector> = group.iter().map(to_f32).collect();
                    SharedShape::convex_hull(&points)
                        .map(|hull| (hull, Pose::IDENTITY))
                        .ok_or_else(|| {
                            error(
                                field,
                                path,
                                format!(
                                    "group {index} has no convex hull (flat or too few points)"
                                ),
                            )
                        })
                })
                .collect(),
            MeshPieces::Decomposition => {
                let mut vertices = Vec::new();
                let mut indices = Vec::new();
                for (group, triangles) in self.groups.iter().zip(&self.triangles) {
                    let offset = vertices.len() as u32;
                    vertices.extend(group.iter().map(to_f32));
                    indices.extend(triangles.iter().map(|t| t.map(|i| i + offset)));
                }
                let compound = SharedShape::convex_decomposition(&vertices, &indices);
                let parts: Vec<(SharedShape, Pose)> = compound
                    .as_compound()
                    .map(|c| c.shapes().iter().map(|(p, s)| (s.clone(), *p)).collect())
                    .unwrap_or_default();
                if parts.is_empty() {
                    return Err(error(
                        field,
                        path,
                        "the convex decomposition gave no piece".to_owned(),
                    ));
                }
                Ok(parts)
            }
        }
    }

    /// Every triangle as its three corners, object frame, m.
    pub(crate) fn triangle_corners(&self) -> Vec<[Vector3<f64>; 3]> {
        self.groups
            .iter()
            .zip(&self.triangles)
            .flat_map(|(group, triangles)| {
                triangles
                    .iter()
                    .map(|t| t.map(|i| group[i as usize]))
                    .collect::<Vec<_>>()
            })
            .collect()
    }
}

/// Points on the triangles no farther apart than `spacing_m` along each edge: the corners, and
/// a barycentric grid over each face. Deterministic.
pub(crate) fn sample_triangles(
    triangles: &[[Vector3<f64>; 3]],
    spacing_m: f64,
) -> Vec<Vector3<f64>> {
    let mut points = Vec::new();
    for [a, b, c] in triangles {
        let longest = (b - a).norm().max((c - b).norm()).max((a - c).norm());
        let n = ((longest / spacing_m).ceil() as usize).clamp(1, 1000);
        for i in 0..=n {
            for j in 0..=(n - i) {
                let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
                points.push(a + (b - a) * u + (c - a) * v);
            }
        }
    }
    points
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triangle_samples_are_no_farther_apart_than_the_spacing_and_include_the_corners() {
        let triangle = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(0.1, 0.0, 0.0),
            Vector3::new(0.0, 0.05, 0.0),
        ];
        let points = sample_triangles(&[triangle], 0.01);
        // The longest edge is 11.2 cm: 12 steps, (12 + 1)(12 + 2) / 2 grid points.
        assert_eq!(points.len(), 91);
        for corner in &triangle {
            assert!(points.iter().any(|p| (p - corner).norm() < 1e-12));
        }
        // Every point of the triangle is within a grid cell of a sample.
        for (u, v) in [(0.33, 0.33), (0.9, 0.05), (0.05, 0.9)] {
            let q = triangle[0] + (triangle[1] - triangle[0]) * u + (triangle[2] - triangle[0]) * v;
            let nearest = points
                .iter()
                .map(|p| (p - q).norm())
                .fold(f64::INFINITY, f64::min);
            assert!(nearest <= 0.01, "{nearest}");
        }
    }
}
