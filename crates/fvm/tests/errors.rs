//! Bad input is reported with the offending cell / value / limit / residual,
//! never as a panic or NaN-filled fields, and a failed step commits nothing.

use ifprs_fvm::sdf::BoxShape;
use ifprs_fvm::*;

fn small() -> FluidSolver {
    let grid = Grid::uniform([8, 6, 10], Vec3::zeros(), Vec3::new(0.08, 0.06, 0.1)).unwrap();
    let geo = Geometry::all_fluid(&grid);
    let mut p = FluidParams::default();
    p.boundaries = Boundaries::default().with(Side::ZMax, BoundaryCondition::OPEN);
    FluidSolver::new(grid, geo, p).unwrap()
}

#[test]
fn non_positive_spacing_names_axis_and_cell() {
    let e = Grid::new(vec![0.0, 0.1, 0.2], vec![0.0, 0.1, 0.05, 0.3], vec![0.0, 1.0]).unwrap_err();
    assert!(matches!(e, FvmError::NonPositiveSpacing { axis: 1, index: 1, width } if width < 0.0), "{e}");
    assert!(e.to_string().contains("axis 1 at cell 1"));
}

#[test]
fn grid_without_fluid_is_an_error() {
    let grid = Grid::uniform([4, 4, 4], Vec3::zeros(), Vec3::new(1.0, 1.0, 1.0)).unwrap();
    let outside = BoxShape::new(Vec3::new(2.0, 2.0, 2.0), Vec3::new(3.0, 3.0, 3.0));
    let e = Geometry::from_sdf(&grid, &outside, CutCellOptions::default()).unwrap_err();
    assert_eq!(e, FvmError::NoFluidCells { cells: 64 });
}

#[test]
fn fixed_dt_above_the_courant_limit_names_cell_number_and_limit() {
    let mut s = small();
    s.set_velocity(|x| Vec3::new(0.0, 0.0, if x.x > 0.05 && x.z > 0.05 { 2.0 } else { 0.1 })).unwrap();
    let dt = 0.01; // 2 m/s * 0.01 s / 0.01 m = 2 > 1
    let before = s.w().as_slice().to_vec();
    let e = s.step(dt).unwrap_err();
    match e {
        FvmError::CourantAboveLimit { cell, courant, limit, dt: d } => {
            assert!(cell[0] >= 5 && cell[2] >= 4, "cell {cell:?}");
            assert!((courant - 2.0).abs() < 1e-9, "courant {courant}");
            assert_eq!(limit, COURANT_LIMIT);
            assert_eq!(d, dt);
        }
        other => panic!("unexpected {other}"),
    }
    assert_eq!(s.time(), 0.0);
    assert_eq!(s.w().as_slice(), &before[..]);
    // the adaptive step respects the target Courant number
    let r = s.step_adaptive().unwrap();
    assert!(r.courant <= s.params().courant_max * (1.0 + 1e-12));
}

#[test]
fn the_courant_guard_accepts_a_step_just_inside_its_limit_and_refuses_one_just_outside() {
    // docs/stability.md, "Fluid Courant number": results stay accurate up to the limit,
    // so the guard sits at the limit itself (2 m/s in 0.01 m cells: C = 200 dt)
    let fast = |x: Vec3| Vec3::new(0.0, 0.0, if x.x > 0.05 && x.z > 0.05 { 2.0 } else { 0.1 });
    let mut s = small();
    s.set_velocity(fast).unwrap();
    let r = s.step(0.99 * COURANT_LIMIT / 200.0).unwrap();
    assert!(r.courant <= COURANT_LIMIT && r.courant > 0.98 * COURANT_LIMIT, "courant {}", r.courant);
    let mut s = small();
    s.set_velocity(fast).unwrap();
    let e = s.step(1.01 * COURANT_LIMIT / 200.0).unwrap_err();
    assert!(matches!(e, FvmError::CourantAboveLimit { .. }), "{e}");
}

#[test]
fn fixed_dt_above_the_viscous_limit_is_an_error() {
    let grid = Grid::uniform([8, 6, 10], Vec3::zeros(), Vec3::new(0.08, 0.06, 0.1)).unwrap();
    let mut p = FluidParams::default();
    p.kinematic_viscosity = 1.0;
    let mut s = FluidSolver::new(grid.clone(), Geometry::all_fluid(&grid), p).unwrap();
    let e = s.step(1e-3).unwrap_err();
    assert!(
        matches!(e, FvmError::ViscousNumberAboveLimit { limit, number, .. } if limit == VISCOUS_LIMIT && number > 1.0),
        "{e}"
    );
}

#[test]
fn a_solver_that_fails_to_converge_reports_cycles_and_residual() {
    let grid = Grid::uniform([16, 8, 16], Vec3::zeros(), Vec3::new(0.16, 0.08, 0.16)).unwrap();
    let mut p = FluidParams::default();
    p.boundaries = Boundaries::default().with(Side::ZMax, BoundaryCondition::OPEN);
    p.pressure.max_cycles = 2;
    p.pressure.tolerance = 1e-15;
    let mut s = FluidSolver::new(grid.clone(), Geometry::all_fluid(&grid), p).unwrap();
    s.set_velocity(|x| Vec3::new((40.0 * x.z).sin() * 0.1, 0.0, (30.0 * x.x).cos() * 0.1)).unwrap();
    let before = s.u().as_slice().to_vec();
    let e = s.step(1e-3).unwrap_err();
    match e {
        FvmError::SolverNotConverged { iterations, residual, tolerance } => {
            assert_eq!(iterations, 2);
            assert!(residual > tolerance && residual.is_finite(), "{residual} {tolerance}");
        }
        other => panic!("unexpected {other}"),
    }
    assert_eq!(s.steps(), 0);
    assert_eq!(s.u().as_slice(), &before[..]);
    assert!(s.u().as_slice().iter().all(|v| v.is_finite()));
}

#[test]
fn non_finite_or_out_of_range_inputs_name_field_and_cell() {
    let mut s = small();
    let grid = s.grid().clone();
    let c = grid.index(3, 2, 7);
    s.force_density_x_mut()[c] = Real::NAN;
    let e = s.step(1e-3).unwrap_err();
    assert!(matches!(e, FvmError::InvalidField { field: "force_density_x", cell: [3, 2, 7], .. }), "{e}");
    s.force_density_x_mut()[c] = 0.0;
    s.alpha_c_mut()[c] = 1.5;
    let e = s.step(1e-3).unwrap_err();
    assert!(
        matches!(e, FvmError::InvalidField { field: "alpha_c", cell: [3, 2, 7], value, .. } if value == 1.5),
        "{e}"
    );
    s.alpha_c_mut()[c] = 0.5;
    s.drag_coeff_mut()[c] = -1.0;
    let e = s.step(1e-3).unwrap_err();
    assert!(matches!(e, FvmError::InvalidField { field: "drag_coeff", .. }), "{e}");
    s.drag_coeff_mut()[c] = 0.0;
    assert!(matches!(s.step(Real::NAN), Err(FvmError::InvalidTimeStep { .. })));
    assert!(matches!(s.step(-1.0), Err(FvmError::InvalidTimeStep { .. })));
    // now valid again
    s.alpha_c_prev_mut()[c] = 0.5;
    s.step(1e-3).unwrap();
    for a in 0..3 {
        assert!(s.velocity(a).as_slice().iter().all(|v| v.is_finite()));
    }
}

#[test]
fn invalid_parameters_and_mismatched_geometry() {
    let grid = Grid::uniform([4, 4, 4], Vec3::zeros(), Vec3::new(1.0, 1.0, 1.0)).unwrap();
    let geo = Geometry::all_fluid(&grid);
    let mut p = FluidParams::default();
    p.density = -1.0;
    assert!(matches!(
        FluidSolver::new(grid.clone(), geo.clone(), p),
        Err(FvmError::InvalidParameter { name: "density", .. })
    ));
    let mut p = FluidParams::default();
    p.courant_max = 2.0;
    assert!(
        matches!(FluidSolver::new(grid.clone(), geo.clone(), p), Err(FvmError::InvalidParameter { name: "courant_max", max, .. }) if max == COURANT_LIMIT)
    );
    let mut p = FluidParams::default();
    p.boundaries = Boundaries::default().with(Side::XMin, BoundaryCondition::Periodic);
    assert!(matches!(FluidSolver::new(grid.clone(), geo.clone(), p), Err(FvmError::InvalidBoundaries { .. })));
    let other = Grid::uniform([4, 4, 5], Vec3::zeros(), Vec3::new(1.0, 1.0, 1.0)).unwrap();
    assert!(matches!(FluidSolver::new(other, geo, FluidParams::default()), Err(FvmError::SizeMismatch { .. })));
}
