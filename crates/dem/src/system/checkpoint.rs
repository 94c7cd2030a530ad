//! Checkpoint of the dynamic state of a [`DemSystem`] (a child module of
//! [`crate::system`], so it reads the private state directly).
//!
//! What is saved is everything a later [`DemSystem::advance`] reads that is
//! not rebuilt from the scene (materials, walls, parameters, inserter and
//! remover specifications): every particle column (ids and coupling slots
//! included) and the id counter; the packed kernel state and the cached
//! contact forces (`forces_valid`: the first half kick of the next advance
//! uses them); the Verlet list exactly as it stands (pairs in their order with
//! their contact history, the transposed index, wall candidates, the build
//! positions and skin, validity and the pending index map of a topology
//! change), so that the next advance reuses or rebuilds it exactly as the
//! uninterrupted run would; the wall-contact history in its order; the
//! implicit-drag impulse; `v_max_last` (collision-time estimate), the time,
//! the inserters' generators and balances, and the exchange totals.
//!
//! Scratch (per-advance kick and drag coefficients, force-evaluation
//! buffers, statistics, timings) is not saved: every advance overwrites it
//! before reading it.
//!
//! The destructuring below names every field of [`DemSystem`] on purpose: a
//! new field does not compile until it is either saved here or marked as
//! rebuilt/scratch.

use super::{DemSystem, PState, StepReport, WallChunk, WallContact};
use crate::contact::ContactHist;
use crate::error::DemError;
use crate::neighbor::{PairOut, NO_INDEX};
use crate::particles::Particles;
use ifprs_core::{ByteReader, ByteWriter, BytesError, Checkpoint, Column, Real};

const TAG: &[u8; 4] = b"DEM1";
const TAG_END: &[u8; 4] = b"DEM.";

fn fail(msg: impl Into<String>) -> DemError {
    DemError::Checkpoint(msg.into())
}

fn check(ok: bool, msg: impl FnOnce() -> String) -> Result<(), DemError> {
    if ok {
        Ok(())
    } else {
        Err(fail(msg()))
    }
}

fn put_hist(w: &mut ByteWriter, h: &ContactHist) {
    let ContactHist {
        xi,
        roll,
        damp,
        kn,
        twist,
    } = *h;
    w.vec3(&xi);
    w.vec3(&roll);
    w.f64(damp);
    w.f64(kn);
    w.f64(twist);
}

fn get_hist(r: &mut ByteReader<'_>) -> Result<ContactHist, BytesError> {
    Ok(ContactHist {
        xi: r.vec3("contact history xi")?,
        roll: r.vec3("contact history roll")?,
        damp: r.f64("contact history damp")?,
        kn: r.f64("contact history kn")?,
        twist: r.f64("contact history twist")?,
    })
}

const HIST_BYTES: usize = 9 * 8;

fn put_hists(w: &mut ByteWriter, v: &[ContactHist]) {
    w.usize(v.len());
    for h in v {
        put_hist(w, h);
    }
}

fn get_hists(r: &mut ByteReader<'_>) -> Result<Vec<ContactHist>, BytesError> {
    let n = r.len(HIST_BYTES, "contact histories")?;
    (0..n).map(|_| get_hist(r)).collect()
}

fn put_pstate(w: &mut ByteWriter, s: &PState) {
    let PState {
        p,
        r,
        v,
        me,
        w: om,
        m,
    } = *s;
    w.vec3(&p);
    w.f64(r);
    w.vec3(&v);
    w.f64(me);
    w.vec3(&om);
    w.f64(m);
}

fn get_pstate(r: &mut ByteReader<'_>) -> Result<PState, BytesError> {
    Ok(PState {
        p: r.vec3("packed position")?,
        r: r.f64("packed radius")?,
        v: r.vec3("packed velocity")?,
        me: r.f64("packed inertia")?,
        w: r.vec3("packed spin")?,
        m: r.f64("packed mass")?,
    })
}

fn put_real_cols(w: &mut ByteWriter, p: &Particles) {
    for c in real_columns(p) {
        w.f64s(c.as_slice());
    }
}

/// Every `Real` column of the particles, in the checkpoint order.
fn real_columns(p: &Particles) -> [&Column<Real>; 22] {
    [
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
        &p.force_x,
        &p.force_y,
        &p.force_z,
        &p.torque_x,
        &p.torque_y,
        &p.torque_z,
        &p.added_mass,
        &p.drag_coeff,
        &p.drag_u,
        &p.drag_v,
        &p.drag_w,
    ]
}

fn real_columns_mut(p: &mut Particles) -> [&mut Column<Real>; 22] {
    [
        &mut p.x,
        &mut p.y,
        &mut p.z,
        &mut p.u,
        &mut p.v,
        &mut p.w,
        &mut p.omega_x,
        &mut p.omega_y,
        &mut p.omega_z,
        &mut p.diameter,
        &mut p.density,
        &mut p.force_x,
        &mut p.force_y,
        &mut p.force_z,
        &mut p.torque_x,
        &mut p.torque_y,
        &mut p.torque_z,
        &mut p.added_mass,
        &mut p.drag_coeff,
        &mut p.drag_u,
        &mut p.drag_v,
        &mut p.drag_w,
    ]
}

fn save_particles(w: &mut ByteWriter, p: &Particles) {
    w.usize(p.len());
    w.u64s(p.id.as_slice());
    w.u32s(p.material.as_slice());
    put_real_cols(w, p);
    w.u64(p.next_id());
}

fn load_particles(r: &mut ByteReader<'_>) -> Result<Particles, DemError> {
    let n = r.len(8, "particle count")?;
    let mut p = Particles::new();
    let ids = r.u64s("particle ids")?;
    check(ids.len() == n, || {
        format!("{} particle ids for {n} particles", ids.len())
    })?;
    p.id = Column::from_vec(ids);
    let mat = r.u32s("particle materials")?;
    check(mat.len() == n, || {
        format!("{} particle materials for {n} particles", mat.len())
    })?;
    p.material = Column::from_vec(mat);
    for c in real_columns_mut(&mut p) {
        *c = Column::from_vec(r.f64s_exact(n, "particle column")?);
    }
    let next_id = r.u64("next particle id")?;
    p.set_next_id(next_id);
    Ok(p)
}

fn save_wall_chunks(w: &mut ByteWriter, chunks: &[WallChunk]) {
    w.usize(chunks.len());
    for ch in chunks {
        w.u32s(&ch.start);
        w.usize(ch.entries.len());
        for e in &ch.entries {
            let WallContact { wall, key, n, hist } = *e;
            w.u32(wall);
            w.u32(key);
            w.vec3(&n);
            put_hist(w, &hist);
        }
    }
}

fn load_wall_chunks(r: &mut ByteReader<'_>, n_walls: usize) -> Result<Vec<WallChunk>, DemError> {
    let nc = r.len(16, "wall history chunks")?;
    let mut out = Vec::with_capacity(nc);
    for _ in 0..nc {
        let start = r.u32s("wall history offsets")?;
        let ne = r.len(8 + 24 + HIST_BYTES, "wall contacts")?;
        let mut entries = Vec::with_capacity(ne);
        for _ in 0..ne {
            let wall = r.u32("wall contact wall")?;
            let key = r.u32("wall contact key")?;
            let n = r.vec3("wall contact normal")?;
            let hist = get_hist(r)?;
            check((wall as usize) < n_walls, || {
                format!("wall contact names wall {wall}, the scene has {n_walls}")
            })?;
            entries.push(WallContact { wall, key, n, hist });
        }
        check(
            start.first().is_none_or(|&s| s == 0)
                && start.windows(2).all(|p| p[0] <= p[1])
                && start.last().is_none_or(|&s| s as usize == entries.len()),
            || "wall history offsets are inconsistent".into(),
        )?;
        out.push(WallChunk { start, entries });
    }
    Ok(out)
}

fn check_indices(v: &[u32], bound: usize, what: &str) -> Result<(), DemError> {
    check(v.iter().all(|&i| (i as usize) < bound), || {
        format!("{what}: an index is out of range (bound {bound})")
    })
}

fn check_offsets(v: &[u32], len: usize, total: usize, what: &str) -> Result<(), DemError> {
    check(
        v.len() == len
            && v.first().is_none_or(|&s| s == 0)
            && v.windows(2).all(|p| p[0] <= p[1])
            && v.last().is_none_or(|&s| s as usize == total),
        || format!("{what}: offsets are inconsistent"),
    )
}

impl Checkpoint for DemSystem {
    type Error = DemError;

    fn save(&self, w: &mut ByteWriter) {
        let DemSystem {
            particles,
            // Rebuilt from the scene.
            materials: _,
            walls,
            geoms: _,
            params: _,
            table: _,
            list,
            list_valid,
            pending_map,
            fct,
            st,
            state_valid,
            // Recomputed at the start of every advance.
            kick: _,
            drag: _,
            drag_on,
            drag_imp,
            drag_imp_nonzero,
            forces_valid,
            wall_hist,
            // Scratch of the force evaluation.
            wall_next: _,
            stats: _,
            mesh_hits: _,
            lanes: _,
            reps,
            wall_materials: _,
            v_max_last,
            time,
            inserters,
            removers,
            dirty,
            ids_snapshot,
            // Timings only.
            timings: _,
            inserted_total,
            removed_total,
        } = self;
        w.tag(TAG);
        w.usize(walls.len());
        w.usize(inserters.len());
        w.usize(removers.len());
        save_particles(w, particles);
        w.f64(*time);
        w.f64(*v_max_last);
        w.bool(*list_valid);
        w.bool(*forces_valid);
        w.bool(*state_valid);
        w.bool(*dirty);
        w.bool(*drag_on);
        w.bool(*drag_imp_nonzero);
        w.bool(pending_map.is_some());
        if let Some(m) = pending_map {
            w.u32s(m);
        }
        w.usize(fct.len());
        for f in fct {
            for &x in f {
                w.f64(x);
            }
        }
        w.usize(st.len());
        for s in st {
            put_pstate(w, s);
        }
        for c in drag_imp {
            w.f64s(c);
        }
        save_wall_chunks(w, wall_hist);
        // The Verlet list as it stands.
        w.u32s(&list.pi);
        w.u32s(&list.pj);
        w.u32s(&list.row_start);
        put_hists(w, &list.hist);
        w.u32s(&list.t_start);
        w.u32s(&list.t_list);
        w.u32s(&list.wc_start);
        w.usize(list.wc.len());
        for &(a, b) in &list.wc {
            w.u32(a);
            w.u32(b);
        }
        for c in &list.x0 {
            w.f64s(c);
        }
        w.f64(list.skin);
        w.u64(list.builds);
        w.usizes(reps);
        w.u64s(ids_snapshot);
        w.usize(inserted_total.0);
        w.f64(inserted_total.1);
        w.usize(removed_total.0);
        w.f64(removed_total.1);
        for s in inserters {
            w.rng(&s.rng);
            w.f64(s.pending_d);
            w.f64(s.owed_kg);
            w.usize(s.inserted);
            w.f64(s.inserted_kg);
        }
        w.tag(TAG_END);
    }

    fn restore(&mut self, r: &mut ByteReader<'_>) -> Result<(), DemError> {
        r.expect_tag(TAG, "DEM state")?;
        let n_walls = r.usize("wall count")?;
        let n_ins = r.usize("inserter count")?;
        let n_rem = r.usize("remover count")?;
        check(
            n_walls == self.walls.len()
                && n_ins == self.inserters.len()
                && n_rem == self.removers.len(),
            || {
                format!(
                    "saved with {n_walls} walls, {n_ins} inserters, {n_rem} removers; the scene has {}, {}, {}",
                    self.walls.len(),
                    self.inserters.len(),
                    self.removers.len()
                )
            },
        )?;
        let particles = load_particles(r)?;
        let n = particles.len();
        check(
            particles
                .material
                .as_slice()
                .iter()
                .all(|&m| (m as usize) < self.materials.len()),
            || "a particle names a material the scene does not have".into(),
        )?;
        let time = r.f64("DEM time")?;
        let v_max_last = r.f64("v_max_last")?;
        let list_valid = r.bool("list_valid")?;
        let forces_valid = r.bool("forces_valid")?;
        let state_valid = r.bool("state_valid")?;
        let dirty = r.bool("dirty")?;
        let drag_on = r.bool("drag_on")?;
        let drag_imp_nonzero = r.bool("drag_imp_nonzero")?;
        let pending_map = if r.bool("pending map present")? {
            Some(r.u32s("pending map")?)
        } else {
            None
        };
        let nf = r.len(48, "cached forces")?;
        let mut fct = Vec::with_capacity(nf);
        for _ in 0..nf {
            let mut a = [0.0; 6];
            for x in &mut a {
                *x = r.f64("cached force")?;
            }
            fct.push(a);
        }
        let ns = r.len(14 * 8, "packed state")?;
        let st = (0..ns)
            .map(|_| get_pstate(r))
            .collect::<Result<Vec<_>, _>>()?;
        let drag_imp = [
            r.f64s("drag impulse x")?,
            r.f64s("drag impulse y")?,
            r.f64s("drag impulse z")?,
        ];
        let wall_hist = load_wall_chunks(r, n_walls)?;
        let pi = r.u32s("pair list i")?;
        let pj = r.u32s("pair list j")?;
        let row_start = r.u32s("pair list rows")?;
        let hist = get_hists(r)?;
        let t_start = r.u32s("pair list transposed offsets")?;
        let t_list = r.u32s("pair list transposed index")?;
        let wc_start = r.u32s("wall candidate offsets")?;
        let nwc = r.len(8, "wall candidates")?;
        let mut wc = Vec::with_capacity(nwc);
        for _ in 0..nwc {
            wc.push((r.u32("wall candidate")?, r.u32("wall candidate feature")?));
        }
        let x0 = [
            r.f64s("list build x")?,
            r.f64s("list build y")?,
            r.f64s("list build z")?,
        ];
        let skin = r.f64("list skin")?;
        let builds = r.u64("list builds")?;
        let reps = r.usizes("collision-time representatives")?;
        let ids_snapshot = r.u64s("id snapshot")?;
        let inserted_total = (r.usize("inserted count")?, r.f64("inserted mass")?);
        let removed_total = (r.usize("removed count")?, r.f64("removed mass")?);
        let mut ins = Vec::with_capacity(n_ins);
        for _ in 0..n_ins {
            ins.push((
                r.rng("inserter generator")?,
                r.f64("inserter pending diameter")?,
                r.f64("inserter owed mass")?,
                r.usize("inserter count")?,
                r.f64("inserter mass")?,
            ));
        }
        r.expect_tag(TAG_END, "end of DEM state")?;

        // Consistency, so that a damaged stream cannot make a later advance index out of range.
        let n_list = x0[0].len();
        let np = pi.len();
        check(x0[1].len() == n_list && x0[2].len() == n_list, || {
            "list build positions differ in length".into()
        })?;
        check(
            pj.len() == np && hist.len() == np && t_list.len() == np,
            || "pair list arrays differ in length".into(),
        )?;
        check_offsets(&row_start, n_list + 1, np, "pair list rows")?;
        check_offsets(&t_start, n_list + 1, np, "pair list transposed offsets")?;
        check_offsets(&wc_start, n_list + 1, wc.len(), "wall candidates")?;
        check_indices(&pi, n_list, "pair list i")?;
        check_indices(&pj, n_list, "pair list j")?;
        check_indices(&t_list, np, "pair list transposed index")?;
        check(wc.iter().all(|&(wl, _)| (wl as usize) < n_walls), || {
            "a wall candidate names a wall the scene does not have".into()
        })?;
        check(fct.len() == n && st.len() == n, || {
            format!(
                "{} cached forces and {} packed states for {n} particles",
                fct.len(),
                st.len()
            )
        })?;
        check(
            drag_imp.iter().all(|c| c.len() == drag_imp[0].len()),
            || "drag impulse components differ in length".into(),
        )?;
        if let Some(m) = &pending_map {
            check(
                m.len() == n && m.iter().all(|&o| o == NO_INDEX || (o as usize) < n_list),
                || "pending index map is inconsistent".into(),
            )?;
        } else if list_valid {
            check(n_list == n, || {
                format!("a valid pair list of {n_list} particles for {n} particles")
            })?;
        }
        if !dirty {
            check(
                wall_hist.len() == crate::par::n_chunks(n, crate::par::PARTICLE_CHUNK),
                || "wall history chunks do not match the particle count".into(),
            )?;
        }

        // Commit.
        self.particles = particles;
        self.time = time;
        self.v_max_last = v_max_last;
        self.list_valid = list_valid;
        self.forces_valid = forces_valid;
        self.state_valid = state_valid;
        self.dirty = dirty;
        self.drag_on = drag_on;
        self.drag_imp_nonzero = drag_imp_nonzero;
        self.pending_map = pending_map;
        self.fct = fct;
        self.st = st;
        self.drag_imp = drag_imp;
        self.wall_hist = wall_hist;
        let list = &mut self.list;
        list.pi = pi;
        list.pj = pj;
        list.row_start = row_start;
        list.hist = hist;
        list.t_start = t_start;
        list.t_list = t_list;
        list.wc_start = wc_start;
        list.wc = wc;
        list.x0 = x0;
        list.skin = skin;
        list.builds = builds;
        // Written by every force evaluation before they are read; sized for the list.
        list.out = vec![PairOut::default(); np];
        list.active = vec![0; np];
        self.reps = reps;
        self.ids_snapshot = ids_snapshot;
        self.inserted_total = inserted_total;
        self.removed_total = removed_total;
        for (s, (rng, pending_d, owed_kg, inserted, inserted_kg)) in
            self.inserters.iter_mut().zip(ins)
        {
            s.rng = rng;
            s.pending_d = pending_d;
            s.owed_kg = owed_kg;
            s.inserted = inserted;
            s.inserted_kg = inserted_kg;
        }
        // Per-particle scratch sized for the restored particles (wall_next,
        // stats, mesh hits); the wall history itself is already restored.
        let kept = std::mem::take(&mut self.wall_hist);
        self.resize_buffers();
        self.wall_hist = kept;
        Ok(())
    }
}

/// The report of an advance (the engine keeps the last one in its checkpoints).
impl Checkpoint for StepReport {
    type Error = DemError;

    fn save(&self, w: &mut ByteWriter) {
        save_step_report(w, self);
    }

    fn restore(&mut self, r: &mut ByteReader<'_>) -> Result<(), DemError> {
        *self = load_step_report(r)?;
        Ok(())
    }
}

fn save_step_report(w: &mut ByteWriter, rep: &StepReport) {
    let StepReport {
        substeps,
        dt_sub,
        collision_time,
        dt_max,
        n_contacts,
        n_particle_contacts,
        n_wall_contacts,
        n_new_contacts,
        max_overlap_ratio,
        kinetic_energy,
        n_particles,
        neighbor_rebuilds,
        inserted,
        inserted_mass_kg,
        removed,
        removed_mass_kg,
        time,
        wall_forces,
    } = rep;
    w.u32(*substeps);
    w.f64(*dt_sub);
    w.f64(*collision_time);
    w.f64(*dt_max);
    w.usize(*n_contacts);
    w.usize(*n_particle_contacts);
    w.usize(*n_wall_contacts);
    w.usize(*n_new_contacts);
    w.f64(*max_overlap_ratio);
    w.f64(*kinetic_energy);
    w.usize(*n_particles);
    w.u32(*neighbor_rebuilds);
    w.usize(*inserted);
    w.f64(*inserted_mass_kg);
    w.usize(*removed);
    w.f64(*removed_mass_kg);
    w.f64(*time);
    w.vec3s(wall_forces);
}

fn load_step_report(r: &mut ByteReader<'_>) -> Result<StepReport, DemError> {
    Ok(StepReport {
        substeps: r.u32("report substeps")?,
        dt_sub: r.f64("report dt_sub")?,
        collision_time: r.f64("report collision_time")?,
        dt_max: r.f64("report dt_max")?,
        n_contacts: r.usize("report n_contacts")?,
        n_particle_contacts: r.usize("report n_particle_contacts")?,
        n_wall_contacts: r.usize("report n_wall_contacts")?,
        n_new_contacts: r.usize("report n_new_contacts")?,
        max_overlap_ratio: r.f64("report max_overlap_ratio")?,
        kinetic_energy: r.f64("report kinetic_energy")?,
        n_particles: r.usize("report n_particles")?,
        neighbor_rebuilds: r.u32("report neighbor_rebuilds")?,
        inserted: r.usize("report inserted")?,
        inserted_mass_kg: r.f64("report inserted_mass_kg")?,
        removed: r.usize("report removed")?,
        removed_mass_kg: r.f64("report removed_mass_kg")?,
        time: r.f64("report time")?,
        wall_forces: r.vec3s("report wall_forces")?,
    })
}
