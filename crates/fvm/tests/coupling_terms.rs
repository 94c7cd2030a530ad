//! The coupling source terms: the implicit drag coefficient K is stable for
//! stiff coupling (dt far above the relaxation time rho/K), and the momentum
//! the fluid gains equals the momentum `f_exp - K u` hands it (a periodic box
//! with alpha = 1: pressure, viscous and advective terms sum to zero).
#![allow(clippy::needless_range_loop)]

use ifprs_core::rng::Rng;
use ifprs_fvm::*;

#[test]
fn stiff_implicit_drag_relaxes_monotonically_to_f_over_k() {
    let grid = Grid::uniform([6, 5, 7], Vec3::zeros(), Vec3::new(0.06, 0.05, 0.07)).unwrap();
    let mut p = FluidParams::default();
    p.boundaries = Boundaries::default().periodic(0).periodic(1).periodic(2);
    let mut s = FluidSolver::new(grid.clone(), Geometry::all_fluid(&grid), p.clone()).unwrap();
    // relaxation time rho / K = 1e-4 s, dt = 1e-2 s (100 x): an explicit drag would blow up
    let k = 998.2e4;
    let up = Vec3::new(0.3, -0.2, 0.5); // the "particle" velocity the drag pulls towards
    s.drag_coeff_mut().fill(k);
    for a in 0..3 {
        s.force_density_mut(a).fill(k * up[a]);
    }
    let mut last = Vec3::zeros();
    for n in 0..6 {
        s.step(1e-2).unwrap();
        let u = Vec3::new(s.u()[0], s.v()[0], s.w()[0]);
        for a in 0..3 {
            // implicit Euler: monotone approach, never overshooting
            assert!((u[a] - last[a]) * up[a] >= 0.0 && u[a].abs() <= up[a].abs() * (1.0 + 1e-12), "step {n}: {u:?}");
        }
        last = u;
    }
    assert!((last - up).norm() < 1e-9, "{last:?} vs {up:?}");
}

#[test]
fn momentum_given_by_the_coupling_equals_the_fluid_momentum_change() {
    let n = [12, 10, 14];
    let h = 0.01;
    let grid = Grid::uniform(n, Vec3::zeros(), Vec3::new(0.12, 0.10, 0.14)).unwrap();
    let mut p = FluidParams::default();
    p.boundaries = Boundaries::default().periodic(0).periodic(1).periodic(2);
    p.turbulence = Turbulence::Wale { cw: 0.325 };
    let rho = p.density;
    let mut s = FluidSolver::new(grid.clone(), Geometry::all_fluid(&grid), p).unwrap();
    let mut rng = Rng::new(21);
    let amp: Vec<Real> = (0..9).map(|_| rng.uniform_in(-1.0, 1.0)).collect();
    s.set_velocity(|x| {
        Vec3::new(
            0.05 * (amp[0] * (52.4 * x.y).sin() + amp[1] * (44.9 * x.z).cos()),
            0.05 * (amp[2] * (52.4 * x.x).cos() + amp[3] * (44.9 * x.z).sin()),
            0.05 * (amp[4] * (52.4 * x.x).sin() + amp[5] * (62.8 * x.y).cos()),
        )
    })
    .unwrap();
    let cells = grid.cells();
    let fk: Vec<[Real; 4]> = (0..cells)
        .map(|_| {
            [
                rng.uniform_in(-50.0, 50.0),
                rng.uniform_in(-50.0, 50.0),
                rng.uniform_in(-50.0, 50.0),
                rng.uniform_in(0.0, 400.0),
            ]
        })
        .collect();
    for c in 0..cells {
        for a in 0..3 {
            s.force_density_mut(a)[c] = fk[c][a];
        }
        s.drag_coeff_mut()[c] = fk[c][3];
    }
    let vol = h * h * h;
    for step in 0..5 {
        let before: Vec<Vec<Real>> = (0..3).map(|a| s.face_velocity(a)).collect();
        let dt = 2e-3;
        s.step(dt).unwrap();
        for a in 0..3 {
            let after = s.face_velocity(a);
            let mut m = n;
            m[a] += 1;
            let (mut dmom, mut source, mut scale) = (0.0, 0.0, 0.0);
            for k in 0..n[2] {
                for j in 0..n[1] {
                    for i in 0..n[0] {
                        // face (i, j, k) normal to a, between cells i - e_a (wrapped) and i
                        let f = i + m[0] * (j + m[1] * k);
                        let q = [i, j, k];
                        let mut qm = q;
                        qm[a] = (q[a] + n[a] - 1) % n[a];
                        let (cp, cm) = (grid.index(q[0], q[1], q[2]), grid.index(qm[0], qm[1], qm[2]));
                        let ff = 0.5 * (fk[cp][a] + fk[cm][a]);
                        let kf = 0.5 * (fk[cp][3] + fk[cm][3]);
                        dmom += rho * vol * (after[f] - before[a][f]);
                        source += dt * vol * (ff - kf * after[f]);
                        scale += dt * vol * ff.abs();
                    }
                }
            }
            assert!(
                (dmom - source).abs() < 1e-9 * scale,
                "step {step} axis {a}: fluid {dmom:e} vs coupling {source:e}"
            );
        }
    }
}
