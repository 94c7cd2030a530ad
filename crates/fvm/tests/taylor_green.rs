//! Taylor-Green vortex (2D mode, periodic x and z): kinetic-energy decay
//! against the analytic `E(t) = E0 exp(-4 nu t)` and second-order spatial
//! convergence of the velocity error over three grids.

mod common;
use ifprs_fvm::*;
use std::f64::consts::PI;

struct Run {
    n: usize,
    err_l2: Real,
    energy_err: Real,
    steps: u64,
}

fn run(n: usize, scheme: AdvectionScheme, nu: Real, t_end: Real, courant: Real) -> Run {
    let grid = Grid::uniform_2d(n, n, (0.0, 2.0 * PI), (0.0, 2.0 * PI), 2.0 * PI / n as Real).unwrap();
    let geo = Geometry::all_fluid(&grid);
    let mut p = FluidParams::default();
    p.density = 1.0;
    p.kinematic_viscosity = nu;
    p.gravity = Vec3::zeros();
    p.advection = scheme;
    p.boundaries = Boundaries::default().periodic(0).periodic(2);
    p.max_dt = 1.0;
    let mut s = FluidSolver::new(grid.clone(), geo, p).unwrap();
    s.set_velocity(|x| Vec3::new(x.x.sin() * x.z.cos(), 0.0, -x.x.cos() * x.z.sin())).unwrap();
    // fixed dt proportional to h (Courant `courant` on the initial field, |u| <= 1 per axis)
    let h = 2.0 * PI / n as Real;
    let nsteps = (t_end / (courant * h / 2.0)).ceil() as usize;
    let dt = t_end / nsteps as Real;
    for _ in 0..nsteps {
        let r = s.step(dt).unwrap();
        assert!(r.continuity_residual < 1e-9, "continuity {}", r.continuity_residual);
    }
    let f = (-2.0 * nu * t_end).exp();
    let ux = s.face_velocity(0);
    let uz = s.face_velocity(2);
    let (mut e2, mut r2, mut ke) = (0.0, 0.0, 0.0);
    for k in 0..n {
        for i in 0..=n {
            let x = grid.faces(0)[i];
            let z = grid.centers(2)[k];
            let exact = x.sin() * z.cos() * f;
            let v = ux[i + (n + 1) * k];
            if i < n {
                e2 += (v - exact).powi(2);
                r2 += exact * exact;
                ke += v * v;
            }
        }
    }
    for k in 0..=n {
        for i in 0..n {
            let x = grid.centers(0)[i];
            let z = grid.faces(2)[k];
            let exact = -x.cos() * z.sin() * f;
            let v = uz[i + n * k];
            if k < n {
                e2 += (v - exact).powi(2);
                r2 += exact * exact;
                ke += v * v;
            }
        }
    }
    // discrete initial energy is exactly n^2 / 2 * ... ; compare the ratio
    let ke0 = {
        let mut e = 0.0;
        for k in 0..n {
            for i in 0..n {
                let (x, z) = (grid.faces(0)[i], grid.centers(2)[k]);
                e += (x.sin() * z.cos()).powi(2);
                let (x, z) = (grid.centers(0)[i], grid.faces(2)[k]);
                e += (x.cos() * z.sin()).powi(2);
            }
        }
        e
    };
    let decay = ke / ke0;
    let exact_decay = (-4.0 * nu * t_end).exp();
    Run { n, err_l2: (e2 / r2).sqrt(), energy_err: (decay / exact_decay - 1.0).abs(), steps: s.steps() }
}

#[test]
fn taylor_green_decay_and_second_order_quick() {
    let nu = 0.05;
    let t = 0.5;
    let runs: Vec<Run> = [16, 32, 64].iter().map(|&n| run(n, AdvectionScheme::Central, nu, t, 0.4)).collect();
    for w in runs.windows(2) {
        let o = common::order(w[0].err_l2, w[1].err_l2, 2.0);
        eprintln!("n {} -> {}: err {:.3e} -> {:.3e}, order {o:.2}", w[0].n, w[1].n, w[0].err_l2, w[1].err_l2);
        assert!(o > 1.8, "observed order {o}");
    }
    assert!(runs[2].energy_err < 2e-3, "energy decay error {}", runs[2].energy_err);
}
