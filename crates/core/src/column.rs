//! Copy-on-write columns for structure-of-arrays state.
//!
//! Engine state (particle positions, fluid velocity, ...) is stored as one
//! [`Column`] per component. A snapshot ([`Column::share`]) hands out the
//! same allocation behind an `Arc` without copying, so Arrow tables built
//! from it point at engine memory. When the engine next writes
//! ([`Column::as_mut_slice`]) while a snapshot is still alive, the column is
//! copied first (copy on write), so a snapshot never changes under its reader.

use std::sync::Arc;

/// One component of structure-of-arrays state, shared copy-on-write.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Column<T: Clone> {
    data: Arc<Vec<T>>,
}

impl<T: Clone> Column<T> {
    /// Column owning `v`.
    pub fn from_vec(v: Vec<T>) -> Self {
        Column { data: Arc::new(v) }
    }

    /// Column of `n` copies of `value`.
    pub fn filled(n: usize, value: T) -> Self {
        Column::from_vec(vec![value; n])
    }

    /// Number of elements.
    #[inline]
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// True when empty.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Read access.
    #[inline]
    pub fn as_slice(&self) -> &[T] {
        &self.data
    }

    /// Write access; copies the data first if a snapshot still shares it.
    #[inline]
    pub fn as_mut_slice(&mut self) -> &mut [T] {
        Arc::make_mut(&mut self.data).as_mut_slice()
    }

    /// Mutable access to the underlying vector (for push / truncate / retain).
    #[inline]
    pub fn vec_mut(&mut self) -> &mut Vec<T> {
        Arc::make_mut(&mut self.data)
    }

    /// A zero-copy, immutable snapshot of the current contents.
    #[inline]
    pub fn share(&self) -> Arc<Vec<T>> {
        Arc::clone(&self.data)
    }

    /// Address of the first element (used by tests that prove zero-copy export).
    pub fn address(&self) -> usize {
        self.data.as_ptr() as usize
    }
}

impl<T: Clone> std::ops::Index<usize> for Column<T> {
    type Output = T;
    #[inline(always)]
    fn index(&self, i: usize) -> &T {
        &self.data[i]
    }
}

impl<T: Clone> From<Vec<T>> for Column<T> {
    fn from(v: Vec<T>) -> Self {
        Column::from_vec(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn snapshot_shares_memory_until_the_engine_writes() {
        let mut c = Column::from_vec(vec![1.0, 2.0, 3.0]);
        let snap = c.share();
        assert_eq!(snap.as_ptr() as usize, c.address());
        c.as_mut_slice()[0] = 10.0;
        // The snapshot kept its values; the column moved to a fresh copy.
        assert_eq!(snap[0], 1.0);
        assert_eq!(c[0], 10.0);
        assert_ne!(snap.as_ptr() as usize, c.address());
    }

    #[test]
    fn writing_without_a_snapshot_does_not_copy() {
        let mut c = Column::from_vec(vec![0.0f64; 4]);
        let a = c.address();
        c.as_mut_slice()[1] = 1.0;
        assert_eq!(a, c.address());
    }
}
