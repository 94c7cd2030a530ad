//! # ifprs-coupling
//!
//! Semi-resolved coupling (thesis section 4.3): kernels that spread particle
//! volume and force to the grid and sample the undisturbed fluid at particles,
//! the fluid-particle force models (thesis eq. 3.1-3.15, 4.2, 4.4, 5.4) and the
//! coupled time step (fluid step, then DEM sub-cycles).
//!
//! It owns no state of its own beyond kernel scratch: particle state lives in
//! `ifprs-dem`, fluid state in `ifprs-fvm`.
