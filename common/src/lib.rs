//! Shared vocabulary of the omnifuzz processes: the conventions every crate must agree on.
//!
//! Today this holds the bearing convention used by the angle fuzzy system and by the
//! controller that feeds it; the message layouts, service names and scenario types of the
//! three-process loop will live here too, because they are the interface a foreign process
//! implements.

pub mod bearing;
