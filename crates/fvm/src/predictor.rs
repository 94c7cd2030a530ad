//! The predictor of the projection step (step 1 of `crate::solver`).
//!
//! Owns `FluidSolver::predictor`: per velocity component and face, the
//! semi-implicit update (implicit in the drag coefficient `K` and, at nodes next
//! to embedded walls, in the wall term `a_w`)
//!
//! ```text
//!   (alpha/dt + K/rho + a_w) u* = alpha u^n/dt + AB2[-N(u) + V(u)] + f/rho - alpha grad p_dyn^n / rho
//! ```
//!
//! and the velocity-correction coefficient `c_f = alpha_f / (rho (alpha_f/dt + K_f/rho + a_w))`.
//! The face loop is a row kernel over contiguous slices (selects, no branches), with
//! an AVX2 version picked at run time that performs the same operations in the same
//! order. It must not know about the pressure solve or the coupling.

use crate::grid::Layout;
use crate::par::{Spans, SyncPtr};
use crate::solver::FluidSolver;
use ifprs_core::Real;

/// What the predictor's row loop of one component reads and writes.
#[derive(Clone, Copy)]
struct PredictorRows<'a> {
    a: usize,
    lay: Layout,
    lc: Layout,
    spans: &'a Spans,
    range: [[usize; 2]; 3],
    /// Offset of the minus cell of a face in the cell layout.
    dm: usize,
    th: &'a [Real],
    dr: &'a [Real],
    fp: &'a [Real],
    pd: &'a [Real],
    u: &'a [Real],
    ap: &'a [Real],
    af: &'a [Real],
    ec: &'a [Real],
    ep: &'a [Real],
    /// Centre distances along the component's axis (index `i + g`) and `g`.
    dc: &'a [Real],
    g: usize,
    up: SyncPtr,
    cfp: SyncPtr,
    dt: Real,
    c1: Real,
    c0: Real,
    inv_rho: Real,
}

/// `face_mean` of `crate::solver` as selects (the same values).
#[inline(always)]
fn mean_sel(thm: Real, thp: Real, vm: Real, vp: Real, none: Real) -> Real {
    let (m, p) = (thm > 0.0, thp > 0.0);
    if m && p {
        0.5 * (vm + vp)
    } else if m {
        vm
    } else if p {
        vp
    } else {
        none
    }
}

/// The predictor on the faces of slab `k` of one component.
///
/// # Safety
/// The slab's output rows belong to the calling task; every offset stays inside the
/// padded arrays.
#[inline(always)]
unsafe fn predictor_slab(c: &PredictorRows, k: usize) {
    let PredictorRows {
        a,
        lay,
        lc,
        spans,
        range,
        dm,
        th,
        dr,
        fp,
        pd,
        u,
        ap,
        af,
        ec,
        ep,
        dc,
        g,
        up,
        cfp,
        dt,
        c1,
        c0,
        inv_rho,
    } = *c;
    for j in range[1][0]..range[1][1] {
        let (lo, hi) = spans.row(j, k);
        let (lo, hi) = (lo.max(range[0][0]), hi.min(range[0][1]));
        if lo >= hi {
            continue;
        }
        let n = hi - lo;
        let p0 = lay.at(lo, j, k);
        let cp0 = lc.at(lo, j, k);
        let (ap, af, u, ec, ep) = (&ap[p0..p0 + n], &af[p0..p0 + n], &u[p0..p0 + n], &ec[p0..p0 + n], &ep[p0..p0 + n]);
        let (thp, thm) = (&th[cp0..cp0 + n], &th[cp0 - dm..cp0 - dm + n]);
        let (drp, drm) = (&dr[cp0..cp0 + n], &dr[cp0 - dm..cp0 - dm + n]);
        let (fpp, fpm) = (&fp[cp0..cp0 + n], &fp[cp0 - dm..cp0 - dm + n]);
        let (pdp, pdm) = (&pd[cp0..cp0 + n], &pd[cp0 - dm..cp0 - dm + n]);
        let (uo, co) = (up.slice(p0, n), cfp.slice(p0, n));
        // the distance across the face: per node along x, one per row otherwise
        let fi0 = [lo, j, k][a];
        for q in 0..n {
            let dist = if a == 0 { dc[fi0 + q + g] } else { dc[fi0 + g] };
            let (mut uv, mut cv) = (0.0, 0.0);
            let alpha = af[q];
            let kf = mean_sel(thm[q], thp[q], drm[q], drp[q], 0.0);
            let ff = mean_sel(thm[q], thp[q], fpm[q], fpp[q], 0.0);
            let gp = (pdp[q] - pdm[q]) / dist;
            let e = c1 * ec[q] + c0 * ep[q];
            let d = alpha / dt + kf * inv_rho;
            let rhs = alpha * u[q] / dt + e + ff * inv_rho - alpha * gp * inv_rho;
            if ap[q] > 0.0 {
                uv = rhs / d;
                cv = alpha * inv_rho / d;
            }
            uo[q] = uv;
            co[q] = cv;
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn predictor_slab_avx2(c: &PredictorRows, k: usize) {
    predictor_slab(c, k)
}

#[cfg(not(target_arch = "x86_64"))]
unsafe fn predictor_slab_avx2(c: &PredictorRows, k: usize) {
    predictor_slab(c, k)
}

impl FluidSolver {
    /// Predictor u* and the correction coefficients c_f.
    pub(crate) fn predictor(&mut self, dt: Real, c1: Real, c0: Real) {
        let rho = self.params.density;
        let inv_rho = 1.0 / rho;
        let lc = self.lay_c;
        let wide = crate::multigrid::simd::wide_simd();
        for a in 0..3 {
            let (th, dr, fp, pd) = (&self.th, &self.drag_pad, &self.fpad[a], &self.pd);
            let sp = &self.sp;
            let comp = &mut self.comps[a];
            if !comp.solved {
                continue;
            }
            let (up, cfp) = (SyncPtr(comp.us.as_mut_ptr()), SyncPtr(comp.cf.as_mut_ptr()));
            let rows = PredictorRows {
                a,
                lay: comp.lay,
                lc,
                spans: &comp.spans,
                range: comp.range,
                dm: lc.s[a],
                th,
                dr,
                fp,
                pd,
                u: &comp.u,
                ap: &comp.ap,
                af: &comp.af,
                ec: &comp.e,
                ep: &comp.eprev,
                dc: &sp.dc[a],
                g: sp.g,
                up,
                cfp,
                dt,
                c1,
                c0,
                inv_rho,
            };
            let slab = |k: usize| {
                // SAFETY: slab k's rows are written by this task only; AVX2 only where detected.
                unsafe {
                    if wide {
                        predictor_slab_avx2(&rows, k)
                    } else {
                        predictor_slab(&rows, k)
                    }
                }
            };
            let r2 = comp.range[2];
            comp.spans.par_slabs(r2[0]..r2[1], slab);
            let af = &comp.af;
            // embedded-wall term, point implicit: D -> D + a_w
            crate::momentum::for_cut_nodes(&comp.cut, |cn| {
                let p = cn.p;
                // SAFETY: the nodes of the list are distinct (each task writes its own).
                unsafe {
                    let cf = cfp.read(p);
                    if cf > 0.0 {
                        let d = af[p] * inv_rho / cf;
                        let f = d / (d + cn.aw);
                        up.write(p, up.read(p) * f);
                        cfp.write(p, cf * f);
                    }
                }
            });
        }
        self.boundary_predictor(dt);
    }
}
