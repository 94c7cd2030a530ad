//! Reference scenes shared by the benchmarks (`benches/dem_contacts.rs`,
//! `benches/dem_peer.rs`) and the peer comparison with LIGGGHTS 3.8
//! (`benches/peers/`, whose decks build the same scenes).
//!
//! Both scenes: 14 mm spheres, 2650 kg/m^3, Hertz-Mindlin with tangential
//! history, E = 6e7 Pa, nu = 0.25, e = 0.5, mu = 0.5 (particles and walls), no
//! rolling friction, fixed dt = 5e-5 s, |g| = 9.81 m/s^2.
//!
//! * **bed**: open-top box of planes (floor z = 0, sides x, y = 0 and L) with
//!   `L = d sqrt(N (pi/6) / (0.60 * 10))` (10 layers at packing 0.6). N spheres
//!   placed at rest without overlap, uniformly at random (seeded) at volume
//!   fraction 0.25 in `[0, L]^2 x [r, H + d]`, then settled (not timed) in chunks
//!   of 1000 steps, at least 0.5 s and until the rms speed is below 2 mm/s
//!   (at most 3 s) - the `fix insert/pack` + settle of the LIGGGHTS deck.
//! * **pipe**: closed pipe of inner radius 60 mm along z from 0 to 2.88 m,
//!   gravity `9.81 (-cos 60, 0, -sin 60)` (tilted 60 degrees from horizontal),
//!   550 spheres at rest on a 16 mm simple-cubic lattice, 5 x 5 per section in
//!   22 layers at z = 2.400 ... 2.736 m. Walls analytic ([`Wall::Pipe`] with both
//!   caps) or the 72 x 144 facet mesh with fan caps (20,880 triangles).
//!
//! Like the LIGGGHTS decks (`pair_style gran model hertz tangential history`),
//! the peer scenes have no rolling and no twisting friction.
//!
//! The fixed time step is that of the LIGGGHTS decks. At the highest speeds of
//! these scenes (~3 m/s impacts in the bed fill, sliding ~5 m/s in the pipe)
//! Hertz contacts then last 8-12 steps, so these scenes set
//! `collision_resolution_steps = 6` (the DEM's own default is 20).

use crate::contact::ContactModel;
use crate::error::DemError;
use crate::material::Material;
use crate::mesh::TriMeshWall;
use crate::particles::{ParticleInit, Particles};
use crate::system::{DemParams, DemSystem};
use crate::walls::{Wall, WallDef};
use ifprs_core::rng::Rng;
use ifprs_core::{Real, Vec3};
use std::collections::HashMap;

/// Diameter of the peer-scene spheres [m].
pub const PEER_DIAMETER: Real = 0.014;
/// Density of the peer-scene spheres [kg/m^3].
pub const PEER_DENSITY: Real = 2650.0;
/// Fixed time step of the peer scenes [s].
pub const PEER_DT: Real = 5.0e-5;

/// The peer material: E 6e7 Pa, nu 0.25, e 0.5, mu 0.5, no rolling friction.
pub fn peer_material() -> Material {
    Material::new(6.0e7, 0.25, 0.5, 0.5, 0.0)
}

/// The peer parameters: Hertz, dt_fixed 5e-5 s, 6 steps per collision minimum,
/// given gravity and skin ratio.
pub fn peer_params(gravity: Vec3, skin_ratio: Real) -> DemParams {
    DemParams {
        gravity,
        contact_model: ContactModel::Hertz,
        dt_fixed: Some(PEER_DT),
        collision_resolution_steps: 6,
        skin_ratio,
        // LIGGGHTS' `hertz tangential history` has no twisting resistance.
        twisting_friction: false,
        ..Default::default()
    }
}

/// Floor side of the bed for `n` particles [m].
pub fn bed_floor_side(n: usize) -> Real {
    PEER_DIAMETER * (n as Real * std::f64::consts::PI / 6.0 / (0.60 * 10.0)).sqrt()
}

/// The unsettled bed: `n` spheres placed at random (seed `seed`) without
/// overlap at volume fraction 0.25 above the floor, at rest.
pub fn bed(n: usize, seed: u64, skin_ratio: Real) -> Result<DemSystem, DemError> {
    let d = PEER_DIAMETER;
    let r = 0.5 * d;
    let l = bed_floor_side(n);
    let h_ins = n as Real * std::f64::consts::PI / 6.0 * d * d * d / (0.25 * l * l);
    let (lo, hi) = (Vec3::new(r, r, r), Vec3::new(l - r, l - r, h_ins + d - r));
    let pos = random_packing(n, d, lo, hi, seed)?;
    let mut p = Particles::with_capacity(n);
    for c in pos {
        p.push(ParticleInit::at(c, d, PEER_DENSITY));
    }
    let plane = |point: Vec3, normal: Vec3| Wall::Plane { point, normal }.with_material(0);
    let walls = vec![
        plane(Vec3::zeros(), Vec3::z()),
        plane(Vec3::zeros(), Vec3::x()),
        plane(Vec3::new(l, 0.0, 0.0), -Vec3::x()),
        plane(Vec3::zeros(), Vec3::y()),
        plane(Vec3::new(0.0, l, 0.0), -Vec3::y()),
    ];
    DemSystem::new(
        p,
        vec![peer_material()],
        walls,
        peer_params(Vec3::new(0.0, 0.0, -9.81), skin_ratio),
    )
}

/// Settles a bed: chunks of 1000 steps, at least `min_time` s, until the rms
/// speed `sqrt(2 KE / M)` is below `v_rms` m/s or `max_time` s have passed.
/// Returns the simulated time and the final rms speed.
pub fn settle(
    sys: &mut DemSystem,
    min_time: Real,
    max_time: Real,
    v_rms: Real,
) -> Result<(Real, Real), DemError> {
    let mass = sys.particles().total_mass();
    let t0 = sys.time();
    loop {
        // One advance of 1000 fixed steps (the collision time is checked at its start).
        let ke = sys.advance(1000.0 * PEER_DT)?.kinetic_energy;
        let vr = (2.0 * ke / mass).sqrt();
        let t = sys.time() - t0;
        if (t >= min_time && vr < v_rms) || t >= max_time {
            return Ok((t, vr));
        }
    }
}

/// Which walls the pipe scene uses.
#[derive(Clone, Debug)]
#[allow(clippy::large_enum_variant)]
pub enum PipeWalls {
    /// [`Wall::Pipe`] with both caps.
    Analytic,
    /// A triangle mesh (e.g. [`peer_pipe_mesh`] or the STL of the LIGGGHTS deck).
    Mesh(TriMeshWall),
}

/// Inner radius [m] and length [m] of the peer pipe.
pub const PIPE_RADIUS: Real = 0.06;
/// Length of the peer pipe [m].
pub const PIPE_LENGTH: Real = 2.88;

/// The 20,880-triangle mesh of the peer pipe (72 around, 144 along, fan caps).
pub fn peer_pipe_mesh() -> Result<TriMeshWall, DemError> {
    TriMeshWall::pipe(
        Vec3::zeros(),
        Vec3::new(0.0, 0.0, PIPE_LENGTH),
        PIPE_RADIUS,
        72,
        144,
        true,
        true,
    )
}

/// The pipe scene.
pub fn pipe(walls: PipeWalls, skin_ratio: Real) -> Result<DemSystem, DemError> {
    let mut p = Particles::with_capacity(550);
    for kz in 150..=171 {
        for ky in -2..=2 {
            for kx in -2..=2 {
                let c = Vec3::new(0.016 * kx as Real, 0.016 * ky as Real, 0.016 * kz as Real);
                p.push(ParticleInit::at(c, PEER_DIAMETER, PEER_DENSITY));
            }
        }
    }
    let wall: WallDef = match walls {
        PipeWalls::Analytic => Wall::Pipe {
            a: Vec3::zeros(),
            b: Vec3::new(0.0, 0.0, PIPE_LENGTH),
            radius: PIPE_RADIUS,
            cap_a: true,
            cap_b: true,
            openings: Vec::new(),
        }
        .with_material(0),
        PipeWalls::Mesh(m) => Wall::Mesh(m).with_material(0),
    };
    let th = 60.0_f64.to_radians();
    let g = 9.81 * Vec3::new(-th.cos(), 0.0, -th.sin());
    DemSystem::new(
        p,
        vec![peer_material()],
        vec![wall],
        peer_params(g, skin_ratio),
    )
}

/// Random sequential placement of `n` spheres of diameter `d` with centres in
/// the box `[lo, hi]`, without overlap (seeded, hash-grid accelerated).
pub fn random_packing(
    n: usize,
    d: Real,
    lo: Vec3,
    hi: Vec3,
    seed: u64,
) -> Result<Vec<Vec3>, DemError> {
    let mut rng = Rng::new(seed);
    let mut grid: HashMap<[i64; 3], Vec<usize>> = HashMap::new();
    let key = |p: &Vec3| {
        [
            (p.x / d).floor() as i64,
            (p.y / d).floor() as i64,
            (p.z / d).floor() as i64,
        ]
    };
    let mut out: Vec<Vec3> = Vec::with_capacity(n);
    let max_attempts = 1000 * n.max(1) as u64;
    let mut attempts = 0u64;
    while out.len() < n {
        attempts += 1;
        if attempts > max_attempts {
            return Err(DemError::InvalidParameter {
                field: "random_packing n",
                value: n as Real,
                allowed: "few enough spheres to fit the region",
            });
        }
        let c = Vec3::new(
            rng.uniform_in(lo.x, hi.x),
            rng.uniform_in(lo.y, hi.y),
            rng.uniform_in(lo.z, hi.z),
        );
        let k = key(&c);
        let mut free = true;
        'scan: for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    if let Some(v) = grid.get(&[k[0] + dx, k[1] + dy, k[2] + dz]) {
                        if v.iter().any(|&j| (out[j] - c).norm_squared() < d * d) {
                            free = false;
                            break 'scan;
                        }
                    }
                }
            }
        }
        if free {
            grid.entry(k).or_default().push(out.len());
            out.push(c);
        }
    }
    Ok(out)
}

/// Mean number of particle-particle contacts per particle (centre distance
/// at most the sum of radii, each contact counted for both partners, walls
/// excluded), as LIGGGHTS' `compute contact/atom` counts them.
pub fn contacts_per_particle(sys: &DemSystem) -> Real {
    let p = sys.particles();
    let n = p.len();
    if n == 0 {
        return 0.0;
    }
    let mut cells: HashMap<[i64; 3], Vec<usize>> = HashMap::new();
    let dmax = p
        .diameter
        .as_slice()
        .iter()
        .fold(0.0, |a: Real, &b| a.max(b));
    let key = |q: Vec3| {
        [
            (q.x / dmax).floor() as i64,
            (q.y / dmax).floor() as i64,
            (q.z / dmax).floor() as i64,
        ]
    };
    for i in 0..n {
        cells.entry(key(p.position(i))).or_default().push(i);
    }
    let mut count = 0usize;
    for i in 0..n {
        let c = key(p.position(i));
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    if let Some(v) = cells.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) {
                        for &j in v {
                            if j != i {
                                let s = 0.5 * (p.diameter[i] + p.diameter[j]);
                                if (p.position(j) - p.position(i)).norm_squared() <= s * s {
                                    count += 1;
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    count as Real / n as Real
}

/// Writes positions, velocities, angular velocities, diameters, densities and
/// materials of `p` to a little-endian binary cache file (used by the
/// benchmarks to settle a bed once; not a stable exchange format).
pub fn write_state(p: &Particles, path: &std::path::Path) -> std::io::Result<()> {
    let n = p.len();
    let mut b = Vec::with_capacity(8 + n * 12 * 8);
    b.extend_from_slice(&(n as u64).to_le_bytes());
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
        &p.density,
    ] {
        for v in c.as_slice() {
            b.extend_from_slice(&v.to_le_bytes());
        }
    }
    for m in p.material.as_slice() {
        b.extend_from_slice(&(*m as u64).to_le_bytes());
    }
    std::fs::write(path, b)
}

/// Reads a file written by [`write_state`] into new particles (fresh ids,
/// zero coupling slots). `None` if the file is missing or malformed.
pub fn read_state(path: &std::path::Path) -> Option<Particles> {
    let b = std::fs::read(path).ok()?;
    let word = |k: usize| -> Option<[u8; 8]> { b.get(8 * k..8 * k + 8)?.try_into().ok() };
    let n = u64::from_le_bytes(word(0)?) as usize;
    if b.len() != 8 + n * 12 * 8 {
        return None;
    }
    let col = |c: usize, i: usize| Real::from_le_bytes(word(1 + c * n + i).unwrap_or_default());
    let mut p = Particles::with_capacity(n);
    for i in 0..n {
        let v = |c: usize| Vec3::new(col(c, i), col(c + 1, i), col(c + 2, i));
        p.push(ParticleInit {
            position: v(0),
            velocity: v(3),
            angular_velocity: v(6),
            diameter: col(9, i),
            density: col(10, i),
            material: u64::from_le_bytes(word(1 + 11 * n + i).unwrap_or_default()) as u32,
        });
    }
    Some(p)
}

/// A settled peer bed of `n` particles, cached in `cache_dir` (settled once
/// with [`bed`] and [`settle`], then read back; contact history starts afresh
/// on reading).
pub fn settled_bed(
    n: usize,
    seed: u64,
    skin_ratio: Real,
    cache_dir: &std::path::Path,
) -> Result<DemSystem, DemError> {
    let path = cache_dir.join(format!("peer_bed_n{n}_seed{seed}.bin"));
    let fresh = bed(n, seed, skin_ratio)?;
    if let Some(p) = read_state(&path) {
        if p.len() == n {
            return DemSystem::new(
                p,
                fresh.materials().to_vec(),
                fresh.walls().to_vec(),
                fresh.params().clone(),
            );
        }
    }
    let mut sys = fresh;
    settle(&mut sys, 0.5, 3.0, 0.002)?;
    let _ = std::fs::create_dir_all(cache_dir);
    let _ = write_state(sys.particles(), &path);
    Ok(sys)
}
