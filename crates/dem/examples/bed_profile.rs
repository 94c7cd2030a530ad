//! Development helper: settles the peer bed once (cached under
//! `target/dem_bed_cache/`), then times steps with a phase breakdown.
//! `cargo run --release -p ifprs-dem --example bed_profile -- N STEPS THREADS`

use ifprs_core::Real;
use ifprs_dem::scenes;
use ifprs_dem::{DemSystem, ParticleInit, Particles};
use std::io::{Read, Write};
use std::time::Instant;

fn save(p: &Particles, path: &std::path::Path) {
    let mut f = std::fs::File::create(path).unwrap();
    for c in [
        &p.x,
        &p.y,
        &p.z,
        &p.u,
        &p.v,
        &p.w,
        &p.omega_x,
        &p.omega_y,
        &p.omega_z,
        &p.diameter,
    ] {
        for v in c.as_slice() {
            f.write_all(&v.to_le_bytes()).unwrap();
        }
    }
}

fn load(n: usize, path: &std::path::Path) -> Option<Particles> {
    let mut b = Vec::new();
    std::fs::File::open(path).ok()?.read_to_end(&mut b).ok()?;
    if b.len() != n * 10 * 8 {
        return None;
    }
    let col = |k: usize, i: usize| {
        Real::from_le_bytes(b[(k * n + i) * 8..(k * n + i) * 8 + 8].try_into().unwrap())
    };
    let mut p = Particles::with_capacity(n);
    for i in 0..n {
        let v = |k| ifprs_core::Vec3::new(col(k, i), col(k + 1, i), col(k + 2, i));
        p.push(ParticleInit {
            position: v(0),
            velocity: v(3),
            angular_velocity: v(6),
            diameter: col(9, i),
            density: scenes::PEER_DENSITY,
            material: 0,
        });
    }
    Some(p)
}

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
    let n: usize = a.get(1).map_or(10_000, |s| s.parse().unwrap());
    let steps: usize = a.get(2).map_or(500, |s| s.parse().unwrap());
    let threads: usize = a.get(3).map_or(1, |s| s.parse().unwrap());
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let dir = std::path::Path::new("target/dem_bed_cache");
        std::fs::create_dir_all(dir).unwrap();
        let path = dir.join(format!("bed_{n}.bin"));
        let sys0 = scenes::bed(n, 15_485_863, 0.1).unwrap();
        let mut sys = match load(n, &path) {
            Some(p) => DemSystem::new(p, sys0.materials().to_vec(), sys0.walls().to_vec(), sys0.params().clone())
                .unwrap(),
            None => {
                let mut s = sys0;
                let t = Instant::now();
                let (ts, vr) = scenes::settle(&mut s, 0.5, 3.0, 0.002).unwrap();
                eprintln!("settled {ts} s in {:.1} s, vrms {vr:.2e}", t.elapsed().as_secs_f64());
                save(s.particles(), &path);
                s
            }
        };
        if a.get(4).is_some_and(|s| s == "sort") {
            sys.sort_spatially();
        }
        for _ in 0..50 {
            sys.advance(scenes::PEER_DT).unwrap();
        }
        sys.reset_phase_times();
        let b0 = sys.neighbor_builds();
        let t = Instant::now();
        let c0 = thread_cpu_s();
        let per_call: usize = std::env::var("STEPS_PER_ADVANCE").ok().and_then(|s| s.parse().ok()).unwrap_or(1);
        for _ in 0..steps / per_call {
            sys.advance(per_call as f64 * scenes::PEER_DT).unwrap();
        }
        let wall = t.elapsed().as_secs_f64();
        let cpu = thread_cpu_s() - c0;
        let ps = (n * steps) as f64;
        let pt = sys.phase_times();
        println!(
            "N={n} threads={threads}: {:.0} ns/particle-step ({:.2e} p-steps/s, this thread's CPU {:.0} ns); integrate {:.0}, neighbour {:.0}, pairs {:.0}, walls+gather {:.0} ns; builds {}, contacts/particle {:.2}, list pairs/particle {:.2}",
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
