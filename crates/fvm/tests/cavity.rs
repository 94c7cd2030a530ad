//! Lid-driven cavity (2D mode) against Ghia, Ghia & Shin (1982): the maximum
//! deviation of the centreline profiles must stay under 2 % of the lid speed
//! at 128 x 128 for Re = 100 and Re = 1000.
//!
//! The 128 x 128 runs take 10-30 minutes (40-50 k steps) and are ignored by default:
//! `cargo test --release -p ifprs-fvm --test cavity -- --ignored`
//! (they write their tables to docs/verification.md, "Fluid").

mod common;
#[path = "data/ghia1982.rs"]
mod ghia;

use ifprs_fvm::*;

pub struct Cavity {
    pub n: usize,
    pub re: Real,
    pub t: Real,
    pub steps: u64,
    pub u_dev: Vec<(Real, Real, Real)>, // (y, computed, Ghia)
    pub v_dev: Vec<(Real, Real, Real)>,
    pub max_dev: Real,
    pub change_rate: Real,
    pub mean_cycles: Real,
    pub mean_factor: Real,
    pub max_continuity: Real,
    pub wall_s: Real,
}

fn interp(xs: &[Real], ys: &[Real], x: Real) -> Real {
    for i in 0..xs.len() - 1 {
        if x >= xs[i] && x <= xs[i + 1] {
            let t = (x - xs[i]) / (xs[i + 1] - xs[i]);
            return ys[i] + t * (ys[i + 1] - ys[i]);
        }
    }
    if x < xs[0] {
        ys[0]
    } else {
        ys[ys.len() - 1]
    }
}

/// Runs the cavity to steady state (relative change rate of the face velocities
/// below `tol` per unit time, or `t_max`).
pub fn cavity(n: usize, re: Real, scheme: AdvectionScheme, t_max: Real, tol: Real) -> Cavity {
    let grid = Grid::uniform_2d(n, n, (0.0, 1.0), (0.0, 1.0), 1.0 / n as Real).unwrap();
    let geo = Geometry::all_fluid(&grid);
    let mut p = FluidParams::default();
    p.density = 1.0;
    p.kinematic_viscosity = 1.0 / re;
    p.gravity = Vec3::zeros();
    p.advection = scheme;
    p.courant_max = 0.5;
    p.viscous_number_max = 0.5;
    p.max_dt = 1.0;
    p.boundaries =
        Boundaries::default().with(Side::ZMax, BoundaryCondition::NoSlipWall { velocity: Vec3::new(1.0, 0.0, 0.0) });
    let mut s = FluidSolver::new(grid.clone(), geo, p).unwrap();
    let t0 = std::time::Instant::now();
    let mut prev = (s.face_velocity(0), s.face_velocity(2));
    let mut t_prev = 0.0;
    let mut change_rate = Real::INFINITY;
    let (mut cycles, mut lf, mut nsolves) = (0usize, 0.0, 0usize);
    let mut max_cont: Real = 0.0;
    let (mut tmom, mut tpre) = (0.0, 0.0);
    while s.time() < t_max {
        let r = s.step_adaptive().unwrap();
        tmom += r.time_momentum_s;
        tpre += r.time_pressure_s;
        max_cont = max_cont.max(r.continuity_residual);
        if r.pressure.cycles > 0 {
            cycles += r.pressure.cycles;
            lf += r.pressure.mean_factor.ln();
            nsolves += 1;
        }
        if s.steps() % 200 == 0 {
            let cur = (s.face_velocity(0), s.face_velocity(2));
            let d = cur
                .0
                .iter()
                .zip(&prev.0)
                .chain(cur.1.iter().zip(&prev.1))
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, Real::max);
            change_rate = d / (s.time() - t_prev);
            prev = cur;
            t_prev = s.time();
            if change_rate < tol {
                break;
            }
        }
    }
    eprintln!("cavity {n} Re {re}: momentum {tmom:.2} s, pressure {tpre:.2} s, steps {}", s.steps());
    if std::env::var("FVM_PHASES").is_ok() {
        for (name, t) in s.phase_times() {
            eprintln!("  {name:50} {t:.3}");
        }
    }
    // centreline profiles: u on the faces x = 0.5, w on the faces z = 0.5
    let ux = s.face_velocity(0);
    let uz = s.face_velocity(2);
    let (ic, kc) = (n / 2, n / 2);
    let mut zs = vec![0.0];
    let mut us = vec![0.0];
    for k in 0..n {
        zs.push(grid.centers(2)[k]);
        us.push(ux[ic + (n + 1) * k]);
    }
    zs.push(1.0);
    us.push(1.0);
    let mut xs = vec![0.0];
    let mut ws = vec![0.0];
    for i in 0..n {
        xs.push(grid.centers(0)[i]);
        ws.push(uz[i + n * kc]);
    }
    xs.push(1.0);
    ws.push(0.0);
    let (gu, gv) = if re < 500.0 { (&ghia::U_RE100, &ghia::V_RE100) } else { (&ghia::U_RE1000, &ghia::V_RE1000) };
    let mut max_dev: Real = 0.0;
    let mut u_dev = Vec::new();
    let mut v_dev = Vec::new();
    for (i, &y) in ghia::Y.iter().enumerate() {
        let c = interp(&zs, &us, y);
        max_dev = max_dev.max((c - gu[i]).abs());
        u_dev.push((y, c, gu[i]));
    }
    for (i, &x) in ghia::X.iter().enumerate() {
        let c = interp(&xs, &ws, x);
        max_dev = max_dev.max((c - gv[i]).abs());
        v_dev.push((x, c, gv[i]));
    }
    Cavity {
        n,
        re,
        t: s.time(),
        steps: s.steps(),
        u_dev,
        v_dev,
        max_dev,
        change_rate,
        mean_cycles: cycles as Real / nsolves.max(1) as Real,
        mean_factor: (lf / nsolves.max(1) as Real).exp(),
        max_continuity: max_cont,
        wall_s: t0.elapsed().as_secs_f64(),
    }
}

fn table(c: &Cavity) -> String {
    let mut s = format!(
        "Re = {}, {}x{} (2D mode), t = {:.1} ({} steps, final max |du/dt| = {:.1e}), wall {:.0} s; \
         pressure: {:.1} PCG-MG cycles per step on average, mean reduction factor {:.3}; \
         max continuity residual {:.1e}. **Max deviation {:.4} (= {:.2} % of the lid speed).**\n\n",
        c.re,
        c.n,
        c.n,
        c.t,
        c.steps,
        c.change_rate,
        c.wall_s,
        c.mean_cycles,
        c.mean_factor,
        c.max_continuity,
        c.max_dev,
        100.0 * c.max_dev
    );
    s.push_str("| y | u(0.5, y) ifprs | Ghia | dev | | x | v(x, 0.5) ifprs | Ghia | dev |\n|---|---|---|---|---|---|---|---|---|\n");
    for (a, b) in c.u_dev.iter().zip(&c.v_dev) {
        s.push_str(&format!(
            "| {:.4} | {:.5} | {:.5} | {:+.4} | | {:.4} | {:.5} | {:.5} | {:+.4} |\n",
            a.0,
            a.1,
            a.2,
            a.1 - a.2,
            b.0,
            b.1,
            b.2,
            b.1 - b.2
        ));
    }
    s
}

#[test]
fn cavity_re100_coarse_smoke() {
    // 32 x 32 in a few seconds: the profile is already close to Ghia's.
    let c = cavity(32, 100.0, AdvectionScheme::LimitedLinear, 30.0, 1e-4);
    eprintln!("{}", table(&c));
    assert!(c.max_dev < 0.03, "max deviation {}", c.max_dev);
    assert!(c.max_continuity < 1e-9);
}

#[test]
#[ignore = "10-30 min: cargo test --release -p ifprs-fvm --test cavity -- --ignored"]
fn cavity_re100_128_against_ghia() {
    let c = cavity(128, 100.0, AdvectionScheme::LimitedLinear, 60.0, 1e-5);
    common::write_case(
        "Lid-driven cavity, Re = 100 (Ghia, Ghia & Shin 1982)",
        &format!(
            "Command: `cargo test --release -p ifprs-fvm --test cavity -- --ignored cavity_re100_128`\n\n{}",
            table(&c)
        ),
    );
    assert!(c.max_dev < 0.02, "max deviation {}", c.max_dev);
}

#[test]
#[ignore = "10-30 min: cargo test --release -p ifprs-fvm --test cavity -- --ignored"]
fn cavity_re1000_128_against_ghia() {
    let c = cavity(128, 1000.0, AdvectionScheme::LimitedLinear, 150.0, 1e-5);
    common::write_case(
        "Lid-driven cavity, Re = 1000 (Ghia, Ghia & Shin 1982)",
        &format!(
            "Command: `cargo test --release -p ifprs-fvm --test cavity -- --ignored cavity_re1000_128`\n\n{}",
            table(&c)
        ),
    );
    assert!(c.max_dev < 0.02, "max deviation {}", c.max_dev);
}
