//! The object catalogue (`objects/catalogue.toml`): it loads, its split is the paper's,
//! placements are deterministic and spread over their ranges, malformed catalogues are refused
//! with one line naming file, object and field; and objects from meshes (OBJ, STL) rest on the
//! table, are drawn by the camera and give the same grasp geometry as the equivalent box.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use bdg_model::grasp::{ObjectGeometry, Profile};
use bdg_sim::{
    Catalogue, MeshPieces, MeshSpec, ObjectShape, SceneConfig, SimError, SimWorld, Split,
    CONTROL_PERIOD_S,
};
use shm_schema::{ObjectTruth, RgbdFrame, Zeroable};

fn shipped() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../objects/catalogue.toml")
}

/// The paper's seven held-out objects, as the catalogue names them.
const HELD_OUT: [&str; 7] = [
    "basin",
    "barrel",
    "storage_box",
    "cardboard_box",
    "box_3",
    "bucket",
    "basketball",
];

#[test]
fn the_shipped_catalogue_has_33_uniquely_named_objects_and_holds_out_the_papers_seven() {
    let catalogue = Catalogue::load(&shipped()).unwrap_or_else(|e| panic!("{e}"));
    let objects = catalogue.objects();
    assert_eq!(objects.len(), 33);
    let names: HashSet<&str> = objects.iter().map(|o| o.name.as_str()).collect();
    assert_eq!(names.len(), 33, "names are not unique");
    let test: HashSet<&str> = catalogue
        .split(Split::Test)
        .iter()
        .map(|o| o.name.as_str())
        .collect();
    let train: HashSet<&str> = catalogue
        .split(Split::Train)
        .iter()
        .map(|o| o.name.as_str())
        .collect();
    assert_eq!(test, HELD_OUT.into_iter().collect::<HashSet<_>>());
    assert_eq!(train.len(), 26);
    assert!(test.is_disjoint(&train));
    let basketball = catalogue.get("basketball").expect("basketball");
    assert!(
        matches!(basketball.shape, ObjectShape::Ball { radius_m } if (radius_m - 0.12).abs() < 0.01),
        "{:?}",
        basketball.shape
    );
    // The brief's ranges: masses, ball radii, and box yaws beyond ±30°.
    let mut widest_box_yaw_deg = 0.0f64;
    for object in objects {
        assert!(
            (0.3..=4.0).contains(&object.mass_kg),
            "{}: {} kg",
            object.name,
            object.mass_kg
        );
        match object.shape {
            ObjectShape::Ball { radius_m } => {
                assert!((0.10..=0.22).contains(&radius_m), "{}", object.name)
            }
            ObjectShape::Box { .. } => {
                widest_box_yaw_deg = widest_box_yaw_deg
                    .max(object.yaw_deg[0].abs())
                    .max(object.yaw_deg[1].abs())
            }
            _ => {}
        }
    }
    assert!(widest_box_yaw_deg >= 44.0, "{widest_box_yaw_deg}");
    let boxes = |keep: &dyn Fn([f64; 2]) -> bool| {
        objects
            .iter()
            .filter(|o| matches!(o.shape, ObjectShape::Box { .. }) && keep(o.yaw_deg))
            .count()
    };
    assert!(boxes(&|[_, hi]| hi > 30.0) >= 2, "boxes turned past +30°");
    assert!(boxes(&|[lo, _]| lo < -30.0) >= 2, "boxes turned past -30°");
}

#[test]
fn placements_are_deterministic_inside_the_range_and_cover_it_in_strata() {
    let catalogue = Catalogue::load(&shipped()).unwrap_or_else(|e| panic!("{e}"));
    let storage = catalogue.get("storage_box").expect("storage_box");
    let a = storage.placements(5, 7);
    assert_eq!(a.len(), 5);
    assert_eq!(a, storage.placements(5, 7), "same seed, same placements");
    assert_ne!(
        a,
        storage.placements(5, 8),
        "another seed, other placements"
    );
    // The object's name enters the seed: two objects do not share their draws.
    let cardboard = catalogue.get("cardboard_box").expect("cardboard_box");
    let fractions = |object: &bdg_sim::CatalogueObject, p: &bdg_sim::Placement| {
        let f = |r: [f64; 2], v: f64| (v - r[0]) / (r[1] - r[0]);
        f(object.x_m, p.x_m)
    };
    let xa: Vec<f64> = a.iter().map(|p| fractions(storage, p)).collect();
    let xb: Vec<f64> = cardboard
        .placements(5, 7)
        .iter()
        .map(|p| fractions(cardboard, p))
        .collect();
    assert_ne!(xa, xb);
    for object in catalogue.objects() {
        for count in [1, 5, 12] {
            let placements = object.placements(count, 3);
            for p in &placements {
                assert!(object.contains(p), "{}: {p:?} outside", object.name);
            }
            // Stratified: one yaw in each count-th of the range (where it has a width).
            let [lo, hi] = object.yaw_deg;
            if hi > lo {
                let mut strata: Vec<usize> = placements
                    .iter()
                    .map(|p| {
                        (((p.yaw_rad.to_degrees() - lo) / (hi - lo) * count as f64) as usize)
                            .min(count - 1)
                    })
                    .collect();
                strata.sort_unstable();
                assert_eq!(strata, (0..count).collect::<Vec<_>>(), "{}", object.name);
            }
        }
    }
    // The scene puts the object there, resting on the table.
    let placement = a[0];
    let scene = storage.scene(&placement);
    assert_eq!(scene.name, "storage_box");
    assert_eq!(scene.object.position_m[..2], [placement.x_m, placement.y_m]);
    assert_eq!(scene.object.rpy_rad, [0.0, 0.0, placement.yaw_rad]);
    assert!(scene.object.rest_on_table);
    assert_eq!(scene.object.mass_kg, storage.mass_kg);
    scene.validate().expect("valid scene");
}

const GOOD: &str = r#"
[[object]]
name = "crate"
split = "train"
shape = { kind = "box", size_m = [0.3, 0.4, 0.25] }
mass_kg = 2.0
friction = 0.6
x_m = [0.43, 0.47]
y_m = [-0.03, 0.03]
yaw_deg = [-20.0, 20.0]
"#;

fn load_error(text: &str) -> String {
    match Catalogue::from_toml_str(text, "bad.toml", Path::new(".")) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(error) => error.to_string(),
    }
}

#[test]
fn malformed_catalogues_are_refused_with_one_line_naming_file_object_and_field() {
    Catalogue::from_toml_str(GOOD, "good.toml", Path::new(".")).expect("the good one loads");
    let second = GOOD.replace("\"crate\"", "\"drum\"");
    let cases = [
        (
            GOOD.replace("friction = 0.6", "friction = 0.6\ncolour = \"red\""),
            "object crate",
            "colour",
        ),
        (
            GOOD.replace("mass_kg = 2.0", "mass_kg = -1.0"),
            "object crate",
            "mass_kg = -1",
        ),
        (
            GOOD.replace("x_m = [0.43, 0.47]", "x_m = [0.47, 0.43]"),
            "object crate",
            "x_m.lo",
        ),
        (
            GOOD.replace("yaw_deg = [-20.0, 20.0]", "yaw_deg = [nan, 20.0]"),
            "object crate",
            "yaw_deg.lo = NaN",
        ),
        (
            GOOD.replace("size_m = [0.3, 0.4, 0.25]", "size_m = [0.3, nan, 0.25]"),
            "object crate",
            "shape.size_m = NaN",
        ),
        (format!("{GOOD}{GOOD}"), "object crate", "must be unique"),
        (
            GOOD.replace("\"crate\"", "\"Big Crate\""),
            "object Big Crate",
            "snake_case",
        ),
        (
            GOOD.replace("y_m = [-0.03, 0.03]", "y_m = [-0.03, 3.0]"),
            "object crate",
            "y_m.hi = 3",
        ),
        (
            GOOD.replace("split = \"train\"", "split = \"validation\""),
            "object crate",
            "`split = \"validation\"`",
        ),
        (
            GOOD.replace("friction = 0.6\n", ""),
            "object crate",
            "friction",
        ),
        (
            format!("{second}{}", GOOD.replace("mass_kg = 2.0", "mass_kg = inf")),
            "object crate",
            "mass_kg = inf",
        ),
        (
            GOOD.replace(
                "kind = \"box\", size_m = [0.3, 0.4, 0.25]",
                "kind = \"mesh\", path = \"missing.obj\"",
            ),
            "object crate",
            "shape.path",
        ),
        (format!("version = 2\n{GOOD}"), "bad.toml", "version"),
        (
            format!(
                "{second}{}",
                GOOD.replace("mass_kg = 2.0", "mass_kg = \"heavy\"")
            ),
            "object crate",
            "`mass_kg = \"heavy\"`",
        ),
    ];
    for (text, object, field) in cases {
        let error = load_error(&text);
        println!("{error}");
        assert!(
            error.starts_with("catalogue bad.toml: "),
            "names the file: {error}"
        );
        assert!(error.contains(object), "names {object}: {error}");
        assert!(error.contains(field), "names {field}: {error}");
        assert!(!error.contains('\n'), "one line: {error}");
    }
}

/// A folder of its own under the temporary directory, emptied first.
fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("bdg-sim-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// The 8 corners and 12 triangles of a box of `size`, centred on `centre`.
fn box_triangles(size: [f64; 3], centre: [f64; 3]) -> (Vec<[f64; 3]>, Vec<[usize; 3]>) {
    let corners = (0..8)
        .map(|k| {
            std::array::from_fn(|axis| {
                let sign = if k & (1 << axis) == 0 { -0.5 } else { 0.5 };
                centre[axis] + sign * size[axis]
            })
        })
        .collect();
    // Corner k has bit 0 for +x, bit 1 for +y, bit 2 for +z; each face as two triangles,
    // wound outward: −x, +x, −y, +y, −z, +z.
    let faces = [
        [0, 4, 6, 2],
        [1, 3, 7, 5],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 2, 3, 1],
        [4, 5, 7, 6],
    ];
    let triangles = faces
        .iter()
        .flat_map(|[a, b, c, d]| [[*a, *b, *c], [*a, *c, *d]])
        .collect();
    (corners, triangles)
}

/// An OBJ file of boxes (size, centre, m), written in millimetres, each its own group (`g`)
/// or all in one.
fn write_obj(path: &Path, boxes: &[([f64; 3], [f64; 3])], one_group: bool) {
    let mut text = String::from("# test boxes, mm\n");
    let mut offset = 1;
    for (index, (size, centre)) in boxes.iter().enumerate() {
        let (corners, triangles) = box_triangles(*size, *centre);
        if index == 0 || !one_group {
            text.push_str(&format!("g part{index}\n"));
        }
        for c in &corners {
            text.push_str(&format!(
                "v {} {} {}\n",
                c[0] * 1000.0,
                c[1] * 1000.0,
                c[2] * 1000.0
            ));
        }
        for t in &triangles {
            text.push_str(&format!(
                "f {} {} {}\n",
                t[0] + offset,
                t[1] + offset,
                t[2] + offset
            ));
        }
        offset += corners.len();
    }
    std::fs::write(path, text).expect("write obj");
}

/// A binary STL of one box, in metres.
fn write_stl(path: &Path, size: [f64; 3], centre: [f64; 3]) {
    let (corners, triangles) = box_triangles(size, centre);
    let vertex = |i: usize| stl_io::Vector::new(corners[i].map(|v| v as f32));
    let mesh: Vec<stl_io::Triangle> = triangles
        .iter()
        .map(|t| stl_io::Triangle {
            normal: stl_io::Vector::new([0.0, 0.0, 0.0]),
            vertices: t.map(vertex),
        })
        .collect();
    let mut file = std::fs::File::create(path).expect("create stl");
    stl_io::write_stl(&mut file, mesh.iter()).expect("write stl");
}

/// Steps `world` for `seconds` with the arms held, returns the object's largest height change.
fn settle(world: &mut SimWorld, seconds: f64) -> f64 {
    let start_z = world.object_in_torso().translation.z;
    let mut moved: f64 = 0.0;
    for _ in 0..(seconds / CONTROL_PERIOD_S).round() as usize {
        world.step_period(CONTROL_PERIOD_S).expect("whole period");
        moved = moved.max((world.object_in_torso().translation.z - start_z).abs());
    }
    moved
}

fn truth(world: &SimWorld) -> ObjectTruth {
    let mut truth = ObjectTruth::zeroed();
    world.fill_object_truth(&mut truth);
    truth
}

fn object_pixels(world: &mut SimWorld) -> usize {
    let mut frame = Box::new(core::mem::MaybeUninit::<RgbdFrame>::uninit());
    let frame = RgbdFrame::zero_in_place(&mut frame);
    world.render_camera(frame).object_pixels
}

fn mesh_scene(spec: MeshSpec) -> SceneConfig {
    let mut scene = SceneConfig::default();
    scene.object.shape = ObjectShape::Mesh(spec);
    scene.object.position_m = [0.45, 0.0, 0.0];
    scene.object.rpy_rad = [0.0, 0.0, 0.3];
    scene
}

#[test]
fn obj_and_stl_box_meshes_rest_on_the_table_are_drawn_and_match_the_box() {
    let dir = temp_dir("mesh");
    let size = [0.30, 0.40, 0.25];
    // Off-centre in the file: the object frame must still be the bounding box's centre.
    let obj = dir.join("box.obj");
    write_obj(&obj, &[(size, [0.2, -0.1, 0.5])], false);
    let stl = dir.join("box.stl");
    write_stl(&stl, size, [0.0, 0.0, 0.125]);

    let mut reference_scene = SceneConfig::default();
    reference_scene.object.position_m = [0.45, 0.0, 0.0];
    reference_scene.object.rpy_rad = [0.0, 0.0, 0.3];
    let mut reference = SimWorld::new(reference_scene).expect("box builds");
    assert!(settle(&mut reference, 0.5) < 2e-3);
    let box_geometry = ObjectGeometry::from_object_truth(&truth(&reference)).expect("box truth");
    let box_from_surface =
        ObjectGeometry::from_cloud(&reference.object_surface_points_in_torso(0.01))
            .expect("box surface geometry");
    let reference_pixels = object_pixels(&mut reference);

    for (path, scale) in [(&obj, 0.001), (&stl, 1.0)] {
        let spec = MeshSpec {
            path: path.clone(),
            scale,
            rpy_rad: [0.0; 3],
            pieces: MeshPieces::Hulls,
        };
        let mut world = SimWorld::new(mesh_scene(spec)).expect("mesh builds");
        let name = path.display();
        let mass = world_mass_kg(&world);
        assert!((mass - 2.0).abs() < 1e-3, "{name}: {mass} kg");
        let moved = settle(&mut world, 0.5);
        assert!(moved < 2e-3, "{name}: the object moved {moved} m settling");
        assert!(world.object_on_table(), "{name}");
        let t = truth(&world);
        assert_eq!(t.object_kind, 6, "{name}");
        for (got, want) in t.object_extent_m.iter().zip(size) {
            assert!((got - want).abs() < 1e-5, "{name}: extent {got} != {want}");
        }
        let z = world.object_in_torso().translation.z;
        assert!((z - 0.125).abs() < 2e-3, "{name}: resting centre z {z}");
        let pixels = object_pixels(&mut world);
        assert!(
            pixels.abs_diff(reference_pixels) * 50 < reference_pixels,
            "{name}: {pixels} object pixels, the box {reference_pixels}"
        );
        // The kind the grasp does not know by truth: its geometry from its surface points.
        assert!(ObjectGeometry::from_object_truth(&t).is_err());
        let points = world.object_surface_points_in_torso(0.01);
        let geometry = ObjectGeometry::from_cloud(&points).expect("mesh geometry");
        for (label, reference) in [("truth", &box_geometry), ("box surface", &box_from_surface)] {
            assert_eq!(geometry.profile, Profile::BoxLike, "{name}");
            let centre = (geometry.centroid_in_torso - reference.centroid_in_torso).norm();
            let top = (geometry.top_z_m - reference.top_z_m).abs();
            let support = (geometry.support_z_m - reference.support_z_m).abs();
            let yaw = (geometry.yaw_rad - reference.yaw_rad).abs();
            let extent = (geometry.half_extent_m[0] - reference.half_extent_m[0])
                .abs()
                .max((geometry.half_extent_m[1] - reference.half_extent_m[1]).abs());
            println!(
                "{name} vs the box's {label}: centre {:.2} mm, top {:.2} mm, support {:.2} mm, \
                 half extents {:.2} mm, yaw {:.3}°",
                centre * 1e3,
                top * 1e3,
                support * 1e3,
                extent * 1e3,
                yaw.to_degrees()
            );
            assert!(
                centre < 2e-3 && top < 2e-3 && support < 2e-3 && extent < 2e-3,
                "{name}"
            );
            assert!(yaw < 0.01, "{name}: yaw {yaw}");
        }
    }
}

fn world_mass_kg(world: &SimWorld) -> f64 {
    truth(world).object_mass_kg
}

/// Noise-free depth of the object's pixels in the last frame (infinite elsewhere), m.
fn object_depth_m(world: &mut SimWorld) -> Vec<f32> {
    object_pixels(world);
    world
        .camera_depth_truth_m()
        .iter()
        .zip(world.camera_object_mask())
        .map(|(z, object)| if *object { *z } else { f32::INFINITY })
        .collect()
}

#[test]
fn a_concave_mesh_in_groups_or_decomposed_keeps_its_concavity_rests_and_is_drawn() {
    let dir = temp_dir("mesh-l");
    // An L seen from the side: a 30 × 30 × 10 cm slab and a 10 cm thick, 20 cm tall post on
    // its far end; as two groups, and as one group (whose single hull fills the corner).
    let ell = [
        ([0.30, 0.30, 0.10], [0.0, 0.0, 0.05]),
        ([0.10, 0.30, 0.20], [0.10, 0.0, 0.20]),
    ];
    let groups = dir.join("ell.obj");
    write_obj(&groups, &ell, false);
    let one = dir.join("ell_one_group.obj");
    write_obj(&one, &ell, true);
    let spec = |path: &Path, pieces| MeshSpec {
        path: path.to_path_buf(),
        scale: 0.001,
        rpy_rad: [0.0; 3],
        pieces,
    };
    let mut hull = SimWorld::new(mesh_scene(spec(&one, MeshPieces::Hulls))).expect("builds");
    settle(&mut hull, 0.1);
    let hull_depth = object_depth_m(&mut hull);
    for pieces in [MeshPieces::Hulls, MeshPieces::Decomposition] {
        let mut world = SimWorld::new(mesh_scene(spec(&groups, pieces))).expect("builds");
        let moved = settle(&mut world, 0.5);
        assert!(moved < 2e-3, "{pieces:?}: moved {moved} m");
        let extent = truth(&world).object_extent_m;
        assert!(
            (extent[0] - 0.3).abs() < 1e-5 && (extent[2] - 0.3).abs() < 1e-5,
            "{pieces:?}: {extent:?}"
        );
        let depth = object_depth_m(&mut world);
        let drawn = depth.iter().filter(|z| z.is_finite()).count();
        // Where the single hull's chamfer fills the corner, the camera sees past it, deeper.
        let deeper = depth
            .iter()
            .zip(&hull_depth)
            .filter(|(z, hull_z)| hull_z.is_finite() && **z > **hull_z + 0.03)
            .count();
        println!("{pieces:?}: {drawn} object pixels, {deeper} seen into the corner");
        assert!(drawn > 5000, "{pieces:?}: {drawn}");
        assert!(
            deeper > 1000,
            "{pieces:?}: {deeper} pixels deeper than the hull's"
        );
        // The surface points are the mesh's own: none inside the empty corner.
        let pose = world.object_in_torso();
        let inside_corner = world
            .object_surface_points_in_torso(0.01)
            .iter()
            .map(|p| {
                pose.inverse_transform_point(&nalgebra::Point3::new(
                    f64::from(p[0]),
                    f64::from(p[1]),
                    f64::from(p[2]),
                ))
            })
            .filter(|p| p.x < 0.04 && p.z > -0.04)
            .count();
        assert_eq!(inside_corner, 0, "{pieces:?}");
    }
}

#[test]
fn a_scene_file_finds_its_mesh_beside_it_and_a_bad_mesh_is_named() {
    let dir = temp_dir("mesh-scene");
    write_stl(&dir.join("crate.stl"), [0.28, 0.36, 0.22], [0.0; 3]);
    let scene_path = dir.join("crate.toml");
    std::fs::write(
        &scene_path,
        "[object]\nmass_kg = 1.0\n[object.shape]\nkind = \"mesh\"\npath = \"crate.stl\"\n",
    )
    .expect("write scene");
    let scene = SceneConfig::from_toml_file(&scene_path).unwrap_or_else(|e| panic!("{e}"));
    let world = SimWorld::new(scene).expect("builds");
    let extent = world.object_extent_m();
    assert!((extent[1] - 0.36).abs() < 1e-5, "{extent:?}");

    std::fs::write(dir.join("flat.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").expect("write");
    std::fs::write(dir.join("broken.stl"), "solid x\nfacet normal 0 0\n").expect("write");
    for (file, reason) in [
        ("missing.obj", "cannot be read"),
        ("flat.obj", "spans no volume"),
        ("broken.stl", "not a valid STL"),
        ("crate.ply", "must end in .obj or .stl"),
    ] {
        let text = format!("[object.shape]\nkind = \"mesh\"\npath = \"{file}\"\n");
        std::fs::write(&scene_path, text).expect("write scene");
        let error = SceneConfig::from_toml_file(&scene_path).unwrap_err();
        assert!(matches!(error, SimError::Mesh { .. }), "{file}: {error}");
        let text = error.to_string();
        assert!(
            text.contains("object.shape.path") && text.contains(file) && text.contains(reason),
            "{file}: {text}"
        );
    }
    let text = "[object.shape]\nkind = \"mesh\"\npath = \"crate.stl\"\nscale = -1.0\n";
    std::fs::write(&scene_path, text).expect("write scene");
    let error = SceneConfig::from_toml_file(&scene_path).unwrap_err();
    assert!(
        error.to_string().contains("object.shape.scale = -1"),
        "{error}"
    );
}

/// The seed of the held-out demo scenes (`tools/sim/scenes/held_out/`).
const HELD_OUT_SCENE_SEED: u64 = 2026;

/// `tools/sim/scenes/held_out/NAME.toml`: each held-out object at one placement drawn from its
/// range with a fixed seed — the scenes `bdg demo --scene` is judged on for the learned model
/// (none of these objects is in the training split). The files must stay what the catalogue
/// gives; `BDG_WRITE_HELD_OUT_SCENES=1` rewrites them after a catalogue change.
#[test]
fn the_held_out_demo_scenes_are_the_catalogues_objects_at_seeded_placements() {
    let catalogue = Catalogue::load(&shipped()).unwrap_or_else(|e| panic!("{e}"));
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/held_out");
    let write = std::env::var_os("BDG_WRITE_HELD_OUT_SCENES").is_some();
    for name in HELD_OUT {
        let object = catalogue.get(name).expect(name);
        let placement = object.placements(1, HELD_OUT_SCENE_SEED)[0];
        assert!(object.contains(&placement));
        let mut scene = object.scene(&placement);
        scene.name = format!("{name}-held-out");
        let path = dir.join(format!("{name}.toml"));
        if write {
            std::fs::create_dir_all(&dir).expect("scene folder");
            let text = format!(
                "# {name} (held out: not in the training split) at x {:.3} m, y {:.3} m, yaw \
                 {:.1}°, one placement drawn from its catalogue range with seed \
                 {HELD_OUT_SCENE_SEED}.\n# Generated by tools/sim/tests/catalogue.rs; do not \
                 edit by hand.\n{}",
                placement.x_m,
                placement.y_m,
                placement.yaw_rad.to_degrees(),
                toml::to_string(&scene).expect("scene as TOML")
            );
            std::fs::write(&path, text).expect("write scene");
        }
        let shipped = SceneConfig::from_toml_file(&path).unwrap_or_else(|e| {
            panic!("{e} (BDG_WRITE_HELD_OUT_SCENES=1 writes the held-out scenes)")
        });
        assert_eq!(shipped, scene, "{} is not the catalogue's", path.display());
    }
}
