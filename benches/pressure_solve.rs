//! Pressure solve on a captured system: the thesis scene's operator and right-hand
//! side of one coupled step (`ifprs.Simulation.pressure_system()`, written by
//! `benches/pressure_solve.py`), solved by the engine's multigrid with the
//! engine's settings, to the step's own tolerance.
//!
//! ```text
//! cargo bench -p ifprs-benches --bench pressure_solve -- target/pressure/thesis-60.bin [more.bin ...]
//! ```
//!
//! Per system and V-cycle precision: cells, unknowns, levels; the one-time build of
//! the hierarchy (from the captured coefficients); the setup time of a step (conductances ->
//! diagonals, coarse operators, coarsest factorisation); the solve's median time,
//! MG-PCG cycles and reduction per cycle; and the standalone V-cycle's
//! reduction factor (plain V-cycles from a zero guess, geometric mean over 8 cycles
//! after the first). Prints one Markdown row per system (`IFPRS_BENCH_REPS` sets
//! the repetitions, default 7). Interpret with the CPU model and the load: compare
//! rows of one run.

use ifprs_benches::{threads, time};
use ifprs_fvm::{MultigridMode, MultigridParams, PressureSystem, VCYCLE_PARTS};

fn main() {
    let files: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    if files.is_empty() {
        eprintln!(
            "usage: pressure_solve SYSTEM.bin [...] (write one with benches/pressure_solve.py)"
        );
        return;
    }
    let reps: usize = std::env::var("IFPRS_BENCH_REPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(7);
    println!("{} rayon thread(s), median of {reps}\n", threads());
    println!(
        "| system | V-cycle precision | cells | unknowns | levels | hierarchy [ms] | setup [ms] | solve [ms] | MG-PCG cycles | factor / cycle | V-cycle factor |"
    );
    println!("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    let precisions: &[bool] = if std::env::var("IFPRS_BENCH_SINGLE_ONLY").is_ok() {
        &[true]
    } else {
        &[true, false]
    };
    let mut parts_rows = Vec::new();
    for f in files {
        let data = std::fs::read(&f).unwrap_or_else(|e| panic!("{f}: {e}"));
        let sys = PressureSystem::from_bytes(&data).unwrap_or_else(|e| panic!("{f}: {e}"));
        for &single in precisions {
            let mut params = MultigridParams::default();
            params.single_precision = single;
            let t_build = std::time::Instant::now();
            let mut mg = sys.multigrid(params).expect("hierarchy");
            let build_s = t_build.elapsed().as_secs_f64();
            let setup = time(1, reps, || mg.update_coefficients().expect("setup"));
            let mut rep = None;
            let parts0 = mg.vcycle_parts();
            let solve = time(1, reps, || rep = Some(sys.solve(&mut mg).expect("solve").0));
            let rep = rep.unwrap();
            // the V-cycle's parts: their mean over every cycle of the 1 + reps solves
            let cycles_run = ((1 + reps) * rep.cycles).max(1) as f64;
            let per_cycle: Vec<f64> = mg
                .vcycle_parts()
                .iter()
                .zip(parts0)
                .map(|(a, b)| (a - b) / cycles_run)
                .collect();
            // standalone V-cycle: plain cycles to a tight tolerance, factor over cycles 2..=9
            let mut vp = params;
            vp.mode = MultigridMode::VCycle;
            vp.max_cycles = 9;
            let mut mgv = sys.multigrid(vp).expect("hierarchy");
            let mut phi = vec![0.0; sys.rhs.len()];
            // IFPRS_BENCH_SOLVE_ONLY: skip the V-cycle measurement (instruction counts of the solve alone)
            if std::env::var("IFPRS_BENCH_SOLVE_ONLY").is_err() {
                let _ = mgv.solve_to(&sys.rhs, &mut phi, 0.0, 1.0);
            }
            let h = mgv.history();
            if std::env::var("IFPRS_BENCH_HISTORY").is_ok() {
                let fs: Vec<String> = h
                    .windows(2)
                    .map(|w| format!("{:.3}", w[1] / w[0]))
                    .collect();
                eprintln!(
                    "{f}: V-cycle factors {}; fine cells swept {}; levels {:?}, non-zeros {:?}, colours {:?}",
                    fs.join(" "),
                    mg.swept_cells(),
                    mg.level_sizes(),
                    mg.level_nonzeros(),
                    mg.level_colours()
                );
            }
            let vfac = if h.len() > 2 {
                (h[h.len() - 1] / h[1]).powf(1.0 / (h.len() - 2) as f64)
            } else {
                f64::NAN
            };
            let active = sys.active.iter().filter(|&&a| a).count();
            let n = sys.n();
            let name = std::path::Path::new(&f)
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or(f.clone());
            println!(
                "| {name} | {} | {} | {active} | {} | {:.1} | {:.2} | {:.2} | {} | {:.3} | {:.3} |",
                if single { "single" } else { "double" },
                n[0] * n[1] * n[2],
                mg.levels(),
                1e3 * build_s,
                1e3 * setup.median_s,
                1e3 * solve.median_s,
                rep.cycles,
                rep.mean_factor,
                vfac
            );
            parts_rows.push((name, single, per_cycle));
        }
    }
    println!("\nWhere a V-cycle's time goes (mean over every cycle of the timed solves) [ms], and the share of the cycle:\n");
    println!(
        "| system | V-cycle precision | {} | V-cycle [ms] |",
        VCYCLE_PARTS.join(" | ")
    );
    println!("|---|---|{}---:|", "---:|".repeat(VCYCLE_PARTS.len()));
    for (name, single, p) in parts_rows {
        let total: f64 = p.iter().sum();
        let cells: Vec<String> = p
            .iter()
            .map(|x| format!("{:.3} ({:.0} %)", 1e3 * x, 100.0 * x / total.max(1e-300)))
            .collect();
        println!(
            "| {name} | {} | {} | {:.3} |",
            if single { "single" } else { "double" },
            cells.join(" | "),
            1e3 * total
        );
    }
}
