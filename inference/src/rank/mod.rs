//! Ranking sampled candidates by what the executor can do with them.
//!
//! The paper has no ranking, and a diffusion sample is only a guess: BimanGrasp-style
//! pipelines fail on poses that cannot be reached or that collide. Each candidate is scored
//! from the robot model and the cloud alone (what the robot's sensors give, never the
//! simulator's truth):
//!
//! - FK of both palms: the normals opposed, each pointing toward the cloud's centroid (the
//!   palms face each other across the object), each palm's distance to the nearest cloud
//!   point (on the surface, not in the air) and which side of it the palm is on (not through
//!   the surface, inside the object);
//! - clearance above the table: each palm, and the lowest corner of each hand's collision
//!   boxes (fingers included), over the table plane — configured, or where the object seen
//!   stands: the support of `ObjectGeometry::from_cloud` (a ball's sphere bottom, since its
//!   lower half is never seen; else the cloud's lowest points);
//! - the executor's pregrasp q2 — the goal's palm backed off along its normal — solvable by
//!   IK exactly as the executor solves it ([`IkParams::pregrasp`]);
//! - the arm joints' margin to their limits;
//! - the squeeze as the executor makes it: with the fingers open (it closes them only once
//!   the palms are blocked), toward the palms' midpoint, to the first part of the hand that
//!   meets the object's solid fitted to the cloud.
//!
//! A candidate that fails a threshold is rejected with a reason stating the value and the
//! limit in their units; a non-finite sample is always rejected, and ranks last. The rest are
//! ordered by a score that rewards opposition, facing, contact and margins (palms tilted off
//! level and at different heights are measured and can be penalised, `tilt_weight` and
//! `height_gap_weight_per_m`; off as shipped). Contact is scored by the distance to the
//! nearest point seen. The distance to the fitted solid is reported
//! beside it (a palm on a face the camera does not see is far from every point seen but on
//! the solid) and not scored: scoring it lost 11 of 105 held-out trials (README). Ranking 16
//! candidates costs a few milliseconds (two IK solves of at most 150 iterations each per
//! candidate, a brute-force nearest point over the cloud, one FK of the hands).

mod config;
mod contact;
mod hands;
mod refine;

use bdg_model::grasp::ObjectGeometry;
use bdg_model::{arm_q, with_fingers_open, IkError, IkParams, RobotModel};
use nalgebra::Vector3;
use shm_schema::{validate_goal, Side, DOF, JOINT_LIMITS};

use crate::error::InferenceError;
use crate::model::Sample;

pub use config::RankConfig;
use hands::{hand_corners, HandCorner};
pub use refine::{refine_sample, refined_samples, Kept, RefineConfig, RefinedSample, Refinement};

/// Fraction of the cloud's points below the table estimate when the cloud gives no object
/// geometry (too few points, degenerate): a quantile, not the minimum, so one stray point
/// below it does not count.
pub const TABLE_QUANTILE: f64 = 0.02;

/// How far along the squeeze the hand's contact with the object is looked for, m (twice the
/// executor's squeeze travel).
const SQUEEZE_TRACE_M: f64 = 0.3;

/// What the ranking measured of one candidate, per side `[left, right]` where it is per palm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RankTerms {
    /// −(n_left · n_right): 1 when the palm normals are exactly opposed.
    pub palms_opposed_cos: f64,
    /// Cosine between each palm normal and the direction from that palm to the cloud's centroid.
    pub facing_cos: [f64; 2],
    /// Each palm's distance to the nearest cloud point, m.
    pub surface_distance_m: [f64; 2],
    /// How far that nearest point lies in front of each palm, along its normal, m (negative:
    /// behind it, the palm inside the object).
    pub surface_ahead_m: [f64; 2],
    /// Each palm's distance to the object's solid seen in the cloud (its hidden faces
    /// included), m; NaN when no solid was fitted.
    pub solid_distance_m: [f64; 2],
    /// Each palm origin's height above the table, m.
    pub palm_clearance_m: [f64; 2],
    /// The vertical component of each palm normal (0: level; the analytic grasp's palms are).
    pub palm_normal_z: [f64; 2],
    /// Height between the two palm origins, m.
    pub palm_height_gap_m: f64,
    /// The lowest corner of each hand's collision boxes above the table, m.
    pub hand_clearance_m: [f64; 2],
    /// Whether each arm can track the executor's squeeze (to the first contact and
    /// [`RankConfig::squeeze_depth_m`] past it) and then its lift
    /// ([`RankConfig::lift_height_m`]) from the goal, inside the joint limits.
    pub lift_tracked: [bool; 2],
    /// Where that path was lost: the remaining IK error, m, and how far along it, m (0 when
    /// tracked).
    pub lift_untracked_at_m: [(f64, f64); 2],
    /// Whether each arm's pregrasp IK converged (as the executor's would).
    pub pregrasp_solved: [bool; 2],
    /// Each pregrasp IK's remaining palm position error, m.
    pub pregrasp_residual_m: [f64; 2],
    /// Each pregrasp IK's remaining palm orientation error, rad.
    pub pregrasp_residual_rad: [f64; 2],
    /// How far each hand moves along the executor's squeeze (toward the palms' midpoint)
    /// before its first part — palm, finger, thumb — meets the object's solid seen in the
    /// cloud, m (infinite: it never does; NaN: no solid was fitted to the cloud).
    pub squeeze_contact_m: [f64; 2],
    /// How far each palm still is from the object's solid when that first part meets it, m:
    /// 0 when the palm itself meets it; large when a thumb or a fingertip stops the squeeze
    /// short of the face and carries the load alone (infinite: the palm's line misses the
    /// solid; NaN: no solid).
    pub palm_standoff_m: [f64; 2],
    /// Smallest distance of any arm joint to its limits, rad.
    pub joint_margin_rad: f64,
    /// Values the sampler clipped to the joint limits.
    pub clipped: usize,
}

/// One candidate with its rank.
#[derive(Debug, Clone, PartialEq)]
pub struct RankedCandidate {
    /// Its index in the samples ranked.
    pub sample: usize,
    /// Higher is better; `-inf` for a non-finite sample (never published).
    pub score: f64,
    /// The measurements (None for a non-finite sample).
    pub terms: Option<RankTerms>,
    /// Why the executor should not run it, with values and limits in their units.
    pub rejection: Option<String>,
}

impl RankedCandidate {
    /// Whether it passed every check.
    pub fn accepted(&self) -> bool {
        self.rejection.is_none()
    }
}

/// The ranking for one robot model: the hands' collision corners found once.
#[derive(Debug, Clone)]
pub struct Ranker<'a> {
    model: &'a RobotModel,
    config: RankConfig,
    hands: [Vec<HandCorner>; 2],
}

/// The cloud as the ranking uses it.
struct CloudContext<'c> {
    points: &'c [[f32; 3]],
    centroid: Vector3<f64>,
    table_z_m: f64,
    /// The object's solid as the cloud shows it (None: too few or degenerate points).
    geometry: Option<ObjectGeometry>,
}

/// The `fraction` quantile of `values` (sorted in place).
fn quantile(values: &mut [f64], fraction: f64) -> f64 {
    values.sort_by(f64::total_cmp);
    let index = ((values.len() as f64 - 1.0) * fraction).round() as usize;
    values[index.min(values.len() - 1)]
}

/// The cloud point nearest `point` (the cloud is not empty).
fn nearest_point(points: &[[f32; 3]], point: &Vector3<f64>) -> Vector3<f64> {
    let mut best = (f64::INFINITY, *point);
    for p in points {
        let p = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        let d2 = (p - point).norm_squared();
        if d2 < best.0 {
            best = (d2, p);
        }
    }
    best.1
}

/// Smallest distance of the 14 arm joints to their limits, rad.
fn arm_joint_margin_rad(q26: &[f64; DOF]) -> f64 {
    Side::BOTH
        .iter()
        .flat_map(|side| side.arm())
        .map(|j| (q26[j] - JOINT_LIMITS[j].lower_rad).min(JOINT_LIMITS[j].upper_rad - q26[j]))
        .fold(f64::INFINITY, f64::min)
}

fn side_name(side: Side) -> &'static str {
    side.prefix()
}

impl<'a> Ranker<'a> {
    /// A ranking with `config` (checked) for `model`.
    pub fn new(model: &'a RobotModel, config: RankConfig) -> Result<Self, InferenceError> {
        config.validate()?;
        Ok(Ranker {
            model,
            hands: Side::BOTH.map(|side| hand_corners(model, side)),
            config,
        })
    }

    /// Its configuration.
    pub fn config(&self) -> &RankConfig {
        &self.config
    }

    /// The robot model it predicts the executor with.
    pub fn robot(&self) -> &'a RobotModel {
        self.model
    }

    /// The table height it uses for `cloud`, m (None for an empty or non-finite cloud).
    pub fn table_z_m(&self, cloud: &[[f32; 3]]) -> Option<f64> {
        self.context(cloud).ok().map(|c| c.table_z_m)
    }

    fn context<'c>(&self, cloud: &'c [[f32; 3]]) -> Result<CloudContext<'c>, String> {
        if cloud.is_empty() {
            return Err("the cloud is empty: nothing to grasp".into());
        }
        if let Some(index) = cloud.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
            return Err(format!(
                "cloud point {index} = {:?} m is not finite",
                cloud[index]
            ));
        }
        let mut centroid = Vector3::zeros();
        for p in cloud {
            centroid += Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        }
        centroid /= cloud.len() as f64;
        let geometry = ObjectGeometry::from_cloud(cloud).ok();
        let table_z_m = match (self.config.table_z_m, &geometry) {
            (Some(z), _) => z,
            // The model crate's one reading of a cloud's support: the object stands on the
            // table. A ball's lowest visible point is well above it; its sphere's bottom is not.
            (None, Some(geometry)) => geometry.support_z_m,
            (None, None) => {
                let mut heights: Vec<f64> = cloud.iter().map(|p| p[2] as f64).collect();
                quantile(&mut heights, TABLE_QUANTILE)
            }
        };
        Ok(CloudContext {
            points: cloud,
            centroid,
            table_z_m,
            geometry,
        })
    }

    /// Measure one finite, clipped candidate.
    fn measure(&self, cloud: &CloudContext<'_>, sample: &Sample) -> RankTerms {
        let q = &sample.joints_rad;
        let mut terms = RankTerms {
            palms_opposed_cos: 0.0,
            facing_cos: [0.0; 2],
            surface_distance_m: [0.0; 2],
            surface_ahead_m: [0.0; 2],
            solid_distance_m: [f64::NAN; 2],
            palm_clearance_m: [0.0; 2],
            palm_normal_z: [0.0; 2],
            palm_height_gap_m: 0.0,
            hand_clearance_m: [0.0; 2],
            squeeze_contact_m: [f64::NAN; 2],
            palm_standoff_m: [f64::NAN; 2],
            lift_tracked: [false; 2],
            lift_untracked_at_m: [(0.0, 0.0); 2],
            pregrasp_solved: [false; 2],
            pregrasp_residual_m: [f64::INFINITY; 2],
            pregrasp_residual_rad: [f64::INFINITY; 2],
            joint_margin_rad: arm_joint_margin_rad(q),
            clipped: sample.clipped,
        };
        let mut normals = [Vector3::zeros(); 2];
        let mut palms = [Vector3::zeros(); 2];
        let params = IkParams::pregrasp();
        for side in Side::BOTH {
            let s = side.index();
            let arm = self.model.arm(side);
            let q_arm = arm_q(side, q);
            let palm = arm.palm_pose(&q_arm);
            let position = palm.translation.vector;
            let normal = palm.rotation * Vector3::z();
            normals[s] = normal;
            palms[s] = position;
            terms.palm_normal_z[s] = normal.z;
            let to_centroid = cloud.centroid - position;
            terms.facing_cos[s] = match to_centroid.try_normalize(1e-9) {
                Some(direction) => normal.dot(&direction),
                None => -1.0,
            };
            let nearest = nearest_point(cloud.points, &position);
            terms.surface_distance_m[s] = (nearest - position).norm();
            terms.surface_ahead_m[s] = (nearest - position).dot(&normal);
            terms.palm_clearance_m[s] = position.z - cloud.table_z_m;
            if let Some(geometry) = &cloud.geometry {
                terms.solid_distance_m[s] = contact::distance_bound_m(geometry, &position).abs();
            }
            let pregrasp = arm.pregrasp_pose(&q_arm, self.config.pregrasp_backoff_m);
            match arm.ik(&pregrasp, &q_arm, &params) {
                Ok(solution) => {
                    terms.pregrasp_solved[s] = true;
                    terms.pregrasp_residual_m[s] = solution.position_error_m;
                    terms.pregrasp_residual_rad[s] = solution.orientation_error_rad;
                }
                Err(IkError::Unreachable {
                    position_error_m,
                    orientation_error_rad,
                    ..
                }) => {
                    terms.pregrasp_residual_m[s] = position_error_m;
                    terms.pregrasp_residual_rad[s] = orientation_error_rad;
                }
                // A non-finite target or seed: the measured values stay infinite.
                Err(_) => {}
            }
        }
        terms.palms_opposed_cos = -normals[0].dot(&normals[1]);
        terms.palm_height_gap_m = (palms[0].z - palms[1].z).abs();
        // The hands at the goal's preshape (the table clearance: where the fingers close to;
        // an open finger that grazes the table bends), and open as the executor carries them
        // through the squeeze (what meets the object first).
        let poses = self.model.all_link_poses(&RobotModel::joint_map_26(q));
        let open_poses = self
            .model
            .all_link_poses(&RobotModel::joint_map_26(&with_fingers_open(q)));
        let midpoint = 0.5 * (palms[0] + palms[1]);
        for side in Side::BOTH {
            let s = side.index();
            let corners_at =
                |poses: &std::collections::HashMap<String, nalgebra::Isometry3<f64>>| {
                    self.hands[s]
                        .iter()
                        .filter_map(|c| {
                            poses
                                .get(&c.link)
                                .map(|pose| (pose * c.corner_in_link).coords)
                        })
                        .collect::<Vec<Vector3<f64>>>()
                };
            let corners = corners_at(&poses);
            let open_corners = corners_at(&open_poses);
            let lowest = corners
                .iter()
                .map(|corner| corner.z)
                .fold(terms.palm_clearance_m[s] + cloud.table_z_m, f64::min);
            terms.hand_clearance_m[s] = lowest - cloud.table_z_m;
            // The executor squeezes toward the midpoint; with the palms on one spot, along
            // the palm normal.
            let direction = (midpoint - palms[s])
                .try_normalize(1e-6)
                .unwrap_or(normals[s]);
            if let Some(geometry) = &cloud.geometry {
                let travel = |from: &Vector3<f64>| {
                    contact::travel_to_surface_m(geometry, from, &direction, SQUEEZE_TRACE_M)
                };
                let palm = travel(&palms[s]).unwrap_or(f64::INFINITY);
                let first = open_corners.iter().filter_map(&travel).fold(palm, f64::min);
                terms.squeeze_contact_m[s] = first;
                terms.palm_standoff_m[s] = if first.is_finite() {
                    palm - first
                } else {
                    f64::INFINITY
                };
            }
            // A hand that meets nothing (or nothing known) squeezes the executor's whole travel.
            let contact_m = terms.squeeze_contact_m[s];
            let squeeze_m = if contact_m.is_nan() {
                self.config.squeeze_max_travel_m
            } else {
                contact_m.min(self.config.squeeze_max_travel_m)
            } + self.config.squeeze_depth_m;
            let arm = self.model.arm(side);
            let q_arm = arm_q(side, q);
            let palm = arm.palm_pose(&q_arm);
            // The executor's squeeze and lift from the goal, followed inside the joint limits
            // (one arm whose wrist was clipped onto a limit may have no such path: its lift
            // never ends).
            match arm.track_squeeze_and_lift(
                &q_arm,
                &palm,
                &direction,
                squeeze_m,
                self.config.lift_height_m,
                &params,
            ) {
                Ok(_) => terms.lift_tracked[s] = true,
                Err(lost) => {
                    let error_m = match lost.error {
                        IkError::Unreachable {
                            position_error_m, ..
                        } => position_error_m,
                        _ => f64::INFINITY,
                    };
                    terms.lift_untracked_at_m[s] = (error_m, lost.at_m);
                }
            }
        }
        terms
    }

    /// The first threshold `terms` fails, as a reason with its value and limit.
    fn rejection(&self, terms: &RankTerms) -> Option<String> {
        let c = &self.config;
        let params = IkParams::pregrasp();
        for side in Side::BOTH {
            let s = side.index();
            if !terms.pregrasp_solved[s] {
                return Some(format!(
                    "the {} pregrasp (palm backed off {:.3} m) is out of reach: IK residual \
                     {:.4} m, {:.3} rad (tolerance {:.4} m, {:.3} rad)",
                    side_name(side),
                    c.pregrasp_backoff_m,
                    terms.pregrasp_residual_m[s],
                    terms.pregrasp_residual_rad[s],
                    params.position_tolerance_m,
                    params.orientation_tolerance_rad
                ));
            }
        }
        for side in Side::BOTH {
            let s = side.index();
            if !terms.lift_tracked[s] {
                let (error_m, at_m) = terms.lift_untracked_at_m[s];
                return Some(format!(
                    "the {} arm cannot follow the squeeze and the {:.3} m lift inside its joint \
                     limits: lost {:.3} m along the path with {:.4} m left (tolerance {:.4} m)",
                    side_name(side),
                    c.lift_height_m,
                    at_m,
                    error_m,
                    params.position_tolerance_m
                ));
            }
        }
        for side in Side::BOTH {
            let s = side.index();
            // Infinite only when the squeeze line was traced and met nothing (no geometry
            // leaves it NaN): the executor would squeeze its whole travel and fault.
            if terms.squeeze_contact_m[s] > c.squeeze_max_travel_m {
                return Some(format!(
                    "the {} hand meets the object nowhere along the squeeze's {:.3} m travel \
                     (first contact {:.3} m)",
                    side_name(side),
                    c.squeeze_max_travel_m,
                    terms.squeeze_contact_m[s]
                ));
            }
        }
        for side in Side::BOTH {
            let s = side.index();
            if terms.palm_clearance_m[s] < c.min_palm_clearance_m {
                return Some(format!(
                    "the {} palm is {:.3} m above the table, under the least {:.3} m",
                    side_name(side),
                    terms.palm_clearance_m[s],
                    c.min_palm_clearance_m
                ));
            }
            if terms.hand_clearance_m[s] < c.min_hand_clearance_m {
                return Some(format!(
                    "the {} hand's lowest point is {:+.3} m over the table top (least {:+.3} m)",
                    side_name(side),
                    terms.hand_clearance_m[s],
                    c.min_hand_clearance_m
                ));
            }
        }
        if terms.palms_opposed_cos < c.min_opposition_cos {
            return Some(format!(
                "the palms do not face each other: normals {:.0}° from opposed (at most {:.0}°)",
                terms.palms_opposed_cos.clamp(-1.0, 1.0).acos().to_degrees(),
                c.min_opposition_cos.acos().to_degrees()
            ));
        }
        for side in Side::BOTH {
            let s = side.index();
            if terms.facing_cos[s] < c.min_facing_cos {
                return Some(format!(
                    "the {} palm faces {:.0}° away from the object's centroid (at most {:.0}°)",
                    side_name(side),
                    terms.facing_cos[s].clamp(-1.0, 1.0).acos().to_degrees(),
                    c.min_facing_cos.acos().to_degrees()
                ));
            }
            if terms.surface_ahead_m[s] < -c.max_penetration_m {
                return Some(format!(
                    "the {} palm is {:.3} m past the surface it faces, inside the object (at \
                     most {:.3} m)",
                    side_name(side),
                    -terms.surface_ahead_m[s],
                    c.max_penetration_m
                ));
            }
            if terms.surface_distance_m[s] > c.max_surface_distance_m {
                return Some(format!(
                    "the {} palm is {:.3} m from the nearest cloud point (at most {:.3} m)",
                    side_name(side),
                    terms.surface_distance_m[s],
                    c.max_surface_distance_m
                ));
            }
        }
        if terms.joint_margin_rad < c.min_joint_margin_rad {
            return Some(format!(
                "an arm joint is {:.3} rad from its limit (least {:.3} rad)",
                terms.joint_margin_rad, c.min_joint_margin_rad
            ));
        }
        None
    }

    /// The score of measured terms (higher is better).
    fn score(&self, terms: &RankTerms) -> f64 {
        let c = &self.config;
        let facing = terms.facing_cos[0].min(terms.facing_cos[1]);
        let surface = 0.5 * (terms.surface_distance_m[0] + terms.surface_distance_m[1]);
        let clearance = terms.hand_clearance_m[0]
            .min(terms.hand_clearance_m[1])
            .clamp(0.0, c.clearance_cap_m);
        let tilt = terms.palm_normal_z[0]
            .abs()
            .max(terms.palm_normal_z[1].abs());
        terms.palms_opposed_cos + facing - c.surface_weight_per_m * surface
            + c.margin_weight_per_rad * terms.joint_margin_rad.clamp(0.0, c.margin_cap_rad)
            + c.clearance_weight_per_m * clearance
            - c.tilt_weight * tilt
            - c.height_gap_weight_per_m * terms.palm_height_gap_m
    }

    /// Rank `samples` for `cloud` (torso frame, m): accepted candidates best first, then the
    /// rejected ones best first, then the non-finite ones.
    pub fn rank(&self, cloud: &[[f32; 3]], samples: &[Sample]) -> Vec<RankedCandidate> {
        let context = self.context(cloud);
        let mut ranked: Vec<RankedCandidate> = samples
            .iter()
            .enumerate()
            .map(|(index, sample)| {
                if let Some(why) = &sample.invalid {
                    return RankedCandidate {
                        sample: index,
                        score: f64::NEG_INFINITY,
                        terms: None,
                        rejection: Some(format!("the sample is invalid: {why}")),
                    };
                }
                // A caller's unclipped or non-finite vector is refused as the executor would.
                if let Err(error) = validate_goal(&sample.joints_rad) {
                    return RankedCandidate {
                        sample: index,
                        score: f64::NEG_INFINITY,
                        terms: None,
                        rejection: Some(format!("the goal is invalid: {error}")),
                    };
                }
                match &context {
                    Ok(cloud) => {
                        let terms = self.measure(cloud, sample);
                        let score = self.score(&terms);
                        RankedCandidate {
                            sample: index,
                            // A term that came out NaN must not rank a candidate first.
                            score: if score.is_finite() {
                                score
                            } else {
                                f64::NEG_INFINITY
                            },
                            rejection: self.rejection(&terms).or_else(|| {
                                (!score.is_finite()).then(|| format!("its score is {score}"))
                            }),
                            terms: Some(terms),
                        }
                    }
                    Err(why) => RankedCandidate {
                        sample: index,
                        score: f64::NEG_INFINITY,
                        terms: None,
                        rejection: Some(why.clone()),
                    },
                }
            })
            .collect();
        // Accepted before rejected before unmeasurable; higher score first; ties keep order.
        let class = |c: &RankedCandidate| match (c.accepted(), c.terms.is_some()) {
            (true, _) => 0,
            (false, true) => 1,
            (false, false) => 2,
        };
        ranked.sort_by(|a, b| {
            class(a)
                .cmp(&class(b))
                .then(b.score.total_cmp(&a.score))
                .then(a.sample.cmp(&b.sample))
        });
        ranked
    }
}

/// Rank `samples` for `cloud` with `config` (builds a [`Ranker`]; a process ranking many
/// clouds keeps one).
pub fn rank(
    model: &RobotModel,
    cloud: &[[f32; 3]],
    samples: &[Sample],
    config: &RankConfig,
) -> Result<Vec<RankedCandidate>, InferenceError> {
    Ok(Ranker::new(model, config.clone())?.rank(cloud, samples))
}

#[cfg(test)]
mod tests;
