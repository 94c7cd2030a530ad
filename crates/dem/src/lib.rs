//! # ifprs-dem
//!
//! Soft-sphere DEM. Owns particle state (structure of arrays), neighbour
//! search, particle-particle and particle-wall contact laws, wall geometry and
//! time integration, and insertion/removal of particles.
//!
//! It must not know about the fluid: fluid forces arrive through the
//! per-particle external force, torque, added-mass and implicit-drag slots that
//! `ifprs-coupling` fills.
