//! The object catalogue: the named objects demonstrations are generated on, each with the
//! range of placements it is put at, and the split (train or held-out test) it belongs to.
//!
//! One TOML file (the shipped one is `objects/catalogue.toml`), an `[[object]]` table per
//! object, every field required:
//!
//! ```toml
//! [[object]]
//! name = "storage_box"          # unique, snake_case
//! split = "test"                # "train" or "test"
//! mass_kg = 2.0
//! friction = 0.6
//! x_m = [0.43, 0.49]            # placement range, torso frame, object resting on the table
//! y_m = [-0.04, 0.04]
//! yaw_deg = [-20.0, 20.0]
//! shape = { kind = "box", size_m = [0.30, 0.40, 0.25] }   # a scene's [object.shape]
//! ```
//!
//! `shape` is exactly a scene's `[object.shape]` ([`ObjectShape`]), a mesh included
//! (`kind = "mesh"`, its `path` relative to the catalogue file). Each object is checked by the
//! scene's own rules (one implementation: [`ObjectSpec::validate_as`]) and its ranges must be
//! finite with `lo <= hi`, inside the default table's top, yaws within ±180°. Every error is one
//! line naming the file, the object and the field: `catalogue objects/catalogue.toml: object
//! storage_box: mass_kg = -1 is invalid: must be finite and positive`.
//!
//! [`CatalogueObject::placements`] draws placements from the range, deterministic in the seed
//! and the object's name, stratified (a Latin hypercube: `n` placements put one in each `n`-th
//! of every range), and [`CatalogueObject::scene`] is the default scene with the object at one.

use std::path::Path;

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::SimError;
use crate::scene::{ObjectShape, ObjectSpec, SceneConfig, TableSpec};

/// Which part of the object-level split an object belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    /// Demonstrations for training.
    Train,
    /// Held out: evaluation only.
    Test,
}

/// One object of the catalogue.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CatalogueObject {
    /// Unique, snake_case.
    pub name: String,
    /// Train or held-out test.
    pub split: Split,
    /// Geometry (a scene's `[object.shape]`).
    pub shape: ObjectShape,
    /// Total mass, kg.
    pub mass_kg: f64,
    /// Coulomb friction coefficient of its surface.
    pub friction: f64,
    /// Range of the object frame's x, torso frame, `[lo, hi]`, m.
    pub x_m: [f64; 2],
    /// Range of its y, `[lo, hi]`, m.
    pub y_m: [f64; 2],
    /// Range of its yaw about torso z, `[lo, hi]`, degrees.
    pub yaw_deg: [f64; 2],
}

/// Where an object is put: on the table, at this position and yaw, torso frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    /// x of the object frame (centre of its bounding box), m.
    pub x_m: f64,
    /// y of the object frame, m.
    pub y_m: f64,
    /// Yaw about torso z, rad.
    pub yaw_rad: f64,
}

/// A loaded, validated catalogue.
#[derive(Clone, Debug, PartialEq)]
pub struct Catalogue {
    origin: String,
    objects: Vec<CatalogueObject>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CatalogueFile {
    object: Vec<CatalogueObject>,
}

/// A TOML error as one line, placed: the object it is in (by the `[[object]]` headers before
/// it), its line, and that line's `key = value` when it has one — the field.
fn locate(text: &str, origin: &str, error: &toml::de::Error) -> SimError {
    let message = error
        .message()
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ");
    let Some(span) = error.span() else {
        return SimError::CatalogueFile {
            origin: origin.to_owned(),
            detail: message,
        };
    };
    let start = span.start.min(text.len());
    let line_start = text[..start].rfind('\n').map_or(0, |i| i + 1);
    let line_number = text[..start].matches('\n').count() + 1;
    let line = text[line_start..].lines().next().unwrap_or("").trim();
    let is_header = |l: &str| {
        l.split_whitespace()
            .collect::<String>()
            .starts_with("[[object]]")
    };
    // Headers up to and including the error's own line.
    let headers =
        text[..line_start].lines().filter(|l| is_header(l)).count() + usize::from(is_header(line));
    let detail = if line.contains('=') && !is_header(line) {
        format!("line {line_number}: `{line}`: {message}")
    } else {
        format!("line {line_number}: {message}")
    };
    if headers == 0 {
        return SimError::CatalogueFile {
            origin: origin.to_owned(),
            detail,
        };
    }
    // The name from a loose reading of the same text, when it has one.
    let name = text
        .parse::<toml::Table>()
        .ok()
        .and_then(|table| {
            let objects = table.get("object")?.as_array()?;
            let name = objects.get(headers - 1)?.get("name")?.as_str()?;
            Some(name.to_owned())
        })
        .unwrap_or_else(|| format!("#{headers}"));
    SimError::Catalogue {
        origin: origin.to_owned(),
        object: name,
        detail,
    }
}

/// A scene error about one object's field as the catalogue's detail (the field's own name).
fn detail(error: SimError) -> String {
    match error {
        SimError::BadScene {
            field,
            value,
            reason,
        } => format!("{field} = {value} is invalid: {reason}"),
        other => other.to_string(),
    }
}

impl Catalogue {
    /// The catalogue in `path`, validated; mesh paths relative to its folder.
    pub fn load(path: &Path) -> Result<Self, SimError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|error| SimError::CatalogueFile {
            origin: origin.clone(),
            detail: format!("cannot be read: {error}"),
        })?;
        Self::from_toml_str(&text, &origin, path.parent().unwrap_or(Path::new(".")))
    }

    /// A catalogue from TOML text; `origin` names it in errors, mesh paths are relative to
    /// `base_dir`.
    pub fn from_toml_str(text: &str, origin: &str, base_dir: &Path) -> Result<Self, SimError> {
        let file: CatalogueFile =
            toml::from_str(text).map_err(|error| locate(text, origin, &error))?;
        if file.object.is_empty() {
            return Err(SimError::CatalogueFile {
                origin: origin.to_owned(),
                detail: "has no [[object]]".to_owned(),
            });
        }
        let mut objects: Vec<CatalogueObject> = Vec::with_capacity(file.object.len());
        for mut object in file.object {
            let label = object.name.clone();
            let object_error = |detail: String| SimError::Catalogue {
                origin: origin.to_owned(),
                object: label.clone(),
                detail,
            };
            object.shape.resolve_paths(base_dir);
            object
                .validate()
                .map_err(|error| object_error(detail(error)))?;
            if let Some(first) = objects.iter().position(|o| o.name == object.name) {
                return Err(object_error(format!(
                    "name = \"{}\" is invalid: must be unique (object #{} has it)",
                    object.name,
                    first + 1
                )));
            }
            objects.push(object);
        }
        Ok(Catalogue {
            origin: origin.to_owned(),
            objects,
        })
    }

    /// Where it was loaded from.
    pub fn origin(&self) -> &str {
        &self.origin
    }

    /// Every object, in the file's order.
    pub fn objects(&self) -> &[CatalogueObject] {
        &self.objects
    }

    /// The objects of one split, in the file's order.
    pub fn split(&self, split: Split) -> Vec<&CatalogueObject> {
        self.objects.iter().filter(|o| o.split == split).collect()
    }

    /// The object named `name`.
    pub fn get(&self, name: &str) -> Option<&CatalogueObject> {
        self.objects.iter().find(|o| o.name == name)
    }
}

/// FNV-1a of the name: mixes the object into the seed the same way on every platform and
/// release (std's hasher promises neither).
fn name_hash(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |hash, byte| {
        (hash ^ u64::from(byte)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

impl CatalogueObject {
    /// Every value finite and in range, by the scene's rules for the object and the ranges'.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |field: &str, value: f64, reason: &'static str| SimError::BadScene {
            field: field.to_owned(),
            value,
            reason,
        };
        let snake = self.name.starts_with(|c: char| c.is_ascii_lowercase())
            && self
                .name
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_');
        if !snake {
            return Err(SimError::BadName {
                name: self.name.clone(),
                reason: "must be snake_case (a-z first, then a-z, 0-9 or _)",
            });
        }
        let table = TableSpec::default();
        let [tx, ty] = table.center_xy_m;
        let on_table_x = [tx - table.size_m[0] / 2.0, tx + table.size_m[0] / 2.0];
        let on_table_y = [ty - table.size_m[1] / 2.0, ty + table.size_m[1] / 2.0];
        for (field, range, within) in [
            ("x_m", self.x_m, on_table_x),
            ("y_m", self.y_m, on_table_y),
            ("yaw_deg", self.yaw_deg, [-180.0, 180.0]),
        ] {
            for (end, value) in ["lo", "hi"].iter().zip(range) {
                if !value.is_finite() {
                    return Err(bad(&format!("{field}.{end}"), value, "must be finite"));
                }
                if !(within[0]..=within[1]).contains(&value) {
                    return Err(bad(
                        &format!("{field}.{end}"),
                        value,
                        if field == "yaw_deg" {
                            "must be within -180..=180 deg"
                        } else {
                            "must be over the default table's top"
                        },
                    ));
                }
            }
            if range[0] > range[1] {
                return Err(bad(
                    &format!("{field}.lo"),
                    range[0],
                    "must not be above hi",
                ));
            }
        }
        self.spec_at(&self.centre()).validate_as("")
    }

    /// The middle of the range.
    pub fn centre(&self) -> Placement {
        let mid = |r: [f64; 2]| 0.5 * (r[0] + r[1]);
        Placement {
            x_m: mid(self.x_m),
            y_m: mid(self.y_m),
            yaw_rad: mid(self.yaw_deg).to_radians(),
        }
    }

    /// The 8 corners of the range (x, y, yaw each at lo or hi) and its centre, distinct ones
    /// only: the placements that bound what the range asks of the robot.
    pub fn corners_and_centre(&self) -> Vec<Placement> {
        let mut placements = Vec::with_capacity(9);
        for k in 0..8 {
            let pick = |bit: usize, r: [f64; 2]| r[usize::from(k & bit != 0)];
            let placement = Placement {
                x_m: pick(1, self.x_m),
                y_m: pick(2, self.y_m),
                yaw_rad: pick(4, self.yaw_deg).to_radians(),
            };
            if !placements.contains(&placement) {
                placements.push(placement);
            }
        }
        let centre = self.centre();
        if !placements.contains(&centre) {
            placements.push(centre);
        }
        placements
    }

    /// `count` placements in the range, the same for the same seed (and name): a Latin
    /// hypercube, so each of x, y and yaw has one placement in each `count`-th of its range
    /// (5 placements cover the yaw range in fifths rather than clustering).
    pub fn placements(&self, count: usize, seed: u64) -> Vec<Placement> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ name_hash(&self.name));
        let strata = |rng: &mut ChaCha8Rng| {
            let mut order: Vec<usize> = (0..count).collect();
            order.shuffle(rng);
            order
        };
        let (xs, ys, yaws) = (strata(&mut rng), strata(&mut rng), strata(&mut rng));
        let n = count as f64;
        let draw = |range: [f64; 2], stratum: usize, rng: &mut ChaCha8Rng| {
            let within: f64 = rng.random();
            (range[0] + (range[1] - range[0]) * (stratum as f64 + within) / n).min(range[1])
        };
        (0..count)
            .map(|i| Placement {
                x_m: draw(self.x_m, xs[i], &mut rng),
                y_m: draw(self.y_m, ys[i], &mut rng),
                yaw_rad: draw(self.yaw_deg, yaws[i], &mut rng).to_radians(),
            })
            .collect()
    }

    /// Whether `placement` is inside the range (yaw compared in degrees, to 1e-9).
    pub fn contains(&self, placement: &Placement) -> bool {
        let inside = |r: [f64; 2], v: f64| v >= r[0] - 1e-9 && v <= r[1] + 1e-9;
        inside(self.x_m, placement.x_m)
            && inside(self.y_m, placement.y_m)
            && inside(self.yaw_deg, placement.yaw_rad.to_degrees())
    }

    fn spec_at(&self, placement: &Placement) -> ObjectSpec {
        ObjectSpec {
            shape: self.shape.clone(),
            mass_kg: self.mass_kg,
            friction: self.friction,
            position_m: [placement.x_m, placement.y_m, 0.0],
            rpy_rad: [0.0, 0.0, placement.yaw_rad],
            rest_on_table: true,
        }
    }

    /// The default scene with this object at `placement`, resting on the table; named after
    /// the object.
    pub fn scene(&self, placement: &Placement) -> SceneConfig {
        SceneConfig {
            name: self.name.clone(),
            object: self.spec_at(placement),
            ..SceneConfig::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ONE: &str = r#"
[[object]]
name = "crate"
split = "train"
shape = { kind = "box", size_m = [0.3, 0.4, 0.25] }
mass_kg = 2.0
friction = 0.6
x_m = [0.45, 0.45]
y_m = [-0.03, 0.03]
yaw_deg = [-20.0, 20.0]
"#;

    #[test]
    fn the_name_hash_is_fnv1a_so_placements_stay_the_same_across_releases() {
        // FNV-1a 64 of "" and "a" (published test vectors).
        assert_eq!(name_hash(""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(name_hash("a"), 0xaf63_dc4c_8601_ec8c);
    }

    #[test]
    fn corners_of_a_range_with_a_fixed_end_are_counted_once() {
        let catalogue = Catalogue::from_toml_str(ONE, "one", Path::new(".")).expect("loads");
        let object = &catalogue.objects()[0];
        // x is fixed: 4 corners in y and yaw, and the centre.
        let placements = object.corners_and_centre();
        assert_eq!(placements.len(), 5, "{placements:?}");
        assert!(placements
            .iter()
            .all(|p| p.x_m == 0.45 && object.contains(p)));
        assert_eq!(placements[4], object.centre());
        // A fixed range gives that value every time.
        assert!(object.placements(4, 1).iter().all(|p| p.x_m == 0.45));
    }

    #[test]
    fn a_missing_field_is_placed_on_its_objects_header_line() {
        let text = format!(
            "{ONE}{}",
            ONE.replace("\"crate\"", "\"drum\"")
                .replace("mass_kg = 2.0\n", "")
        );
        let error = Catalogue::from_toml_str(&text, "two.toml", Path::new("."))
            .unwrap_err()
            .to_string();
        assert_eq!(
            error,
            "catalogue two.toml: object drum: line 12: missing field `mass_kg`"
        );
        let error = Catalogue::from_toml_str("", "empty.toml", Path::new("."))
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("empty.toml") && error.contains("object"),
            "{error}"
        );
    }
}
