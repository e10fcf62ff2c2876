//! The 3D scene of a cycle as a `foxglove.SceneUpdate`: the robot's footprint with a
//! heading arrow, the obstacle's true disc, the disc where the estimate puts it, the
//! filter's 2σ ellipse, the target. Every entity is sent every cycle (empty when its thing
//! is absent), so each replaces the last and nothing lingers.

use omnifuzz_estimator::TrackEstimate;
use serde::Serialize;
use serde_json::Value;

use super::FRAME;

/// What one cycle's scene shows; `None` draws nothing for that entity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scene {
    /// Timestamp, ns since the epoch.
    pub ns: u64,
    /// The robot `[x, y, θ]`.
    pub robot: [f64; 3],
    /// The obstacle's true centre (recorded runs only: the truth never crosses the loop).
    pub obstacle: Option<[f64; 2]>,
    /// Where the estimate puts the obstacle's centre.
    pub estimate: Option<[f64; 2]>,
    /// The filter's 2σ position ellipse (while its track is current).
    pub ellipse: Option<Ellipse>,
    /// The waypoint the robot steers to.
    pub target: Option<[f64; 2]>,
}

/// The filter's 2σ position ellipse: centre, semi-axes, orientation of the major one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ellipse {
    /// Centre (the filter's estimate), m.
    pub centre: [f64; 2],
    /// 2σ along the major and minor axes, m.
    pub semi_axes: [f64; 2],
    /// Angle of the major axis from x, rad.
    pub angle: f64,
}

impl Ellipse {
    /// The 2σ ellipse of an estimate's position block (P in state order x, ẋ, y, ẏ).
    pub fn of(e: &TrackEstimate) -> Ellipse {
        let p = &e.covariance;
        Ellipse::of_covariance([e.state[0], e.state[2]], p[(0, 0)], p[(0, 2)], p[(2, 2)])
    }

    /// The 2σ ellipse of a 4×4 covariance in row order (as `ObstacleEstimate` carries it),
    /// state order x, ẋ, y, ẏ, about `centre`; none if a term is not finite.
    pub fn of_rows(centre: [f64; 2], p: &[f64; 16]) -> Option<Ellipse> {
        let (a, b, c) = (p[0], p[2], p[10]);
        (a.is_finite() && b.is_finite() && c.is_finite() && centre.iter().all(|x| x.is_finite()))
            .then(|| Ellipse::of_covariance(centre, a, b, c))
    }

    /// The 2σ ellipse of the covariance [[a, b], [b, c]] about `centre`.
    ///
    /// ```
    /// use omnifuzz::foxglove::Ellipse;
    /// let e = Ellipse::of_covariance([1.0, 2.0], 4e-4, 0.0, 1e-4);
    /// assert!((e.semi_axes[0] - 0.04).abs() < 1e-12 && (e.semi_axes[1] - 0.02).abs() < 1e-12 && e.angle == 0.0);
    /// let tilted = Ellipse::of_covariance([0.0, 0.0], 2e-4, 1e-4, 2e-4);
    /// assert!((tilted.angle - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
    /// ```
    pub fn of_covariance(centre: [f64; 2], a: f64, b: f64, c: f64) -> Ellipse {
        // Eigen-decomposition of a symmetric 2×2 in closed form.
        let mean = 0.5 * (a + c);
        let d = (0.25 * (a - c).powi(2) + b * b).sqrt();
        let (l1, l2) = (mean + d, (mean - d).max(0.0));
        Ellipse { centre, semi_axes: [2.0 * l1.sqrt(), 2.0 * l2.sqrt()], angle: 0.5 * (2.0 * b).atan2(a - c) }
    }
}

/// The sizes the scene draws things at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// The robot's footprint radius, m.
    pub robot_radius: f64,
    /// The obstacle's radius, m.
    pub obstacle_radius: f64,
}

// The `foxglove.SceneUpdate` as typed records: an export writes one per cycle, and building
// it as a `serde_json::Value` (a map per object) cost 14× the simulation it recorded. Each
// record's fields are declared in alphabetical order, the order a `Value`'s map writes
// them, so a message's bytes are the same either way (and the live view, which takes a
// `Value`, gets the same JSON).

#[derive(Serialize)]
struct Vector3 {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Serialize)]
struct Quaternion {
    w: f64,
    x: f64,
    y: f64,
    z: f64,
}

impl Quaternion {
    /// A yaw about z (as [`super::yaw`]).
    fn yaw(theta: f64) -> Quaternion {
        Quaternion { w: (theta / 2.0).cos(), x: 0.0, y: 0.0, z: (theta / 2.0).sin() }
    }
}

#[derive(Serialize)]
struct Pose {
    orientation: Quaternion,
    position: Vector3,
}

#[derive(Serialize)]
struct Color {
    a: f64,
    b: f64,
    g: f64,
    r: f64,
}

impl Color {
    fn of([r, g, b, a]: [f64; 4]) -> Color {
        Color { a, b, g, r }
    }
}

#[derive(Serialize)]
struct Time {
    nsec: u64,
    sec: u64,
}

impl Time {
    /// As [`super::stamp`].
    fn at(ns: u64) -> Time {
        Time { nsec: ns % 1_000_000_000, sec: ns / 1_000_000_000 }
    }
}

#[derive(Serialize)]
struct Cylinder {
    bottom_scale: f64,
    color: Color,
    pose: Pose,
    size: Vector3,
    top_scale: f64,
}

#[derive(Serialize)]
struct Arrow {
    color: Color,
    head_diameter: f64,
    head_length: f64,
    pose: Pose,
    shaft_diameter: f64,
    shaft_length: f64,
}

/// No primitives of a kind (`[]`).
const NONE: [(); 0] = [];

#[derive(Serialize)]
struct Entity {
    #[serde(serialize_with = "zero_or_one")]
    arrows: Option<Arrow>,
    cubes: [(); 0],
    #[serde(serialize_with = "zero_or_one")]
    cylinders: Option<Cylinder>,
    frame_id: &'static str,
    frame_locked: bool,
    id: &'static str,
    lifetime: Time,
    lines: [(); 0],
    metadata: [(); 0],
    models: [(); 0],
    spheres: [(); 0],
    texts: [(); 0],
    timestamp: Time,
    triangles: [(); 0],
}

/// A `foxglove.SceneUpdate` of one cycle, ready to serialize.
#[derive(Serialize)]
pub struct SceneUpdate {
    deletions: [(); 0],
    entities: [Entity; 5],
}

/// An optional primitive as the array of zero or one that the schema wants.
fn zero_or_one<T: Serialize, S: serde::Serializer>(v: &Option<T>, s: S) -> Result<S::Ok, S::Error> {
    s.collect_seq(v.iter())
}

impl Geometry {
    fn disc(&self, centre: [f64; 2], size: [f64; 2], height: f64, rgba: [f64; 4], theta: f64) -> Cylinder {
        Cylinder {
            bottom_scale: 1.0,
            color: Color::of(rgba),
            pose: Pose {
                orientation: Quaternion::yaw(theta),
                position: Vector3 { x: centre[0], y: centre[1], z: height / 2.0 },
            },
            size: Vector3 { x: size[0], y: size[1], z: height },
            top_scale: 1.0,
        }
    }

    fn round(&self, centre: [f64; 2], radius: f64, height: f64, rgba: [f64; 4]) -> Cylinder {
        self.disc(centre, [2.0 * radius, 2.0 * radius], height, rgba, 0.0)
    }

    fn entity(ns: u64, id: &'static str, cylinder: Option<Cylinder>, arrow: Option<Arrow>) -> Entity {
        Entity {
            arrows: arrow,
            cubes: NONE,
            cylinders: cylinder,
            frame_id: FRAME,
            frame_locked: false,
            id,
            lifetime: Time { nsec: 0, sec: 0 },
            lines: NONE,
            metadata: NONE,
            models: NONE,
            spheres: NONE,
            texts: NONE,
            timestamp: Time::at(ns),
            triangles: NONE,
        }
    }

    /// The `foxglove.SceneUpdate` of one cycle, as JSON.
    pub fn update(&self, s: &Scene) -> Value {
        serde_json::to_value(self.scene_update(s)).expect("a scene of numbers and names serializes")
    }

    /// The `foxglove.SceneUpdate` of one cycle, to serialize (what [`Geometry::update`]
    /// gives as JSON, without building it as a `Value`).
    pub fn scene_update(&self, s: &Scene) -> SceneUpdate {
        let [x, y, theta] = s.robot;
        let heading = Arrow {
            color: Color::of([1.0, 1.0, 1.0, 1.0]),
            head_diameter: 0.08,
            head_length: 0.08,
            pose: Pose { orientation: Quaternion::yaw(theta), position: Vector3 { x, y, z: 0.12 } },
            shaft_diameter: 0.03,
            shaft_length: self.robot_radius,
        };
        let r = self.robot_radius;
        let robot = self.disc([x, y], [2.0 * r, 2.0 * r], 0.1, [0.12, 0.47, 0.71, 0.9], theta);
        let obstacle = s.obstacle.map(|c| self.round(c, self.obstacle_radius, 0.2, [0.84, 0.15, 0.16, 0.9]));
        let estimate = s.estimate.map(|c| self.round(c, self.obstacle_radius, 0.05, [1.0, 0.5, 0.05, 0.4]));
        let ellipse = s.ellipse.map(|el| {
            let size = [2.0 * el.semi_axes[0], 2.0 * el.semi_axes[1]];
            self.disc(el.centre, size, 0.01, [1.0, 0.5, 0.05, 0.6], el.angle)
        });
        let target = s.target.map(|c| self.round(c, 0.05, 0.02, [0.17, 0.63, 0.17, 1.0]));
        SceneUpdate {
            deletions: NONE,
            entities: [
                Geometry::entity(s.ns, "robot", Some(robot), Some(heading)),
                Geometry::entity(s.ns, "obstacle", obstacle, None),
                Geometry::entity(s.ns, "target", target, None),
                Geometry::entity(s.ns, "estimate", estimate, None),
                Geometry::entity(s.ns, "estimate_2sigma", ellipse, None),
            ],
        }
    }
}
