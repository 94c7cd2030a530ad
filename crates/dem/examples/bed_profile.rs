//! Development helper: times the settled peer bed with a phase breakdown.
//! `cargo run --release -p ifprs-dem --example bed_profile -- N STEPS THREADS [sort]`
//! (`STEPS_PER_ADVANCE=k` runs k steps per `advance`). The settled bed is
//! cached under `target/dem_bench_cache/` (shared with `benches/dem_contacts.rs`).

use ifprs_dem::scenes;
use std::time::Instant;

/// CPU time of the calling thread [s] (Linux schedstat), for timing on a busy machine.
fn thread_cpu_s() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| {
            s.split_whitespace()
                .next()
                .and_then(|v| v.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |ns| ns * 1e-9)
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let n: usize = a.get(1).and_then(|s| s.parse().ok()).unwrap_or(10_000);
    let steps: usize = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(500);
    let threads: usize = a.get(3).and_then(|s| s.parse().ok()).unwrap_or(1);
    let per_call: usize = std::env::var("STEPS_PER_ADVANCE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("pool");
    pool.install(|| {
        let cache = std::path::Path::new("target/dem_bench_cache");
        let mut sys = scenes::settled_bed(n, 15_485_863, 0.1, cache).expect("bed");
        if a.get(4).is_some_and(|s| s == "sort") {
            sys.sort_spatially();
        }
        sys.advance(50.0 * scenes::PEER_DT).expect("warm-up");
        sys.reset_phase_times();
        let b0 = sys.neighbor_builds();
        let t = Instant::now();
        let c0 = thread_cpu_s();
        for _ in 0..steps / per_call {
            sys.advance(per_call as f64 * scenes::PEER_DT).expect("advance");
        }
        let wall = t.elapsed().as_secs_f64();
        let cpu = thread_cpu_s() - c0;
        let ps = (n * (steps / per_call) * per_call) as f64;
        let pt = sys.phase_times();
        println!(
            "N={n} threads={threads}: {:.0} ns/particle-step ({:.2e} p-steps/s, this thread's CPU {:.0} ns); \
             integrate {:.0}, neighbour {:.0}, pairs {:.0}, walls+gather {:.0} ns; builds {}, contacts/particle {:.2}, \
             list pairs/particle {:.2}",
            wall / ps * 1e9,
            ps / wall,
            cpu / ps * 1e9,
            pt.integrate_s / ps * 1e9,
            pt.neighbor_s / ps * 1e9,
            pt.pair_forces_s / ps * 1e9,
            pt.wall_gather_s / ps * 1e9,
            sys.neighbor_builds() - b0,
            scenes::contacts_per_particle(&sys),
            sys.neighbor_pairs() as f64 / n as f64
        );
    });
}
