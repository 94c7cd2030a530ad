//! Checkpoints: [`Engine::checkpoint`] and [`Engine::from_checkpoint`].
//!
//! A run continued from a checkpoint is bit-for-bit identical to the
//! uninterrupted run with the same seed and thread count. The checkpoint
//! holds the scene file ([`Engine::scene_toml`]), from which
//! [`Engine::from_toml`] rebuilds the static parts exactly (walls, grid, cut
//! cells, parameters, inserter and remover specifications); then the dynamic
//! state of every crate is overwritten by that crate's own [`Checkpoint`]
//! implementation (DEM in `ifprs-dem`, fluid in `ifprs-fvm`, coupled step in
//! `ifprs-coupling`). The scene is not encoded a second time: the file the
//! run was built from is the one definition.
//!
//! # Format (version 3)
//!
//! Version 3 replaced the binary scene of version 2 by the scene file;
//! versions 1 and 2 are refused with a message saying so.
//!
//! All integers little-endian, reals as IEEE-754 bits (see
//! [`ifprs_core::bytes`]):
//!
//! | field | bytes |
//! |---|---|
//! | magic `IFPRSCKP` | 8 |
//! | format version (`u32`) | 4 |
//! | ifprs version that wrote it (length-prefixed string) | 8 + n |
//! | body length (`u64`) | 8 |
//! | body | body length |
//! | FNV-1a 64 checksum of everything before it | 8 |
//!
//! The body: section `ENG1`; the scene hash (snapshot metadata); the scene
//! file (TOML); engine time, step count and last step summary; a fingerprint of
//! each mesh wall; the physics kind (0: particles only, 1: coupled) and its
//! state; section end `ENG.`.
//!
//! A file that is truncated, corrupted (checksum), not a checkpoint (magic)
//! or written by a newer format version is refused with
//! [`EngineError::Checkpoint`], never a panic. Meshes are re-read from their
//! STL paths: the files must be unchanged (a changed mesh is refused).

use ifprs_core::bytes::fnv1a64;
use ifprs_core::{ByteReader, ByteWriter, BytesError, Checkpoint};
use ifprs_coupling::step::CoupledReport;
use ifprs_dem::StepReport;

use crate::engine::{Engine, Physics, StepSummary};
use crate::EngineError;

/// First bytes of every checkpoint.
pub const MAGIC: &[u8; 8] = b"IFPRSCKP";
/// The format version this build writes (and the newest it reads).
pub const FORMAT_VERSION: u32 = 3;
/// The oldest format version this build reads.
pub const OLDEST_FORMAT_VERSION: u32 = 3;

fn err(msg: impl Into<String>) -> EngineError {
    EngineError::Checkpoint(msg.into())
}

impl From<BytesError> for EngineError {
    fn from(e: BytesError) -> Self {
        EngineError::Checkpoint(e.to_string())
    }
}

impl Engine {
    /// The complete state as bytes (see the module docs for the format).
    /// Fails only for an engine built in Rust from a spec that no scene file
    /// expresses ([`crate::spec::SceneSpec::to_toml`]).
    pub fn checkpoint(&self) -> Result<Vec<u8>, EngineError> {
        let mut body = ByteWriter::new();
        self.save_body(&mut body, &self.scene_toml()?);
        let body = body.into_bytes();
        let mut w = ByteWriter::new();
        w.raw(MAGIC);
        w.u32(FORMAT_VERSION);
        w.str(env!("CARGO_PKG_VERSION"));
        w.usize(body.len());
        w.raw(&body);
        let sum = fnv1a64(w.as_bytes());
        w.u64(sum);
        Ok(w.into_bytes())
    }

    /// Rebuilds the engine saved by [`Engine::checkpoint`]. Runs in the
    /// caller's thread pool; continuing with the same thread count as the
    /// saved run gives bit-for-bit the same results as the uninterrupted run.
    pub fn from_checkpoint(data: &[u8]) -> Result<Engine, EngineError> {
        let body = open(data)?;
        let mut r = ByteReader::new(body);
        r.expect_tag(b"ENG1", "engine state")?;
        let scene_hash = r.str("scene hash")?;
        let scene_text = r.str("scene file")?;
        let time = r.f64("engine time")?;
        let steps = r.u64("engine steps")?;
        let last = get_summary(&mut r)?;
        let meshes = r.u64s("mesh fingerprints")?;
        let kind = r.u8("physics kind")?;
        let mut engine = Engine::from_toml(&scene_text, &scene_hash)
            .map_err(|e| err(format!("rebuilding the saved scene failed: {e}")))?;
        let now = mesh_fingerprints(&engine);
        if let Some(k) = (0..meshes.len().max(now.len())).find(|&k| meshes.get(k) != now.get(k)) {
            return Err(err(format!(
                "wall {k}: the mesh read from its STL file differs from the one the checkpoint was saved with"
            )));
        }
        match (&mut engine.physics, kind) {
            (Physics::Dem(d), 0) => d
                .restore(&mut r)
                .map_err(|e| err(format!("particles: {e}")))?,
            (Physics::Coupled(c), 1) => c.restore(&mut r).map_err(|e| err(e.to_string()))?,
            (_, k) => {
                return Err(err(format!(
                "physics kind {k} does not match the saved scene (0: particles only, 1: coupled)"
            )))
            }
        }
        r.expect_tag(b"ENG.", "end of engine state")?;
        r.finish()?;
        engine.time = time;
        engine.steps = steps;
        engine.last = last;
        Ok(engine)
    }

    fn save_body(&self, w: &mut ByteWriter, scene_text: &str) {
        let Engine {
            spec,
            physics,
            time,
            steps,
            last,
            scene_text: _,
        } = self;
        w.tag(b"ENG1");
        w.str(&spec.scene_hash);
        w.str(scene_text);
        w.f64(*time);
        w.u64(*steps);
        put_summary(w, last);
        w.u64s(&mesh_fingerprints(self));
        match physics {
            Physics::Dem(d) => {
                w.u8(0);
                d.save(w);
            }
            Physics::Coupled(c) => {
                w.u8(1);
                c.save(w);
            }
        }
        w.tag(b"ENG.");
    }
}

/// One hash per DEM wall of its triangle mesh (vertices and indices, 0 for
/// analytic walls), so that a restart notices a changed STL file.
fn mesh_fingerprints(e: &Engine) -> Vec<u64> {
    e.dem()
        .walls()
        .iter()
        .map(|w| match &w.wall {
            ifprs_dem::Wall::Mesh(m) => {
                let mut b = ByteWriter::new();
                b.vec3s(&m.vertices());
                for t in m.indices() {
                    for &i in t {
                        b.u32(i);
                    }
                }
                fnv1a64(b.as_bytes())
            }
            _ => 0,
        })
        .collect()
}

/// Checks the header, length and checksum; returns the body.
fn open(data: &[u8]) -> Result<&[u8], EngineError> {
    if data.len() < MAGIC.len() || &data[..MAGIC.len()] != MAGIC {
        return Err(err(format!(
            "not an ifprs checkpoint (the file does not start with {:?}; {} bytes)",
            String::from_utf8_lossy(MAGIC),
            data.len()
        )));
    }
    let mut r = ByteReader::new(data);
    r.raw(MAGIC.len(), "magic")?;
    let version = r.u32("format version")?;
    let writer = r.str("writer version").unwrap_or_else(|_| "?".into());
    if version > FORMAT_VERSION {
        return Err(err(format!(
            "format version {version} (written by ifprs {writer}) is newer than this ifprs {} reads (version {FORMAT_VERSION}); upgrade ifprs",
            env!("CARGO_PKG_VERSION")
        )));
    }
    if version == 0 {
        return Err(err("format version 0 is not a valid checkpoint version"));
    }
    if version < OLDEST_FORMAT_VERSION {
        return Err(err(format!(
            "format version {version} (written by ifprs {writer}) is older than this ifprs {} reads (versions {OLDEST_FORMAT_VERSION}-{FORMAT_VERSION}): rerun the saved scene with this version",
            env!("CARGO_PKG_VERSION")
        )));
    }
    let body_len = r.u64("body length")?;
    let start = r.position();
    let have = data.len() - start;
    let need = usize::try_from(body_len)
        .ok()
        .and_then(|b| b.checked_add(8))
        .unwrap_or(usize::MAX);
    if have < need {
        return Err(err(format!(
            "truncated: the file has {} bytes, the header announces {} (written by ifprs {writer})",
            data.len(),
            start.saturating_add(need)
        )));
    }
    if have > need {
        return Err(err(format!(
            "{} unexpected bytes after the end of the checkpoint",
            have - need
        )));
    }
    let end = start + need - 8;
    let mut tail = ByteReader::new(&data[end..]);
    let stored = tail.u64("checksum")?;
    if fnv1a64(&data[..end]) != stored {
        return Err(err("corrupted: the checksum does not match the contents"));
    }
    Ok(&data[start..end])
}

// ----------------------------------------------------------------- summary

fn put_summary(w: &mut ByteWriter, s: &StepSummary) {
    let StepSummary { dt, dem, coupled } = s;
    w.f64(*dt);
    dem.save(w);
    w.bool(coupled.is_some());
    if let Some(c) = coupled {
        c.save(w);
    }
}

fn get_summary(r: &mut ByteReader<'_>) -> Result<StepSummary, EngineError> {
    let dt = r.f64("summary dt")?;
    let mut dem = StepReport::default();
    dem.restore(r).map_err(|e| err(e.to_string()))?;
    let coupled = if r.bool("summary coupled present")? {
        let mut c = CoupledReport::default();
        c.restore(r).map_err(|e| err(e.to_string()))?;
        Some(c)
    } else {
        None
    };
    Ok(StepSummary { dt, dem, coupled })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_errors_are_clear() {
        let e = Engine::from_checkpoint(b"hello").err().unwrap();
        assert!(e.to_string().contains("not an ifprs checkpoint"), "{e}");
        let mut w = ByteWriter::new();
        w.raw(MAGIC);
        w.u32(FORMAT_VERSION + 1);
        w.str("9.9.9");
        w.u64(0);
        w.u64(0);
        let e = Engine::from_checkpoint(w.as_bytes()).err().unwrap();
        assert!(e.to_string().contains("newer"), "{e}");
        assert!(e.to_string().contains("9.9.9"), "{e}");
        assert!(matches!(e, EngineError::Checkpoint(_)));
        let mut w = ByteWriter::new();
        w.raw(MAGIC);
        w.u32(OLDEST_FORMAT_VERSION - 1);
        w.str("0.0.9");
        w.u64(0);
        w.u64(0);
        let e = Engine::from_checkpoint(w.as_bytes()).err().unwrap();
        assert!(e.to_string().contains("older"), "{e}");
        assert!(e.to_string().contains("0.0.9"), "{e}");
    }
}
