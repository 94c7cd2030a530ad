//! Reference scenes of the benchmarks (placeholder, filled below).
