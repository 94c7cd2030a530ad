//! Checks of the initial state and what a change of the particle set
//! (insertion, removal, sorting) does to the neighbour list, the contact
//! history and the drag impulse.

use super::*;

impl DemSystem {
    pub(super) fn check_initial_overlaps(&self) -> Result<(), DemError> {
        let p = &self.particles;
        let tol = self.params.initial_overlap_tolerance;
        for k in 0..self.list.len() {
            let (i, j) = (self.list.pi[k] as usize, self.list.pj[k] as usize);
            let dist = (p.position(j) - p.position(i)).norm();
            let overlap = 0.5 * (p.diameter[i] + p.diameter[j]) - dist;
            let dmin = p.diameter[i].min(p.diameter[j]);
            if overlap > tol * dmin {
                return Err(DemError::OverlappingParticles {
                    id_a: p.id[i],
                    id_b: p.id[j],
                    overlap_m: overlap,
                    ratio: overlap / dmin,
                    allowed_ratio: tol,
                });
            }
        }
        for i in 0..p.len() {
            let c = p.position(i);
            let r = 0.5 * p.diameter[i];
            for (w, (def, g)) in self.walls.iter().zip(&self.geoms).enumerate() {
                let dist = match &def.wall {
                    Wall::Mesh(m) => m.distance(c),
                    _ => {
                        let s = g.min_signed_distance(c);
                        if s < 0.0 {
                            return Err(DemError::ParticleOutsideWall {
                                id: p.id[i],
                                wall: w,
                                signed_distance_m: s,
                            });
                        }
                        s
                    }
                };
                let overlap = r - dist;
                if overlap > tol * p.diameter[i] {
                    return Err(DemError::ParticleWallOverlap {
                        id: p.id[i],
                        wall: w,
                        overlap_m: overlap,
                        allowed_m: tol * p.diameter[i],
                    });
                }
            }
        }
        Ok(())
    }

    /// Re-validates after `particles_mut` and transfers history by id.
    pub(super) fn revalidate(&mut self) -> Result<(), DemError> {
        self.particles.validate(self.materials.len())?;
        self.particles.bump_next_id();
        self.dirty = false;
        let ids = self.particles.id.as_slice();
        let map: Vec<u32> = if ids == self.ids_snapshot.as_slice() {
            (0..ids.len() as u32).collect()
        } else {
            let old: std::collections::HashMap<u64, u32> = self
                .ids_snapshot
                .iter()
                .enumerate()
                .map(|(k, &id)| (id, k as u32))
                .collect();
            ids.iter()
                .map(|id| old.get(id).copied().unwrap_or(NO_INDEX))
                .collect()
        };
        self.topology_changed(map);
        self.check_initial_overlaps_soft()
    }

    /// After `particles_mut`, only positions on the wrong side of a wall are
    /// rejected (overlaps created by the user are resolved by the contacts).
    pub(super) fn check_initial_overlaps_soft(&self) -> Result<(), DemError> {
        let p = &self.particles;
        for i in 0..p.len() {
            let c = p.position(i);
            for (w, (def, g)) in self.walls.iter().zip(&self.geoms).enumerate() {
                if !def.wall.is_mesh() {
                    let s = g.min_signed_distance(c);
                    if s < 0.0 {
                        return Err(DemError::ParticleOutsideWall {
                            id: p.id[i],
                            wall: w,
                            signed_distance_m: s,
                        });
                    }
                }
            }
        }
        Ok(())
    }

    /// Particles were removed, inserted or reordered: `map[new] = old` (or NO_INDEX).
    pub(super) fn topology_changed(&mut self, map: Vec<u32>) {
        let composed = match self.pending_map.take() {
            None => map.clone(),
            Some(prev) => map
                .iter()
                .map(|&o| {
                    if o == NO_INDEX {
                        NO_INDEX
                    } else {
                        prev[o as usize]
                    }
                })
                .collect(),
        };
        // Wall history: regroup by the new indices.
        let n = self.particles.len();
        let old = std::mem::take(&mut self.wall_hist);
        let mut fresh: Vec<WallChunk> = vec![WallChunk::default(); n_chunks(n, PARTICLE_CHUNK)];
        for (c, ch) in fresh.iter_mut().enumerate() {
            ch.start.push(0);
            for k in chunk_range(c, PARTICLE_CHUNK, n) {
                // Wall history is indexed by the previous topology: one-step map.
                let o = map[k];
                if o != NO_INDEX {
                    let (oc, ol) = (o as usize / PARTICLE_CHUNK, o as usize % PARTICLE_CHUNK);
                    if let Some(och) = old.get(oc) {
                        if ol + 1 < och.start.len() {
                            let r = och.start[ol] as usize..och.start[ol + 1] as usize;
                            ch.entries.extend_from_slice(&och.entries[r]);
                        }
                    }
                }
                ch.start.push(ch.entries.len() as u32);
            }
        }
        self.wall_hist = fresh;
        self.remap_drag_impulse(&map);
        self.pending_map = Some(composed);
        self.list_valid = false;
        self.forces_valid = false;
        self.state_valid = false;
        self.resize_buffers();
        self.compute_reps();
    }

    /// Carries the drag impulses over a change of particle order:
    /// `map[new] = old` (or `NO_INDEX`, zero impulse).
    pub(super) fn remap_drag_impulse(&mut self, map: &[u32]) {
        let n = map.len();
        if !self.drag_imp_nonzero {
            for c in &mut self.drag_imp {
                c.resize(n, 0.0);
            }
            return;
        }
        for c in &mut self.drag_imp {
            let v: Vec<Real> = map
                .iter()
                .map(|&o| c.get(o as usize).copied().unwrap_or(0.0))
                .collect();
            *c = v;
        }
    }

    /// Prepares the drag impulse accumulators for an advance of `n` particles.
    pub(super) fn reset_drag_impulse(&mut self) {
        let n = self.particles.len();
        if self.drag_on || self.drag_imp_nonzero {
            for c in &mut self.drag_imp {
                c.clear();
            }
        }
        for c in &mut self.drag_imp {
            c.resize(n, 0.0);
        }
        self.drag_imp_nonzero = self.drag_on;
    }

    pub(super) fn rebuild(&mut self, map: Option<&[u32]>) {
        let t0 = Instant::now();
        // The build reads the position columns: bring them up to date.
        {
            let st = &self.st;
            for (k, col) in [
                &mut self.particles.x,
                &mut self.particles.y,
                &mut self.particles.z,
            ]
            .into_iter()
            .enumerate()
            {
                for (c, s) in col.as_mut_slice().iter_mut().zip(st) {
                    *c = s.p[k];
                }
            }
        }
        let p = &self.particles;
        let d_max = p
            .diameter
            .as_slice()
            .iter()
            .fold(0.0, |a: Real, &b| a.max(b));
        let inp = BuildInput {
            x: p.x.as_slice(),
            y: p.y.as_slice(),
            z: p.z.as_slice(),
            diameter: p.diameter.as_slice(),
            walls: &self.walls,
            geoms: &self.geoms,
            skin: self.params.skin_ratio * d_max,
        };
        self.list.build(&inp, map);
        self.list_valid = true;
        self.timings.neighbor_s += t0.elapsed().as_secs_f64();
    }
}
