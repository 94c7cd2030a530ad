#!/usr/bin/env python3
"""Write the closed pipe of the ifprs-vs-LIGGGHTS "pipe" scene as a binary STL.

Geometry (vertices in metres): a circular pipe of inner radius 0.060 m
(120 mm inner diameter) and length 2.88 m, axis along +z from z = 0 to
z = 2.88, closed at both ends.  The tilt of the scene (60 degrees from
horizontal) is applied by rotating gravity, not the mesh.

Decomposition, 20,880 triangles in all:

* mantle: 72 segments around (5 degrees each) x 144 segments along
  (20 mm each); every quad is split into 2 triangles:
  2 * 72 * 144 = 20,736 triangles;
* two end caps, each a fan of 72 triangles from the axis point to the
  72 rim vertices: 2 * 72 = 144 triangles.

20,736 + 144 = 20,880.  In general 2 * n_around * (n_along + 1).

The rim vertices lie on the 60 mm circle, so the flat facets are inscribed:
the facet mid-lines sit at 60 * cos(2.5 deg) = 59.943 mm from the axis (a
0.057 mm sagitta).  Caps and mantle share their rim vertices exactly, so the
surface is closed and watertight.  Facet normals point out of the enclosed
(fluid) volume, i.e. away from the particles, and every triangle is wound
counter-clockwise seen from outside, as STL expects.

Usage: python3 make_pipe_stl.py [OUT.stl] [--check]
Only numpy is needed.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

RADIUS = 0.060  # m, inner radius
LENGTH = 2.88  # m
N_AROUND = 72
N_ALONG = 144
N_TRIANGLES = 2 * N_AROUND * (N_ALONG + 1)
assert N_TRIANGLES == 20_880


def pipe_triangles(
    radius: float = RADIUS,
    length: float = LENGTH,
    n_around: int = N_AROUND,
    n_along: int = N_ALONG,
) -> np.ndarray:
    """Return an (n, 3, 3) float64 array of triangle vertices."""
    theta = 2.0 * np.pi * np.arange(n_around) / n_around
    cx, cy = radius * np.cos(theta), radius * np.sin(theta)
    z = length * np.arange(n_along + 1) / n_along

    def ring_point(i, k):
        return np.stack([cx[i % n_around], cy[i % n_around], z[k]], axis=-1)

    i = np.arange(n_around)
    k = np.arange(n_along)
    ii, kk = np.meshgrid(i, k, indexing="ij")
    ii, kk = ii.ravel(), kk.ravel()
    a = ring_point(ii, kk)  # (theta_i, z_k)
    b = ring_point(ii + 1, kk)  # (theta_i+1, z_k)
    c = ring_point(ii + 1, kk + 1)  # (theta_i+1, z_k+1)
    d = ring_point(ii, kk + 1)  # (theta_i, z_k+1)
    # (b - a) runs along +theta, (c - a) along +theta and +z, so
    # (b - a) x (c - a) points radially outward: a-b-c and a-c-d are
    # counter-clockwise seen from outside.
    mantle = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])

    zero = np.zeros(n_around)
    rim0 = np.stack([cx, cy, zero], -1)
    rim0n = np.roll(rim0, -1, axis=0)
    rim1 = np.stack([cx, cy, zero + length], -1)
    rim1n = np.roll(rim1, -1, axis=0)
    centre0 = np.tile([0.0, 0.0, 0.0], (n_around, 1))
    centre1 = np.tile([0.0, 0.0, length], (n_around, 1))
    cap0 = np.stack([centre0, rim0n, rim0], 1)  # normal -z
    cap1 = np.stack([centre1, rim1, rim1n], 1)  # normal +z
    tris = np.concatenate([mantle, cap0, cap1])
    assert tris.shape == (2 * n_around * (n_along + 1), 3, 3)
    return tris


def normals(tris: np.ndarray) -> np.ndarray:
    n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def write_binary_stl(path: str, tris: np.ndarray, header: bytes) -> None:
    rec = np.zeros(
        len(tris),
        dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")],
    )
    rec["n"] = normals(tris)
    rec["v"] = tris
    with open(path, "wb") as f:
        f.write(header[:80].ljust(80, b" "))
        f.write(np.uint32(len(tris)).tobytes())
        f.write(rec.tobytes())


def check(tris: np.ndarray) -> None:
    """Closed and outward-oriented: every edge used twice in opposite
    directions, and the divergence-theorem volume equals the polygonal
    prism's volume."""
    n = normals(tris)
    centroid = tris.mean(axis=1)
    radial = centroid.copy()
    radial[:, 2] = 0.0
    on_mantle = np.abs(centroid[:, 2] - 0.0) > 1e-12
    on_mantle &= np.abs(centroid[:, 2] - LENGTH) > 1e-12
    assert np.all(np.einsum("ij,ij->i", n[on_mantle], radial[on_mantle]) > 0)
    # signed volume
    vol = np.einsum("ij,ij->i", tris[:, 0], np.cross(tris[:, 1], tris[:, 2])).sum() / 6
    prism = 0.5 * N_AROUND * RADIUS**2 * np.sin(2 * np.pi / N_AROUND) * LENGTH
    assert abs(vol - prism) < 1e-9 * prism, (vol, prism)
    # edge manifoldness
    q = np.round(tris / 1e-9).astype(np.int64)
    edges = {}
    for t in q:
        for e0, e1 in ((0, 1), (1, 2), (2, 0)):
            key = (tuple(t[e0]), tuple(t[e1]))
            edges[key] = edges.get(key, 0) + 1
    for (p0, p1), cnt in edges.items():
        assert cnt == 1 and edges.get((p1, p0)) == 1, "open or inconsistent edge"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("out", nargs="?", default="pipe.stl")
    ap.add_argument("--check", action="store_true", help="verify closedness/orientation")
    args = ap.parse_args(argv)
    tris = pipe_triangles()
    if args.check:
        check(tris)
    header = (
        f"ifprs pipe R={RADIUS} L={LENGTH} {N_AROUND}x{N_ALONG}+caps "
        f"{len(tris)} tris, metres"
    ).encode()
    write_binary_stl(args.out, tris, header)
    print(f"wrote {args.out}: {len(tris)} triangles")
    return 0


if __name__ == "__main__":
    sys.exit(main())
