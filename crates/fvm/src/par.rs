//! Parallel helpers of the hot loops.
//!
//! Owns the deterministic slab reductions (one partial per z-slab computed in
//! parallel with rayon, combined in slab order, so results do not depend on
//! the thread count) and [`SyncPtr`], the one raw-pointer wrapper used by the
//! red-black smoother, where cells of one colour are written by disjoint
//! tasks while only cells of the other colour are read. It must not know
//! about the equations.

use ifprs_core::Real;
use rayon::prelude::*;

/// A raw pointer that may be shared between rayon tasks. Users must guarantee
/// that concurrently written elements are disjoint and not read by others.
#[derive(Clone, Copy)]
pub(crate) struct SyncPtr(pub *mut Real);
// SAFETY: the pointer is only dereferenced under the disjointness contract above.
unsafe impl Send for SyncPtr {}
unsafe impl Sync for SyncPtr {}

/// `out[q] = f(q)` for every element of `out`. The output is a `&mut` parameter of
/// its own, so the compiler knows it aliases none of the slices `f` reads (a slice
/// made from a [`SyncPtr`] inside a loop tells it nothing) and vectorises the loop
/// without runtime alias checks.
#[inline(always)]
pub(crate) fn each_out<F: Fn(usize) -> Real>(out: &mut [Real], f: F) {
    for (q, o) in out.iter_mut().enumerate() {
        *o = f(q);
    }
}

impl SyncPtr {
    /// # Safety
    /// `i` in bounds; no other task writes element `i` concurrently and no
    /// other task reads it while this one writes.
    #[inline(always)]
    pub unsafe fn write(self, i: usize, v: Real) {
        *self.0.add(i) = v;
    }
    /// The elements `[start, start + len)` as a mutable slice.
    ///
    /// # Safety
    /// The range is in bounds and no other task reads or writes it while the slice lives.
    #[inline(always)]
    #[allow(clippy::mut_from_ref)]
    pub unsafe fn slice<'a>(self, start: usize, len: usize) -> &'a mut [Real] {
        std::slice::from_raw_parts_mut(self.0.add(start), len)
    }
    /// # Safety
    /// `i` in bounds; nobody writes element `i` concurrently.
    #[inline(always)]
    pub unsafe fn read(self, i: usize) -> Real {
        *self.0.add(i)
    }
}

/// Max over slabs with the location of the maximum (first in slab order on ties).
pub(crate) fn argmax_slabs<F: Fn(usize) -> (Real, usize) + Sync + Send>(
    n: usize,
    slab: usize,
    partials: &mut Vec<(Real, usize)>,
    f: F,
) -> (Real, usize) {
    partials.resize(n, (0.0, 0));
    if n * slab <= MIN_LEN {
        partials[..n].iter_mut().enumerate().for_each(|(k, p)| *p = f(k));
    } else {
        partials[..n].par_iter_mut().with_min_len(slabs_min(slab)).enumerate().for_each(|(k, p)| *p = f(k));
    }
    let mut best = (Real::NEG_INFINITY, 0usize);
    for &(v, i) in &partials[..n] {
        if v > best.0 || v.is_nan() && !best.0.is_nan() {
            best = (v, i);
        }
    }
    best
}

/// Smallest number of elements a rayon task gets in element-wise loops
/// (smaller loops run on the calling thread).
pub(crate) const MIN_LEN: usize = 16_384;

/// Smallest number of z-slabs per rayon task for slabs of `slab` elements.
#[inline]
pub(crate) fn slabs_min(slab: usize) -> usize {
    (MIN_LEN / slab.max(1)).max(1)
}

/// Per-row index ranges `[lo, hi)` (along x) of the active points of a padded
/// array, for rows `(j, k)` of its interior; loops over them skip the solid
/// part of a masked box (memory traffic follows the fluid, not the box).
#[derive(Clone, Debug, Default)]
pub(crate) struct Spans {
    /// Interior points per axis.
    pub m: [usize; 3],
    rows: Vec<(u32, u32)>,
    /// Number of points inside the ranges.
    pub points: usize,
    /// Prefix sums of the work per slab (points plus [`ROW_COST`] per non-empty row):
    /// `work[k]` = work of the slabs before `k` (for work-balanced loops).
    work: Vec<u64>,
}

/// Work of a non-empty row beyond its points (loop set-up), in points.
const ROW_COST: u64 = 8;
/// Most slab ranges a work-balanced loop is split into.
pub(crate) const MAX_RANGES: usize = 64;

/// Contiguous, non-empty slab ranges `[k0, k1)` of about equal work ([`Spans::ranges`]).
#[derive(Clone, Copy)]
pub(crate) struct Ranges {
    r: [(u32, u32); MAX_RANGES],
    len: usize,
}

impl Ranges {
    /// Number of ranges.
    #[inline]
    pub fn len(&self) -> usize {
        self.len
    }
    /// Range `q` as `k0..k1`.
    #[inline]
    pub fn get(&self, q: usize) -> std::ops::Range<usize> {
        let (a, b) = self.r[q];
        a as usize..b as usize
    }
}

/// A raw pointer to the elements of a slice of `T` that rayon tasks may share
/// (each task writes a disjoint set of elements; nobody reads them meanwhile).
#[derive(Clone, Copy)]
pub(crate) struct SendPtr<T>(pub *mut T);
// SAFETY: only dereferenced under the disjointness contract above.
unsafe impl<T> Send for SendPtr<T> {}
unsafe impl<T> Sync for SendPtr<T> {}

impl<T: Copy> SendPtr<T> {
    /// # Safety
    /// `i` in bounds; no other task writes element `i` concurrently and no other
    /// task reads it while this one writes.
    #[inline(always)]
    pub unsafe fn write(self, i: usize, v: T) {
        *self.0.add(i) = v;
    }
    /// # Safety
    /// `i` in bounds; nobody writes element `i` concurrently.
    #[inline(always)]
    pub unsafe fn read(self, i: usize) -> T {
        *self.0.add(i)
    }
    /// The elements `[start, start + len)` as a mutable slice.
    ///
    /// # Safety
    /// The range is in bounds and no other task reads or writes it while the slice lives.
    #[inline(always)]
    #[allow(clippy::mut_from_ref)]
    pub unsafe fn slice<'a>(self, start: usize, len: usize) -> &'a mut [T] {
        std::slice::from_raw_parts_mut(self.0.add(start), len)
    }
}

impl Spans {
    /// Ranges covering every point where `active(i, j, k)`.
    pub fn new<F: Fn(usize, usize, usize) -> bool>(m: [usize; 3], active: F) -> Spans {
        let mut rows = Vec::with_capacity(m[1] * m[2]);
        let mut points = 0;
        for k in 0..m[2] {
            for j in 0..m[1] {
                let mut lo = m[0];
                let mut hi = 0;
                for i in 0..m[0] {
                    if active(i, j, k) {
                        lo = lo.min(i);
                        hi = i + 1;
                    }
                }
                if hi <= lo {
                    lo = 0;
                    hi = 0;
                }
                points += hi - lo;
                rows.push((lo as u32, hi as u32));
            }
        }
        let mut work = Vec::with_capacity(m[2] + 1);
        let mut acc = 0u64;
        work.push(0);
        for k in 0..m[2] {
            for j in 0..m[1] {
                let (lo, hi) = rows[j + m[1] * k];
                if hi > lo {
                    acc += (hi - lo) as u64 + ROW_COST;
                }
            }
            work.push(acc);
        }
        Spans { m, rows, points, work }
    }

    /// At most `parts` contiguous non-empty slab ranges covering every slab, of about
    /// equal work (points plus a per-row overhead), so that a loop's tasks finish
    /// together even where slabs hold very different numbers of points.
    pub fn ranges(&self, parts: usize) -> Ranges {
        let n = self.m[2];
        let parts = parts.clamp(1, MAX_RANGES).min(n.max(1));
        let total = *self.work.last().unwrap_or(&0);
        let mut out = Ranges { r: [(0, 0); MAX_RANGES], len: 0 };
        let mut start = 0usize;
        for q in 1..=parts {
            let end = if q == parts {
                n
            } else {
                let target = total * q as u64 / parts as u64;
                // first slab boundary whose prefix work reaches the target
                self.work.partition_point(|&w| w < target).min(n)
            };
            if end > start {
                out.r[out.len] = (start as u32, end as u32);
                out.len += 1;
                start = end;
            }
        }
        out
    }

    /// Calls `f(k)` for every slab, in parallel over work-balanced slab ranges
    /// (about four per thread; sequentially when small).
    pub fn par_balanced<F: Fn(usize) + Sync + Send>(&self, f: F) {
        if self.small() {
            (0..self.m[2]).for_each(f);
            return;
        }
        let r = self.ranges(4 * rayon::current_num_threads().max(1));
        (0..r.len()).into_par_iter().for_each(|q| r.get(q).for_each(&f));
    }

    /// In parallel over work-balanced slab ranges run in two phases (even ranges,
    /// then odd ones), so that tasks running at the same time never own neighbouring
    /// slabs: a task may read the slabs next to its range (they belong to ranges of the
    /// other phase) while the other tasks of its phase write their own. Sequential when
    /// small. Which task runs a slab never changes a result computed from the slab and
    /// its neighbours only.
    pub fn par_balanced_two_phase<F: Fn(usize) + Sync + Send>(&self, f: F) {
        if self.small() || self.m[2] < 4 {
            (0..self.m[2]).for_each(f);
            return;
        }
        let r = self.ranges(8 * rayon::current_num_threads().max(1));
        for phase in 0..2 {
            (0..r.len().div_ceil(2)).into_par_iter().for_each(|h| {
                let q = 2 * h + phase;
                if q < r.len() {
                    r.get(q).for_each(&f);
                }
            });
        }
    }

    /// Two passes over the slabs fused into one wavefront, with the result of
    /// `first(k)` for every slab followed by `second(k)` for every slab, where either
    /// pass at slab `k` writes slab `k` only and reads slabs `k - 1 ..= k + 1`, and
    /// `second(k)` needs `first` done on those three slabs while `first(k)` needs them
    /// untouched by `second` (a red then a black Gauss-Seidel half-sweep). Inside a
    /// range of slabs `second(k - 1)` follows `first(k)`, so the slabs' data are still
    /// in cache; the ranges run as [`Self::par_balanced_two_phase`] does theirs (even
    /// ones, then odd ones: tasks at the same time never own neighbouring slabs), each
    /// doing `first` on all its slabs and `second` on its interior ones, then `second`
    /// on every range's first slab and finally on every range's last slab. No slab
    /// sees other values than in the two plain passes, so the result is the same bit
    /// for bit, whatever the ranges.
    pub fn par_balanced_fused<F1, F2>(&self, first: F1, second: F2)
    where
        F1: Fn(usize) + Sync + Send,
        F2: Fn(usize) + Sync + Send,
    {
        let n = self.m[2];
        let wave = |s: usize, e: usize, edges: bool| {
            // second on s..e (all of it when `edges`, else the interior s + 1 .. e - 1)
            let (lo, hi) = if edges { (s, e) } else { (s + 1, e.saturating_sub(1).max(s + 1)) };
            for k in s..e {
                first(k);
                if k >= 1 && k - 1 >= lo && k - 1 < hi {
                    second(k - 1);
                }
            }
            if e >= 1 && e - 1 >= lo && e - 1 < hi {
                second(e - 1);
            }
        };
        if self.small() || n < 4 {
            wave(0, n, true);
            return;
        }
        // about four ranges per thread (balance), each of at least two slabs (a range's first and
        // last slab differ)
        let threads = rayon::current_num_threads().max(1);
        let r = self.ranges((4 * threads).min(n / 2));
        if (0..r.len()).any(|q| r.get(q).len() < 2) {
            self.par_balanced_two_phase(first);
            self.par_balanced_two_phase(second);
            return;
        }
        for phase in 0..2 {
            (0..r.len().div_ceil(2)).into_par_iter().for_each(|h| {
                let q = 2 * h + phase;
                if q < r.len() {
                    let g = r.get(q);
                    wave(g.start, g.end, false);
                }
            });
        }
        (0..r.len()).into_par_iter().for_each(|q| second(r.get(q).start));
        (0..r.len()).into_par_iter().for_each(|q| second(r.get(q).end - 1));
    }

    /// `partials[k] = f(k)` for every slab, in parallel over work-balanced ranges; the
    /// caller combines the partials in slab order, so results do not depend on the
    /// thread count.
    pub fn partials_balanced<T: Copy + Send + Sync + Default, F: Fn(usize) -> T + Sync + Send>(
        &self,
        partials: &mut Vec<T>,
        f: F,
    ) {
        let n = self.m[2];
        partials.clear();
        partials.resize(n, T::default());
        if self.small() {
            partials.iter_mut().enumerate().for_each(|(k, p)| *p = f(k));
            return;
        }
        let r = self.ranges(4 * rayon::current_num_threads().max(1));
        let pp = SendPtr(partials.as_mut_ptr());
        (0..r.len()).into_par_iter().for_each(|q| {
            let pp = pp;
            for k in r.get(q) {
                // SAFETY: slab k belongs to range q only; k < n.
                unsafe { *pp.0.add(k) = f(k) };
            }
        });
    }
    /// Every interior point.
    pub fn full(m: [usize; 3]) -> Spans {
        Spans::new(m, |_, _, _| true)
    }
    /// Range of row `(j, k)`.
    #[inline(always)]
    pub fn row(&self, j: usize, k: usize) -> (usize, usize) {
        let (a, b) = self.rows[j + self.m[1] * k];
        (a as usize, b as usize)
    }
    /// Minimum number of z-slabs per rayon task.
    #[inline]
    pub fn min_slabs(&self) -> usize {
        slabs_min((self.points / self.m[2].max(1)).max(1))
    }
    /// True when the ranges hold too little work to be worth a rayon job.
    #[inline]
    pub fn small(&self) -> bool {
        self.points <= MIN_LEN
    }
    /// Calls `f(k)` for every interior z-slab, in parallel (sequentially when small).
    pub fn par_k<F: Fn(usize) + Sync + Send>(&self, f: F) {
        self.par_slabs(0..self.m[2], f)
    }
    /// Calls `f(k)` for every z-slab `k` of `slabs`, in parallel (sequentially when small).
    pub fn par_slabs<F: Fn(usize) + Sync + Send>(&self, slabs: std::ops::Range<usize>, f: F) {
        if self.small() {
            slabs.for_each(f);
        } else {
            slabs.into_par_iter().with_min_len(self.min_slabs()).for_each(f);
        }
    }
    /// (sum, max) over slabs of `f(k)`, deterministic.
    pub fn sum_max_k<F: Fn(usize) -> (Real, Real) + Sync + Send>(
        &self,
        partials: &mut Vec<(Real, Real)>,
        f: F,
    ) -> (Real, Real) {
        let n = self.m[2];
        partials.resize(n, (0.0, 0.0));
        if self.small() {
            partials[..n].iter_mut().enumerate().for_each(|(k, p)| *p = f(k));
        } else {
            let ms = self.min_slabs();
            partials[..n].par_iter_mut().with_min_len(ms).enumerate().for_each(|(k, p)| *p = f(k));
        }
        let mut s = 0.0;
        let mut m: Real = 0.0;
        for &(a, b) in &partials[..n] {
            s += a;
            m = m.max(b);
        }
        (s, m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

    /// `first(k)` sets `a[k]` from `b[k-1..=k+1]`, `second(k)` sets `b[k]` from
    /// `a[k-1..=k+1]` (the dependence of a red and a black half-sweep).
    fn passes(n: usize, fused: bool, spans: &Spans) -> Vec<u64> {
        let a: Vec<AtomicU64> = (0..n).map(|k| AtomicU64::new((k as f64 * 0.37).to_bits())).collect();
        let b: Vec<AtomicU64> = (0..n).map(|k| AtomicU64::new((k as f64 * 1.91 + 0.5).to_bits())).collect();
        let get = |v: &[AtomicU64], k: isize| {
            if k < 0 || k as usize >= n {
                0.0
            } else {
                f64::from_bits(v[k as usize].load(Relaxed))
            }
        };
        let first = |k: usize| {
            let k_ = k as isize;
            let x = 0.25 * get(&b, k_ - 1) + 0.5 * get(&b, k_) - 0.125 * get(&b, k_ + 1) + get(&a, k_).sqrt();
            a[k].store(x.to_bits(), Relaxed);
        };
        let second = |k: usize| {
            let k_ = k as isize;
            let x = 0.3 * get(&a, k_ - 1) - 0.7 * get(&a, k_) + 0.2 * get(&a, k_ + 1) + get(&b, k_) * 0.5;
            b[k].store(x.to_bits(), Relaxed);
        };
        if fused {
            spans.par_balanced_fused(first, second);
        } else {
            (0..n).for_each(first);
            (0..n).for_each(second);
        }
        a.iter().chain(b.iter()).map(|x| x.load(Relaxed)).collect()
    }

    #[test]
    fn the_fused_pair_of_passes_equals_the_two_passes_bit_for_bit_for_any_thread_count() {
        for n in [1, 3, 4, 5, 7, 16, 33, 64] {
            // rows long enough that the spans are not `small` (the parallel path runs)
            let spans = Spans::new([MIN_LEN / n + 1, 1, n], |i, _, k| (i + k) % 5 != 0 || i > 3);
            let reference = passes(n, false, &spans);
            for threads in [1, 2, 3, 4, 8] {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                let got = pool.install(|| passes(n, true, &spans));
                assert_eq!(got, reference, "{n} slabs, {threads} threads");
            }
        }
    }
}
