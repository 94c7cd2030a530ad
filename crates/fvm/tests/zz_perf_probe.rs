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

#[test]
#[ignore]
fn courant_stability_probe() {
    use std::f64::consts::PI;
    for scheme in [AdvectionScheme::Central, AdvectionScheme::LimitedLinear] {
        for c in [0.5, 0.7, 0.9, 1.0] {
            let n = 32;
            let grid = Grid::uniform_2d(n, n, (0.0, 2.0 * PI), (0.0, 2.0 * PI), 0.2).unwrap();
            let mut p = FluidParams::default();
            p.density = 1.0;
            p.kinematic_viscosity = 1e-5;
            p.gravity = Vec3::zeros();
            p.advection = scheme;
            p.boundaries = Boundaries::default().periodic(0).periodic(2);
            p.max_dt = 10.0;
            let mut s = FluidSolver::new(grid.clone(), Geometry::all_fluid(&grid), p).unwrap();
            // TGV plus a small perturbation (breaks the symmetry)
            s.set_velocity(|x| {
                Vec3::new(
                    x.x.sin() * x.z.cos() + 0.05 * (3.0 * x.z).sin(),
                    0.0,
                    -x.x.cos() * x.z.sin() + 0.05 * (2.0 * x.x).cos(),
                )
            })
            .unwrap();
            let e0: Real = (0..grid.cells()).map(|i| s.u()[i].powi(2) + s.w()[i].powi(2)).sum();
            let h = 2.0 * PI / n as Real;
            let mut ok = true;
            let mut emax: Real = 1.0;
            for _ in 0..3000 {
                // fixed dt at the target Courant number of the initial peak speed (sum of |u|+|w| <= ~2.1)
                let dt = c * h / 2.1;
                match s.step(dt) {
                    Ok(_) => {}
                    Err(e) => {
                        eprintln!("{scheme:?} C {c}: {e}");
                        ok = false;
                        break;
                    }
                }
                let e: Real = (0..grid.cells()).map(|i| s.u()[i].powi(2) + s.w()[i].powi(2)).sum();
                emax = emax.max(e / e0);
                if !(e / e0 < 10.0) {
                    ok = false;
                    break;
                }
            }
            eprintln!("{scheme:?} C {c}: t {:.1} stable {ok} max energy ratio {emax:.4}", s.time());
        }
    }
}
