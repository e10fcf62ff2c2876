//! The 3D scene of a cycle as a `foxglove.SceneUpdate`: the robot's footprint with a
//! heading arrow, the obstacle's true disc, the disc where the estimate puts it, the
//! filter's 2σ ellipse, the target. Every entity is sent every cycle (empty when its thing
//! is absent), so each replaces the last and nothing lingers.

use omnifuzz_estimator::TrackEstimate;
use serde_json::{Value, json};

use super::{FRAME, stamp, yaw};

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

impl Geometry {
    fn disc(&self, centre: [f64; 2], radius: f64, height: f64, rgba: [f64; 4], theta: f64) -> Value {
        json!({
            "pose": { "position": { "x": centre[0], "y": centre[1], "z": height / 2.0 }, "orientation": yaw(theta) },
            "size": { "x": 2.0 * radius, "y": 2.0 * radius, "z": height },
            "bottom_scale": 1.0,
            "top_scale": 1.0,
            "color": { "r": rgba[0], "g": rgba[1], "b": rgba[2], "a": rgba[3] },
        })
    }

    fn entity(&self, ns: u64, id: &str, cylinders: Vec<Value>, arrows: Vec<Value>) -> Value {
        json!({
            "timestamp": stamp(ns),
            "frame_id": FRAME,
            "id": id,
            "lifetime": { "sec": 0, "nsec": 0 },
            "frame_locked": false,
            "metadata": [],
            "arrows": arrows,
            "cubes": [],
            "spheres": [],
            "cylinders": cylinders,
            "lines": [],
            "triangles": [],
            "texts": [],
            "models": [],
        })
    }

    /// The `foxglove.SceneUpdate` of one cycle.
    pub fn update(&self, s: &Scene) -> Value {
        let [x, y, theta] = s.robot;
        let heading = json!({
            "pose": { "position": { "x": x, "y": y, "z": 0.12 }, "orientation": yaw(theta) },
            "shaft_length": self.robot_radius,
            "shaft_diameter": 0.03,
            "head_length": 0.08,
            "head_diameter": 0.08,
            "color": { "r": 1.0, "g": 1.0, "b": 1.0, "a": 1.0 },
        });
        let robot = self.disc([x, y], self.robot_radius, 0.1, [0.12, 0.47, 0.71, 0.9], theta);
        let obstacle =
            s.obstacle.map(|c| self.disc(c, self.obstacle_radius, 0.2, [0.84, 0.15, 0.16, 0.9], 0.0));
        let estimate =
            s.estimate.map(|c| self.disc(c, self.obstacle_radius, 0.05, [1.0, 0.5, 0.05, 0.4], 0.0));
        let ellipse = s.ellipse.map(|el| {
            let mut d = self.disc(el.centre, 1.0, 0.01, [1.0, 0.5, 0.05, 0.6], el.angle);
            d["size"] = json!({ "x": 2.0 * el.semi_axes[0], "y": 2.0 * el.semi_axes[1], "z": 0.01 });
            d
        });
        let target = s.target.map(|c| self.disc(c, 0.05, 0.02, [0.17, 0.63, 0.17, 1.0], 0.0));
        let entities = vec![
            self.entity(s.ns, "robot", vec![robot], vec![heading]),
            self.entity(s.ns, "obstacle", obstacle.into_iter().collect(), vec![]),
            self.entity(s.ns, "target", target.into_iter().collect(), vec![]),
            self.entity(s.ns, "estimate", estimate.into_iter().collect(), vec![]),
            self.entity(s.ns, "estimate_2sigma", ellipse.into_iter().collect(), vec![]),
        ];
        json!({ "deletions": [], "entities": entities })
    }
}
