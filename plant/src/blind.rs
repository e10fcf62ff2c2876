//! The camera's blind stretches ([`Bursts`]): whole runs of dropped frames, which the
//! frame-by-frame `drop_rate` never makes (at 0.5, ten drops in a row come once in a
//! thousand frames; a person walking past the lens takes a second). The EKF coasts
//! through those on its prediction alone, and a controller meets an estimate whose
//! uncertainty grows.
//!
//! A stretch begins at a frame with probability `period / every_s` and lasts a whole
//! number of frames drawn from `length_s`. Two numbers are drawn every frame, blind or
//! not, so the stream stays aligned with the cycle number (a restarted plant that fast
//! forwards sees the same stretches as one that ran on).
//!
//! ```
//! use omnifuzz_common::camera::Bursts;
//! use omnifuzz_plant::blind::Blind;
//! use rand::SeedableRng;
//! let mut b = Blind::new(Some(Bursts { every_s: 0.5, length_s: [0.2, 0.2] }), 0.01, rand_chacha::ChaCha8Rng::seed_from_u64(1));
//! let frames: Vec<bool> = (0..1000).map(|_| b.frame()).collect();
//! // Each stretch is 20 frames (0.2 s at 100 Hz) or a run of them back to back.
//! assert!(frames.iter().filter(|&&blind| blind).count() % 20 == 0);
//! ```

use omnifuzz_common::camera::Bursts;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

/// Whether the camera is blind, frame by frame.
#[derive(Debug, Clone)]
pub struct Blind {
    /// The chance a stretch begins at a frame, and its shortest and longest length in
    /// frames (None: never blind).
    bursts: Option<(f64, u64, u64)>,
    rng: ChaCha8Rng,
    /// Frames of the current stretch still to come, this one included.
    left: u64,
}

impl Blind {
    /// The stretches of `bursts` for a camera of one frame per `period` s, drawn from `rng`.
    pub fn new(bursts: Option<Bursts>, period: f64, rng: ChaCha8Rng) -> Blind {
        let frames = |s: f64| ((s / period).round() as u64).max(1);
        let bursts =
            bursts.map(|b| ((period / b.every_s).min(1.0), frames(b.length_s[0]), frames(b.length_s[1])));
        Blind { bursts, rng, left: 0 }
    }

    /// Whether this frame is dropped by a stretch. Call it once a frame.
    pub fn frame(&mut self) -> bool {
        let Some((start, shortest, longest)) = self.bursts else { return false };
        let (begins, length): (f64, f64) = (self.rng.random(), self.rng.random());
        if self.left == 0 && begins < start {
            self.left = shortest + ((longest - shortest + 1) as f64 * length) as u64;
            self.left = self.left.min(longest);
        }
        if self.left > 0 {
            self.left -= 1;
            true
        } else {
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn blind(every_s: f64, length_s: [f64; 2]) -> Blind {
        Blind::new(Some(Bursts { every_s, length_s }), 0.001, ChaCha8Rng::seed_from_u64(7))
    }

    /// The lengths of the blind stretches of `n` frames.
    fn stretches(b: &mut Blind, n: usize) -> Vec<u64> {
        let mut out = vec![];
        let mut run = 0;
        for _ in 0..n {
            if b.frame() {
                run += 1;
            } else if run > 0 {
                out.push(run);
                run = 0;
            }
        }
        out
    }

    #[test]
    fn stretches_come_about_as_often_and_as_long_as_asked() {
        // 1 kHz for 1000 s, a stretch every 3 s of seeing, 0.2–1 s long.
        let s = stretches(&mut blind(3.0, [0.2, 1.0]), 1_000_000);
        // Back-to-back stretches merge, so a few are longer than 1 s; none shorter.
        assert!(s.iter().all(|&n| n >= 200), "{:?}", s.iter().min());
        let within = s.iter().filter(|&&n| n <= 1000).count();
        assert!(within as f64 > 0.99 * s.len() as f64);
        // Seeing time ~1000 s − blind; one start per 3 s of it.
        let blind_s = s.iter().sum::<u64>() as f64 / 1000.0;
        let expected = (1000.0 - blind_s) / 3.0;
        assert!((s.len() as f64 - expected).abs() < 0.2 * expected, "{} vs {expected}", s.len());
        let mean = blind_s / s.len() as f64;
        assert!((0.5..0.7).contains(&mean), "mean stretch {mean} s");
    }

    #[test]
    fn without_bursts_the_camera_is_never_blind_and_the_same_seed_is_the_same_stretches() {
        let mut none = Blind::new(None, 0.001, ChaCha8Rng::seed_from_u64(7));
        assert!((0..10_000).all(|_| !none.frame()));
        let a = stretches(&mut blind(1.0, [0.2, 0.4]), 50_000);
        let b = stretches(&mut blind(1.0, [0.2, 0.4]), 50_000);
        assert!(!a.is_empty() && a == b);
    }
}
