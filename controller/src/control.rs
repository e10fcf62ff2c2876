//! The controller step: from robot state, obstacle estimate and target to wheel torques.
//!
//! 1. **Reference direction** ψ: the direction of motion, blended towards the direction
//!    of the target at low speed so it is defined at rest:
//!    `ψ = atan2(v + v_b·t̂)` with `t̂` the unit vector to the target and `v_b` the blend
//!    speed. The paper leaves open what α is measured from; measuring it from the motion
//!    makes θ2 meaningful (a target "left up" is ahead-left of where the robot goes) and α a
//!    true steering command.
//! 2. **Inputs** (section 4): `R2` = distance to the target; `θ1`, `θ2` = bearings of the
//!    obstacle estimate and the target relative to ψ (convention of
//!    `omnifuzz_common::bearing`); `R12 = R1 − min(R2, target_horizon_m)`, with `R1` the
//!    distance to the obstacle plus `receding_discount_s` times the speed at which it
//!    moves away (the paper: `R1 − R2`; `ControllerConfig` says why each differs). Without an
//!    estimate the obstacle is taken as far behind (`θ1 = π`, `R12` = +∞, clamped to FA).
//!    The obstacle's position is taken where it will be *at the closest approach* (within
//!    `lookahead_s`), extrapolating both the robot and the estimate at their current
//!    velocities: the paper's robot "considering the current and previous coordinates of
//!    obstacle, will be able to detect the direction of obstacle's motion", and an obstacle
//!    closing in from the side is only dangerous where it is going. `lookahead_s = 0` uses
//!    the current position.
//! 3. `F = force_fis(R2)`, `α = angle_fis(θ1, θ2, R12)`; eq. 17 with the angle measured
//!    from ψ: `F_x = F cos(ψ+α)`, `F_y = F sin(ψ+α)`.
//! 4. `u* = (F_x/m − (b/m)ẋ, F_y/m − (b/m)ẏ, −k_d θ̇ − k_p(θ−θ₀))`: the damping `b` and the
//!    heading hold are our additions (see `ControllerConfig`); `b = 0`, `k = 0` is the
//!    paper's law.
//! 5. `u = B(x)⁻¹(u* − A(x)x)` (eq. 16), then the actuator limit, applied by scaling.

use nalgebra::Vector3;
use omnifuzz_common::bearing::{length, wrap_angle};
use omnifuzz_common::math;
use omnifuzz_common::obstacle::ObstacleState;
use omnifuzz_common::robot::{Dynamics, RobotParams, RobotState, WheelTorques};
use omnifuzz_common::scenario::{ControllerConfig, ControllerKind};
#[cfg(feature = "std")]
use omnifuzz_common::scenario::{FisRef, Scenario};

use crate::fuzzy::Fis;
#[cfg(feature = "std")]
use crate::fuzzy::{FisLoadError, FisParseError};
use omnifuzz_common::guard::{Guard, TrackMotion, Verdict};

/// Fastest an obstacle may move (its velocity less its uncertainty) and still count as
/// standing, m/s. Only a standing obstacle's route is ever clear: with a moving one's
/// counted clear too (0.5 m more room, and the guard still checking the command), the
/// soak's sentry, which turns at its walls without warning, hit the robot in 8 of 20
/// faulted 10-minute runs (seeds 11–30) against 2 without, and the sweep gained nothing
/// the detour had not (seeds 21 and 31: 99.8 % and 100 % both ways).
const STANDING_MPS: f64 = 0.1;

/// An obstacle follows the robot, for the detour, when its velocity is within 60° of the
/// command's direction.
const FOLLOWING_COS: f64 = 0.5;

/// The most uncertain velocity (σ_v, m/s) a standing obstacle may have: as sure as the
/// guard wants a turn rate's track to be (`docs/models.md`).
const SURE_SIGMA_MPS: f64 = 0.2;

/// When within [t0, t1] the relative position `a + b·t` is nearest the origin (t0 when the
/// two do not move apart or together).
fn closest_time(a: (f64, f64), b: (f64, f64), t0: f64, t1: f64) -> f64 {
    let bb = b.0 * b.0 + b.1 * b.1;
    if bb > 1e-12 { (-(a.0 * b.0 + a.1 * b.1) / bb).clamp(t0, t1) } else { t0 }
}

/// What the straight route to the target meets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Route {
    /// The obstacle, or the room it asks, or a moving obstacle.
    Blocked,
    /// Nothing: the obstacle stands clear of it (the guard is not asked).
    Clear,
}

/// The fuzzy systems' inputs of one step (logged with every cycle).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FuzzyInputs {
    /// Distance to the target, m.
    pub r2: f64,
    /// Bearing of the obstacle from ψ, rad.
    pub theta1: f64,
    /// Bearing of the target from ψ, rad.
    pub theta2: f64,
    /// Distance to the obstacle minus `r2`, m (10⁶ without an obstacle; the angle
    /// systems clamp it to FA).
    pub r12: f64,
    /// The reference direction ψ the bearings are measured from, rad (world frame).
    pub reference: f64,
}

/// Everything one controller step decided.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// What the fuzzy systems saw.
    pub inputs: FuzzyInputs,
    /// `F = force_fis(R2)`, N.
    pub force: f64,
    /// `α = angle_fis(θ1, θ2, R12)`, rad.
    pub alpha: f64,
    /// `u* = (ẍ*, ÿ*, θ̈*)`, the acceleration asked of the linearized robot.
    pub desired_accel: Vector3<f64>,
    /// `u = B(x)⁻¹(u* − A(x)x)` after the actuator limit, N·m.
    pub torques: WheelTorques,
    /// The torques had to be scaled down to the limit.
    pub saturated: bool,
    /// A fuzzy system fired no rule and answered its range midpoint.
    pub fis_defaulted: bool,
    /// The [guard](crate::guard) overrode the fuzzy command (`force` and `alpha` are then
    /// the guard's).
    pub guarded: bool,
}

/// Why a controller could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ControllerError {
    /// A scenario's relative `.fis` path, which is the scenario file's directory's, could
    /// not be loaded (say so: a copied scenario keeps paths that were right where it was).
    #[cfg(feature = "std")]
    #[error("controller.{field} = \"{given}\" is relative to the scenario file's directory ({dir})")]
    ScenarioFis {
        /// `force_fis` or `angle_fis`.
        field: &'static str,
        /// The path as the scenario gives it.
        given: String,
        /// The directory it is relative to.
        dir: String,
        /// Why it could not be loaded.
        #[source]
        source: Box<ControllerError>,
    },
    /// A `.fis` file could not be read or parsed.
    #[cfg(feature = "std")]
    #[error(transparent)]
    Fis(#[from] FisLoadError),
    /// A built-in system's text did not parse (a build defect).
    #[cfg(feature = "std")]
    #[error(transparent)]
    Parse(#[from] FisParseError),
    /// A scenario names a built-in system that does not exist.
    #[cfg(feature = "std")]
    #[error("no built-in fuzzy system '{name}' (built in: {known})")]
    UnknownBuiltin {
        /// The name asked for.
        name: String,
        /// The names there are.
        known: String,
    },
    /// A system has the wrong number of inputs or outputs for its role.
    #[error(
        "{source_name}: the {role} system needs {inputs} input(s) and 1 output, it has {got_in} and {got_out}"
    )]
    Shape {
        /// The system's file or built-in name.
        source_name: crate::fuzzy::spec::Name,
        /// "force" or "angle".
        role: &'static str,
        /// Inputs the role takes ("1 or 2").
        inputs: &'static str,
        /// Inputs it has.
        got_in: usize,
        /// Outputs it has.
        got_out: usize,
    },
}

/// The controller, with the two fuzzy systems loaded.
#[derive(Debug, Clone)]
pub struct Controller {
    force_fis: Fis,
    angle_fis: Fis,
    params: RobotParams,
    /// Eq. 16's constants for `params` (set when built).
    dynamics: Dynamics,
    config: ControllerConfig,
    target: [f64; 2],
    heading: f64,
    obstacle_radius_m: f64,
    /// Built from `config.guard` with the robot and the force system's range.
    guard: Option<Guard>,
    /// The speed the law drives at far from the target and any obstacle, m/s: the force
    /// system's far answer over the damping (set when built).
    cruise: f64,
}

/// `inputs` are the input counts the role takes, `shown` them as a message says them.
fn check_shape(
    fis: &Fis,
    role: &'static str,
    inputs: &[usize],
    shown: &'static str,
) -> Result<(), ControllerError> {
    if !inputs.contains(&fis.num_inputs()) || fis.num_outputs() != 1 {
        return Err(ControllerError::Shape {
            source_name: fis.spec().name.clone(),
            role,
            inputs: shown,
            got_in: fis.num_inputs(),
            got_out: fis.num_outputs(),
        });
    }
    Ok(())
}

/// Builds a [`Controller`] from its two systems; everything else has the defaults of
/// `ControllerConfig` and `RobotParams` until set, and the systems' shapes are checked
/// when it is built.
#[derive(Debug, Clone)]
pub struct ControllerBuilder(Controller);

impl ControllerBuilder {
    /// The robot being controlled.
    pub fn robot(mut self, params: RobotParams) -> Self {
        self.0.params = params;
        self
    }

    /// The control law's settings (damping, heading hold, look-ahead, degraded modes).
    pub fn config(mut self, config: ControllerConfig) -> Self {
        self.0.config = config;
        self
    }

    /// Where to go, m.
    pub fn target(mut self, target: [f64; 2]) -> Self {
        self.0.target = target;
        self
    }

    /// The heading to hold, rad.
    pub fn heading(mut self, heading: f64) -> Self {
        self.0.heading = heading;
        self
    }

    /// The obstacle's radius, m (the potential field keeps its distance to its edge).
    pub fn obstacle_radius(mut self, radius_m: f64) -> Self {
        self.0.obstacle_radius_m = radius_m;
        self
    }

    /// The controller, if the systems have the shapes their roles need (force: 1 input,
    /// R2, as Table 2 has it, or 2, R2 and R12; angle: 3; one output each).
    pub fn build(self) -> Result<Controller, ControllerError> {
        check_shape(&self.0.force_fis, "force", &[1, 2], "1 or 2")?;
        check_shape(&self.0.angle_fis, "angle", &[3], "3")?;
        let mut c = self.0;
        c.dynamics = c.params.dynamics();
        let mut far = [0.0];
        let _ = c.force_fis.evaluate(&[10.0, 1e6][..c.force_fis.num_inputs()], &mut far);
        c.cruise = if c.config.damping > 0.0 { (far[0] / c.config.damping).max(0.1) } else { 1.0 };
        // The guard's full force is the most the force system can answer.
        let full_force = c.force_fis.spec().outputs[0].range.1;
        c.guard = c.config.guard.map(|g| {
            Guard::new(
                g,
                c.params.radius_m + c.obstacle_radius_m,
                c.params.mass_kg,
                c.config.damping,
                full_force,
            )
        });
        Ok(c)
    }
}

impl Controller {
    /// Starts a controller from its force system (Table 2) and angle system (Table 3).
    pub fn builder(force_fis: Fis, angle_fis: Fis) -> ControllerBuilder {
        ControllerBuilder(Controller {
            force_fis,
            angle_fis,
            params: RobotParams::default(),
            dynamics: RobotParams::default().dynamics(),
            config: ControllerConfig::default(),
            target: [0.0, 0.0],
            heading: 0.0,
            obstacle_radius_m: 0.3,
            guard: None,
            cruise: 0.7,
        })
    }

    /// The controller of a scenario: its systems (built in, or files relative to the
    /// scenario), robot, settings, target and start heading.
    #[cfg(feature = "std")]
    pub fn from_scenario(s: &Scenario) -> Result<Controller, ControllerError> {
        let (force, angle) = Controller::systems_of(s)?;
        Controller::builder(force, angle)
            .robot(s.robot.params)
            .config(s.controller.clone())
            .target(s.target.first())
            .heading(s.robot.theta)
            .obstacle_radius(s.obstacle.radius_m)
            .build()
    }

    /// A scenario's force and angle systems, loaded as [`Controller::from_scenario`] loads
    /// them (a relative `.fis` path from the scenario's directory).
    #[cfg(feature = "std")]
    pub fn systems_of(s: &Scenario) -> Result<(Fis, Fis), ControllerError> {
        let load = |field: &'static str, r: &FisRef| {
            crate::systems::load(&s.resolve(r)).map_err(|e| match (r, &s.base_dir) {
                (FisRef::File(p), Some(dir)) if p.is_relative() => ControllerError::ScenarioFis {
                    field,
                    given: p.display().to_string(),
                    dir: dir.display().to_string(),
                    source: Box::new(e),
                },
                _ => e,
            })
        };
        Ok((load("force_fis", &s.controller.force_fis)?, load("angle_fis", &s.controller.angle_fis)?))
    }

    /// The control law's settings.
    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }

    /// The section-4 inputs for a robot state and an obstacle position (if known), with
    /// the builder's target.
    pub fn fuzzy_inputs(&self, robot: &RobotState, obstacle: Option<ObstacleState>) -> FuzzyInputs {
        self.fuzzy_inputs_to(self.target, robot, obstacle)
    }

    /// The section-4 inputs on the way to `target`.
    fn fuzzy_inputs_to(
        &self,
        target: [f64; 2],
        robot: &RobotState,
        obstacle: Option<ObstacleState>,
    ) -> FuzzyInputs {
        let (dx, dy) = (target[0] - robot.x, target[1] - robot.y);
        let r2 = length(dx, dy);
        let (tx, ty) = if r2 > 1e-12 { (dx / r2, dy / r2) } else { (0.0, 0.0) };
        let vb = self.config.reference_blend_speed;
        let (rx, ry) = (robot.vx + vb * tx, robot.vy + vb * ty);
        let (reference, ahead) = if rx == 0.0 && ry == 0.0 {
            (robot.theta, math::sin_cos(robot.theta))
        } else {
            (math::atan2(ry, rx), (ry, rx))
        };
        // A bearing from ψ as one atan2 of (ψ̂ × v, ψ̂ · v), with no angle subtracted and
        // wrapped; −π (behind, exactly) is π, as `wrap_angle` has it.
        let bearing = |(vx, vy): (f64, f64)| {
            let (sy, sx) = ahead;
            let b = math::atan2(sx * vy - sy * vx, sx * vx + sy * vy);
            if b > -core::f64::consts::PI { b } else { core::f64::consts::PI }
        };
        let theta2 = if r2 > 1e-12 { bearing((dx, dy)) } else { 0.0 };
        let (theta1, r12) = match obstacle {
            Some(ObstacleState { x: ox, y: oy, vx: ovx, vy: ovy }) => {
                let (px, py) = (ox - robot.x, oy - robot.y);
                let (wx, wy) = (ovx - robot.vx, ovy - robot.vy);
                let t = closest_time((px, py), (wx, wy), 0.0, self.config.lookahead_s);
                let (qx, qy) = (px + wx * t, py + wy * t);
                // An obstacle moving away is at its closest now (t = 0); it counts as
                // farther by how fast it leaves, so that one keeping pace beside the robot
                // or falling behind does not hold it in "near".
                let d = length(px, py);
                let receding = if d > 1e-9 { ((px * wx + py * wy) / d).max(0.0) } else { 0.0 };
                let r1 = length(qx, qy) + self.config.receding_discount_s * receding;
                (bearing((qx, qy)), r1 - r2.min(self.config.target_horizon_m))
            }
            // Far beyond any R12 range (the systems clamp it to FA), and printable in a log.
            None => (core::f64::consts::PI, 1e6),
        };
        FuzzyInputs { r2, theta1, theta2, r12, reference }
    }

    /// One control step; `obstacle` is the estimate, if there is one.
    pub fn step(&self, robot: &RobotState, obstacle: Option<ObstacleState>) -> ControlOutput {
        self.step_with_margin(robot, obstacle, 0.0)
    }

    /// A step that treats the obstacle as `margin` metres nearer than it is (R12 lowered),
    /// for when its position is only extrapolated.
    pub fn step_with_margin(
        &self,
        robot: &RobotState,
        obstacle: Option<ObstacleState>,
        margin: f64,
    ) -> ControlOutput {
        self.step_to(self.target, robot, obstacle, TrackMotion::default(), margin)
    }

    /// A step on the way to `target` instead of the builder's: the waypoint the frame
    /// names, so that the route is the plant's alone and a restarted controller needs no
    /// memory of it. `motion` is what the guard knows of the obstacle's turning.
    pub fn step_to(
        &self,
        target: [f64; 2],
        robot: &RobotState,
        obstacle: Option<ObstacleState>,
        motion: TrackMotion,
        margin: f64,
    ) -> ControlOutput {
        let mut inputs = self.fuzzy_inputs_to(target, robot, obstacle);
        if obstacle.is_some() {
            inputs.r12 -= margin;
        }
        if self.config.kind == ControllerKind::PotentialField {
            return self.potential_field_step(target, robot, obstacle, margin, inputs);
        }
        // A clear route is seen as no obstacle, and needs no guard: the guard's prediction
        // holds the command for its horizon and so drives through the target, where this
        // one stops.
        let route = obstacle
            .map_or(Route::Blocked, |o| self.route_past(target, robot, &o, motion.velocity_sigma, margin));
        if route != Route::Blocked {
            inputs.r12 = 1e6;
        }
        let mut f = [0.0];
        let mut a = [0.0];
        // Inputs are finite by construction and the shapes were checked at load, so the
        // evaluations cannot fail; a defaulted output is reported, not hidden.
        let r12 = inputs.r12.min(1e6);
        let force_inputs = [inputs.r2, r12];
        let fd = self
            .force_fis
            .evaluate(&force_inputs[..self.force_fis.num_inputs()], &mut f)
            .map(|e| e.any_defaulted())
            .unwrap_or(true);
        let ad = self
            .angle_fis
            .evaluate(&[inputs.theta1, inputs.theta2, r12], &mut a)
            .map(|e| e.any_defaulted())
            .unwrap_or(true);
        let (mut force, mut alpha) = (f[0], a[0]);
        let dir = wrap_angle(inputs.reference + alpha);
        let (mut ux, mut uy) = (math::cos(dir), math::sin(dir));
        let mut guarded = false;
        if let (Some(guard), Some(o), Route::Blocked) = (&self.guard, obstacle, route) {
            // The guard first: an unsafe command is overridden. A safe one heading away
            // from the target may give way to the detour, if that is nearer the target's.
            if let Verdict::Steer { direction, force: f, .. } =
                guard.check(robot, &o, motion, margin, (ux, uy), force)
            {
                ((ux, uy), force, guarded) = (direction, f, true);
                alpha = if f > 0.0 { wrap_angle(math::atan2(uy, ux) - inputs.reference) } else { 0.0 };
            } else if let Some(toward) = self.detour_wanted(target, robot, &o, (ux, uy), force)
                && let Verdict::Steer { direction, .. } =
                    guard.detour(robot, &o, motion, margin, toward, force)
                && direction.0 * toward.0 + direction.1 * toward.1 > ux * toward.0 + uy * toward.1
            {
                ((ux, uy), guarded) = (direction, true);
                alpha = wrap_angle(math::atan2(uy, ux) - inputs.reference);
            }
        }
        let m = self.params.mass_kg;
        let b = self.config.damping;
        let desired_accel = Vector3::new(
            (force * ux - b * robot.vx) / m,
            (force * uy - b * robot.vy) / m,
            self.heading_accel(robot),
        );
        let raw = self.linearize(robot, &desired_accel);
        let (torques, saturated) = self.params.saturate(&raw);
        ControlOutput {
            inputs,
            force,
            alpha,
            desired_accel,
            torques,
            saturated,
            fis_defaulted: fd || ad,
            guarded,
        }
    }

    /// The target's direction (a unit vector) when the command (force `force` along the
    /// unit vector `u`) heads more than `detour_deg` away from it and the obstacle `o`
    /// follows the robot (its velocity within 60° of the command's), for the guard's
    /// detour. An obstacle crossing the route the robot backs away from is left to the
    /// law: the soak's sentry, turning at its walls, hit a robot that detoured round it
    /// (seeds 12 and 21 of 20).
    fn detour_wanted(
        &self,
        target: [f64; 2],
        robot: &RobotState,
        o: &ObstacleState,
        u: (f64, f64),
        force: f64,
    ) -> Option<(f64, f64)> {
        let g = self.guard.as_ref()?.config();
        let (dx, dy) = (target[0] - robot.x, target[1] - robot.y);
        let r2 = length(dx, dy);
        let speed = length(o.vx, o.vy);
        let follows = speed > STANDING_MPS && o.vx * u.0 + o.vy * u.1 >= FOLLOWING_COS * speed;
        if g.detour_deg >= 180.0 || force <= 0.0 || r2 < 1e-9 || !follows {
            return None;
        }
        let toward = (dx / r2, dy / r2);
        (u.0 * toward.0 + u.1 * toward.1 < math::cos(g.detour_deg.to_radians())).then_some(toward)
    }

    /// What the straight route to `target` meets of the obstacle `o` (see
    /// `ControllerConfig::clear_route_m`): over the next `lookahead_s`, the robot at its
    /// cruise speed along the route and at rest once there, the obstacle on its velocity
    /// (its velocity, within its uncertainty `velocity_sigma` of zero, taken as zero);
    /// clear when the obstacle is standing ([`STANDING_MPS`]) and the closest approach
    /// leaves `clear_route_m` + `margin` edge to edge. Both pieces of that motion are
    /// straight lines relative to each other, so the closest approach of each is in
    /// closed form.
    fn route_past(
        &self,
        target: [f64; 2],
        robot: &RobotState,
        o: &ObstacleState,
        velocity_sigma: f64,
        margin: f64,
    ) -> Route {
        let horizon = self.config.lookahead_s;
        let needed = self.params.radius_m + self.obstacle_radius_m + self.config.clear_route_m + margin;
        if !needed.is_finite() || !velocity_sigma.is_finite() {
            return Route::Blocked;
        }
        // A velocity within its uncertainty of zero is taken as zero: a parked obstacle's
        // estimate wanders by a few cm/s (the EKF's random-acceleration model never lets
        // σ_v settle at 0), and 3 s of that would bring it onto a target beside it; that
        // wander is the uncertainty itself, so it asks for no more room.
        let speed = length(o.vx, o.vy);
        let keep = if speed > velocity_sigma { 1.0 - velocity_sigma / speed } else { 0.0 };
        // A young track (a restarted estimator's starts at rest, σ_v 1 m/s) is within its
        // uncertainty of anything: unknown, not standing.
        if speed * keep > STANDING_MPS || velocity_sigma > SURE_SIGMA_MPS {
            return Route::Blocked;
        }
        let o = ObstacleState { vx: o.vx * keep, vy: o.vy * keep, ..*o };
        let (dx, dy) = (target[0] - robot.x, target[1] - robot.y);
        let r2 = length(dx, dy);
        let arrive = r2 / self.cruise;
        let (ux, uy) = if r2 > 1e-9 { (dx / r2 * self.cruise, dy / r2 * self.cruise) } else { (0.0, 0.0) };
        // Closest distance of `a + b·t` over [t0, t1].
        let closest = |a: (f64, f64), b: (f64, f64), t0: f64, t1: f64| {
            let t = closest_time(a, b, t0, t1);
            length(a.0 + b.0 * t, a.1 + b.1 * t)
        };
        let driving =
            closest((o.x - robot.x, o.y - robot.y), (o.vx - ux, o.vy - uy), 0.0, arrive.min(horizon));
        let there = if arrive < horizon {
            closest((o.x - target[0], o.y - target[1]), (o.vx, o.vy), arrive, horizon)
        } else {
            f64::INFINITY
        };
        if driving.min(there) >= needed { Route::Clear } else { Route::Blocked }
    }

    /// The potential field's step: its acceleration, then the same heading hold, feedback
    /// linearization and actuator limit as the fuzzy law. `force` and `alpha` report the
    /// command as the fuzzy law would have: the force `m·|a|` and its angle from ψ.
    fn potential_field_step(
        &self,
        target: [f64; 2],
        robot: &RobotState,
        obstacle: Option<ObstacleState>,
        margin: f64,
        inputs: FuzzyInputs,
    ) -> ControlOutput {
        let radii = self.params.radius_m + self.obstacle_radius_m + margin;
        let field = crate::potential::PotentialField::new(self.config.potential_field, radii);
        let (ax, ay) = field.acceleration(robot, target, obstacle);
        let desired_accel = Vector3::new(ax, ay, self.heading_accel(robot));
        let raw = self.linearize(robot, &desired_accel);
        let (torques, saturated) = self.params.saturate(&raw);
        let alpha =
            if ax == 0.0 && ay == 0.0 { 0.0 } else { wrap_angle(math::atan2(ay, ax) - inputs.reference) };
        ControlOutput {
            inputs,
            force: self.params.mass_kg * length(ax, ay),
            alpha,
            desired_accel,
            torques,
            saturated,
            fis_defaulted: false,
            guarded: false,
        }
    }

    /// `u = B(x)⁻¹(u* − A(x)x)` (eq. 16), or no torque if the robot's B(x) is singular.
    fn linearize(&self, robot: &RobotState, desired: &Vector3<f64>) -> WheelTorques {
        self.dynamics.torques(robot, desired).unwrap_or_else(Vector3::zeros)
    }

    /// θ̈* of the heading hold.
    fn heading_accel(&self, robot: &RobotState) -> f64 {
        -self.config.heading_kd * robot.omega
            - self.config.heading_kp * wrap_angle(robot.theta - self.heading)
    }

    /// Brings the robot to rest (the same braking law as the plant's safe stop).
    pub fn stop(&self, robot: &RobotState, period: f64) -> WheelTorques {
        self.params.brake(robot, self.config.stop_decel, period)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::systems;
    use omnifuzz_common::scenario::FisRef;

    fn controller(config: ControllerConfig) -> Controller {
        let force = systems::load(&config.force_fis).unwrap();
        let angle = systems::load(&config.angle_fis).unwrap();
        Controller::builder(force, angle).config(config).target([10.0, 0.0]).build().unwrap()
    }

    /// The robot at the origin, moving towards the target at (10, 0).
    fn moving() -> RobotState {
        RobotState { vx: 0.7, ..Default::default() }
    }

    #[test]
    fn r12_compares_with_the_target_no_farther_than_the_horizon() {
        let paper = ControllerConfig {
            target_horizon_m: f64::INFINITY,
            receding_discount_s: 0.0,
            lookahead_s: 10.0,
            ..Default::default()
        };
        let ours = ControllerConfig { target_horizon_m: 1.0, ..paper.clone() };
        // Standing still 4 m off the path, halfway: never nearer than 4 m.
        let beside = ObstacleState { x: 5.0, y: 4.0, vx: 0.0, vy: 0.0 };
        let r1 = {
            let i = controller(paper.clone()).fuzzy_inputs(&moving(), Some(beside));
            i.r12 + i.r2
        };
        assert!((r1 - 4.0).abs() < 1e-9, "the closest approach is abeam: {r1}");
        assert!((controller(paper).fuzzy_inputs(&moving(), Some(beside)).r12 - (4.0 - 10.0)).abs() < 1e-9);
        assert!((controller(ours.clone()).fuzzy_inputs(&moving(), Some(beside)).r12 - 3.0).abs() < 1e-9);
        // Near the target the two readings agree.
        let near = RobotState { x: 9.5, ..moving() };
        let c = ObstacleState { x: 9.5, y: 2.0, ..beside };
        let a = controller(ours).fuzzy_inputs(&near, Some(c));
        assert!((a.r12 - (2.0 - 0.5)).abs() < 1e-9, "{a:?}");
    }

    #[test]
    fn an_obstacle_moving_away_counts_as_farther_and_one_closing_in_is_seen_where_it_will_be() {
        let config = ControllerConfig {
            target_horizon_m: 1.0,
            receding_discount_s: 2.0,
            lookahead_s: 3.0,
            ..Default::default()
        };
        let k = controller(config);
        let behind = |vx: f64| ObstacleState { x: -2.0, y: 0.0, vx, vy: 0.0 };
        // Falling behind at 0.3 m/s relative: 2 m + 2 s × 0.3 m/s.
        let leaving = k.fuzzy_inputs(&moving(), Some(behind(0.4)));
        assert!((leaving.r12 - (2.0 + 0.6 - 1.0)).abs() < 1e-9, "{leaving:?}");
        // Catching up at 0.5 m/s relative, 1 m to the left: seen abeam, where it will pass.
        let catching = k.fuzzy_inputs(&moving(), Some(ObstacleState { x: -1.0, y: 1.0, vx: 1.2, vy: 0.0 }));
        assert!((catching.r12 - (1.0 - 1.0)).abs() < 1e-9, "{catching:?}");
        assert!(
            (catching.theta1 - std::f64::consts::FRAC_PI_2).abs() < 1e-9,
            "abeam on the left: {catching:?}"
        );
        // Without a track there is nothing to avoid.
        let none = k.fuzzy_inputs(&moving(), None);
        assert_eq!((none.theta1, none.r12), (std::f64::consts::PI, 1e6));
    }

    #[test]
    fn a_force_system_may_read_r12_too() {
        // A two-input force system: the paper's R2 terms, and full force whatever R2 while
        // the obstacle is near (so a robot creeping up to its target can still get away).
        let text = systems::builtin("force-v1").unwrap().replace("NumInputs=1", "NumInputs=2").replace(
            "[Output1]",
            "[Input2]\nName='R12'\nRange=[-10 10]\nNumMFs=2\nMF1='N':'trapmf',[-10 -10 0 2]\nMF2='FA':'trapmf',[0 2 10 10]\n\n[Output1]",
        );
        let rules = "[Rules]\n1 2, 1 (1) : 1\n2 2, 2 (1) : 1\n3 2, 3 (1) : 1\n4 2, 4 (1) : 1\n1 1, 4 (1) : 1\n2 1, 4 (1) : 1\n3 1, 4 (1) : 1\n4 1, 4 (1) : 1\n";
        let text = text.replace("NumRules=4", "NumRules=8");
        let text = format!("{}{rules}", &text[..text.find("[Rules]").unwrap()]);
        let force = crate::fuzzy::Fis::from_fis_str(&text, "force2").unwrap();
        let angle = systems::load(&FisRef::Builtin("angle".into())).unwrap();
        let k = Controller::builder(force, angle).target([10.0, 0.0]).build().unwrap();
        let creeping = RobotState { x: 9.9, vx: 0.05, ..Default::default() };
        let free = k.step(&creeping, None);
        let threatened = k.step(&creeping, Some(ObstacleState { x: 10.2, y: 0.6, vx: 0.0, vy: -0.8 }));
        assert!(free.force < 2.0 && threatened.force > 12.0, "{} {}", free.force, threatened.force);
        // Three inputs is no force system.
        let angle_as_force = systems::load(&FisRef::Builtin("angle".into())).unwrap();
        let err =
            Controller::builder(angle_as_force.clone(), angle_as_force).build().unwrap_err().to_string();
        assert!(err.contains("1 or 2 input(s)"), "{err}");
    }

    #[test]
    fn a_route_that_clears_the_obstacle_sees_no_obstacle_and_one_it_meets_does() {
        let k = controller(ControllerConfig { clear_route_m: 0.2, ..Default::default() });
        let robot = moving();
        let at_rest = |x, y| ObstacleState { x, y, vx: 0.0, vy: 0.0 };
        let clear =
            |o: ObstacleState, sigma| k.route_past([10.0, 0.0], &robot, &o, sigma, 0.0) != Route::Blocked;
        // Parked 0.9 m beyond a target 2 m ahead: the robot stops before it (0.35 m of
        // edge clearance, 0.2 asked) — but not with the target 0.7 m from it.
        let near = RobotState { x: 8.0, ..robot };
        assert!(k.route_past([10.0, 0.0], &near, &at_rest(10.9, 0.0), 0.0, 0.0) != Route::Blocked);
        assert_eq!(k.route_past([10.0, 0.0], &near, &at_rest(10.7, 0.0), 0.0, 0.0), Route::Blocked);
        // On the route, or beside it within the radii and the clearance: in the way.
        assert!(!clear(at_rest(1.5, 0.0), 0.0));
        assert!(!clear(at_rest(1.5, 0.7), 0.0));
        assert!(clear(at_rest(1.5, 0.8), 0.0));
        // A moving obstacle never leaves the route clear, on its way through the route or
        // gone past it: its next turn is not foreseen.
        let crosser = ObstacleState { x: 1.4, y: 1.4, vx: 0.0, vy: -0.7 };
        assert!(!clear(crosser, 0.0));
        assert!(!clear(ObstacleState { y: -1.4, ..crosser }, 0.0));
        assert!(!clear(ObstacleState { x: 5.0, y: 9.0, vx: 0.3, vy: 0.0 }, 0.0), "far, moving");
        // A young track (a restarted estimator's: at rest, σ_v 1 m/s) is not known to stand.
        assert!(clear(at_rest(1.5, 0.8), 0.2));
        assert!(!clear(at_rest(1.5, 0.8), 0.3));
        // A velocity within its uncertainty of zero is zero: an estimate creeping at
        // 0.15 m/s is a mover when it is sure, a standing obstacle when σ_v is 0.1 m/s.
        let creeping = ObstacleState { vx: 0.0, vy: -0.15, ..at_rest(2.0, 1.5) };
        assert!(!clear(creeping, 0.0));
        assert!(clear(creeping, 0.1));
        assert!(!clear(creeping, f64::INFINITY), "no number is no trust");
        // Off (`inf`), nothing is ever clear, and the law reads the obstacle as it is.
        let off = controller(ControllerConfig { clear_route_m: f64::INFINITY, ..Default::default() });
        assert_eq!(off.route_past([10.0, 0.0], &robot, &at_rest(5.0, 9.0), 0.0, 0.0), Route::Blocked);
        let o = Some(at_rest(10.9, 0.0));
        assert!(off.step(&near, o).inputs.r12 < 10.0);
        assert_eq!(k.step(&near, o).inputs.r12, 1e6, "a clear route reads as no obstacle");
    }

    #[test]
    fn the_detour_turns_a_robot_running_from_a_chaser_back_towards_its_target() {
        use omnifuzz_common::scenario::GuardConfig;
        // The target behind the robot, and between them a chaser that follows it: Table 3
        // steers straight on (the obstacle is behind), away from the target.
        let with = |detour_deg| {
            controller(ControllerConfig {
                guard: Some(GuardConfig { detour_deg, ..GuardConfig::default() }),
                ..Default::default()
            })
        };
        let robot = moving();
        let follower = ObstacleState { x: -1.8, y: 0.1, vx: 0.56, vy: 0.0 };
        let chaser = Some(follower);
        let target = [-8.0, 0.5];
        let toward = |out: &ControlOutput| {
            let dir = out.inputs.reference + out.alpha;
            let (dx, dy) = (target[0] - robot.x, target[1] - robot.y);
            (dir.cos() * dx + dir.sin() * dy) / length(dx, dy)
        };
        let step = |k: &Controller| k.step_to(target, &robot, chaser, TrackMotion::default(), 0.0);
        let (off, on) = (step(&with(180.0)), step(&with(120.0)));
        assert!(toward(&off) < -0.5 && !off.guarded, "the law runs on: {}", toward(&off));
        assert!(on.guarded && toward(&on) > toward(&off) + 0.5, "{} vs {}", toward(&on), toward(&off));
        // Only the direction is the detour's: the force is the law's.
        assert_eq!(on.force, off.force);
        // Running from the target (+x, the target behind): wanted from a follower, not from
        // an obstacle crossing the way back, a standing one, or with no force.
        let k = with(120.0);
        let wanted = |o: ObstacleState, force| k.detour_wanted(target, &robot, &o, (1.0, 0.0), force);
        assert!(wanted(follower, 14.0).is_some());
        assert!(wanted(ObstacleState { vx: 0.0, vy: 0.56, ..follower }, 14.0).is_none(), "crossing");
        assert!(wanted(ObstacleState { vx: 0.05, ..follower }, 14.0).is_none(), "standing");
        assert!(wanted(follower, 0.0).is_none(), "braking");
        // Nor when the command heads within 120° of the target.
        assert!(k.detour_wanted(target, &robot, &follower, (-0.4f64, 0.9165f64), 14.0).is_none());
    }

    #[test]
    fn the_potential_field_kind_steers_with_the_field_through_the_same_linearization() {
        let pf = ControllerConfig { kind: ControllerKind::PotentialField, ..Default::default() };
        let k = controller(pf);
        let free = k.step(&RobotState::default(), None);
        assert!(free.desired_accel.x > 0.0 && free.desired_accel.y.abs() < 1e-12, "{:?}", free.desired_accel);
        assert!(!free.fis_defaulted && free.alpha.abs() < 1e-12);
        // The torques are the linearization of its acceleration, like the fuzzy law's.
        let robot = RobotState::default();
        let raw = k.params.feedback_linearize(&robot, &free.desired_accel).unwrap();
        assert_eq!(k.params.saturate(&raw).0, free.torques);
    }
}
