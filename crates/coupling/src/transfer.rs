//! Particle-to-grid spreading and grid-to-particle sampling (thesis eq.
//! 4.6, 4.9, 4.11, 4.12), in parallel and independent of the thread count.
//!
//! Spreading scatters into shared cell fields. To do that in parallel
//! without atomics and with a fixed summation order, particles are binned
//! into blocks at least two support radii wide and the blocks are processed
//! in 8 colour passes (parity of the block coordinates; 4 in 2D): within a
//! pass, no two blocks touch the same cell, and inside a block particles are
//! taken in index order. Every cell therefore receives its contributions in
//! the same order whatever the number of threads, so results are bitwise
//! reproducible.
//!
//! Sampling only reads cell fields and runs in parallel over particles.

use ifprs_core::Real;
use rayon::prelude::*;

use crate::geometry::CellGeometry;
use crate::kernel::{
    local_reach, local_spreading_and_sampling_weights, local_spreading_weights, sampling_weights,
    shares_support, spreading_weights, KernelKind, KernelParams, Weights,
};
use crate::CouplingError;

/// Positions and diameters of the particles to transfer (SoA slices).
#[derive(Clone, Copy, Debug)]
pub struct ParticleView<'a> {
    /// x [m]
    pub x: &'a [Real],
    /// y [m]
    pub y: &'a [Real],
    /// z [m]
    pub z: &'a [Real],
    /// diameter d_p [m]
    pub diameter: &'a [Real],
}

impl<'a> ParticleView<'a> {
    /// The positions and diameters of the DEM's particles.
    pub fn of(p: &'a ifprs_dem::Particles) -> Self {
        ParticleView {
            x: p.x.as_slice(),
            y: p.y.as_slice(),
            z: p.z.as_slice(),
            diameter: p.diameter.as_slice(),
        }
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.x.len()
    }
    /// True when there are no particles.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
    #[inline(always)]
    fn pos(&self, n: usize) -> [Real; 3] {
        [self.x[n], self.y[n], self.z[n]]
    }
}

/// A raw pointer that may be shared between threads because the colour
/// passes guarantee that concurrent writers touch disjoint elements.
#[derive(Clone, Copy)]
struct SharedMut(*mut Real);
unsafe impl Send for SharedMut {}
unsafe impl Sync for SharedMut {}

/// Colour-pass schedule: particle order grouped by (colour, block).
#[derive(Clone, Debug, Default)]
pub struct Schedule {
    /// Particle indices ordered by colour, then block, then index.
    order: Vec<u32>,
    /// Start offsets into `order` of each block, per colour: `blocks[c]` lists (start, end).
    blocks: [Vec<(u32, u32)>; 8],
}

impl Schedule {
    /// Builds the schedule for the current particle positions.
    pub fn build(geom: &CellGeometry, params: &KernelParams, parts: &ParticleView) -> Schedule {
        let d_max = parts.diameter.iter().cloned().fold(0.0, Real::max);
        let r = local_reach(geom, params, d_max);
        let mut nb = [1usize; 3];
        for a in 0..3 {
            if a == 1 && geom.two_d {
                continue;
            }
            let l = geom.length(a);
            let mut n = (l / (2.0 * r) * (1.0 - 1e-12)).floor() as usize;
            n = n.max(1);
            if geom.periodic[a] && n > 1 && n % 2 == 1 {
                n -= 1;
            }
            nb[a] = n;
        }
        let bin_of = |a: usize, x: Real| -> usize {
            let lo = geom.faces[a][0];
            let l = geom.length(a);
            let x = if geom.periodic[a] { geom.wrap(a, x) } else { x };
            let b = ((x - lo) / l * nb[a] as Real).floor();
            if b.is_nan() || b < 0.0 {
                0
            } else {
                (b as usize).min(nb[a] - 1)
            }
        };
        let mut keyed: Vec<(u8, u32, u32)> = (0..parts.len())
            .map(|n| {
                let b = [
                    bin_of(0, parts.x[n]),
                    bin_of(1, parts.y[n]),
                    bin_of(2, parts.z[n]),
                ];
                let colour = ((b[0] & 1) + 2 * (b[1] & 1) + 4 * (b[2] & 1)) as u8;
                let block = (b[0] + nb[0] * (b[1] + nb[1] * b[2])) as u32;
                (colour, block, n as u32)
            })
            .collect();
        keyed.sort_unstable();
        let mut s = Schedule {
            order: keyed.iter().map(|k| k.2).collect(),
            blocks: Default::default(),
        };
        let mut start = 0usize;
        while start < keyed.len() {
            let (c, b, _) = keyed[start];
            let mut end = start + 1;
            while end < keyed.len() && keyed[end].0 == c && keyed[end].1 == b {
                end += 1;
            }
            s.blocks[c as usize].push((start as u32, end as u32));
            start = end;
        }
        s
    }
}

/// Spreads per-particle quantities onto cell densities.
///
/// For each quantity `q` (slice over particles) the matching output cell
/// field receives `sum_n q_n w_nj / (kappa_j V_j)` (a density: per unit
/// fluid-accessible volume). Outputs are *added to*; zero them first.
/// With `q` = particle volume this is the particle volume fraction alpha_p
/// (eq. 4.6); with `q` = a force component, the force density f_j (eq. 4.9).
pub fn spread(
    geom: &CellGeometry,
    params: &KernelParams,
    parts: &ParticleView,
    quantities: &[&[Real]],
    outputs: &mut [&mut [Real]],
) -> Result<(), CouplingError> {
    spread_impl(geom, params, parts, quantities, outputs, None, None)
}

/// Per k-slab, the range `[lo, hi)` of the slab-local flat indices
/// (`i + nx j`) that a spread wrote (`lo >= hi`: none).
pub type SlabRanges = Vec<(u32, u32)>;

/// The empty range of a slab in [`SlabRanges`].
pub const NO_RANGE: (u32, u32) = (u32::MAX, 0);

/// As [`spread`], and `touched[k]` (one entry per k-slab, reset here) receives the
/// range of the cells of slab `k` that received a weight, so that a caller can
/// keep its fields zero elsewhere and visit only those ranges.
///
/// Where the spreading kernel and the sampling share their support
/// ([`shares_support`]), `cache` receives the particles' undisturbed sampling weights
/// from the same visit of each support, for a [`sample_cached`] of the same particles
/// at the same positions (a coupled step samples before the particles move); else it
/// is emptied.
pub fn spread_tracked(
    geom: &CellGeometry,
    params: &KernelParams,
    parts: &ParticleView,
    quantities: &[&[Real]],
    outputs: &mut [&mut [Real]],
    touched: &mut SlabRanges,
    cache: &mut SampleCache,
) -> Result<(), CouplingError> {
    touched.clear();
    touched.resize(geom.n[2], NO_RANGE);
    spread_impl(
        geom,
        params,
        parts,
        quantities,
        outputs,
        Some(touched),
        Some(cache),
    )
}

/// The undisturbed sampling weights of each particle, kept by a [`spread_tracked`]
/// that visited the same supports, for [`sample_cached`]: the weights are those
/// [`sampling_weights`] computes, bit for bit, without a second visit of the support.
/// Its buffers persist from step to step (no allocation once they have grown); they
/// hold 16 bytes per support cell and particle (~10 kB for a 14 mm rock on 7.5 mm
/// cells at gamma 1, ~0.5 kB for a 5 mm one).
#[derive(Clone, Debug, Default)]
pub struct SampleCache {
    /// Per colour pass, per block of the spread: the weights of its particles.
    blocks: [Vec<BlockSamples>; 8],
    /// Per particle: (colour, block, start, len) into `blocks`; `len == 0`: not kept
    /// (the particle's sampling needs its fallback).
    index: Vec<(u8, u32, u32, u32)>,
    /// Whether `index` describes the particles of the last spread.
    filled: bool,
    /// The kernel settings and a fingerprint of the particles (positions and
    /// diameters, bit for bit) of the spread that kept the weights.
    params: Option<KernelParams>,
    fingerprint: u64,
}

/// A fingerprint of the particles' positions and diameters (their bits, FNV-1a
/// folded): particles that moved, were replaced or reordered give another one.
fn fingerprint(parts: &ParticleView) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325 ^ parts.len() as u64;
    for s in [parts.x, parts.y, parts.z, parts.diameter] {
        for v in s {
            h = (h ^ v.to_bits()).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    h
}

#[derive(Clone, Debug, Default)]
struct BlockSamples {
    cells: Vec<usize>,
    w: Vec<Real>,
    /// (particle, start, len) of each kept particle, in the block's order.
    entries: Vec<(u32, u32, u32)>,
}

impl SampleCache {
    /// Forgets the kept weights (the particles moved or changed).
    pub fn invalidate(&mut self) {
        self.filled = false;
        self.params = None;
    }

    /// Whether the cache holds the weights of exactly these particles (same count,
    /// positions and diameters, bit for bit) under these kernel settings. The grid must
    /// be the spread's too: the cache does not know it (a coupled system has one).
    pub fn holds_for(&self, params: &KernelParams, parts: &ParticleView) -> bool {
        self.filled
            && self.index.len() == parts.len()
            && self.params.as_ref() == Some(params)
            && self.fingerprint == fingerprint(parts)
    }

    /// The kept (cells, weights) of particle `n`, if any.
    fn get(&self, n: usize) -> Option<(&[usize], &[Real])> {
        let (colour, block, start, len) = self.index[n];
        if len == 0 {
            return None;
        }
        let b = &self.blocks[colour as usize][block as usize];
        let r = start as usize..(start + len) as usize;
        Some((&b.cells[r.clone()], &b.w[r]))
    }
}

/// Adds the slab ranges of one particle's support cells (in (k, j, i) order, so each
/// slab's cells come together and in increasing order) to `out` as (k, lo, hi).
fn record_ranges(cells: &[usize], slab: usize, out: &mut Vec<(u32, u32, u32)>) {
    let Some(&first) = cells.first() else { return };
    let mut k = first / slab;
    let (mut start, mut lo, mut hi) = (k * slab, first - k * slab, first - k * slab + 1);
    for &c in &cells[1..] {
        if c >= start + slab || c < start {
            out.push((k as u32, lo as u32, hi as u32));
            k = c / slab;
            start = k * slab;
            lo = c - start;
            hi = lo + 1;
        } else {
            lo = lo.min(c - start);
            hi = hi.max(c - start + 1);
        }
    }
    out.push((k as u32, lo as u32, hi as u32));
}

/// Adds particle `n`'s `N` quantities times its density factors to the outputs, cell
/// by cell (each cell's sum takes the particles in the caller's order, as the generic
/// loop: the same bits; the quantities are read once and the output pointers held in
/// registers instead of re-read per cell).
///
/// # Safety
/// As the scatter in [`spread_impl`]: no other task writes these cells of the outputs
/// now, and every cell index of `w` is inside every output.
#[inline(always)]
unsafe fn scatter_fixed<const N: usize>(
    quantities: &[&[Real]],
    ptrs: &[SharedMut],
    n: usize,
    w: &Weights,
) {
    debug_assert_eq!(w.dens.len(), w.cells.len());
    let q: [Real; N] = std::array::from_fn(|m| quantities[m][n]);
    let p: [*mut Real; N] = std::array::from_fn(|m| ptrs[m].0);
    for (&c, &f) in w.cells.iter().zip(&w.dens) {
        for m in 0..N {
            *p[m].add(c) += q[m] * f;
        }
    }
}

fn spread_impl(
    geom: &CellGeometry,
    params: &KernelParams,
    parts: &ParticleView,
    quantities: &[&[Real]],
    outputs: &mut [&mut [Real]],
    mut touched: Option<&mut SlabRanges>,
    mut cache: Option<&mut SampleCache>,
) -> Result<(), CouplingError> {
    assert_eq!(
        quantities.len(),
        outputs.len(),
        "one output per spread quantity"
    );
    if let Some(c) = cache.as_deref_mut() {
        c.invalidate();
        c.index.clear();
    }
    let cache = cache.filter(|_| shares_support(params));
    let cells = geom.cells();
    for (q, o) in quantities.iter().zip(outputs.iter()) {
        assert_eq!(q.len(), parts.len());
        assert_eq!(o.len(), cells);
    }
    if parts.is_empty() {
        return Ok(());
    }
    let slab = geom.n[0] * geom.n[1];
    let track = touched.is_some();
    let schedule = Schedule::build(geom, params, parts);
    let ptrs: Vec<SharedMut> = outputs
        .iter_mut()
        .map(|o| SharedMut(o.as_mut_ptr()))
        .collect();
    let scatter = |n: usize, w: &Weights| {
        // SAFETY: within one colour pass, blocks write disjoint cells (blocks of one
        // colour are separated by at least two local reaches) and each block is
        // handled by one task; the fallback pass below is serial. Every cell index of
        // the weights is below `cells`, the length of every output.
        unsafe {
            match quantities.len() {
                1 => scatter_fixed::<1>(quantities, &ptrs, n, w),
                5 => scatter_fixed::<5>(quantities, &ptrs, n, w),
                _ => {
                    for (&c, &f) in w.cells.iter().zip(&w.dens) {
                        for (q, p) in quantities.iter().zip(&ptrs) {
                            *p.0.add(c) += q[n] * f;
                        }
                    }
                }
            }
        }
    };
    let mut fallbacks: Vec<u32> = Vec::new();
    let mut ranges: Vec<(u32, u32, u32)> = Vec::new();
    // One block's particles: spread each (and keep its sampling weights in `keep`).
    let block = |w: &mut Weights,
                 sw: &mut Weights,
                 (s, e): (u32, u32),
                 mut keep: Option<&mut BlockSamples>| {
        let mut missed = Vec::new();
        let mut rg = Vec::new();
        if let Some(b) = keep.as_deref_mut() {
            b.cells.clear();
            b.w.clear();
            b.entries.clear();
        }
        for &n in &schedule.order[s as usize..e as usize] {
            let (pos, d) = (parts.pos(n as usize), parts.diameter[n as usize]);
            let spread_ok = match keep.as_deref_mut() {
                Some(b) => {
                    let (spread_ok, sample_ok) =
                        local_spreading_and_sampling_weights(geom, params, pos, d, w, sw);
                    if sample_ok {
                        let at = u32::try_from(b.cells.len())
                            .expect("fewer than 2^32 kept weights per block");
                        b.entries.push((n, at, sw.cells.len() as u32));
                        b.cells.extend_from_slice(&sw.cells);
                        b.w.extend_from_slice(&sw.w);
                    }
                    spread_ok
                }
                None => local_spreading_weights(geom, params, pos, d, w),
            };
            if spread_ok {
                scatter(n as usize, w);
                if track {
                    record_ranges(&w.cells, slab, &mut rg);
                }
            } else {
                missed.push(n);
            }
        }
        (missed, rg)
    };
    let scratch = || (Weights::new(), Weights::new());
    let mut kept = cache;
    for colour in 0..8 {
        let blocks = &schedule.blocks[colour];
        if blocks.is_empty() {
            continue;
        }
        let done: Vec<(Vec<u32>, Vec<(u32, u32, u32)>)> = match kept.as_deref_mut() {
            Some(c) => {
                let bufs = &mut c.blocks[colour];
                if bufs.len() < blocks.len() {
                    bufs.resize_with(blocks.len(), Default::default);
                }
                blocks
                    .par_iter()
                    .zip(bufs[..blocks.len()].par_iter_mut())
                    .map_init(scratch, |(w, sw), (&se, b)| block(w, sw, se, Some(b)))
                    .collect()
            }
            None => blocks
                .par_iter()
                .map_init(scratch, |(w, sw), &se| block(w, sw, se, None))
                .collect(),
        };
        for (missed, rg) in done {
            fallbacks.extend(missed);
            ranges.extend(rg);
        }
    }
    if let Some(c) = kept.as_deref_mut() {
        c.index.resize(parts.len(), (0, 0, 0, 0));
        for (colour, bufs) in c.blocks.iter().enumerate() {
            for (b, buf) in bufs[..schedule.blocks[colour].len().min(bufs.len())]
                .iter()
                .enumerate()
            {
                for &(n, start, len) in &buf.entries {
                    c.index[n as usize] = (colour as u8, b as u32, start, len);
                }
            }
        }
        // valid only once the whole spread has succeeded (set at its end)
    }
    // Particles whose kernel found no fluid cell: nearest fluid cell, serially
    // and in particle order (deterministic).
    fallbacks.sort_unstable();
    let mut w = Weights::new();
    for n in fallbacks {
        spreading_weights(
            geom,
            params,
            parts.pos(n as usize),
            parts.diameter[n as usize],
            &mut w,
        )?;
        scatter(n as usize, &w);
        if track {
            record_ranges(&w.cells, slab, &mut ranges);
        }
    }
    if let Some(c) = kept {
        c.params = Some(*params);
        c.fingerprint = fingerprint(parts);
        c.filled = true;
    }
    if let Some(t) = touched.as_deref_mut() {
        for (k, lo, hi) in ranges {
            let r = &mut t[k as usize];
            *r = (r.0.min(lo), r.1.max(hi));
        }
    }
    Ok(())
}

/// Samples cell fields at particles with the sampling weights
/// (undisturbed flow, eq. 4.11-4.12): `out[f][n] = sum_j s_nj field_f[j]`.
pub fn sample(
    geom: &CellGeometry,
    params: &KernelParams,
    parts: &ParticleView,
    fields: &[&[Real]],
    outputs: &mut [&mut [Real]],
) -> Result<(), CouplingError> {
    sample_impl(geom, params, parts, fields, outputs, None)
}

/// As [`sample`], with the weights a [`spread_tracked`] of the same particles at the
/// same positions kept in `cache` where it holds them (the same bits as computing
/// them again); the others are computed here.
pub fn sample_cached(
    geom: &CellGeometry,
    params: &KernelParams,
    parts: &ParticleView,
    fields: &[&[Real]],
    outputs: &mut [&mut [Real]],
    cache: &SampleCache,
) -> Result<(), CouplingError> {
    // filled only under settings that share the support, and `holds_for` checks the settings
    let cache = Some(cache).filter(|c| c.holds_for(params, parts));
    sample_impl(geom, params, parts, fields, outputs, cache)
}

/// `row[f] = sum_j w_j field_f[c_j]` for `N` fields, each sum over the cells in their
/// order from zero (the generic loop's operations: the same bits), the accumulators
/// and the fields' pointers held in registers.
///
/// # Safety
/// Every cell index is inside every field.
#[inline(always)]
unsafe fn gather_fixed<const N: usize>(
    fields: &[&[Real]],
    cells: &[usize],
    w: &[Real],
    row: &mut [Real],
) {
    let f: [*const Real; N] = std::array::from_fn(|m| fields[m].as_ptr());
    let mut acc = [0.0; N];
    for (&c, &wj) in cells.iter().zip(w) {
        for m in 0..N {
            acc[m] += wj * *f[m].add(c);
        }
    }
    row.copy_from_slice(&acc);
}

fn sample_impl(
    geom: &CellGeometry,
    params: &KernelParams,
    parts: &ParticleView,
    fields: &[&[Real]],
    outputs: &mut [&mut [Real]],
    cache: Option<&SampleCache>,
) -> Result<(), CouplingError> {
    assert_eq!(fields.len(), outputs.len());
    for o in outputs.iter() {
        assert_eq!(o.len(), parts.len());
    }
    let nf = fields.len();
    for f in fields {
        assert_eq!(
            f.len(),
            geom.cells(),
            "one value per cell in every sampled field"
        );
    }
    if nf == 0 || parts.len() == 0 {
        return Ok(());
    }
    let mut rows = vec![0.0; parts.len() * nf];
    // Visit the particles in the order of the cells that hold their centres: neighbours
    // share most of their supports, so the second one finds the fields' lines in cache
    // (in index order a particle's 13 x ~70 row segments come from memory). Each
    // particle's sums are the same, in the same order: only the visiting order changes.
    let mut order: Vec<(usize, usize)> = (0..parts.len())
        .map(|n| {
            let p = parts.pos(n);
            (
                geom.index(
                    geom.locate(0, p[0]),
                    geom.locate(1, p[1]),
                    geom.locate(2, p[2]),
                ),
                n,
            )
        })
        .collect();
    order.sort_unstable();
    let out = SendRows(rows.as_mut_ptr());
    order.par_iter().with_min_len(8).try_for_each_init(
        Weights::new,
        |w, &(_, n)| -> Result<(), CouplingError> {
            let (cells, wts) = match cache.and_then(|c| c.get(n)) {
                Some(kept) => kept,
                None => {
                    sampling_weights(geom, params, parts.pos(n), parts.diameter[n], w)?;
                    (&w.cells[..], &w.w[..])
                }
            };
            // SAFETY: `order` holds every particle once, so row n is written by this task only.
            let row = unsafe { out.row(n, nf) };
            let ncells = geom.cells();
            assert!(cells.iter().all(|&c| c < ncells));
            // cell-outer: the fields' sums are independent chains over the same loads of
            // one support cell (each field still sums its cells in the support's order)
            // SAFETY: every cell is below `ncells`, the length of every field (asserted above
            // and by the caller's layout).
            unsafe {
                match nf {
                    13 => gather_fixed::<13>(fields, cells, wts, row),
                    14 => gather_fixed::<14>(fields, cells, wts, row),
                    16 => gather_fixed::<16>(fields, cells, wts, row),
                    17 => gather_fixed::<17>(fields, cells, wts, row),
                    _ => {
                        row.iter_mut().for_each(|r| *r = 0.0);
                        for (&c, &wj) in cells.iter().zip(wts) {
                            for (acc, field) in row.iter_mut().zip(fields) {
                                *acc += wj * *field.get_unchecked(c);
                            }
                        }
                    }
                }
            }
            Ok(())
        },
    )?;
    for (f, o) in outputs.iter_mut().enumerate() {
        for n in 0..parts.len() {
            o[n] = rows[n * nf + f];
        }
    }
    Ok(())
}

/// The rows of a particles x fields table, written by the tasks of a parallel loop.
#[derive(Clone, Copy)]
struct SendRows(*mut Real);
// SAFETY: the tasks write disjoint rows (each particle index once).
unsafe impl Send for SendRows {}
unsafe impl Sync for SendRows {}

impl SendRows {
    /// Row `n` of width `nf`.
    ///
    /// # Safety
    /// No other task holds row `n`; the table has more than `n` rows.
    #[allow(clippy::mut_from_ref)]
    unsafe fn row(&self, n: usize, nf: usize) -> &mut [Real] {
        std::slice::from_raw_parts_mut(self.0.add(n * nf), nf)
    }
}

/// Sum over cells of `density_j kappa_j V_j` (e.g. the particle volume on
/// the grid from alpha_p) [unit of the density times m^3].
pub fn integrate(geom: &CellGeometry, density: &[Real]) -> Real {
    let (nx, ny) = (geom.n[0], geom.n[1]);
    // fixed-order reduction: per k-slab partial sums, combined in order
    let slabs: Vec<Real> = (0..geom.n[2])
        .into_par_iter()
        .map(|k| {
            let mut s = 0.0;
            for j in 0..ny {
                for i in 0..nx {
                    let c = geom.index(i, j, k);
                    s += density[c] * geom.fluid_fraction[c] * geom.volume(i, j, k);
                }
            }
            s
        })
        .collect();
    slabs.iter().sum()
}

/// Checks a particle set against the grid before coupling: every particle
/// must fit in the domain and its kernel support must not be wider than the
/// domain along a non-periodic axis.
pub fn check_particles(
    geom: &CellGeometry,
    params: &KernelParams,
    parts: &ParticleView,
) -> Result<(), CouplingError> {
    for n in 0..parts.len() {
        let d = parts.diameter[n];
        for a in 0..3 {
            if a == 1 && geom.two_d {
                continue;
            }
            let l = geom.length(a);
            if d >= l {
                return Err(CouplingError::ParticleLargerThanDomain {
                    index: n,
                    diameter: d,
                    axis: a,
                    length: l,
                });
            }
            if params.kind.is_gaussian() && !geom.periodic[a] && 2.0 * params.support_radius(d) > l
            {
                return Err(CouplingError::SupportWiderThanDomain {
                    diameter: d,
                    gamma: params.gamma,
                    support: 2.0 * params.support_radius(d),
                    axis: a,
                    length: l,
                });
            }
        }
    }
    let _ = KernelKind::Centroid;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use ifprs_core::math::sphere_volume;
    use ifprs_core::rng::Rng;

    fn random_particles(
        n: usize,
        seed: u64,
        lo: Real,
        hi: Real,
    ) -> (Vec<Real>, Vec<Real>, Vec<Real>, Vec<Real>) {
        let mut r = Rng::new(seed);
        let x = (0..n).map(|_| r.uniform_in(lo, hi)).collect();
        let y = (0..n).map(|_| r.uniform_in(lo, hi)).collect();
        let z = (0..n).map(|_| r.uniform_in(lo, hi)).collect();
        let d = (0..n).map(|_| r.uniform_in(0.006, 0.014)).collect();
        (x, y, z, d)
    }

    #[test]
    fn sampling_with_the_spreads_kept_weights_gives_the_bits_of_fresh_weights() {
        // Solid cells, cut cells and particles whose supports leave the fluid: the kept
        // weights must reproduce `sample` exactly, for every kernel and field count
        // (the fixed-width and the generic gathers), and fall back where none are kept.
        for (periodic, two_d) in [
            ([false; 3], false),
            ([true, false, true], false),
            ([true, false, false], true),
        ] {
            kept_weights_match_fresh_ones(periodic, two_d);
        }
    }

    fn kept_weights_match_fresh_ones(periodic: [bool; 3], two_d: bool) {
        let ny = if two_d { 1 } else { 12 };
        let mut g =
            CellGeometry::uniform_box([0.0; 3], [0.1; 3], [14, ny, 13], periodic, two_d).unwrap();
        let mut rng = Rng::new(4);
        for c in 0..g.cells() {
            let u = rng.uniform();
            if u < 0.2 {
                g.fluid_fraction[c] = 0.0;
            } else if u < 0.35 {
                g.fluid_fraction[c] = rng.uniform_in(0.02, 1.0);
            }
        }
        let (x, y, z, d) = random_particles(200, 3, 0.0, 0.1);
        let parts = ParticleView {
            x: &x,
            y: &y,
            z: &z,
            diameter: &d,
        };
        let vol: Vec<Real> = d.iter().map(|&d| sphere_volume(d)).collect();
        let fields: Vec<Vec<Real>> = (0..17)
            .map(|_| (0..g.cells()).map(|_| rng.uniform_in(-1.0, 1.0)).collect())
            .collect();
        let mut cache = SampleCache::default();
        let mut touched = SlabRanges::new();
        for kind in KernelKind::ALL {
            for gamma in [0.3, 1.0] {
                let params = KernelParams::new(kind, gamma);
                let mut ap = vec![0.0; g.cells()];
                spread_tracked(
                    &g,
                    &params,
                    &parts,
                    &[&vol],
                    &mut [&mut ap],
                    &mut touched,
                    &mut cache,
                )
                .unwrap();
                assert_eq!(
                    cache.holds_for(&params, &parts),
                    kind.is_gaussian(),
                    "{kind:?}"
                );
                for nf in [13, 5, 17] {
                    let f: Vec<&[Real]> = fields[..nf].iter().map(|v| v.as_slice()).collect();
                    let mut fresh = vec![vec![0.0; parts.len()]; nf];
                    let mut kept = fresh.clone();
                    let mut o1: Vec<&mut [Real]> =
                        fresh.iter_mut().map(|v| v.as_mut_slice()).collect();
                    sample(&g, &params, &parts, &f, &mut o1).unwrap();
                    let mut o2: Vec<&mut [Real]> =
                        kept.iter_mut().map(|v| v.as_mut_slice()).collect();
                    sample_cached(&g, &params, &parts, &f, &mut o2, &cache).unwrap();
                    for (a, b) in fresh.iter().zip(&kept) {
                        for (p, q) in a.iter().zip(b) {
                            assert_eq!(
                                p.to_bits(),
                                q.to_bits(),
                                "{kind:?} gamma {gamma} nf {nf} {periodic:?} {two_d}"
                            );
                        }
                    }
                }
            }
        }
        // weights of other particles or of other settings are not used
        let params = KernelParams::new(KernelKind::GaussianExact, 1.0);
        assert!(cache.holds_for(&params, &parts));
        let fewer = ParticleView {
            x: &x[..199],
            y: &y[..199],
            z: &z[..199],
            diameter: &d[..199],
        };
        assert!(!cache.holds_for(&params, &fewer));
        assert!(!cache.holds_for(&KernelParams::new(KernelKind::GaussianExact, 1.1), &parts));
        let mut moved = x.clone();
        moved[17] += 1e-12;
        let moved = ParticleView {
            x: &moved,
            y: &y,
            z: &z,
            diameter: &d,
        };
        assert!(!cache.holds_for(&params, &moved));
    }

    #[test]
    fn spread_volume_is_conserved_to_round_off_near_walls_and_in_cut_cells() {
        let mut g =
            CellGeometry::uniform_box([0.0; 3], [0.1; 3], [12, 12, 12], [false; 3], false).unwrap();
        // a sloping cut region: cells below a plane get fractional fluid
        let mut rng = Rng::new(9);
        for c in 0..g.cells() {
            if rng.uniform() < 0.15 {
                g.fluid_fraction[c] = rng.uniform_in(0.05, 1.0);
            }
        }
        let (x, y, z, d) = random_particles(300, 1, 0.0, 0.1);
        let vol: Vec<Real> = d.iter().map(|&d| sphere_volume(d)).collect();
        let parts = ParticleView {
            x: &x,
            y: &y,
            z: &z,
            diameter: &d,
        };
        for kind in [
            KernelKind::Centroid,
            KernelKind::Trilinear,
            KernelKind::GaussianPolynomial,
            KernelKind::GaussianExact,
        ] {
            let params = KernelParams::new(kind, 1.0);
            let mut alpha_p = vec![0.0; g.cells()];
            spread(&g, &params, &parts, &[&vol], &mut [&mut alpha_p]).unwrap();
            let on_grid = integrate(&g, &alpha_p);
            let total: Real = vol.iter().sum();
            assert!(
                ((on_grid - total) / total).abs() < 1e-12,
                "{kind:?}: {on_grid} vs {total}"
            );
        }
    }

    #[test]
    fn spreading_is_bitwise_independent_of_thread_count() {
        let g =
            CellGeometry::uniform_box([0.0; 3], [0.3; 3], [30, 30, 30], [true, false, true], false)
                .unwrap();
        let (x, y, z, d) = random_particles(2000, 2, 0.0, 0.3);
        let f: Vec<Real> = x.iter().map(|&v| v.sin()).collect();
        let parts = ParticleView {
            x: &x,
            y: &y,
            z: &z,
            diameter: &d,
        };
        let params = KernelParams::new(KernelKind::GaussianPolynomial, 1.0);
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut out = vec![0.0; g.cells()];
                spread(&g, &params, &parts, &[&f], &mut [&mut out]).unwrap();
                out
            })
        };
        let a = run(1);
        let b = run(2);
        let c = run(3);
        assert!(a.iter().zip(&b).all(|(p, q)| p.to_bits() == q.to_bits()));
        assert!(a.iter().zip(&c).all(|(p, q)| p.to_bits() == q.to_bits()));
    }

    #[test]
    fn sampling_a_constant_field_returns_the_constant() {
        let g =
            CellGeometry::uniform_box([0.0; 3], [0.1; 3], [10, 10, 10], [false; 3], false).unwrap();
        let (x, y, z, d) = random_particles(100, 3, 0.0, 0.1);
        let parts = ParticleView {
            x: &x,
            y: &y,
            z: &z,
            diameter: &d,
        };
        let field = vec![2.5; g.cells()];
        let mut out = vec![0.0; 100];
        for kind in [
            KernelKind::Centroid,
            KernelKind::Trilinear,
            KernelKind::GaussianPolynomial,
        ] {
            sample(
                &g,
                &KernelParams::new(kind, 1.0),
                &parts,
                &[&field],
                &mut [&mut out],
            )
            .unwrap();
            assert!(out.iter().all(|&v| (v - 2.5).abs() < 1e-13));
        }
    }
}
