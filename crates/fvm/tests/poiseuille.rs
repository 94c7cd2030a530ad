//! Hagen-Poiseuille flow in a circular pipe on the Cartesian cut-cell grid:
//! the pipe (axis along z, periodic, driven by a uniform body force G) must
//! carry Q = pi G R^4 / (8 mu) within 2 % at 16 cells across the diameter;
//! the observed order of the flow-rate error is reported over 8-64 cells.
//! The same for a pipe of elliptic cross-section (semi-axes a, b): laminar
//! flow rate Q = pi G a^3 b^3 / (4 mu (a^2 + b^2)) (Boussinesq 1868; White,
//! *Viscous Fluid Flow*, 3rd ed., eq. 3-47).

mod common;
use ifprs_fvm::sdf::{EllipticPipeInterior, PipeInterior};
use ifprs_fvm::*;

pub struct PipeRun {
    pub cells_across: usize,
    pub q: Real,
    pub q_exact: Real,
    pub umax: Real,
    pub steps: u64,
    pub wall_s: Real,
}

/// A duct along z (periodic, one cell long) of the fluid `duct` on `grid`
/// (nu = 1, rho = 1), driven by the body force `g` from rest to `t_end`.
fn steady_duct(grid: &Grid, duct: &dyn ifprs_fvm::sdf::Sdf, g: Real, t_end: Real) -> FluidSolver {
    let geo = Geometry::from_sdf(grid, duct, CutCellOptions::default()).unwrap();
    let mut p = FluidParams::default();
    p.density = 1.0;
    p.kinematic_viscosity = 1.0;
    p.gravity = Vec3::zeros();
    p.boundaries = Boundaries::default().periodic(2);
    p.max_dt = 1.0;
    p.viscous_number_max = 0.9;
    let mut s = FluidSolver::new(grid.clone(), geo, p).unwrap();
    s.force_density_z_mut().fill(g);
    while s.time() < t_end {
        let dt = s.stable_dt().min(t_end - s.time() + 1e-15);
        s.step(dt).unwrap();
    }
    s
}

/// Steady pipe flow at `d` cells across the diameter (R = 0.5, nu = 1, rho = 1,
/// G = 16 so that u_max = 1), pipe axis through `offset` (fractions of a cell).
pub fn pipe_flow(d: usize, offset: (Real, Real)) -> PipeRun {
    let r = 0.5;
    let h = 2.0 * r / d as Real;
    let nx = d + 4;
    let lo = Vec3::new(-(nx as Real) * h / 2.0, -(nx as Real) * h / 2.0, 0.0);
    let hi = Vec3::new(nx as Real * h / 2.0, nx as Real * h / 2.0, h);
    let grid = Grid::uniform([nx, nx, 1], lo, hi).unwrap();
    let c = Vec3::new(offset.0 * h, offset.1 * h, 0.0);
    let pipe =
        PipeInterior::new(c - Vec3::new(0.0, 0.0, 1.0), c + Vec3::new(0.0, 0.0, 1.0), r).closed_ends(false, false);
    let g = 16.0;
    let t0 = std::time::Instant::now();
    let s = steady_duct(&grid, &pipe, g, 3.0 * r * r);
    let wall_s = t0.elapsed().as_secs_f64();
    let w = s.face_velocity(2);
    let ap = s.geometry().face_aperture(2);
    let mut q = 0.0;
    let mut umax: Real = 0.0;
    for c in 0..nx * nx {
        q += ap[c] * h * h * w[c];
        umax = umax.max(w[c]);
    }
    let q_exact = std::f64::consts::PI * g * r.powi(4) / 8.0;
    PipeRun { cells_across: d, q, q_exact, umax, steps: s.steps(), wall_s }
}

#[test]
fn poiseuille_flow_rate_within_2_percent_at_16_cells() {
    let run = pipe_flow(16, (0.0, 0.0));
    let err = run.q / run.q_exact - 1.0;
    eprintln!("Q {} exact {} err {err:.4e} umax {} steps {}", run.q, run.q_exact, run.umax, run.steps);
    assert!(err.abs() < 0.02, "flow-rate error {err}");
    // off-centre axis: a different cut pattern
    let run = pipe_flow(16, (0.31, 0.17));
    let err = run.q / run.q_exact - 1.0;
    eprintln!("offset: err {err:.4e}");
    assert!(err.abs() < 0.02, "flow-rate error {err} (offset axis)");
}

#[test]
#[ignore = "minutes: cargo test --release -p ifprs-fvm --test poiseuille -- --ignored"]
fn poiseuille_convergence_table() {
    let runs: Vec<PipeRun> = [8, 16, 32, 64].iter().map(|&d| pipe_flow(d, (0.0, 0.0))).collect();
    let off: Vec<PipeRun> = [8, 16, 32, 64].iter().map(|&d| pipe_flow(d, (0.31, 0.17))).collect();
    let mut body = String::from(
        "Command: `cargo test --release -p ifprs-fvm --test poiseuille -- --ignored`\n\n\
         Pipe along z (periodic, one cell long), radius R = 0.5, nu = 1, rho = 1, uniform body force G = 16 \
         (u_max = G R^2 / (4 nu) = 1), run from rest to t = 3 R^2 / nu (steady to ~1e-8). Exact flow rate \
         Q = pi G R^4 / (8 mu). Cut-cell apertures in the flux and the pressure operator, Shortley-Weller no-slip \
         with the SDF wall distance in the viscous term. Order = log2(err_coarse / err_fine).\n\n\
         | cells across D | axis | Q / Q_exact - 1 | order | u_max - 1 | steps | wall [s] |\n|---|---|---|---|---|---|---|\n",
    );
    for (set, tag) in [(&runs, "centred"), (&off, "offset (0.31 h, 0.17 h)")] {
        for (i, r) in set.iter().enumerate() {
            let e = r.q / r.q_exact - 1.0;
            let o = if i > 0 {
                let ep = set[i - 1].q / set[i - 1].q_exact - 1.0;
                format!("{:.2}", common::order(ep.abs(), e.abs(), 2.0))
            } else {
                "-".into()
            };
            body.push_str(&format!(
                "| {} | {} | {:+.3e} | {} | {:+.2e} | {} | {:.1} |\n",
                r.cells_across,
                tag,
                e,
                o,
                r.umax - 1.0,
                r.steps,
                r.wall_s
            ));
        }
    }
    common::write_case("Hagen-Poiseuille flow in a circular pipe (cut cells)", &body);
    let e16 = runs[1].q / runs[1].q_exact - 1.0;
    assert!(e16.abs() < 0.02);
}

/// Steady laminar flow in an elliptic pipe along z (semi-axes `a` along
/// `(cos th, sin th)` and `b`; nu = 1, rho = 1, G = 16) at `d` cells across
/// the minor axis, from rest to t = 3 a^2 / nu (the slowest mode decays at
/// least as fast as in the circle of radius a). Returns (Q, Q_exact).
fn elliptic_flow(d: usize, a: Real, b: Real, th: Real) -> (Real, Real) {
    let h = 2.0 * b / d as Real;
    let nx = (2.0 * a / h).ceil() as usize + 4;
    let half = nx as Real * h / 2.0;
    let grid = Grid::uniform([nx, nx, 1], Vec3::new(-half, -half, 0.0), Vec3::new(half, half, h)).unwrap();
    let major = Vec3::new(th.cos(), th.sin(), 0.0);
    let pipe = EllipticPipeInterior::new(Vec3::new(0.0, 0.0, -1.0), Vec3::new(0.0, 0.0, 1.0), a, b, major)
        .unwrap()
        .closed_ends(false, false);
    let g = 16.0;
    let s = steady_duct(&grid, &pipe, g, 3.0 * a * a);
    let w = s.face_velocity(2);
    let ap = s.geometry().face_aperture(2);
    let q: Real = (0..nx * nx).map(|c| ap[c] * h * h * w[c]).sum();
    let q_exact = std::f64::consts::PI * g * (a * b).powi(3) / (4.0 * (a * a + b * b));
    (q, q_exact)
}

#[test]
fn an_elliptic_pipe_carries_the_laminar_flow_rate_within_2_percent_at_16_cells_across_its_minor_axis() {
    // 2:1 aspect ratio aligned with the grid, and 1.5:1 at 30 degrees (another cut pattern)
    for (a, b, th) in [(0.5, 0.25, 0.0), (0.45, 0.3, 30f64.to_radians())] {
        let (q, q_exact) = elliptic_flow(16, a, b, th);
        let err = q / q_exact - 1.0;
        eprintln!("ellipse a {a} b {b} th {th:.3}: Q {q:.6e} exact {q_exact:.6e} err {err:+.3e}");
        assert!(err.abs() < 0.02, "flow-rate error {err} (a {a}, b {b}, th {th})");
    }
}

/// Free-slip walls (embedded pipe wall, and domain walls) exert no shear: a
/// uniform body force accelerates the water as a plug, u = G t / rho.
#[test]
fn free_slip_walls_give_plug_flow() {
    // embedded free-slip pipe
    let d = 12;
    let h = 1.0 / d as Real;
    let nx = d + 4;
    let lo = Vec3::new(-(nx as Real) * h / 2.0, -(nx as Real) * h / 2.0, 0.0);
    let grid = Grid::uniform([nx, nx, 1], lo, Vec3::new(-lo.x, -lo.y, h)).unwrap();
    let pipe = PipeInterior::new(Vec3::new(0.0, 0.0, -1.0), Vec3::new(0.0, 0.0, 1.0), 0.5).closed_ends(false, false);
    let geo = Geometry::from_sdf(&grid, &pipe, CutCellOptions::default()).unwrap();
    let mut p = FluidParams::default();
    p.density = 2.0;
    p.kinematic_viscosity = 0.1;
    p.gravity = Vec3::zeros();
    p.embedded_wall = EmbeddedWall::FreeSlip;
    p.boundaries = Boundaries::default().periodic(2);
    let mut s = FluidSolver::new(grid.clone(), geo, p).unwrap();
    s.force_density_z_mut().fill(3.0);
    for _ in 0..20 {
        s.step(1e-3).unwrap();
    }
    let exact = 3.0 / 2.0 * s.time();
    let w = s.face_velocity(2);
    let ap = s.geometry().face_aperture(2);
    for c in 0..nx * nx {
        if ap[c] > 0.0 {
            assert!((w[c] / exact - 1.0).abs() < 1e-12, "embedded free slip: {} vs {exact}", w[c]);
        }
    }
    // 2D channel, periodic in x, free-slip domain walls in z
    let grid = Grid::uniform_2d(8, 10, (0.0, 1.0), (0.0, 1.0), 0.1).unwrap();
    let mut p = FluidParams::default();
    p.density = 1.0;
    p.kinematic_viscosity = 0.05;
    p.gravity = Vec3::zeros();
    p.boundaries = Boundaries::all(BoundaryCondition::FreeSlipWall).periodic(0);
    let mut s = FluidSolver::new(grid.clone(), Geometry::all_fluid(&grid), p).unwrap();
    s.force_density_x_mut().fill(0.5);
    for _ in 0..20 {
        s.step(2e-3).unwrap();
    }
    let exact = 0.5 * s.time();
    for c in 0..grid.cells() {
        assert!((s.u()[c] / exact - 1.0).abs() < 1e-12, "free-slip channel: {} vs {exact}", s.u()[c]);
        assert!(s.w()[c].abs() < 1e-14);
    }
}
