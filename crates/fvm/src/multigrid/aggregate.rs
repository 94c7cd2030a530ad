//! Building the coarse hierarchy: aggregates of the cells of 2 x 2 x 2 blocks,
//! split where the cells are not strongly connected.
//!
//! Owns [`build`]. Level `l + 1` groups the unknowns of level `l` block by block
//! (the blocks of level `l` paired along every axis that still has more than one
//! block), as geometric multigrid does, with two refinements that make the
//! coarse grids see what the fine grid sees:
//!
//! - **connectivity**: an aggregate is a connected set of the block's unknowns,
//!   connected through open faces. A block that a thin wall cuts (the pipe's 5 mm
//!   wall inside a 7.5 mm cell, the tank around the pipe above its mouth) gets
//!   one aggregate per side instead of one unknown that couples the two sides;
//! - **strength**: only strong faces join cells (`T_f >= theta min(max T_u, max T_v)`),
//!   so where the graded grid makes cells 4:1 (30 x 30 x 7.5 mm in the tank) the
//!   aggregates follow the strong direction (semi-coarsening where it is needed,
//!   as algebraic multigrid does).
//!
//! The coarse conductance between two aggregates is the sum of the fine ones
//! between them, each scaled by its fine centre distance over the aggregates'
//! centroid distance along that axis (`T_C = sum T_f d_f / D`): on a regular
//! block this is the rediscretised operator of the grid twice as coarse (the
//! previous code's rule), on a semi-coarsened aggregate it keeps the unscaled
//! sum along the axes that were not coarsened. Dirichlet conductances scale with
//! the distance to their face the same way.
//!
//! The hierarchy depends only on the strength conductances it is built from (the
//! geometry's, in the fluid solver), never on the current state, so a restored
//! run builds the same hierarchy. If a level does not coarsen (fewer than 15 %
//! fewer unknowns), it is rebuilt by connectivity alone, then by blocks alone.
//! It must not know about velocities or the Krylov iteration.

use super::coarse::{Coarse, Ell, Sums};
use super::simd::Float;
use ifprs_core::Real;

/// Strength threshold of a face relative to the largest of each of its cells.
pub(crate) const THETA: Real = 0.25;

/// The graph of one level while the hierarchy is built.
struct Graph {
    n: usize,
    block: Vec<[u32; 3]>,
    ext: [u32; 3],
    vol: Vec<Real>,
    cen: Vec<[Real; 3]>,
    /// Padded fine index of each unknown (level 0) or its own index.
    ids: Vec<u32>,
    eu: Vec<u32>,
    ev: Vec<u32>,
    ea: Vec<u8>,
    et: Vec<Real>,
    ed: Vec<Real>,
    /// Source of each edge's value for the next level (fine face id on level 0).
    esrc: Vec<u32>,
    du: Vec<u32>,
    da: Vec<u8>,
    dt: Vec<Real>,
    dh: Vec<Real>,
    dsrc: Vec<u32>,
}

/// The fine level as the builder sees it.
pub(crate) struct FineGraph<'a> {
    /// Padded layout (internal axes).
    pub lay: crate::grid::Layout,
    pub active: &'a [bool],
    /// Strength conductances, internal axis by axis (`[a * len + c]`, minus face of `c`).
    pub strength: &'a [Real],
    pub strength_dir: &'a [Real],
    pub periodic: [bool; 3],
    /// Cell centres, widths and centre distances per internal axis.
    pub centres: [&'a [Real]; 3],
    pub widths: [&'a [Real]; 3],
    pub dcs: [&'a [Real]; 3],
    /// Domain length per internal axis (for periodic distances).
    pub length: [Real; 3],
}

fn fine_graph(f: &FineGraph) -> Graph {
    let lay = f.lay;
    let len = lay.len();
    let m = lay.m;
    let mut id = vec![u32::MAX; len];
    let mut g = Graph {
        n: 0,
        block: Vec::new(),
        ext: [m[0] as u32, m[1] as u32, m[2] as u32],
        vol: Vec::new(),
        cen: Vec::new(),
        ids: Vec::new(),
        eu: Vec::new(),
        ev: Vec::new(),
        ea: Vec::new(),
        et: Vec::new(),
        ed: Vec::new(),
        esrc: Vec::new(),
        du: Vec::new(),
        da: Vec::new(),
        dt: Vec::new(),
        dh: Vec::new(),
        dsrc: Vec::new(),
    };
    for k in 0..m[2] {
        for j in 0..m[1] {
            for i in 0..m[0] {
                let c = lay.at(i, j, k);
                if f.active[c] {
                    id[c] = g.n as u32;
                    g.n += 1;
                    g.block.push([i as u32, j as u32, k as u32]);
                    g.vol.push(f.widths[0][i] * f.widths[1][j] * f.widths[2][k]);
                    g.cen.push([f.centres[0][i], f.centres[1][j], f.centres[2][k]]);
                    g.ids.push(c as u32);
                }
            }
        }
    }
    for u in 0..g.n {
        let c = g.ids[u] as usize;
        let q = g.block[u];
        for a in 0..3 {
            let t = f.strength[a * len + c];
            let qa = q[a] as usize;
            // minus face of c: between c and its lower neighbour (periodic wrap at 0)
            if t > 0.0 {
                let nb = if qa > 0 {
                    Some(c - lay.s[a])
                } else if f.periodic[a] && m[a] > 1 {
                    Some(c + (m[a] - 1) * lay.s[a])
                } else {
                    None
                };
                if let Some(nb) = nb {
                    if f.active[nb] {
                        g.eu.push(id[nb]);
                        g.ev.push(u as u32);
                        g.ea.push(a as u8);
                        g.et.push(t);
                        g.ed.push(f.dcs[a][qa]);
                        g.esrc.push((a * len + c) as u32);
                    }
                }
            }
            let td = f.strength_dir[a * len + c];
            if td > 0.0 {
                g.du.push(u as u32);
                g.da.push(a as u8);
                g.dt.push(td);
                g.dh.push(0.5 * f.widths[a][qa]);
                g.dsrc.push((a * len + c) as u32);
            }
        }
    }
    g
}

/// Union-find root with path halving.
fn root(parent: &mut [u32], mut u: u32) -> u32 {
    while parent[u as usize] != u {
        let p = parent[parent[u as usize] as usize];
        parent[u as usize] = p;
        u = p;
    }
    u
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Tier {
    /// Connected through strong faces within a block.
    Strong,
    /// Connected through any open face within a block.
    Connected,
    /// The whole block.
    Block,
}

/// Aggregate of each unknown of `g` and the number of aggregates.
fn aggregate(g: &Graph, tier: Tier) -> (Vec<u32>, usize) {
    let cext = coarse_ext(g.ext);
    let key = |u: usize| -> u64 {
        let b = g.block[u];
        let cb = [0, 1, 2].map(|a| if g.ext[a] > 1 { b[a] / 2 } else { b[a] } as u64);
        cb[0] + cext[0] as u64 * (cb[1] + cext[1] as u64 * cb[2])
    };
    let mut parent: Vec<u32> = (0..g.n as u32).collect();
    if tier != Tier::Block {
        let mut maxt = vec![0.0 as Real; g.n];
        for e in 0..g.eu.len() {
            let (u, v) = (g.eu[e] as usize, g.ev[e] as usize);
            maxt[u] = maxt[u].max(g.et[e]);
            maxt[v] = maxt[v].max(g.et[e]);
        }
        for e in 0..g.eu.len() {
            let (u, v) = (g.eu[e] as usize, g.ev[e] as usize);
            if key(u) != key(v) {
                continue;
            }
            if tier == Tier::Strong && g.et[e] < THETA * maxt[u].min(maxt[v]) {
                continue;
            }
            let (ru, rv) = (root(&mut parent, u as u32), root(&mut parent, v as u32));
            // union by smaller index: the root is the smallest member
            let (lo, hi) = if ru < rv { (ru, rv) } else { (rv, ru) };
            parent[hi as usize] = lo;
        }
    }
    let mut pairs: Vec<(u64, u32, u32)> = (0..g.n)
        .map(|u| {
            let r = if tier == Tier::Block { 0 } else { root(&mut parent, u as u32) };
            (key(u), r, u as u32)
        })
        .collect();
    pairs.sort_unstable();
    let mut agg = vec![0u32; g.n];
    let mut next = 0u32;
    let mut last: Option<(u64, u32)> = None;
    for &(k, r, u) in &pairs {
        if last != Some((k, r)) {
            if last.is_some() {
                next += 1;
            }
            last = Some((k, r));
        }
        agg[u as usize] = next;
    }
    let nc = if g.n == 0 { 0 } else { next as usize + 1 };
    (agg, nc)
}

fn coarse_ext(ext: [u32; 3]) -> [u32; 3] {
    ext.map(|e| if e > 1 { e.div_ceil(2) } else { e })
}

/// Distance along axis `a` between two coordinates (periodic when `period > 0`).
#[inline]
fn axis_distance(x: Real, y: Real, period: Real) -> Real {
    let d = (x - y).abs();
    if period > 0.0 {
        d.min(period - d)
    } else {
        d
    }
}

/// The coarse graph of `agg` and the level's static structure.
/// The coarse unknowns are numbered colour by colour: the third result maps the
/// aggregate numbers of `agg` to the level's unknowns.
fn coarsen<F: Float>(
    g: &Graph,
    agg: &[u32],
    nc: usize,
    length: [Real; 3],
    periodic: [bool; 3],
) -> (Graph, Coarse<F>, Vec<u32>) {
    let mut vol = vec![0.0; nc];
    let mut cen = vec![[0.0; 3]; nc];
    let mut block = vec![[0u32; 3]; nc];
    for u in 0..g.n {
        let i = agg[u] as usize;
        vol[i] += g.vol[u];
        for a in 0..3 {
            cen[i][a] += g.vol[u] * g.cen[u][a];
        }
        block[i] = [0, 1, 2].map(|a| if g.ext[a] > 1 { g.block[u][a] / 2 } else { g.block[u][a] });
    }
    // periodic axes: a block's centroid is computed without wrapping (blocks never straddle the seam)
    for i in 0..nc {
        for a in 0..3 {
            cen[i][a] /= vol[i];
        }
    }
    let period = [0, 1, 2].map(|a| if periodic[a] { length[a] } else { 0.0 });
    // edges between different aggregates: (I, J, lower edge) sorted
    let mut contrib: Vec<(u32, u32, u32)> = Vec::new();
    for e in 0..g.eu.len() {
        let (i, j) = (agg[g.eu[e] as usize], agg[g.ev[e] as usize]);
        if i != j {
            contrib.push((i.min(j), i.max(j), e as u32));
        }
    }
    contrib.sort_unstable();
    let mut cg = Graph {
        n: nc,
        block,
        ext: coarse_ext(g.ext),
        vol,
        cen,
        ids: (0..nc as u32).collect(),
        eu: Vec::new(),
        ev: Vec::new(),
        ea: Vec::new(),
        et: Vec::new(),
        ed: Vec::new(),
        esrc: Vec::new(),
        du: Vec::new(),
        da: Vec::new(),
        dt: Vec::new(),
        dh: Vec::new(),
        dsrc: Vec::new(),
    };
    let mut es = Sums { ptr: vec![0], src: Vec::new(), w: Vec::new() };
    let mut q = 0;
    while q < contrib.len() {
        let (i, j) = (contrib[q].0, contrib[q].1);
        let mut t_sum = 0.0;
        let mut best = (0.0 as Real, 0u8, 0.0 as Real);
        while q < contrib.len() && contrib[q].0 == i && contrib[q].1 == j {
            let e = contrib[q].2 as usize;
            let a = g.ea[e] as usize;
            let dist = axis_distance(cg.cen[i as usize][a], cg.cen[j as usize][a], period[a]).max(g.ed[e]);
            let w = g.ed[e] / dist;
            es.src.push(g.esrc[e]);
            es.w.push(w);
            let tw = g.et[e] * w;
            t_sum += tw;
            if tw > best.0 {
                best = (tw, a as u8, dist);
            }
            q += 1;
        }
        es.ptr.push(es.src.len() as u32);
        let e_new = cg.eu.len() as u32;
        cg.eu.push(i);
        cg.ev.push(j);
        cg.ea.push(best.1);
        cg.et.push(t_sum);
        cg.ed.push(best.2);
        cg.esrc.push(e_new);
    }
    // Dirichlet entries grouped by (aggregate, axis)
    let mut dcon: Vec<(u32, u8, u32)> = (0..g.du.len()).map(|d| (agg[g.du[d] as usize], g.da[d], d as u32)).collect();
    dcon.sort_unstable();
    let mut ds = Sums { ptr: vec![0], src: Vec::new(), w: Vec::new() };
    let mut dir_unknown = Vec::new();
    let mut q = 0;
    while q < dcon.len() {
        let (i, a) = (dcon[q].0, dcon[q].1);
        let mut t_sum = 0.0;
        let mut h_c = 0.0;
        let mut first = true;
        while q < dcon.len() && dcon[q].0 == i && dcon[q].1 == a {
            let d = dcon[q].2 as usize;
            let u = g.du[d] as usize;
            let hc = g.dh[d] + (cg.cen[i as usize][a as usize] - g.cen[u][a as usize]).abs();
            let w = g.dh[d] / hc;
            if first {
                h_c = hc;
                first = false;
            }
            ds.src.push(g.dsrc[d]);
            ds.w.push(w);
            t_sum += g.dt[d] * w;
            q += 1;
        }
        ds.ptr.push(ds.src.len() as u32);
        let d_new = cg.du.len() as u32;
        dir_unknown.push(i);
        cg.du.push(i);
        cg.da.push(a);
        cg.dt.push(t_sum);
        cg.dh.push(h_c);
        cg.dsrc.push(d_new);
    }
    // colour the coarse graph (greedy, in index order), then number the unknowns
    // colour by colour so that each colour of the smoother is a contiguous range
    let ne = cg.eu.len();
    let (row0, col0, _) = compressed_rows(nc, &cg.eu, &cg.ev);
    let mut colour = vec![u32::MAX; nc];
    let mut used: Vec<bool> = Vec::new();
    let mut ncol = 0u32;
    for i in 0..nc {
        used.iter_mut().for_each(|u| *u = false);
        for e in row0[i] as usize..row0[i + 1] as usize {
            let c = colour[col0[e] as usize];
            if c != u32::MAX {
                if used.len() <= c as usize {
                    used.resize(c as usize + 1, false);
                }
                used[c as usize] = true;
            }
        }
        let c = (0..).find(|&c: &u32| !used.get(c as usize).copied().unwrap_or(false)).unwrap();
        colour[i] = c;
        ncol = ncol.max(c + 1);
    }
    let mut colour_ptr = vec![0u32; ncol as usize + 1];
    for i in 0..nc {
        colour_ptr[colour[i] as usize + 1] += 1;
    }
    for c in 0..ncol as usize {
        colour_ptr[c + 1] += colour_ptr[c];
    }
    let mut newof = vec![0u32; nc];
    {
        let mut fill = colour_ptr.clone();
        for i in 0..nc {
            let c = colour[i] as usize;
            newof[i] = fill[c];
            fill[c] += 1;
        }
    }
    let relabel = |v: &mut Vec<u32>| v.iter_mut().for_each(|x| *x = newof[*x as usize]);
    let permute = |v: &[[Real; 3]]| -> Vec<[Real; 3]> {
        let mut out = vec![[0.0; 3]; v.len()];
        for i in 0..v.len() {
            out[newof[i] as usize] = v[i];
        }
        out
    };
    cg.cen = permute(&cg.cen);
    {
        let mut vol = vec![0.0; nc];
        let mut block = vec![[0u32; 3]; nc];
        for i in 0..nc {
            vol[newof[i] as usize] = cg.vol[i];
            block[newof[i] as usize] = cg.block[i];
        }
        cg.vol = vol;
        cg.block = block;
    }
    relabel(&mut cg.eu);
    relabel(&mut cg.ev);
    relabel(&mut cg.du);
    relabel(&mut dir_unknown);
    // children, by new index, in increasing order of the child
    let mut child_ptr = vec![0u32; nc + 1];
    for u in 0..g.n {
        child_ptr[newof[agg[u] as usize] as usize + 1] += 1;
    }
    for i in 0..nc {
        child_ptr[i + 1] += child_ptr[i];
    }
    let mut fill = child_ptr.clone();
    let mut child = vec![0u32; g.n];
    for u in 0..g.n {
        let i = newof[agg[u] as usize] as usize;
        child[fill[i] as usize] = g.ids[u];
        fill[i] += 1;
    }
    let (row, col, edge_pos) = compressed_rows(nc, &cg.eu, &cg.ev);
    let nnz = col.len();
    let nd = dir_unknown.len();
    let ell = Ell::build(&row, &col, &colour_ptr, &edge_pos);
    let level = Coarse {
        n: nc,
        row,
        col,
        val64: vec![0.0; nnz],
        diag64: vec![0.0; nc],
        diag: vec![F::ZERO; nc],
        inv_diag: vec![F::ZERO; nc],
        tdir: vec![0.0; nc],
        edge_sums: es,
        edge_pos,
        edge_val: vec![0.0; ne],
        dir_unknown,
        dir_sums: ds,
        dir_val: vec![0.0; nd],
        child_ptr,
        child,
        agg: Vec::new(),
        colour_ptr,
        phi: vec![F::ZERO; nc],
        rhs: vec![F::ZERO; nc],
        res: vec![F::ZERO; nc],
        ell,
    };
    (cg, level, newof)
}

/// Compressed rows of the symmetric graph with undirected edges `(eu[e], ev[e])`:
/// row pointers, columns, and each edge's two positions.
fn compressed_rows(n: usize, eu: &[u32], ev: &[u32]) -> (Vec<u32>, Vec<u32>, Vec<(u32, u32)>) {
    let ne = eu.len();
    let mut row = vec![0u32; n + 1];
    for e in 0..ne {
        row[eu[e] as usize + 1] += 1;
        row[ev[e] as usize + 1] += 1;
    }
    for i in 0..n {
        row[i + 1] += row[i];
    }
    let mut fill = row.clone();
    let mut col = vec![0u32; row[n] as usize];
    let mut pos = Vec::with_capacity(ne);
    for e in 0..ne {
        let (i, j) = (eu[e] as usize, ev[e] as usize);
        let (pi, pj) = (fill[i], fill[j]);
        col[pi as usize] = j as u32;
        col[pj as usize] = i as u32;
        fill[i] += 1;
        fill[j] += 1;
        pos.push((pi, pj));
    }
    (row, col, pos)
}

/// The coarse levels below the fine level `f` (at least one: its coarsest is
/// solved directly) and the aggregate of each padded fine cell (`u32::MAX` for
/// cells without an unknown). `max_coarse`: stop once a level has at most this
/// many unknowns.
pub(crate) fn build<F: Float>(f: &FineGraph, max_coarse: usize) -> (Vec<Coarse<F>>, Vec<u32>) {
    let mut g = fine_graph(f);
    let mut levels: Vec<Coarse<F>> = Vec::new();
    let mut fine_agg = vec![u32::MAX; f.lay.len()];
    loop {
        let first = levels.is_empty();
        if !first && g.n <= max_coarse {
            break;
        }
        let (agg, nc) = if first && g.n <= max_coarse {
            // a grid small enough for the direct solve: the coarse level is a copy
            ((0..g.n as u32).collect::<Vec<u32>>(), g.n)
        } else {
            let mut best = aggregate(&g, Tier::Strong);
            if best.1 as f64 > 0.85 * g.n as f64 {
                best = aggregate(&g, Tier::Connected);
            }
            if best.1 as f64 > 0.85 * g.n as f64 {
                best = aggregate(&g, Tier::Block);
            }
            best
        };
        if !first && nc >= g.n {
            break;
        }
        let (cg, level, newof) = coarsen::<F>(&g, &agg, nc, f.length, f.periodic);
        let agg: Vec<u32> = agg.iter().map(|&a| newof[a as usize]).collect();
        if first {
            for u in 0..g.n {
                fine_agg[g.ids[u] as usize] = agg[u];
            }
        } else {
            levels.last_mut().unwrap().agg = agg;
        }
        levels.push(level);
        g = cg;
        if levels.len() >= 24 {
            break;
        }
    }
    (levels, fine_agg)
}
