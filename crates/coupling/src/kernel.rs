//! Kernels of the semi-resolved coupling (thesis section 4.3).
//!
//! Two families of weights are computed per particle, always normalised
//! *discretely* over the cells that actually lie inside the support and are
//! not solid, so that the whole particle volume and force land on the grid
//! near walls too, and so that sampled quantities reproduce constants
//! exactly:
//!
//! * **spreading** weights `w_j` (particle -> grid), thesis eq. 4.5-4.9:
//!   the Gaussian kernel `phi(r) = exp(-r^2 / (2 sigma^2))` with
//!   `sigma = gamma d_p` (eq. 4.13) cut off at `R = 3 sigma` (eq. 4.7), or its
//!   polynomial approximation `(1 - (r/R)^2)^4` (eq. 4.8), or the plain
//!   centroid (one cell, unresolved) and trilinear (cloud-in-cell) schemes.
//!   `w_j = phi(r_j) kappa_j V_j / sum_k phi(r_k) kappa_k V_k`, with `kappa`
//!   the cut-cell fluid fraction, so `sum_j w_j = 1`. A particle quantity `Q`
//!   contributes the density `Q w_j / (kappa_j V_j)` to cell `j`; the
//!   analytic normalisation `(sigma sqrt(2 pi))^-n_d` of eq. 4.5 cancels.
//! * **sampling** weights `s_j` (grid -> particle) for the *undisturbed*
//!   fluid velocity and fluid fraction, thesis eq. 4.10-4.12: the quadratic
//!   distance weighting `psi(r) ~ r^2` inside `R`, zero at the particle
//!   centre where its own disturbance is largest. Only fluid cells take part
//!   and the weights are renormalised over them (`s_j ~ r_j^2 kappa_j V_j`),
//!   so a particle sliding on a wall samples water, not the wall's zero
//!   velocity. The 2D/3D constants of eq. 4.10 cancel in the normalisation.
//!
//! Where no fluid cell falls inside the support (a support narrower than the
//! cell spacing, or a particle whose sampling cells are all at r = 0), the
//! weights fall back to the containing fluid cell (or the nearest one).

use ifprs_core::Real;

use crate::geometry::{CellGeometry, MIN_FLUID_FRACTION};
use crate::CouplingError;

/// Kernel used to spread particle volume and force onto the grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KernelKind {
    /// Everything into the cell containing the particle centre (unresolved CFD-DEM, as DPMFoam).
    Centroid,
    /// Cloud-in-cell: the 8 (2D: 4) cells whose centres surround the particle.
    Trilinear,
    /// Gaussian approximated by `(1 - (r/3 sigma)^2)^4` (thesis eq. 4.8; the thesis's default).
    GaussianPolynomial,
    /// Exact Gaussian `exp(-r^2 / 2 sigma^2)` truncated at 3 sigma (thesis eq. 4.5, 4.7).
    GaussianExact,
}

impl KernelKind {
    /// Every variant, in the order scene references list them.
    pub const ALL: [KernelKind; 4] = [
        KernelKind::Centroid,
        KernelKind::Trilinear,
        KernelKind::GaussianPolynomial,
        KernelKind::GaussianExact,
    ];

    /// Name used in scenes and reports.
    pub fn name(self) -> &'static str {
        match self {
            KernelKind::Centroid => "centroid",
            KernelKind::Trilinear => "trilinear",
            KernelKind::GaussianPolynomial => "gaussian_polynomial",
            KernelKind::GaussianExact => "gaussian_exact",
        }
    }

    /// Parses [`KernelKind::name`].
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }

    /// True for the two Gaussian kernels (which have a distance factor gamma).
    pub fn is_gaussian(self) -> bool {
        matches!(
            self,
            KernelKind::GaussianPolynomial | KernelKind::GaussianExact
        )
    }
}

/// How the undisturbed fluid state is sampled at a particle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SamplingKind {
    /// Quadratic distance weighting psi ~ r^2 inside 3 sigma over fluid cells (thesis eq. 4.10-4.12).
    UndisturbedQuadratic,
    /// The same weights as the spreading kernel (samples the *disturbed* flow; for comparison).
    SameAsSpreading,
}

/// Kernel settings of a scene.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct KernelParams {
    /// Spreading kernel.
    pub kind: KernelKind,
    /// Distance factor gamma: sigma = gamma d_p (thesis eq. 4.13) [-].
    pub gamma: Real,
    /// Support radius in standard deviations (3 in the thesis, eq. 4.7) [-].
    pub cutoff_sigmas: Real,
    /// Sampling of the undisturbed flow.
    pub sampling: SamplingKind,
}

impl Default for KernelParams {
    fn default() -> Self {
        KernelParams {
            kind: KernelKind::GaussianPolynomial,
            gamma: 1.0,
            cutoff_sigmas: 3.0,
            sampling: SamplingKind::UndisturbedQuadratic,
        }
    }
}

/// Allowed range of the distance factor gamma [-].
pub const GAMMA_RANGE: (Real, Real) = (0.05, 20.0);

impl KernelParams {
    /// Builds kernel settings with the thesis's 3-sigma cut-off and undisturbed sampling.
    pub fn new(kind: KernelKind, gamma: Real) -> Self {
        KernelParams {
            kind,
            gamma,
            ..Default::default()
        }
    }

    /// Checks the parameters against their allowed ranges.
    pub fn validate(&self) -> Result<(), CouplingError> {
        if !(self.gamma >= GAMMA_RANGE.0 && self.gamma <= GAMMA_RANGE.1) {
            return Err(CouplingError::OutOfRange {
                field: "kernel.gamma",
                value: self.gamma,
                min: GAMMA_RANGE.0,
                max: GAMMA_RANGE.1,
            });
        }
        if !(self.cutoff_sigmas >= 1.0 && self.cutoff_sigmas <= 6.0) {
            return Err(CouplingError::OutOfRange {
                field: "kernel.cutoff_sigmas",
                value: self.cutoff_sigmas,
                min: 1.0,
                max: 6.0,
            });
        }
        Ok(())
    }

    /// Standard deviation sigma = gamma d_p [m].
    #[inline]
    pub fn sigma(&self, d_p: Real) -> Real {
        self.gamma * d_p
    }

    /// Support radius R = cutoff * sigma [m] (for Gaussian spreading and for sampling).
    #[inline]
    pub fn support_radius(&self, d_p: Real) -> Real {
        self.cutoff_sigmas * self.gamma * d_p
    }

    /// Unnormalised spreading kernel value at squared distance `r2` [-].
    #[inline(always)]
    fn phi(&self, r2: Real, sigma: Real, radius2: Real) -> Real {
        if r2 >= radius2 {
            return 0.0;
        }
        match self.kind {
            KernelKind::GaussianExact => (-0.5 * r2 / (sigma * sigma)).exp(),
            _ => {
                let q = 1.0 - r2 / radius2;
                let q2 = q * q;
                q2 * q2
            }
        }
    }
}

/// Sparse weights of one particle: parallel lists of cell indices and weights.
#[derive(Clone, Debug, Default)]
pub struct Weights {
    /// Flat cell indices.
    pub cells: Vec<usize>,
    /// Weights, summing to 1.
    pub w: Vec<Real>,
    /// Spreading density factors `w_j / (kappa_j V_j)` [1/m^3] (filled by the
    /// spreading weights only): what a unit quantity adds to cell j's
    /// density, kept so the scatter loop needs no cell-volume lookups.
    pub(crate) dens: Vec<Real>,
    axis: [Vec<(usize, Real)>; 3],
    /// Per x entry of the support: (i, dx^2, cell width) [-, m^2, m].
    x_table: Vec<(usize, Real, Real)>,
}

impl Weights {
    /// Empty scratch.
    pub fn new() -> Self {
        Weights::default()
    }

    fn clear(&mut self) {
        self.cells.clear();
        self.w.clear();
        self.dens.clear();
    }

    fn normalise(&mut self) -> bool {
        let s: Real = self.w.iter().sum();
        if s > 0.0 && s.is_finite() {
            let inv = 1.0 / s;
            for w in &mut self.w {
                *w *= inv;
            }
            for d in &mut self.dens {
                *d *= inv;
            }
            true
        } else {
            false
        }
    }

    /// Sum of the weights (1 after a successful computation).
    pub fn sum(&self) -> Real {
        self.w.iter().sum()
    }
}

/// Density factors `w_j / (kappa_j V_j)` of already normalised weights
/// (one-cell and trilinear kernels: a handful of cells).
fn fill_dens(geom: &CellGeometry, out: &mut Weights) {
    let (nx, ny) = (geom.n[0], geom.n[1]);
    out.dens.clear();
    for (&c, &w) in out.cells.iter().zip(&out.w) {
        let (i, j, k) = (c % nx, (c / nx) % ny, c / (nx * ny));
        out.dens
            .push(w / (geom.fluid_fraction[c] * geom.volume(i, j, k)));
    }
}

#[inline(always)]
fn is_fluid(geom: &CellGeometry, c: usize) -> bool {
    geom.fluid_fraction[c] > MIN_FLUID_FRACTION
}

/// Containing cell if fluid, else the nearest fluid cell (by centre
/// distance) within a growing neighbourhood. `None` if the grid has no fluid
/// cell within 4 cells.
pub fn nearest_fluid_cell(geom: &CellGeometry, pos: [Real; 3]) -> Option<usize> {
    let ijk = [
        geom.locate(0, pos[0]),
        geom.locate(1, pos[1]),
        geom.locate(2, pos[2]),
    ];
    let c = geom.index(ijk[0], ijk[1], ijk[2]);
    if is_fluid(geom, c) {
        return Some(c);
    }
    for reach in 1..=4isize {
        let mut best: Option<(Real, usize)> = None;
        let span = |a: usize| -> Vec<usize> {
            let n = geom.n[a] as isize;
            let i0 = ijk[a] as isize;
            (-reach..=reach)
                .filter_map(|o| {
                    let i = i0 + o;
                    if geom.periodic[a] {
                        Some(i.rem_euclid(n) as usize)
                    } else if i >= 0 && i < n {
                        Some(i as usize)
                    } else {
                        None
                    }
                })
                .collect()
        };
        let (sx, sy, sz) = (span(0), span(1), span(2));
        for &k in &sz {
            for &j in &sy {
                for &i in &sx {
                    let c = geom.index(i, j, k);
                    if !is_fluid(geom, c) {
                        continue;
                    }
                    let dx = geom.separation(0, geom.centres[0][i], pos[0]);
                    let dy = if geom.two_d {
                        0.0
                    } else {
                        geom.separation(1, geom.centres[1][j], pos[1])
                    };
                    let dz = geom.separation(2, geom.centres[2][k], pos[2]);
                    let r2 = dx * dx + dy * dy + dz * dz;
                    if best.map_or(true, |(b, bc)| r2 < b || (r2 == b && c < bc)) {
                        best = Some((r2, c));
                    }
                }
            }
        }
        if let Some((_, c)) = best {
            return Some(c);
        }
    }
    None
}

fn centroid_weights(
    geom: &CellGeometry,
    pos: [Real; 3],
    out: &mut Weights,
) -> Result<(), CouplingError> {
    out.clear();
    let c = nearest_fluid_cell(geom, pos).ok_or(CouplingError::NoFluidNearParticle {
        x: pos[0],
        y: pos[1],
        z: pos[2],
    })?;
    out.cells.push(c);
    out.w.push(1.0);
    fill_dens(geom, out);
    Ok(())
}

fn trilinear_local(geom: &CellGeometry, pos: [Real; 3], out: &mut Weights) {
    out.clear();
    // Along each axis: the two centres bracketing the position and their hat weights.
    let mut lists: [[(usize, Real); 2]; 3] = [[(0, 0.0); 2]; 3];
    let mut counts = [2usize; 3];
    for a in 0..3 {
        let n = geom.n[a];
        if n == 1 || (a == 1 && geom.two_d) {
            lists[a] = [(0, 1.0), (0, 0.0)];
            counts[a] = 1;
            continue;
        }
        let c = &geom.centres[a];
        let x = if geom.periodic[a] {
            geom.wrap(a, pos[a])
        } else {
            pos[a]
        };
        let hi = c.partition_point(|&ci| ci <= x);
        let (i0, i1, t) = if hi == 0 {
            if geom.periodic[a] {
                let l = geom.length(a);
                let t = (x - (c[n - 1] - l)) / (c[0] - (c[n - 1] - l));
                (n - 1, 0, t)
            } else {
                (0, 0, 0.0)
            }
        } else if hi == n {
            if geom.periodic[a] {
                let l = geom.length(a);
                let t = (x - c[n - 1]) / (c[0] + l - c[n - 1]);
                (n - 1, 0, t)
            } else {
                (n - 1, n - 1, 0.0)
            }
        } else {
            let t = (x - c[hi - 1]) / (c[hi] - c[hi - 1]);
            (hi - 1, hi, t)
        };
        lists[a] = [(i0, 1.0 - t), (i1, t)];
    }
    for kz in 0..counts[2] {
        for ky in 0..counts[1] {
            for kx in 0..counts[0] {
                let (i, wx) = lists[0][kx];
                let (j, wy) = lists[1][ky];
                let (k, wz) = lists[2][kz];
                let c = geom.index(i, j, k);
                let w = wx * wy * wz;
                if w > 0.0 && is_fluid(geom, c) {
                    if let Some(p) = out.cells.iter().position(|&q| q == c) {
                        out.w[p] += w * geom.fluid_fraction[c];
                    } else {
                        out.cells.push(c);
                        out.w.push(w * geom.fluid_fraction[c]);
                    }
                }
            }
        }
    }
}

/// Visits every fluid cell whose centre lies strictly within `radius` of
/// `pos`, with its squared distance, fluid fraction and full cell volume;
/// `weight` returns the unnormalised weight and, when `DENS`, the matching
/// unnormalised density factor (weight / (kappa V)).
fn support_cells<const DENS: bool>(
    geom: &CellGeometry,
    pos: [Real; 3],
    radius: Real,
    out: &mut Weights,
    weight: impl FnMut(Real, Real, Real) -> (Real, Real),
) {
    support_cells_with::<DENS, false>(geom, pos, radius, out, None, weight)
}

/// As [`support_cells`]; when `SAMPLE`, `samp` also receives the unnormalised
/// undisturbed sampling weights `r^2 kappa V` of the same cells (those above zero),
/// computed as [`sampling_weights`] computes them: the same bits.
fn support_cells_with<const DENS: bool, const SAMPLE: bool>(
    geom: &CellGeometry,
    pos: [Real; 3],
    radius: Real,
    out: &mut Weights,
    mut samp: Option<&mut Weights>,
    mut weight: impl FnMut(Real, Real, Real) -> (Real, Real),
) {
    out.clear();
    if let Some(s) = samp.as_deref_mut() {
        s.clear();
    }
    let mut axis = std::mem::take(&mut out.axis);
    for a in 0..3 {
        geom.axis_range(a, pos[a], radius, &mut axis[a]);
    }
    // per x entry, once per particle: dx^2 and the cell width (the values the cell loop
    // used to form per cell: the same bits)
    let mut xs = std::mem::take(&mut out.x_table);
    xs.clear();
    xs.extend(
        axis[0]
            .iter()
            .map(|&(i, dx)| (i, dx * dx, geom.width(0, i))),
    );
    // every (x, y, z) entry triple is one distinct cell: at most this many are kept
    let cap = axis[0].len() * axis[1].len() * axis[2].len();
    out.cells.reserve(cap);
    out.w.reserve(cap);
    if DENS {
        out.dens.reserve(cap);
    }
    let (oc, ow, od) = (
        out.cells.as_mut_ptr(),
        out.w.as_mut_ptr(),
        out.dens.as_mut_ptr(),
    );
    let (sc, sw) = match samp.as_deref_mut() {
        Some(s) if SAMPLE => {
            s.cells.reserve(cap);
            s.w.reserve(cap);
            (s.cells.as_mut_ptr(), s.w.as_mut_ptr())
        }
        _ => (std::ptr::null_mut(), std::ptr::null_mut()),
    };
    let (mut m, mut ms) = (0usize, 0usize);
    let ff = &geom.fluid_fraction[..];
    let r2max = radius * radius;
    for &(k, dz) in &axis[2] {
        for &(j, dy) in &axis[1] {
            let dy = if geom.two_d { 0.0 } else { dy };
            let ryz = dy * dy + dz * dz;
            if ryz >= r2max {
                continue;
            }
            let wyz = geom.width(1, j) * geom.width(2, k);
            let row = geom.index(0, j, k);
            for &(i, dx2, wx) in &xs {
                let r2 = dx2 + ryz;
                if r2 >= r2max {
                    continue;
                }
                let c = row + i;
                let kappa = ff[c];
                if kappa <= MIN_FLUID_FRACTION {
                    continue;
                }
                let vol = wx * wyz;
                if SAMPLE && !sc.is_null() {
                    let ws = r2 * kappa * vol;
                    if ws > 0.0 {
                        // SAFETY: ms < cap, the reserved length (one write per cell at most).
                        unsafe {
                            sc.add(ms).write(c);
                            sw.add(ms).write(ws);
                        }
                        ms += 1;
                    }
                }
                let (w, d) = weight(r2, kappa, vol);
                if w > 0.0 {
                    // SAFETY: m < cap, the reserved length (one write per cell at most).
                    unsafe {
                        oc.add(m).write(c);
                        ow.add(m).write(w);
                        if DENS {
                            od.add(m).write(d);
                        }
                    }
                    m += 1;
                }
            }
        }
    }
    // SAFETY: the first m (ms) elements were written above; the elements are plain numbers.
    unsafe {
        out.cells.set_len(m);
        out.w.set_len(m);
        if DENS {
            out.dens.set_len(m);
        }
        if let Some(s) = samp {
            if SAMPLE {
                s.cells.set_len(ms);
                s.w.set_len(ms);
            }
        }
    }
    out.axis = axis;
    out.x_table = xs;
}

/// Spreading weights that stay within the kernel's own reach (the Gaussian
/// support, or the neighbouring cells for the one-cell kernels). Returns
/// `false`, leaving `out` empty, when the nearest-fluid-cell fallback is
/// needed instead.
pub fn local_spreading_weights(
    geom: &CellGeometry,
    params: &KernelParams,
    pos: [Real; 3],
    d_p: Real,
    out: &mut Weights,
) -> bool {
    match params.kind {
        KernelKind::Centroid => {
            out.clear();
            let c = geom.index(
                geom.locate(0, pos[0]),
                geom.locate(1, pos[1]),
                geom.locate(2, pos[2]),
            );
            if is_fluid(geom, c) {
                out.cells.push(c);
                out.w.push(1.0);
                fill_dens(geom, out);
                true
            } else {
                false
            }
        }
        KernelKind::Trilinear => {
            trilinear_local(geom, pos, out);
            if out.normalise() {
                fill_dens(geom, out);
                true
            } else {
                out.clear();
                false
            }
        }
        KernelKind::GaussianPolynomial | KernelKind::GaussianExact => {
            let sigma = params.sigma(d_p);
            let radius = params.support_radius(d_p);
            let r2max = radius * radius;
            support_cells::<true>(geom, pos, radius, out, |r2, kappa, vol| {
                let phi = params.phi(r2, sigma, r2max);
                (phi * kappa * vol, phi)
            });
            if out.normalise() {
                true
            } else {
                out.clear();
                false
            }
        }
    }
}

/// Whether [`local_spreading_and_sampling_weights`] serves these settings: a Gaussian
/// spreading kernel and the undisturbed quadratic sampling, whose supports are the
/// same sphere of radius `3 sigma`.
pub fn shares_support(params: &KernelParams) -> bool {
    params.kind.is_gaussian() && params.sampling == SamplingKind::UndisturbedQuadratic
}

/// [`local_spreading_weights`] and, from the same visit of the support, the sampling
/// weights of [`sampling_weights`] (bit for bit) where they need no fallback. Returns
/// (spreading found fluid, sampling found fluid); an unsuccessful side is left empty.
/// Only for settings where [`shares_support`] holds.
pub fn local_spreading_and_sampling_weights(
    geom: &CellGeometry,
    params: &KernelParams,
    pos: [Real; 3],
    d_p: Real,
    out: &mut Weights,
    samp: &mut Weights,
) -> (bool, bool) {
    debug_assert!(shares_support(params));
    let sigma = params.sigma(d_p);
    let radius = params.support_radius(d_p);
    let r2max = radius * radius;
    support_cells_with::<true, true>(geom, pos, radius, out, Some(samp), |r2, kappa, vol| {
        let phi = params.phi(r2, sigma, r2max);
        (phi * kappa * vol, phi)
    });
    let spread_ok = out.normalise();
    if !spread_ok {
        out.clear();
    }
    let sample_ok = samp.normalise();
    if !sample_ok {
        samp.clear();
    }
    (spread_ok, sample_ok)
}

/// Normalised spreading weights of a particle at `pos` with diameter `d_p`,
/// falling back to the nearest fluid cell when the kernel finds none.
pub fn spreading_weights(
    geom: &CellGeometry,
    params: &KernelParams,
    pos: [Real; 3],
    d_p: Real,
    out: &mut Weights,
) -> Result<(), CouplingError> {
    if local_spreading_weights(geom, params, pos, d_p, out) {
        Ok(())
    } else {
        centroid_weights(geom, pos, out)
    }
}

/// Distance beyond which [`local_spreading_weights`] never reaches [m].
pub fn local_reach(geom: &CellGeometry, params: &KernelParams, d_p: Real) -> Real {
    if params.kind.is_gaussian() {
        params.support_radius(d_p)
    } else {
        1.01 * geom.max_spacing() * 3f64.sqrt()
    }
}

/// Normalised sampling weights of the undisturbed fluid at a particle.
pub fn sampling_weights(
    geom: &CellGeometry,
    params: &KernelParams,
    pos: [Real; 3],
    d_p: Real,
    out: &mut Weights,
) -> Result<(), CouplingError> {
    match params.sampling {
        SamplingKind::SameAsSpreading => spreading_weights(geom, params, pos, d_p, out),
        SamplingKind::UndisturbedQuadratic => {
            // The quadratic weighting needs a support; for the one-cell kernels
            // take the radius of the Gaussian with the same gamma.
            let radius = params.support_radius(d_p);
            support_cells::<false>(geom, pos, radius, out, |r2, kappa, vol| {
                (r2 * kappa * vol, 0.0)
            });
            if !out.normalise() {
                centroid_weights(geom, pos, out)
            } else {
                Ok(())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ifprs_core::rng::Rng;

    fn box_grid(n: usize) -> CellGeometry {
        CellGeometry::uniform_box([0.0; 3], [0.1; 3], [n, n, n], [false; 3], false).unwrap()
    }

    #[test]
    fn spreading_weights_sum_to_one_for_every_kernel_and_random_positions() {
        let g = box_grid(10);
        let mut rng = Rng::new(5);
        let mut w = Weights::new();
        for kind in [
            KernelKind::Centroid,
            KernelKind::Trilinear,
            KernelKind::GaussianPolynomial,
            KernelKind::GaussianExact,
        ] {
            for _ in 0..200 {
                let pos = [
                    rng.uniform_in(0.0, 0.1),
                    rng.uniform_in(0.0, 0.1),
                    rng.uniform_in(0.0, 0.1),
                ];
                let p = KernelParams::new(kind, rng.uniform_in(0.8, 3.0));
                spreading_weights(&g, &p, pos, 0.01, &mut w).unwrap();
                assert!((w.sum() - 1.0).abs() < 1e-13, "{kind:?}");
                assert!(w.w.iter().all(|&x| x >= 0.0));
                sampling_weights(&g, &p, pos, 0.01, &mut w).unwrap();
                assert!((w.sum() - 1.0).abs() < 1e-13);
            }
        }
    }

    #[test]
    fn gaussian_weights_reproduce_the_particle_centre_as_first_moment_in_the_interior() {
        // On a fine uniform grid, far from walls, the discrete kernel is symmetric:
        // sum w_j x_j = x_p to high accuracy.
        let g =
            CellGeometry::uniform_box([0.0; 3], [0.2; 3], [40, 40, 40], [false; 3], false).unwrap();
        let p = KernelParams::new(KernelKind::GaussianExact, 1.0);
        let mut w = Weights::new();
        let pos = [0.1013, 0.0977, 0.1049];
        spreading_weights(&g, &p, pos, 0.01, &mut w).unwrap();
        let mut m = [0.0; 3];
        for (&c, &wi) in w.cells.iter().zip(&w.w) {
            let (i, j, k) = (c % 40, (c / 40) % 40, c / 1600);
            m[0] += wi * g.centres[0][i];
            m[1] += wi * g.centres[1][j];
            m[2] += wi * g.centres[2][k];
        }
        for a in 0..3 {
            // The hard cut-off at 3 sigma (phi = 0.011 there) admits cells asymmetrically,
            // which shifts the first moment by O(phi(3 sigma) h): allow 1e-3 d_p.
            assert!(
                (m[a] - pos[a]).abs() < 1e-3 * 0.01,
                "axis {a}: {} vs {}",
                m[a],
                pos[a]
            );
        }
    }

    #[test]
    fn sampling_ignores_solid_cells_next_to_a_wall() {
        // Lower half of the box solid: a particle just above the interface samples only fluid.
        let mut g = box_grid(20);
        for k in 0..20 {
            for j in 0..20 {
                for i in 0..20 {
                    if k < 10 {
                        let c = g.index(i, j, k);
                        g.fluid_fraction[c] = 0.0;
                    }
                }
            }
        }
        let p = KernelParams::new(KernelKind::GaussianPolynomial, 1.0);
        let mut w = Weights::new();
        sampling_weights(&g, &p, [0.05, 0.05, 0.0505], 0.01, &mut w).unwrap();
        assert!(!w.cells.is_empty());
        for &c in &w.cells {
            assert!(c / 400 >= 10, "sampled a solid cell");
        }
        assert!((w.sum() - 1.0).abs() < 1e-13);
    }

    #[test]
    fn narrow_support_falls_back_to_the_containing_cell() {
        let g = box_grid(10);
        let p = KernelParams::new(KernelKind::GaussianPolynomial, 0.05);
        let mut w = Weights::new();
        spreading_weights(&g, &p, [0.052, 0.052, 0.052], 0.001, &mut w).unwrap();
        assert_eq!(w.cells, vec![g.index(5, 5, 5)]);
        assert_eq!(w.w, vec![1.0]);
    }
}
