//! Parallel plumbing shared by the hot loops: fixed-size chunking and a
//! shared-mutable slice for writes to disjoint indices from rayon tasks.
//!
//! Determinism rule of the crate: work is split into chunks of a fixed size
//! (never depending on the thread count), every chunk writes only its own
//! indices, and every floating-point reduction is done per chunk and then
//! summed sequentially in chunk order. Maxima and integer counts may be
//! reduced in any order (they are exact).

use std::marker::PhantomData;
use std::ops::Range;

/// Particles per chunk in particle loops.
pub(crate) const PARTICLE_CHUNK: usize = 512;

/// Number of chunks of size `ch` covering `n` items.
#[inline]
pub(crate) fn n_chunks(n: usize, ch: usize) -> usize {
    n.div_ceil(ch)
}

/// Index range of chunk `c`.
#[inline]
pub(crate) fn chunk_range(c: usize, ch: usize, n: usize) -> Range<usize> {
    let a = c * ch;
    a..((c + 1) * ch).min(n)
}

/// A mutable slice that rayon tasks may write concurrently, each task
/// touching only indices no other task touches.
pub(crate) struct SharedMut<'a, T> {
    ptr: *mut T,
    len: usize,
    _m: PhantomData<&'a mut [T]>,
}

// SAFETY: the wrapper only hands out access through `unsafe` methods whose
// contract is that concurrent users touch disjoint indices.
unsafe impl<T: Send> Send for SharedMut<'_, T> {}
unsafe impl<T: Send> Sync for SharedMut<'_, T> {}

impl<T> Clone for SharedMut<'_, T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for SharedMut<'_, T> {}

impl<'a, T> SharedMut<'a, T> {
    /// Wraps `s` for the lifetime of the borrow.
    pub(crate) fn new(s: &'a mut [T]) -> Self {
        SharedMut {
            ptr: s.as_mut_ptr(),
            len: s.len(),
            _m: PhantomData,
        }
    }

    /// Length of the wrapped slice.
    #[inline(always)]
    #[allow(dead_code)]
    pub(crate) fn len(&self) -> usize {
        self.len
    }

    /// Mutable reference to element `i`.
    ///
    /// # Safety
    /// `i < len`, and no other live reference to element `i` exists.
    #[inline(always)]
    #[allow(clippy::mut_from_ref)]
    pub(crate) unsafe fn get_mut(&self, i: usize) -> &mut T {
        debug_assert!(i < self.len);
        &mut *self.ptr.add(i)
    }
}

impl<T> SharedMut<'_, T> {
    /// Mutable sub-slice `r`.
    ///
    /// # Safety
    /// `r` lies inside the slice and overlaps no other live borrow.
    #[inline(always)]
    #[allow(clippy::mut_from_ref)]
    pub(crate) unsafe fn slice_mut(&self, r: Range<usize>) -> &mut [T] {
        debug_assert!(r.start <= r.end && r.end <= self.len);
        std::slice::from_raw_parts_mut(self.ptr.add(r.start), r.end - r.start)
    }
}

impl<T: Copy> SharedMut<'_, T> {
    /// Reads element `i`.
    ///
    /// # Safety
    /// `i < len` and no task writes element `i` concurrently.
    #[inline(always)]
    pub(crate) unsafe fn read(&self, i: usize) -> T {
        debug_assert!(i < self.len);
        *self.ptr.add(i)
    }

    /// Writes element `i`.
    ///
    /// # Safety
    /// `i < len` and no other task reads or writes element `i` concurrently.
    #[inline(always)]
    pub(crate) unsafe fn write(&self, i: usize, v: T) {
        debug_assert!(i < self.len);
        *self.ptr.add(i) = v;
    }
}
