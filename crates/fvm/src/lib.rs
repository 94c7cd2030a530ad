//! # ifprs-fvm
//!
//! Volume-averaged incompressible Navier-Stokes (thesis eq. 4.1, in the
//! "pressure on the fluid fraction" form) on a staggered (MAC) rectilinear
//! grid with cut-cell solid geometry, a projection method and a geometric
//! multigrid pressure solver. The equations, the discretisation and every
//! modelling choice are in `docs/formulation.md` ("Fluid"); the verification
//! cases in `docs/verification.md` ("Fluid").
//!
//! Modules:
//! - [`grid`]: the rectilinear [`Grid`] (2D mode = one cell in y);
//! - [`sdf`]: signed-distance shapes (negative in fluid) and set operations;
//! - [`geometry`]: cut-cell data ([`Geometry`]: fluid fractions, apertures, mask);
//! - [`params`]: [`FluidParams`], boundary conditions, closures, solver settings;
//! - [`solver`]: [`FluidSolver`], the projection step and its outputs;
//! - [`multigrid`]: the pressure solver ([`Multigrid`]), usable on its own;
//! - [`pressure_system`]: a captured pressure solve ([`PressureSystem`]) for benchmarks;
//! - [`cases`]: the thesis pipe scene for verification and benchmarks;
//! - [`error`]: the error type, [`FvmError`];
//! - `checkpoint`: save/restore of the solver's dynamic state
//!   ([`ifprs_core::Checkpoint`] for [`FluidSolver`]).
//!
//! One coupled step, as seen from here: the coupling writes `alpha_c`
//! (t^{n+1}; `alpha_c_prev` holds t^n), the force density and the drag
//! coefficient, calls [`FluidSolver::step`], and reads the cell-centred
//! velocity, full pressure and its gradient, viscous stress divergence and
//! material acceleration (all `Column<Real>`, flat index `i + nx (j + ny k)`).
//!
//! ```
//! use ifprs_fvm::*;
//! // a 2D closed box of water, 16 x 16 cells, 0.1 m, with a moving lid
//! let grid = Grid::uniform_2d(16, 16, (0.0, 0.1), (0.0, 0.1), 0.1 / 16.0)?;
//! let mut p = FluidParams::default();
//! p.boundaries = Boundaries::default()
//!     .with(Side::ZMax, BoundaryCondition::NoSlipWall { velocity: Vec3::new(0.01, 0.0, 0.0) });
//! let mut fluid = FluidSolver::new(grid.clone(), Geometry::all_fluid(&grid), p)?;
//! let report = fluid.step_adaptive()?;
//! assert!(report.continuity_residual < 1e-9);
//! assert_eq!(fluid.u().len(), grid.cells());
//! # Ok::<(), FvmError>(())
//! ```
//!
//! It must not know about particles: it receives the fluid volume fraction
//! alpha_c, an explicit force field and an implicit drag-coefficient field
//! from `ifprs-coupling`, and hands back cell-centred fields.

#![warn(missing_docs)]
// Index loops over several arrays at once are the clearest form of the stencils.
#![allow(clippy::needless_range_loop)]
// `!(x <= limit)` is deliberate throughout: it also rejects NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod cases;
mod checkpoint;
pub mod error;
pub mod geometry;
pub(crate) mod ghosts;
pub mod grid;
pub(crate) mod momentum;
pub mod multigrid;
pub(crate) mod outputs;
pub(crate) mod par;
pub mod params;
pub(crate) mod predictor;
pub mod pressure_system;
pub mod sdf;
pub mod solver;

pub use error::FvmError;
pub use geometry::{CutCellOptions, Geometry};
pub use grid::Grid;
pub use ifprs_core::{Real, Vec3};
pub use multigrid::{MgReport, Multigrid, VCYCLE_PARTS};
pub use params::{
    AdvectionScheme, Boundaries, BoundaryCondition, EmbeddedWall, FluidParams, MultigridMode, MultigridParams, Side,
    Turbulence,
};
pub use pressure_system::PressureSystem;
pub use solver::{CouplingInputs, FluidSolver, FluidStepReport, PHASES};

/// The row kernels' instruction set in this process: `"avx2"` where the CPU has it
/// (detected at run time) and `IFPRS_NO_AVX2` is not set, else `"baseline"`; both give
/// the same results.
pub fn simd_path() -> &'static str {
    if multigrid::simd::wide_simd() {
        "avx2"
    } else {
        "baseline"
    }
}

/// Advective stability limit of the scheme (AB2 with central / limited
/// interpolation): the largest accepted `dt * sum_a |u_a| / dx_a` for a fixed
/// time step.
pub const COURANT_LIMIT: Real = 1.0;
/// Explicit-viscosity stability limit of AB2: the largest accepted
/// `dt * nu_eff * sum_a 4 / dx_a^2`.
pub const VISCOUS_LIMIT: Real = 1.0;
