//! The direct solve of the coarsest level.
//!
//! Owns [`Direct`]: the dense Cholesky factorisation (faer) of the coarsest
//! level's operator, refactored whenever the coefficients change, with a
//! rank-one term `s e e^T` for every connected group of unknowns that touches no
//! Dirichlet face (a closed box is pure Neumann: the term makes the factorisation
//! exist and solves the singular system on its range). It must not know about
//! the finer levels.

use super::coarse::Coarse;
use super::simd::Float;
use crate::error::FvmError;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt;
use faer::{Mat, Par};
use ifprs_core::Real;

pub(crate) struct Direct {
    chol: Mat<Real>,
    rhs: Mat<Real>,
    mem: MemBuffer,
    comp: Vec<u32>,
    queue: Vec<usize>,
}

impl Direct {
    pub fn new(n: usize) -> Direct {
        let req = llt::factor::cholesky_in_place_scratch::<Real>(n, Par::Seq, Default::default())
            .or(llt::solve::solve_in_place_scratch::<Real>(n, 1, Par::Seq));
        Direct {
            chol: Mat::zeros(n, n),
            rhs: Mat::zeros(n, 1),
            mem: MemBuffer::new(req),
            comp: vec![0; n],
            queue: Vec::with_capacity(n),
        }
    }

    /// Factors the operator of `lv` (`tolerance` only names the limit in the error).
    pub fn factor<F: Float>(&mut self, lv: &Coarse<F>, tolerance: Real) -> Result<(), FvmError> {
        let nd = lv.n;
        if nd == 0 {
            return Ok(());
        }
        let mut m = self.chol.as_mut();
        m.fill(0.0);
        for r in 0..nd {
            m[(r, r)] = lv.diag64[r];
            for e in lv.row[r] as usize..lv.row[r + 1] as usize {
                let c = lv.col[e] as usize;
                if c != r {
                    m[(r, c)] -= lv.val64[e];
                }
            }
        }
        // connected components of the graph; rank-one term for closed ones
        self.comp.fill(u32::MAX);
        let mut next = 0u32;
        for start in 0..nd {
            if self.comp[start] != u32::MAX {
                continue;
            }
            self.queue.clear();
            self.queue.push(start);
            self.comp[start] = next;
            let mut dir = 0.0;
            let mut dsum = 0.0;
            let mut qi = 0;
            while qi < self.queue.len() {
                let r = self.queue[qi];
                qi += 1;
                dir += lv.tdir[r];
                dsum += lv.diag64[r];
                for e in lv.row[r] as usize..lv.row[r + 1] as usize {
                    let c = lv.col[e] as usize;
                    if lv.val64[e] != 0.0 && self.comp[c] == u32::MAX {
                        self.comp[c] = next;
                        self.queue.push(c);
                    }
                }
            }
            if dir <= 0.0 {
                let members = self.queue.len();
                let s = if dsum > 0.0 { dsum / (members * members) as Real } else { 1.0 };
                for a in 0..members {
                    for b in 0..members {
                        let (ra, rb) = (self.queue[a], self.queue[b]);
                        m[(ra, rb)] += s;
                    }
                }
            }
            next += 1;
        }
        let stack = MemStack::new(&mut self.mem);
        llt::factor::cholesky_in_place(self.chol.as_mut(), Default::default(), Par::Seq, stack, Default::default())
            .map_err(|_| FvmError::SolverNotConverged { iterations: 0, residual: Real::INFINITY, tolerance })?;
        Ok(())
    }

    /// `lv.phi = A^-1 lv.rhs` with the factorisation of the last [`Direct::factor`].
    pub fn solve<F: Float>(&mut self, lv: &mut Coarse<F>) {
        if lv.n == 0 {
            return;
        }
        for r in 0..lv.n {
            self.rhs[(r, 0)] = lv.rhs[r].to_f64();
        }
        let stack = MemStack::new(&mut self.mem);
        llt::solve::solve_in_place(self.chol.as_ref(), self.rhs.as_mut(), Par::Seq, stack);
        for r in 0..lv.n {
            lv.phi[r] = F::from_f64(self.rhs[(r, 0)]);
        }
    }
}
