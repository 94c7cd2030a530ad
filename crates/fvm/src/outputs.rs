//! The cell-centred outputs of a fluid step (what the coupling samples).
//!
//! Owns `FluidSolver::outputs`: from the committed state, per cell, the velocity
//! (mean of the two faces), the full and dynamic pressure, the pressure gradient
//! (aperture-weighted mean of the flux-carrying faces' gradients of `p_dyn`, plus
//! `rho g`), the viscous stress divergence per unit fluid volume and the material
//! acceleration (docs/formulation.md, "Outputs for the coupling"). The cell loop is a
//! row kernel over contiguous slices (selects instead of branches), with an AVX2
//! version picked at run time that performs the same operations in the same order.
//! It must not know about particles.

use crate::grid::{Grid, Layout};
use crate::par::{Spans, SyncPtr};
use crate::solver::{for_node_rows, Comp, FluidSolver};
use ifprs_core::{Real, Vec3};

/// What the outputs' row loop reads and writes.
#[derive(Clone, Copy)]
struct OutputRows<'a> {
    n: [usize; 3],
    lc: Layout,
    grid: &'a Grid,
    spans: &'a Spans,
    comps: &'a [Comp; 3],
    pd: &'a [Real],
    th: &'a [Real],
    solid: &'a [bool],
    /// Centre distances per axis (index `i + g`) and `g`.
    dc: [&'a [Real]; 3],
    g: usize,
    /// Whether the low / high boundary face of each axis carries flux (periodic or open).
    flux_face: [[bool; 2]; 3],
    rho: Real,
    grav: Vec3,
    x0: Vec3,
    dt: Real,
    is2d: bool,
    p: SyncPtr,
    p_dyn: SyncPtr,
    vel: [SyncPtr; 3],
    grad: [SyncPtr; 3],
    visc: [SyncPtr; 3],
    dudt: [SyncPtr; 3],
}

/// Cells per chunk of the row loop (the stack buffers of one row).
const CHUNK: usize = 64;

/// The outputs of the cells of slab `k`.
///
/// # Safety
/// The slab's cells are written by the calling task only; every offset stays inside
/// the padded arrays.
#[inline(always)]
unsafe fn output_slab(c: &OutputRows, k: usize) {
    let OutputRows { n, lc, grid, spans, comps, pd, th, solid, dc, g, flux_face, rho, grav, x0, dt, is2d, .. } = *c;
    for j in 0..n[1] {
        let (lo, hi) = spans.row(j, k);
        let mut i0 = lo;
        while i0 < hi {
            let i1 = hi.min(i0 + CHUNK);
            output_chunk(c, j, k, i0, i1, n, lc, grid, comps, pd, th, solid, dc, g, flux_face, rho, grav, x0, dt, is2d);
            i0 = i1;
        }
    }
}

#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn output_chunk(
    c: &OutputRows,
    j: usize,
    k: usize,
    i0: usize,
    i1: usize,
    n: [usize; 3],
    lc: Layout,
    grid: &Grid,
    comps: &[Comp; 3],
    pd: &[Real],
    th: &[Real],
    solid: &[bool],
    dc: [&[Real]; 3],
    g: usize,
    flux_face: [[bool; 2]; 3],
    rho: Real,
    grav: Vec3,
    x0: Vec3,
    dt: Real,
    is2d: bool,
) {
    let m = i1 - i0;
    let f0 = grid.index(i0, j, k);
    let c0 = lc.at(i0, j, k);
    let (thc, sol) = (&th[c0..c0 + m], &solid[f0..f0 + m]);
    let pdc = &pd[c0..c0 + m];
    // fluid cells (the others get the hydrostatic state)
    let mut fluid = [false; CHUNK];
    for q in 0..m {
        fluid[q] = !(sol[q] || thc[q] <= 0.0);
    }
    {
        let (po, pdo) = (c.p.slice(f0, m), c.p_dyn.slice(f0, m));
        for q in 0..m {
            let xc = grid.cell_center(i0 + q, j, k);
            let hyd = rho * grav.dot(&(xc - x0));
            po[q] = if fluid[q] { hyd + pdc[q] } else { hyd };
            pdo[q] = if fluid[q] { pdc[q] } else { 0.0 };
        }
    }
    for (a, comp) in comps.iter().enumerate() {
        let (vo, go, so, dd_o) =
            (c.vel[a].slice(f0, m), c.grad[a].slice(f0, m), c.visc[a].slice(f0, m), c.dudt[a].slice(f0, m));
        let rg = rho * grav[a];
        if a == 1 && is2d {
            for q in 0..m {
                vo[q] = 0.0;
                go[q] = rg;
                so[q] = 0.0;
                dd_o[q] = 0.0;
            }
            continue;
        }
        let s_a = lc.s[a];
        let p0 = comp.lay.at(i0, j, k);
        let p1 = p0 + comp.lay.s[a];
        let (u0, u1) = (&comp.u[p0..p0 + m], &comp.u[p1..p1 + m]);
        let (ap0, ap1) = (&comp.ap[p0..p0 + m], &comp.ap[p1..p1 + m]);
        let (af0, af1) = (&comp.af[p0..p0 + m], &comp.af[p1..p1 + m]);
        let (us0, us1) = (&comp.us[p0..p0 + m], &comp.us[p1..p1 + m]);
        let (adv0, adv1) = (&comp.adv[p0..p0 + m], &comp.adv[p1..p1 + m]);
        let (pdm, pdp) = (&pd[c0 - s_a..c0 - s_a + m], &pd[c0 + s_a..c0 + s_a + m]);
        let qa0 = [i0, j, k][a];
        for q in 0..m {
            // the two faces of the cell along a: index f and f + 1
            let f = if a == 0 { qa0 + q } else { qa0 };
            let uc = 0.5 * (u0[q] + u1[q]);
            // face weight for the pressure gradient: flux-carrying faces only
            let w0 = if f == 0 && !flux_face[a][0] { 0.0 } else { ap0[q] };
            let w1 = if f + 1 == n[a] && !flux_face[a][1] { 0.0 } else { ap1[q] };
            let gm = (pdc[q] - pdm[q]) / dc[a][f + g];
            let gpp = (pdp[q] - pdc[q]) / dc[a][f + 1 + g];
            let gp = if w0 + w1 > 0.0 { (w0 * gm + w1 * gpp) / (w0 + w1) } else { 0.0 };
            // face means over active faces
            let (a0, a1) = (ap0[q] > 0.0, ap1[q] > 0.0);
            let mut vs = 0.0;
            let mut ad = 0.0;
            vs = if a0 { vs + us0[q] / af0[q] } else { vs };
            ad = if a0 { ad + adv0[q] / af0[q] } else { ad };
            vs = if a1 { vs + us1[q] / af1[q] } else { vs };
            ad = if a1 { ad + adv1[q] / af1[q] } else { ad };
            // the mean of one or two faces: x / 2 is exactly x * 0.5, x / 1 is x
            if a0 && a1 {
                vs *= 0.5;
                ad *= 0.5;
            }
            let old = vo[q];
            let dd = if dt > 0.0 { (uc - old) / dt + ad } else { ad };
            let fl = fluid[q];
            vo[q] = if fl { uc } else { 0.0 };
            go[q] = if fl { rg + gp } else { rg };
            so[q] = if fl { rho * vs } else { 0.0 };
            dd_o[q] = if fl { dd } else { 0.0 };
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn output_slab_avx2(c: &OutputRows, k: usize) {
    output_slab(c, k)
}

#[cfg(not(target_arch = "x86_64"))]
unsafe fn output_slab_avx2(c: &OutputRows, k: usize) {
    output_slab(c, k)
}

impl FluidSolver {
    /// Cell-centred outputs from the committed state (`dt > 0`: Du/Dt includes
    /// (u_c^{n+1} - u_c^n)/dt, else only the advective part); `all_cells`: every cell
    /// of the box (construction, a new initial field), else the fluid cells' rows.
    pub(crate) fn outputs(&mut self, dt: Real, all_cells: bool) {
        // viscous output on faces (explicit + implicit wall part) into the scratch `us`
        for comp in self.comps.iter_mut() {
            if !comp.solved {
                continue;
            }
            let (up, vis) = (SyncPtr(comp.us.as_mut_ptr()), &comp.vis);
            // SAFETY: each row is visited by one task.
            for_node_rows(&comp.lay, &comp.spans, comp.full_range(), |p0, i0, i1, _, _| {
                unsafe { up.slice(p0, i1 - i0) }.copy_from_slice(&vis[p0..p0 + i1 - i0])
            });
            let u = &comp.u;
            // SAFETY: the nodes of the list are distinct (each task writes its own).
            crate::momentum::for_cut_nodes(&comp.cut, |cn| unsafe { up.write(cn.p, up.read(cn.p) - cn.aw * u[cn.p]) });
        }
        let bcs = self.params.boundaries;
        let per = self.per;
        let flux_face = [0, 1, 2].map(|a| [0, 1].map(|side| per[a] || bcs.get(a, side).is_open()));
        let [v0, v1, v2] = &mut self.vel;
        let [g0, g1, g2] = &mut self.grad_p;
        let [s0, s1, s2] = &mut self.visc;
        let [d0, d1, d2] = &mut self.dudt;
        let ptr = |c: &mut ifprs_core::Column<Real>| SyncPtr(c.as_mut_slice().as_mut_ptr());
        let rows = OutputRows {
            n: self.n,
            lc: self.lay_c,
            grid: &self.grid,
            spans: if all_cells { &self.all_spans } else { &self.cell_spans },
            comps: &self.comps,
            pd: &self.pd,
            th: &self.th,
            solid: self.geometry.solid_mask(),
            dc: [&self.sp.dc[0], &self.sp.dc[1], &self.sp.dc[2]],
            g: self.sp.g,
            flux_face,
            rho: self.params.density,
            grav: self.params.gravity,
            x0: self.params.hydrostatic_origin,
            dt,
            is2d: self.is2d,
            p: ptr(&mut self.p),
            p_dyn: ptr(&mut self.p_dyn),
            vel: [ptr(v0), ptr(v1), ptr(v2)],
            grad: [ptr(g0), ptr(g1), ptr(g2)],
            visc: [ptr(s0), ptr(s1), ptr(s2)],
            dudt: [ptr(d0), ptr(d1), ptr(d2)],
        };
        let wide = crate::multigrid::simd::wide_simd();
        let slab = |k: usize| {
            // SAFETY: slab k's cells are written by this task only; AVX2 only where detected.
            unsafe {
                if wide {
                    output_slab_avx2(&rows, k)
                } else {
                    output_slab(&rows, k)
                }
            }
        };
        rows.spans.par_k(slab);
    }
}
