//! The coarse levels of the multigrid: unstructured aggregates stored as sparse
//! rows.
//!
//! Owns [`Coarse`]: one level below the fine grid, whose unknowns are the
//! aggregates built by [`super::aggregate`], with its symmetric operator in
//! compressed rows, the recipe that recomputes the operator from the level below
//! each time the fine conductances change, a multi-colour Gauss-Seidel smoother
//! and the residual (both over a sliced-ELL copy of the rows, [`Ell`]), and the transfers to and from the level below (restriction sums
//! the children's residuals, prolongation adds the aggregate's correction to
//! each child: piecewise constant, transposes of each other).
//!
//! Every loop is parallel over rows whose results depend only on values of
//! other rows (colours) or of the level below, in an order fixed by the
//! hierarchy, so results do not depend on the thread count. It must not know
//! about the grid, velocities or the Krylov iteration.

use super::simd::{ell_rows_dispatch, EllPass, Float};
use crate::par::SendPtr;
use ifprs_core::Real;
use rayon::prelude::*;

/// Rows per rayon task in the coarse loops (smaller loops run on the calling thread).
const MIN_ROWS: usize = 2048;

/// Lists of `(source, weight)` per item, in compressed form.
#[derive(Clone, Debug, Default)]
pub(crate) struct Sums {
    pub ptr: Vec<u32>,
    pub src: Vec<u32>,
    pub w: Vec<Real>,
}

impl Sums {
    #[inline(always)]
    pub fn eval(&self, q: usize, from: &[Real]) -> Real {
        let (a, b) = (self.ptr[q] as usize, self.ptr[q + 1] as usize);
        let mut s = 0.0;
        for e in a..b {
            s += from[self.src[e] as usize] * self.w[e];
        }
        s
    }
    pub fn len(&self) -> usize {
        self.ptr.len().saturating_sub(1)
    }
}

/// Rows of the smoother in a sliced-ELL form: each colour's rows in chunks of
/// [`LANES`] consecutive rows, a chunk's entries stored entry by entry (the `e`-th
/// off-diagonal of its `LANES` rows side by side, `width` = the chunk's longest row).
/// The smoother advances the rows of a chunk together, each row adding its own terms
/// in its compressed-row order (a lane past its row's end keeps its sum by a select),
/// so a sweep gives the bits of the row-by-row loop without its per-row loop exits.
#[derive(Clone, Debug, Default)]
pub(crate) struct Ell<F> {
    /// Per chunk: first row, rows (at most [`LANES`]), offset into `col` / `val`, width.
    pub chunks: Vec<[u32; 4]>,
    /// Chunks of colour `c`: `colour_chunk[c]..colour_chunk[c + 1]`.
    pub colour_chunk: Vec<u32>,
    /// Entries of each row per lane (0 for the missing rows of a last chunk).
    pub len: Vec<u32>,
    pub col: Vec<u32>,
    /// Values (padding: zero), written by [`Coarse::update`] through `slot`.
    pub val: Vec<F>,
    /// The undirected edge (index into [`Coarse::edge_val`]) of each slot, `u32::MAX`
    /// for padding: [`Coarse::update`] fills `val` slot by slot from it.
    pub edge: Vec<u32>,
}

/// Rows per sliced-ELL chunk.
pub(crate) const LANES: usize = 8;

impl<F: Float> Ell<F> {
    /// The chunks of the rows `row` (compressed row pointers) numbered colour by
    /// colour (`colour_ptr`), columns from `col`; values zero until set through `slot`.
    /// `edge_pos`: each undirected edge's two positions in the compressed rows.
    pub fn build(row: &[u32], col: &[u32], colour_ptr: &[u32], edge_pos: &[(u32, u32)]) -> Ell<F> {
        let mut edge_at = vec![u32::MAX; col.len()];
        for (ed, &(p, q)) in edge_pos.iter().enumerate() {
            edge_at[p as usize] = ed as u32;
            edge_at[q as usize] = ed as u32;
        }
        let mut e = Ell { colour_chunk: vec![0], ..Ell::default() };
        for c in 0..colour_ptr.len().saturating_sub(1) {
            let (lo, hi) = (colour_ptr[c] as usize, colour_ptr[c + 1] as usize);
            let mut r0 = lo;
            while r0 < hi {
                let rows = LANES.min(hi - r0);
                let lens: Vec<usize> = (r0..r0 + rows).map(|r| (row[r + 1] - row[r]) as usize).collect();
                let width = lens.iter().copied().max().unwrap_or(0);
                let base = e.col.len();
                e.chunks.push([r0 as u32, rows as u32, base as u32, width as u32]);
                for q in 0..LANES {
                    e.len.push(if q < rows { lens[q] as u32 } else { 0 });
                }
                for k in 0..width {
                    for q in 0..LANES {
                        // a lane past its row's end reads its own row's unknown (discarded)
                        let c = if q < rows && k < lens[q] {
                            let at = row[r0 + q] as usize + k;
                            e.edge.push(edge_at[at]);
                            col[at]
                        } else {
                            e.edge.push(u32::MAX);
                            (r0 + q.min(rows - 1)) as u32
                        };
                        e.col.push(c);
                    }
                }
                r0 += rows;
            }
            e.colour_chunk.push(e.chunks.len() as u32);
        }
        e.val = vec![F::ZERO; e.col.len()];
        e
    }
}

/// One coarse level (see the module documentation), smoothed in precision `F`
/// (its operator is recomputed in double precision and rounded).
#[derive(Debug, Default)]
pub(crate) struct Coarse<F: Float> {
    /// Unknowns.
    pub n: usize,
    /// Compressed rows of the off-diagonal conductances `T_ij > 0` (`A_ij = -T_ij`),
    /// in double precision (`val64`, `diag64`: the direct solve); in `F` the values
    /// live in the smoother's sliced-ELL copy (`ell`).
    pub row: Vec<u32>,
    pub col: Vec<u32>,
    pub val64: Vec<Real>,
    pub diag64: Vec<Real>,
    pub diag: Vec<F>,
    pub inv_diag: Vec<F>,
    /// Dirichlet conductance of each unknown (all axes).
    pub tdir: Vec<Real>,
    /// Undirected edges: their conductance from the level below (`edge_sums`),
    /// and their two positions in `val`.
    pub edge_sums: Sums,
    pub edge_pos: Vec<(u32, u32)>,
    pub edge_val: Vec<Real>,
    /// Dirichlet entries: unknown, value from the level below.
    pub dir_unknown: Vec<u32>,
    pub dir_sums: Sums,
    pub dir_val: Vec<Real>,
    /// Children (unknowns of the level below, padded fine indices on level 1), per unknown.
    pub child_ptr: Vec<u32>,
    pub child: Vec<u32>,
    /// Aggregate on the next level of each unknown (empty on the last level).
    pub agg: Vec<u32>,
    /// Unknowns are numbered colour by colour: colour `c` is the rows
    /// `colour_ptr[c]..colour_ptr[c + 1]` (no two rows of a colour are coupled).
    pub colour_ptr: Vec<u32>,
    pub phi: Vec<F>,
    pub rhs: Vec<F>,
    pub res: Vec<F>,
    /// The smoother's rows in sliced-ELL form ([`Ell`]; built with the level, values
    /// refreshed by [`Coarse::update`]).
    pub ell: Ell<F>,
}

/// Calls `f(r0, r1)` for chunks `r0..r1` covering the rows `lo..hi`, in parallel.
#[inline]
fn par_chunks<F: Fn(usize, usize) + Sync + Send>(lo: usize, hi: usize, min: usize, f: F) {
    let n = hi - lo;
    if n <= min {
        f(lo, hi);
    } else {
        let chunks = n.div_ceil(min);
        (0..chunks).into_par_iter().for_each(|q| f(lo + q * min, (lo + (q + 1) * min).min(hi)));
    }
}

/// Calls `f(r)` for every row of `0..n`, in parallel over chunks of rows.
#[inline]
fn par_range<F: Fn(usize) + Sync + Send>(n: usize, f: F) {
    par_chunks(0, n, MIN_ROWS, |r0, r1| (r0..r1).for_each(&f))
}

impl<F: Float> Coarse<F> {
    /// Recomputes the operator from the level below: `edge_from` holds the lower
    /// level's edge conductances (the fine face arrays, concatenated by axis, on
    /// level 1), `dir_from` its Dirichlet values.
    pub fn update(&mut self, edge_from: &[Real], dir_from: &[Real]) {
        {
            let ev = SendPtr(self.edge_val.as_mut_ptr());
            let v64 = SendPtr(self.val64.as_mut_ptr());
            let (sums, pos) = (&self.edge_sums, &self.edge_pos);
            par_range(sums.len(), |e| {
                let (ev, v64) = (ev, v64);
                let v = sums.eval(e, edge_from);
                let (p, q) = pos[e];
                // SAFETY: edge e and its two row positions are written by this task only.
                unsafe {
                    *ev.0.add(e) = v;
                    *v64.0.add(p as usize) = v;
                    *v64.0.add(q as usize) = v;
                }
            });
        }
        {
            // the smoother's copy, slot by slot (sequential writes)
            let (edge, ev) = (&self.ell.edge, &self.edge_val);
            let vp = SendPtr(self.ell.val.as_mut_ptr());
            par_chunks(0, edge.len(), 8 * MIN_ROWS, |a, b| {
                // SAFETY: slots a..b are written by this task only.
                let out = unsafe { vp.slice(a, b - a) };
                for (o, &ed) in out.iter_mut().zip(&edge[a..b]) {
                    *o = if ed == u32::MAX { F::ZERO } else { F::from_f64(ev[ed as usize]) };
                }
            });
        }
        self.tdir.iter_mut().for_each(|t| *t = 0.0);
        for d in 0..self.dir_sums.len() {
            let v = self.dir_sums.eval(d, dir_from);
            self.dir_val[d] = v;
            self.tdir[self.dir_unknown[d] as usize] += v;
        }
        let (row, val, tdir) = (&self.row, &self.val64, &self.tdir);
        let d64 = SendPtr(self.diag64.as_mut_ptr());
        let (dp, ip) = (SendPtr(self.diag.as_mut_ptr()), SendPtr(self.inv_diag.as_mut_ptr()));
        par_range(self.n, |r| {
            let (a, b) = (row[r] as usize, row[r + 1] as usize);
            let mut d = 0.0;
            for e in a..b {
                d += val[e];
            }
            d += tdir[r];
            // SAFETY: row r is written by this task only.
            unsafe {
                d64.write(r, d);
                dp.write(r, F::from_f64(d));
                ip.write(r, F::from_f64(if d > 0.0 { 1.0 / d } else { 0.0 }));
            }
        });
    }

    /// `phi = 0`, then `sweeps` symmetric-order multi-colour Gauss-Seidel sweeps
    /// (colours ascending when `forward`, descending otherwise), over the rows'
    /// sliced-ELL chunks ([`Ell`]: the bits of the row-by-row order).
    pub fn smooth(&mut self, sweeps: usize, forward: bool, zero_start: bool) {
        if zero_start {
            self.phi.iter_mut().for_each(|p| *p = F::ZERO);
        }
        let nc = self.colour_ptr.len() - 1;
        let wide = super::simd::wide_simd();
        for _ in 0..sweeps {
            for q in 0..nc {
                let c = if forward { q } else { nc - 1 - q };
                let ell = &self.ell;
                let (g0, g1) = (ell.colour_chunk[c] as usize, ell.colour_chunk[c + 1] as usize);
                let (rhs, invd) = (&self.rhs, &self.inv_diag);
                let pp = SendPtr(self.phi.as_mut_ptr());
                par_chunks(g0, g1, MIN_ROWS / LANES, |a, b| {
                    // SAFETY: the chunks of one colour write their own rows only and read
                    // rows of other colours (not written now); every column is < n.
                    unsafe {
                        ell_rows_dispatch::<F, false>(
                            wide,
                            EllPass { ell, chunks: (a, b), rhs, w: invd, x: pp, out: pp },
                        )
                    }
                });
            }
        }
    }

    /// `res = rhs - A phi` (over the sliced-ELL chunks: the bits of the row-by-row loop).
    pub fn residual(&mut self) {
        let (ell, rhs, diag) = (&self.ell, &self.rhs, &self.diag);
        let xp = SendPtr(self.phi.as_mut_ptr());
        let rp = SendPtr(self.res.as_mut_ptr());
        let wide = super::simd::wide_simd();
        par_chunks(0, ell.chunks.len(), MIN_ROWS / LANES, |a, b| {
            // SAFETY: the chunks a..b write their own rows of `res` only; `phi` is only read.
            unsafe { ell_rows_dispatch::<F, true>(wide, EllPass { ell, chunks: (a, b), rhs, w: diag, x: xp, out: rp }) }
        });
    }

    /// `rhs = sum of the children's residuals` (`from`: the level below's residual).
    pub fn restrict_from(&mut self, from: &[F]) {
        let (cp, ch) = (&self.child_ptr, &self.child);
        let rp = SendPtr(self.rhs.as_mut_ptr());
        par_chunks(0, self.n, MIN_ROWS, |r0, r1| {
            // SAFETY: rows r0..r1 are written by this task only.
            let out = unsafe { rp.slice(r0, r1 - r0) };
            let ptr = &cp[r0..=r1];
            for q in 0..r1 - r0 {
                let mut s = F::ZERO;
                for &c in &ch[ptr[q] as usize..ptr[q + 1] as usize] {
                    s += from[c as usize];
                }
                out[q] = s;
            }
        });
    }

    /// `phi += next.phi[agg]`: the next level's correction, piecewise constant.
    pub fn prolong_from(&mut self, next_phi: &[F]) {
        let agg = &self.agg;
        let pp = SendPtr(self.phi.as_mut_ptr());
        par_chunks(0, self.n, MIN_ROWS, |r0, r1| {
            // SAFETY: rows r0..r1 are written by this task only.
            let out = unsafe { pp.slice(r0, r1 - r0) };
            for (p, &a) in out.iter_mut().zip(&agg[r0..r1]) {
                *p += next_phi[a as usize];
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ifprs_core::rng::Rng;

    /// A level on a `nx x ny` grid with a randomly thinned 9-point stencil (rows of 0
    /// to 8 entries), numbered colour by colour in the four colours (i % 2, j % 2).
    fn random_level<F: Float>(nx: usize, ny: usize, seed: u64) -> (Coarse<F>, Vec<F>) {
        let mut rng = Rng::new(seed);
        let colour = |i: usize, j: usize| (i % 2) + 2 * (j % 2);
        let mut order: Vec<(usize, usize)> = (0..nx * ny).map(|c| (colour(c % nx, c / nx), c)).collect();
        order.sort_unstable();
        let mut num = vec![0usize; nx * ny];
        for (r, &(_, c)) in order.iter().enumerate() {
            num[c] = r;
        }
        // symmetric edge weights (absent edges: weight 0)
        let mut w = std::collections::BTreeMap::new();
        for j in 0..ny {
            for i in 0..nx {
                for (di, dj) in [(1isize, 0isize), (0, 1), (1, 1), (1, -1)] {
                    let (i2, j2) = (i as isize + di, j as isize + dj);
                    if i2 < 0 || j2 < 0 || i2 >= nx as isize || j2 >= ny as isize || rng.uniform_in(0.0, 1.0) < 0.3 {
                        continue;
                    }
                    let (a, b) = (num[i + nx * j], num[i2 as usize + nx * j2 as usize]);
                    let v = rng.uniform_in(0.1, 2.0);
                    w.insert((a.min(b), a.max(b)), v);
                }
            }
        }
        let n = nx * ny;
        let mut rows: Vec<Vec<(u32, Real)>> = vec![Vec::new(); n];
        for (&(a, b), &v) in &w {
            rows[a].push((b as u32, v));
            rows[b].push((a as u32, v));
        }
        let mut lv = Coarse::<F> { n, ..Coarse::default() };
        let mut val = Vec::new();
        lv.row.push(0);
        for r in &rows {
            for &(c, v) in r {
                lv.col.push(c);
                val.push(F::from_f64(v));
            }
            lv.row.push(lv.col.len() as u32);
        }
        lv.colour_ptr = vec![0];
        for c in 0..4 {
            lv.colour_ptr.push(order.iter().filter(|o| o.0 <= c).count() as u32);
        }
        for r in 0..n {
            let d: Real = rows[r].iter().map(|x| x.1).sum::<Real>() + rng.uniform_in(0.0, 0.5);
            lv.diag.push(F::from_f64(d));
            lv.inv_diag.push(F::from_f64(1.0 / d));
            lv.rhs.push(F::from_f64(rng.uniform_in(-1.0, 1.0)));
            lv.phi.push(F::from_f64(rng.uniform_in(-1.0, 1.0)));
        }
        lv.res = vec![F::ZERO; n];
        // each entry its own "edge" (the values need not be symmetric for the kernels)
        let pos: Vec<(u32, u32)> = (0..val.len() as u32).map(|e| (e, e)).collect();
        lv.ell = Ell::build(&lv.row, &lv.col, &lv.colour_ptr, &pos);
        for (v, &ed) in lv.ell.val.iter_mut().zip(&lv.ell.edge) {
            *v = if ed == u32::MAX { F::ZERO } else { val[ed as usize] };
        }
        (lv, val)
    }

    /// The row-by-row sweep and residual the chunked kernels must reproduce.
    fn reference_sweep<F: Float>(lv: &Coarse<F>, val: &[F], phi: &mut [F], forward: bool) {
        let nc = lv.colour_ptr.len() - 1;
        for q in 0..nc {
            let c = if forward { q } else { nc - 1 - q };
            for r in lv.colour_ptr[c] as usize..lv.colour_ptr[c + 1] as usize {
                let mut s = lv.rhs[r];
                for e in lv.row[r] as usize..lv.row[r + 1] as usize {
                    s += val[e] * phi[lv.col[e] as usize];
                }
                phi[r] = s * lv.inv_diag[r];
            }
        }
    }

    fn reference_residual<F: Float>(lv: &Coarse<F>, val: &[F]) -> Vec<F> {
        (0..lv.n)
            .map(|r| {
                let mut s = lv.diag[r] * lv.phi[r];
                for e in lv.row[r] as usize..lv.row[r + 1] as usize {
                    s -= val[e] * lv.phi[lv.col[e] as usize];
                }
                lv.rhs[r] - s
            })
            .collect()
    }

    fn chunked_kernels_match<F: Float>(nx: usize, ny: usize) {
        let bits = |v: &[F]| v.iter().map(|x| x.to_f64().to_bits()).collect::<Vec<_>>();
        let (mut lv, val) = random_level::<F>(nx, ny, 5 + nx as u64);
        let mut phi = lv.phi.clone();
        for forward in [true, false, true] {
            reference_sweep(&lv, &val, &mut phi, forward);
            lv.smooth(1, forward, false);
            assert_eq!(bits(&phi), bits(&lv.phi), "sweep {forward} ({nx} x {ny})");
        }
        let want = reference_residual(&lv, &val);
        lv.residual();
        assert_eq!(bits(&want), bits(&lv.res), "residual ({nx} x {ny})");
    }

    #[test]
    fn chunked_smoother_and_residual_give_the_bits_of_the_row_by_row_loops() {
        // small (one task, partial chunks) and large enough for several parallel tasks
        for (nx, ny) in [(7, 5), (37, 23), (203, 180)] {
            chunked_kernels_match::<f32>(nx, ny);
            chunked_kernels_match::<f64>(nx, ny);
        }
    }
}
