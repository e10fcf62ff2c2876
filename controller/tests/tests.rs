//! The controller crate's integration tests as one binary, a module per concern: the fuzzy
//! engine against an independent naive Mamdani reference (`common`), refused `.fis` files,
//! feedback linearization, and evaluation without allocating (this binary's allocator
//! counts, per thread, so the other modules' tests cannot disturb that count).

mod common;

mod feedback_linearization;
mod fis_bad_input;
mod fis_no_alloc;
mod fuzzy_engine;
