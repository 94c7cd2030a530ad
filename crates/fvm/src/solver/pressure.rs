//! The pressure-Poisson problem of a step: conductances, right-hand side,
//! correction and the continuity residual.

use super::*;

impl FluidSolver {
    /// Fine-level conductances T_f = A S alpha c / d and Dirichlet terms.
    pub(super) fn poisson_coefficients(&mut self) {
        let map = self.mg.fine_map();
        let (t, tdir) = self.mg.fine_coefficients_mut();
        write_conductances(&self.grid, &self.sp, &self.comps, self.per, self.params.boundaries, map, false, t, tdir);
    }

    /// `div[q]` = theta V dalpha/dt + sum_f A S alpha u* and `src[q]` = theta V dalpha/dt
    /// [m^3/s] of the cells `(lo + q, j, k)` of one row (every cell of the range; the
    /// caller uses the fluid ones). Contiguous row slices, so it vectorises; each
    /// value is computed with the same operations in the same order as cell by cell.
    #[inline(always)]
    pub(super) fn divergence_row(
        &self,
        j: usize,
        k: usize,
        lo: usize,
        hi: usize,
        dt_alpha: Real,
        div: &mut [Real],
        src: &mut [Real],
    ) {
        let grid = &self.grid;
        let n = hi - lo;
        let (wx, wy, wz) = (&grid.widths(0)[lo..hi], grid.widths(1)[j], grid.widths(2)[k]);
        let f0 = grid.index(lo, j, k);
        let (alpha, alpha0) = (&self.alpha_c.as_slice()[f0..f0 + n], &self.alpha_prev.as_slice()[f0..f0 + n]);
        let c0 = self.lay_c.at(lo, j, k);
        let th = &self.th[c0..c0 + n];
        let (div, src) = (&mut div[..n], &mut src[..n]);
        for q in 0..n {
            let v = th[q] * (wx[q] * wy * wz) * (alpha[q] - alpha0[q]) / dt_alpha;
            src[q] = v;
            div[q] = v;
        }
        for (a, comp) in self.comps.iter().enumerate() {
            if !comp.solved {
                continue;
            }
            let p0 = comp.lay.at(lo, j, k);
            let p1 = p0 + comp.lay.s[a];
            let (ap0, af0, u0) = (&comp.ap[p0..p0 + n], &comp.af[p0..p0 + n], &comp.us[p0..p0 + n]);
            let (ap1, af1, u1) = (&comp.ap[p1..p1 + n], &comp.af[p1..p1 + n], &comp.us[p1..p1 + n]);
            // s = widths((a + 1) % 3) * widths((a + 2) % 3), in that order
            match a {
                0 => {
                    let s = wy * wz;
                    for q in 0..n {
                        div[q] += s * (ap1[q] * af1[q] * u1[q] - ap0[q] * af0[q] * u0[q]);
                    }
                }
                1 => {
                    for q in 0..n {
                        let s = wz * wx[q];
                        div[q] += s * (ap1[q] * af1[q] * u1[q] - ap0[q] * af0[q] * u0[q]);
                    }
                }
                _ => {
                    for q in 0..n {
                        let s = wx[q] * wy;
                        div[q] += s * (ap1[q] * af1[q] * u1[q] - ap0[q] * af0[q] * u0[q]);
                    }
                }
            }
        }
    }

    /// [`Self::divergence_row`] over the fluid rows of slab `k` in chunks of at most
    /// `ROW_CHUNK` cells: `f(j, i0, i1, div, src)` per chunk `i0..i1` of row `j`.
    #[inline(always)]
    fn divergence_chunks<F: FnMut(usize, usize, usize, &[Real], &[Real])>(&self, k: usize, dt_alpha: Real, mut f: F) {
        let cs = &self.cell_spans;
        let (mut div, mut src) = ([0.0 as Real; ROW_CHUNK], [0.0 as Real; ROW_CHUNK]);
        for j in 0..cs.m[1] {
            let (lo, hi) = cs.row(j, k);
            let mut i0 = lo;
            while i0 < hi {
                let i1 = hi.min(i0 + ROW_CHUNK);
                self.divergence_row(j, k, i0, i1, dt_alpha, &mut div, &mut src);
                f(j, i0, i1, &div, &src);
                i0 = i1;
            }
        }
    }

    /// Writes b = -(sum_f A S alpha u* + theta V dalpha/dt) into the solver and
    /// returns (velocity scale, net source of closed regions); `dt_alpha`: the
    /// interval of the change `alpha_c - alpha_c_prev` [s].
    pub(super) fn poisson_rhs(&mut self, dt_alpha: Real) -> (Real, Real) {
        let lc = self.lay_c;
        let mut partials = std::mem::take(&mut self.part_sm);
        // max |u*| over the faces
        let mut umax: Real = 0.0;
        for c in self.comps.iter() {
            if !c.solved {
                continue;
            }
            let (us, ap) = (&c.us, &c.ap);
            let m = c
                .spans
                .sum_max_k(&mut partials, |k| {
                    let mut m: Real = 0.0;
                    for j in 0..c.lay.m[1] {
                        let (lo, hi) = c.spans.row(j, k);
                        let row = c.lay.at(0, j, k);
                        let u = &us[row + lo..row + hi];
                        m = masked_max(m, &ap[row + lo..row + hi], |q| u[q].abs());
                    }
                    (0.0, m)
                })
                .1;
            umax = umax.max(m);
        }
        let mut b = std::mem::take(self.mg.rhs_mut());
        let bp = SyncPtr(b.as_mut_ptr());
        let (sum, smax) = {
            let invd = self.mg.fine_inv_diag();
            let map = self.mg.fine_map();
            let (inv_area, th) = (&self.inv_area, &self.th);
            let cs = &self.cell_spans;
            let this = &*self;
            let sx = map.stride(0);
            cs.sum_max_k(&mut partials, |k| {
                let (mut smax, mut sum): (Real, Real) = (0.0, 0.0);
                this.divergence_chunks(k, dt_alpha, |j, i0, i1, div, src| {
                    let (c0, n) = (lc.at(i0, j, k), i1 - i0);
                    let (thr, ia) = (&th[c0..c0 + n], &inv_area[c0..c0 + n]);
                    smax = masked_max(smax, thr, |q| src[q].abs() * ia[q]);
                    // the multigrid's layout: consecutive x are `sx` apart
                    let mut m = map.at(i0, j, k);
                    for q in 0..n {
                        let val = if thr[q] > 0.0 && invd[m] != 0.0 { -div[q] } else { 0.0 };
                        sum += val;
                        // SAFETY: cell (i0 + q, j, k) is written by the task of slab k only.
                        unsafe { bp.write(m, val) };
                        m += sx;
                    }
                });
                (sum, smax)
            })
        };
        self.part_sm = partials;
        *self.mg.rhs_mut() = b;
        // closed-region net source (before the solver's projection)
        let defect = if self.mg.closed_regions() > 0 { sum.abs() } else { 0.0 };
        (umax.max(smax), defect)
    }

    /// u = u* - c grad phi on every flux-carrying face; checks for non-finite values.
    pub(super) fn correct(&mut self) -> Result<(), FvmError> {
        let map = self.mg.fine_map();
        let phi = self.mg.solution();
        let sp = &self.sp;
        for a in 0..3 {
            let comp = &mut self.comps[a];
            if !comp.solved {
                continue;
            }
            let cf = &comp.cf;
            // one periodic cell along a: the face couples the cell to itself, grad phi = 0
            let flat_axis = self.per[a] && self.n[a] == 1;
            let up = SyncPtr(comp.us.as_mut_ptr());
            let dm = map.stride(a);
            let sp_ = &comp.spans;
            let lay = comp.lay;
            let range = comp.full_range();
            let sx = map.stride(0);
            let bad = (0..lay.m[2])
                .into_par_iter()
                .with_min_len(sp_.min_slabs())
                .map(|k| {
                    let (mut dphi, mut dc) = ([0.0 as Real; ROW_CHUNK], [0.0 as Real; ROW_CHUNK]);
                    for j in range[1][0]..range[1][1] {
                        let (lo, hi) = sp_.row(j, k);
                        let (lo, hi) = (lo.max(range[0][0]), hi.min(range[0][1]));
                        let mut i0 = lo;
                        while i0 < hi {
                            let i1 = hi.min(i0 + ROW_CHUNK);
                            let n = i1 - i0;
                            let p0 = lay.at(i0, j, k);
                            // SAFETY: slab k is written by this task only.
                            let u = unsafe { up.slice(p0, n) };
                            if !flat_axis {
                                // phi along the row (strided in the multigrid's layout), then the
                                // update over contiguous slices: the same operations per face
                                let mut cp = map.at(i0, j, k);
                                for q in 0..n {
                                    dphi[q] = phi[cp] - phi[cp - dm];
                                    cp += sx;
                                }
                                for (q, d) in dc[..n].iter_mut().enumerate() {
                                    *d = sp.dc(a, [i0 + q, j, k][a] as isize);
                                }
                                correct_row(u, &cf[p0..p0 + n], &dphi[..n], &dc[..n]);
                            }
                            if !u.iter().fold(true, |ok, x| ok & x.is_finite()) {
                                let q = u.iter().position(|x| !x.is_finite()).unwrap_or(0);
                                return Some([i0 + q, j, k]);
                            }
                            i0 = i1;
                        }
                    }
                    None
                })
                .reduce(|| None, |x, y| x.or(y));
            if let Some(cell) = bad {
                return Err(FvmError::NonFinite { field: ["u", "v", "w"][a], cell });
            }
        }
        Ok(())
    }

    /// max_c |theta V dalpha/dt + sum_f A S alpha u| / S_c with the corrected velocity [m/s].
    pub(super) fn continuity_residual(&mut self, dt_alpha: Real) -> Real {
        let lc = self.lay_c;
        let mut partials = std::mem::take(&mut self.part_sm);
        let m = {
            let (inv_area, th) = (&self.inv_area, &self.th);
            let cs = &self.cell_spans;
            let this = &*self;
            cs.sum_max_k(&mut partials, |k| {
                let mut mx: Real = 0.0;
                this.divergence_chunks(k, dt_alpha, |j, i0, i1, div, _| {
                    let (c0, n) = (lc.at(i0, j, k), i1 - i0);
                    let ia = &inv_area[c0..c0 + n];
                    mx = masked_max(mx, &th[c0..c0 + n], |q| div[q].abs() * ia[q]);
                });
                (0.0, mx)
            })
            .1
        };
        self.part_sm = partials;
        m
    }
}

/// `u -= c dphi / dc` on the faces with `c > 0` (`u` a `&mut` parameter of its own, so
/// the loop vectorises without alias checks; see `par::each_out`).
#[inline(always)]
fn correct_row(u: &mut [Real], c: &[Real], dphi: &[Real], dc: &[Real]) {
    for (((u, &c), &dp), &d) in u.iter_mut().zip(c).zip(dphi).zip(dc) {
        *u = if c > 0.0 { *u - c * dp / d } else { *u };
    }
}

/// Writes the pressure conductances `T_f = A_f S_f alpha_f c_f / d_f` of every
/// flux-carrying face into `t` (per physical axis, multigrid layout `map`) and the
/// Dirichlet ones of open boundary faces into `tdir`; `geometric`: with
/// `alpha_f c_f = 1` (the geometry's conductances, the multigrid's strength).
#[allow(clippy::too_many_arguments)]
pub(super) fn write_conductances(
    grid: &Grid,
    sp: &Spacing,
    comps: &[Comp; 3],
    per: [bool; 3],
    bcs: crate::params::Boundaries,
    map: FineMap,
    geometric: bool,
    t: [&mut [Real]; 3],
    tdir: [&mut [Real]; 3],
) {
    let n = grid.n();
    for a in 0..3 {
        let comp = &comps[a];
        if !comp.solved {
            continue;
        }
        let (b, c) = ((a + 1) % 3, (a + 2) % 3);
        let tp = SyncPtr(t[a].as_mut_ptr());
        let coef = |p: usize| if geometric { 1.0 } else { comp.af[p] * comp.cf[p] };
        let (wb, wc) = (grid.widths(b), grid.widths(c));
        let stride_x = map.stride(0);
        for_node_rows(&comp.lay, &comp.spans, comp.full_range(), |p0, i0, i1, j, k| {
            let mut out = map.at(i0, j, k);
            let mut vals = [0.0 as Real; ROW_CHUNK];
            let mut c0 = i0;
            while c0 < i1 {
                // a chunk of the row: the values over contiguous slices (the same operations per
                // face), then the strided writes
                let c1 = i1.min(c0 + ROW_CHUNK);
                let m = c1 - c0;
                let (ap, af, cf) =
                    (&comp.ap[p0 + c0 - i0..][..m], &comp.af[p0 + c0 - i0..][..m], &comp.cf[p0 + c0 - i0..][..m]);
                // the same expression per face as `ap * (wb * wc) * coef / dc`, with what is
                // constant along the row (x) taken out of the loop: the same bits
                let closed = |fa: usize| (fa == 0 || fa == n[a]) && (!per[a] || n[a] == 1);
                let coef = |q: usize| if geometric { 1.0 } else { af[q] * cf[q] };
                let row_vals = &mut vals[..m];
                match a {
                    0 => {
                        let s = wb[j] * wc[k];
                        for (q, o) in row_vals.iter_mut().enumerate() {
                            let fa = c0 + q;
                            *o = if closed(fa) { 0.0 } else { ap[q] * s * coef(q) / sp.dc(0, fa as isize) };
                        }
                    }
                    1 => {
                        // b = z, c = x
                        let (wbk, d, shut) = (wb[k], sp.dc(1, j as isize), closed(j));
                        let wcx = &wc[c0..c0 + m];
                        for (q, o) in row_vals.iter_mut().enumerate() {
                            *o = if shut { 0.0 } else { ap[q] * (wbk * wcx[q]) * coef(q) / d };
                        }
                    }
                    _ => {
                        // b = x, c = y
                        let (wcj, d, shut) = (wc[j], sp.dc(2, k as isize), closed(k));
                        let wbx = &wb[c0..c0 + m];
                        for (q, o) in row_vals.iter_mut().enumerate() {
                            *o = if shut { 0.0 } else { ap[q] * (wbx[q] * wcj) * coef(q) / d };
                        }
                    }
                }
                for &v in &vals[..m] {
                    // SAFETY: each face is visited by one task (the multigrid layout is a
                    // permutation of the cells: consecutive x are `stride_x` apart).
                    unsafe { tp.write(out, v) };
                    out += stride_x;
                }
                c0 = c1;
            }
        });
        if per[a] {
            continue;
        }
        for side in 0..2 {
            if !bcs.get(a, side).is_open() {
                continue;
            }
            for jc in 0..n[c] {
                for jb in 0..n[b] {
                    let mut q = [0usize; 3];
                    q[b] = jb;
                    q[c] = jc;
                    q[a] = if side == 0 { 0 } else { n[a] };
                    let pidx = comp.lay.at(q[0], q[1], q[2]);
                    let s = grid.widths(b)[jb] * grid.widths(c)[jc];
                    let tv = comp.ap[pidx] * s * coef(pidx) / sp.dc(a, q[a] as isize);
                    if side == 1 {
                        q[a] -= 1;
                    }
                    tdir[a][map.at(q[0], q[1], q[2])] = tv;
                }
            }
        }
    }
}
