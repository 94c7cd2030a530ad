//! Temporary profiling probe (removed before the final commit).
use ifprs_fvm::cases::{ifp_scene, IfpScene};
use ifprs_fvm::*;

#[test]
#[ignore]
fn perf_pipe_step() {
    let cell: Real = std::env::var("CELL").ok().and_then(|s| s.parse().ok()).unwrap_or(0.0075);
    let t0 = std::time::Instant::now();
    let (grid, geo, bnd) = ifp_scene(&IfpScene::default().with_angle(90.0).with_cell(cell)).unwrap();
    eprintln!("scene {:.2}s cells {} fluid {}", t0.elapsed().as_secs_f64(), grid.cells(), geo.fluid_cells());
    let mut p = FluidParams::default();
    p.boundaries = bnd;
    let t0 = std::time::Instant::now();
    let mut s = FluidSolver::new(grid.clone(), geo, p).unwrap();
    eprintln!("solver {:.2}s cut nodes {:?}", t0.elapsed().as_secs_f64(), s.cut_nodes());
    for c in 0..grid.cells() {
        let [i, j, k] = grid.ijk(c);
        if grid.cell_center(i, j, k).z > 0.3 {
            s.force_density_z_mut()[c] = -3000.0;
            s.drag_coeff_mut()[c] = 200.0;
        }
    }
    for it in 0..12 {
        let r = s.step_adaptive().unwrap();
        if it == 11 {
            for (n, t) in s.phase_times() {
                eprintln!("{n:50} {t:.3}");
            }
        }
        eprintln!(
            "step {it}: dt {:.2e} mom {:.4} pre {:.4} cycles {} factor {:.3} C {:.3}",
            r.dt, r.time_momentum_s, r.time_pressure_s, r.pressure.cycles, r.pressure.mean_factor, r.courant
        );
    }
}

#[test]
#[ignore]
fn perf_mg_solve() {
    let (grid, geo, bnd) = ifp_scene(&IfpScene::default().with_angle(90.0)).unwrap();
    let mut p = MultigridParams::default();
    p.tolerance = 1e-10;
    let mut mg = Multigrid::for_geometry(&grid, &geo, &bnd, p).unwrap();
    let mut rng = ifprs_core::rng::Rng::new(7);
    let b: Vec<Real> =
        (0..grid.cells()).map(|c| if geo.is_fluid(c) { rng.uniform_in(-1.0, 1.0) } else { 0.0 }).collect();
    let mut phi = vec![0.0; grid.cells()];
    let t0 = std::time::Instant::now();
    let mut cyc = 0;
    for _ in 0..8 {
        cyc += mg.solve(&b, &mut phi).unwrap().cycles;
    }
    let t = t0.elapsed().as_secs_f64();
    eprintln!("{cyc} cycles in {t:.3} s: {:.1} ms per cycle", 1e3 * t / cyc as Real);
}
