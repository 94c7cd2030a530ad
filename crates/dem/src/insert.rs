//! Insertion and removal of particles during a run: [`Inserter`] (a region,
//! a mass rate, a size distribution) and [`Remover`] (an outlet region).
//!
//! # Mass accounting
//! Each inserter owns its seeded [`Rng`] and always holds the *next* particle
//! (its diameter already drawn). Every advance adds `mass_rate * dt` (the part
//! of the step inside `[start_time, end_time)`) to the mass owed; the pending
//! particle is placed as soon as its mass is covered, its mass is subtracted
//! and the next one is drawn. The owed mass is carried exactly from step to
//! step, so after any time `t` the inserted mass is `rate * t` minus less than
//! one particle mass (unless the region is too full to place particles, which
//! the owed mass then shows).
//!
//! # Placement
//! Candidate centres are drawn uniformly in the region shrunk by the particle
//! radius (the sphere lies inside the region) and accepted when the sphere
//! overlaps no particle and no wall (distance to every wall feature at least
//! the radius, centre on the particle side of analytic walls). At most
//! `max_attempts` candidates per particle and step; a particle that cannot be
//! placed stays pending.
//!
//!
//! Regions are [`Region`]s ([`crate::region`]), diameters are drawn from a
//! [`SizeDistribution`] ([`crate::sizes`]).

use crate::error::{ensure, inserter_error, positive, DemError};
use crate::particles::{ParticleInit, Particles};
use crate::region::Region;
use crate::sizes::SizeDistribution;
use crate::walls::{Geom, Wall, WallDef};
use ifprs_core::math::sphere_volume;
use ifprs_core::rng::Rng;
use ifprs_core::{Real, Vec3};

/// Inserts particles in a region at a mass rate (see the module docs).
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct Inserter {
    /// Where particles appear.
    pub region: Region,
    /// Mass rate [kg/s], >= 0.
    pub mass_rate_kg_s: Real,
    /// Diameters.
    pub sizes: SizeDistribution,
    /// Density [kg/m^3].
    pub density: Real,
    /// Material index.
    pub material: u32,
    /// Initial velocity [m/s].
    pub velocity: Vec3,
    /// RNG seed.
    pub seed: u64,
    /// Placement attempts per particle and step (default 200).
    pub max_attempts: u32,
    /// Insertion starts at this time [s] (default 0).
    pub start_time: Real,
    /// Insertion stops at this time [s] (default never).
    pub end_time: Option<Real>,
}

impl Inserter {
    /// An inserter with default attempts and no time window.
    pub fn new(
        region: Region,
        mass_rate_kg_s: Real,
        sizes: SizeDistribution,
        density: Real,
        material: u32,
        velocity: Vec3,
        seed: u64,
    ) -> Self {
        Inserter {
            region,
            mass_rate_kg_s,
            sizes,
            density,
            material,
            velocity,
            seed,
            max_attempts: 200,
            start_time: 0.0,
            end_time: None,
        }
    }

    pub(crate) fn validate(&self, index: usize, n_materials: usize) -> Result<(), DemError> {
        let bad = inserter_error(index);
        self.region.validate(index)?;
        ensure!(
            self.region.is_bounded(),
            bad(
                "region",
                self.region.volume(),
                "a box or a cylinder (a half-space is unbounded)"
            )
        );
        self.sizes.validate(index)?;
        ensure!(
            self.mass_rate_kg_s.is_finite() && self.mass_rate_kg_s >= 0.0,
            bad(
                "mass_rate_kg_s",
                self.mass_rate_kg_s,
                "finite and >= 0 kg/s"
            )
        );
        ensure!(
            positive(self.density),
            bad("density", self.density, "finite and > 0 kg/m^3")
        );
        ensure!(
            (self.material as usize) < n_materials,
            bad(
                "material",
                self.material as Real,
                "an index into the material table"
            )
        );
        ensure!(
            self.velocity.iter().all(|c| c.is_finite()),
            bad("velocity", self.velocity.norm(), "finite")
        );
        ensure!(
            self.max_attempts >= 1,
            bad("max_attempts", self.max_attempts as Real, ">= 1")
        );
        ensure!(
            self.start_time.is_finite(),
            bad("start_time", self.start_time, "finite")
        );
        if let Some(e) = self.end_time {
            ensure!(
                e.is_finite() && e >= self.start_time,
                bad("end_time", e, "finite and >= start_time")
            );
        }
        Ok(())
    }
}

/// Running state of an inserter.
#[derive(Clone, Debug)]
pub(crate) struct InserterState {
    spec: Inserter,
    pub(crate) rng: Rng,
    pub(crate) pending_d: Real,
    pub(crate) owed_kg: Real,
    pub(crate) inserted: usize,
    pub(crate) inserted_kg: Real,
}

impl InserterState {
    pub(crate) fn new(spec: Inserter) -> Self {
        let mut rng = Rng::new(spec.seed);
        let pending_d = spec.sizes.sample(&mut rng);
        InserterState {
            spec,
            rng,
            pending_d,
            owed_kg: 0.0,
            inserted: 0,
            inserted_kg: 0.0,
        }
    }

    /// Inserts what is owed after the step `[t0, t0 + dt]`. Returns (count, mass).
    pub(crate) fn run(
        &mut self,
        particles: &mut Particles,
        walls: &[WallDef],
        geoms: &[Geom],
        t0: Real,
        dt: Real,
    ) -> (usize, Real) {
        let s = &self.spec;
        let a = t0.max(s.start_time);
        let b = match s.end_time {
            Some(e) => (t0 + dt).min(e),
            None => t0 + dt,
        };
        if b > a {
            self.owed_kg += s.mass_rate_kg_s * (b - a);
        }
        let mass = |d: Real| s.density * sphere_volume(d);
        if mass(self.pending_d) > self.owed_kg {
            return (0, 0.0);
        }
        // Nearby particles (centres within the region box grown by the largest radii).
        let d_new = s.sizes.max_diameter();
        let d_old = particles
            .diameter
            .as_slice()
            .iter()
            .fold(0.0, |m: Real, &d| m.max(d));
        let (lo, hi) = s.region.aabb();
        let grow = Vec3::repeat(0.5 * (d_new + d_old));
        let (lo, hi) = (lo - grow, hi + grow);
        let mut near: Vec<(Vec3, Real)> = (0..particles.len())
            .filter_map(|i| {
                let p = particles.position(i);
                (0..3)
                    .all(|k| p[k] >= lo[k] && p[k] <= hi[k])
                    .then(|| (p, 0.5 * particles.diameter[i]))
            })
            .collect();
        let (mut count, mut total) = (0usize, 0.0);
        'particles: while mass(self.pending_d) <= self.owed_kg {
            let d = self.pending_d;
            let r = 0.5 * d;
            for _ in 0..s.max_attempts {
                let Some(c) = s.region.sample(&mut self.rng, r) else {
                    break 'particles;
                };
                let free_p = near
                    .iter()
                    .all(|(q, rq)| (q - c).norm_squared() >= (r + rq) * (r + rq));
                let free_w = free_p
                    && walls.iter().zip(geoms).all(|(w, g)| match &w.wall {
                        Wall::Mesh(m) => m.distance(c) >= r,
                        _ => g.min_signed_distance(c) >= r,
                    });
                if free_w {
                    particles.push(ParticleInit {
                        position: c,
                        velocity: s.velocity,
                        angular_velocity: Vec3::zeros(),
                        diameter: d,
                        density: s.density,
                        material: s.material,
                    });
                    near.push((c, r));
                    let m = mass(d);
                    self.owed_kg -= m;
                    self.inserted += 1;
                    self.inserted_kg += m;
                    count += 1;
                    total += m;
                    self.pending_d = s.sizes.sample(&mut self.rng);
                    continue 'particles;
                }
            }
            break;
        }
        (count, total)
    }
}

/// Removes particles whose centre enters the region (checked at the end of every advance).
#[derive(Clone, Debug, PartialEq)]
pub struct Remover {
    /// The outlet region.
    pub region: Region,
}

impl Remover {
    pub(crate) fn validate(&self, index: usize) -> Result<(), DemError> {
        self.region.validate(index)?;
        Ok(())
    }
}
