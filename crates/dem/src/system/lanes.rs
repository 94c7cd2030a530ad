//! The Hertz pair kernel four pairs at a time (issue 21): the common case of
//! [`eval_pair`] (a contact already active, the stored spring nearly in the tangent
//! plane, no rolling or twisting friction) over structure-of-arrays lanes, in AVX2
//! registers, picked at run time.
//!
//! Every lane performs the same IEEE operations in the same order as the scalar kernel
//! (`eval_pair` -> `contact::<true>` -> `hertz_window_terms`), with selects where the
//! scalar code branches (both window averages, the Coulomb limit, two of the three
//! tangent-plane branches; the dashpot factor past its series by the scalar function, lane
//! by lane), so a pair gives the same bits either way
//! (`lanes_give_the_scalar_kernels_bits`; the dem and coupled state hashes). A lane
//! outside the common case is marked [`LANE_SLOW`] and evaluated again by the scalar
//! kernel; its results here are discarded. The pair pass loads the active pairs
//! ([`Lanes::load_contact`], [`Lanes::gather_bodies_avx2`]), runs [`Lanes::eval_avx2`] and
//! applies every pair's result in pair order, so the sums are those of the scalar pass.
//!
//! Must not: write a contact's history or any accumulator (the pair pass does, in order).

use super::*;
use crate::contact::{c2, c4, dashpot_factor, WIN_TAYLOR};

/// Pairs per batch (the lanes' arrays stay inside the first-level cache: ~24 KiB).
pub(super) const LANE_BATCH: usize = 64;

/// The lane's pair evaluated here: apply [`Lanes`]'s outputs.
pub(super) const LANE_OK: u8 = 0;
/// The bodies do not touch within the kick window: no force, the history is cleared.
pub(super) const LANE_APART: u8 = 1;
/// Outside the common case: evaluate the pair with the scalar kernel.
pub(super) const LANE_SLOW: u8 = 2;

/// Inputs and outputs of one batch, one array per quantity.
pub(super) struct Lanes {
    // inputs: body a (first), body b (second), the contact's history and pair properties
    pa: [[Real; LANE_BATCH]; 3],
    pb: [[Real; LANE_BATCH]; 3],
    va: [[Real; LANE_BATCH]; 3],
    vb: [[Real; LANE_BATCH]; 3],
    wa: [[Real; LANE_BATCH]; 3],
    wb: [[Real; LANE_BATCH]; 3],
    ra: [Real; LANE_BATCH],
    rb: [Real; LANE_BATCH],
    ma: [Real; LANE_BATCH],
    mb: [Real; LANE_BATCH],
    xi0: [[Real; LANE_BATCH]; 3],
    damp: [Real; LANE_BATCH],
    e_star: [Real; LANE_BATCH],
    g_star: [Real; LANE_BATCH],
    mu: [Real; LANE_BATCH],
    mu_r: [Real; LANE_BATCH],
    s2e: [Real; LANE_BATCH],
    s8g: [Real; LANE_BATCH],
    // outputs
    pub(super) f: [[Real; LANE_BATCH]; 3],
    pub(super) ti: [[Real; LANE_BATCH]; 3],
    pub(super) tj: [[Real; LANE_BATCH]; 3],
    pub(super) xi: [[Real; LANE_BATCH]; 3],
    pub(super) delta: [Real; LANE_BATCH],
    pub(super) d_min: [Real; LANE_BATCH],
    pub(super) state: [u8; LANE_BATCH],
}

impl Lanes {
    /// An all-zero batch (~24 KiB; `DemSystem` keeps one per owner block).
    pub(super) fn new() -> Lanes {
        Lanes {
            pa: [[0.0; LANE_BATCH]; 3],
            pb: [[0.0; LANE_BATCH]; 3],
            va: [[0.0; LANE_BATCH]; 3],
            vb: [[0.0; LANE_BATCH]; 3],
            wa: [[0.0; LANE_BATCH]; 3],
            wb: [[0.0; LANE_BATCH]; 3],
            ra: [0.0; LANE_BATCH],
            rb: [0.0; LANE_BATCH],
            ma: [0.0; LANE_BATCH],
            mb: [0.0; LANE_BATCH],
            xi0: [[0.0; LANE_BATCH]; 3],
            damp: [0.0; LANE_BATCH],
            e_star: [0.0; LANE_BATCH],
            g_star: [0.0; LANE_BATCH],
            mu: [0.0; LANE_BATCH],
            mu_r: [0.0; LANE_BATCH],
            s2e: [0.0; LANE_BATCH],
            s8g: [0.0; LANE_BATCH],
            f: [[0.0; LANE_BATCH]; 3],
            ti: [[0.0; LANE_BATCH]; 3],
            tj: [[0.0; LANE_BATCH]; 3],
            xi: [[0.0; LANE_BATCH]; 3],
            delta: [0.0; LANE_BATCH],
            d_min: [0.0; LANE_BATCH],
            state: [LANE_SLOW; LANE_BATCH],
        }
    }

    /// The new tangential spring of lane `l` (state [`LANE_OK`]).
    #[inline(always)]
    pub(super) fn xi_of(&self, l: usize) -> Vec3 {
        Vec3::new(self.xi[0][l], self.xi[1][l], self.xi[2][l])
    }

    /// The pair result of lane `l` (state [`LANE_OK`]), as [`eval_pair`] returns it.
    #[inline(always)]
    pub(super) fn result(&self, l: usize) -> PairEval {
        let v = |a: &[[Real; LANE_BATCH]; 3]| Vec3::new(a[0][l], a[1][l], a[2][l]);
        PairEval {
            f: v(&self.f),
            ti: v(&self.ti),
            tj: v(&self.tj),
            delta: self.delta[l],
            d_min: self.d_min[l],
            touching: self.delta[l] > 0.0,
            new_contact: false,
        }
    }

    /// Lane `l` gets the history `h` of its contact (the bodies come with
    /// [`Lanes::gather_bodies_avx2`], the pair properties with [`Lanes::load_properties`]
    /// or, one table entry for every pair, as [`Lanes::eval_avx2`]'s `uniform`).
    #[inline(always)]
    pub(super) fn load_contact(&mut self, l: usize, h: &ContactHist) {
        for c in 0..3 {
            self.xi0[c][l] = h.xi[c];
        }
        self.damp[l] = h.damp;
    }

    /// Lane `l` gets the pair properties `pp`.
    #[inline(always)]
    pub(super) fn load_properties(&mut self, l: usize, pp: &PairProperties) {
        self.e_star[l] = pp.e_star;
        self.g_star[l] = pp.g_star;
        self.mu[l] = pp.sliding_friction;
        self.mu_r[l] = pp.rolling_friction;
        self.s2e[l] = pp.sqrt_2e_star;
        self.s8g[l] = pp.sqrt_8g_star;
    }

    /// Lanes `0..n` get the bodies `st[ii[l]]` (first) and `st[jj[l]]` (second): each
    /// record read as three 4-wide rows (position and radius, velocity and inertia,
    /// angular velocity and mass) and four records transposed into the lanes' columns.
    /// Lanes from `n` to the next multiple of four repeat lane 0's bodies.
    ///
    /// # Safety
    /// The CPU has AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn gather_bodies_avx2(
        &mut self,
        n: usize,
        st: &[PState],
        ii: &[u32; LANE_BATCH],
        jj: &[u32; LANE_BATCH],
    ) {
        use f4::*;
        let n = n.min(LANE_BATCH);
        let mut l = 0;
        while l < n {
            let pick = |idx: &[u32; LANE_BATCH], q: usize| -> &PState {
                &st[idx[if l + q < n { l + q } else { 0 }] as usize]
            };
            for (idx, pos, vel, om, rad, mass) in [
                (
                    ii,
                    &mut self.pa,
                    &mut self.va,
                    &mut self.wa,
                    &mut self.ra,
                    &mut self.ma,
                ),
                (
                    jj,
                    &mut self.pb,
                    &mut self.vb,
                    &mut self.wb,
                    &mut self.rb,
                    &mut self.mb,
                ),
            ] {
                let b = [pick(idx, 0), pick(idx, 1), pick(idx, 2), pick(idx, 3)];
                let [px, py, pz, r] = transpose(b.map(|s| row(s, 0)));
                let [vx, vy, vz, me] = transpose(b.map(|s| row(s, 1)));
                let [wx, wy, wz, _] = transpose(b.map(|s| row(s, 2)));
                let [p0, p1, p2] = pos;
                let [v0, v1, v2] = vel;
                let [w0, w1, w2] = om;
                for (dst, v) in [
                    (p0, px),
                    (p1, py),
                    (p2, pz),
                    (v0, vx),
                    (v1, vy),
                    (v2, vz),
                    (w0, wx),
                    (w1, wy),
                    (w2, wz),
                ] {
                    st_(dst, l, v);
                }
                st_(rad, l, r);
                st_(mass, l, me);
            }
            l += 4;
        }
    }

    /// Evaluates lanes `0..n` (`n <= LANE_BATCH`, four at a time; lanes from `n` to the
    /// next multiple of four hold whatever an earlier batch left and are ignored):
    /// [`contact::<true>`] of each active pair in the common case, its outputs and
    /// `state` per lane. `cfg.twisting` must be false (the caller takes the scalar kernel
    /// otherwise).
    ///
    /// # Safety
    /// The CPU has AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn eval_avx2(
        &mut self,
        n: usize,
        window: Real,
        cfg: &KernelCfg,
        uniform: Option<&PairProperties>,
    ) {
        use f4::*;
        let n = n.min(LANE_BATCH);
        let half_dt = splat(0.5 * cfg.dt);
        let (dt, dt_hist, win) = (splat(cfg.dt), splat(cfg.dt_hist), splat(window));
        let (zero, one, half) = (splat(0.0), splat(1.0), splat(0.5));
        // the pair properties of lane group l: one entry for all, or each lane's
        let prop = |a: &[Real; LANE_BATCH], l: usize, u: fn(&PairProperties) -> Real| match uniform
        {
            Some(pp) => splat(u(pp)),
            None => ld(a, l),
        };
        let mut l = 0;
        while l < n {
            // eval_pair: the distance, the screen's test again, the normal.
            let (ax, ay, az) = (ld(&self.pa[0], l), ld(&self.pa[1], l), ld(&self.pa[2], l));
            let dx = sub(ld(&self.pb[0], l), ax);
            let dy = sub(ld(&self.pb[1], l), ay);
            let dz = sub(ld(&self.pb[2], l), az);
            let (ra, rb) = (ld(&self.ra, l), ld(&self.rb, l));
            let sum = add(ra, rb);
            let lim = add(sum, win);
            let d2 = add(add(mul(dx, dx), mul(dy, dy)), mul(dz, dz));
            // not within the screen's reach (`d2 < lim^2` false, a NaN included)
            let out_of_reach = not(lt(d2, mul(lim, lim)));
            let coincident = eq(d2, zero);
            let dist = sqrt(d2);
            let inv = div(one, dist);
            let (nx, ny, nz) = (mul(dx, inv), mul(dy, inv), mul(dz, inv));
            // eval_pair_dir
            let delta = sub(sum, dist);
            let hd = mul(half, delta);
            let (li, lj) = (sub(ra, hd), sub(rb, hd));
            let wx = add(mul(li, ld(&self.wa[0], l)), mul(lj, ld(&self.wb[0], l)));
            let wy = add(mul(li, ld(&self.wa[1], l)), mul(lj, ld(&self.wb[1], l)));
            let wz = add(mul(li, ld(&self.wa[2], l)), mul(lj, ld(&self.wb[2], l)));
            let (cx, cy, cz) = cross(wx, wy, wz, nx, ny, nz);
            let vcx = add(sub(ld(&self.va[0], l), ld(&self.vb[0], l)), cx);
            let vcy = add(sub(ld(&self.va[1], l), ld(&self.vb[1], l)), cy);
            let vcz = add(sub(ld(&self.va[2], l), ld(&self.vb[2], l)), cz);
            let rate = dot(vcx, vcy, vcz, nx, ny, nz);
            // apart_over_window, and contact's window half-width
            let w = mul(abs(rate), half_dt);
            let apart = le(add(delta, w), zero);
            let (ma, mb) = (ld(&self.ma, l), ld(&self.mb, l));
            let r_star = div(mul(ra, rb), sum);
            let m = div(mul(ma, mb), add(ma, mb));
            let inv_m = div(add(ma, mb), mul(ma, mb));
            let damp = ld(&self.damp, l);
            let first = not(ge(damp, zero));
            let rolling = gt(prop(&self.mu_r, l, |p| p.rolling_friction), zero);
            // contact::<true>: the window averages (hertz_window_terms), the Taylor branch
            // and, where a lane of the four needs it, the exact one.
            let d = delta;
            let taylor = le(w, mul(splat(WIN_TAYLOR), d));
            let t = sqrt(mul(r_star, d));
            let u = sqrt(mul(m, t));
            let wd = div(w, d);
            let x2 = mul(wd, wd);
            let x4 = mul(x2, x2);
            let poly = |p: Real| add(add(one, mul(splat(c2(p)), x2)), mul(splat(c4(p)), x4));
            let mut sa15 = mul(mul(d, t), poly(1.5));
            let mut sa05 = mul(t, poly(0.5));
            let mut smr0 = mul(u, poly(0.25));
            let mut phi = one;
            let mut lo_neg_zero = zero;
            if bits(taylor) != 0b1111 {
                let exact = not(taylor);
                let hi = add(d, w);
                let dw = sub(d, w);
                // (d - w).max(0.0): a -0.0 goes to the scalar kernel
                lo_neg_zero = is_neg_zero(dw);
                let lo = select(gt(dw, zero), dw, zero);
                let inv = div(half, w);
                let (shi, slo) = (sqrt(hi), sqrt(lo));
                let (qhi, qlo) = (sqrt(shi), sqrt(slo));
                let sr = sqrt(r_star);
                let e15 = sub(mul(mul(hi, hi), shi), mul(mul(lo, lo), slo));
                let e05 = sub(mul(hi, shi), mul(lo, slo));
                let e025 = sub(mul(hi, qhi), mul(lo, qlo));
                sa15 = select(exact, mul(div(mul(sr, e15), splat(2.5)), inv), sa15);
                sa05 = select(exact, mul(div(mul(sr, e05), splat(1.5)), inv), sa05);
                smr0 = select(
                    exact,
                    mul(div(mul(sqrt(mul(m, sr)), e025), splat(1.25)), inv),
                    smr0,
                );
                phi = select(exact, mul(sub(hi, lo), inv), phi);
            }
            let smr = mul(smr0, damp);
            let eta = if cfg.tangential_damping {
                mul(prop(&self.s8g, l, |p| p.sqrt_8g_star), smr)
            } else {
                zero
            };
            let f_el = mul(
                mul(splat(4.0 / 3.0), prop(&self.e_star, l, |p| p.e_star)),
                sa15,
            );
            let c_n = mul(prop(&self.s2e, l, |p| p.sqrt_2e_star), smr);
            let k_t = mul(mul(splat(8.0), prop(&self.g_star, l, |p| p.g_star)), sa05);
            // the dashpot factor in its series
            let z = mul(mul(c_n, dt), inv_m);
            let series = lt(z, splat(0.1));
            let z2 = mul(z, z);
            let inner = add(
                sub(splat(1.0 / 6.0), mul(z, splat(1.0 / 24.0))),
                mul(z2, sub(splat(1.0 / 120.0), mul(z, splat(1.0 / 720.0)))),
            );
            let mut phi_d = add(sub(one, mul(half, z)), mul(z2, inner));
            // past the series (z >= 0.1: strongly damped contacts) the scalar factor, lane
            // by lane (it calls `exp_m1`); a NaN goes to the scalar kernel
            let z_nan = not(eq(z, z));
            if bits(series) != 0b1111 {
                let (mut zs, mut ps) = ([0.0; 4], [0.0; 4]);
                store4(&mut zs, z);
                store4(&mut ps, phi_d);
                for (p, &zq) in ps.iter_mut().zip(&zs) {
                    if !(zq < 0.1) {
                        *p = dashpot_factor(zq);
                    }
                }
                phi_d = load4(&ps);
            }
            let f_n = mul(phi_d, add(f_el, mul(c_n, rate)));
            let f_n = select(lt(f_n, zero), zero, f_n);
            // f_n.max(0.0): f_n is >= 0 or NaN here; a -0.0 goes to the scalar kernel
            let neg_zero = is_neg_zero(f_n);
            let f_push = select(gt(f_n, zero), f_n, zero);
            // tangential spring: the stored spring into the tangent plane (two of its
            // three branches)
            let vtx = sub(vcx, mul(rate, nx));
            let vty = sub(vcy, mul(rate, ny));
            let vtz = sub(vcz, mul(rate, nz));
            let (hx, hy, hz) = (
                ld(&self.xi0[0], l),
                ld(&self.xi0[1], l),
                ld(&self.xi0[2], l),
            );
            let a_n = dot(hx, hy, hz, nx, ny, nz);
            let (px, py, pz) = (
                sub(hx, mul(a_n, nx)),
                sub(hy, mul(a_n, ny)),
                sub(hz, mul(a_n, nz)),
            );
            let old2 = dot(hx, hy, hz, hx, hy, hz);
            let aa = mul(a_n, a_n);
            let in_plane = le(aa, mul(splat(1e-16), old2));
            let (mut tx, mut ty, mut tz) = (px, py, pz);
            let mut near_plane = zero;
            if bits(in_plane) != 0b1111 {
                let xr = div(aa, old2);
                near_plane = lt(xr, splat(1e-4));
                let sc = add(one, mul(xr, add(half, mul(splat(0.375), xr))));
                tx = select(in_plane, px, mul(px, sc));
                ty = select(in_plane, py, mul(py, sc));
                tz = select(in_plane, pz, mul(pz, sc));
            }
            let dtp = mul(dt_hist, phi);
            let xix = add(tx, mul(vtx, dtp));
            let xiy = add(ty, mul(vty, dtp));
            let xiz = add(tz, mul(vtz, dtp));
            let nk = neg(k_t);
            let ftx = sub(mul(nk, xix), mul(eta, vtx));
            let fty = sub(mul(nk, xiy), mul(eta, vty));
            let ftz = sub(mul(nk, xiz), mul(eta, vtz));
            // Coulomb limit
            let lim_t = mul(prop(&self.mu, l, |p| p.sliding_friction), f_push);
            let ft2 = dot(ftx, fty, ftz, ftx, fty, ftz);
            let slide = gt(ft2, mul(lim_t, lim_t));
            let (mut ftx, mut fty, mut ftz, mut xix, mut xiy, mut xiz) =
                (ftx, fty, ftz, xix, xiy, xiz);
            if bits(slide) != 0 {
                let s = div(lim_t, sqrt(ft2));
                let (sx, sy, sz) = (mul(ftx, s), mul(fty, s), mul(ftz, s));
                let kpos = gt(k_t, zero);
                let q = |v| select(kpos, div(neg(v), k_t), zero);
                (xix, xiy, xiz) = (
                    select(slide, q(sx), xix),
                    select(slide, q(sy), xiy),
                    select(slide, q(sz), xiz),
                );
                (ftx, fty, ftz) = (
                    select(slide, sx, ftx),
                    select(slide, sy, fty),
                    select(slide, sz, ftz),
                );
            }
            // forces and torques (m_roll = 0: ti adds it, tj's subtraction is exact)
            let nf_n = neg(f_n);
            st_(&mut self.f[0], l, add(mul(nf_n, nx), ftx));
            st_(&mut self.f[1], l, add(mul(nf_n, ny), fty));
            st_(&mut self.f[2], l, add(mul(nf_n, nz), ftz));
            let (nfx, nfy, nfz) = cross(nx, ny, nz, ftx, fty, ftz);
            st_(&mut self.ti[0], l, add(mul(li, nfx), zero));
            st_(&mut self.ti[1], l, add(mul(li, nfy), zero));
            st_(&mut self.ti[2], l, add(mul(li, nfz), zero));
            st_(&mut self.tj[0], l, mul(lj, nfx));
            st_(&mut self.tj[1], l, mul(lj, nfy));
            st_(&mut self.tj[2], l, mul(lj, nfz));
            st_(&mut self.xi[0], l, xix);
            st_(&mut self.xi[1], l, xiy);
            st_(&mut self.xi[2], l, xiz);
            st_(&mut self.delta, l, delta);
            st_(&mut self.d_min, l, mul(splat(2.0), min(ra, rb)));
            let slow = or(
                or(or(first, rolling), or(lo_neg_zero, z_nan)),
                or(neg_zero, not(or(in_plane, near_plane))),
            );
            let (oor, coin, ap, sl) = (
                bits(out_of_reach),
                bits(coincident),
                bits(apart),
                bits(slow),
            );
            for q in 0..4 {
                let b = 1 << q;
                self.state[(l + q) % LANE_BATCH] = if oor & b != 0 {
                    LANE_APART
                } else if coin & b != 0 {
                    LANE_SLOW
                } else if ap & b != 0 {
                    LANE_APART
                } else if sl & b != 0 {
                    LANE_SLOW
                } else {
                    LANE_OK
                };
            }
            l += 4;
        }
    }
}

/// Four f64 lanes in an AVX register: each operation one IEEE instruction (no fused
/// multiply-add), so a lane gives the bits of the scalar expression it spells. Every
/// helper is compiled for AVX2 (`#[target_feature]`): outside a function with that
/// feature a call needs `unsafe` and the caller's proof that the CPU has it.
#[cfg(target_arch = "x86_64")]
mod f4 {
    use core::arch::x86_64::*;

    pub(super) type F4 = __m256d;

    macro_rules! ops {
        ($($name:ident => $intr:ident),* $(,)?) => {$(
            #[inline]
            #[target_feature(enable = "avx2")]
            pub(super) fn $name(a: F4, b: F4) -> F4 {
                $intr(a, b)
            }
        )*};
    }
    ops!(add => _mm256_add_pd, sub => _mm256_sub_pd, mul => _mm256_mul_pd, div => _mm256_div_pd,
         min => _mm256_min_pd, or => _mm256_or_pd);

    macro_rules! cmps {
        ($($name:ident => $pred:ident),* $(,)?) => {$(
            /// All-ones lanes where the comparison holds (false for NaN, as in Rust).
            #[inline]
            #[target_feature(enable = "avx2")]
            pub(super) fn $name(a: F4, b: F4) -> F4 {
                _mm256_cmp_pd::<$pred>(a, b)
            }
        )*};
    }
    cmps!(lt => _CMP_LT_OQ, le => _CMP_LE_OQ, gt => _CMP_GT_OQ, ge => _CMP_GE_OQ, eq => _CMP_EQ_OQ);

    #[inline]
    #[target_feature(enable = "avx2")]
    pub(super) fn splat(x: f64) -> F4 {
        _mm256_set1_pd(x)
    }
    #[inline]
    #[target_feature(enable = "avx2")]
    pub(super) fn sqrt(a: F4) -> F4 {
        _mm256_sqrt_pd(a)
    }
    /// `-a` (the sign bit flipped, as the scalar negation).
    #[inline]
    #[target_feature(enable = "avx2")]
    pub(super) fn neg(a: F4) -> F4 {
        _mm256_xor_pd(a, _mm256_set1_pd(-0.0))
    }
    #[inline]
    #[target_feature(enable = "avx2")]
    pub(super) fn abs(a: F4) -> F4 {
        _mm256_andnot_pd(_mm256_set1_pd(-0.0), a)
    }
    #[inline]
    #[target_feature(enable = "avx2")]
    pub(super) fn not(m: F4) -> F4 {
        _mm256_xor_pd(m, _mm256_castsi256_pd(_mm256_set1_epi64x(-1)))
    }
    /// `if m { a } else { b }` per lane.
    #[inline]
    #[target_feature(enable = "avx2")]
    pub(super) fn select(m: F4, a: F4, b: F4) -> F4 {
        _mm256_blendv_pd(b, a, m)
    }
    /// Lanes holding -0.0.
    #[inline]
    #[target_feature(enable = "avx2")]
    pub(super) fn is_neg_zero(a: F4) -> F4 {
        _mm256_castsi256_pd(_mm256_cmpeq_epi64(
            _mm256_castpd_si256(a),
            _mm256_set1_epi64x(i64::MIN),
        ))
    }
    /// Lane q's mask as bit q.
    #[inline]
    #[target_feature(enable = "avx2")]
    pub(super) fn bits(m: F4) -> i32 {
        _mm256_movemask_pd(m)
    }
    /// Lanes `l..l + 4` of `a` (`l + 4 <= a.len()`).
    #[inline]
    #[target_feature(enable = "avx2")]
    pub(super) fn ld(a: &[f64; super::LANE_BATCH], l: usize) -> F4 {
        assert!(l + 4 <= a.len());
        // SAFETY: in bounds (checked above); AVX2 as above.
        unsafe { _mm256_loadu_pd(a.as_ptr().add(l)) }
    }
    #[inline]
    #[target_feature(enable = "avx2")]
    pub(super) fn st_(a: &mut [f64; super::LANE_BATCH], l: usize, v: F4) {
        assert!(l + 4 <= a.len());
        // SAFETY: as `ld`.
        unsafe { _mm256_storeu_pd(a.as_mut_ptr().add(l), v) }
    }
    /// Row `k` (0: position and radius, 1: velocity and inertia, 2: angular velocity
    /// and mass) of a particle's record.
    #[inline]
    #[target_feature(enable = "avx2")]
    pub(super) fn row(s: &crate::system::PState, k: usize) -> F4 {
        use crate::system::PState;
        const { assert!(core::mem::size_of::<PState>() == 96) };
        const { assert!(core::mem::align_of::<PState>() >= 32) };
        const {
            assert!(
                core::mem::offset_of!(PState, p) == 0 && core::mem::offset_of!(PState, r) == 24
            );
            assert!(
                core::mem::offset_of!(PState, v) == 32 && core::mem::offset_of!(PState, me) == 56
            );
            assert!(
                core::mem::offset_of!(PState, w) == 64 && core::mem::offset_of!(PState, m) == 88
            );
        };
        assert!(k < 3);
        // SAFETY: the record is 12 f64 in this order (`repr(C)`, checked offsets),
        // 32-byte aligned; AVX2 as above.
        unsafe { _mm256_load_pd((s as *const PState as *const f64).add(4 * k)) }
    }
    #[inline]
    #[target_feature(enable = "avx2")]
    pub(super) fn store4(dst: &mut [f64; 4], v: F4) {
        // SAFETY: four values; AVX2 as above.
        unsafe { _mm256_storeu_pd(dst.as_mut_ptr(), v) }
    }
    #[inline]
    #[target_feature(enable = "avx2")]
    pub(super) fn load4(src: &[f64; 4]) -> F4 {
        // SAFETY: four values; AVX2 as above.
        unsafe { _mm256_loadu_pd(src.as_ptr()) }
    }
    /// Four rows into four columns.
    #[inline]
    #[target_feature(enable = "avx2")]
    pub(super) fn transpose(r: [F4; 4]) -> [F4; 4] {
        let t0 = _mm256_unpacklo_pd(r[0], r[1]);
        let t1 = _mm256_unpackhi_pd(r[0], r[1]);
        let t2 = _mm256_unpacklo_pd(r[2], r[3]);
        let t3 = _mm256_unpackhi_pd(r[2], r[3]);
        [
            _mm256_permute2f128_pd::<0x20>(t0, t2),
            _mm256_permute2f128_pd::<0x20>(t1, t3),
            _mm256_permute2f128_pd::<0x31>(t0, t2),
            _mm256_permute2f128_pd::<0x31>(t1, t3),
        ]
    }
    /// nalgebra's `dot` of two 3-vectors: `(a0 b0 + a1 b1) + a2 b2`.
    #[inline]
    #[target_feature(enable = "avx2")]
    pub(super) fn dot(ax: F4, ay: F4, az: F4, bx: F4, by: F4, bz: F4) -> F4 {
        add(add(mul(ax, bx), mul(ay, by)), mul(az, bz))
    }
    /// nalgebra's `cross`.
    #[inline]
    #[target_feature(enable = "avx2")]
    pub(super) fn cross(ax: F4, ay: F4, az: F4, bx: F4, by: F4, bz: F4) -> (F4, F4, F4) {
        (
            sub(mul(ay, bz), mul(az, by)),
            sub(mul(az, bx), mul(ax, bz)),
            sub(mul(ax, by), mul(ay, bx)),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// xorshift64*: a fixed sequence in [0, 1).
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> Real {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as Real / (1u64 << 53) as Real
        }
        fn sym(&mut self, s: Real) -> Real {
            s * (2.0 * self.next() - 1.0)
        }
    }

    fn body(rng: &mut Rng, p: Vec3, r: Real) -> PState {
        let m = 2650.0 * 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
        // slow bodies (a window inside the Taylor branch) and fast ones (the exact branch)
        let vs = if rng.next() < 0.5 { 1e-3 } else { 2.0 };
        PState {
            p,
            r,
            v: Vec3::new(rng.sym(vs), rng.sym(vs), rng.sym(vs)),
            me: m * (1.0 + 0.5 * rng.next()),
            w: Vec3::new(rng.sym(30.0), rng.sym(30.0), rng.sym(30.0)),
            m,
        }
    }

    /// Every lane the batch evaluates gives the scalar kernel's bits (forces, torques,
    /// overlap, the new spring), and every lane it declines is one the scalar kernel
    /// either finds apart or evaluates itself.
    #[test]
    fn lanes_give_the_scalar_kernels_bits() {
        if !ifprs_core::cpu::wide_simd() {
            eprintln!("no AVX2 on this CPU: the lanes are not used, nothing to compare");
            return;
        }
        let rolling = Material {
            rolling_friction: 0.1,
            ..Material::default()
        };
        let table = pair_table(&[Material::default(), rolling], &[]).unwrap();
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        let mut counts = [0usize; 3];
        let (mut exact_ok, mut slide_ok, mut uniform_ok) = (0usize, 0usize, 0usize);
        let (mut off_plane_ok, mut past_series_ok, mut nan_apart) = (0usize, 0usize, 0usize);
        for tangential_damping in [true, false] {
            let cfg = KernelCfg {
                dt: 5e-5,
                dt_hist: 5e-5,
                kt_ratio: 2.0 / 7.0,
                tangential_damping,
                rolling_damping_ratio: 0.0,
                twisting: false,
                v_ref: 1.0,
                wet: None,
            };
            let ctx = ForceCtx {
                cfg: cfg.clone(),
                table: &table,
                nmat: 2,
                window: 2.0 * 0.5 * 5e-5 * 4.0,
            };
            for _batch in 0..200 {
                let mut st = Vec::new();
                let mut mat = Vec::new();
                let mut hist = Vec::new();
                for _ in 0..LANE_BATCH {
                    let (ra, rb) = (0.004 + 0.004 * rng.next(), 0.004 + 0.004 * rng.next());
                    let pa = Vec3::new(rng.sym(1.0), rng.sym(1.0), rng.sym(1.0));
                    let dir = Vec3::new(rng.sym(1.0), rng.sym(1.0), rng.sym(1.0)).normalize();
                    // overlaps up to 2.5 % of the radius and gaps inside the kick window;
                    // one pair in ten out of the screen's reach, one in a hundred at a NaN
                    let u = rng.next();
                    let delta = if u < 0.1 {
                        -3.0 * ctx.window * (1.0 + rng.next())
                    } else {
                        rng.sym(0.02 * ra.min(rb)) + 0.005 * ra.min(rb)
                    };
                    let a = body(&mut rng, pa, ra);
                    let mut b = body(&mut rng, pa + dir * (ra + rb - delta), rb);
                    if u > 0.99 {
                        b.p.x = Real::NAN;
                    }
                    st.push(a);
                    st.push(b);
                    let mi = (rng.next() < 0.1) as u32;
                    mat.push(mi);
                    mat.push(0);
                    let pp = &table[mi as usize * 2];
                    // active springs mostly in the tangent plane, some tilted out of it
                    let tilt = [0.0, 1e-5, 1e-3, 0.3][(rng.next() * 4.0) as usize];
                    let xi = Vec3::new(rng.sym(1e-4), rng.sym(1e-4), rng.sym(1e-4));
                    let xi = xi - (1.0 - tilt) * xi.dot(&dir) * dir;
                    let h = if rng.next() < 0.9 {
                        ContactHist {
                            xi,
                            damp: pp.hertz_damping,
                            ..ContactHist::INACTIVE
                        }
                    } else {
                        ContactHist::INACTIVE
                    };
                    hist.push(h);
                }
                let mut lanes = Lanes::new();
                let (mut ii, mut jj) = ([0u32; LANE_BATCH], [0u32; LANE_BATCH]);
                for l in 0..LANE_BATCH {
                    let pp = &table[mat[2 * l] as usize * 2 + mat[2 * l + 1] as usize];
                    lanes.load_contact(l, &hist[l]);
                    lanes.load_properties(l, pp);
                    (ii[l], jj[l]) = (2 * l as u32, 2 * l as u32 + 1);
                }
                // a batch that ends inside a group of four
                let nl = LANE_BATCH - (_batch % 4);
                // SAFETY: AVX2 detected above.
                unsafe {
                    lanes.gather_bodies_avx2(nl, &st, &ii, &jj);
                    lanes.eval_avx2(nl, ctx.window, &ctx.cfg, None)
                };
                for l in 0..nl {
                    let mut h = hist[l];
                    // the scalar pass: the screen, then the kernel
                    let scalar = if within_reach(&st[2 * l], &st[2 * l + 1], ctx.window) {
                        eval_pair::<true>(2 * l, 2 * l + 1, &st, &mat, &ctx, &mut h)
                    } else {
                        h = ContactHist::INACTIVE;
                        None
                    };
                    if st[2 * l + 1].p.x.is_nan() && hist[l].is_active() {
                        nan_apart += (lanes.state[l] == LANE_APART) as usize;
                    }
                    let state = lanes.state[l];
                    counts[state as usize] += 1;
                    match state {
                        LANE_OK => {
                            let e = scalar.expect(
                                "a lane the batch evaluated is a contact for the scalar kernel",
                            );
                            let v = lanes.result(l);
                            let bits = |x: Vec3| [x.x.to_bits(), x.y.to_bits(), x.z.to_bits()];
                            assert_eq!(bits(v.f), bits(e.f), "force of lane {l}");
                            assert_eq!(bits(v.ti), bits(e.ti), "torque on i of lane {l}");
                            assert_eq!(bits(v.tj), bits(e.tj), "torque on j of lane {l}");
                            assert_eq!(bits(lanes.xi_of(l)), bits(h.xi), "spring of lane {l}");
                            assert_eq!(v.delta.to_bits(), e.delta.to_bits());
                            assert_eq!(v.d_min.to_bits(), e.d_min.to_bits());
                            assert!(!e.new_contact);
                            // which branches the lane took: the exact window average
                            // (window half-width above 2 % of the overlap) and the
                            // Coulomb limit (|f_t| = mu f_n)
                            let (a, b) = (&st[2 * l], &st[2 * l + 1]);
                            let n = (b.p - a.p).normalize();
                            let (li, lj) = (a.r - 0.5 * e.delta, b.r - 0.5 * e.delta);
                            let v_c = a.v - b.v + (li * a.w + lj * b.w).cross(&n);
                            if v_c.dot(&n).abs() * 0.5 * cfg.dt > 0.02 * e.delta {
                                exact_ok += 1;
                            }
                            let f_n = -e.f.dot(&n);
                            let f_t = e.f + f_n * n;
                            let mu = table[mat[2 * l] as usize * 2].sliding_friction;
                            if f_n > 0.0 && (f_t.norm() - mu * f_n).abs() <= 1e-9 * mu * f_n {
                                slide_ok += 1;
                            }
                            // the stored spring off the tangent plane (the series branch)
                            let x0 = hist[l].xi;
                            let an = x0.dot(&n);
                            off_plane_ok += (an * an > 1e-16 * x0.norm_squared()) as usize;
                            // the dashpot factor past its series
                            let (ra, rb) = (a.r, b.r);
                            let r_star = ra * rb / (ra + rb);
                            let (m, inv_m) =
                                (a.me * b.me / (a.me + b.me), (a.me + b.me) / (a.me * b.me));
                            let w = v_c.dot(&n).abs() * (0.5 * cfg.dt);
                            let pp = &table[mat[2 * l] as usize * 2];
                            let t = crate::contact::hertz_window_terms(e.delta, w, r_star, m);
                            let z = pp.sqrt_2e_star * t.smr0 * hist[l].damp * cfg.dt * inv_m;
                            past_series_ok += (z >= 0.1) as usize;
                        }
                        LANE_APART => {
                            assert!(
                                scalar.is_none(),
                                "a lane the batch found apart is apart for the scalar pass"
                            );
                            assert!(!h.is_active());
                        }
                        _ => {
                            // only the cases the lanes leave to the scalar kernel
                            let (a, b) = (&st[2 * l], &st[2 * l + 1]);
                            let n = (b.p - a.p).normalize();
                            let x0 = hist[l].xi;
                            let third_branch = {
                                let an = x0.dot(&n);
                                an * an > 1e-16 * x0.norm_squared()
                                    && an * an / x0.norm_squared() >= 1e-4
                            };
                            let why = !hist[l].is_active()
                                || mat[2 * l] == 1
                                || third_branch
                                || b.p.x.is_nan();
                            assert!(why, "lane {l} left to the scalar kernel without a reason");
                        }
                    }
                }
                // one table entry for every lane (`uniform`): the lanes of that entry's
                // pairs give the same bits as when each lane loads its own
                let before: Vec<_> = (0..nl)
                    .map(|l| (lanes.state[l], lanes.xi_of(l), lanes.result(l)))
                    .collect();
                // SAFETY: AVX2 detected above.
                unsafe { lanes.eval_avx2(nl, ctx.window, &ctx.cfg, Some(&table[0])) };
                for (l, b) in before.iter().enumerate().filter(|&(l, _)| mat[2 * l] == 0) {
                    let bits = |x: Vec3| [x.x.to_bits(), x.y.to_bits(), x.z.to_bits()];
                    assert_eq!(lanes.state[l], b.0);
                    if b.0 == LANE_OK {
                        assert_eq!(bits(lanes.xi_of(l)), bits(b.1));
                        let r = lanes.result(l);
                        assert_eq!(bits(r.f), bits(b.2.f));
                        assert_eq!(bits(r.ti), bits(b.2.ti));
                        assert_eq!(bits(r.tj), bits(b.2.tj));
                        assert_eq!(r.delta.to_bits(), b.2.delta.to_bits());
                        uniform_ok += 1;
                    }
                }
            }
        }
        assert!(uniform_ok > 1000, "{uniform_ok}");
        // the draw reaches every outcome and both window branches
        assert!(counts.iter().all(|&c| c > 500), "outcomes {counts:?}");
        assert!(
            exact_ok > 100,
            "lanes in the exact window branch: {exact_ok}"
        );
        assert!(slide_ok > 100, "lanes at the Coulomb limit: {slide_ok}");
        assert!(
            off_plane_ok > 100,
            "lanes with the spring off the tangent plane: {off_plane_ok}"
        );
        assert!(
            past_series_ok > 100,
            "lanes past the dashpot series: {past_series_ok}"
        );
        assert!(
            nan_apart > 5,
            "active pairs at a NaN found apart (as the screen does): {nan_apart}"
        );
        eprintln!(
            "outcomes {counts:?}, exact window {exact_ok}, sliding {slide_ok}, off plane {off_plane_ok}, \
             past the series {past_series_ok}, NaN apart {nan_apart}"
        );
    }
}
