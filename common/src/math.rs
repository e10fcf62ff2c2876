//! One set of floating-point functions for every target: the controller's sines, arc
//! tangents and exponentials come from [`libm`] on the host as on the Cortex-M, so a
//! controller built `no_std` for the microcontroller and the one in a Linux process give
//! the same command bits for the same inputs (processor-in-the-loop compares them byte
//! for byte). The host's C library would round some of them differently in the last bit,
//! and a closed loop amplifies a last bit into a different trajectory.
//!
//! The square root, `round` and `ceil` are exact (IEEE 754 rounds the square root
//! correctly): the hardware's with `std`, [`libm`]'s without, the same bits either way.
//!
//! ```
//! use omnifuzz_common::math;
//! let (s, c) = math::sin_cos(0.5);
//! assert_eq!((s, c), (math::sin(0.5), math::cos(0.5)));
//! assert_eq!(math::atan2(1.0, 1.0), core::f64::consts::FRAC_PI_4);
//! assert_eq!(math::sqrt(2.0), 2.0_f64.sqrt());
//! assert_eq!(math::rem_euclid(-1.0, 4.0), 3.0);
//! ```

/// sin x.
#[inline]
pub fn sin(x: f64) -> f64 {
    libm::sin(x)
}

/// cos x.
#[inline]
pub fn cos(x: f64) -> f64 {
    libm::cos(x)
}

/// (sin x, cos x), each exactly as [`sin`] and [`cos`] give it.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    (libm::sin(x), libm::cos(x))
}

/// atan2(y, x), in (−π, π].
#[inline]
pub fn atan2(y: f64, x: f64) -> f64 {
    libm::atan2(y, x)
}

/// √(x² + y²), guarded against overflow (see `bearing::length` for the unguarded one).
#[inline]
pub fn hypot(x: f64, y: f64) -> f64 {
    libm::hypot(x, y)
}

/// eˣ.
#[inline]
pub fn exp(x: f64) -> f64 {
    libm::exp(x)
}

/// eˣ − 1, accurate near 0.
#[inline]
pub fn exp_m1(x: f64) -> f64 {
    libm::expm1(x)
}

/// xʸ.
#[inline]
pub fn powf(x: f64, y: f64) -> f64 {
    libm::pow(x, y)
}

/// √x, correctly rounded (the hardware instruction with `std`).
#[inline]
pub fn sqrt(x: f64) -> f64 {
    #[cfg(feature = "std")]
    {
        x.sqrt()
    }
    #[cfg(not(feature = "std"))]
    {
        libm::sqrt(x)
    }
}

/// x rounded to the nearest integer, halves away from zero (as `f64::round`).
#[inline]
pub fn round(x: f64) -> f64 {
    libm::round(x)
}

/// The least integer ≥ x.
#[inline]
pub fn ceil(x: f64) -> f64 {
    libm::ceil(x)
}

/// The least non-negative remainder of `a / b` (as `f64::rem_euclid`, defined the same
/// way: `%` then one addition).
#[inline]
pub fn rem_euclid(a: f64, b: f64) -> f64 {
    let r = a % b;
    if r < 0.0 { r + b.abs() } else { r }
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use super::*;

    /// The exact functions are the host's bit for bit, on the values the loop meets and
    /// on the awkward ones (halves, negative zero, subnormals, infinities).
    #[test]
    fn the_exact_functions_equal_the_host_s_bit_for_bit() {
        let mut xs = vec![0.0, -0.0, 0.5, -0.5, 1.5, 2.5, -2.5, 1e-310, f64::MAX, f64::INFINITY, f64::NAN];
        let mut x = 0.1234_f64;
        for _ in 0..10_000 {
            x = (x * 7.31 + 0.77) % 1000.0 - 500.0;
            xs.push(x);
        }
        for &x in &xs {
            assert_eq!(round(x).to_bits(), x.round().to_bits(), "round {x}");
            assert_eq!(ceil(x).to_bits(), x.ceil().to_bits(), "ceil {x}");
            assert_eq!(sqrt(x.abs()).to_bits(), libm::sqrt(x.abs()).to_bits(), "sqrt {x}");
            for b in [std::f64::consts::TAU, 3.0, 0.25] {
                let (ours, host) = (rem_euclid(x, b), x.rem_euclid(b));
                assert!(ours.to_bits() == host.to_bits() || (ours.is_nan() && host.is_nan()), "{x} rem {b}");
            }
        }
    }

    /// The transcendental ones stay within an ulp or two of the host's: libm is not a
    /// different function, only rounded its own way.
    #[test]
    fn the_transcendental_functions_are_the_host_s_within_two_ulps() {
        let ulps = |a: f64, b: f64| (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs();
        let mut x = 0.1234_f64;
        for _ in 0..10_000 {
            x = (x * 7.31 + 0.77) % 20.0 - 10.0;
            assert!(ulps(sin(x), x.sin()) <= 2 && ulps(cos(x), x.cos()) <= 2, "{x}");
            assert!(ulps(atan2(x, 1.3 - x), x.atan2(1.3 - x)) <= 2, "{x}");
            assert!(ulps(exp(x), x.exp()) <= 2 && ulps(exp_m1(x), x.exp_m1()) <= 2, "{x}");
            assert!(ulps(hypot(x, 2.0), x.hypot(2.0)) <= 2, "{x}");
        }
    }
}
