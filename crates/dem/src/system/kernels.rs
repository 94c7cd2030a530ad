//! The packed kernels of one force evaluation: the pair kernel over screened
//! neighbour blocks, the wall body and the wall-contact history records.

use super::*;

/// Key of mesh contacts in the wall history (matched by normal, not by key).
pub(super) const MESH_KEY: u32 = u32::MAX - 1;

/// History of one particle-wall contact.
#[derive(Clone, Copy, Debug)]
pub(crate) struct WallContact {
    pub(super) wall: u32,
    pub(super) key: u32,
    pub(super) n: Vec3,
    pub(super) hist: ContactHist,
}

#[derive(Default, Clone)]
pub(super) struct WallChunk {
    pub(super) start: Vec<u32>,
    pub(super) entries: Vec<WallContact>,
}

#[derive(Clone, Copy, Debug)]
pub(super) struct MeshHit {
    pub(super) tri: u32,
    pub(super) n: Vec3,
    pub(super) dist: Real,
}

#[derive(Default)]
pub(super) struct ChunkStats {
    pub(super) wall_forces: Vec<Vec3>,
    pub(super) wall_contacts: usize,
    pub(super) new_contacts: usize,
    pub(super) max_ratio: Real,
}

/// Packed per-particle state for the contact kernels (one record per particle,
/// two cache lines), refreshed by the drift and before any force evaluation.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, align(32))]
pub(crate) struct PState {
    /// Position [m].
    pub(super) p: Vec3,
    /// Radius [m].
    pub(super) r: Real,
    /// Velocity [m/s].
    pub(super) v: Vec3,
    /// Translational inertia m + added mass [kg].
    pub(super) me: Real,
    /// Angular velocity [rad/s].
    pub(super) w: Vec3,
    /// Mass [kg].
    pub(super) m: Real,
}

/// Contact force and torque accumulators of one particle: (fx, fy, fz, tx, ty, tz).
pub(super) type Acc6 = [Real; 6];

/// Kick coefficients of one particle, constant over an advance:
/// `u <- a u + b (F_contact + f)`, `omega <- omega + c (T_contact + t)`,
/// with `f = m g + F_ext + beta u_drag`, `a = m_eff/(m_eff + h beta)`,
/// `b = h/(m_eff + h beta)`, `c = h/I`.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct KickCoef {
    pub(super) f: Vec3,
    pub(super) t: Vec3,
    pub(super) a: Real,
    pub(super) b: Real,
    pub(super) c: Real,
}

/// Implicit-drag data of one particle for the impulse accumulation (only
/// filled in advances where some particle has `drag_coeff > 0`).
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct DragCoef {
    /// Drag target velocity `u_drag` [m/s].
    pub(super) ud: Vec3,
    /// `h beta` [kg].
    pub(super) hb: Real,
}

pub(super) struct PairEval {
    pub(super) f: Vec3,
    pub(super) ti: Vec3,
    pub(super) tj: Vec3,
    /// Overlap [m] and the smaller diameter [m]: the overlap ratio is their
    /// quotient, divided out only when it is a new maximum.
    pub(super) delta: Real,
    pub(super) d_min: Real,
    pub(super) touching: bool,
    pub(super) new_contact: bool,
}

/// Shared constants of one force evaluation.
pub(super) struct ForceCtx<'a> {
    pub(super) cfg: KernelCfg,
    pub(super) table: &'a [PairProperties],
    pub(super) nmat: usize,
    /// Upper bound of `|delta_dot| dt / 2` for any pair [m].
    pub(super) window: Real,
}

/// The pair `(i, j)` that [`screen_block`] found within reach.
#[inline(always)]
pub(super) fn eval_pair<const HERTZ: bool>(
    i: usize,
    j: usize,
    st: &[PState],
    mat: &[u32],
    ctx: &ForceCtx<'_>,
    h: &mut ContactHist,
) -> Option<PairEval> {
    let (a, b) = (&st[i], &st[j]);
    let dv = b.p - a.p;
    let sum = a.r + b.r;
    let lim = sum + ctx.window;
    let d2 = dv.norm_squared();
    // Repeats the screen's test: the kernel compiles to fewer instructions with it.
    if d2 >= lim * lim {
        if h.is_active() {
            *h = ContactHist::INACTIVE;
        }
        return None;
    }
    if d2 == 0.0 {
        // Coincident centres: no defined normal; push apart along x.
        return eval_pair_dir::<HERTZ>(a, b, Vec3::new(1.0, 0.0, 0.0), 0.0, mat[i], mat[j], ctx, h);
    }
    let dist = d2.sqrt();
    eval_pair_dir::<HERTZ>(a, b, dv * (1.0 / dist), dist, mat[i], mat[j], ctx, h)
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn eval_pair_dir<const HERTZ: bool>(
    a: &PState,
    b: &PState,
    n: Vec3,
    dist: Real,
    mat_a: u32,
    mat_b: u32,
    ctx: &ForceCtx<'_>,
    h: &mut ContactHist,
) -> Option<PairEval> {
    let sum = a.r + b.r;
    let delta = sum - dist;
    let li = a.r - 0.5 * delta;
    let lj = b.r - 0.5 * delta;
    let v_c = a.v - b.v + (li * a.w + lj * b.w).cross(&n);
    // Most pairs within the screen's reach are apart over their own kick
    // window: leave before the reduced quantities are formed.
    if apart_over_window(v_c.dot(&n), delta, ctx.cfg.dt) {
        if h.is_active() {
            *h = ContactHist::INACTIVE;
        }
        return None;
    }
    let (ma, mb) = (a.me, b.me);
    // Three independent divisions rather than one shared one: R* feeds the
    // longest dependency chain of the kernel (sqrt(R* delta), then the
    // damping), and short separate chains finish earlier.
    let r_star = a.r * b.r / sum;
    let m_star = ma * mb / (ma + mb);
    let inv_m_star = (ma + mb) / (ma * mb);
    let pp = &ctx.table[mat_a as usize * ctx.nmat + mat_b as usize];
    let first = !h.is_active();
    let m_star_dry = if first { a.m * b.m / (a.m + b.m) } else { 0.0 };
    let i_roll = if pp.rolling_friction > 0.0 {
        let ia = 0.4 * a.m * a.r * a.r + a.m * li * li;
        let ib = 0.4 * b.m * b.r * b.r + b.m * lj * lj;
        ia * ib / (ia + ib)
    } else {
        0.0
    };
    let i_twist = if ctx.cfg.twisting {
        let ia = 0.4 * a.m * a.r * a.r;
        let ib = 0.4 * b.m * b.r * b.r;
        ia * ib / (ia + ib)
    } else {
        0.0
    };
    let m_am_star = match &ctx.cfg.wet {
        Some(wet) if first => {
            let vol = 4.0 / 3.0 * std::f64::consts::PI;
            let x = a.m + wet.added_mass(vol * a.r * a.r * a.r);
            let y = b.m + wet.added_mass(vol * b.r * b.r * b.r);
            x * y / (x + y)
        }
        _ => 0.0,
    };
    let inp = ContactInput {
        n,
        delta,
        v_c,
        w_rel: a.w - b.w,
        r_star,
        m_star,
        inv_m_star,
        m_star_dry,
        i_roll,
        i_twist,
        m_am_star,
    };
    let out = contact::<HERTZ>(&inp, pp, &ctx.cfg, h)?;
    let nf = n.cross(&out.f_t);
    Some(PairEval {
        f: out.f,
        ti: li * nf + out.m_roll,
        tj: lj * nf - out.m_roll,
        delta,
        d_min: 2.0 * a.r.min(b.r),
        touching: delta > 0.0,
        new_contact: out.new_contact,
    })
}

/// Particles per pair-force block: a function of N only (never of the thread
/// count), large enough that few pairs cross blocks, small enough for two
/// threads to share the work of 10^3 particles.
pub(super) fn pair_block(n: usize) -> usize {
    (n / 4).clamp(512, 8192)
}

/// Pairs screened per block before the full kernel.
pub(super) const SCREEN_BLOCK: usize = 256;

/// The screen's test: the centres of `a` and `b` closer than the sum of radii plus
/// the kick window.
#[inline(always)]
pub(super) fn within_reach(a: &PState, b: &PState, window: Real) -> bool {
    let d2 = (b.p - a.p).norm_squared();
    let lim = a.r + b.r + window;
    d2 < lim * lim
}

/// Screens the pairs of the block starting at pair `p0` (history slice
/// `hist`): writes the indices of pairs within reach (centre distance below
/// the sum of radii plus the kick window) to `near` and returns their number;
/// clears the history of pairs out of reach. No branch on the distance, so the
/// full kernel then runs back to back over the pairs that matter.
#[inline(always)]
pub(super) fn screen_block(
    p0: usize,
    pi: &[u32],
    pj: &[u32],
    st: &[PState],
    window: Real,
    hist: &mut [ContactHist],
    near: &mut [u32; SCREEN_BLOCK],
) -> usize {
    const { assert!(SCREEN_BLOCK.is_power_of_two()) };
    debug_assert!(hist.len() <= SCREEN_BLOCK);
    let len = hist.len().min(SCREEN_BLOCK);
    let mut k = 0usize;
    for (q, ((h, &i), &j)) in hist[..len]
        .iter_mut()
        .zip(&pi[p0..p0 + len])
        .zip(&pj[p0..p0 + len])
        .enumerate()
    {
        let is_near = within_reach(&st[i as usize], &st[j as usize], window);
        // k <= q < SCREEN_BLOCK: the mask only spares the bounds check.
        near[k & (SCREEN_BLOCK - 1)] = (p0 + q) as u32;
        k += is_near as usize;
        if !is_near && h.is_active() {
            *h = ContactHist::INACTIVE;
        }
    }
    k
}

/// A particle as the first body of wall contacts.
pub(super) struct WallBody {
    pub(super) pos: Vec3,
    pub(super) u: Vec3,
    pub(super) om: Vec3,
    pub(super) d: Real,
    pub(super) r: Real,
    pub(super) m: Real,
    pub(super) me: Real,
    pub(super) inertia: Real,
    pub(super) m_am: Real,
    pub(super) mat: usize,
}

impl WallBody {
    #[inline(always)]
    pub(super) fn new(s: &PState, mat: u32, wet: Option<&WetRestitution>) -> Self {
        let r = s.r;
        WallBody {
            pos: s.p,
            u: s.v,
            om: s.w,
            d: 2.0 * r,
            r,
            m: s.m,
            me: s.me,
            inertia: 0.4 * s.m * r * r,
            m_am: wet.map_or(0.0, |w| {
                s.m + w.added_mass(4.0 / 3.0 * std::f64::consts::PI * r * r * r)
            }),
            mat: mat as usize,
        }
    }

    /// Contact with a wall feature at signed distance `dist` along the unit normal `nrm`.
    #[inline(always)]
    pub(super) fn contact<const HERTZ: bool>(
        &self,
        nrm: Vec3,
        dist: Real,
        pp: &PairProperties,
        cfg: &KernelCfg,
        h: &mut ContactHist,
    ) -> Option<ContactOutput> {
        let lever = dist.max(0.0);
        let delta = self.r - dist;
        let v_c = self.u + (lever * self.om).cross(&nrm);
        if apart_over_window(v_c.dot(&nrm), delta, cfg.dt) {
            if h.is_active() {
                *h = ContactHist::INACTIVE;
            }
            return None;
        }
        let inp = ContactInput {
            n: nrm,
            delta,
            v_c,
            w_rel: self.om,
            r_star: self.r,
            m_star: self.me,
            inv_m_star: 1.0 / self.me,
            m_star_dry: self.m,
            i_roll: self.inertia + self.m * lever * lever,
            i_twist: self.inertia,
            m_am_star: self.m_am,
        };
        contact::<HERTZ>(&inp, pp, cfg, h)
    }
}
