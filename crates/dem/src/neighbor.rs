//! Neighbour search: sort-based cell binning and a Verlet list of candidate
//! pairs and wall features, with contact history carried across rebuilds.
//!
//! # Algorithm
//! * Cells of edge `d_max + skin` (largest diameter plus the Verlet skin) over
//!   the bounding box of the centres. A dense grid is used when it has at most
//!   `max(8 N, 4096)` cells; otherwise cell coordinates are hashed into
//!   `2^k >= 2 N` buckets and candidates are filtered by their exact cell
//!   coordinates (so far-flung particles cannot blow up memory).
//! * Cell keys are computed in parallel; particles are ordered by key with a
//!   stable counting sort (histogram, prefix sum, scatter in index order), so
//!   the order inside a cell is the index order.
//! * Rows: for every particle `i` (parallel over fixed chunks of particles)
//!   the 27 neighbouring cells are scanned (in the dense grid the three cells
//!   along x are one contiguous run) and every `j > i` with
//!   `|x_i - x_j| < R_i + R_j + skin` is kept; each row is sorted by `j`. Pairs
//!   are stored grouped by `i` (row `i` holds its partners `j > i`), so every
//!   pair appears once and the layout does not depend on the thread count.
//! * The transposed index (for each `j`, the pairs where it is the second
//!   body, in increasing pair order) lets a particle gather, in a fixed order,
//!   the forces of pairs computed by another block (see
//!   [`crate::system`], "Parallelism and determinism").
//! * Wall candidates: analytic walls whose features are within `R + skin`, and
//!   each mesh triangle within `R + skin / 2` (see below), found through per-mesh cell lists
//!   ([`crate::mesh::TriMeshWall`]: one cell per query, triangles of the cell
//!   filtered by their bounding box, then the exact distance); the cell lists
//!   are built once per mesh and kept while `R_max + skin / 2` fits their margin.
//! * History transfer: a rebuilt pair inherits the history of the same pair
//!   in the old list (binary search in the old row), also across particle
//!   removal or insertion through an index map new -> old.
//!
//! The list is rebuilt when `2 max|x - x_build| + v_max dt >= skin`: no pair
//! outside the list can then come within the kick window of a contact. With
//! mesh walls the rule is `2 max|x - x_build| + 2 v_max dt >= skin`
//! ([`PairList::expired`]), so that a particle stays within `skin / 2 - v_max dt`
//! of where its mesh candidates were found, and the candidates need only the
//! triangles within `R + skin / 2` (a quarter of the area of `R + skin`
//! around a resting contact for the usual skins, at a few per cent more
//! rebuilds: the kick window `v_max dt` is small next to the skin).

use crate::contact::ContactHist;
use crate::mesh::TriGrid;
use crate::par::{chunk_range, n_chunks, SharedMut, PARTICLE_CHUNK};
use crate::walls::{Geom, Wall, WallDef};
use ifprs_core::{Real, Vec3};
use rayon::prelude::*;

/// Marker for "analytic wall, all features" in the wall-candidate list.
pub(crate) const WHOLE_WALL: u32 = u32::MAX;
/// Marker for "no old index" in index maps.
pub(crate) const NO_INDEX: u32 = u32::MAX;

/// Force and torque on the second body `j` of a pair whose `j` lies in
/// another pair-force block than `i` (gathered by `j` afterwards).
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct PairOut {
    /// Force on `j` [N].
    pub f: Vec3,
    /// Torque on `j` [N m].
    pub t: Vec3,
}

#[derive(Default)]
struct RowChunk {
    partners: Vec<u32>,
    row_len: Vec<u32>,
    walls: Vec<(u32, u32)>,
    wall_len: Vec<u32>,
    mesh_scratch: Vec<u32>,
}

/// Cell grid of the last build.
#[derive(Default)]
struct Grid {
    origin: Vec3,
    inv_cell: Real,
    dims: [i64; 3],
    dense: bool,
    mask: u64,
    coords: Vec<[i32; 3]>,
    key: Vec<u32>,
    start: Vec<u32>,
    order: Vec<u32>,
}

impl Grid {
    #[inline(always)]
    fn bucket(&self, c: [i64; 3]) -> usize {
        if self.dense {
            (c[0] + self.dims[0] * (c[1] + self.dims[1] * c[2])) as usize
        } else {
            let h = (c[0] as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
                ^ (c[1] as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
                ^ (c[2] as u64).wrapping_mul(0x1656_67B1_9E37_79F9);
            ((h ^ (h >> 29)) & self.mask) as usize
        }
    }

    fn build(&mut self, x: &[Real], y: &[Real], z: &[Real], cell: Real) {
        let n = x.len();
        let nc = n_chunks(n, PARTICLE_CHUNK);
        let (lo, hi) = (0..nc)
            .into_par_iter()
            .map(|c| {
                let mut lo = Vec3::repeat(Real::INFINITY);
                let mut hi = Vec3::repeat(Real::NEG_INFINITY);
                for i in chunk_range(c, PARTICLE_CHUNK, n) {
                    let p = Vec3::new(x[i], y[i], z[i]);
                    lo = lo.inf(&p);
                    hi = hi.sup(&p);
                }
                (lo, hi)
            })
            .reduce(
                || {
                    (
                        Vec3::repeat(Real::INFINITY),
                        Vec3::repeat(Real::NEG_INFINITY),
                    )
                },
                |a, b| (a.0.inf(&b.0), a.1.sup(&b.1)),
            );
        let lo = if n == 0 { Vec3::zeros() } else { lo };
        let hi = if n == 0 { Vec3::zeros() } else { hi };
        self.origin = lo;
        self.inv_cell = 1.0 / cell;
        let mut total: Real = 1.0;
        for k in 0..3 {
            let d = (((hi[k] - lo[k]) * self.inv_cell).floor() + 1.0).clamp(1.0, 1e9);
            self.dims[k] = d as i64;
            total *= d;
        }
        let limit = (8 * n).max(4096) as Real;
        self.dense = total <= limit;
        let nbuckets = if self.dense {
            total as usize
        } else {
            let b = (2 * n).max(1024).next_power_of_two();
            self.mask = (b - 1) as u64;
            b
        };
        self.coords.resize(n, [0; 3]);
        self.key.resize(n, 0);
        {
            let mut coords_v = std::mem::take(&mut self.coords);
            let mut key_v = std::mem::take(&mut self.key);
            let coords = SharedMut::new(&mut coords_v);
            let key = SharedMut::new(&mut key_v);
            let g = &*self;
            (0..nc).into_par_iter().for_each(|c| {
                for i in chunk_range(c, PARTICLE_CHUNK, n) {
                    let p = Vec3::new(x[i], y[i], z[i]);
                    let mut cc = [0i64; 3];
                    for k in 0..3 {
                        let v = ((p[k] - g.origin[k]) * g.inv_cell).floor();
                        cc[k] = if g.dense {
                            (v as i64).clamp(0, g.dims[k] - 1)
                        } else {
                            v.clamp(-1e9, 1e9) as i64
                        };
                    }
                    // SAFETY: index i belongs to chunk c only.
                    unsafe {
                        coords.write(i, [cc[0] as i32, cc[1] as i32, cc[2] as i32]);
                        key.write(i, g.bucket(cc) as u32);
                    }
                }
            });
            self.coords = coords_v;
            self.key = key_v;
        }
        // Stable counting sort of the particles by bucket.
        self.start.clear();
        self.start.resize(nbuckets + 1, 0);
        for &k in &self.key {
            self.start[k as usize + 1] += 1;
        }
        for b in 0..nbuckets {
            self.start[b + 1] += self.start[b];
        }
        self.order.resize(n, 0);
        let mut fill: Vec<u32> = self.start[..nbuckets].to_vec();
        for (i, &k) in self.key.iter().enumerate() {
            let f = &mut fill[k as usize];
            self.order[*f as usize] = i as u32;
            *f += 1;
        }
    }

    /// Calls `f(j)` for every particle in the 27 cells around particle `i`'s cell.
    #[inline(always)]
    fn for_neighbours(&self, i: usize, mut f: impl FnMut(usize)) {
        let c = self.coords[i];
        let c = [c[0] as i64, c[1] as i64, c[2] as i64];
        if self.dense {
            let x0 = (c[0] - 1).max(0);
            let x1 = (c[0] + 1).min(self.dims[0] - 1);
            for dz in -1..=1 {
                let cz = c[2] + dz;
                if cz < 0 || cz >= self.dims[2] {
                    continue;
                }
                for dy in -1..=1 {
                    let cy = c[1] + dy;
                    if cy < 0 || cy >= self.dims[1] {
                        continue;
                    }
                    let b0 = self.bucket([x0, cy, cz]);
                    let b1 = self.bucket([x1, cy, cz]);
                    for &j in &self.order[self.start[b0] as usize..self.start[b1 + 1] as usize] {
                        f(j as usize);
                    }
                }
            }
        } else {
            for dz in -1..=1 {
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let cc = [c[0] + dx, c[1] + dy, c[2] + dz];
                        let want = [cc[0] as i32, cc[1] as i32, cc[2] as i32];
                        let b = self.bucket(cc);
                        for &j in &self.order[self.start[b] as usize..self.start[b + 1] as usize] {
                            if self.coords[j as usize] == want {
                                f(j as usize);
                            }
                        }
                    }
                }
            }
        }
    }
}

/// Read-only particle geometry needed by a build.
pub(crate) struct BuildInput<'a> {
    pub x: &'a [Real],
    pub y: &'a [Real],
    pub z: &'a [Real],
    pub diameter: &'a [Real],
    pub walls: &'a [WallDef],
    pub geoms: &'a [Geom],
    pub skin: Real,
}

/// The Verlet list: candidate pairs with their contact history, and wall candidates.
#[derive(Default)]
pub(crate) struct PairList {
    /// First body of each pair (rows in increasing `i`).
    pub pi: Vec<u32>,
    /// Second body (`j > i`), increasing within a row.
    pub pj: Vec<u32>,
    /// Row offsets, `n + 1` entries.
    pub row_start: Vec<u32>,
    /// Contact history per pair.
    pub hist: Vec<ContactHist>,
    /// Transposed index: pairs where particle `k` is `j` are `t_list[t_start[k]..t_start[k+1]]`.
    pub t_start: Vec<u32>,
    pub t_list: Vec<u32>,
    /// Second-body results of pairs crossing pair-force blocks.
    pub out: Vec<PairOut>,
    /// 1 when `out` holds this pair's result of the last evaluation.
    pub active: Vec<u8>,
    /// Wall candidates per particle: `(wall, triangle or WHOLE_WALL)`.
    pub wc_start: Vec<u32>,
    pub wc: Vec<(u32, u32)>,
    /// Positions at the last build.
    pub x0: [Vec<Real>; 3],
    /// Skin used by the last build [m].
    pub skin: Real,
    /// Weight of the kick window in the rebuild rule (2 with mesh walls, else 1).
    window_weight: Real,
    /// Number of builds so far.
    pub builds: u64,
    old_pj: Vec<u32>,
    old_row_start: Vec<u32>,
    old_hist: Vec<ContactHist>,
    grid: Grid,
    chunks: Vec<RowChunk>,
    /// Cell lists of each mesh wall (empty for analytic walls).
    mesh_grids: Vec<TriGrid>,
}

impl PairList {
    /// Rebuilds the list. `map[new] = old index` (or `NO_INDEX`) transfers the
    /// history when particles were removed or inserted; `None` means the
    /// particles are the same as in the previous build.
    pub(crate) fn build(&mut self, inp: &BuildInput<'_>, map: Option<&[u32]>) {
        let n = inp.x.len();
        let d_max = inp.diameter.iter().fold(0.0, |a: Real, &b| a.max(b));
        let cell = (d_max + inp.skin).max(1e-300);
        self.skin = inp.skin;
        self.builds += 1;
        self.grid.build(inp.x, inp.y, inp.z, cell);
        // Mesh cell lists for the largest reach of this build (kept while it fits).
        let has_mesh = inp.walls.iter().any(|w| w.wall.is_mesh());
        self.window_weight = if has_mesh { 2.0 } else { 1.0 };
        let mesh_skin = 0.5 * inp.skin;
        let reach_max = 0.5 * d_max + mesh_skin;
        self.mesh_grids
            .resize_with(inp.walls.len(), TriGrid::default);
        for (g, def) in self.mesh_grids.iter_mut().zip(inp.walls) {
            if let Wall::Mesh(m) = &def.wall {
                if !(reach_max <= g.margin) || !g.fits(m) {
                    // A little headroom against rounding and small size changes.
                    *g = m.grid(reach_max * (1.0 + 1e-6) + 1e-12);
                }
            }
        }
        let mesh_grids = &self.mesh_grids;

        // Rows, per fixed chunk of particles.
        let nc = n_chunks(n, PARTICLE_CHUNK);
        self.chunks.resize_with(nc, RowChunk::default);
        let grid = &self.grid;
        self.chunks.par_iter_mut().enumerate().for_each(|(c, ch)| {
            ch.partners.clear();
            ch.row_len.clear();
            ch.walls.clear();
            ch.wall_len.clear();
            for i in chunk_range(c, PARTICLE_CHUNK, n) {
                let pi = Vec3::new(inp.x[i], inp.y[i], inp.z[i]);
                let ri = 0.5 * inp.diameter[i];
                let start = ch.partners.len();
                grid.for_neighbours(i, |j| {
                    if j > i {
                        let cut = ri + 0.5 * inp.diameter[j] + inp.skin;
                        let dx = inp.x[j] - pi.x;
                        let dy = inp.y[j] - pi.y;
                        let dz = inp.z[j] - pi.z;
                        if dx * dx + dy * dy + dz * dz < cut * cut {
                            ch.partners.push(j as u32);
                        }
                    }
                });
                ch.partners[start..].sort_unstable();
                ch.row_len.push((ch.partners.len() - start) as u32);
                let wstart = ch.walls.len();
                for (w, (def, geom)) in inp.walls.iter().zip(inp.geoms).enumerate() {
                    match &def.wall {
                        Wall::Mesh(m) => {
                            ch.mesh_scratch.clear();
                            m.candidates_in(
                                &mesh_grids[w],
                                pi,
                                ri + mesh_skin,
                                &mut ch.mesh_scratch,
                            );
                            ch.walls
                                .extend(ch.mesh_scratch.iter().map(|&t| (w as u32, t)));
                        }
                        _ => {
                            let mut any = false;
                            geom.hits(pi, ri + inp.skin, |_| any = true);
                            if any {
                                ch.walls.push((w as u32, WHOLE_WALL));
                            }
                        }
                    }
                }
                ch.wall_len.push((ch.walls.len() - wstart) as u32);
            }
        });

        // Flatten rows, transfer history.
        std::mem::swap(&mut self.pj, &mut self.old_pj);
        std::mem::swap(&mut self.row_start, &mut self.old_row_start);
        std::mem::swap(&mut self.hist, &mut self.old_hist);
        let mut chunk_off = Vec::with_capacity(nc + 1);
        chunk_off.push(0usize);
        for ch in &self.chunks {
            chunk_off.push(chunk_off.last().copied().unwrap_or(0) + ch.partners.len());
        }
        let np = *chunk_off.last().unwrap_or(&0);
        self.pi.resize(np, 0);
        self.pj.resize(np, 0);
        self.hist.resize(np, ContactHist::INACTIVE);
        self.row_start.resize(n + 1, 0);
        self.out.resize(np, PairOut::default());
        self.active.clear();
        self.active.resize(np, 0);
        {
            let pi = SharedMut::new(&mut self.pi);
            let pj = SharedMut::new(&mut self.pj);
            let hist = SharedMut::new(&mut self.hist);
            let rs = SharedMut::new(&mut self.row_start);
            let (old_pj, old_rs, old_hist) = (&self.old_pj, &self.old_row_start, &self.old_hist);
            let old_n = old_rs.len().saturating_sub(1);
            let chunks = &self.chunks;
            let off = &chunk_off;
            (0..nc).into_par_iter().for_each(|c| {
                let ch = &chunks[c];
                let mut p = off[c];
                let mut k = 0usize;
                for (r, i) in chunk_range(c, PARTICLE_CHUNK, n).enumerate() {
                    // SAFETY: row_start[i] and pairs p.. of this chunk are written by this task only.
                    unsafe { rs.write(i, p as u32) };
                    let oi = match map {
                        None => i as u32,
                        Some(m) => m[i],
                    };
                    for _ in 0..ch.row_len[r] {
                        let j = ch.partners[k];
                        k += 1;
                        let oj = match map {
                            None => j,
                            Some(m) => m[j as usize],
                        };
                        let mut h = ContactHist::INACTIVE;
                        if oi != NO_INDEX && oj != NO_INDEX {
                            let (a, b) = (oi.min(oj) as usize, oi.max(oj));
                            if a < old_n {
                                let row = &old_pj[old_rs[a] as usize..old_rs[a + 1] as usize];
                                if let Ok(q) = row.binary_search(&b) {
                                    h = old_hist[old_rs[a] as usize + q];
                                }
                            }
                        }
                        unsafe {
                            pi.write(p, i as u32);
                            pj.write(p, j);
                            hist.write(p, h);
                        }
                        p += 1;
                    }
                }
            });
        }
        if let Some(last) = self.row_start.last_mut() {
            *last = np as u32;
        }

        // Transposed index (counting sort by j, stable in pair order).
        self.t_start.clear();
        self.t_start.resize(n + 1, 0);
        for &j in &self.pj {
            self.t_start[j as usize + 1] += 1;
        }
        for k in 0..n {
            self.t_start[k + 1] += self.t_start[k];
        }
        self.t_list.resize(np, 0);
        let mut fill: Vec<u32> = self.t_start[..n].to_vec();
        for (p, &j) in self.pj.iter().enumerate() {
            let f = &mut fill[j as usize];
            self.t_list[*f as usize] = p as u32;
            *f += 1;
        }

        // Wall candidates.
        self.wc_start.clear();
        self.wc_start.reserve(n + 1);
        self.wc.clear();
        self.wc_start.push(0);
        for ch in &self.chunks {
            let mut k = 0usize;
            for &len in &ch.wall_len {
                self.wc.extend_from_slice(&ch.walls[k..k + len as usize]);
                k += len as usize;
                self.wc_start.push(self.wc.len() as u32);
            }
        }

        for (dst, src) in self.x0.iter_mut().zip([inp.x, inp.y, inp.z]) {
            dst.clear();
            dst.extend_from_slice(src);
        }
    }

    /// True when the list must be rebuilt before contacts are evaluated with
    /// kick window `window` [m], the largest displacement since the last
    /// build being `disp` [m] (see the module docs).
    #[inline]
    pub(crate) fn expired(&self, disp: Real, window: Real) -> bool {
        2.0 * disp + self.window_weight * window >= self.skin
    }

    /// Number of candidate pairs.
    pub(crate) fn len(&self) -> usize {
        self.pi.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ifprs_core::rng::Rng;

    fn random_cloud(
        n: usize,
        seed: u64,
        spread: Real,
    ) -> (Vec<Real>, Vec<Real>, Vec<Real>, Vec<Real>) {
        let mut r = Rng::new(seed);
        let mut x = Vec::new();
        let mut y = Vec::new();
        let mut z = Vec::new();
        let mut d = Vec::new();
        for _ in 0..n {
            x.push(r.uniform_in(0.0, spread));
            y.push(r.uniform_in(0.0, spread));
            z.push(r.uniform_in(0.0, 0.3 * spread));
            d.push(r.uniform_in(0.02, 0.08));
        }
        (x, y, z, d)
    }

    /// The build input of a wall-free cloud.
    fn cloud_input<'a>(
        x: &'a [Real],
        y: &'a [Real],
        z: &'a [Real],
        diameter: &'a [Real],
        skin: Real,
    ) -> BuildInput<'a> {
        BuildInput {
            x,
            y,
            z,
            diameter,
            walls: &[],
            geoms: &[],
            skin,
        }
    }

    fn brute(x: &[Real], y: &[Real], z: &[Real], d: &[Real], skin: Real) -> Vec<(u32, u32)> {
        let mut v = Vec::new();
        for i in 0..x.len() {
            for j in i + 1..x.len() {
                let c = 0.5 * (d[i] + d[j]) + skin;
                let r2 = (x[i] - x[j]).powi(2) + (y[i] - y[j]).powi(2) + (z[i] - z[j]).powi(2);
                if r2 < c * c {
                    v.push((i as u32, j as u32));
                }
            }
        }
        v
    }

    #[test]
    fn cell_list_finds_exactly_the_brute_force_pairs_without_duplicates() {
        for (n, spread, seed) in [(1500, 1.0, 1), (700, 0.4, 2), (50, 3.0, 3)] {
            let (x, y, z, d) = random_cloud(n, seed, spread);
            let mut l = PairList::default();
            let inp = cloud_input(&x, &y, &z, &d, 0.01);
            l.build(&inp, None);
            let got: Vec<(u32, u32)> = l.pi.iter().copied().zip(l.pj.iter().copied()).collect();
            assert_eq!(got, brute(&x, &y, &z, &d, 0.01), "n {n}");
        }
    }

    #[test]
    fn hashed_grid_for_far_flung_particles_gives_the_same_pairs() {
        let (mut x, y, z, d) = random_cloud(600, 9, 0.5);
        x[17] = 1.0e7; // one escapee makes the dense grid far too large
        let mut l = PairList::default();
        let inp = cloud_input(&x, &y, &z, &d, 0.0);
        l.build(&inp, None);
        assert!(!l.grid.dense);
        let got: Vec<(u32, u32)> = l.pi.iter().copied().zip(l.pj.iter().copied()).collect();
        assert_eq!(got, brute(&x, &y, &z, &d, 0.0));
    }

    #[test]
    fn transposed_index_lists_each_pair_once_in_pair_order() {
        let (x, y, z, d) = random_cloud(800, 4, 0.6);
        let mut l = PairList::default();
        l.build(&cloud_input(&x, &y, &z, &d, 0.0), None);
        let mut seen = vec![0u32; l.len()];
        for k in 0..x.len() {
            let t = &l.t_list[l.t_start[k] as usize..l.t_start[k + 1] as usize];
            assert!(t.windows(2).all(|w| w[0] < w[1]));
            for &p in t {
                assert_eq!(l.pj[p as usize] as usize, k);
                seen[p as usize] += 1;
            }
            // Own row comes after the transposed pairs in pair order.
            if let (Some(&last), true) = (t.last(), l.row_start[k] < l.row_start[k + 1]) {
                assert!(last < l.row_start[k]);
            }
        }
        assert!(seen.iter().all(|&s| s == 1));
    }

    #[test]
    fn history_survives_a_rebuild_with_an_index_map() {
        let (x, y, z, d) = random_cloud(300, 5, 0.3);
        let mut l = PairList::default();
        l.build(&cloud_input(&x, &y, &z, &d, 0.0), None);
        for (p, h) in l.hist.iter_mut().enumerate() {
            h.damp = p as Real;
        }
        let before: Vec<(u32, u32, Real)> = (0..l.len())
            .map(|p| (l.pi[p], l.pj[p], l.hist[p].damp))
            .collect();
        // Remove particle 0: new index k is old index k + 1.
        let map: Vec<u32> = (1..x.len() as u32).collect();
        let (x2, y2, z2, d2) = (&x[1..], &y[1..], &z[1..], &d[1..]);
        l.build(&cloud_input(x2, y2, z2, d2, 0.0), Some(&map));
        for p in 0..l.len() {
            let (i, j) = (l.pi[p] + 1, l.pj[p] + 1);
            let old = before.iter().find(|b| b.0 == i && b.1 == j).unwrap();
            assert_eq!(l.hist[p].damp, old.2);
        }
    }
}
