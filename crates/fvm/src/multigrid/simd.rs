//! Row kernels of the structured fine level, in single or double precision,
//! with 256-bit vectors where the CPU has them.
//!
//! Owns [`Float`] (the element type of the V-cycle: `f32` for the
//! single-precision preconditioner, `f64` otherwise) and the two inner loops the
//! pressure solve spends most of its time in: the 7-point operator applied along
//! one row of the unit-stride axis ([`lx_row_dispatch`]) and the red-black
//! Gauss-Seidel update of one colour of a row ([`gs_row_dispatch`]). Each has a
//! baseline version and an AVX2 one (8 lanes in `f32`, 4 in `f64`), picked at
//! run time by [`wide_simd`] (feature detection, so the wheel stays portable).
//! Both versions perform the same IEEE operations in the same order (no fused
//! multiply-add), so the choice never changes a result. It must not know about
//! levels, hierarchies or Krylov.

use super::coarse::{Ell, LANES};
use crate::par::SendPtr;
use std::ops::{Add, AddAssign, Mul, Sub, SubAssign};

/// True when the row kernels may use 256-bit vectors: [`ifprs_core::cpu::wide_simd`].
#[inline]
pub(crate) fn wide_simd() -> bool {
    ifprs_core::cpu::wide_simd()
}

/// The floating-point type of a V-cycle (`f32` or `f64`).
pub(crate) trait Float:
    Copy
    + Default
    + Send
    + Sync
    + PartialEq
    + PartialOrd
    + std::fmt::Debug
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + AddAssign
    + SubAssign
    + 'static
{
    const ZERO: Self;
    fn from_f64(v: f64) -> Self;
    fn to_f64(self) -> f64;
}

impl Float for f32 {
    const ZERO: f32 = 0.0;
    #[inline(always)]
    fn from_f64(v: f64) -> f32 {
        v as f32
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self as f64
    }
}

impl Float for f64 {
    const ZERO: f64 = 0.0;
    #[inline(always)]
    fn from_f64(v: f64) -> f64 {
        v
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self
    }
}

/// The coefficient arrays of one structured level (padded layout; `t[a][c]` is
/// the conductance of the minus face of cell `c` along axis `a`).
#[derive(Clone, Copy)]
pub(crate) struct Stencil<'a, F> {
    pub t: [&'a [F]; 3],
    pub diag: &'a [F],
    pub inv_diag: &'a [F],
    pub rhs: &'a [F],
    /// Strides of axes 1 and 2 (axis 0 has stride 1).
    pub s1: usize,
    pub s2: usize,
}

/// `out[i] = (L x)_c` for the cells `c = c0 + i` of one row (0 where the cell
/// carries no unknown); `RES`: `rhs_c - (L x)_c` instead. `A2`: axis 2 couples
/// (false on the flat axis of 2D mode).
#[inline(always)]
fn lx_row<F: Float, const RES: bool, const A2: bool>(st: &Stencil<F>, x: &[F], c0: usize, out: &mut [F]) {
    let n = out.len();
    let (s1, s2) = (st.s1, st.s2);
    let c = c0;
    let (d, iv, rh) = (&st.diag[c..c + n], &st.inv_diag[c..c + n], &st.rhs[c..c + n]);
    let (ax, bx) = (&st.t[0][c..c + n], &st.t[0][c + 1..c + 1 + n]);
    let (ay, by) = (&st.t[1][c..c + n], &st.t[1][c + s1..c + s1 + n]);
    let (x0, xm, xp) = (&x[c..c + n], &x[c - 1..c - 1 + n], &x[c + 1..c + 1 + n]);
    let (ym, yp) = (&x[c - s1..c - s1 + n], &x[c + s1..c + s1 + n]);
    if A2 {
        let (az, bz) = (&st.t[2][c..c + n], &st.t[2][c + s2..c + s2 + n]);
        let (zm, zp) = (&x[c - s2..c - s2 + n], &x[c + s2..c + s2 + n]);
        for i in 0..n {
            let v = d[i] * x0[i]
                - ax[i] * xm[i]
                - bx[i] * xp[i]
                - ay[i] * ym[i]
                - by[i] * yp[i]
                - az[i] * zm[i]
                - bz[i] * zp[i];
            let v = if RES { rh[i] - v } else { v };
            out[i] = if iv[i] != F::ZERO { v } else { F::ZERO };
        }
    } else {
        for i in 0..n {
            let v = d[i] * x0[i] - ax[i] * xm[i] - bx[i] * xp[i] - ay[i] * ym[i] - by[i] * yp[i];
            let v = if RES { rh[i] - v } else { v };
            out[i] = if iv[i] != F::ZERO { v } else { F::ZERO };
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn lx_row_avx2<F: Float, const RES: bool, const A2: bool>(st: &Stencil<F>, x: &[F], c0: usize, out: &mut [F]) {
    lx_row::<F, RES, A2>(st, x, c0, out)
}

/// [`lx_row`] with 256-bit vectors where `wide` (from [`wide_simd`]).
#[inline(always)]
pub(crate) fn lx_row_dispatch<F: Float, const RES: bool, const A2: bool>(
    wide: bool,
    st: &Stencil<F>,
    x: &[F],
    c0: usize,
    out: &mut [F],
) {
    #[cfg(target_arch = "x86_64")]
    if wide {
        // SAFETY: AVX2 is available (checked by `wide_simd`).
        return unsafe { lx_row_avx2::<F, RES, A2>(st, x, c0, out) };
    }
    let _ = wide;
    lx_row::<F, RES, A2>(st, x, c0, out)
}

/// Red-black Gauss-Seidel update of the cells of one colour in the row
/// `[c0, c0 + len)`: `phi_c = (rhs_c + sum_nb T phi_nb) / diag_c`, where the
/// first cell has the colour iff `skip == 0`. The update is computed for the
/// whole row into a small buffer (contiguous loads, so it vectorises) and
/// stored on the cells of the colour only.
///
/// # Safety
/// Indices `c0 - s2 .. c0 + len + s2` are inside the arrays; no other task
/// writes cells this row reads, and no other task reads the row's cells of
/// this colour (see [`crate::par::Spans::par_balanced_two_phase`]).
#[inline(always)]
unsafe fn gs_row<F: Float, const A2: bool>(phi: SendPtr<F>, st: &Stencil<F>, c0: usize, len: usize, skip: usize) {
    const W: usize = 64;
    let (s1, s2) = (st.s1, st.s2);
    let mut tmp = [F::ZERO; W];
    let mut off = 0;
    while off < len {
        let n = W.min(len - off);
        let c = c0 + off;
        {
            let ph = phi.0 as *const F;
            let rd = |o: usize| std::slice::from_raw_parts(ph.add(o), n);
            let (pxm, pxp, pym, pyp) = (rd(c - 1), rd(c + 1), rd(c - s1), rd(c + s1));
            let (ax, bx) = (&st.t[0][c..c + n], &st.t[0][c + 1..c + 1 + n]);
            let (ay, by) = (&st.t[1][c..c + n], &st.t[1][c + s1..c + s1 + n]);
            let (rh, iv) = (&st.rhs[c..c + n], &st.inv_diag[c..c + n]);
            let tm = &mut tmp[..n];
            if A2 {
                let (pzm, pzp) = (rd(c - s2), rd(c + s2));
                let (az, bz) = (&st.t[2][c..c + n], &st.t[2][c + s2..c + s2 + n]);
                for i in 0..n {
                    let mut s = rh[i] + ax[i] * pxm[i] + bx[i] * pxp[i] + ay[i] * pym[i] + by[i] * pyp[i];
                    s += az[i] * pzm[i] + bz[i] * pzp[i];
                    tm[i] = s * iv[i];
                }
            } else {
                for i in 0..n {
                    let s = rh[i] + ax[i] * pxm[i] + bx[i] * pxp[i] + ay[i] * pym[i] + by[i] * pyp[i];
                    tm[i] = s * iv[i];
                }
            }
        }
        let mut i = (skip + off) % 2;
        while i < n {
            *phi.0.add(c + i) = tmp[i];
            i += 2;
        }
        off += n;
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn gs_row_avx2<F: Float, const A2: bool>(phi: SendPtr<F>, st: &Stencil<F>, c0: usize, len: usize, skip: usize) {
    gs_row::<F, A2>(phi, st, c0, len, skip)
}

/// [`gs_row`] with 256-bit vectors where `wide`.
///
/// # Safety
/// As [`gs_row`].
#[inline(always)]
pub(crate) unsafe fn gs_row_dispatch<F: Float, const A2: bool>(
    wide: bool,
    phi: SendPtr<F>,
    st: &Stencil<F>,
    c0: usize,
    len: usize,
    skip: usize,
) {
    #[cfg(target_arch = "x86_64")]
    if wide {
        return gs_row_avx2::<F, A2>(phi, st, c0, len, skip);
    }
    let _ = wide;
    gs_row::<F, A2>(phi, st, c0, len, skip)
}

/// One pass of [`ell_rows`]: the chunks `chunks` of `ell`, the right-hand side, the
/// per-row factor `w` (inverse diagonal or diagonal), the iterate `x` and the output.
#[derive(Clone, Copy)]
pub(crate) struct EllPass<'a, F> {
    pub ell: &'a Ell<F>,
    pub chunks: (usize, usize),
    pub rhs: &'a [F],
    pub w: &'a [F],
    pub x: SendPtr<F>,
    pub out: SendPtr<F>,
}

/// The rows of the sliced-ELL chunks of a coarse level ([`super::coarse::Ell`]),
/// each row's terms taken in its compressed-row order (the bits of the row-by-row
/// loops), the rows of a chunk advancing together: `RES == false`: a Gauss-Seidel
/// update, `x_r = (rhs_r + sum_e T_e x_col(e)) * w_r` (`w`: the inverse diagonal;
/// `out` is `x`); `RES == true`: the residual, `out_r = rhs_r - (w_r x_r - sum_e T_e
/// x_col(e))` (`w`: the diagonal).
///
/// # Safety
/// The chunks' rows of `out` are written by the calling task only, and no task
/// writes a row of `x` they read meanwhile; every column is inside `x`.
#[inline(always)]
unsafe fn ell_rows<F: Float, const RES: bool>(p: EllPass<F>) {
    let EllPass { ell, chunks: (a, b), rhs, w, x, out } = p;
    for g in a..b {
        let [r0, rows, base, width] = ell.chunks[g].map(|v| v as usize);
        let len = &ell.len[g * LANES..g * LANES + LANES];
        let mut s = [F::ZERO; LANES];
        for q in 0..rows {
            s[q] = if RES { w[r0 + q] * x.read(r0 + q) } else { rhs[r0 + q] };
        }
        for k in 0..width {
            let o = base + k * LANES;
            let (cols, vals) = (&ell.col[o..o + LANES], &ell.val[o..o + LANES]);
            for q in 0..LANES {
                let tx = vals[q] * x.read(cols[q] as usize);
                let t = if RES { s[q] - tx } else { s[q] + tx };
                s[q] = if (k as u32) < len[q] { t } else { s[q] };
            }
        }
        for q in 0..rows {
            out.write(r0 + q, if RES { rhs[r0 + q] - s[q] } else { s[q] * w[r0 + q] });
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn ell_rows_avx2<F: Float, const RES: bool>(p: EllPass<F>) {
    ell_rows::<F, RES>(p)
}

/// [`ell_rows`] with 256-bit vectors where `wide`.
///
/// # Safety
/// As [`ell_rows`].
#[inline(always)]
pub(crate) unsafe fn ell_rows_dispatch<F: Float, const RES: bool>(wide: bool, p: EllPass<F>) {
    #[cfg(target_arch = "x86_64")]
    if wide {
        return ell_rows_avx2::<F, RES>(p);
    }
    let _ = wide;
    ell_rows::<F, RES>(p)
}
