//! The plant: the simulated world and the loop's clock.
//!
//! Not implemented yet. It will hold the three-wheeled omnidirectional robot's dynamics
//! (paper eq. 12–15), the moving obstacle and the noisy pin-hole camera that sees it.
