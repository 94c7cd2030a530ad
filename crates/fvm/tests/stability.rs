//! Advective stability of the AB2 time integration with fixed time steps:
//! a nearly inviscid (nu = 1e-5) perturbed Taylor-Green vortex, 32^2, run
//! for 3000 steps at fixed Courant numbers 0.5-1.0 with both advection
//! schemes. A run "fails" when the kinetic energy grows tenfold or the
//! solver rejects a step because the Courant number has grown past the limit.
//! `cargo test --release -p ifprs-fvm --test stability -- --ignored`
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod common;
use ifprs_fvm::*;
use std::f64::consts::PI;

fn probe(scheme: AdvectionScheme, c: Real) -> (bool, Real, Real, String) {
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
    s.set_velocity(|x| {
        Vec3::new(
            x.x.sin() * x.z.cos() + 0.05 * (3.0 * x.z).sin(),
            0.0,
            -x.x.cos() * x.z.sin() + 0.05 * (2.0 * x.x).cos(),
        )
    })
    .unwrap();
    let energy = |s: &FluidSolver| -> Real { (0..grid.cells()).map(|i| s.u()[i].powi(2) + s.w()[i].powi(2)).sum() };
    let e0 = energy(&s);
    let h = 2.0 * PI / n as Real;
    let dt = c * h / 2.1; // peak |u| + |w| of the initial field is about 2.1
    let mut emax: Real = 1.0;
    for _ in 0..3000 {
        if let Err(e) = s.step(dt) {
            return (false, s.time(), emax, format!("stopped: {e}"));
        }
        let r = energy(&s) / e0;
        emax = emax.max(r);
        if !(r < 10.0) {
            return (false, s.time(), emax, "energy x10".into());
        }
    }
    (true, s.time(), emax, "-".into())
}

#[test]
#[ignore = "cargo test --release -p ifprs-fvm --test stability -- --ignored"]
fn ab2_advective_stability_table() {
    let mut body = String::from(
        "Command: `cargo test --release -p ifprs-fvm --test stability -- --ignored`\n\n\
         Perturbed Taylor-Green vortex, 32^2 (2D mode, periodic), nu = 1e-5, 3000 fixed steps at Courant number C \
         (of the initial peak speed). Stable = energy never above its initial value by more than the column shows \
         and no step rejected. COURANT_LIMIT = 1.\n\n\
         | scheme | C | stable | t reached | max E(t)/E(0) | note |\n|---|---|---|---|---|---|\n",
    );
    for scheme in [AdvectionScheme::LimitedLinear, AdvectionScheme::Central] {
        for c in [0.5, 0.7, 0.9, 1.0] {
            let (ok, t, emax, note) = probe(scheme, c);
            let note = note.replace('|', "/");
            let note = if note.len() > 90 { format!("{}...", &note[..90]) } else { note };
            body.push_str(&format!("| {scheme:?} | {c} | {ok} | {t:.1} | {emax:.4} | {note} |\n"));
            if scheme == AdvectionScheme::LimitedLinear {
                assert!(ok && emax <= 1.0 + 1e-9, "LimitedLinear at C = {c}");
            }
        }
    }
    common::write_case("Advective stability of AB2 (fixed dt)", &body);
}
