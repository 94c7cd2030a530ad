//! Results do not depend on the number of rayon threads: every reduction is
//! a per-slab partial combined in slab order, the smoother is red-black.

use ifprs_fvm::sdf::{BoxShape, PipeInterior, Union};
use ifprs_fvm::*;

fn run() -> Vec<Vec<Real>> {
    // large enough that the parallel loops split (> 16k elements per array)
    let grid = Grid::uniform([24, 20, 40], Vec3::zeros(), Vec3::new(0.24, 0.2, 0.4)).unwrap();
    let pipe = PipeInterior::new(Vec3::new(0.12, 0.1, 0.1), Vec3::new(0.15, 0.1, 0.45), 0.05);
    let tank = BoxShape::new(Vec3::new(-1.0, -1.0, -1.0), Vec3::new(1.0, 1.0, 0.12));
    let geo = Geometry::from_sdf(&grid, &Union(pipe, tank), CutCellOptions::default()).unwrap();
    let mut p = FluidParams::default();
    p.turbulence = Turbulence::Wale { cw: 0.325 };
    p.boundaries = Boundaries::default().with(Side::XMin, BoundaryCondition::OPEN);
    let mut s = FluidSolver::new(grid.clone(), geo, p).unwrap();
    for c in 0..grid.cells() {
        let [i, j, k] = grid.ijk(c);
        let x = grid.cell_center(i, j, k);
        s.force_density_z_mut()[c] = -200.0 * ((20.0 * x.x).sin() + (15.0 * x.z).cos());
        s.alpha_c_mut()[c] = 0.8 + 0.1 * (25.0 * x.y).sin();
        s.alpha_c_prev_mut()[c] = 0.8 + 0.1 * (25.0 * x.y + 0.01).sin();
        s.drag_coeff_mut()[c] = 50.0;
    }
    for _ in 0..4 {
        s.step(5e-3).unwrap();
    }
    vec![
        s.u().as_slice().to_vec(),
        s.v().as_slice().to_vec(),
        s.w().as_slice().to_vec(),
        s.p().as_slice().to_vec(),
        s.nu_sgs().as_slice().to_vec(),
    ]
}

#[test]
fn fields_are_bitwise_identical_for_1_and_2_threads() {
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap().install(run);
    let two = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap().install(run);
    let three = rayon::ThreadPoolBuilder::new().num_threads(3).build().unwrap().install(run);
    assert!(one[0].iter().any(|v| *v != 0.0));
    assert_eq!(one, two);
    assert_eq!(one, three);
}
