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
    local_reach, local_spreading_weights, sampling_weights, spreading_weights, KernelKind,
    KernelParams, Weights,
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
    spread_impl(geom, params, parts, quantities, outputs, None)
}

/// Per k-slab, the range `[lo, hi)` of the slab-local flat indices
/// (`i + nx j`) that a spread wrote (`lo >= hi`: none).
pub type SlabRanges = Vec<(u32, u32)>;

/// The empty range of a slab in [`SlabRanges`].
pub const NO_RANGE: (u32, u32) = (u32::MAX, 0);

/// As [`spread`], and `touched[k]` (one entry per k-slab, reset here) receives the
/// range of the cells of slab `k` that received a weight, so that a caller can
/// keep its fields zero elsewhere and visit only those ranges.
pub fn spread_tracked(
    geom: &CellGeometry,
    params: &KernelParams,
    parts: &ParticleView,
    quantities: &[&[Real]],
    outputs: &mut [&mut [Real]],
    touched: &mut SlabRanges,
) -> Result<(), CouplingError> {
    touched.clear();
    touched.resize(geom.n[2], NO_RANGE);
    spread_impl(geom, params, parts, quantities, outputs, Some(touched))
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

fn spread_impl(
    geom: &CellGeometry,
    params: &KernelParams,
    parts: &ParticleView,
    quantities: &[&[Real]],
    outputs: &mut [&mut [Real]],
    mut touched: Option<&mut SlabRanges>,
) -> Result<(), CouplingError> {
    assert_eq!(
        quantities.len(),
        outputs.len(),
        "one output per spread quantity"
    );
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
        debug_assert_eq!(w.dens.len(), w.cells.len());
        for (&c, &f) in w.cells.iter().zip(&w.dens) {
            for (q, p) in quantities.iter().zip(&ptrs) {
                // SAFETY: within one colour pass, blocks write disjoint cells
                // (blocks of one colour are separated by at least two local
                // reaches) and each block is handled by one task; the fallback
                // pass below is serial.
                unsafe { *p.0.add(c) += q[n] * f };
            }
        }
    };
    let mut fallbacks: Vec<u32> = Vec::new();
    let mut ranges: Vec<(u32, u32, u32)> = Vec::new();
    for colour in 0..8 {
        let blocks = &schedule.blocks[colour];
        if blocks.is_empty() {
            continue;
        }
        let done: Vec<(Vec<u32>, Vec<(u32, u32, u32)>)> = blocks
            .par_iter()
            .map_init(Weights::new, |w, &(s, e)| {
                let mut missed = Vec::new();
                let mut rg = Vec::new();
                for &n in &schedule.order[s as usize..e as usize] {
                    if local_spreading_weights(
                        geom,
                        params,
                        parts.pos(n as usize),
                        parts.diameter[n as usize],
                        w,
                    ) {
                        scatter(n as usize, w);
                        if track {
                            record_ranges(&w.cells, slab, &mut rg);
                        }
                    } else {
                        missed.push(n);
                    }
                }
                (missed, rg)
            })
            .collect();
        for (missed, rg) in done {
            fallbacks.extend(missed);
            ranges.extend(rg);
        }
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
            sampling_weights(geom, params, parts.pos(n), parts.diameter[n], w)?;
            // SAFETY: `order` holds every particle once, so row n is written by this task only.
            let row = unsafe { out.row(n, nf) };
            // cell-outer: the fields' sums are independent chains over the same loads of
            // one support cell (each field still sums its cells in the support's order)
            row.iter_mut().for_each(|r| *r = 0.0);
            let cells = geom.cells();
            for (&c, &wj) in w.cells.iter().zip(&w.w) {
                assert!(c < cells);
                for (acc, field) in row.iter_mut().zip(fields) {
                    // SAFETY: c < cells = the length of every field (asserted by the caller's layout)
                    *acc += wj * unsafe { *field.get_unchecked(c) };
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
