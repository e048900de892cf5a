//! The end state a run writes beside its page for `snug compare`: [`SurfaceData`] and its
//! file [`SURFACES_FILE`](super::SURFACES_FILE).

use super::{MAGIC, SURFACES_FILE};
use crate::output_dir::write_atomic;
use crate::page::{Surfaces, vertex_means};
use anyhow::Result;
use glam::DVec3;
use std::io::Write as _;
use std::path::Path;

/// The end state of a run, as [`SURFACES_FILE`] stores it. Little-endian, in this order:
///
/// | bytes | content |
/// |---|---|
/// | 8 | `SNUGSRF1` |
/// | 4 × 4 | `u32` skin vertices `ns`, skin triangles `nt`, garment vertices `ng`, garment triangles `ngt` (0, 0 for a bare figure) |
/// | 12 `ns` | `f32` skin positions x, y, z, m |
/// | 12 `nt` | `u32` skin triangles (vertex indices) |
/// | 4 `ns` | `f32` contact pressure per skin vertex (the mean of its triangles'), Pa |
/// | 4 `ns` | `f32` displacement per skin vertex from rest along the rest normal, m (inward negative) |
/// | 12 `ng` | `f32` garment positions, m |
/// | 12 `ngt` | `u32` garment triangles |
/// | 4 `ngt` | `f32` strain per garment triangle (its largest of warp, weft, shear; 0.01 = 1 %) |
#[derive(Clone, Debug, PartialEq)]
pub struct SurfaceData {
    /// Skin surface positions, m.
    pub skin: Vec<[f32; 3]>,
    /// Skin surface triangles.
    pub skin_tris: Vec<[u32; 3]>,
    /// Contact pressure per skin vertex, Pa.
    pub pressure_pa: Vec<f32>,
    /// Displacement per skin vertex from rest along the rest normal, m (inward negative).
    pub normal_disp_m: Vec<f32>,
    /// Garment positions, m (empty for a bare figure).
    pub garment: Vec<[f32; 3]>,
    /// Garment triangles.
    pub garment_tris: Vec<[u32; 3]>,
    /// Strain per garment triangle (0.01 = 1 %).
    pub garment_strain: Vec<f32>,
}

/// Why a [`SURFACES_FILE`] could not be decoded.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum SurfacesError {
    /// It does not start with `SNUGSRF1`.
    #[error("not a snug surfaces file (it does not start with SNUGSRF1)")]
    Magic,
    /// Its length does not match the counts in its header.
    #[error("{found} bytes where its header announces {expected}")]
    Length {
        /// The length the header's counts give.
        expected: u64,
        /// The file's length.
        found: u64,
    },
    /// A triangle names a vertex that is not there.
    #[error("a {mesh} triangle names vertex {index} of {count}")]
    Index {
        /// `skin` or `garment`.
        mesh: &'static str,
        /// The vertex index.
        index: u32,
        /// The mesh's vertex count.
        count: usize,
    },
    /// A position or value is NaN or infinite.
    #[error("a {what} is not finite")]
    NonFinite {
        /// What it is.
        what: &'static str,
    },
}

impl SurfaceData {
    /// The end state of a run from the page's [`Surfaces`].
    #[must_use]
    pub fn from_surfaces(s: &Surfaces<'_>) -> Self {
        let f3 = |p: &DVec3| [p.x as f32, p.y as f32, p.z as f32];
        let pressure_pa = match s.contact {
            Some((_, p)) => vertex_means(s.skin.len(), s.skin_tris, p),
            None => vec![0.0; s.skin.len()],
        };
        let (garment, garment_tris, garment_strain) = match s.contact {
            Some((cloth, _)) => (
                cloth.x.iter().map(f3).collect(),
                cloth.triangles.clone(),
                cloth
                    .triangle_strains()
                    .iter()
                    .map(|e| e[0].abs().max(e[1].abs()).max(e[2].abs()) as f32)
                    .collect(),
            ),
            None => (Vec::new(), Vec::new(), Vec::new()),
        };
        Self {
            skin: s.skin.iter().map(f3).collect(),
            skin_tris: s.skin_tris.to_vec(),
            pressure_pa: pressure_pa.iter().map(|&p| p as f32).collect(),
            normal_disp_m: s.disp.iter().map(|&d| d as f32).collect(),
            garment,
            garment_tris,
            garment_strain,
        }
    }

    /// The file's bytes.
    #[must_use]
    pub fn encode(&self) -> Vec<u8> {
        let mut b = Vec::with_capacity(self.encoded_len());
        b.extend_from_slice(MAGIC);
        for n in [
            self.skin.len(),
            self.skin_tris.len(),
            self.garment.len(),
            self.garment_tris.len(),
        ] {
            b.extend_from_slice(&(n as u32).to_le_bytes());
        }
        let f = |b: &mut Vec<u8>, v: &[f32]| v.iter().for_each(|x| b.extend(x.to_le_bytes()));
        let u = |b: &mut Vec<u8>, v: &[[u32; 3]]| {
            v.iter().flatten().for_each(|x| b.extend(x.to_le_bytes()));
        };
        f(&mut b, self.skin.as_flattened());
        u(&mut b, &self.skin_tris);
        f(&mut b, &self.pressure_pa);
        f(&mut b, &self.normal_disp_m);
        f(&mut b, self.garment.as_flattened());
        u(&mut b, &self.garment_tris);
        f(&mut b, &self.garment_strain);
        b
    }

    /// The length of [`SurfaceData::encode`], bytes.
    #[must_use]
    pub fn encoded_len(&self) -> usize {
        24 + 20 * self.skin.len()
            + 12 * self.skin_tris.len()
            + 12 * self.garment.len()
            + 16 * self.garment_tris.len()
    }

    /// Reads the file's bytes.
    ///
    /// # Errors
    /// A wrong magic or length, a triangle index out of range, a non-finite value.
    pub fn decode(bytes: &[u8]) -> Result<Self, SurfacesError> {
        if bytes.len() < 24 || &bytes[..8] != MAGIC {
            return Err(SurfacesError::Magic);
        }
        let word = |i: usize| {
            u32::from_le_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]) as u64
        };
        let (ns, nt, ng, ngt) = (word(8), word(12), word(16), word(20));
        let expected = 24 + 20 * ns + 12 * nt + 12 * ng + 16 * ngt;
        if expected != bytes.len() as u64 {
            return Err(SurfacesError::Length {
                expected,
                found: bytes.len() as u64,
            });
        }
        let mut at = 24;
        let mut take = |n: u64| {
            let s = &bytes[at..at + n as usize * 4];
            at += n as usize * 4;
            s.chunks_exact(4)
                .map(|c| [c[0], c[1], c[2], c[3]])
                .collect::<Vec<[u8; 4]>>()
        };
        let floats =
            |w: Vec<[u8; 4]>| -> Vec<f32> { w.into_iter().map(f32::from_le_bytes).collect() };
        let ints =
            |w: Vec<[u8; 4]>| -> Vec<u32> { w.into_iter().map(u32::from_le_bytes).collect() };
        let triples_f = |v: Vec<f32>| v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let triples_u = |v: Vec<u32>| v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let d = Self {
            skin: triples_f(floats(take(3 * ns))),
            skin_tris: triples_u(ints(take(3 * nt))),
            pressure_pa: floats(take(ns)),
            normal_disp_m: floats(take(ns)),
            garment: triples_f(floats(take(3 * ng))),
            garment_tris: triples_u(ints(take(3 * ngt))),
            garment_strain: floats(take(ngt)),
        };
        for (mesh, tris, count) in [
            ("skin", &d.skin_tris, d.skin.len()),
            ("garment", &d.garment_tris, d.garment.len()),
        ] {
            if let Some(&index) = tris.iter().flatten().find(|&&i| i as usize >= count) {
                return Err(SurfacesError::Index { mesh, index, count });
            }
        }
        for (what, v) in [
            ("skin position", d.skin.as_flattened()),
            ("skin pressure", &d.pressure_pa),
            ("skin displacement", &d.normal_disp_m),
            ("garment position", d.garment.as_flattened()),
            ("garment strain", &d.garment_strain),
        ] {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(SurfacesError::NonFinite { what });
            }
        }
        Ok(d)
    }

    /// The skin indentation per vertex, mm (inward displacement, 0 where the skin bulges).
    pub(super) fn indentation_mm(&self) -> Vec<f64> {
        self.normal_disp_m
            .iter()
            .map(|&d| (-f64::from(d) * 1e3).max(0.0))
            .collect()
    }

    /// The contact pressure per skin vertex, kPa.
    pub(super) fn pressure_kpa(&self) -> Vec<f64> {
        self.pressure_pa
            .iter()
            .map(|&p| f64::from(p) / 1e3)
            .collect()
    }

    /// The garment strain per vertex (the mean of its triangles'), %.
    pub(super) fn strain_pct(&self) -> Vec<f64> {
        let pct: Vec<f64> = self
            .garment_strain
            .iter()
            .map(|&e| 100.0 * f64::from(e))
            .collect();
        vertex_means(self.garment.len(), &self.garment_tris, &pct)
    }

    pub(super) fn has_garment(&self) -> bool {
        !self.garment.is_empty()
    }
}

/// Writes [`SURFACES_FILE`] into the output folder `o`.
///
/// # Errors
/// The file cannot be written.
pub fn write_surfaces(o: &Path, s: &Surfaces<'_>) -> Result<()> {
    let bytes = SurfaceData::from_surfaces(s).encode();
    write_atomic(&o.join(SURFACES_FILE), |w| w.write_all(&bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> SurfaceData {
        SurfaceData {
            skin: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            skin_tris: vec![[0, 1, 2]],
            pressure_pa: vec![10.0, 20.0, 30.0],
            normal_disp_m: vec![-1e-3, 0.0, 2e-3],
            garment: vec![[0.0, 0.0, 0.1], [1.0, 0.0, 0.1], [0.0, 1.0, 0.1]],
            garment_tris: vec![[0, 2, 1]],
            garment_strain: vec![0.05],
        }
    }

    #[test]
    fn surfaces_round_trip() {
        let s = sample();
        let bytes = s.encode();
        assert_eq!(bytes.len(), s.encoded_len());
        assert_eq!(SurfaceData::decode(&bytes), Ok(s));
    }

    #[test]
    fn damaged_surfaces_are_refused() {
        let bytes = sample().encode();
        assert_eq!(
            SurfaceData::decode(&bytes[..bytes.len() - 1]),
            Err(SurfacesError::Length {
                expected: bytes.len() as u64,
                found: bytes.len() as u64 - 1
            })
        );
        let mut wrong = bytes.clone();
        wrong[0] = b'X';
        assert_eq!(SurfaceData::decode(&wrong), Err(SurfacesError::Magic));
        let mut s = sample();
        s.skin_tris[0][2] = 3;
        assert!(matches!(
            SurfaceData::decode(&s.encode()),
            Err(SurfacesError::Index {
                mesh: "skin",
                index: 3,
                ..
            })
        ));
        let mut s = sample();
        s.pressure_pa[1] = f32::NAN;
        assert!(matches!(
            SurfaceData::decode(&s.encode()),
            Err(SurfacesError::NonFinite { .. })
        ));
    }

    #[test]
    fn indentation_is_the_inward_displacement() {
        let mm = sample().indentation_mm();
        assert!(
            (mm[0] - 1.0).abs() < 1e-6 && mm[1] == 0.0 && mm[2] == 0.0,
            "{mm:?}"
        );
    }
}
