//! Cost of the coupling kernels (`cargo bench -p ifprs-benches --bench coupling_kernels`):
//! spreading (particle volume and three force components, as in a coupled
//! step) and sampling (the 13 fields a coupled step samples) per particle,
//! against the distance factor gamma and the cell size, for 14 mm particles
//! placed at random in a box of fluid. Writes the "Coupling kernels" section
//! of docs/benchmarks.md (`COUPLING_BENCH_NO_DOCS=1` skips it).
//!
//! Then the cost of each lateral and shape force model (`ifprs_coupling::lateral`)
//! per particle and step, and of the fluid vorticity they need (curl per cell,
//! sampling per particle): the "Coupling force models" section
//! (`COUPLING_BENCH_ONLY=forces` runs only that part).

use ifprs_benches::{time, write_section};
use ifprs_core::rng::Rng;
use ifprs_coupling::geometry::CellGeometry;
use ifprs_coupling::kernel::{KernelKind, KernelParams, Weights};
use ifprs_coupling::transfer::{sample, spread, ParticleView};

fn main() {
    force_models();
    if std::env::var("COUPLING_BENCH_ONLY").as_deref() == Ok("forces") {
        return;
    }
    let d = 0.014;
    let n_particles = 2000;
    let mut rows = Vec::new();
    for &dx in &[0.0075f64, 0.00375] {
        let l: f64 = 0.3;
        let n = (l / dx).round() as usize;
        let g = CellGeometry::uniform_box([0.0; 3], [l; 3], [n, n, n], [false; 3], false).unwrap();
        let mut rng = Rng::new(17);
        let x: Vec<f64> = (0..n_particles)
            .map(|_| rng.uniform_in(0.05, l - 0.05))
            .collect();
        let y: Vec<f64> = (0..n_particles)
            .map(|_| rng.uniform_in(0.05, l - 0.05))
            .collect();
        let z: Vec<f64> = (0..n_particles)
            .map(|_| rng.uniform_in(0.05, l - 0.05))
            .collect();
        let dd = vec![d; n_particles];
        let q: Vec<f64> = (0..n_particles).map(|i| (i as f64).sin()).collect();
        let field: Vec<f64> = (0..g.cells()).map(|c| (c as f64 * 1e-3).cos()).collect();
        let view = ParticleView {
            x: &x,
            y: &y,
            z: &z,
            diameter: &dd,
        };
        for (kind, gammas) in [
            (KernelKind::Centroid, vec![1.0]),
            (KernelKind::Trilinear, vec![1.0]),
            (KernelKind::GaussianPolynomial, vec![0.5, 1.0, 2.0, 3.0]),
            (KernelKind::GaussianExact, vec![1.0]),
        ] {
            for gamma in gammas {
                let p = KernelParams::new(kind, gamma);
                let mut w = Weights::new();
                ifprs_coupling::kernel::spreading_weights(&g, &p, [0.15, 0.15, 0.15], d, &mut w)
                    .unwrap();
                let support = w.cells.len();
                let mut outs: Vec<Vec<f64>> = (0..4).map(|_| vec![0.0; g.cells()]).collect();
                let t_spread = time(1, 5, || {
                    for o in outs.iter_mut() {
                        o.iter_mut().for_each(|v| *v = 0.0);
                    }
                    let [a, b, c, e] = &mut outs[..] else {
                        unreachable!()
                    };
                    spread(&g, &p, &view, &[&q, &q, &q, &q], &mut [a, b, c, e]).unwrap();
                });
                let fields: Vec<&[f64]> = (0..13).map(|_| field.as_slice()).collect();
                let mut souts: Vec<Vec<f64>> = (0..13).map(|_| vec![0.0; n_particles]).collect();
                let t_sample = time(1, 5, || {
                    let mut refs: Vec<&mut [f64]> =
                        souts.iter_mut().map(|v| v.as_mut_slice()).collect();
                    sample(&g, &p, &view, &fields, &mut refs).unwrap();
                });
                rows.push(format!(
                    "| {} | {:.2} | {:.4} | {:.2} | {} | {:.0} | {:.0} |",
                    kind.name(),
                    gamma,
                    dx,
                    gamma * d / dx,
                    support,
                    t_spread.median_s / n_particles as f64 * 1e9,
                    t_sample.median_s / n_particles as f64 * 1e9
                ));
            }
        }
    }
    let mut body = String::new();
    body.push_str(&format!(
        "Cost per particle of the coupling kernels, `cargo bench -p ifprs-benches --bench coupling_kernels` (`benches/coupling_kernels.rs`): {n_particles} particles of 14 mm at random in a 0.3 m box of fluid, {} rayon threads, median of 5. \"spread\" puts the particle volume and three force components on the grid (as one coupled step does), \"sample\" reads the 13 fields of a coupled step with the undisturbed (quadratic) weights over the Gaussian support. Cells = cells with non-zero spreading weight for a particle at the box centre.\n\n",
        ifprs_benches::threads()
    ));
    body.push_str("| kernel | gamma | dx [m] | gamma d_p/dx | cells | spread ns/particle | sample ns/particle |\n|---|---:|---:|---:|---:|---:|---:|\n");
    for r in &rows {
        body.push_str(r);
        body.push('\n');
    }
    println!("{body}");
    if std::env::var_os("COUPLING_BENCH_NO_DOCS").is_none() {
        let path =
            std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../docs/benchmarks.md");
        write_section(&path, "## Coupling kernels", &body).expect("write docs/benchmarks.md");
    }
}

/// Cost per particle and step of each lateral model (`lateral::evaluate` on
/// 20 000 particles with random slip, spin, vorticity and k, after the
/// baseline `forces::assemble`), and of the vorticity field.
fn force_models() {
    use ifprs_core::Vec3;
    use ifprs_coupling::forces::{assemble, DragLaw, FluidProps, ForceModels, SampledFluid};
    use ifprs_coupling::geometry::curl;
    use ifprs_coupling::lateral::{
        evaluate, Dispersion, LateralModels, MagnusCoefficient, ParticleInput, ParticleState,
        PipeAxis, Shape, Shedding, WallDrag,
    };
    let n = 20_000usize;
    let water = FluidProps {
        density: 998.2,
        kinematic_viscosity: 1.0035e-6,
    };
    let mut rng = Rng::new(23);
    let mut v = |s: f64| {
        Vec3::new(
            rng.uniform_in(-s, s),
            rng.uniform_in(-s, s),
            rng.uniform_in(-s, s),
        )
    };
    let parts: Vec<ParticleInput> = (0..n)
        .map(|i| {
            let mut p = ParticleInput::default();
            p.id = i as u64;
            p.d = 0.014;
            p.density = 2650.0;
            p.position = v(0.04);
            p.velocity = v(0.8);
            p.omega = v(100.0);
            p.fluid_velocity = v(0.3);
            p.vorticity = v(20.0);
            p.k_sgs = 1e-3;
            p.delta = 0.0075;
            p
        })
        .collect();
    let base = ForceModels::default();
    let g = Vec3::new(0.0, 0.0, -9.81);
    let t_base = time(2, 7, || {
        let mut acc = 0.0;
        for p in &parts {
            let s = SampledFluid {
                velocity: p.fluid_velocity,
                alpha: 0.97,
                ..Default::default()
            };
            acc += assemble(&base, &water, g, p.d, p.velocity, &s).drag_coeff;
        }
        std::hint::black_box(acc);
    });
    let pipe = PipeAxis {
        start: Vec3::zeros(),
        end: Vec3::new(0.0, 0.0, 2.88),
        radius: 0.06,
    };
    let mut cases: Vec<(&str, LateralModels)> = Vec::new();
    let mk = |f: &dyn Fn(&mut LateralModels)| {
        let mut m = LateralModels::default();
        m.seed = 1;
        f(&mut m);
        m
    };
    cases.push((
        "magnus (lukerchenko)",
        mk(&|m| m.magnus = Some(MagnusCoefficient::Lukerchenko)),
    ));
    cases.push(("rotational_drag", mk(&|m| m.rotational_drag = true)));
    cases.push(("saffman (mei)", mk(&|m| m.saffman = Some(true))));
    cases.push((
        "turbulent_dispersion",
        mk(&|m| m.dispersion = Some(Dispersion::default())),
    ));
    cases.push((
        "vortex_shedding",
        mk(&|m| m.shedding = Some(Shedding::default())),
    ));
    cases.push((
        "shape (drag factor + lift)",
        mk(&|m| m.shape = Some(Shape::default())),
    ));
    cases.push((
        "wall_drag",
        mk(&|m| {
            let mut w = WallDrag::default();
            w.pipe = Some(pipe);
            m.wall_drag = Some(w)
        }),
    ));
    cases.push((
        "all seven",
        mk(&|m| {
            m.magnus = Some(MagnusCoefficient::Lukerchenko);
            m.rotational_drag = true;
            m.saffman = Some(true);
            m.dispersion = Some(Dispersion::default());
            m.shedding = Some(Shedding::default());
            m.shape = Some(Shape::default());
            let mut w = WallDrag::default();
            w.pipe = Some(pipe);
            m.wall_drag = Some(w);
        }),
    ));
    let mut rows = Vec::new();
    for (name, m) in &cases {
        let mut states = vec![ParticleState::default(); n];
        let mut step = 0usize;
        let t = time(2, 7, || {
            let t0 = step as f64 * 2e-3;
            step += 1;
            let mut acc = 0.0;
            for (p, s) in parts.iter().zip(states.iter_mut()) {
                let o = evaluate(m, &water, DragLaw::BrownLawler, t0, 2e-3, p, 0.05, 1e-3, s);
                acc += o.force.x + o.torque.x + o.drag_factor + o.fluctuation.x;
            }
            std::hint::black_box(acc);
        });
        rows.push(format!(
            "| {name} | {:.0} | {:.2} |",
            t.median_s / n as f64 * 1e9,
            t.median_s / t_base.median_s
        ));
    }
    // vorticity: curl per cell and sampling of its 3 components per particle
    let l: f64 = 0.3;
    let dx = 0.0075;
    let nc = (l / dx).round() as usize;
    let geom =
        CellGeometry::uniform_box([0.0; 3], [l; 3], [nc, nc, nc], [false; 3], false).unwrap();
    let cells = geom.cells();
    let u: Vec<f64> = (0..cells).map(|c| (c as f64 * 1e-3).sin()).collect();
    let mut o: Vec<Vec<f64>> = (0..3).map(|_| vec![0.0; cells]).collect();
    let t_curl = time(1, 5, || {
        let [a, b, c] = &mut o[..] else {
            unreachable!()
        };
        curl(&geom, [&u, &u, &u], [a, b, c]);
    });
    let np = 2000;
    let mut r2 = Rng::new(17);
    let xs: Vec<Vec<f64>> = (0..3)
        .map(|_| (0..np).map(|_| r2.uniform_in(0.05, l - 0.05)).collect())
        .collect();
    let dd = vec![0.014; np];
    let view = ParticleView {
        x: &xs[0],
        y: &xs[1],
        z: &xs[2],
        diameter: &dd,
    };
    let kp = KernelParams::new(KernelKind::GaussianPolynomial, 1.0);
    // in the coupled step the vorticity (3) and k (1) ride on the 13 sampled fields' weights:
    // the marginal cost is 17 fields against 13
    let sample_fields = |nf: usize| {
        let fields: Vec<&[f64]> = (0..nf).map(|i| o[i % 3].as_slice()).collect();
        let mut so: Vec<Vec<f64>> = (0..nf).map(|_| vec![0.0; np]).collect();
        time(1, 7, || {
            let mut refs: Vec<&mut [f64]> = so.iter_mut().map(|v| v.as_mut_slice()).collect();
            sample(&geom, &kp, &view, &fields, &mut refs).unwrap();
        })
    };
    let t13 = sample_fields(13);
    let t17 = sample_fields(17);
    let mut body = String::new();
    body.push_str(&format!(
        "Cost of the lateral and shape models (`crates/coupling/src/lateral.rs`, docs/formulation.md \"Lateral and shape models\"), `COUPLING_BENCH_ONLY=forces cargo bench -p ifprs-benches --bench coupling_kernels`: `lateral::evaluate` for {n} particles of 14 mm with random slip, spin, vorticity and k, one model at a time, median of 7, serial (the force loop of the coupled step is serial); against the baseline `forces::assemble` (buoyancy, stresses, added mass, Brown-Lawler/Di Felice drag) at {:.0} ns/particle. Models that need the fluid vorticity (Magnus, rotational drag, Saffman) add per step the curl of the cell velocity, {:.1} ns/cell ({} threads, {nc}^3 cells); its three components and k_sgs are sampled with the weights of the 13 baseline fields: sampling 17 fields instead of 13 takes {:.0} instead of {:.0} ns/particle (Gaussian polynomial, gamma = 1, dx = {dx} m, {np} particles; the weights dominate). Timings on the shared 2-core machine vary by up to 2x between runs (1-minute load average {:.1} at the end); compare within one run.\n\n",
        t_base.median_s / n as f64 * 1e9,
        t_curl.median_s / cells as f64 * 1e9,
        ifprs_benches::threads(),
        t17.median_s / np as f64 * 1e9,
        t13.median_s / np as f64 * 1e9,
        std::fs::read_to_string("/proc/loadavg")
            .ok()
            .and_then(|l| l.split_whitespace().next().and_then(|v| v.parse::<f64>().ok()))
            .unwrap_or(f64::NAN),
    ));
    body.push_str("| model | ns/particle/step | / baseline assemble |\n|---|---:|---:|\n");
    for r in &rows {
        body.push_str(r);
        body.push('\n');
    }
    println!("{body}");
    if std::env::var_os("COUPLING_BENCH_NO_DOCS").is_none() {
        let path =
            std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../docs/benchmarks.md");
        write_section(&path, "## Coupling force models", &body).expect("write docs/benchmarks.md");
    }
}
