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

impl SyncPtr {
    /// # Safety
    /// `i` in bounds; no other task writes element `i` concurrently and no
    /// other task reads it while this one writes.
    #[inline(always)]
    pub unsafe fn write(self, i: usize, v: Real) {
        *self.0.add(i) = v;
    }
    /// # Safety
    /// `i` in bounds; nobody writes element `i` concurrently.
    #[inline(always)]
    pub unsafe fn read(self, i: usize) -> Real {
        *self.0.add(i)
    }
}

/// Sum over `k in 0..n` of `f(k)`, computed in parallel into `partials`
/// (resized without reallocation when capacity allows) and added in order.
pub(crate) fn sum_slabs<F: Fn(usize) -> Real + Sync + Send>(
    n: usize,
    slab: usize,
    partials: &mut Vec<Real>,
    f: F,
) -> Real {
    partials.resize(n, 0.0);
    partials[..n]
        .par_iter_mut()
        .with_min_len(slabs_min(slab))
        .enumerate()
        .for_each(|(k, p)| *p = f(k));
    partials[..n].iter().sum()
}

/// Like [`sum_slabs`] for a pair (sum, max) per slab: returns (sum of sums, max of maxes).
pub(crate) fn sum_max_slabs<F: Fn(usize) -> (Real, Real) + Sync + Send>(
    n: usize,
    slab: usize,
    partials: &mut Vec<(Real, Real)>,
    f: F,
) -> (Real, Real) {
    partials.resize(n, (0.0, 0.0));
    partials[..n]
        .par_iter_mut()
        .with_min_len(slabs_min(slab))
        .enumerate()
        .for_each(|(k, p)| *p = f(k));
    let mut s = 0.0;
    let mut m: Real = 0.0;
    for &(a, b) in &partials[..n] {
        s += a;
        m = m.max(b);
    }
    (s, m)
}

/// Max over slabs with the location of the maximum (first in slab order on ties).
pub(crate) fn argmax_slabs<F: Fn(usize) -> (Real, usize) + Sync + Send>(
    n: usize,
    slab: usize,
    partials: &mut Vec<(Real, usize)>,
    f: F,
) -> (Real, usize) {
    partials.resize(n, (0.0, 0));
    partials[..n]
        .par_iter_mut()
        .with_min_len(slabs_min(slab))
        .enumerate()
        .for_each(|(k, p)| *p = f(k));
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
