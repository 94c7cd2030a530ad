//! Parameters of the fluid solver.
//!
//! Owns [`FluidParams`] (with `Default`: fresh water at 20 degC, thesis table
//! 5.1), the boundary conditions per domain face ([`Boundaries`],
//! [`BoundaryCondition`]), the turbulence closure ([`Turbulence`]), the
//! advection scheme ([`AdvectionScheme`]), the embedded-wall treatment
//! ([`EmbeddedWall`]) and the pressure-solver settings ([`MultigridParams`]).
//! It must not know about the discretisation itself.

use crate::error::{check_param, ensure, FvmError};
use ifprs_core::consts::{G, WATER_DENSITY, WATER_KINEMATIC_VISCOSITY};
use ifprs_core::{Real, Vec3};

/// Boundary condition of one domain face.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BoundaryCondition {
    /// No-slip wall; `velocity` is the wall velocity [m/s] (only its tangential
    /// components are used: a moving lid). Zero normal flux.
    NoSlipWall {
        /// Wall velocity [m/s].
        velocity: Vec3,
    },
    /// Free-slip wall: zero normal velocity, zero tangential stress.
    FreeSlipWall,
    /// Open (pressure) boundary: the dynamic pressure is fixed,
    /// `p_dyn = p_dyn` [Pa] (full pressure `rho g.(x - x_ref) + p_dyn`),
    /// velocity zero-gradient; in- and outflow allowed (tank surface, pipe mouth).
    Open {
        /// Dynamic pressure on the face [Pa].
        p_dyn: Real,
    },
    /// Periodic: the opposite face must be periodic too.
    Periodic,
    /// Inflow: the water's velocity on the face is set, `velocity` [m/s]
    /// (its normal component is the inflow, `A alpha u_n` per face; its
    /// tangential components act as a moving wall's); the pressure is
    /// zero-gradient there. The volume it brings leaves through an open face:
    /// a domain with an inflow needs one.
    Inflow {
        /// Velocity of the water entering [m/s].
        velocity: Vec3,
    },
}

impl BoundaryCondition {
    /// A stationary no-slip wall.
    pub const WALL: BoundaryCondition = BoundaryCondition::NoSlipWall { velocity: Vec3::new(0.0, 0.0, 0.0) };
    /// An open boundary at the hydrostatic pressure (`p_dyn = 0`).
    pub const OPEN: BoundaryCondition = BoundaryCondition::Open { p_dyn: 0.0 };
    /// True for [`BoundaryCondition::Periodic`].
    pub fn is_periodic(&self) -> bool {
        matches!(self, BoundaryCondition::Periodic)
    }
    /// True for [`BoundaryCondition::Open`].
    pub fn is_open(&self) -> bool {
        matches!(self, BoundaryCondition::Open { .. })
    }
    /// True for [`BoundaryCondition::Inflow`].
    pub fn is_inflow(&self) -> bool {
        matches!(self, BoundaryCondition::Inflow { .. })
    }
}

/// A domain face.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// x = x_min
    XMin = 0,
    /// x = x_max
    XMax = 1,
    /// y = y_min
    YMin = 2,
    /// y = y_max
    YMax = 3,
    /// z = z_min
    ZMin = 4,
    /// z = z_max
    ZMax = 5,
}

/// Boundary conditions of the six domain faces, indexed
/// `[x_min, x_max, y_min, y_max, z_min, z_max]`. In 2D mode (one cell in y)
/// the y faces are ignored (nothing varies along y).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Boundaries {
    /// Conditions in [`Side`] order.
    pub faces: [BoundaryCondition; 6],
}

impl Default for Boundaries {
    fn default() -> Self {
        Boundaries::all(BoundaryCondition::WALL)
    }
}

impl Boundaries {
    /// The same condition on all six faces.
    pub fn all(bc: BoundaryCondition) -> Boundaries {
        Boundaries { faces: [bc; 6] }
    }
    /// Sets one face.
    pub fn with(mut self, side: Side, bc: BoundaryCondition) -> Boundaries {
        self.faces[side as usize] = bc;
        self
    }
    /// Makes both faces normal to `axis` periodic.
    pub fn periodic(mut self, axis: usize) -> Boundaries {
        self.faces[2 * axis] = BoundaryCondition::Periodic;
        self.faces[2 * axis + 1] = BoundaryCondition::Periodic;
        self
    }
    /// Condition on face `side` (0 = min, 1 = max) of `axis`.
    #[inline]
    pub fn get(&self, axis: usize, side: usize) -> BoundaryCondition {
        self.faces[2 * axis + side]
    }
    /// Periodicity per axis.
    pub fn periodic_axes(&self) -> [bool; 3] {
        [self.faces[0].is_periodic(), self.faces[2].is_periodic(), self.faces[4].is_periodic()]
    }
    pub(crate) fn validate(&self) -> Result<(), FvmError> {
        for a in 0..3 {
            ensure!(
                self.faces[2 * a].is_periodic() == self.faces[2 * a + 1].is_periodic(),
                FvmError::InvalidBoundaries { reason: "a periodic face needs a periodic opposite face" }
            );
        }
        for f in &self.faces {
            match f {
                BoundaryCondition::NoSlipWall { velocity } => ensure!(
                    velocity.iter().all(|v| v.is_finite()),
                    FvmError::InvalidBoundaries { reason: "wall velocity must be finite" }
                ),
                BoundaryCondition::Inflow { velocity } => ensure!(
                    velocity.iter().all(|v| v.is_finite()),
                    FvmError::InvalidBoundaries { reason: "inflow velocity must be finite" }
                ),
                BoundaryCondition::Open { p_dyn } => {
                    ensure!(
                        p_dyn.is_finite(),
                        FvmError::InvalidBoundaries { reason: "open-boundary pressure must be finite" }
                    )
                }
                _ => {}
            }
        }
        ensure!(
            !self.faces.iter().any(|f| f.is_inflow()) || self.faces.iter().any(|f| f.is_open()),
            FvmError::InvalidBoundaries {
                reason: "an inflow face needs an open face for the water to leave by (the volume must balance)"
            }
        );
        Ok(())
    }
}

/// Turbulence closure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Turbulence {
    /// No model (direct simulation of the resolved flow).
    Laminar,
    /// Smagorinsky (1963): `nu_sgs = (C_s Delta)^2 |S|`, `|S| = sqrt(2 S:S)`.
    Smagorinsky {
        /// Smagorinsky constant `C_s` (typ. 0.1 - 0.17).
        cs: Real,
    },
    /// WALE, Nicoud & Ducros (1999): `nu_sgs = (C_w Delta)^2 (Sd:Sd)^{3/2} /
    /// ((S:S)^{5/2} + (Sd:Sd)^{5/4})`; vanishes at walls without damping.
    Wale {
        /// WALE constant `C_w` (OpenFOAM default 0.325).
        cw: Real,
    },
}

/// Face interpolation of the advected velocity in the momentum equation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AdvectionScheme {
    /// Linear (central) interpolation: second order, energy conserving, unbounded.
    Central,
    /// Central interpolation limited towards upwind at local extrema
    /// (OpenFOAM `limitedLinear 1`, Sweby limiter `psi(r) = max(0, min(2 r, 1))`):
    /// second order in smooth regions, bounded.
    LimitedLinear,
}

/// Treatment of the velocity at embedded (SDF) solid walls.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EmbeddedWall {
    /// No-slip, wall placed at its sub-cell distance (Shortley-Weller stencil).
    NoSlip,
    /// Free-slip (zero stress; approximate: zero momentum flux into the wall along the grid axes).
    FreeSlip,
}

/// Krylov acceleration of the multigrid pressure solver.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MultigridMode {
    /// Plain V-cycles.
    VCycle,
    /// Conjugate gradients preconditioned by one symmetric V-cycle per iteration.
    Pcg,
}

/// Settings of the geometric multigrid pressure solver.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct MultigridParams {
    /// Stop when the continuity residual of every cell, as a velocity
    /// (`|residual| / face area`), is below `tolerance *` the velocity scale.
    pub tolerance: Real,
    /// Most cycles (V-cycles or PCG iterations) before [`FvmError::SolverNotConverged`].
    pub max_cycles: usize,
    /// Red-black Gauss-Seidel sweeps before the coarse-grid correction.
    pub pre_smooth: usize,
    /// Red-black Gauss-Seidel sweeps after it (reverse colour order).
    pub post_smooth: usize,
    /// Coarsen until the coarsest level has at most this many fluid cells
    /// (solved directly by dense Cholesky, faer).
    pub max_coarse_cells: usize,
    /// Plain V-cycles or PCG.
    pub mode: MultigridMode,
    /// Run the V-cycle (the preconditioner) in single precision. The Krylov
    /// iteration, its residual and the stopping test stay in double precision
    /// (flexible CG), so the solution meets the same tolerance; the cycle moves
    /// half the bytes.
    pub single_precision: bool,
}

impl Default for MultigridParams {
    fn default() -> Self {
        MultigridParams {
            tolerance: 1e-11,
            max_cycles: 100,
            pre_smooth: 3,
            post_smooth: 3,
            max_coarse_cells: 96,
            mode: MultigridMode::Pcg,
            single_precision: true,
        }
    }
}

impl MultigridParams {
    pub(crate) fn validate(&self) -> Result<(), FvmError> {
        check_param("pressure.tolerance", self.tolerance, 1e-15, 1e-2)?;
        check_param("pressure.max_cycles", self.max_cycles as Real, 1.0, 10_000.0)?;
        check_param("pressure.pre_smooth", self.pre_smooth as Real, 1.0, 20.0)?;
        check_param("pressure.post_smooth", self.post_smooth as Real, 1.0, 20.0)?;
        check_param("pressure.max_coarse_cells", self.max_coarse_cells as Real, 1.0, 5000.0)?;
        Ok(())
    }
}

/// Parameters of [`crate::FluidSolver`] (SI units).
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct FluidParams {
    /// Fluid density rho_c [kg/m^3].
    pub density: Real,
    /// Kinematic viscosity nu [m^2/s].
    pub kinematic_viscosity: Real,
    /// Gravitational acceleration g [m/s^2].
    pub gravity: Vec3,
    /// Point where the hydrostatic part of the pressure is zero [m]:
    /// `p = rho g.(x - hydrostatic_origin) + p_dyn`.
    pub hydrostatic_origin: Vec3,
    /// Turbulence closure.
    pub turbulence: Turbulence,
    /// Domain-face boundary conditions.
    pub boundaries: Boundaries,
    /// Velocity condition at embedded (SDF) walls.
    pub embedded_wall: EmbeddedWall,
    /// Advection scheme of the momentum equation.
    pub advection: AdvectionScheme,
    /// Target Courant number of [`crate::FluidSolver::stable_dt`]
    /// (`dt * sum_a |u_a| / dx_a`); must not exceed the scheme limit
    /// [`crate::COURANT_LIMIT`].
    pub courant_max: Real,
    /// Target fraction of the explicit viscous limit used by `stable_dt`.
    pub viscous_number_max: Real,
    /// Largest time step `stable_dt` returns [s].
    pub max_dt: Real,
    /// Smallest accepted fluid fraction alpha_c in a fluid cell.
    pub alpha_min: Real,
    /// Pressure solver.
    pub pressure: MultigridParams,
}

impl Default for FluidParams {
    fn default() -> Self {
        FluidParams {
            density: WATER_DENSITY,
            kinematic_viscosity: WATER_KINEMATIC_VISCOSITY,
            gravity: Vec3::new(0.0, 0.0, -G),
            hydrostatic_origin: Vec3::zeros(),
            turbulence: Turbulence::Laminar,
            boundaries: Boundaries::default(),
            embedded_wall: EmbeddedWall::NoSlip,
            advection: AdvectionScheme::LimitedLinear,
            courant_max: 0.5,
            viscous_number_max: 0.5,
            max_dt: 1e-2,
            alpha_min: 1e-3,
            pressure: MultigridParams::default(),
        }
    }
}

impl FluidParams {
    pub(crate) fn validate(&self) -> Result<(), FvmError> {
        check_param("density", self.density, 1e-6, 1e9)?;
        check_param("kinematic_viscosity", self.kinematic_viscosity, 0.0, 1e6)?;
        for a in 0..3 {
            check_param("gravity", self.gravity[a], -1e6, 1e6)?;
            check_param("hydrostatic_origin", self.hydrostatic_origin[a], -1e12, 1e12)?;
        }
        check_param("courant_max", self.courant_max, 1e-6, crate::COURANT_LIMIT)?;
        check_param("viscous_number_max", self.viscous_number_max, 1e-6, crate::VISCOUS_LIMIT)?;
        check_param("max_dt", self.max_dt, 1e-15, 1e9)?;
        check_param("alpha_min", self.alpha_min, 1e-9, 1.0)?;
        match self.turbulence {
            Turbulence::Laminar => {}
            Turbulence::Smagorinsky { cs } => check_param("turbulence.cs", cs, 0.0, 1.0)?,
            Turbulence::Wale { cw } => check_param("turbulence.cw", cw, 0.0, 2.0)?,
        }
        self.boundaries.validate()?;
        self.pressure.validate()
    }
}
