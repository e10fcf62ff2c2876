//! What a scenario sets of the loop's processes: the EKF, the control law (the fuzzy
//! systems or the potential field, the guard) and the plant's watchdog.

use serde::{Deserialize, Serialize};

use super::fis_ref::FisRef;

/// Extended Kalman filter settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorConfig {
    /// Acceleration spectral density of the process noise q, m²/s³. Per step the
    /// acceleration variance is q / t (so velocity diffuses by q per second).
    pub accel_psd: f64,
    /// NIS gate: a measurement with yᵀS⁻¹y above this is not fused. Default 13.8 is the
    /// chi-square 99.9% point for 2 degrees of freedom.
    pub gate_chi2: f64,
    /// Prior standard deviation of the velocity at initialization, m/s (the position
    /// prior comes from the pixel noise at the first measurement).
    pub init_velocity_sigma: f64,
    /// Coasting (no fused measurement) for longer than this makes the track "lost", s.
    pub lost_after_s: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        EstimatorConfig { accel_psd: 0.05, gate_chi2: 13.8, init_velocity_sigma: 1.0, lost_after_s: 1.0 }
    }
}

/// Which control law turns the estimate into a force.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerKind {
    /// The paper's two Mamdani systems (force, rotation angle) and eq. 17.
    #[default]
    Fuzzy,
    /// Ge & Cui's potential field (the paper's ref. [16]), the baseline.
    PotentialField,
}

impl ControllerKind {
    /// Every kind.
    pub const ALL: [ControllerKind; 2] = [ControllerKind::Fuzzy, ControllerKind::PotentialField];

    /// Its name in scenario files and reports.
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Fuzzy => "fuzzy",
            ControllerKind::PotentialField => "potential-field",
        }
    }
}

#[cfg(feature = "std")]
impl core::str::FromStr for ControllerKind {
    type Err = String;

    fn from_str(s: &str) -> Result<ControllerKind, String> {
        ControllerKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| format!("no controller kind '{s}' (fuzzy, potential-field)"))
    }
}

impl core::fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.pad(self.name())
    }
}

/// The potential field's gains (Ge & Cui 2002 with `m = n = 2`; see
/// `omnifuzz_controller::potential`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PotentialFieldConfig {
    /// α_p of the attraction to the target's position, 1/s² (the spring is 2α_p).
    pub alpha_p: f64,
    /// α_v of the attraction to the target's velocity, 1/s (the damper is 2α_v).
    pub alpha_v: f64,
    /// The speed the capped spring settles at in free space, m/s. Default: the fuzzy
    /// controller's cruise at full force (F_max / damping ≈ 0.7 m/s), so that the two are
    /// compared on how they avoid, not on how fast they drive.
    pub cruise_speed: f64,
    /// η, the strength of the repulsion, m³/s².
    pub eta: f64,
    /// ρ_0, the influence distance of the obstacle beyond the braking distance, m.
    pub influence_m: f64,
    /// a_max: the acceleration the command is limited to and braking distances assume, m/s².
    pub max_accel: f64,
}

impl Default for PotentialFieldConfig {
    fn default() -> Self {
        PotentialFieldConfig {
            alpha_p: 0.5,
            alpha_v: 1.0,
            cruise_speed: 0.7,
            eta: 0.1,
            influence_m: 1.5,
            max_accel: 1.0,
        }
    }
}

/// Controller settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// The control law: `fuzzy` (the paper's, the default) or `potential-field` (the
    /// baseline). Both get the same estimate and the same feedback linearization.
    pub kind: ControllerKind,
    /// The potential field's gains (used by `kind = "potential-field"`).
    pub potential_field: PotentialFieldConfig,
    /// The force system (paper Table 2): `builtin:force` (the default) or a `.fis` path,
    /// relative to the scenario file. (Without the standard library the systems come
    /// parsed, not named: there is no file to read.)
    pub force_fis: FisRef,
    /// The rotation-angle system (paper Table 3): `builtin:angle` (the default; also
    /// `builtin:angle-paper`, `builtin:angle-swapped`) or a `.fis` path.
    pub angle_fis: FisRef,
    /// Viscous damping the controller adds, N·s/m: u* = F/m − (b/m)·v. The paper's force
    /// law alone makes the linearized robot a frictionless double integrator that
    /// overshoots and circles the target; b = 20 gives ~0.7 m/s cruise at full force
    /// and a near-critically damped stop (F rises ~12 N/m near the target). 0 = the
    /// paper's law verbatim.
    pub damping: f64,
    /// Heading hold: θ̈* = −k_d θ̇ − k_p (θ − θ₀). The paper takes θ̈* = 0, which holds θ
    /// only while nothing saturates; this restores it after saturation. k_p, 1/s².
    pub heading_kp: f64,
    /// k_d of the heading hold, 1/s.
    pub heading_kd: f64,
    /// Below this speed the bearing reference blends from the direction of motion to the
    /// direction of the target, so the reference is defined at rest. m/s.
    pub reference_blend_speed: f64,
    /// The angle system sees the obstacle where it will be at the closest approach, at
    /// most this far ahead (0 = where it is now, as the paper's inputs read literally). s.
    pub lookahead_s: f64,
    /// Estimate older than this (in cycles, or 5 periods of wall time waiting for it):
    /// the controller answers frames itself, coasting the obstacle on the last estimate's
    /// velocity and treating it as `coast_margin_m` nearer.
    pub coast_after_cycles: u32,
    /// R12 compares the obstacle's distance with the target's, but no farther than this:
    /// `R12 = R1 − min(R2, target_horizon_m)`. The paper's R12 (`inf`) makes any obstacle
    /// nearer than a far target "near", which held the robot 45° off course for seconds;
    /// 1 m asks only "is the obstacle within a metre or two?" until the target is that near. m.
    pub target_horizon_m: f64,
    /// An obstacle moving away from the robot counts as farther by its receding speed
    /// times this (0: the paper's distance). s.
    pub receding_discount_s: f64,
    /// How much nearer a coasted obstacle is taken to be (R12 lowered), m.
    pub coast_margin_m: f64,
    /// A standing obstacle (its speed within σ_v + 0.1 m/s of zero, σ_v at most 0.2 m/s)
    /// counts as far (R12 in FA: the angle system seeks the target), and is not guarded,
    /// while the straight route to the target clears it by at least this, edge to edge,
    /// over the next `lookahead_s`: the robot driving to the target at its cruise speed
    /// and stopping there. Without this an obstacle parked beside the target holds the
    /// robot in orbit, the "turn away" and "go to the target" rules in balance. A moving
    /// obstacle is never clear: its next turn is not foreseen. `inf`: never, the law as
    /// it was (fis/README.md, ablation step 9). m.
    pub clear_route_m: f64,
    /// A lost track (the estimator had no measurement for `estimator.lost_after_s`) is
    /// still avoided for this long after it was lost: where it was, moved on at its
    /// velocity, taken nearer by `coast_margin_m` plus its velocity's σ times the time
    /// since. 0: forgotten at once, the law as it was (fis/README.md, ablation step 10). s.
    pub remember_lost_s: f64,
    /// Estimate older than this: the controller commands a stop. s.
    pub stop_after_s: f64,
    /// Deceleration of that stop, m/s².
    pub stop_decel: f64,
    /// The avoidance guard over the fuzzy law (`[controller.guard]`, on by default;
    /// `guard = false`: off, the paper's law alone). See [`GuardConfig`].
    #[serde(with = "guard_or_off")]
    pub guard: Option<GuardConfig>,
}

/// The avoidance guard: our addition, not the paper's. The fuzzy law reads the obstacle's
/// closest approach on a straight line, and an obstacle behind the robot counts as
/// harmless (Table 3 steers straight on); an obstacle that turns (the moving arm) or
/// overtakes the robot from behind defeats both. The guard predicts the next `horizon_s`
/// — the obstacle on its estimated turning path and on a straight one, the robot under
/// the force law — and when the fuzzy command's predicted clearance falls below
/// `margin_m`, steers at full force in the direction nearest the fuzzy one that keeps it.
/// It guards the fuzzy law only: the potential field (`kind = "potential-field"`) has its
/// own repulsion and runs without it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GuardConfig {
    /// How far ahead the guard looks, s. The robot (τ = m/b = 0.5 s, 0.7 m/s cruise) needs
    /// about 2 s to step a robot's width aside; beyond 3 s the turning prediction drifts
    /// with the turn-rate error and the guard holds the robot back for nothing.
    pub horizon_s: f64,
    /// Predicted clearance below which the fuzzy command is overridden, m (the guard adds
    /// half the horizon times the estimate's velocity uncertainty, ~0.13 m on a converged
    /// track).
    pub margin_m: f64,
    /// A direction the guard steers to must clear by this much more than the margin, m:
    /// steering to the least that will do rides the margin's edge, where a prediction's
    /// error (an obstacle bouncing off a wall, a restarted estimator) ends in contact.
    pub steer_extra_m: f64,
    /// Directions tried, evenly spaced round the circle.
    pub directions: u32,
    /// The obstacle's turn rate is read from its estimated velocity over this long, s
    /// (the EKF's velocity is noisy from one cycle to the next).
    pub turn_window_s: f64,
    /// A detour: when the straight route to the target is blocked, the fuzzy command heads
    /// more than this away from the target and the obstacle follows the robot (its velocity
    /// within 60° of the command's), the robot takes instead the direction
    /// nearest the target's that the guard's prediction clears by `steer_extra_m` +
    /// `detour_extra_m` more than the margin, if it is nearer the target's than the
    /// command. Table 3 answers an
    /// obstacle behind the robot with "straight on", so one chasing it, or running beside
    /// it at its speed (an escort), leads the robot away from its target for as long as
    /// it follows; this passes behind or beside it. 180: never (fis/README.md, ablation
    /// step 11). Degrees.
    pub detour_deg: f64,
    /// A detour's direction must clear by this much more than a steered one's, m. A steer
    /// answers a predicted contact and takes the least room that will do; a detour is
    /// taken for progress while the fuzzy command is safe, so it must not trade room for
    /// it: with a steer's room, case A's circling arm escorted a robot that detoured
    /// round it 0.50 m away for 10 s (the law alone passes 1.43 m away), and 4 of 40
    /// faulted soak replays touched the sentry (guard alone: 1).
    pub detour_extra_m: f64,
}

/// `[controller.guard]` as a table (on, with those settings), or `guard = false` (off) /
/// `true` (on, the defaults): a guard that is on by default must be possible to turn off.
mod guard_or_off {
    use super::GuardConfig;
    use serde::de::{self, MapAccess, Visitor};
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    // A binary format (the processor-in-the-loop link's) carries the option as an option:
    // it cannot tell a table from a boolean by looking, as TOML and JSON can.
    pub fn serialize<S: Serializer>(guard: &Option<GuardConfig>, s: S) -> Result<S::Ok, S::Error> {
        match guard {
            _ if !s.is_human_readable() => guard.serialize(s),
            Some(g) => g.serialize(s),
            None => s.serialize_bool(false),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<GuardConfig>, D::Error> {
        if d.is_human_readable() { d.deserialize_any(OnOrOff) } else { Option::deserialize(d) }
    }

    /// A visitor rather than an untagged enum, so that a table's own errors (an unknown
    /// field, a wrong type) reach the user as they are.
    struct OnOrOff;

    impl<'de> Visitor<'de> for OnOrOff {
        type Value = Option<GuardConfig>;

        fn expecting(&self, f: &mut core::fmt::Formatter) -> core::fmt::Result {
            f.write_str("a [controller.guard] table, or false (off) or true (the defaults)")
        }

        fn visit_bool<E: de::Error>(self, on: bool) -> Result<Self::Value, E> {
            Ok(on.then(GuardConfig::default))
        }

        fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<Self::Value, A::Error> {
            GuardConfig::deserialize(de::value::MapAccessDeserializer::new(map)).map(Some)
        }
    }
}

impl Default for GuardConfig {
    fn default() -> Self {
        // Chosen on 600 s runs of the moving arm across a patrol route (a star through its
        // circle) and of `soak`, under the launcher's fault mix replayed in one process
        // (`sim --chaos 4 --chaos-stall 7`), 10–20 seeds each: horizon 2 / 2.5 s, margin
        // 0.2–0.45 m, steer extra 0–0.4 m. At 2 s every setting collided on some seed; at
        // 2.5 s, 0.2 + 0.2 m was the one with none in 20 that kept the most encounters
        // (wider margins keep the robot waiting for the obstacle to go by).
        GuardConfig {
            horizon_s: 2.5,
            margin_m: 0.2,
            steer_extra_m: 0.2,
            directions: 16,
            turn_window_s: 0.25,
            // Chosen with `remember_lost_s` on sweeps of seeds 21 and 31 (90°, 120°; 3 s,
            // 6 s), never the README's seed: fis/README.md, step 11.
            detour_deg: 120.0,
            // Chosen on case A, the soak's 40 faulted replays and seed 61 (0, 0.4, 0.6 m:
            // 0.6 gained no room and lost a case); docs/navigation.md reports seed 81.
            detour_extra_m: 0.4,
        }
    }
}

impl Default for ControllerConfig {
    fn default() -> Self {
        ControllerConfig {
            kind: ControllerKind::Fuzzy,
            potential_field: PotentialFieldConfig::default(),
            #[cfg(feature = "std")]
            force_fis: FisRef::Builtin("force".into()),
            #[cfg(feature = "std")]
            angle_fis: FisRef::Builtin("angle".into()),
            #[cfg(not(feature = "std"))]
            force_fis: FisRef,
            #[cfg(not(feature = "std"))]
            angle_fis: FisRef,
            damping: 20.0,
            heading_kp: 4.0,
            heading_kd: 4.0,
            reference_blend_speed: 0.05,
            // The three below were chosen together with `fis/angle.fis` on sweeps (seeds 2
            // and 3, never the reporting seed 1); fis/README.md has the ablation.
            lookahead_s: 3.0,
            target_horizon_m: 1.0,
            receding_discount_s: 2.0,
            coast_after_cycles: 3,
            coast_margin_m: 0.5,
            // The three below were chosen on sweeps of seeds 21 and 31 with every family
            // (fis/README.md, steps 8–11; docs/navigation.md reports seed 81..
            clear_route_m: 0.2,
            remember_lost_s: 6.0,
            stop_after_s: 1.0,
            stop_decel: 1.0,
            guard: Some(GuardConfig::default()),
        }
    }
}

/// What the plant does when commands stop coming (realtime mode).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WatchdogConfig {
    /// Consecutive deadline misses during which the last valid command is held; after
    /// that the plant brakes the robot to rest on its own (safe stop).
    pub hold_cycles: u32,
    /// Deceleration of the safe stop, m/s² (limited further by the actuators).
    pub brake_decel: f64,
    /// A safe stop that gets out of the way (off by default: the plain brake). A robot
    /// braked to rest in the path of a moving obstacle is hit; with this the safe stop
    /// runs the [guard](crate::guard) over braking, as a robot's own short-range sensing
    /// would: the obstacle's true position and velocity (and, for the moving arm, its true
    /// turn rate), with `[controller.guard]`'s settings (or their defaults) and the
    /// controller's damping. When braking would come within the guard's margin, it steers
    /// aside at `evade_force_n` instead. A controller's own stop (it has had no estimate
    /// for `stop_after_s`, so it is as blind as a silent one) is carried out the same way.
    pub evade: bool,
    /// The evading safe stop's force, N (the built-in force system's full force).
    pub evade_force_n: f64,
}

impl Default for WatchdogConfig {
    fn default() -> Self {
        WatchdogConfig { hold_cycles: 5, brake_decel: 1.0, evade: false, evade_force_n: 14.0 }
    }
}
