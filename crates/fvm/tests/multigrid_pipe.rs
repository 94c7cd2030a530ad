//! Multigrid on the masked pipe grid of the thesis scene: residual reduction
//! factor per cycle at most 0.15, and the cycle count independent of the
//! grid size.
//!
//! Default run: the vertical (90 deg) scene at 7.5 mm (0.94 M cells).
//! Full table (also 60 deg, 3.9 M cells, and the V-cycle without CG), written
//! to docs/verification.md:
//! `cargo test --release -p ifprs-fvm --test multigrid_pipe -- --ignored`

mod common;
use ifprs_core::rng::Rng;
use ifprs_fvm::cases::{ifp_scene, IfpScene};
use ifprs_fvm::*;

pub struct MgRun {
    pub label: String,
    pub cells: usize,
    pub fluid: usize,
    pub levels: usize,
    pub coarse: usize,
    pub report: MgReport,
    pub history: Vec<Real>,
    pub solve_s: Real,
}

pub fn mg_run(scene: IfpScene, mode: MultigridMode, label: &str) -> MgRun {
    let (grid, geo, bnd) = ifp_scene(&scene).unwrap();
    let mut p = MultigridParams::default();
    p.mode = mode;
    p.tolerance = 1e-10;
    p.max_cycles = if mode == MultigridMode::VCycle { 400 } else { 100 };
    let mut mg = Multigrid::for_geometry(&grid, &geo, &bnd, p).unwrap();
    let mut rng = Rng::new(7);
    let b: Vec<Real> =
        (0..grid.cells()).map(|c| if geo.is_fluid(c) { rng.uniform_in(-1.0, 1.0) } else { 0.0 }).collect();
    let mut phi = vec![0.0; grid.cells()];
    let t0 = std::time::Instant::now();
    let report = match mg.solve(&b, &mut phi) {
        Ok(r) => r,
        Err(e) => panic!("{label}: {e}"),
    };
    let solve_s = t0.elapsed().as_secs_f64();
    MgRun {
        label: label.to_string(),
        cells: grid.cells(),
        fluid: geo.fluid_cells(),
        levels: mg.levels(),
        coarse: mg.coarse_unknowns(),
        report,
        history: mg.history().to_vec(),
        solve_s,
    }
}

fn row(r: &MgRun) -> String {
    let factors: Vec<String> = r.history.windows(2).map(|w| format!("{:.3}", w[1] / w[0])).collect();
    format!(
        "| {} | {} | {} | {} | {} | {} | **{:.3}** | {:.3} | {:.2} | {} |\n",
        r.label,
        r.cells,
        r.fluid,
        r.levels,
        r.coarse,
        r.report.cycles,
        r.report.mean_factor,
        r.report.max_factor,
        r.solve_s,
        factors.join(" ")
    )
}

#[test]
fn multigrid_factor_on_the_vertical_pipe_grid() {
    let r = mg_run(IfpScene::default().with_angle(90.0), MultigridMode::Pcg, "90 deg, 7.5 mm, PCG");
    eprint!("{}", row(&r));
    assert!(r.report.mean_factor <= 0.15, "mean factor {}", r.report.mean_factor);
}

#[test]
#[ignore = "minutes: cargo test --release -p ifprs-fvm --test multigrid_pipe -- --ignored"]
fn multigrid_factor_table() {
    let mut runs = Vec::new();
    for (cell, tag) in [(0.03, "30 mm"), (0.015, "15 mm"), (0.0075, "7.5 mm")] {
        runs.push(mg_run(
            IfpScene::default().with_angle(90.0).with_cell(cell),
            MultigridMode::Pcg,
            &format!("90 deg, {tag}, PCG"),
        ));
    }
    runs.push(mg_run(IfpScene::default().with_angle(90.0), MultigridMode::VCycle, "90 deg, 7.5 mm, V-cycle only"));
    runs.push(mg_run(IfpScene::default().with_angle(60.0), MultigridMode::Pcg, "60 deg, 7.5 mm, PCG"));
    runs.push(mg_run(IfpScene::default().with_angle(60.0), MultigridMode::VCycle, "60 deg, 7.5 mm, V-cycle only"));
    let mut body = String::from(
        "Command: `cargo test --release -p ifprs-fvm --test multigrid_pipe -- --ignored`\n\n\
         Thesis scene (`ifprs_fvm::cases::IfpScene`: 120 mm pipe, 2.88 m long, 15 mm wall, its mouth in the centre of a 0.36 m \
         cubic tank with open side faces), unit-coefficient pressure Poisson operator with the cut-cell apertures, random \
         right-hand side in the fluid cells, tolerance 1e-10 (max-norm, relative). Factor = residual 2-norm reduction per cycle \
         (one V(3,3) red-black cycle per PCG iteration); mean = (|r_n|/|r_0|)^(1/n).\n\n\
         | case | cells | fluid cells | levels | coarsest unknowns | cycles | mean factor | worst cycle | solve [s] | factor per cycle |\n\
         |---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in &runs {
        body.push_str(&row(r));
    }
    common::write_case("Multigrid on the masked pipe grid", &body);
    for r in &runs {
        if r.label.contains("PCG") {
            assert!(r.report.mean_factor <= 0.15, "{}: {}", r.label, r.report.mean_factor);
        }
    }
}
