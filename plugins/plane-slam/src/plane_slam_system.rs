//! The plane SLAM system of thesis section 6.3.2 without the dataflow
//! plumbing: frames (odometry pose + depth points) go in, submaps of K
//! frames are accumulated, planes are extracted, associated and added to
//! the factor graph, and the graph is re-optimised after every submap.
//!
//! Variables are keyframes, one per submap (its last frame, the anchor),
//! and planes, each stored in the keyframe that first saw it. A frame's
//! pose is its keyframe's optimised pose composed with the odometry from
//! the keyframe to the frame; frames after the latest keyframe hang off it
//! until their own submap closes.
//!
//! Frames added with [`PlaneSlam::add_frame_with_velocity`] also carry the
//! radar's Doppler ego velocity; it is integrated between keyframes
//! ([`crate::frontend::doppler_integration`]) into a translation factor beside the
//! odometry factor, which constrains what planes cannot: motion along a
//! hallway.

use crate::backend::factor::{Factor, FactorKind, Values};
use crate::backend::factor_graph::FactorGraph;
use crate::backend::levenberg_marquardt::LevenbergMarquardt;
use crate::backend::robust_kernel::RobustKernel;
use crate::backend::solver::{GraphSolver, SolveError, SolveReport};
use crate::frontend::association::{AssociationParams, PlaneWithCentre, associate, normal_angle};
use crate::frontend::doppler_integration::{
    DopplerIntegrator, IntegrationError, IntegrationParams, VelocitySample,
};
use crate::frontend::local_map::{LocalMap, VoxelPointMap};
use crate::frontend::octree_local_map::OctreeLocalMap;
use crate::frontend::plane_extraction::{RansacParams, extract_planes};
use crate::tools::graph_export::export_graph;
use nalgebra::{Isometry3, Point3, Vector3};
use radarflow_kinds::occupancy::SensorModel;
use serde::Serialize;

/// Which [`LocalMap`] the submaps are built in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LocalMapKind {
    /// [`VoxelPointMap`]: the mean point of every hit voxel.
    VoxelPoints,
    /// [`OctreeLocalMap`]: occupied voxel centres of the mapper library's
    /// occupancy octree (free space along the rays clears transients).
    Octree,
}

impl std::str::FromStr for LocalMapKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "voxel" => Ok(Self::VoxelPoints),
            "octree" => Ok(Self::Octree),
            other => Err(format!(
                "unknown local map `{other}` (expected voxel or octree)"
            )),
        }
    }
}

/// Everything that can be tuned.
#[derive(Clone, Debug, PartialEq)]
pub struct SlamParams {
    /// Frames per submap (K).
    pub submap_frames: usize,
    /// Voxel edge of the submap, m.
    pub voxel_size: f64,
    /// The submap's map.
    pub local_map: LocalMapKind,
    /// Depth points farther than this are not used, m.
    pub max_range: f64,
    /// Plane extraction.
    pub ransac: RansacParams,
    /// Plane association.
    pub association: AssociationParams,
    /// Planes within this angle of parallel or perpendicular get a
    /// structural factor, radians.
    pub structural_angle: f64,
    /// Standard deviation of a plane observation on S^3 (tangent units).
    /// It depends on the depth source: measure it with the `plane_noise`
    /// example (LiDAR depth: 0.01, tuned on it, measured 0.017; learned
    /// radar depth: 0.046 measured).
    pub plane_sigma: f64,
    /// Standard deviation of a structural constraint (dot / cross product).
    pub structural_sigma: f64,
    /// Odometry translation standard deviation per metre travelled.
    pub odometry_translation_sigma: f64,
    /// Odometry rotation standard deviation (rad) per metre travelled.
    pub odometry_rotation_sigma: f64,
    /// Robust kernel of plane and structural factors.
    pub kernel: RobustKernel,
    /// The optimiser.
    pub solver: LevenbergMarquardt,
    /// Keep every update's graph for export.
    pub record_graphs: bool,
    /// Integration of Doppler velocities into translation factors (used
    /// by frames added with [`PlaneSlam::add_frame_with_velocity`]).
    pub doppler: IntegrationParams,
}

impl Default for SlamParams {
    fn default() -> Self {
        SlamParams {
            submap_frames: 8,
            voxel_size: 0.1,
            local_map: LocalMapKind::VoxelPoints,
            max_range: 7.5,
            ransac: RansacParams::default(),
            association: AssociationParams::default(),
            structural_angle: 5f64.to_radians(),
            plane_sigma: 0.01,
            structural_sigma: 0.02,
            odometry_translation_sigma: 0.05,
            odometry_rotation_sigma: 0.02,
            kernel: RobustKernel::Huber(1.345),
            solver: LevenbergMarquardt::default(),
            record_graphs: false,
            doppler: IntegrationParams::default(),
        }
    }
}

/// Why a frame could not be processed.
#[derive(Clone, Debug, PartialEq)]
pub enum SlamError {
    /// The optimiser failed.
    Solve(SolveError),
    /// A frame's velocity could not be integrated.
    Doppler(IntegrationError),
}

impl std::fmt::Display for SlamError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Solve(e) => write!(f, "optimisation failed: {e}"),
            Self::Doppler(e) => write!(f, "Doppler integration: {e}"),
        }
    }
}

impl std::error::Error for SlamError {}

/// A known plane.
#[derive(Clone, Debug)]
pub struct Landmark {
    /// Keyframe it is stored in (its first sighting).
    pub base: usize,
    /// Mean of its sightings' inlier centroids, in the base frame.
    pub centre: Vector3<f64>,
    /// Sightings (submaps that saw it).
    pub sightings: usize,
    /// Some inlier points of each sighting, base frame (for pictures).
    pub points: Vec<Point3<f64>>,
}

/// One plane detection of a submap and what became of it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Sighting {
    /// The submap's keyframe.
    pub keyframe: usize,
    /// The landmark it was associated with or started.
    pub plane: usize,
    /// Whether it started the landmark.
    pub new: bool,
    /// Inlier voxels.
    pub inliers: usize,
    /// In-plane extent along its principal axes, m.
    pub extent: [f64; 2],
    /// RMS distance of the inliers from the fitted plane, m.
    pub rms_distance: f64,
    /// Distance of the inlier centroid from the keyframe's sensor, m.
    pub range: f64,
    /// Angle between the plane normal and the line of sight to the
    /// centroid, rad (0: seen head-on).
    pub incidence: f64,
}

/// What one submap update did.
#[derive(Clone, Debug, Serialize)]
pub struct UpdateRecord {
    /// Keyframe added.
    pub keyframe: usize,
    /// Planes extracted from the submap.
    pub detected: usize,
    /// Of them, matched to known planes.
    pub associated: usize,
    /// Variables and factors after the update.
    pub poses: usize,
    /// Planes in the graph.
    pub planes: usize,
    /// Factors in the graph.
    pub factors: usize,
    /// Whether a Doppler translation factor joined this keyframe to the
    /// previous one.
    pub doppler_factor: bool,
    /// The solve.
    pub solve: SolveReport,
}

struct Frame {
    odometry: Isometry3<f64>,
    /// Keyframe whose pose it hangs off (None: before the first keyframe).
    keyframe: Option<usize>,
}

/// The plane SLAM system.
pub struct PlaneSlam {
    params: SlamParams,
    map: Box<dyn LocalMap + Send>,
    graph: FactorGraph,
    values: Values,
    landmarks: Vec<Landmark>,
    keyframe_odometry: Vec<Isometry3<f64>>,
    /// Frame index of each keyframe (its submap's last frame).
    keyframe_frame: Vec<usize>,
    frames: Vec<Frame>,
    pending: usize,
    updates: Vec<UpdateRecord>,
    sightings: Vec<Sighting>,
    exported: Vec<serde_json::Value>,
    /// Present once a frame came with a velocity.
    doppler: Option<DopplerIntegrator>,
    /// Whether the latest keyframe got a Doppler factor.
    doppler_added: bool,
}

const POINTS_PER_SIGHTING: usize = 300;

impl PlaneSlam {
    /// A system with the submap `params.local_map` (an octree with a
    /// voxel size it refuses falls back to the voxel point set; the plugin
    /// checks the size first).
    pub fn new(params: SlamParams) -> PlaneSlam {
        let voxel: Box<dyn LocalMap + Send> = Box::new(VoxelPointMap::new(params.voxel_size, 1));
        let map = match params.local_map {
            LocalMapKind::VoxelPoints => voxel,
            LocalMapKind::Octree => {
                match OctreeLocalMap::new(params.voxel_size, SensorModel::default()) {
                    Ok(m) => Box::new(m),
                    Err(_) => voxel,
                }
            }
        };
        PlaneSlam::with_map(params, map)
    }

    /// A system with any local map implementation.
    pub fn with_map(params: SlamParams, map: Box<dyn LocalMap + Send>) -> PlaneSlam {
        PlaneSlam {
            params,
            map,
            graph: FactorGraph::default(),
            values: Values::default(),
            landmarks: Vec::new(),
            keyframe_odometry: Vec::new(),
            keyframe_frame: Vec::new(),
            frames: Vec::new(),
            pending: 0,
            updates: Vec::new(),
            sightings: Vec::new(),
            exported: Vec::new(),
            doppler: None,
            doppler_added: false,
        }
    }

    /// Adds one frame: its odometry pose (T_odom<-sensor) and its depth
    /// points in the sensor frame. Closes and optimises a submap every
    /// `submap_frames` frames. Returns the frame's current pose estimate.
    pub fn add_frame(
        &mut self,
        odometry: Isometry3<f64>,
        points: &[Point3<f64>],
    ) -> Result<Isometry3<f64>, SlamError> {
        let r2 = self.params.max_range * self.params.max_range;
        let near: Vec<Point3<f64>> = points
            .iter()
            .filter(|p| p.coords.norm_squared() <= r2)
            .copied()
            .collect();
        self.map.insert_scan(&odometry, &near);
        self.frames.push(Frame {
            odometry,
            keyframe: self.keyframe_odometry.len().checked_sub(1),
        });
        self.pending += 1;
        if self.pending >= self.params.submap_frames.max(1) {
            self.close_submap()?;
        }
        Ok(self.frame_pose(self.frames.len() - 1))
    }

    /// Adds one frame as [`PlaneSlam::add_frame`] does, with its stamp
    /// (seconds, increasing) and the radar's ego velocity for it (sensor
    /// frame; `None` where the estimate is unusable). Between keyframes the
    /// velocities, rotated by the odometry's orientation, are integrated
    /// into a Doppler translation factor.
    pub fn add_frame_with_velocity(
        &mut self,
        odometry: Isometry3<f64>,
        points: &[Point3<f64>],
        stamp: f64,
        velocity: Option<VelocitySample>,
    ) -> Result<Isometry3<f64>, SlamError> {
        let params = self.params.doppler;
        self.doppler
            .get_or_insert_with(|| DopplerIntegrator::new(params))
            .add(stamp, odometry.rotation, velocity)
            .map_err(SlamError::Doppler)?;
        self.add_frame(odometry, points)
    }

    /// Ends the stream: a last partial submap of at least half the size is
    /// closed too.
    pub fn finish(&mut self) -> Result<(), SlamError> {
        if self.pending > 0 && 2 * self.pending >= self.params.submap_frames {
            self.close_submap()?;
        }
        Ok(())
    }

    fn frame_pose(&self, f: usize) -> Isometry3<f64> {
        let frame = &self.frames[f];
        match frame.keyframe {
            Some(k) => self.values.poses[k] * self.keyframe_odometry[k].inverse() * frame.odometry,
            None => frame.odometry,
        }
    }

    /// Each frame's pose as it was known when the frame arrived would jump
    /// at keyframes; this is the smoothed one: the optimised pose of every
    /// frame so far (T_world<-sensor; the world is the odometry frame,
    /// anchored by a prior on the first keyframe), with the keyframes'
    /// corrections (`T_opt * T_odom^-1`) interpolated over the frames
    /// between them (linear in translation, slerp in rotation).
    pub fn trajectory(&self) -> Vec<Isometry3<f64>> {
        let corrections: Vec<Isometry3<f64>> = (0..self.keyframe_frame.len())
            .map(|k| self.values.poses[k] * self.keyframe_odometry[k].inverse())
            .collect();
        (0..self.frames.len())
            .map(|f| {
                let odo = self.frames[f].odometry;
                let next = self.keyframe_frame.partition_point(|&a| a < f);
                let c = match (next.checked_sub(1), corrections.get(next)) {
                    (Some(prev), Some(c1)) => {
                        let (a0, a1) = (self.keyframe_frame[prev], self.keyframe_frame[next]);
                        let s = (f - a0) as f64 / (a1 - a0).max(1) as f64;
                        corrections[prev].lerp_slerp(c1, s)
                    }
                    (None, Some(c1)) => *c1,
                    (Some(prev), None) => corrections[prev],
                    (None, None) => Isometry3::identity(),
                };
                c * odo
            })
            .collect()
    }

    /// The planes in the world frame, with their ids (landmark indices) and
    /// centres.
    pub fn plane_map(&self) -> Vec<(u32, PlaneWithCentre)> {
        (0..self.landmarks.len())
            .map(|j| (j as u32, self.world_plane(j)))
            .collect()
    }

    /// The landmarks (base frames, points).
    pub fn landmarks(&self) -> &[Landmark] {
        &self.landmarks
    }

    /// Current variable values.
    pub fn values(&self) -> &Values {
        &self.values
    }

    /// The factor graph.
    pub fn graph(&self) -> &FactorGraph {
        &self.graph
    }

    /// The frame index of each keyframe (its submap's last frame), in
    /// keyframe order: keyframe `k` is pose variable `k`.
    pub fn keyframe_frames(&self) -> &[usize] {
        &self.keyframe_frame
    }

    /// Every plane detection so far, in order.
    pub fn sightings(&self) -> &[Sighting] {
        &self.sightings
    }

    /// One record per submap update.
    pub fn updates(&self) -> &[UpdateRecord] {
        &self.updates
    }

    /// The recorded graphs (when `record_graphs`), one JSON object each.
    pub fn exported_graphs(&self) -> &[serde_json::Value] {
        &self.exported
    }

    fn world_plane(&self, j: usize) -> PlaneWithCentre {
        let l = &self.landmarks[j];
        let t = &self.values.poses[l.base];
        PlaneWithCentre {
            plane: self.values.planes[j].transformed(t).canonical(),
            centre: (t * Point3::from(l.centre)).coords,
        }
    }

    fn factor(&self, kind: FactorKind, sigma: f64, dim: usize, kernel: RobustKernel) -> Factor {
        Factor {
            kind,
            sigmas: vec![sigma; dim],
            kernel,
        }
    }

    fn add_keyframe(&mut self, anchor_odometry: Isometry3<f64>) -> usize {
        let k = self.keyframe_odometry.len();
        if k == 0 {
            self.values.poses.push(anchor_odometry);
            let prior = self.factor(
                FactorKind::PosePrior {
                    pose: 0,
                    prior: anchor_odometry,
                },
                1e-3,
                6,
                RobustKernel::None,
            );
            self.graph.add(prior);
        } else {
            let measured = self.keyframe_odometry[k - 1].inverse() * anchor_odometry;
            let dist = measured.translation.vector.norm().max(0.1);
            self.values.poses.push(self.values.poses[k - 1] * measured);
            let p = &self.params;
            let (st, sr) = (
                p.odometry_translation_sigma * dist,
                p.odometry_rotation_sigma * dist,
            );
            self.graph.add(Factor {
                kind: FactorKind::Odometry {
                    from: k - 1,
                    to: k,
                    measured,
                },
                sigmas: vec![st, st, st, sr, sr, sr],
                kernel: RobustKernel::None,
            });
        }
        // The interval since the previous keyframe (none before the first).
        let integrated = self.doppler.as_mut().and_then(|d| d.take());
        self.doppler_added = false;
        if k > 0
            && let Some(t) = integrated
            && let Some(w) = t.sqrt_information()
        {
            self.graph.add(Factor {
                kind: FactorKind::DopplerTranslation {
                    from: k - 1,
                    to: k,
                    measured: t.displacement,
                    sqrt_information: w,
                },
                sigmas: vec![1.0; 3],
                kernel: RobustKernel::None,
            });
            self.doppler_added = true;
        }
        self.keyframe_odometry.push(anchor_odometry);
        self.keyframe_frame.push(self.frames.len() - 1);
        k
    }

    fn add_structural_factors(&mut self, j: usize) {
        let pj = self.world_plane(j);
        let (tol, sigma, kernel) = (
            self.params.structural_angle,
            self.params.structural_sigma,
            self.params.kernel,
        );
        for i in 0..j {
            let angle = normal_angle(&self.world_plane(i).plane, &pj.plane);
            let a = (i, self.landmarks[i].base);
            let b = (j, self.landmarks[j].base);
            if angle < tol {
                let f = self.factor(FactorKind::Parallel { a, b }, sigma, 3, kernel);
                self.graph.add(f);
            } else if (angle - std::f64::consts::FRAC_PI_2).abs() < tol {
                let f = self.factor(FactorKind::Perpendicular { a, b }, sigma, 1, kernel);
                self.graph.add(f);
            }
        }
    }

    fn close_submap(&mut self) -> Result<(), SlamError> {
        let Some(last) = self.frames.last() else {
            return Ok(());
        };
        let anchor_odometry = last.odometry;
        let to_anchor = anchor_odometry.inverse();
        let points: Vec<Point3<f64>> = self
            .map
            .surface_points()
            .iter()
            .map(|p| to_anchor * p)
            .collect();
        self.map.clear();
        let first_pending = self.frames.len() - self.pending;
        self.pending = 0;
        let mut ransac = self.params.ransac.clone();
        ransac.seed = ransac
            .seed
            .wrapping_add(self.keyframe_odometry.len() as u64);
        let detections = extract_planes(&points, &ransac);

        let k = self.add_keyframe(anchor_odometry);
        for f in &mut self.frames[first_pending..] {
            f.keyframe = Some(k);
        }
        let t_wk = self.values.poses[k];
        let seen: Vec<PlaneWithCentre> = detections
            .iter()
            .map(|d| PlaneWithCentre {
                plane: d.plane.transformed(&t_wk).canonical(),
                centre: (t_wk * Point3::from(d.centroid)).coords,
            })
            .collect();
        let known: Vec<PlaneWithCentre> = (0..self.landmarks.len())
            .map(|j| self.world_plane(j))
            .collect();
        let matches = associate(&seen, &known, &self.params.association);
        let (sigma, kernel) = (self.params.plane_sigma, self.params.kernel);
        let mut associated = 0;
        for (det, m) in detections.iter().zip(&matches) {
            let range = det.centroid.norm();
            let incidence = (det.plane.normal().dot(&det.centroid).abs() / range.max(1e-9))
                .min(1.0)
                .acos();
            self.sightings.push(Sighting {
                keyframe: k,
                plane: m.unwrap_or(self.landmarks.len()),
                new: m.is_none(),
                inliers: det.points.len(),
                extent: det.extent,
                rms_distance: det.rms_distance,
                range,
                incidence,
            });
            let step = (det.points.len() / POINTS_PER_SIGHTING).max(1);
            let sample = det.points.iter().step_by(step);
            match *m {
                Some(j) => {
                    associated += 1;
                    let base = self.landmarks[j].base;
                    let to_base = self.values.poses[base].inverse() * t_wk;
                    let l = &mut self.landmarks[j];
                    let c = (to_base * Point3::from(det.centroid)).coords;
                    l.centre = (l.centre * l.sightings as f64 + c) / (l.sightings + 1) as f64;
                    l.sightings += 1;
                    l.points.extend(sample.map(|p| to_base * p));
                    let f = self.factor(
                        FactorKind::PlaneObservation {
                            base,
                            pose: k,
                            plane: j,
                            measured: det.plane,
                        },
                        sigma,
                        3,
                        kernel,
                    );
                    self.graph.add(f);
                }
                None => {
                    let j = self.values.planes.len();
                    self.values.planes.push(det.plane);
                    self.landmarks.push(Landmark {
                        base: k,
                        centre: det.centroid,
                        sightings: 1,
                        points: sample.copied().collect(),
                    });
                    let f = self.factor(
                        FactorKind::PlaneObservation {
                            base: k,
                            pose: k,
                            plane: j,
                            measured: det.plane,
                        },
                        sigma,
                        3,
                        kernel,
                    );
                    self.graph.add(f);
                    self.add_structural_factors(j);
                }
            }
        }
        let start = self.params.record_graphs.then(|| self.values.clone());
        let solve = self
            .params
            .solver
            .clone()
            .solve(&self.graph, &mut self.values)
            .map_err(SlamError::Solve)?;
        if let Some(start) = start {
            self.exported
                .push(export_graph(k, &self.graph, &start, &solve));
        }
        self.updates.push(UpdateRecord {
            keyframe: k,
            detected: detections.len(),
            associated,
            poses: self.values.poses.len(),
            planes: self.values.planes.len(),
            factors: self.graph.factors.len(),
            doppler_factor: self.doppler_added,
            solve,
        });
        Ok(())
    }
}
