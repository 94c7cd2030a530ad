//! # ifprs-fvm
//!
//! Volume-averaged incompressible Navier-Stokes (thesis eq. 4.1) on a
//! structured (rectilinear) grid with cut-cell solid geometry, a projection
//! method and a geometric multigrid pressure solver.
//!
//! It must not know about particles: it receives the fluid volume fraction
//! alpha_c, an explicit force field and an implicit drag-coefficient field
//! from `ifprs-coupling`.
