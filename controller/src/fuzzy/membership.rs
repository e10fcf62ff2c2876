//! Membership functions: the shapes a fuzzy term can take, with MATLAB's parameter order
//! and edge semantics, so a `.fis` file means the same thing here as in MATLAB.
//!
//! Piecewise-linear shapes (`trimf`, `trapmf`) also expose their vertices, which is what
//! lets the defuzzifier integrate clipped sets exactly instead of sampling them.
//!
//! ```
//! use omnifuzz_controller::fuzzy::MembershipFunction;
//!
//! let tri = MembershipFunction::new("trimf", &[0.0, 1.0, 2.0]).unwrap();
//! assert_eq!(tri.eval(0.5), 0.5);
//! assert!(tri.is_piecewise_linear());
//! assert!(MembershipFunction::new("trimf", &[2.0, 1.0, 0.0]).is_err());
//! ```

use core::fmt;
use omnifuzz_common::math;

/// The largest parameter magnitude accepted: far beyond any real universe, and small
/// enough that no difference, product or square of parameters overflows.
pub const MAX_PARAMETER: f64 = 1e100;

/// A membership function with its parameters, in MATLAB's order.
// The fields are the MATLAB parameters each variant's doc names and constrains.
#[allow(missing_docs)]
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum MembershipFunction {
    /// `trimf [a b c]`, `a ≤ b ≤ c`: 0 at `a`, 1 at `b`, 0 at `c`.
    Triangle { a: f64, b: f64, c: f64 },
    /// `trapmf [a b c d]`, `a ≤ b ≤ c ≤ d`: rises on `[a, b]`, 1 on `[b, c]`, falls on `[c, d]`.
    Trapezoid { a: f64, b: f64, c: f64, d: f64 },
    /// `gaussmf [sigma c]`: `exp(-(x-c)²/(2σ²))`, `σ > 0`.
    Gaussian { sigma: f64, c: f64 },
    /// `gauss2mf [sig1 c1 sig2 c2]`: left Gaussian flank below `c1`, right flank above `c2`,
    /// 1 between (MATLAB multiplies the two one-sided flanks, which also covers `c1 > c2`).
    Gaussian2 { sigma1: f64, c1: f64, sigma2: f64, c2: f64 },
    /// `gbellmf [a b c]`: `1 / (1 + |(x-c)/a|^(2b))`, `a ≠ 0`.
    GeneralizedBell { a: f64, b: f64, c: f64 },
    /// `sigmf [a c]`: `1 / (1 + exp(-a(x-c)))`.
    Sigmoid { a: f64, c: f64 },
}

/// Longest name (of a system, variable or term), in bytes.
pub const MAX_NAME: usize = 32;

/// A bounded name.
pub type Name = heapless::String<MAX_NAME>;

/// Why a membership function's parameters were refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MembershipError {
    /// A type name the engine does not know.
    #[error(
        "unknown membership function type '{0}' (known: trimf, trapmf, gaussmf, gauss2mf, gbellmf, sigmf)"
    )]
    UnknownType(Name),
    /// Too many or too few parameters.
    #[error("'{kind}' takes {expected} parameters, got {got}")]
    ParameterCount {
        /// The type.
        kind: &'static str,
        /// Parameters it takes.
        expected: usize,
        /// Parameters given.
        got: usize,
    },
    /// A parameter is NaN or infinite.
    #[error("'{kind}' parameters must be finite numbers")]
    NotFinite {
        /// The type.
        kind: &'static str,
    },
    /// The parameters break the type's rule (order, sign).
    #[error("'{kind}' parameters {rule}")]
    Invalid {
        /// The type.
        kind: &'static str,
        /// The rule broken.
        rule: &'static str,
    },
}

impl MembershipFunction {
    /// Builds a membership function from its MATLAB type name and parameter vector,
    /// checking count, finiteness and ordering.
    pub fn new(kind: &str, p: &[f64]) -> Result<Self, MembershipError> {
        let (name, expected): (&'static str, usize) = match kind {
            "trimf" => ("trimf", 3),
            "trapmf" => ("trapmf", 4),
            "gaussmf" => ("gaussmf", 2),
            "gauss2mf" => ("gauss2mf", 4),
            "gbellmf" => ("gbellmf", 3),
            "sigmf" => ("sigmf", 2),
            other => {
                // The name as far as it fits (a name is at most `MAX_NAME` bytes, cut at a
                // character's boundary): no allocation, so the target's engine has it too.
                let mut name = Name::new();
                for ch in other.chars() {
                    if name.push(ch).is_err() {
                        break;
                    }
                }
                return Err(MembershipError::UnknownType(name));
            }
        };
        if p.len() != expected {
            return Err(MembershipError::ParameterCount { kind: name, expected, got: p.len() });
        }
        if p.iter().any(|v| !v.is_finite()) {
            return Err(MembershipError::NotFinite { kind: name });
        }
        let invalid = |rule| Err(MembershipError::Invalid { kind: name, rule });
        // Differences and products of parameters must stay finite in the engine.
        if p.iter().any(|v| v.abs() > MAX_PARAMETER) {
            return invalid("must be within ±1e100");
        }
        Ok(match name {
            "trimf" => {
                if !(p[0] <= p[1] && p[1] <= p[2]) || p[0] == p[2] {
                    return invalid("must satisfy a ≤ b ≤ c with a < c");
                }
                MembershipFunction::Triangle { a: p[0], b: p[1], c: p[2] }
            }
            "trapmf" => {
                if !(p[0] <= p[1] && p[1] <= p[2] && p[2] <= p[3]) || p[0] == p[3] {
                    return invalid("must satisfy a ≤ b ≤ c ≤ d with a < d");
                }
                MembershipFunction::Trapezoid { a: p[0], b: p[1], c: p[2], d: p[3] }
            }
            "gaussmf" => {
                if p[0] <= 0.0 {
                    return invalid("need sigma > 0");
                }
                MembershipFunction::Gaussian { sigma: p[0], c: p[1] }
            }
            "gauss2mf" => {
                if p[0] <= 0.0 || p[2] <= 0.0 {
                    return invalid("need sig1 > 0 and sig2 > 0");
                }
                MembershipFunction::Gaussian2 { sigma1: p[0], c1: p[1], sigma2: p[2], c2: p[3] }
            }
            "gbellmf" => {
                if p[0] == 0.0 || p[1] <= 0.0 {
                    return invalid("need a ≠ 0 and b > 0");
                }
                MembershipFunction::GeneralizedBell { a: p[0], b: p[1], c: p[2] }
            }
            _ => MembershipFunction::Sigmoid { a: p[0], c: p[1] },
        })
    }

    /// MATLAB's name of this shape.
    pub fn kind(&self) -> &'static str {
        match self {
            MembershipFunction::Triangle { .. } => "trimf",
            MembershipFunction::Trapezoid { .. } => "trapmf",
            MembershipFunction::Gaussian { .. } => "gaussmf",
            MembershipFunction::Gaussian2 { .. } => "gauss2mf",
            MembershipFunction::GeneralizedBell { .. } => "gbellmf",
            MembershipFunction::Sigmoid { .. } => "sigmf",
        }
    }

    /// The parameters in MATLAB's order (what a `.fis` file stores).
    pub fn params(&self) -> heapless::Vec<f64, 4> {
        let mut v = heapless::Vec::new();
        let s: &[f64] = match *self {
            MembershipFunction::Triangle { a, b, c } => &[a, b, c],
            MembershipFunction::Trapezoid { a, b, c, d } => &[a, b, c, d],
            MembershipFunction::Gaussian { sigma, c } => &[sigma, c],
            MembershipFunction::Gaussian2 { sigma1, c1, sigma2, c2 } => &[sigma1, c1, sigma2, c2],
            MembershipFunction::GeneralizedBell { a, b, c } => &[a, b, c],
            MembershipFunction::Sigmoid { a, c } => &[a, c],
        };
        // At most four parameters by construction.
        v.extend_from_slice(s).expect("a membership function has at most 4 parameters");
        v
    }

    /// Degree of membership of `x`, in `[0, 1]`.
    ///
    /// Vertical edges (`a == b` of a triangle, say) belong to the top: `trimf [0 0 1]` is 1
    /// at 0, as in MATLAB, which is what makes a left shoulder at a range's minimum work.
    #[inline]
    pub fn eval(&self, x: f64) -> f64 {
        match *self {
            MembershipFunction::Triangle { a, b, c } => trapezoid_degree(&[a, b, b, c], x),
            MembershipFunction::Trapezoid { a, b, c, d } => trapezoid_degree(&[a, b, c, d], x),
            MembershipFunction::Gaussian { sigma, c } => {
                let z = (x - c) / sigma;
                math::exp(-0.5 * z * z)
            }
            MembershipFunction::Gaussian2 { sigma1, c1, sigma2, c2 } => {
                let left = if x < c1 {
                    let z = (x - c1) / sigma1;
                    math::exp(-0.5 * z * z)
                } else {
                    1.0
                };
                let right = if x > c2 {
                    let z = (x - c2) / sigma2;
                    math::exp(-0.5 * z * z)
                } else {
                    1.0
                };
                left * right
            }
            MembershipFunction::GeneralizedBell { a, b, c } => {
                1.0 / (1.0 + math::powf(((x - c) / a).abs(), 2.0 * b))
            }
            MembershipFunction::Sigmoid { a, c } => 1.0 / (1.0 + math::exp(-a * (x - c))),
        }
    }

    /// A `trimf [a b c]` as the trapezoid `[a b b c]`, a `trapmf` as itself; `None` for smooth
    /// shapes.
    pub fn trapezoid(&self) -> Option<[f64; 4]> {
        match *self {
            MembershipFunction::Triangle { a, b, c } => Some([a, b, b, c]),
            MembershipFunction::Trapezoid { a, b, c, d } => Some([a, b, c, d]),
            _ => None,
        }
    }

    /// Whether the shape is piecewise linear (and so integrates exactly once clipped).
    pub fn is_piecewise_linear(&self) -> bool {
        matches!(self, MembershipFunction::Triangle { .. } | MembershipFunction::Trapezoid { .. })
    }

    /// Vertices `(x, μ)` of a piecewise-linear shape, left to right; the shape is 0 outside
    /// them. `None` for smooth shapes.
    pub fn vertices(&self) -> Option<heapless::Vec<(f64, f64), 4>> {
        let mut v = heapless::Vec::new();
        let pts: &[(f64, f64)] = match *self {
            MembershipFunction::Triangle { a, b, c } => &[(a, 0.0), (b, 1.0), (c, 0.0)],
            MembershipFunction::Trapezoid { a, b, c, d } => &[(a, 0.0), (b, 1.0), (c, 1.0), (d, 0.0)],
            _ => return None,
        };
        v.extend_from_slice(pts).expect("at most 4 vertices");
        Some(v)
    }

    /// The interval outside which the shape is exactly 0, if it has one.
    pub fn support(&self) -> Option<(f64, f64)> {
        match *self {
            MembershipFunction::Triangle { a, c, .. } => Some((a, c)),
            MembershipFunction::Trapezoid { a, d, .. } => Some((a, d)),
            _ => None,
        }
    }
}

impl fmt::Display for MembershipFunction {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}[", self.kind())?;
        for (i, p) in self.params().iter().enumerate() {
            if i > 0 {
                write!(f, " ")?;
            }
            write!(f, "{p}")?;
        }
        write!(f, "]")
    }
}

/// The degree of `x` in the trapezoid `[a b c d]` (a triangle `[a b c]` is `[a b b c]`:
/// its tests `x < b`, `x > b` are these `x < b`, `x > c`, its falling edge the same
/// operations). The one definition [`MembershipFunction::eval`] and the FIS kernel share.
///
/// Branches, not a branch-free min of the two edges: that gives the same bits but measured
/// ~5% slower in the engine's benchmark.
#[inline(always)]
pub(crate) fn trapezoid_degree(&[a, b, c, d]: &[f64; 4], x: f64) -> f64 {
    if x < a || x > d {
        0.0
    } else if x < b {
        (x - a) / (b - a)
    } else if x > c {
        (d - x) / (d - c)
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mf(kind: &str, p: &[f64]) -> MembershipFunction {
        MembershipFunction::new(kind, p).unwrap()
    }

    #[test]
    fn triangle_and_trapezoid_hit_their_vertices() {
        let t = mf("trimf", &[1.0, 2.0, 4.0]);
        assert_eq!(t.eval(0.0), 0.0);
        assert_eq!(t.eval(1.5), 0.5);
        assert_eq!(t.eval(2.0), 1.0);
        assert_eq!(t.eval(3.0), 0.5);
        assert_eq!(t.eval(4.5), 0.0);
        let z = mf("trapmf", &[0.0, 1.0, 3.0, 5.0]);
        assert_eq!(z.eval(0.5), 0.5);
        assert_eq!(z.eval(2.0), 1.0);
        assert_eq!(z.eval(4.0), 0.5);
    }

    #[test]
    fn shoulders_belong_to_the_top() {
        assert_eq!(mf("trimf", &[0.0, 0.0, 1.0]).eval(0.0), 1.0);
        assert_eq!(mf("trimf", &[0.0, 0.0, 1.0]).eval(-0.1), 0.0);
        assert_eq!(mf("trimf", &[0.0, 1.0, 1.0]).eval(1.0), 1.0);
        assert_eq!(mf("trimf", &[0.0, 1.0, 1.0]).eval(1.1), 0.0);
        assert_eq!(mf("trapmf", &[0.0, 0.0, 1.0, 1.0]).eval(0.0), 1.0);
        assert_eq!(mf("trapmf", &[0.0, 0.0, 1.0, 1.0]).eval(1.0), 1.0);
        assert_eq!(mf("trapmf", &[0.0, 0.0, 1.0, 1.0]).eval(1.0 + 1e-12), 0.0);
        assert_eq!(mf("trapmf", &[0.0, 0.0, 1.0, 2.0]).eval(0.0), 1.0);
        assert_eq!(mf("trapmf", &[0.0, 1.0, 2.0, 2.0]).eval(2.0), 1.0);
    }

    #[test]
    fn smooth_shapes_match_their_formulas() {
        let g = mf("gaussmf", &[2.0, 1.0]);
        assert!((g.eval(3.0) - (-0.5f64).exp()).abs() < 1e-15);
        let g2 = mf("gauss2mf", &[1.0, 0.0, 2.0, 3.0]);
        assert_eq!(g2.eval(1.5), 1.0);
        assert!((g2.eval(-1.0) - (-0.5f64).exp()).abs() < 1e-15);
        assert!((g2.eval(5.0) - (-0.5f64).exp()).abs() < 1e-15);
        let b = mf("gbellmf", &[2.0, 3.0, 1.0]);
        assert_eq!(b.eval(1.0), 1.0);
        assert!((b.eval(3.0) - 0.5).abs() < 1e-15);
        let s = mf("sigmf", &[2.0, 1.0]);
        assert_eq!(s.eval(1.0), 0.5);
        assert!(s.eval(10.0) > 0.999);
    }

    #[test]
    fn bad_parameters_are_refused() {
        assert!(matches!(
            MembershipFunction::new("trimf", &[0.0, 1.0]),
            Err(MembershipError::ParameterCount { expected: 3, got: 2, .. })
        ));
        assert!(matches!(MembershipFunction::new("foo", &[0.0]), Err(MembershipError::UnknownType(_))));
        assert!(MembershipFunction::new("trapmf", &[0.0, 2.0, 1.0, 3.0]).is_err());
        assert!(MembershipFunction::new("gaussmf", &[0.0, 1.0]).is_err());
        assert!(MembershipFunction::new("gaussmf", &[f64::NAN, 1.0]).is_err());
        assert!(MembershipFunction::new("trimf", &[1.0, 1.0, 1.0]).is_err());
    }
}
