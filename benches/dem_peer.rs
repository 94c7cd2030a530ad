//! `dem_peer`: runs the ifprs side of the LIGGGHTS comparison
//! (`benches/peers/compare_liggghts.py`) and prints exactly one JSON line on
//! stdout (progress goes to stderr):
//!
//! ```text
//! dem_peer --scene bed --n 10000 --threads 1 --steps 2000 [--seed S] [--skin-ratio R] [--no-cache]
//! dem_peer --scene pipe --walls analytic|mesh [--stl PATH] --sim-time 1.0 --threads 1 [--skin-ratio R]
//! dem_peer --write-stl PATH      # the 20,880-triangle pipe mesh, for testing
//! ```
//!
//! Output keys: engine, scene, n, threads, steps, wall_s (timed part only),
//! particle_steps_per_s (n * steps / wall_s), contacts_per_particle
//! (particle-particle contacts per particle, both partners counted, walls
//! excluded, after the run), plus walls / sim_time_s / skin_m / settle_* /
//! zcm_final where they apply (settle_sim_s is 0 for a bed read from the
//! cache). The scenes are `ifprs_dem::scenes`. The bed is settled (not timed;
//! once, then read from `target/dem_bench_cache/`, shared with
//! `dem_contacts`, unless `--no-cache`) and its particles are sorted along the cell grid before
//! the timed steps; the timed steps run as one `advance` of `steps` fixed
//! steps (the pipe: advances of 200 steps).

use ifprs_dem::scenes::{self, PipeWalls};
use ifprs_dem::TriMeshWall;
use std::time::Instant;

fn main() {
    if let Err(e) = run() {
        eprintln!("dem_peer: {e}");
        std::process::exit(2);
    }
}

fn arg<'a>(args: &'a [String], name: &str) -> Option<&'a str> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map(|s| s.as_str())
}

fn parse<T: std::str::FromStr>(args: &[String], name: &str, default: T) -> Result<T, String> {
    match arg(args, name) {
        None => Ok(default),
        Some(s) => s.parse().map_err(|_| format!("{name}: cannot parse '{s}'")),
    }
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    if let Some(path) = arg(&args, "--write-stl") {
        let m = scenes::peer_pipe_mesh().map_err(|e| e.to_string())?;
        m.write_stl(path).map_err(|e| e.to_string())?;
        eprintln!("wrote {} triangles to {path}", m.num_triangles());
        return Ok(());
    }
    let scene = arg(&args, "--scene")
        .ok_or("--scene bed|pipe is required")?
        .to_string();
    let threads: usize = parse(&args, "--threads", 1)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| e.to_string())?;
    let line = pool.install(|| match scene.as_str() {
        "bed" => bed(&args, threads),
        "pipe" => pipe(&args, threads),
        other => Err(format!("unknown scene '{other}'")),
    })?;
    println!("{line}");
    Ok(())
}

fn bed(args: &[String], threads: usize) -> Result<String, String> {
    let n: usize = parse(args, "--n", 10_000)?;
    let steps: usize = parse(args, "--steps", 2000)?;
    let seed: u64 = parse(args, "--seed", 15_485_863)?;
    let skin: f64 = parse(args, "--skin-ratio", 0.1)?;
    let t0 = Instant::now();
    // The settled bed: from the cache of `dem_contacts` (settled once by the
    // same `scenes::settle`; contact history starts afresh on reading) unless
    // `--no-cache`, which settles anew.
    let (mut sys, t_settle) = if args.iter().any(|a| a == "--no-cache") {
        let mut sys = scenes::bed(n, seed, skin).map_err(|e| e.to_string())?;
        let (t_settle, vrms) =
            scenes::settle(&mut sys, 0.5, 3.0, 0.002).map_err(|e| e.to_string())?;
        eprintln!("bed N={n}: settled {t_settle:.2} s simulated, vrms {vrms:.2e} m/s");
        (sys, t_settle)
    } else {
        let cache = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .parent()
            .unwrap_or(std::path::Path::new("."))
            .join("target/dem_bench_cache");
        let sys = scenes::settled_bed(n, seed, skin, &cache).map_err(|e| e.to_string())?;
        (sys, 0.0)
    };
    let settle_wall = t0.elapsed().as_secs_f64();
    eprintln!("bed N={n}: settled bed ready in {settle_wall:.1} s wall");
    sys.sort_spatially();
    sys.reset_phase_times();
    let b0 = sys.neighbor_builds();
    // The timed part: `steps` fixed steps of dt in one advance (like `run steps`).
    let t1 = Instant::now();
    sys.advance(steps as f64 * scenes::PEER_DT)
        .map_err(|e| e.to_string())?;
    let wall = t1.elapsed().as_secs_f64();
    let cpp = scenes::contacts_per_particle(&sys);
    let pt = sys.phase_times();
    eprintln!(
        "phases of the timed run [s]: integrate {:.2}, neighbour {:.2}, pairs {:.2}, walls+gather {:.2}; builds {}",
        pt.integrate_s,
        pt.neighbor_s,
        pt.pair_forces_s,
        pt.wall_gather_s,
        sys.neighbor_builds() - b0
    );
    Ok(format!(
        "{{\"engine\":\"ifprs\",\"scene\":\"bed\",\"n\":{n},\"threads\":{threads},\"steps\":{steps},\
         \"wall_s\":{wall:.6},\"particle_steps_per_s\":{:.6e},\"contacts_per_particle\":{cpp:.4},\
         \"skin_m\":{:.6},\"settle_sim_s\":{t_settle:.3},\"settle_wall_s\":{settle_wall:.3},\
         \"state_hash\":\"{:016x}\"}}",
        (n * steps) as f64 / wall,
        skin * scenes::PEER_DIAMETER,
        state_hash(&sys)
    ))
}

fn pipe(args: &[String], threads: usize) -> Result<String, String> {
    let walls = arg(args, "--walls").unwrap_or("analytic");
    let sim_time: f64 = parse(args, "--sim-time", 1.0)?;
    let default_skin = if walls == "mesh" { 0.5 } else { 0.3 };
    let skin: f64 = parse(args, "--skin-ratio", default_skin)?;
    let w = match walls {
        "analytic" => PipeWalls::Analytic,
        "mesh" => {
            let m = match arg(args, "--stl") {
                Some(p) => TriMeshWall::from_stl(p).map_err(|e| e.to_string())?,
                None => scenes::peer_pipe_mesh().map_err(|e| e.to_string())?,
            };
            eprintln!("pipe mesh: {} triangles", m.num_triangles());
            PipeWalls::Mesh(m)
        }
        other => return Err(format!("--walls must be analytic or mesh, not '{other}'")),
    };
    let mut sys = scenes::pipe(w, skin).map_err(|e| e.to_string())?;
    let n = sys.particles().len();
    let steps = (sim_time / scenes::PEER_DT).round() as usize;
    // 1 s in advances of 0.01 s (200 fixed steps each; identical physics to one run).
    let t0 = Instant::now();
    let mut left = steps;
    let trace = std::env::var_os("DEM_PEER_TRACE").is_some();
    // Sampled at the end of each advance: candidate pairs, pair and wall contacts.
    let (mut samples, mut cand, mut pc, mut wc) = (0usize, 0usize, 0usize, 0usize);
    while left > 0 {
        let k = left.min(200);
        let rep = sys
            .advance(k as f64 * scenes::PEER_DT)
            .map_err(|e| e.to_string())?;
        samples += 1;
        if trace {
            eprintln!(
                "t {:.2} s: {} candidate pairs, {} pair contacts, {} wall contacts, {} rebuilds",
                sys.time(),
                sys.neighbor_pairs(),
                rep.n_particle_contacts,
                rep.n_wall_contacts,
                rep.neighbor_rebuilds
            );
        }
        cand += sys.neighbor_pairs();
        pc += rep.n_particle_contacts;
        wc += rep.n_wall_contacts;
        left -= k;
    }
    let wall = t0.elapsed().as_secs_f64();
    let p = sys.particles();
    let zcm = (0..n).map(|i| p.z[i]).sum::<f64>() / n as f64;
    let cpp = scenes::contacts_per_particle(&sys);
    let hash = state_hash(&sys);
    let pt = sys.phase_times();
    let per = |x: usize| x as f64 / samples.max(1) as f64;
    eprintln!(
        "pipe {walls}: mean over the advances' ends: {:.0} candidate pairs, {:.0} pair contacts, {:.0} wall contacts",
        per(cand),
        per(pc),
        per(wc)
    );
    eprintln!(
        "pipe {walls}: {steps} steps in {wall:.2} s, z_cm {zcm:.4} m, rebuilds {}; phases [s]: integrate {:.2}, neighbour {:.2}, pairs {:.2}, walls+gather {:.2}",
        sys.neighbor_builds(),
        pt.integrate_s,
        pt.neighbor_s,
        pt.pair_forces_s,
        pt.wall_gather_s
    );
    Ok(format!(
        "{{\"engine\":\"ifprs\",\"scene\":\"pipe\",\"walls\":\"{walls}\",\"n\":{n},\"threads\":{threads},\
         \"steps\":{steps},\"sim_time_s\":{sim_time},\"wall_s\":{wall:.6},\"particle_steps_per_s\":{:.6e},\
         \"contacts_per_particle\":{cpp:.4},\"skin_m\":{:.6},\"zcm_final\":{zcm:.5},\
         \"state_hash\":\"{hash:016x}\"}}",
        (n * steps) as f64 / wall,
        skin * scenes::PEER_DIAMETER
    ))
}

/// FNV-1a over the bits of every particle's position, velocity and spin: equal
/// hashes mean a bit-identical final state (to prove a change bitwise neutral).
fn state_hash(sys: &ifprs_dem::DemSystem) -> u64 {
    let p = sys.particles();
    let mut bytes = Vec::with_capacity(9 * 8 * p.len());
    for col in [
        &p.x, &p.y, &p.z, &p.u, &p.v, &p.w, &p.omega_x, &p.omega_y, &p.omega_z,
    ] {
        for v in col.as_slice() {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    ifprs_core::bytes::fnv1a64(&bytes)
}
