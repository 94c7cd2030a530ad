//! Property test: after every projection the discrete continuity residual
//! `theta V dalpha/dt + sum_f A_f S_f alpha_f u_f`, per cell, relative to the
//! velocity scale, is below 1e-9 for random smooth moving alpha_c fields,
//! random smooth initial velocities, random forcing and drag, on grids with
//! embedded solids (cut cells), open and closed boxes.
#![allow(clippy::needless_range_loop)]

use ifprs_core::rng::Rng;
use ifprs_fvm::sdf::{BoxShape, Difference, PipeInterior, Sphere, Union};
use ifprs_fvm::*;
mod common;

struct Mode {
    k: Vec3,
    phase: Real,
    omega: Real,
    amp: Real,
}

fn modes(rng: &mut Rng, n: usize, kmax: Real) -> Vec<Mode> {
    (0..n)
        .map(|_| Mode {
            k: Vec3::new(rng.uniform_in(-kmax, kmax), rng.uniform_in(-kmax, kmax), rng.uniform_in(-kmax, kmax)),
            phase: rng.uniform_in(0.0, 6.3),
            omega: rng.uniform_in(-30.0, 30.0),
            amp: rng.uniform_in(-1.0, 1.0),
        })
        .collect()
}

fn field(ms: &[Mode], x: Vec3, t: Real) -> Real {
    ms.iter().map(|m| m.amp * (m.k.dot(&x) + m.phase + m.omega * t).sin()).sum::<Real>() / ms.len() as Real
}

fn case(seed: u64, closed: bool, two_d: bool) -> (Real, Real, usize) {
    let mut rng = Rng::new(seed);
    let h = 0.01;
    let (grid, shape): (Grid, Box<dyn ifprs_fvm::sdf::Sdf>) = if two_d {
        let g = Grid::uniform_2d(24, 30, (0.0, 0.24), (0.0, 0.30), h).unwrap();
        (
            g,
            Box::new(Difference(
                BoxShape::new(Vec3::new(-1.0, -1.0, -1.0), Vec3::new(1.0, 1.0, 1.0)),
                Sphere { center: Vec3::new(0.12, 0.0, 0.14), radius: 0.05 },
            )),
        )
    } else {
        let g = Grid::uniform([14, 12, 16], Vec3::zeros(), Vec3::new(0.14, 0.12, 0.16)).unwrap();
        let pipe = PipeInterior::new(Vec3::new(0.03, 0.06, 0.02), Vec3::new(0.12, 0.07, 0.2), 0.03);
        let tank = BoxShape::new(Vec3::new(-1.0, -1.0, -1.0), Vec3::new(1.0, 1.0, 0.07));
        (g, Box::new(Union(pipe, tank)))
    };
    let geo = Geometry::from_sdf(&grid, shape.as_ref(), CutCellOptions::default()).unwrap();
    let mut p = FluidParams::default();
    p.turbulence = if seed % 2 == 0 { Turbulence::Wale { cw: 0.325 } } else { Turbulence::Laminar };
    if !closed {
        p.boundaries = Boundaries::default()
            .with(Side::ZMax, BoundaryCondition::OPEN)
            .with(Side::XMin, BoundaryCondition::Open { p_dyn: 3.0 });
    }
    let mut s = FluidSolver::new(grid.clone(), geo, p).unwrap();
    let am = modes(&mut rng, 4, 60.0);
    let um = [modes(&mut rng, 3, 50.0), modes(&mut rng, 3, 50.0), modes(&mut rng, 3, 50.0)];
    let umag = rng.uniform_in(0.01, 0.2);
    s.set_velocity(|x| {
        Vec3::new(
            umag * field(&um[0], x, 0.0),
            if two_d { 0.0 } else { umag * field(&um[1], x, 0.0) },
            umag * field(&um[2], x, 0.0),
        )
    })
    .unwrap();
    let fluid: Vec<usize> = (0..grid.cells()).filter(|&c| s.geometry().is_fluid(c)).collect();
    let theta = s.geometry().cell_fluid_fraction().to_vec();
    let alpha_at = |t: Real| -> Vec<Real> {
        let mut a: Vec<Real> = (0..grid.cells())
            .map(|c| {
                let [i, j, k] = grid.ijk(c);
                0.7 + 0.25 * field(&am, grid.cell_center(i, j, k), t)
            })
            .collect();
        if closed {
            // a closed box keeps its fluid volume: remove the volume-weighted mean change
            let vol: Real = fluid.iter().map(|&c| theta[c]).sum();
            let mean: Real = fluid.iter().map(|&c| theta[c] * (a[c] - 0.7)).sum::<Real>() / vol;
            for &c in &fluid {
                a[c] -= mean;
            }
        }
        a
    };
    let dt = 2e-3;
    let (mut worst, mut scale, mut cycles): (Real, Real, usize) = (0.0, 0.0, 0);
    let a0 = alpha_at(0.0);
    s.alpha_c_prev_mut().copy_from_slice(&a0);
    s.alpha_c_mut().copy_from_slice(&a0);
    for n in 0..6 {
        let a1 = alpha_at((n + 1) as Real * dt);
        s.alpha_c_mut().copy_from_slice(&a1);
        for c in 0..grid.cells() {
            let [i, j, k] = grid.ijk(c);
            let x = grid.cell_center(i, j, k);
            s.force_density_mut(0)[c] = 50.0 * field(&um[1], x, 0.0);
            s.force_density_mut(2)[c] = 50.0 * field(&um[0], x, 0.0);
            s.drag_coeff_mut()[c] = 500.0 * (1.0 - a1[c]).max(0.0);
        }
        let r = s.step(dt).unwrap();
        if std::env::var("FVM_DEBUG").is_ok() {
            eprintln!("seed {seed} closed {closed} 2d {two_d} step {n}: {r:?}");
        }
        assert!(
            r.continuity_residual < 1e-9,
            "seed {seed} closed {closed} 2d {two_d} step {n}: continuity residual {} (velocity scale {})",
            r.continuity_residual,
            r.velocity_scale
        );
        if closed {
            assert!(r.closed_volume_defect < 1e-12, "defect {}", r.closed_volume_defect);
        }
        worst = worst.max(r.continuity_residual);
        scale = scale.max(r.velocity_scale);
        cycles = cycles.max(r.pressure.cycles);
    }
    (worst, scale, cycles)
}

#[test]
fn continuity_residual_below_1e9_for_random_moving_alpha() {
    for seed in 0..4u64 {
        case(100 + seed, false, false);
        case(200 + seed, true, false);
        case(300 + seed, seed % 2 == 0, true);
    }
}

#[test]
#[ignore = "cargo test --release -p ifprs-fvm --test continuity -- --ignored"]
fn continuity_property_table() {
    let mut body = String::from(
        "Command: `cargo test --release -p ifprs-fvm --test continuity -- --ignored`\n\n\
         Random smooth alpha_c(x, t) = 0.7 + 0.25 sum of 4 moving sine modes (|k| up to 60 /m, omega up to 30 /s), \
         random smooth initial velocity (0.01-0.2 m/s), random force density and drag (K = 500 (1 - alpha)), \
         6 steps of 2 ms each; grids with embedded solids (3D: inclined pipe + tank, 14x12x16; 2D: tank with a \
         ball, 24x30); open boxes (dynamic pressure on two faces) and closed boxes (alpha change with zero \
         net volume); Laminar and WALE alternating. Residual = max over cells and steps of \
         |theta V dalpha/dt + sum_f A S alpha_f u_f| / S_c / U (U = velocity scale of the step).\n\n\
         | case | seeds | worst residual | max PCG cycles |\n|---|---|---|---|\n",
    );
    for (tag, closed, two_d, base) in [
        ("3D open", false, false, 1000u64),
        ("3D closed", true, false, 2000),
        ("2D open", false, true, 3000),
        ("2D closed", true, true, 4000),
    ] {
        let mut worst: Real = 0.0;
        let mut cyc = 0;
        for seed in 0..16 {
            let (w, _, c) = case(base + seed, closed, two_d);
            worst = worst.max(w);
            cyc = cyc.max(c);
        }
        body.push_str(&format!("| {tag} | 16 | {worst:.2e} | {cyc} |\n"));
        assert!(worst < 1e-9);
    }
    common::write_case("Continuity residual with moving alpha_c (property test)", &body);
}
