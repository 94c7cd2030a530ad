//! An inflow face ([`BoundaryCondition::Inflow`]) against a plug-flow mass balance:
//! * a box with free-slip side walls, water entering the bottom at U and leaving
//!   through the open top: the flow is the uniform plug u = U everywhere (the
//!   exact solution), and the outflow equals the inflow to round-off;
//! * an embedded pipe (cut cells) fed through the part of the bottom face inside
//!   it: the volume flux through every cross-section equals the inflow
//!   `sum A_f U` to round-off, and no water crosses the pipe wall;
//! * a domain with an inflow and no open face, or whose open face the inflow
//!   cannot reach, is refused (its volume cannot balance).

use ifprs_fvm::sdf::{AllFluid, PipeInterior};
use ifprs_fvm::*;

const U: Real = 0.05;

fn params(boundaries: Boundaries) -> FluidParams {
    let mut p = FluidParams::default();
    p.density = 998.2;
    p.kinematic_viscosity = 1.0e-6;
    p.gravity = Vec3::new(0.0, 0.0, -9.81);
    p.boundaries = boundaries;
    p
}

/// Volume flux through the z-faces of plane `k` [m^3/s].
fn plane_flux(s: &FluidSolver, nx: usize, ny: usize, h: Real, k: usize) -> Real {
    let w = s.face_velocity(2);
    let ap = s.geometry().face_aperture(2);
    (0..nx * ny).map(|c| ap[c + nx * ny * k] * h * h * w[c + nx * ny * k]).sum()
}

const NX: usize = 16;
const NZ: usize = 32;
const H: Real = 0.00625;

/// A pipe of radius 0.04 m along z in a 0.1 x 0.1 x 0.2 m box, fed at U through
/// the bottom face, the top face open; `closed_at`: the pipe ends closed at that
/// height [m] instead of running through the top face.
fn fed_pipe(closed_at: Option<Real>) -> Result<FluidSolver, FvmError> {
    let half = NX as Real * H / 2.0;
    let grid =
        Grid::uniform([NX, NX, NZ], Vec3::new(-half, -half, 0.0), Vec3::new(half, half, NZ as Real * H)).unwrap();
    let top = closed_at.unwrap_or(1.0);
    let pipe = PipeInterior::new(Vec3::new(0.0, 0.0, -1.0), Vec3::new(0.0, 0.0, top), 0.04)
        .closed_ends(false, closed_at.is_some());
    let geo = Geometry::from_sdf(&grid, &pipe, CutCellOptions::default()).unwrap();
    let b = Boundaries::default()
        .with(Side::ZMin, BoundaryCondition::Inflow { velocity: Vec3::new(0.0, 0.0, U) })
        .with(Side::ZMax, BoundaryCondition::OPEN);
    FluidSolver::new(grid, geo, params(b))
}

#[test]
fn water_entering_a_free_slip_box_leaves_it_as_a_uniform_plug() {
    let (nx, ny, nz, h) = (8, 8, 24, 0.0125);
    let grid =
        Grid::uniform([nx, ny, nz], Vec3::zeros(), Vec3::new(nx as Real * h, ny as Real * h, nz as Real * h)).unwrap();
    let geo = Geometry::from_sdf(&grid, &AllFluid, CutCellOptions::default()).unwrap();
    let mut b = Boundaries::default();
    for side in [Side::XMin, Side::XMax, Side::YMin, Side::YMax] {
        b = b.with(side, BoundaryCondition::FreeSlipWall);
    }
    b = b
        .with(Side::ZMin, BoundaryCondition::Inflow { velocity: Vec3::new(0.0, 0.0, U) })
        .with(Side::ZMax, BoundaryCondition::OPEN);
    let mut s = FluidSolver::new(grid, geo, params(b)).unwrap();
    for _ in 0..40 {
        s.step(2e-3).unwrap();
    }
    let w = s.face_velocity(2);
    let dev = w.iter().map(|w| (w - U).abs()).fold(0.0, Real::max);
    assert!(dev < 1e-9 * U, "plug flow: max |w - U| = {dev:e}");
    for axis in [0, 1] {
        let m = s.face_velocity(axis).iter().map(|u| u.abs()).fold(0.0, Real::max);
        assert!(m < 1e-9 * U, "no cross flow along axis {axis}: {m:e}");
    }
    let q_in = U * (nx as Real * h) * (ny as Real * h);
    let q_out = plane_flux(&s, nx, ny, h, nz);
    assert!((q_out / q_in - 1.0).abs() < 1e-12, "outflow {q_out:e} against inflow {q_in:e}");
}

#[test]
fn a_pipe_fed_through_its_end_carries_the_inflow_through_every_cross_section() {
    // both ends of the pipe on the domain faces
    let (nx, nz, h) = (NX, NZ, H);
    let mut s = fed_pipe(None).unwrap();
    for _ in 0..30 {
        let dt = s.stable_dt().min(2e-3);
        s.step(dt).unwrap();
    }
    let ap = s.geometry().face_aperture(2);
    let q_in: Real = (0..nx * nx).map(|c| ap[c] * h * h * U).sum();
    // the open area the grid resolves: faces whose centre lies in the wall are closed
    // (geometry.rs), 6 % of the circle at 12.8 cells across the diameter
    let area_ratio = q_in / (std::f64::consts::PI * 0.04 * 0.04 * U);
    assert!((area_ratio - 1.0).abs() < 0.1, "the inflow area is the pipe's: ratio {area_ratio}");
    for k in [0, 1, nz / 2, nz] {
        let q = plane_flux(&s, nx, nx, h, k);
        assert!((q / q_in - 1.0).abs() < 1e-9, "plane {k}: {q:e} against the inflow {q_in:e}");
    }
}

#[test]
fn an_inflow_without_an_open_face_is_refused() {
    let grid = Grid::uniform([4, 4, 4], Vec3::zeros(), Vec3::new(0.1, 0.1, 0.1)).unwrap();
    let geo = Geometry::from_sdf(&grid, &AllFluid, CutCellOptions::default()).unwrap();
    let b = Boundaries::default().with(Side::ZMin, BoundaryCondition::Inflow { velocity: Vec3::new(0.0, 0.0, U) });
    match FluidSolver::new(grid, geo, params(b)) {
        Err(e @ FvmError::InvalidBoundaries { .. }) => assert!(e.to_string().contains("open face"), "{e}"),
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("accepted an inflow into a closed box"),
    }
}

#[test]
fn an_inflow_into_fluid_sealed_off_from_the_open_face_is_refused() {
    // a pipe fed at the bottom whose top end is closed below the open top face:
    // the open face has no open area the pipe's water can reach
    match fed_pipe(Some(0.15)) {
        Err(e @ FvmError::InvalidBoundaries { .. }) => assert!(e.to_string().contains("cannot leave"), "{e}"),
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("accepted an inflow the open face cannot drain"),
    }
}
