//! Momentum kernels of the MAC discretisation.
//!
//! Owns the explicit operator of the predictor for one velocity component on
//! its faces:
//!
//! * advection `N(u) = (1/V_u) sum_e F_e (u_e - u_P)` (conservative flux form
//!   minus u times the discrete continuity error, i.e. `alpha u.grad u`;
//!   `F_e` are the alpha- and aperture-weighted volume fluxes averaged from
//!   the pressure-cell faces, `u_e` the face value of the chosen
//!   [`AdvectionScheme`]);
//! * viscous and sub-grid stress `(1/rho) div(alpha tau)` with
//!   `tau = rho nu_eff (grad u + grad u^T - 2/3 div u I)`, written as a
//!   variable-coefficient Laplacian (`alpha nu_eff` at cell centres and edge
//!   means) plus the transpose / dilatation part;
//! * the embedded no-slip wall: at a node whose neighbour lies across the
//!   wall the Laplacian uses the Shortley-Weller stencil with the wall at its
//!   sub-cell distance `xi h` (linear interpolation of the signed distance
//!   between the two nodes); the wall term `-a_w u_P` is returned separately
//!   and treated point-implicitly by the predictor;
//! * the WALE / Smagorinsky sub-grid viscosity and kinetic energy.
//!
//! The ghost layers the stencils read are filled by [`crate::ghosts`].
//!
//! It must not know about the pressure solve or the coupling.

use crate::geometry::face_index;
use crate::ghosts::{fill_cell_ghosts, fill_face_ghosts, CellGhost};
use crate::grid::Layout;
use crate::par::SyncPtr;
use crate::params::{AdvectionScheme, EmbeddedWall, Turbulence};
use crate::solver::{for_node_rows, FluidSolver};
use ifprs_core::Real;
use rayon::prelude::*;

/// A velocity node next to an embedded wall.
#[derive(Clone, Copy, Debug)]
pub(crate) struct CutNode {
    /// Padded index in the component layout.
    pub p: usize,
    /// Wall position as a fraction of the node spacing towards
    /// (-x, +x, -y, +y, -z, +z); infinity where the neighbour is fluid.
    pub xi: [Real; 6],
    /// Implicit wall coefficient a_w [alpha / s] of the current level.
    pub aw: Real,
    /// Explicit viscous term of the current level.
    pub vis: Real,
}

/// Calls `f` for every node of a cut-node list, in parallel where the list is long.
/// The nodes of one list are distinct, so `f` may write its own node's entries of
/// the component's arrays (through a [`SyncPtr`]) while other tasks write theirs.
pub(crate) fn for_cut_nodes<F: Fn(&CutNode) + Sync + Send>(cut: &[CutNode], f: F) {
    if cut.len() < 2 * CUT_MIN_LEN {
        cut.iter().for_each(f);
    } else {
        cut.par_iter().with_min_len(CUT_MIN_LEN).for_each(f);
    }
}

/// Cut nodes per task of [`for_cut_nodes`].
const CUT_MIN_LEN: usize = 2048;

/// Face value of the advected velocity between `l` and `r` (neighbours `ll`, `rr`)
/// for a volume flux `f` (> 0 from l to r); `LL`: limited linear, else central.
/// Branch-free (selects), so that the row loops vectorise.
#[inline(always)]
fn interp<const LL: bool>(ll: Real, l: Real, r: Real, rr: Real, f: Real) -> Real {
    if !LL {
        return 0.5 * (l + r);
    }
    let pos = f >= 0.0;
    let u = if pos { ll } else { rr };
    let c = if pos { l } else { r };
    let d = if pos { r } else { l };
    let dd = d - c;
    let du = c - u;
    // psi = clamp(2 du / dd, 0, 1) (limited linear); `c + 0.5 psi dd` is `c + du`
    // where the ratio is below 1, so no division is needed
    let inc = if du * dd <= 0.0 {
        0.0
    } else if 2.0 * du.abs() >= dd.abs() {
        0.5 * dd
    } else {
        du
    };
    c + inc
}

impl FluidSolver {
    /// Fills the velocity ghost layers of component `a` from the boundary
    /// conditions (walls: mirror about the wall with the wall velocity; free
    /// slip: symmetric; open: zero gradient; periodic: wrap), and sets wall
    /// boundary nodes to zero.
    pub(crate) fn fill_velocity_ghosts(&mut self, a: usize) {
        let n = self.n;
        let per = self.per;
        let bcs = self.params.boundaries;
        let comp = &mut self.comps[a];
        if !comp.solved {
            return;
        }
        fill_face_ghosts(&comp.lay, a, n, per, &bcs, &mut comp.u, &comp.ap, false);
    }

    /// Volume fluxes A S alpha u of component `a` (with periodic ghosts).
    pub(crate) fn compute_flux(&mut self, a: usize) {
        let n = self.n;
        let per = self.per;
        let bcs = self.params.boundaries;
        let grid = &self.grid;
        let comp = &mut self.comps[a];
        if !comp.solved {
            return;
        }
        let lay = comp.lay;
        let (b, c) = ((a + 1) % 3, (a + 2) % 3);
        let (u, ap, af) = (&comp.u, &comp.ap, &comp.af);
        let fp = SyncPtr(comp.flux.as_mut_ptr());
        let (wb, wc) = (grid.widths(b), grid.widths(c));
        for_node_rows(&lay, &comp.spans, comp.full_range(), |p0, i0, i1, j, k| {
            let n = i1 - i0;
            let (ap, af, u) = (&ap[p0..p0 + n], &af[p0..p0 + n], &u[p0..p0 + n]);
            // SAFETY: each row is visited by one task.
            crate::par::each_out(unsafe { fp.slice(p0, n) }, |q| {
                let qq = [i0 + q, j, k];
                let s = wb[qq[b]] * wc[qq[c]];
                ap[q] * s * af[q] * u[q]
            });
        });
        fill_face_ghosts(&lay, a, n, per, &bcs, &mut comp.flux, &comp.ap, true);
    }

    /// alpha * (nu + nu_sgs) at cell centres (solid cells: nu), ghosts zero-gradient.
    pub(crate) fn compute_kc(&mut self) {
        let n = self.n;
        let lc = self.lay_c;
        let nu = self.params.kinematic_viscosity;
        let grid = &self.grid;
        let (th, al, sgs) = (&self.th, &self.alpha_pad, self.nu_sgs.as_slice());
        let kp = SyncPtr(self.kc.as_mut_ptr());
        let cs = &self.cell_spans;
        cs.par_k(|k| {
            for j in 0..n[1] {
                let (lo, hi) = cs.row(j, k);
                for i in lo..hi {
                    let c = lc.at(i, j, k);
                    let v = if th[c] > 0.0 { al[c] * (nu + sgs[grid.index(i, j, k)]) } else { nu };
                    // SAFETY: slab k is written by this task only.
                    unsafe { kp.write(c, v) };
                }
            }
        });
        fill_cell_ghosts(&lc, n, self.per, &mut self.kc, |_, _| CellGhost::ZeroGradient);
    }

    /// Sub-grid viscosity and kinetic energy at cell centres from the current velocity.
    pub(crate) fn les(&mut self) {
        let (coef, wale) = match self.params.turbulence {
            Turbulence::Laminar => {
                if self.steps == 0 || self.nu_sgs.as_slice().iter().any(|&v| v != 0.0) {
                    self.nu_sgs.as_mut_slice().fill(0.0);
                    self.k_sgs.as_mut_slice().fill(0.0);
                }
                return;
            }
            Turbulence::Smagorinsky { cs } => (cs, false),
            Turbulence::Wale { cw } => (cw, true),
        };
        const CK: Real = 0.094;
        let n = self.n;
        let lc = self.lay_c;
        let grid = &self.grid;
        let th = &self.th;
        let comps = &self.comps;
        let sv = &self.sv;
        let is2d = self.is2d;
        let flat_axis = self.flat;
        let nptr = SyncPtr(self.nu_sgs.as_mut_slice().as_mut_ptr());
        let kptr = SyncPtr(self.k_sgs.as_mut_slice().as_mut_ptr());
        let cs = &self.cell_spans;
        cs.par_k(|k| {
            for j in 0..n[1] {
                let (lo, hi) = cs.row(j, k);
                for i in lo..hi {
                    let flat = grid.index(i, j, k);
                    let q = [i, j, k];
                    let mut nu_t = 0.0;
                    let mut delta = 1.0;
                    if th[lc.at(i, j, k)] > 0.0 {
                        let mut g = [[0.0 as Real; 3]; 3];
                        for a in 0..3 {
                            if a == 1 && is2d {
                                continue;
                            }
                            let c = &comps[a];
                            let p0 = c.lay.at(i, j, k);
                            let p1 = p0 + c.lay.s[a];
                            g[a][a] = (c.u[p1] - c.u[p0]) / grid.widths(a)[q[a]];
                            for b in 0..3 {
                                if b == a || flat_axis[b] {
                                    continue;
                                }
                                let sb = c.lay.s[b];
                                let ucp = 0.5 * (c.u[p0 + sb] + c.u[p1 + sb]);
                                let ucm = 0.5 * (c.u[p0 - sb] + c.u[p1 - sb]);
                                let jb = q[b] as isize;
                                g[a][b] = (ucp - ucm) / (sv.dc(b, jb) + sv.dc(b, jb + 1));
                            }
                        }
                        delta = if is2d {
                            (grid.widths(0)[i] * grid.widths(2)[k]).sqrt()
                        } else {
                            (grid.widths(0)[i] * grid.widths(1)[j] * grid.widths(2)[k]).cbrt()
                        };
                        let mut ss = 0.0;
                        for a in 0..3 {
                            for b in 0..3 {
                                let s = 0.5 * (g[a][b] + g[b][a]);
                                ss += s * s;
                            }
                        }
                        nu_t = if !wale {
                            (coef * delta).powi(2) * (2.0 * ss).sqrt()
                        } else {
                            let mut g2 = [[0.0 as Real; 3]; 3];
                            for a in 0..3 {
                                for b in 0..3 {
                                    g2[a][b] = (0..3).map(|c| g[a][c] * g[c][b]).sum();
                                }
                            }
                            let tr = (g2[0][0] + g2[1][1] + g2[2][2]) / 3.0;
                            let mut sd = 0.0;
                            for a in 0..3 {
                                for b in 0..3 {
                                    let v = 0.5 * (g2[a][b] + g2[b][a]) - if a == b { tr } else { 0.0 };
                                    sd += v * v;
                                }
                            }
                            let den = ss.powf(2.5) + sd.powf(1.25);
                            if den > 0.0 {
                                (coef * delta).powi(2) * sd.powf(1.5) / den
                            } else {
                                0.0
                            }
                        };
                        if !nu_t.is_finite() {
                            nu_t = 0.0;
                        }
                    }
                    let kk = (nu_t / (CK * delta)).powi(2);
                    // SAFETY: each flat cell index is written by the task of its slab only.
                    unsafe {
                        nptr.write(flat, nu_t);
                        kptr.write(flat, kk);
                    }
                }
            }
        });
    }

    /// Explicit advection and viscous terms of component `a` at the current level
    /// (also `e = vis - adv`, the explicit part of the predictor).
    pub(crate) fn explicit_terms(&mut self, a: usize) {
        let mut adv = std::mem::take(&mut self.comps[a].adv);
        let mut vis = std::mem::take(&mut self.comps[a].vis);
        let mut e = std::mem::take(&mut self.comps[a].e);
        if self.comps[a].solved {
            let ll = self.params.advection == AdvectionScheme::LimitedLinear;
            let (fb, fc) = (self.flat[(a + 1) % 3], self.flat[(a + 2) % 3]);
            macro_rules! dispatch {
                ($($a:literal),*) => {
                    match (a, ll, fb, fc) {
                        $(
                            ($a, true, false, false) => self.explicit_kernel::<$a, true, false, false>(&mut adv, &mut vis, &mut e),
                            ($a, true, true, false) => self.explicit_kernel::<$a, true, true, false>(&mut adv, &mut vis, &mut e),
                            ($a, true, false, true) => self.explicit_kernel::<$a, true, false, true>(&mut adv, &mut vis, &mut e),
                            ($a, true, true, true) => self.explicit_kernel::<$a, true, true, true>(&mut adv, &mut vis, &mut e),
                            ($a, false, false, false) => self.explicit_kernel::<$a, false, false, false>(&mut adv, &mut vis, &mut e),
                            ($a, false, true, false) => self.explicit_kernel::<$a, false, true, false>(&mut adv, &mut vis, &mut e),
                            ($a, false, false, true) => self.explicit_kernel::<$a, false, false, true>(&mut adv, &mut vis, &mut e),
                            ($a, false, true, true) => self.explicit_kernel::<$a, false, true, true>(&mut adv, &mut vis, &mut e),
                        )*
                        _ => unreachable!(),
                    }
                };
            }
            dispatch!(0, 1, 2);
        } else {
            adv.fill(0.0);
            vis.fill(0.0);
            e.fill(0.0);
        }
        self.comps[a].adv = adv;
        self.comps[a].vis = vis;
        self.comps[a].e = e;
        if self.comps[a].solved {
            self.cut_node_terms(a);
        }
    }

    /// The explicit operator of component `A` on its active nodes, one row span
    /// at a time: `LL` = limited-linear advection (else central), `FB` / `FC` =
    /// the axes `(A + 1) % 3` / `(A + 2) % 3` are flat. Straight-line code over
    /// contiguous row spans (unchecked loads at fixed offsets, selects instead
    /// of branches), so it vectorises; inactive nodes get 0.
    fn explicit_kernel<const A: usize, const LL: bool, const FB: bool, const FC: bool>(
        &self,
        adv: &mut [Real],
        vis: &mut [Real],
        e: &mut [Real],
    ) {
        let b_ = (A + 1) % 3;
        let c_ = (A + 2) % 3;
        let lc = self.lay_c;
        let comps = &self.comps;
        let comp = &comps[A];
        let la = comp.lay;
        let range = comp.range;
        let kc = &self.kc[..];
        let sv = &self.sv;
        let g = sv.g;
        let (u, fl, ap, ive) = (&comp.u[..], &comp.flux[..], &comp.ap[..], &comp.ive[..]);
        let (cb, cc) = (&comps[b_], &comps[c_]);
        let (ub, flb, uc, flc) = (&cb.u[..], &cb.flux[..], &cc.u[..], &cc.flux[..]);
        // offsets of the stencil (face layout of A, cell layout, layouts of B and C)
        let s_a = la.nb(A);
        let (s_b, s_c) = (la.s[b_], la.s[c_]);
        let lsa = lc.s[A];
        let (lsb, lsc) = (lc.s[b_], lc.s[c_]);
        let (bs_b, bnb_a) = (cb.lay.s[b_], cb.lay.nb(A));
        let (cs_c, cnb_a) = (cc.lay.s[c_], cc.lay.nb(A));
        let (iw_a, idc_a) = (&sv.iw[A][..], &sv.idc[A][..]);
        let (idc_b, iw_b) = (&sv.idc[b_][..], &sv.iw[b_][..]);
        let (idc_c, iw_c) = (&sv.idc[c_][..], &sv.iw[c_][..]);
        let (aop, vop, eop) = (SyncPtr(adv.as_mut_ptr()), SyncPtr(vis.as_mut_ptr()), SyncPtr(e.as_mut_ptr()));
        let spans = &comp.spans;
        let two3 = 2.0 / 3.0;
        let ctx = ExplicitRows {
            range,
            spans,
            la,
            lc,
            cb,
            cc,
            u,
            fl,
            ap,
            ive,
            ub,
            flb,
            uc,
            flc,
            kc,
            s_a,
            s_b,
            s_c,
            lsa,
            lsb,
            lsc,
            bs_b,
            bnb_a,
            cs_c,
            cnb_a,
            iw_a,
            idc_a,
            idc_b,
            iw_b,
            idc_c,
            iw_c,
            aop,
            vop,
            eop,
            g,
            two3,
        };
        let wide = crate::multigrid::simd::wide_simd();
        let slab = |k: usize| {
            // SAFETY: each slab's output rows are written by one task; AVX2 only where detected.
            unsafe {
                if wide {
                    explicit_slab_avx2::<A, LL, FB, FC>(&ctx, k)
                } else {
                    explicit_slab::<A, LL, FB, FC>(&ctx, k)
                }
            }
        };
        spans.par_slabs(range[2][0]..range[2][1], slab);
    }

    /// Shortley-Weller viscous terms at nodes next to embedded walls; the
    /// transpose part is dropped there.
    fn cut_node_terms(&mut self, a: usize) {
        let lc = self.lay_c;
        let kc = &self.kc;
        let sv = &self.sv;
        let flat = self.flat;
        let free_slip = self.params.embedded_wall == EmbeddedWall::FreeSlip;
        let mut cut = std::mem::take(&mut self.comps[a].cut);
        let (visp, ep) = (SyncPtr(self.comps[a].vis.as_mut_ptr()), SyncPtr(self.comps[a].e.as_mut_ptr()));
        let comp = &self.comps[a];
        let la = comp.lay;
        let u = &comp.u;
        let adv = &comp.adv;
        cut.par_iter_mut().with_min_len(CUT_MIN_LEN).for_each(|cn| {
            let p = cn.p;
            let [i, j, k] = la.unpack(p);
            let q = [i, j, k];
            let cp = lc.at(i, j, k);
            let cm = cp - lc.s[a];
            let up = u[p];
            let kp_node = 0.5 * (kc[cm] + kc[cp]);
            let mut lap = 0.0;
            let mut aw = 0.0;
            for b in 0..3 {
                if flat[b] {
                    continue;
                }
                let s_b = la.s[b];
                let (hm, hp, cvw, km, kp) = if b == a {
                    let fa = q[a] as isize;
                    (sv.w(a, fa - 1), sv.w(a, fa), sv.dc(a, fa), kc[cm], kc[cp])
                } else {
                    let jb = q[b] as isize;
                    let lsb = lc.s[b];
                    (
                        sv.dc(b, jb),
                        sv.dc(b, jb + 1),
                        sv.w(b, jb),
                        0.25 * (kc[cm] + kc[cp] + kc[cm - lsb] + kc[cp - lsb]),
                        0.25 * (kc[cm] + kc[cp] + kc[cm + lsb] + kc[cp + lsb]),
                    )
                };
                let (xm, xp) = (cn.xi[2 * b], cn.xi[2 * b + 1]);
                let (wm, wp) = (xm.is_finite(), xp.is_finite());
                let (um, upl) = (u[p - s_b], u[p + s_b]);
                if !wm && !wp {
                    lap += (kp * (upl - up) / hp - km * (up - um) / hm) / cvw;
                } else if free_slip {
                    if !wp {
                        lap += kp * (upl - up) / hp / cvw;
                    }
                    if !wm {
                        lap -= km * (up - um) / hm / cvw;
                    }
                } else {
                    let hme = if wm { xm * hm } else { hm };
                    let hpe = if wp { xp * hp } else { hp };
                    let fac = 2.0 / (hme + hpe);
                    if wp {
                        aw += fac * kp_node / hpe;
                    } else {
                        lap += fac * kp * (upl - up) / hpe;
                    }
                    if wm {
                        aw += fac * kp_node / hme;
                    } else {
                        lap -= fac * km * (up - um) / hme;
                    }
                }
            }
            cn.vis = lap;
            cn.aw = aw;
            // SAFETY: the nodes of the list are distinct; nothing else reads vis or e here.
            unsafe {
                visp.write(p, lap);
                ep.write(p, lap - adv[p]);
            }
        });
        self.comps[a].cut = cut;
    }

    /// Finds the velocity nodes whose viscous stencil crosses an embedded wall.
    pub(crate) fn build_cut_nodes(&mut self) {
        let n = self.n;
        let per = self.per;
        let flat = self.flat;
        for a in 0..3 {
            if !self.comps[a].solved {
                continue;
            }
            let nd = self.geometry.node_distance(a);
            let mut list = Vec::new();
            {
                let comp = &self.comps[a];
                let la = comp.lay;
                let r = comp.range;
                for k in r[2][0]..r[2][1] {
                    for j in r[1][0]..r[1][1] {
                        for i in r[0][0]..r[0][1] {
                            let p = la.at(i, j, k);
                            if comp.ap[p] <= 0.0 {
                                continue;
                            }
                            let q = [i, j, k];
                            let dp = nd[face_index(n, a, i, j, k)];
                            let mut xi = [Real::INFINITY; 6];
                            let mut any = false;
                            for b in 0..3 {
                                if flat[b] {
                                    continue;
                                }
                                let top = if b == a { n[a] } else { n[b] - 1 } as isize;
                                for (side, s) in [(0usize, -1isize), (1, 1)] {
                                    let mut t = q[b] as isize + s;
                                    if t < 0 || t > top {
                                        if !per[b] {
                                            continue; // domain boundary: ghost values
                                        }
                                        let period = if b == a { n[a] as isize } else { n[b] as isize };
                                        t = t.rem_euclid(period);
                                    }
                                    let mut nq = q;
                                    nq[b] = t as usize;
                                    let pn = la.at(nq[0], nq[1], nq[2]);
                                    let dn = nd[face_index(n, a, nq[0], nq[1], nq[2])];
                                    if comp.ap[pn] > 0.0 && dn < 0.0 {
                                        continue;
                                    }
                                    let x = if dn > 0.0 && dp < 0.0 { dp / (dp - dn) } else { 1.0 };
                                    xi[2 * b + side] = x.clamp(1e-3, 1.0);
                                    any = true;
                                }
                            }
                            if any {
                                list.push(CutNode { p, xi, aw: 0.0, vis: 0.0 });
                            }
                        }
                    }
                }
            }
            self.comps[a].cut = list;
        }
    }

    /// Number of velocity nodes treated with the embedded-wall stencil, per component.
    pub fn cut_nodes(&self) -> [usize; 3] {
        [self.comps[0].cut.len(), self.comps[1].cut.len(), self.comps[2].cut.len()]
    }
}

/// What the explicit operator's row loop of one component reads and writes
/// (`FluidSolver::explicit_kernel`): the component's and the two transverse
/// components' arrays, the stencil offsets and the spacing tables.
#[derive(Clone, Copy)]
struct ExplicitRows<'a> {
    range: [[usize; 2]; 3],
    spans: &'a crate::par::Spans,
    la: Layout,
    lc: Layout,
    cb: &'a crate::solver::Comp,
    cc: &'a crate::solver::Comp,
    u: &'a [Real],
    fl: &'a [Real],
    ap: &'a [Real],
    ive: &'a [Real],
    ub: &'a [Real],
    flb: &'a [Real],
    uc: &'a [Real],
    flc: &'a [Real],
    kc: &'a [Real],
    s_a: usize,
    s_b: usize,
    s_c: usize,
    lsa: usize,
    lsb: usize,
    lsc: usize,
    bs_b: usize,
    bnb_a: usize,
    cs_c: usize,
    cnb_a: usize,
    iw_a: &'a [Real],
    idc_a: &'a [Real],
    idc_b: &'a [Real],
    iw_b: &'a [Real],
    idc_c: &'a [Real],
    iw_c: &'a [Real],
    aop: SyncPtr,
    vop: SyncPtr,
    eop: SyncPtr,
    g: usize,
    two3: Real,
}

/// The explicit operator of component `A` on the rows of slab `k` (see
/// `FluidSolver::explicit_kernel`).
///
/// # Safety
/// The slab's output rows belong to the calling task; every stencil offset stays
/// inside the padded arrays (ghost layers).
#[inline(always)]
unsafe fn explicit_slab<const A: usize, const LL: bool, const FB: bool, const FC: bool>(ctx: &ExplicitRows, k: usize) {
    let b_ = (A + 1) % 3;
    let c_ = (A + 2) % 3;
    let ExplicitRows { range, spans, la, lc, cb, cc, iw_a, idc_a, idc_b, iw_b, idc_c, iw_c, aop, vop, eop, g, .. } =
        *ctx;
    for j in range[1][0]..range[1][1] {
        let (lo, hi) = spans.row(j, k);
        let (lo, hi) = (lo.max(range[0][0]), hi.min(range[0][1]));
        if lo >= hi {
            continue;
        }
        let q = [0, j, k];
        let pa0 = la.at(0, j, k);
        let c0 = lc.at(0, j, k);
        let pb0 = cb.lay.at(0, j, k);
        let pc0 = cc.lay.at(0, j, k);
        // row constants of the axes other than x (index q + g)
        let (ra_p, ra_m, ra_c) = if A == 0 {
            (0.0, 0.0, 0.0)
        } else {
            let f = q[A] + g;
            (iw_a[f], iw_a[f - 1], idc_a[f])
        };
        let (rb_p, rb_m, rb_c) = if b_ == 0 {
            (0.0, 0.0, 0.0)
        } else {
            let f = q[b_] + g;
            (idc_b[f + 1], idc_b[f], iw_b[f])
        };
        let (rc_p, rc_m, rc_c) = if c_ == 0 {
            (0.0, 0.0, 0.0)
        } else {
            let f = q[c_] + g;
            (idc_c[f + 1], idc_c[f], iw_c[f])
        };
        let len = hi - lo;
        // SAFETY: the row span [pa0 + lo, pa0 + hi) of the outputs belongs to this task (slab k);
        // every stencil offset stays inside the padded arrays (ghost layers).
        unsafe {
            explicit_row::<A, LL, FB, FC>(
                ctx,
                aop.slice(pa0 + lo, len),
                vop.slice(pa0 + lo, len),
                eop.slice(pa0 + lo, len),
                [lo, pa0, c0, pb0, pc0],
                [(ra_p, ra_m, ra_c), (rb_p, rb_m, rb_c), (rc_p, rc_m, rc_c)],
            );
        }
    }
}

/// One row span of [`explicit_slab`]: the outputs are parameters of their own
/// (`&mut`, so the compiler knows they alias no input and vectorises the loop).
///
/// # Safety
/// Every stencil offset of the span stays inside the padded arrays.
#[inline(always)]
unsafe fn explicit_row<const A: usize, const LL: bool, const FB: bool, const FC: bool>(
    ctx: &ExplicitRows,
    ao: &mut [Real],
    vo: &mut [Real],
    eo: &mut [Real],
    [lo, pa0, c0, pb0, pc0]: [usize; 5],
    [(ra_p, ra_m, ra_c), (rb_p, rb_m, rb_c), (rc_p, rc_m, rc_c)]: [(Real, Real, Real); 3],
) {
    let b_ = (A + 1) % 3;
    let c_ = (A + 2) % 3;
    let ExplicitRows {
        u,
        fl,
        ap,
        ive,
        ub,
        flb,
        uc,
        flc,
        kc,
        s_a,
        s_b,
        s_c,
        lsa,
        lsb,
        lsc,
        bs_b,
        bnb_a,
        cs_c,
        cnb_a,
        iw_a,
        idc_a,
        idc_b,
        iw_b,
        idc_c,
        iw_c,
        g,
        two3,
        ..
    } = *ctx;
    let len = ao.len().min(vo.len()).min(eo.len());
    for q in 0..len {
        let i = lo + q;
        macro_rules! ld {
            ($s:expr, $i:expr) => {
                *$s.get_unchecked($i)
            };
        }
        let p = pa0 + i;
        let cp = c0 + i;
        let cm = cp - lsa;
        let up = ld!(u, p);
        let (ihp, ihm, icvw) =
            if A == 0 { (ld!(iw_a, i + g), ld!(iw_a, i + g - 1), ld!(idc_a, i + g)) } else { (ra_p, ra_m, ra_c) };
        // advection, direction A
        let fp = 0.5 * (ld!(fl, p) + ld!(fl, p + s_a));
        let fm = 0.5 * (ld!(fl, p - s_a) + ld!(fl, p));
        let ue_p = interp::<LL>(ld!(u, p - s_a), up, ld!(u, p + s_a), ld!(u, p + 2 * s_a), fp);
        let ue_m = interp::<LL>(ld!(u, p - 2 * s_a), ld!(u, p - s_a), up, ld!(u, p + s_a), fm);
        let mut nsum = fp * (ue_p - up) - fm * (ue_m - up);
        // viscous, direction A, and the dilatation of cells cp and cm
        let (kcp, kcm) = (ld!(kc, cp), ld!(kc, cm));
        let dua_p = (ld!(u, p + s_a) - up) * ihp;
        let dua_m = (up - ld!(u, p - s_a)) * ihm;
        let mut lap = (kcp * dua_p - kcm * dua_m) * icvw;
        let mut div_p = dua_p;
        let mut div_m = dua_m;
        let mut tr_edges = 0.0;
        // the two transverse directions (same operation order as axis b, then c)
        macro_rules! transverse {
            ($flat:expr, $d:expr, $s_d:expr, $ls:expr, $p0:expr, $us:expr, $fls:expr, $ss:expr, $nba:expr,
                     $r:expr, $idc:expr, $iw:expr) => {
                if !$flat {
                    let nb0 = $p0 + i;
                    let cp_m = nb0;
                    let cp_p = nb0 + $ss;
                    let cm_m = nb0 - $nba;
                    let cm_p = cm_m + $ss;
                    let fpb = 0.5 * (ld!($fls, cm_p) + ld!($fls, cp_p));
                    let fmb = 0.5 * (ld!($fls, cm_m) + ld!($fls, cp_m));
                    let (um, upl) = (ld!(u, p - $s_d), ld!(u, p + $s_d));
                    let e_p = interp::<LL>(um, up, upl, ld!(u, p + 2 * $s_d), fpb);
                    let e_m = interp::<LL>(ld!(u, p - 2 * $s_d), um, up, upl, fmb);
                    nsum += fpb * (e_p - up) - fmb * (e_m - up);
                    let (ihpb, ihmb, icvb) =
                        if $d == 0 { (ld!($idc, i + g + 1), ld!($idc, i + g), ld!($iw, i + g)) } else { $r };
                    let kp = 0.25 * (kcm + kcp + ld!(kc, cm + $ls) + ld!(kc, cp + $ls));
                    let km = 0.25 * (kcm + kcp + ld!(kc, cm - $ls) + ld!(kc, cp - $ls));
                    lap += (kp * (upl - up) * ihpb - km * (up - um) * ihmb) * icvb;
                    let (bpp, bmp, bpm, bmm) = (ld!($us, cp_p), ld!($us, cm_p), ld!($us, cp_m), ld!($us, cm_m));
                    tr_edges += (kp * (bpp - bmp) - km * (bpm - bmm)) * (icvw * icvb);
                    div_p += (bpp - bpm) * icvb;
                    div_m += (bmp - bmm) * icvb;
                }
            };
        }
        transverse!(FB, b_, s_b, lsb, pb0, ub, flb, bs_b, bnb_a, (rb_p, rb_m, rb_c), idc_b, iw_b);
        transverse!(FC, c_, s_c, lsc, pc0, uc, flc, cs_c, cnb_a, (rc_p, rc_m, rc_c), idc_c, iw_c);
        let tr = (kcp * (dua_p - two3 * div_p) - kcm * (dua_m - two3 * div_m)) * icvw + tr_edges;
        let active = ld!(ap, p) > 0.0;
        let av = if active { nsum * ld!(ive, p) } else { 0.0 };
        let vv = if active { lap + tr } else { 0.0 };
        ao[q] = av;
        vo[q] = vv;
        eo[q] = vv - av;
    }
}

/// [`explicit_slab`] compiled for AVX2 (picked at run time; the same IEEE
/// operations in the same order as the baseline build, so the same results).
///
/// # Safety
/// As [`explicit_slab`]; the CPU has AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn explicit_slab_avx2<const A: usize, const LL: bool, const FB: bool, const FC: bool>(
    ctx: &ExplicitRows,
    k: usize,
) {
    explicit_slab::<A, LL, FB, FC>(ctx, k)
}

#[cfg(not(target_arch = "x86_64"))]
unsafe fn explicit_slab_avx2<const A: usize, const LL: bool, const FB: bool, const FC: bool>(
    ctx: &ExplicitRows,
    k: usize,
) {
    explicit_slab::<A, LL, FB, FC>(ctx, k)
}
