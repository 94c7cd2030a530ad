//! # ifprs-fvm
//!
//! Volume-averaged incompressible Navier-Stokes (thesis eq. 4.1, "pressure on
//! the fluid fraction" form) on a staggered (MAC) rectilinear grid with
//! cut-cell solid geometry, a projection method and a geometric multigrid
//! pressure solver.
//!
//! It must not know about particles: it receives the fluid volume fraction
//! alpha_c, an explicit force field and an implicit drag-coefficient field
//! from `ifprs-coupling`, and hands back cell-centred fields.

pub mod cases;
pub mod error;
pub mod geometry;
pub mod grid;
pub(crate) mod momentum;
pub mod multigrid;
pub(crate) mod par;
pub mod params;
pub mod sdf;
pub mod solver;

pub use error::FvmError;
pub use geometry::{CutCellOptions, Geometry};
pub use grid::Grid;
pub use ifprs_core::{Real, Vec3};
pub use multigrid::{MgReport, Multigrid};
pub use params::{
    AdvectionScheme, Boundaries, BoundaryCondition, EmbeddedWall, FluidParams, MultigridMode, MultigridParams, Side,
    Turbulence,
};
pub use solver::{FluidSolver, FluidStepReport, PHASES};

/// Advective stability limit of the scheme (AB2 with central / limited
/// interpolation): the largest accepted `dt * sum_a |u_a| / dx_a` for a fixed
/// time step.
pub const COURANT_LIMIT: Real = 1.0;
/// Explicit-viscosity stability limit of AB2: the largest accepted
/// `dt * nu_eff * sum_a 4 / dx_a^2`.
pub const VISCOUS_LIMIT: Real = 1.0;
