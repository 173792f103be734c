//! Procedural macros of dem's kernel DSL.
//!
//! The DSL (`#[dem::hash]`, `#[dem::body_force]`, `#[dem::wall_motion]`, `#[dem::kernel]`) is
//! not built yet: it is the subject of its own issue. This crate holds the place in the crate
//! graph so that the facade's layout is final; it exports nothing today.
