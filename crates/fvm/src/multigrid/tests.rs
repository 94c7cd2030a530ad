#![allow(clippy::field_reassign_with_default)]
use super::*;
use crate::params::{BoundaryCondition, MultigridMode};
use crate::sdf::PipeInterior;
use ifprs_core::rng::Rng;
use ifprs_core::Vec3;

fn random_rhs(n: usize, seed: u64) -> Vec<Real> {
    let mut r = Rng::new(seed);
    (0..n).map(|_| r.uniform_in(-1.0, 1.0)).collect()
}

/// Brute-force check: after a solve the residual computed independently is small.
fn check_solution(grid: &Grid, geo: &Geometry, bnd: &Boundaries, mode: MultigridMode) -> MgReport {
    let mut p = MultigridParams::default();
    p.mode = mode;
    p.tolerance = 1e-10;
    p.max_coarse_cells = 8;
    let mut mg = Multigrid::for_geometry(grid, geo, bnd, p).unwrap();
    let mut b = random_rhs(grid.cells(), 3);
    for (c, s) in geo.solid_mask().iter().enumerate() {
        if *s {
            b[c] = 0.0;
        }
    }
    if mg.closed_regions() > 0 {
        let m = b.iter().sum::<Real>() / geo.fluid_cells() as Real;
        for (c, s) in geo.solid_mask().iter().enumerate() {
            if !*s {
                b[c] -= m;
            }
        }
    }
    let mut phi = vec![0.0; grid.cells()];
    let rep = mg.solve(&b, &mut phi).unwrap();
    // independent residual with the fine conductances
    let lv = &mg.fine;
    let map = lv.map;
    let mut xp = vec![0.0; map.lay.len()];
    let n = grid.n();
    for k in 0..n[2] {
        for j in 0..n[1] {
            for i in 0..n[0] {
                xp[map.at(i, j, k)] = phi[grid.index(i, j, k)];
            }
        }
    }
    lv.sync(&mut xp);
    let mut maxr: Real = 0.0;
    let mut maxb: Real = 0.0;
    for k in 0..n[2] {
        for j in 0..n[1] {
            for i in 0..n[0] {
                let c = grid.index(i, j, k);
                let cc = map.at(i, j, k);
                if geo.is_fluid(c) && lv.inv_diag[cc] != 0.0 {
                    maxr = maxr.max((lv.lx(&xp, cc) - b[c]).abs());
                    maxb = maxb.max(b[c].abs());
                }
            }
        }
    }
    assert!(maxr <= 1e-8 * maxb, "residual {maxr} vs {maxb}");
    eprintln!("MG {:?} levels {:?}", rep, mg.level_sizes());
    rep
}

#[test]
fn solves_dirichlet_neumann_and_periodic_problems() {
    let grid = Grid::uniform([12, 10, 9], Vec3::zeros(), Vec3::new(1.2, 1.0, 0.9)).unwrap();
    let geo = Geometry::all_fluid(&grid);
    for mode in [MultigridMode::Pcg, MultigridMode::VCycle] {
        let open = Boundaries::default().with(crate::params::Side::ZMax, BoundaryCondition::OPEN);
        let r = check_solution(&grid, &geo, &open, mode);
        assert!(r.mean_factor < 0.3, "{mode:?} open: {r:?}");
        let closed = Boundaries::default();
        let r = check_solution(&grid, &geo, &closed, mode);
        assert!(r.mean_factor < 0.3, "{mode:?} closed: {r:?}");
        let per = Boundaries::default().periodic(0).periodic(2);
        check_solution(&grid, &geo, &per, mode);
    }
}

#[test]
fn masked_pipe_with_cut_cells_converges_fast() {
    let h = 0.12 / 16.0;
    let grid =
        Grid::uniform([20, 20, 24], Vec3::new(-10.0 * h, -10.0 * h, 0.0), Vec3::new(10.0 * h, 10.0 * h, 24.0 * h))
            .unwrap();
    let pipe = PipeInterior::new(Vec3::new(0.0, 0.0, -1.0), Vec3::new(0.0, 0.0, 1.0), 0.06).closed_ends(false, false);
    let geo = Geometry::from_sdf(&grid, &pipe, Default::default()).unwrap();
    let bnd = Boundaries::default().with(crate::params::Side::ZMax, BoundaryCondition::OPEN);
    let r = check_solution(&grid, &geo, &bnd, MultigridMode::Pcg);
    assert!(r.mean_factor < 0.2, "{r:?}");
}

#[test]
fn two_d_mode_solves() {
    let grid = Grid::uniform_2d(32, 24, (0.0, 1.0), (0.0, 0.75), 0.1).unwrap();
    let geo = Geometry::all_fluid(&grid);
    check_solution(&grid, &geo, &Boundaries::default(), MultigridMode::Pcg);
}

#[test]
fn the_longest_axis_is_stored_with_unit_stride_and_a_flat_axis_outermost() {
    let m = FineMap::new([32, 32, 415]);
    assert_eq!(m.perm, [2, 0, 1]);
    assert_eq!(m.stride(2), 1);
    let m2 = FineMap::new([40, 1, 24]);
    assert_eq!(m2.perm, [0, 2, 1]);
    let m3 = FineMap::new([8, 8, 8]);
    assert_eq!(m3.perm, [0, 1, 2]);
    for (i, j, k) in [(0, 0, 0), (3, 5, 7), (7, 0, 2)] {
        let c = m3.at(i, j, k);
        assert_eq!(m3.lay.unpack(c), [i, j, k]);
    }
}

/// A thin wall inside one coarse block splits the block's aggregate in two: the
/// coarse level never couples cells the fine level keeps apart.
#[test]
fn a_wall_between_cells_of_one_block_splits_their_aggregate() {
    let grid = Grid::uniform([4, 2, 2], Vec3::zeros(), Vec3::new(0.4, 0.2, 0.2)).unwrap();
    let active = vec![true; grid.cells()];
    let mut p = MultigridParams::default();
    p.max_coarse_cells = 1;
    let mut mg = Multigrid::new(&grid, &active, [false; 3], p).unwrap();
    // a wall between x-cells 0 and 1 (inside the first 2 x 2 x 2 block)
    mg.set_coefficients(|a, f| if a == 0 && f[0] == 1 { 0.0 } else { 1.0 }, |_, _| 0.0).unwrap();
    assert_eq!(mg.level_sizes()[1], 3, "{:?}", mg.level_sizes());
}

/// Cells 16 times more strongly coupled along z than along x and y are aggregated
/// along z only (semi-coarsening where the grid is anisotropic).
#[test]
fn anisotropic_cells_are_aggregated_along_the_strong_axis() {
    let grid = Grid::uniform([4, 4, 4], Vec3::zeros(), Vec3::new(1.0, 1.0, 1.0)).unwrap();
    let active = vec![true; grid.cells()];
    let mut p = MultigridParams::default();
    p.max_coarse_cells = 1;
    let mut mg = Multigrid::new(&grid, &active, [false; 3], p).unwrap();
    mg.set_coefficients(|a, _| if a == 2 { 16.0 } else { 1.0 }, |_, _| 0.0).unwrap();
    // 64 cells in 8 blocks; each block splits into 4 z-pairs
    assert_eq!(mg.level_sizes()[1], 32, "{:?}", mg.level_sizes());
}

#[test]
fn vcycle_parts_account_for_the_cycles_of_a_solve_and_no_more() {
    let grid = Grid::uniform([24, 20, 18], Vec3::zeros(), Vec3::new(1.2, 1.0, 0.9)).unwrap();
    let geo = Geometry::all_fluid(&grid);
    let open = Boundaries::default().with(crate::params::Side::ZMax, BoundaryCondition::OPEN);
    let mut p = MultigridParams::default();
    p.tolerance = 1e-10;
    p.max_coarse_cells = 8;
    let mut mg = Multigrid::for_geometry(&grid, &geo, &open, p).unwrap();
    let before = mg.vcycle_parts();
    assert!(before.iter().all(|&t| t == 0.0), "no cycle yet: {before:?}");
    let b = random_rhs(grid.cells(), 11);
    let mut phi = vec![0.0; grid.cells()];
    let t0 = std::time::Instant::now();
    let rep = mg.solve(&b, &mut phi).unwrap();
    let wall = t0.elapsed().as_secs_f64();
    let parts = mg.vcycle_parts();
    assert!(rep.cycles > 0 && mg.levels() > 2, "{rep:?} levels {}", mg.levels());
    // every part ran (coarse levels exist), and the parts lie inside the solve's wall time
    assert!(parts.iter().all(|&t| t > 0.0), "{parts:?}");
    assert!(parts.iter().sum::<Real>() <= wall, "{parts:?} against the solve's {wall} s");
    // a second solve adds to the sums
    let _ = mg.solve(&b, &mut phi).unwrap();
    assert!(mg.vcycle_parts().iter().zip(&parts).all(|(a, b)| a > b));
}
