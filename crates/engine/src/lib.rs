//! # ifprs-engine
//!
//! The engine layer between the physics crates and the Python binding. It
//! owns the assembled simulation (DEM system, fluid solver and coupling
//! settings built from a resolved scene), advances it, and produces
//! snapshots ([`arrow`]: Arrow C data interface, zero-copy) and checkpoints.
//!
//! It must not contain physics (that lives in `ifprs-dem`, `ifprs-fvm`,
//! `ifprs-coupling`) nor Python types (those live in `ifprs-py`).

pub mod arrow;
