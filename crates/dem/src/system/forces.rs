//! Contact forces of one sub-step: particle pairs in owner blocks and wall
//! contacts, in a fixed order whatever the thread count.

use super::*;

impl DemSystem {
    pub(super) fn kernel_cfg(&self, dt: Real, dt_hist: Real) -> KernelCfg {
        KernelCfg {
            dt,
            dt_hist,
            kt_ratio: self.params.tangential_stiffness_ratio,
            tangential_damping: self.params.tangential_damping,
            rolling_damping_ratio: self.params.rolling_damping_ratio,
            twisting: self.params.twisting_friction,
            v_ref: self.params.impact_velocity_ref_m_s,
            wet: self.params.wet_restitution,
        }
    }

    /// Contact forces at the current state into `fc`/`tc`, for kicks of a
    /// sub-step `dt`; `increments` false evaluates them again at a state whose
    /// history increments were already made (start of an advance). Returns
    /// (pair contacts, wall contacts, new contacts, max overlap ratio).
    pub(super) fn compute_forces(
        &mut self,
        dt: Real,
        window: Real,
        increments: bool,
    ) -> (usize, usize, usize, Real) {
        let dt_hist = if increments { dt } else { 0.0 };
        match self.params.contact_model {
            ContactModel::LinearSpringDashpot => {
                self.compute_forces_impl::<false>(dt, dt_hist, window)
            }
            _ => self.compute_forces_impl::<true>(dt, dt_hist, window),
        }
    }

    /// [`DemSystem::compute_forces`] for one contact model (`HERTZ`), so the
    /// kernel is compiled without the other model's branches.
    pub(super) fn compute_forces_impl<const HERTZ: bool>(
        &mut self,
        dt: Real,
        dt_hist: Real,
        window: Real,
    ) -> (usize, usize, usize, Real) {
        let ctx = ForceCtx {
            cfg: self.kernel_cfg(dt, dt_hist),
            table: &self.table,
            nmat: self.materials.len(),
            window,
        };
        let pst = &self.st;
        let mat = self.particles.material.as_slice();
        let n = self.particles.len();
        let t0 = Instant::now();
        let blk = pair_block(n);
        if self.lanes.len() < n_chunks(n, blk) {
            self.lanes.resize_with(n_chunks(n, blk), Lanes::new);
        }
        let (pair_contacts, new_contacts, max_ratio) = pair_pass::<HERTZ>(
            &ctx,
            pst,
            mat,
            &mut self.list,
            &mut self.fct,
            &mut self.lanes,
            true,
        );
        let t1 = Instant::now();
        self.timings.pair_forces_s += (t1 - t0).as_secs_f64();
        wall_pass::<HERTZ>(
            &ctx,
            pst,
            mat,
            blk,
            &self.list,
            &self.walls,
            &self.geoms,
            &self.wall_hist,
            self.params.wet_restitution.as_ref(),
            &mut self.fct,
            &mut self.wall_next,
            &mut self.stats,
            &mut self.mesh_hits,
        );
        std::mem::swap(&mut self.wall_hist, &mut self.wall_next);
        self.timings.wall_gather_s += t1.elapsed().as_secs_f64();
        let (mut wc, mut nc2, mut mr2) = (0usize, 0usize, 0.0 as Real);
        for s in &self.stats {
            wc += s.wall_contacts;
            nc2 += s.new_contacts;
            mr2 = mr2.max(s.max_ratio);
        }
        (pair_contacts, wc, new_contacts + nc2, max_ratio.max(mr2))
    }

    pub(super) fn wall_force_sum(&self) -> Vec<Vec3> {
        let mut out = vec![Vec3::zeros(); self.walls.len()];
        for s in &self.stats {
            for (o, f) in out.iter_mut().zip(&s.wall_forces) {
                *o += f;
            }
        }
        out
    }
}

/// The pair forces of one evaluation into `fct_v` (first sides, and second
/// sides inside the owner block) and `list.out` (second sides leaving it);
/// `lanes_allowed` false keeps every pair on the scalar kernel (a test compares both).
/// Returns (touching pairs, new contacts, max overlap ratio).
#[inline(never)]
fn pair_pass<const HERTZ: bool>(
    ctx: &ForceCtx<'_>,
    pst: &[PState],
    mat: &[u32],
    list: &mut PairList,
    fct_v: &mut [Acc6],
    lanes: &mut [Lanes],
    lanes_allowed: bool,
) -> (usize, usize, Real) {
    let n = mat.len();
    // Pair forces, owned by blocks of particles (see `pair_block`): block b
    // computes the rows of its particles, adds both sides of pairs inside
    // the block directly and the first side of pairs leaving the block; the
    // second side of those goes to `out` and is gathered below. The blocks
    // depend on N only, so the sums are the same for any thread count.
    let blk = pair_block(n);
    let nb = n_chunks(n, blk);
    let wide = ifprs_core::cpu::wide_simd();
    let fct = SharedMut::new(fct_v);
    let hist = SharedMut::new(&mut list.hist);
    let out = SharedMut::new(&mut list.out);
    let active = SharedMut::new(&mut list.active);
    let lane_sets = SharedMut::new(lanes);
    let shared = PairShared {
        ctx,
        pst,
        mat,
        pi: &list.pi,
        pj: &list.pj,
        rs: &list.row_start,
        blk,
        n,
        fct,
        hist,
        out,
        active,
        lanes: lanes_allowed && HERTZ && !ctx.cfg.twisting && wide && cfg!(target_arch = "x86_64"),
        lane_sets,
    };
    (0..nb)
        .into_par_iter()
        .map(|bk| {
            // SAFETY: block bk owns its particles' accumulators and its rows' pairs; AVX2
            // only where detected.
            unsafe {
                if wide {
                    pair_block_forces_avx2::<HERTZ>(&shared, bk)
                } else {
                    pair_block_forces::<HERTZ>(&shared, bk)
                }
            }
        })
        .reduce(|| (0, 0, 0.0), |x, y| (x.0 + y.0, x.1 + y.1, x.2.max(y.2)))
}

/// What every block of [`pair_pass`] shares.
struct PairShared<'a, 'c> {
    ctx: &'a ForceCtx<'c>,
    pst: &'a [PState],
    mat: &'a [u32],
    pi: &'a [u32],
    pj: &'a [u32],
    rs: &'a [u32],
    blk: usize,
    n: usize,
    fct: SharedMut<'a, Acc6>,
    hist: SharedMut<'a, ContactHist>,
    out: SharedMut<'a, PairOut>,
    active: SharedMut<'a, u8>,
    /// The common Hertz case through [`Lanes`] (AVX2 detected, Hertz, no twisting).
    lanes: bool,
    /// One lane batch per block.
    lane_sets: SharedMut<'a, Lanes>,
}

/// Block `bk` of [`pair_pass`]: its rows' pairs screened and evaluated.
///
/// # Safety
/// Block `bk` owns its particles' accumulators and its rows' pairs (no other task
/// touches them meanwhile).
#[inline(always)]
unsafe fn pair_block_forces<const HERTZ: bool>(
    sh: &PairShared<'_, '_>,
    bk: usize,
) -> (usize, usize, Real) {
    let PairShared {
        ctx,
        pst,
        mat,
        pi,
        pj,
        rs,
        blk,
        n,
        fct,
        hist,
        out,
        active,
        lane_sets,
        ..
    } = *sh;
    let window = ctx.window;
    let parts = chunk_range(bk, blk, n);
    let (i_end, prange) = (parts.end, rs[parts.start] as usize..rs[parts.end] as usize);
    // SAFETY: block bk owns its particles' accumulators and its rows' pairs.
    let (fb, hb) = unsafe { (fct.slice_mut(parts.clone()), hist.slice_mut(prange.clone())) };
    fb.fill([0.0; 6]);
    let (mut k, mut nc, mut mr) = (0usize, 0usize, 0.0 as Real);
    // A pair's result into the block's sums, in pair order.
    let mut apply = |p: usize, i: usize, j: usize, e: PairEval| {
        let fi = &mut fb[i - parts.start];
        fi[0] += e.f.x;
        fi[1] += e.f.y;
        fi[2] += e.f.z;
        fi[3] += e.ti.x;
        fi[4] += e.ti.y;
        fi[5] += e.ti.z;
        // Second body: inside the block directly, otherwise
        // via `out`, gathered by its own block below.
        if j < i_end {
            let fj = &mut fb[j - parts.start];
            fj[0] -= e.f.x;
            fj[1] -= e.f.y;
            fj[2] -= e.f.z;
            fj[3] += e.tj.x;
            fj[4] += e.tj.y;
            fj[5] += e.tj.z;
        } else {
            unsafe {
                out.write(p, PairOut { f: -e.f, t: e.tj });
                active.write(p, 1);
            }
        }
        k += e.touching as usize;
        nc += e.new_contact as usize;
        if e.delta > mr * e.d_min {
            mr = e.delta / e.d_min;
        }
    };
    // The common Hertz case in batches of lanes (`lanes`), the rest by the scalar kernel.
    let batched = sh.lanes;
    let mut p0 = prange.start;
    if batched {
        assert!(bk < lane_sets.len(), "one lane batch per block");
        // SAFETY: block bk owns lane batch bk (in bounds: checked above).
        let lanes = unsafe { lane_sets.get_mut(bk) };
        // The pairs with an active contact go through the lanes, up to LANE_BATCH at a
        // time (the lanes repeat the screen's test); a pair without one is either out
        // of reach (the screen's test, no history to clear) or starts a contact: the
        // scalar kernel's case. Then the stretch's pairs within reach are applied in
        // pair order.
        // the stretch's pairs within reach, in pair order, and whether each is a lane's
        let (mut near, mut in_lane) = ([0u32; SCREEN_BLOCK], [false; SCREEN_BLOCK]);
        // one material: every pair has the table's one entry
        let uniform = (ctx.nmat == 1).then(|| &ctx.table[0]);
        let (mut ii, mut jj) = ([0u32; LANE_BATCH], [0u32; LANE_BATCH]);
        while p0 < prange.end {
            let (mut p1, mut nl, mut cnt) = (p0, 0, 0);
            while p1 < prange.end && nl < LANE_BATCH && p1 - p0 < SCREEN_BLOCK {
                unsafe { active.write(p1, 0) };
                let h = &hb[p1 - prange.start];
                let (i, j) = (pi[p1] as usize, pj[p1] as usize);
                let act = h.is_active();
                let keep = if act {
                    lanes.load_contact(nl, h);
                    if uniform.is_none() {
                        lanes.load_properties(
                            nl,
                            &ctx.table[mat[i] as usize * ctx.nmat + mat[j] as usize],
                        );
                    }
                    (ii[nl], jj[nl]) = (i as u32, j as u32);
                    nl += 1;
                    true
                } else {
                    within_reach(&pst[i], &pst[j], window)
                };
                // cnt <= p1 - p0 < SCREEN_BLOCK: the mask only spares the bounds check
                (
                    near[cnt & (SCREEN_BLOCK - 1)],
                    in_lane[cnt & (SCREEN_BLOCK - 1)],
                ) = (p1 as u32, act);
                cnt += keep as usize;
                p1 += 1;
            }
            // SAFETY: `lanes` is set only where AVX2 was detected.
            #[cfg(target_arch = "x86_64")]
            unsafe {
                lanes.gather_bodies_avx2(nl, pst, &ii, &jj);
                lanes.eval_avx2(nl, window, &ctx.cfg, uniform)
            };
            let mut l = 0;
            for (&p, &lane) in near[..cnt].iter().zip(&in_lane[..cnt]) {
                let p = p as usize;
                let (i, j) = (pi[p] as usize, pj[p] as usize);
                let h = &mut hb[p - prange.start];
                let state = if lane {
                    l += 1;
                    lanes.state[l - 1]
                } else {
                    LANE_SLOW
                };
                match state {
                    LANE_OK => {
                        h.xi = lanes.xi_of(l - 1);
                        apply(p, i, j, lanes.result(l - 1));
                    }
                    LANE_APART => *h = ContactHist::INACTIVE,
                    _ => {
                        if let Some(e) = eval_pair::<HERTZ>(i, j, pst, mat, ctx, h) {
                            apply(p, i, j, e);
                        }
                    }
                }
            }
            p0 = p1;
        }
        return (k, nc, mr);
    }
    let mut near = [0u32; SCREEN_BLOCK];
    while p0 < prange.end {
        let p1 = (p0 + SCREEN_BLOCK).min(prange.end);
        for p in p0..p1 {
            unsafe { active.write(p, 0) };
        }
        let cnt = screen_block(
            p0,
            pi,
            pj,
            pst,
            window,
            &mut hb[p0 - prange.start..p1 - prange.start],
            &mut near,
        );
        for &p in &near[..cnt] {
            let p = p as usize;
            let (i, j) = (pi[p] as usize, pj[p] as usize);
            if let Some(e) = eval_pair::<HERTZ>(i, j, pst, mat, ctx, &mut hb[p - prange.start]) {
                apply(p, i, j, e);
            }
        }
        p0 = p1;
    }
    (k, nc, mr)
}

/// [`pair_block_forces`] compiled for AVX2 (picked at run time; the same IEEE operations in the
/// same order, so the same bits).
///
/// # Safety
/// As [`pair_block_forces`]; the CPU has AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn pair_block_forces_avx2<const HERTZ: bool>(
    sh: &PairShared<'_, '_>,
    bk: usize,
) -> (usize, usize, Real) {
    pair_block_forces::<HERTZ>(sh, bk)
}

#[cfg(not(target_arch = "x86_64"))]
unsafe fn pair_block_forces_avx2<const HERTZ: bool>(
    sh: &PairShared<'_, '_>,
    bk: usize,
) -> (usize, usize, Real) {
    pair_block_forces::<HERTZ>(sh, bk)
}

/// Per particle: the second sides of pairs from earlier blocks (in pair
/// order), then the wall contacts, into `fct_v`; the wall history of this
/// evaluation into `wall_next`, the per-chunk sums into `stats`.
#[inline(never)]
#[allow(clippy::too_many_arguments)]
fn wall_pass<const HERTZ: bool>(
    ctx: &ForceCtx<'_>,
    pst: &[PState],
    mat: &[u32],
    blk: usize,
    list: &PairList,
    walls: &[WallDef],
    geoms: &[Geom],
    old: &[WallChunk],
    wet: Option<&WetRestitution>,
    fct_v: &mut [Acc6],
    wall_next: &mut Vec<WallChunk>,
    stats: &mut [ChunkStats],
    mesh_hits: &mut [Vec<MeshHit>],
) {
    let n = mat.len();

    // Per particle: gather pair forces (parallel path), add wall contacts.
    let fct = SharedMut::new(fct_v);
    let ctxr = ctx;
    wall_next.resize_with(old.len(), WallChunk::default);
    wall_next
        .par_iter_mut()
        .zip(stats.par_iter_mut())
        .zip(mesh_hits.par_iter_mut())
        .enumerate()
        .for_each(|(c, ((next, st), hits))| {
            next.start.clear();
            next.entries.clear();
            next.start.push(0);
            st.wall_forces.iter_mut().for_each(|f| *f = Vec3::zeros());
            st.wall_contacts = 0;
            st.new_contacts = 0;
            st.max_ratio = 0.0;
            let och = &old[c];
            let range = chunk_range(c, PARTICLE_CHUNK, n);
            // First particle of k's pair block, advanced without a division per particle.
            let mut first = (range.start / blk) * blk;
            for (local, k) in range.enumerate() {
                while k >= first + blk {
                    first += blk;
                }
                let tl = &list.t_list[list.t_start[k] as usize..list.t_start[k + 1] as usize];
                let cands = &list.wc[list.wc_start[k] as usize..list.wc_start[k + 1] as usize];
                // Pairs from earlier blocks come first in the transposed list: a
                // particle without them and without wall candidates keeps its own
                // block's sums as they are (most particles of one block).
                if cands.is_empty()
                    && tl
                        .first()
                        .is_none_or(|&p| list.pi[p as usize] as usize >= first)
                {
                    next.start.push(next.entries.len() as u32);
                    continue;
                }
                // SAFETY: particle k belongs to chunk c only.
                // Own block's pair sums, then the pairs from earlier blocks
                // (in pair order), then the walls.
                let a = unsafe { fct.read(k) };
                let (mut f, mut t) = (Vec3::new(a[0], a[1], a[2]), Vec3::new(a[3], a[4], a[5]));
                for &p in tl {
                    let p = p as usize;
                    // Pairs from earlier blocks come first in the list.
                    if (list.pi[p] as usize) >= first {
                        break;
                    }
                    if list.active[p] != 0 {
                        let o = &list.out[p];
                        f += o.f;
                        t += o.t;
                    }
                }
                if !cands.is_empty() {
                    let olds =
                        &och.entries[och.start[local] as usize..och.start[local + 1] as usize];
                    let b = WallBody::new(&pst[k], mat[k], wet);
                    let reach = b.r + ctxr.window;
                    let mut used: u64 = 0;
                    let mut q = 0usize;
                    while q < cands.len() {
                        let w = cands[q].0 as usize;
                        let def = &walls[w];
                        let pp = &ctxr.table[b.mat * ctxr.nmat + def.material as usize];
                        let mut apply = |out: &ContactOutput, nrm: Vec3, dist: Real| {
                            let lever = dist.max(0.0);
                            if b.r - dist > 0.0 {
                                st.wall_contacts += 1;
                                st.max_ratio = st.max_ratio.max((b.r - dist) / b.d);
                            }
                            st.new_contacts += out.new_contact as usize;
                            f += out.f;
                            t += lever * nrm.cross(&out.f_t) + out.m_roll;
                            st.wall_forces[w] -= out.f;
                        };
                        match &def.wall {
                            Wall::Mesh(mesh) => {
                                hits.clear();
                                while q < cands.len() && cands[q].0 as usize == w {
                                    let tri = cands[q].1;
                                    if let Some((dv, dist)) = mesh.hit_candidate(tri, b.pos, reach)
                                    {
                                        let nrm = if dist > 0.0 {
                                            dv / dist
                                        } else {
                                            -mesh.face_normal(tri)
                                        };
                                        hits.push(MeshHit { tri, n: nrm, dist });
                                    }
                                    q += 1;
                                }
                                if hits.is_empty() {
                                    continue;
                                }
                                hits.sort_unstable_by(|a, c| {
                                    a.dist.total_cmp(&c.dist).then(a.tri.cmp(&c.tri))
                                });
                                let cosm = mesh.cos_merge();
                                let mut acc_n: [Vec3; 16] = [Vec3::zeros(); 16];
                                let mut na = 0usize;
                                for hit in hits.iter() {
                                    if acc_n[..na].iter().any(|a| a.dot(&hit.n) >= cosm) {
                                        continue;
                                    }
                                    if na < acc_n.len() {
                                        acc_n[na] = hit.n;
                                        na += 1;
                                    }
                                    // History of the unused old contact of this mesh with the closest normal.
                                    let mut best: Option<(usize, Real)> = None;
                                    for (oi, o) in olds.iter().enumerate() {
                                        let free = oi >= 64 || used & (1u64 << oi) == 0;
                                        if free && o.wall as usize == w && o.key == MESH_KEY {
                                            let cs = o.n.dot(&hit.n);
                                            if cs >= cosm && best.is_none_or(|bb| cs > bb.1) {
                                                best = Some((oi, cs));
                                            }
                                        }
                                    }
                                    let mut h = match best {
                                        Some((oi, _)) => {
                                            if oi < 64 {
                                                used |= 1u64 << oi;
                                            }
                                            olds[oi].hist
                                        }
                                        None => ContactHist::INACTIVE,
                                    };
                                    if let Some(out) =
                                        b.contact::<HERTZ>(hit.n, hit.dist, pp, &ctxr.cfg, &mut h)
                                    {
                                        apply(&out, hit.n, hit.dist);
                                        next.entries.push(WallContact {
                                            wall: w as u32,
                                            key: MESH_KEY,
                                            n: hit.n,
                                            hist: h,
                                        });
                                    }
                                }
                            }
                            _ => {
                                debug_assert_eq!(cands[q].1, WHOLE_WALL);
                                geoms[w].hits(b.pos, reach, |hit| {
                                    let mut h = olds
                                        .iter()
                                        .find(|o| o.wall as usize == w && o.key == hit.key)
                                        .map(|o| o.hist)
                                        .unwrap_or(ContactHist::INACTIVE);
                                    if let Some(out) =
                                        b.contact::<HERTZ>(hit.n, hit.dist, pp, &ctxr.cfg, &mut h)
                                    {
                                        apply(&out, hit.n, hit.dist);
                                        next.entries.push(WallContact {
                                            wall: w as u32,
                                            key: hit.key,
                                            n: hit.n,
                                            hist: h,
                                        });
                                    }
                                });
                                q += 1;
                            }
                        }
                    }
                }
                next.start.push(next.entries.len() as u32);
                // SAFETY: particle k belongs to chunk c only.
                unsafe { fct.write(k, [f.x, f.y, f.z, t.x, t.y, t.z]) };
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The whole pair pass with its lanes and without: the same accumulators, contact
    /// histories, second sides leaving their block and counts, bit for bit (a bed of
    /// 3000 spheres falling onto its floor: new, lasting and ending contacts, four owner
    /// blocks and the pairs across them).
    #[test]
    fn the_pair_pass_gives_the_same_bits_with_and_without_its_lanes() {
        if !ifprs_core::cpu::wide_simd() {
            eprintln!("no AVX2 on this CPU: the lanes are not used, nothing to compare");
            return;
        }
        let mut sys = crate::scenes::bed(3000, 11, 0.1).unwrap();
        for _ in 0..15 {
            sys.advance(0.02).unwrap();
        }
        if !sys.state_valid {
            sys.pack_state();
        }
        let n = sys.particles.len();
        let (dt, window) = (5e-5, 2e-4);
        let ctx = ForceCtx {
            cfg: sys.kernel_cfg(dt, dt),
            table: &sys.table,
            nmat: sys.materials.len(),
            window,
        };
        let hist0 = sys.list.hist.clone();
        let mut lanes: Vec<Lanes> = (0..n_chunks(n, pair_block(n)))
            .map(|_| Lanes::new())
            .collect();
        let mat = sys.particles.material.as_slice();
        let mut run = |on: bool| {
            let list = &mut sys.list;
            list.hist.copy_from_slice(&hist0);
            list.out.iter_mut().for_each(|o| *o = PairOut::default());
            list.active.iter_mut().for_each(|a| *a = 0);
            let mut fct = vec![[0.0; 6]; n];
            let r = pair_pass::<true>(&ctx, &sys.st, mat, list, &mut fct, &mut lanes, on);
            let bits = |v: &[Real]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            let f: Vec<u64> = fct.iter().flat_map(|a| bits(a)).collect();
            let h: Vec<u64> = list
                .hist
                .iter()
                .flat_map(|h| bits(&[h.xi.x, h.xi.y, h.xi.z, h.damp]))
                .collect();
            let o: Vec<u64> = list
                .out
                .iter()
                .zip(&list.active)
                .filter(|(_, &a)| a != 0)
                .flat_map(|(o, _)| bits(&[o.f.x, o.f.y, o.f.z, o.t.x, o.t.y, o.t.z]))
                .collect();
            ((r.0, r.1, r.2.to_bits()), f, h, o, list.active.clone())
        };
        let (with, without) = (run(true), run(false));
        assert!(with.0 .0 > 1000, "touching pairs: {}", with.0 .0);
        assert!(with.4.iter().any(|&a| a != 0), "no pair leaves its block");
        assert_eq!(with.0, without.0, "counts and the largest overlap ratio");
        assert!(with.1 == without.1, "contact forces and torques");
        assert!(with.2 == without.2, "contact histories");
        assert!(
            with.3 == without.3 && with.4 == without.4,
            "second sides leaving their block"
        );
    }
}
