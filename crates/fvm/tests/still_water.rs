//! A closed box of still water with a prescribed, non-uniform (static) fluid
//! fraction stays at rest, and the full pressure is exactly hydrostatic:
//! gravity and the hydrostatic gradient cancel identically in the
//! "pressure on the fluid fraction" form with p = rho g.(x - x_ref) + p_dyn.

use ifprs_core::rng::Rng;
use ifprs_fvm::sdf::{BoxShape, Complement, Difference, Sphere};
use ifprs_fvm::*;
mod common;

fn still_box(turb: Turbulence, gravity: Vec3, open_top: bool, seed: u64) -> (Real, Real, Real) {
    let grid = Grid::uniform([14, 10, 18], Vec3::new(0.0, 0.0, 0.0), Vec3::new(0.14, 0.10, 0.18)).unwrap();
    // a tank with a solid ball inside: cut cells everywhere around the ball
    let shape = Difference(
        BoxShape::new(Vec3::new(-1.0, -1.0, -1.0), Vec3::new(1.0, 1.0, 1.0)),
        Sphere { center: Vec3::new(0.07, 0.05, 0.08), radius: 0.031 },
    );
    let _ = Complement(Sphere { center: Vec3::zeros(), radius: 1.0 });
    let geo = Geometry::from_sdf(&grid, &shape, CutCellOptions::default()).unwrap();
    let mut p = FluidParams::default();
    p.gravity = gravity;
    p.hydrostatic_origin = Vec3::new(0.0, 0.0, 0.18);
    p.turbulence = turb;
    if open_top {
        p.boundaries = Boundaries::default().with(Side::ZMax, BoundaryCondition::OPEN);
    }
    let mut s = FluidSolver::new(grid.clone(), geo, p.clone()).unwrap();
    let mut rng = Rng::new(seed);
    let (k1, k2, ph) = (rng.uniform_in(20.0, 60.0), rng.uniform_in(20.0, 60.0), rng.uniform_in(0.0, 6.0));
    for c in 0..grid.cells() {
        let [i, j, k] = grid.ijk(c);
        let x = grid.cell_center(i, j, k);
        let a = 0.65 + 0.3 * (k1 * x.x + ph).sin() * (k2 * x.z).cos() * (30.0 * x.y).cos();
        s.alpha_c_mut()[c] = a;
        s.alpha_c_prev_mut()[c] = a;
        s.drag_coeff_mut()[c] = 1e3 * (1.0 - a);
    }
    let mut umax: Real = 0.0;
    for _ in 0..20 {
        let r = s.step(2e-3).unwrap();
        assert!(r.continuity_residual < 1e-9 || r.velocity_scale == 0.0);
        for a in 0..3 {
            umax = umax.max(s.velocity(a).as_slice().iter().fold(0.0, |m: Real, v| m.max(v.abs())));
        }
    }
    // full pressure against rho g.(x - x_ref), gradient against rho g
    let mut perr: Real = 0.0;
    let mut gerr: Real = 0.0;
    let rho = p.density;
    for c in 0..grid.cells() {
        if s.geometry().solid_mask()[c] {
            continue;
        }
        let [i, j, k] = grid.ijk(c);
        let x = grid.cell_center(i, j, k);
        let exact = rho * gravity.dot(&(x - p.hydrostatic_origin));
        perr = perr.max((s.p()[c] - exact).abs());
        for a in 0..3 {
            gerr = gerr.max((s.grad_p(a)[c] - rho * gravity[a]).abs());
        }
    }
    (umax, perr, gerr)
}

#[test]
fn still_water_with_non_uniform_alpha_stays_at_rest() {
    for (i, turb) in [Turbulence::Laminar, Turbulence::Wale { cw: 0.325 }, Turbulence::Smagorinsky { cs: 0.17 }]
        .into_iter()
        .enumerate()
    {
        for (g, open) in [
            (Vec3::new(0.0, 0.0, -9.81), false),
            (Vec3::new(4.9, 1.0, -8.5), false),
            (Vec3::new(0.0, 0.0, -9.81), true),
        ] {
            let (umax, perr, gerr) = still_box(turb, g, open, 11 + i as u64);
            assert!(umax < 1e-8, "{turb:?} g {g:?} open {open}: spurious velocity {umax}");
            assert!(perr <= 1e-9 * 998.2 * 9.81 * 0.2, "pressure error {perr}");
            assert!(gerr <= 1e-9 * 998.2 * 9.81, "pressure-gradient error {gerr}");
        }
    }
}

#[test]
#[ignore = "cargo test --release -p ifprs-fvm --test still_water -- --ignored"]
fn still_water_table() {
    let mut body = String::from(
        "Command: `cargo test --release -p ifprs-fvm --test still_water -- --ignored`\n\n\
         Tank 0.14 x 0.10 x 0.18 m with a solid ball (cut cells), water, static alpha_c = 0.65 + 0.3 (product of \
         sines), drag K = 1000 (1 - alpha), 20 steps of 2 ms. Limits: |u| < 1e-8 m/s, pressure and its gradient \
         equal to rho g.(x - x_ref) and rho g to 1e-9 relative.\n\n\
         | closure | gravity [m/s^2] | top | max abs(u) [m/s] | max pressure error [Pa] | max grad-p error [Pa/m] |\n|---|---|---|---|---|---|\n",
    );
    for (i, turb) in [Turbulence::Laminar, Turbulence::Wale { cw: 0.325 }, Turbulence::Smagorinsky { cs: 0.17 }]
        .into_iter()
        .enumerate()
    {
        for (g, open) in [
            (Vec3::new(0.0, 0.0, -9.81), false),
            (Vec3::new(4.9, 1.0, -8.5), false),
            (Vec3::new(0.0, 0.0, -9.81), true),
        ] {
            let (umax, perr, gerr) = still_box(turb, g, open, 11 + i as u64);
            body.push_str(&format!(
                "| {:?} | ({}, {}, {}) | {} | {:.1e} | {:.1e} | {:.1e} |\n",
                turb,
                g.x,
                g.y,
                g.z,
                if open { "open" } else { "closed" },
                umax,
                perr,
                gerr
            ));
            assert!(umax < 1e-8);
        }
    }
    common::write_case("Still water with non-uniform alpha_c", &body);
}
