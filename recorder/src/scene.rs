//! EE markers of the 3-D view as `foxglove.SceneUpdate`: the task's target (a sphere), the
//! desired EE path (the planner's trajectory, `PlannerStatus::ee_desired_m`) and the actual EE
//! path (the measured tool point, `RobotState::tcp_position_m`), in the world frame.
//!
//! A path keeps a point only once it moved [`PATH_SPACING_M`] from the previous one, and at most
//! [`PATH_MAX_POINTS`] points (oldest dropped): a standing robot adds nothing and a long run
//! stays bounded, because every update carries the whole path (a viewer that seeks shows the
//! latest update only).

use foxglove::messages::{
    line_primitive, Color, LinePrimitive, Point3, Pose, Quaternion, SceneEntity, SceneUpdate,
    SpherePrimitive, Vector3,
};
use std::collections::VecDeque;

use crate::frames::{timestamp, WORLD_FRAME};

/// Minimum distance between consecutive path points, m.
pub const PATH_SPACING_M: f64 = 0.005;
/// Maximum points of a path.
pub const PATH_MAX_POINTS: usize = 2000;
/// Diameter of the target sphere, m.
const TARGET_DIAMETER_M: f64 = 0.04;
/// Path line thickness, m.
const PATH_THICKNESS_M: f64 = 0.008;

/// Entity id of the target sphere.
pub const TARGET_ID: &str = "ee_target";
/// Entity id of the desired EE path.
pub const DESIRED_PATH_ID: &str = "ee_desired_path";
/// Entity id of the actual EE path.
pub const ACTUAL_PATH_ID: &str = "ee_actual_path";

/// One spatially decimated, bounded path.
#[derive(Debug, Clone, Default)]
pub struct Path {
    points: VecDeque<[f64; 3]>,
}

impl Path {
    /// Adds `p` if it is finite and at least [`PATH_SPACING_M`] from the last point.
    pub fn push(&mut self, p: [f64; 3]) {
        if !p.iter().all(|v| v.is_finite()) {
            return;
        }
        if let Some(last) = self.points.back() {
            let d2: f64 = last.iter().zip(&p).map(|(a, b)| (a - b) * (a - b)).sum();
            if d2 < PATH_SPACING_M * PATH_SPACING_M {
                return;
            }
        }
        if self.points.len() == PATH_MAX_POINTS {
            self.points.pop_front();
        }
        self.points.push_back(p);
    }

    /// The points, oldest first.
    pub fn points(&self) -> impl Iterator<Item = &[f64; 3]> {
        self.points.iter()
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the path has no point.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

/// The markers' state: target and both paths.
#[derive(Debug, Clone, Default)]
pub struct EeMarkers {
    /// The current task's target, m.
    pub target_m: Option<[f64; 3]>,
    /// Desired EE positions.
    pub desired: Path,
    /// Measured EE positions.
    pub actual: Path,
}

fn identity_pose() -> Pose {
    Pose {
        position: Some(Vector3 {
            x: 0.0,
            y: 0.0,
            z: 0.0,
        }),
        orientation: Some(Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }),
    }
}

fn line(path: &Path, color: Color) -> LinePrimitive {
    LinePrimitive {
        r#type: line_primitive::Type::LineStrip as i32,
        pose: Some(identity_pose()),
        thickness: PATH_THICKNESS_M,
        scale_invariant: false,
        points: path
            .points()
            .map(|p| Point3 {
                x: p[0],
                y: p[1],
                z: p[2],
            })
            .collect(),
        color: Some(color),
        colors: Vec::new(),
        indices: Vec::new(),
    }
}

fn entity(id: &str, stamp_ns: u64) -> SceneEntity {
    SceneEntity {
        timestamp: Some(timestamp(stamp_ns)),
        frame_id: WORLD_FRAME.to_owned(),
        id: id.to_owned(),
        ..SceneEntity::default()
    }
}

impl EeMarkers {
    /// The scene update showing the current target and paths, stamped `stamp_ns`.
    pub fn update(&self, stamp_ns: u64) -> SceneUpdate {
        let mut entities = Vec::with_capacity(3);
        if let Some(t) = self.target_m {
            let mut e = entity(TARGET_ID, stamp_ns);
            e.spheres.push(SpherePrimitive {
                pose: Some(Pose {
                    position: Some(Vector3 {
                        x: t[0],
                        y: t[1],
                        z: t[2],
                    }),
                    ..identity_pose()
                }),
                size: Some(Vector3 {
                    x: TARGET_DIAMETER_M,
                    y: TARGET_DIAMETER_M,
                    z: TARGET_DIAMETER_M,
                }),
                color: Some(Color {
                    r: 0.9,
                    g: 0.2,
                    b: 0.2,
                    a: 0.9,
                }),
            });
            entities.push(e);
        }
        for (id, path, color) in [
            (
                DESIRED_PATH_ID,
                &self.desired,
                Color {
                    r: 0.2,
                    g: 0.5,
                    b: 1.0,
                    a: 1.0,
                },
            ),
            (
                ACTUAL_PATH_ID,
                &self.actual,
                Color {
                    r: 1.0,
                    g: 0.6,
                    b: 0.1,
                    a: 1.0,
                },
            ),
        ] {
            if path.len() >= 2 {
                let mut e = entity(id, stamp_ns);
                e.lines.push(line(path, color));
                entities.push(e);
            }
        }
        SceneUpdate {
            deletions: Vec::new(),
            entities,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_are_spaced_and_bounded() {
        let mut p = Path::default();
        for i in 0..10 {
            p.push([f64::from(i) * 0.001, 0.0, 0.0]);
        }
        assert_eq!(p.len(), 2, "points closer than the spacing are skipped");
        p.push([f64::NAN, 0.0, 0.0]);
        assert_eq!(p.len(), 2);
        for i in 0..(PATH_MAX_POINTS + 10) {
            p.push([1.0 + i as f64 * 0.01, 0.0, 0.0]);
        }
        assert_eq!(p.len(), PATH_MAX_POINTS);
    }

    #[test]
    fn update_has_target_and_paths() {
        let mut m = EeMarkers::default();
        assert!(m.update(1).entities.is_empty());
        m.target_m = Some([2.0, 0.0, 0.8]);
        for i in 0..5 {
            let x = 0.5 + f64::from(i) * 0.1;
            m.desired.push([x, 0.0, 0.9]);
            m.actual.push([x, 0.0, 0.9]);
        }
        let u = m.update(7);
        let ids: Vec<&str> = u.entities.iter().map(|e| e.id.as_str()).collect();
        assert_eq!(ids, [TARGET_ID, DESIRED_PATH_ID, ACTUAL_PATH_ID]);
        assert_eq!(u.entities[1].lines[0].points.len(), 5);
        assert!(u.entities.iter().all(|e| e.frame_id == WORLD_FRAME));
    }
}
