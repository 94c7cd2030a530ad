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
    decay: Real,
    exact_decay: Real,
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
    Run {
        n,
        err_l2: (e2 / r2).sqrt(),
        energy_err: (decay / exact_decay - 1.0).abs(),
        steps: s.steps(),
        decay,
        exact_decay,
    }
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

#[test]
#[ignore = "cargo test --release -p ifprs-fvm --test taylor_green -- --ignored"]
fn taylor_green_convergence_table() {
    let (nu, t) = (0.01, 2.0);
    let mut body = String::from(
        "Command: `cargo test --release -p ifprs-fvm --test taylor_green -- --ignored`\n\n\
         2D mode, [0, 2 pi]^2 periodic, u = sin x cos z F, w = -cos x sin z F, F = exp(-2 nu t), nu = 0.01, \
         t = 2, fixed dt at Courant 0.4 (dt proportional to h, so the AB2 time error is second order too). \
         err = relative L2 error of the face velocities; energy = discrete kinetic energy ratio E(t)/E(0) against \
         exp(-4 nu t).\n\n\
         | scheme | n | steps | err | order | E(t)/E(0) | exact | rel. energy error |\n|---|---|---|---|---|---|---|---|\n",
    );
    for scheme in [AdvectionScheme::Central, AdvectionScheme::LimitedLinear] {
        let runs: Vec<Run> = [16, 32, 64, 128].iter().map(|&n| run(n, scheme, nu, t, 0.4)).collect();
        for (i, r) in runs.iter().enumerate() {
            let o = if i > 0 { format!("{:.2}", common::order(runs[i - 1].err_l2, r.err_l2, 2.0)) } else { "-".into() };
            body.push_str(&format!(
                "| {:?} | {} | {} | {:.3e} | {} | {:.6} | {:.6} | {:.2e} |\n",
                scheme, r.n, r.steps, r.err_l2, o, r.decay, r.exact_decay, r.energy_err
            ));
        }
        if scheme == AdvectionScheme::Central {
            for w in runs.windows(2) {
                assert!(common::order(w[0].err_l2, w[1].err_l2, 2.0) > 1.8);
            }
        }
    }
    common::write_case("Taylor-Green vortex (periodic, 2D mode)", &body);
}

/// The coupling outputs against the analytic vortex: p = (rho/4)(cos 2x + cos 2z) F^2,
/// grad p, div tau = rho nu lap u = -2 rho nu u, Du/Dt = -grad p / rho + nu lap u.
#[test]
fn coupling_outputs_match_the_analytic_vortex() {
    let (n, nu, rho) = (48usize, 0.05, 2.0);
    let grid = Grid::uniform_2d(n, n, (0.0, 2.0 * PI), (0.0, 2.0 * PI), 2.0 * PI / n as Real).unwrap();
    let mut p = FluidParams::default();
    p.density = rho;
    p.kinematic_viscosity = nu;
    p.gravity = Vec3::new(0.3, 0.0, -1.2);
    p.hydrostatic_origin = Vec3::new(1.0, 0.0, 2.0);
    p.advection = AdvectionScheme::Central;
    p.boundaries = Boundaries::default().periodic(0).periodic(2);
    p.max_dt = 1.0;
    let mut s = FluidSolver::new(grid.clone(), Geometry::all_fluid(&grid), p.clone()).unwrap();
    s.set_velocity(|x| Vec3::new(x.x.sin() * x.z.cos(), 0.0, -x.x.cos() * x.z.sin())).unwrap();
    let h = 2.0 * PI / n as Real;
    let dt = 0.2 * h;
    for _ in 0..40 {
        s.step(dt).unwrap();
    }
    let f = (-2.0 * nu * s.time()).exp();
    let (mut e_gp, mut e_vs, mut e_dd, mut e_p, mut e_pd): (Real, Real, Real, Real, Real) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut pd_mean = 0.0;
    for c in 0..grid.cells() {
        pd_mean += s.p_dyn()[c] / grid.cells() as Real;
    }
    for c in 0..grid.cells() {
        let [i, j, k] = grid.ijk(c);
        let x = grid.cell_center(i, j, k);
        let (sx, cx, sz, cz) = (x.x.sin(), x.x.cos(), x.z.sin(), x.z.cos());
        let u = Vec3::new(sx * cz * f, 0.0, -cx * sz * f);
        let pdyn = 0.25 * rho * ((2.0 * x.x).cos() + (2.0 * x.z).cos()) * f * f;
        let gp = Vec3::new(-0.5 * rho * (2.0 * x.x).sin() * f * f, 0.0, -0.5 * rho * (2.0 * x.z).sin() * f * f);
        for a in [0, 2] {
            let grad_full = gp[a] + rho * p.gravity[a];
            e_gp = e_gp.max((s.grad_p(a)[c] - grad_full).abs());
            e_vs = e_vs.max((s.visc(a)[c] - (-2.0 * rho * nu * u[a])).abs());
            e_dd = e_dd.max((s.dudt(a)[c] - (-gp[a] / rho - 2.0 * nu * u[a])).abs());
        }
        // the full pressure is hydrostatic + p_dyn (p_dyn known up to a constant in a periodic box)
        let hyd = rho * p.gravity.dot(&(x - p.hydrostatic_origin));
        e_p = e_p.max((s.p()[c] - hyd - s.p_dyn()[c]).abs());
        e_pd = e_pd.max(((s.p_dyn()[c] - pd_mean) - pdyn).abs());
    }
    // amplitudes: grad p ~ rho/2 = 1, visc ~ 2 rho nu = 0.2, Du/Dt ~ 0.5
    assert!(e_gp < 0.02, "grad p error {e_gp}");
    assert!(e_vs < 0.2 * 0.02, "visc error {e_vs}");
    assert!(e_dd < 0.02, "Du/Dt error {e_dd}");
    assert!(e_p < 1e-9, "p - hydrostatic - p_dyn = {e_p}");
    assert!(e_pd < 0.02, "dynamic pressure error {e_pd} (amplitude 1)");
    eprintln!("grad p {e_gp:.2e}, visc {e_vs:.2e}, Du/Dt {e_dd:.2e}, p_dyn {e_pd:.2e}");
}
