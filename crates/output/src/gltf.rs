//! Binary glTF 2.0 (`.glb`) writer for animated triangle meshes.
//!
//! Each mesh has fixed topology and one position array per frame. The
//! animation is stored as **morph targets**: frame 0 is the base geometry
//! (with per-vertex `NORMAL`), every later frame `k` is a morph target holding
//! `POSITION` deltas relative to frame 0, and a single `weights` animation
//! with `STEP` interpolation sets weight 1 on target `k - 1` (and 0 elsewhere)
//! at frame `k`'s time. This plays in Blender (as shape keys), three.js,
//! Babylon.js and other viewers.
//!
//! Size: every stored frame costs `12 × vertices` bytes per mesh (twice that
//! with [`GlbAnimation::morph_normals`]), and the shared weights track costs
//! `4 × frames × (frames − 1)` bytes. For long runs, subsample with
//! [`GlbAnimation::frame_stride`] or [`GlbAnimation::max_frames`]; the first
//! and last frames are always kept. Nothing is allocated beyond the output
//! buffer itself.
//!
//! Frame times are shifted so the animation starts at 0 s.
//!
//! A mesh added with [`GlbAnimation::mesh_with_colours`] also carries one linear RGB colour
//! per vertex (`COLOR_0`, the same in every frame, `12 × vertices` bytes), shown unchanged
//! under a white base colour: a colour map on the surface.

use std::io::Write;
use std::path::Path;

use glam::DVec3;
use serde_json::{Value, json};

use crate::error::{OutputError, check_indices, check_len, create_file, with_path, writer_io};
use crate::mesh::vertex_normals;

const GLB_MAGIC: u32 = 0x4654_6C67; // "glTF"
const CHUNK_JSON: u32 = 0x4E4F_534A; // "JSON"
const CHUNK_BIN: u32 = 0x004E_4942; // "BIN\0"
const FLOAT: u32 = 5126;
const UNSIGNED_INT: u32 = 5125;
const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;

/// One animated mesh of a [`GlbAnimation`].
#[derive(Clone, Copy, Debug)]
pub struct GlbMesh<'a> {
    /// Mesh / node name shown in viewers, e.g. `"skin"` or `"garment 0"`.
    pub name: &'a str,
    /// Triangles (indices into each frame's positions), fixed for all frames.
    pub triangles: &'a [[u32; 3]],
    /// Positions per frame; `frames.len()` must equal the number of times and
    /// every frame must have the same number of vertices.
    pub frames: &'a [Vec<DVec3>],
    /// Linear RGBA base colour (glTF `baseColorFactor`); light grey if `None`.
    pub colour: Option<[f32; 4]>,
}

/// Builder for a `.glb` file holding several meshes animated over shared
/// frame times.
pub struct GlbAnimation<'a> {
    times: &'a [f64],
    meshes: Vec<GlbMesh<'a>>,
    /// Per mesh, its per-vertex linear RGB colours, if any.
    vertex_colours: Vec<Option<&'a [[f32; 3]]>>,
    stride: usize,
    max_frames: Option<usize>,
    morph_normals: bool,
}

impl<'a> GlbAnimation<'a> {
    /// Starts an animation whose frame `k` is shown from `times[k]` seconds.
    /// Times must be finite and strictly increasing.
    pub fn new(times: &'a [f64]) -> Self {
        Self {
            times,
            meshes: Vec::new(),
            vertex_colours: Vec::new(),
            stride: 1,
            max_frames: None,
            morph_normals: false,
        }
    }

    /// Adds a mesh.
    pub fn mesh(mut self, mesh: GlbMesh<'a>) -> Self {
        self.meshes.push(mesh);
        self.vertex_colours.push(None);
        self
    }

    /// Adds a mesh with one linear RGB colour per vertex (glTF `COLOR_0`, each channel in
    /// 0–1), the same in every frame; its material's base colour is white (with the alpha of
    /// `mesh.colour`), so the colours show as given.
    pub fn mesh_with_colours(mut self, mesh: GlbMesh<'a>, colours: &'a [[f32; 3]]) -> Self {
        self.meshes.push(mesh);
        self.vertex_colours.push(Some(colours));
        self
    }

    /// Keeps only every `stride`-th frame (plus the last). `0` is treated as 1.
    pub fn frame_stride(mut self, stride: usize) -> Self {
        self.stride = stride.max(1);
        self
    }

    /// Caps the number of stored frames by choosing a larger stride when
    /// needed (first and last frames kept). Values below 2 are treated as 2.
    pub fn max_frames(mut self, max: usize) -> Self {
        self.max_frames = Some(max.max(2));
        self
    }

    /// Also stores `NORMAL` deltas in each morph target, so viewers shade
    /// deformed frames correctly (doubles the per-frame size).
    pub fn morph_normals(mut self, on: bool) -> Self {
        self.morph_normals = on;
        self
    }

    /// Indices of the frames that will be stored.
    pub fn selected_frames(&self) -> Vec<usize> {
        let n = self.times.len();
        if n == 0 {
            return Vec::new();
        }
        let mut stride = self.stride;
        if let Some(max) = self.max_frames
            && n > max
        {
            stride = stride.max((n - 1).div_ceil(max - 1));
        }
        let mut sel: Vec<usize> = (0..n).step_by(stride).collect();
        if sel.last() != Some(&(n - 1)) {
            // Keep the final frame; drop the previous pick if that would
            // exceed the cap.
            if self.max_frames.is_some_and(|m| sel.len() >= m) {
                sel.pop();
            }
            sel.push(n - 1);
        }
        sel
    }

    fn validate(&self) -> Result<(), OutputError> {
        if self.times.is_empty() {
            return Err(OutputError::Invalid(
                "glTF animation needs at least one frame time".into(),
            ));
        }
        if self.meshes.is_empty() {
            return Err(OutputError::Invalid(
                "glTF animation needs at least one mesh".into(),
            ));
        }
        if let Some(t) = self.times.iter().find(|t| !t.is_finite()) {
            return Err(OutputError::Invalid(format!(
                "frame time {t} is not finite"
            )));
        }
        for w in self.times.windows(2) {
            if w[1] <= w[0] {
                return Err(OutputError::Invalid(format!(
                    "frame times must be strictly increasing ({} then {})",
                    w[0], w[1]
                )));
            }
        }
        for m in &self.meshes {
            check_len(
                &format!("mesh \"{}\" frames", m.name),
                self.times.len(),
                m.frames.len(),
            )?;
            let n = m.frames[0].len();
            if n == 0 || m.triangles.is_empty() {
                return Err(OutputError::Invalid(format!(
                    "mesh \"{}\" has no vertices or no triangles",
                    m.name
                )));
            }
            for (k, f) in m.frames.iter().enumerate() {
                check_len(
                    &format!("mesh \"{}\" frame {k} positions", m.name),
                    n,
                    f.len(),
                )?;
            }
            check_indices(&format!("mesh \"{}\" triangles", m.name), m.triangles, n)?;
        }
        for (m, colours) in self.meshes.iter().zip(&self.vertex_colours) {
            let Some(colours) = colours else { continue };
            check_len(
                &format!("mesh \"{}\" vertex colours", m.name),
                m.frames[0].len(),
                colours.len(),
            )?;
            if let Some((i, c)) = colours
                .iter()
                .enumerate()
                .find(|(_, c)| c.iter().any(|x| !(0.0..=1.0).contains(x)))
            {
                return Err(OutputError::Invalid(format!(
                    "mesh \"{}\" vertex {i} colour {c:?} is outside 0–1",
                    m.name
                )));
            }
        }
        Ok(())
    }

    /// Encodes the complete `.glb` file in memory.
    pub fn to_bytes(&self) -> Result<Vec<u8>, OutputError> {
        self.validate()?;
        let frames = self.selected_frames();
        let n_targets = frames.len() - 1;

        // Estimate the binary size up front (one allocation).
        let per_vertex = if self.morph_normals { 24 } else { 12 };
        let mut bin_size = 4 * frames.len() + 4 * frames.len() * n_targets;
        for m in &self.meshes {
            let n = m.frames[0].len();
            bin_size += 24 * n + 12 * m.triangles.len() + per_vertex * n * n_targets;
        }
        bin_size += self
            .vertex_colours
            .iter()
            .flatten()
            .map(|c| 12 * c.len())
            .sum::<usize>();
        if bin_size > (u32::MAX as usize) - (1 << 24) {
            return Err(OutputError::Invalid(format!(
                "glTF binary would be {bin_size} bytes (over the 4 GiB GLB limit); subsample frames"
            )));
        }
        let mut b = Builder {
            bin: Vec::with_capacity(bin_size),
            views: Vec::new(),
            accessors: Vec::new(),
        };

        let mut meshes = Vec::new();
        let mut nodes = Vec::new();
        let mut materials = Vec::new();
        let target_names: Vec<String> = frames[1..].iter().map(|k| format!("frame {k}")).collect();

        for (mi, m) in self.meshes.iter().enumerate() {
            let base = &m.frames[frames[0]];
            let base_normals = vertex_normals(base, m.triangles);
            let pos = b.vec3(base.iter().copied(), ARRAY_BUFFER, true);
            let nrm = b.vec3(base_normals.iter().copied(), ARRAY_BUFFER, false);
            let idx = b.indices(m.triangles);
            let mut targets = Vec::new();
            for &k in &frames[1..] {
                let f = &m.frames[k];
                let dp = b.vec3(
                    f.iter().zip(base).map(|(p, p0)| *p - *p0),
                    ARRAY_BUFFER,
                    true,
                );
                let mut t = json!({ "POSITION": dp });
                if self.morph_normals {
                    let nk = vertex_normals(f, m.triangles);
                    let dn = b.vec3(
                        nk.iter().zip(&base_normals).map(|(n, n0)| *n - *n0),
                        ARRAY_BUFFER,
                        false,
                    );
                    t["NORMAL"] = json!(dn);
                }
                targets.push(t);
            }
            let vertex_colours = self.vertex_colours[mi];
            let col = vertex_colours.map(|c| {
                b.vec3(
                    c.iter()
                        .map(|c| DVec3::new(c[0].into(), c[1].into(), c[2].into())),
                    ARRAY_BUFFER,
                    false,
                )
            });
            let mut colour = m.colour.unwrap_or([0.8, 0.8, 0.8, 1.0]);
            if vertex_colours.is_some() {
                colour = [1.0, 1.0, 1.0, colour[3]];
            }
            materials.push(json!({
                "name": m.name,
                "pbrMetallicRoughness": {
                    "baseColorFactor": colour,
                    "metallicFactor": 0.0,
                    "roughnessFactor": 0.8
                },
                "doubleSided": true,
                "alphaMode": if colour[3] < 1.0 { "BLEND" } else { "OPAQUE" }
            }));
            let mut prim = json!({
                "attributes": { "POSITION": pos, "NORMAL": nrm },
                "indices": idx,
                "material": mi,
                "mode": 4
            });
            if let Some(col) = col {
                prim["attributes"]["COLOR_0"] = json!(col);
            }
            let mut mesh = json!({ "name": m.name, "primitives": [] });
            if n_targets > 0 {
                prim["targets"] = Value::Array(targets);
                mesh["weights"] = json!(vec![0.0f32; n_targets]);
                mesh["extras"] = json!({ "targetNames": target_names });
            }
            mesh["primitives"] = json!([prim]);
            meshes.push(mesh);
            nodes.push(json!({ "name": m.name, "mesh": mi }));
        }

        let mut root = json!({
            "asset": { "version": "2.0", "generator": "snug-output" },
            "scene": 0,
            "scenes": [{ "name": "snug", "nodes": (0..self.meshes.len()).collect::<Vec<_>>() }],
            "nodes": nodes,
            "meshes": meshes,
            "materials": materials,
        });

        if n_targets > 0 {
            let t0 = self.times[frames[0]];
            let times: Vec<f32> = frames
                .iter()
                .map(|&k| (self.times[k] - t0) as f32)
                .collect();
            let input = b.scalars(&times, true);
            // Frame j (j >= 1) has weight 1 on target j - 1.
            let mut weights = vec![0.0f32; frames.len() * n_targets];
            for j in 1..frames.len() {
                weights[j * n_targets + (j - 1)] = 1.0;
            }
            let output = b.scalars(&weights, false);
            let channels: Vec<Value> = (0..self.meshes.len())
                .map(|node| json!({ "sampler": 0, "target": { "node": node, "path": "weights" } }))
                .collect();
            root["animations"] = json!([{
                "name": "frames",
                "samplers": [{ "input": input, "output": output, "interpolation": "STEP" }],
                "channels": channels
            }]);
        }

        root["accessors"] = Value::Array(b.accessors);
        root["bufferViews"] = Value::Array(b.views);
        root["buffers"] = json!([{ "byteLength": b.bin.len() }]);

        let json_text = serde_json::to_vec(&root)
            .map_err(|e| OutputError::Invalid(format!("glTF JSON encoding failed: {e}")))?;
        Ok(assemble_glb(json_text, b.bin))
    }

    /// Writes the `.glb` file at `path`, creating parent directories.
    pub fn write(&self, path: impl AsRef<Path>) -> Result<(), OutputError> {
        let path = path.as_ref();
        let bytes = self.to_bytes()?;
        let file = create_file(path)?;
        write_all(file, &bytes).map_err(|e| with_path(e, path))
    }

    /// Writes the `.glb` bytes to any writer.
    pub fn write_to<W: Write>(&self, w: W) -> Result<(), OutputError> {
        let bytes = self.to_bytes()?;
        write_all(w, &bytes)
    }
}

fn write_all<W: Write>(mut w: W, bytes: &[u8]) -> Result<(), OutputError> {
    w.write_all(bytes).map_err(writer_io)?;
    w.flush().map_err(writer_io)
}

fn assemble_glb(mut json_text: Vec<u8>, mut bin: Vec<u8>) -> Vec<u8> {
    while json_text.len() % 4 != 0 {
        json_text.push(b' ');
    }
    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    let total = 12 + 8 + json_text.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(&GLB_MAGIC.to_le_bytes());
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json_text.len() as u32).to_le_bytes());
    out.extend_from_slice(&CHUNK_JSON.to_le_bytes());
    out.extend_from_slice(&json_text);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(&CHUNK_BIN.to_le_bytes());
    out.extend_from_slice(&bin);
    out
}

/// Accumulates the binary chunk plus its bufferViews and accessors.
struct Builder {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Builder {
    /// Starts a 4-byte-aligned buffer view; returns its byte offset.
    fn begin_view(&mut self) -> usize {
        while self.bin.len() % 4 != 0 {
            self.bin.push(0);
        }
        self.bin.len()
    }

    fn finish_view(&mut self, offset: usize, target: Option<u32>) -> usize {
        let mut v =
            json!({ "buffer": 0, "byteOffset": offset, "byteLength": self.bin.len() - offset });
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        self.views.push(v);
        self.views.len() - 1
    }

    /// Stores f32 VEC3 data; returns the accessor index.
    fn vec3(&mut self, data: impl Iterator<Item = DVec3>, target: u32, bounds: bool) -> usize {
        let offset = self.begin_view();
        let mut min = [f32::INFINITY; 3];
        let mut max = [f32::NEG_INFINITY; 3];
        let mut count = 0usize;
        for v in data {
            let v = [v.x as f32, v.y as f32, v.z as f32];
            for c in 0..3 {
                min[c] = min[c].min(v[c]);
                max[c] = max[c].max(v[c]);
                self.bin.extend_from_slice(&v[c].to_le_bytes());
            }
            count += 1;
        }
        let view = self.finish_view(offset, Some(target));
        let mut a =
            json!({ "bufferView": view, "componentType": FLOAT, "count": count, "type": "VEC3" });
        if bounds {
            a["min"] = json!(min);
            a["max"] = json!(max);
        }
        self.accessors.push(a);
        self.accessors.len() - 1
    }

    fn indices(&mut self, tris: &[[u32; 3]]) -> usize {
        let offset = self.begin_view();
        for t in tris {
            for &i in t {
                self.bin.extend_from_slice(&i.to_le_bytes());
            }
        }
        let view = self.finish_view(offset, Some(ELEMENT_ARRAY_BUFFER));
        self.accessors.push(json!({
            "bufferView": view, "componentType": UNSIGNED_INT, "count": tris.len() * 3, "type": "SCALAR"
        }));
        self.accessors.len() - 1
    }

    fn scalars(&mut self, data: &[f32], bounds: bool) -> usize {
        let offset = self.begin_view();
        for x in data {
            self.bin.extend_from_slice(&x.to_le_bytes());
        }
        let view = self.finish_view(offset, None);
        let mut a = json!({ "bufferView": view, "componentType": FLOAT, "count": data.len(), "type": "SCALAR" });
        if bounds {
            let min = data.iter().copied().fold(f32::INFINITY, f32::min);
            let max = data.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            a["min"] = json!([min]);
            a["max"] = json!([max]);
        }
        self.accessors.push(a);
        self.accessors.len() - 1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn u32_at(b: &[u8], i: usize) -> u32 {
        u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]])
    }

    fn f32_at(b: &[u8], i: usize) -> f32 {
        f32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]])
    }

    /// Splits a GLB into (json, bin), checking header and chunk framing.
    fn parse(glb: &[u8]) -> (Value, &[u8]) {
        assert_eq!(u32_at(glb, 0), GLB_MAGIC);
        assert_eq!(&glb[0..4], b"glTF");
        assert_eq!(u32_at(glb, 4), 2);
        assert_eq!(u32_at(glb, 8) as usize, glb.len());
        let jlen = u32_at(glb, 12) as usize;
        assert_eq!(u32_at(glb, 16), CHUNK_JSON);
        assert_eq!(jlen % 4, 0);
        let json: Value = serde_json::from_slice(&glb[20..20 + jlen]).expect("json parses");
        let b0 = 20 + jlen;
        let blen = u32_at(glb, b0) as usize;
        assert_eq!(u32_at(glb, b0 + 4), CHUNK_BIN);
        assert_eq!(blen % 4, 0);
        assert_eq!(b0 + 8 + blen, glb.len());
        (json, &glb[b0 + 8..])
    }

    fn quad_frames(n: usize) -> (Vec<[u32; 3]>, Vec<Vec<DVec3>>, Vec<f64>) {
        let tris = vec![[0, 1, 2], [0, 2, 3]];
        let frames = (0..n)
            .map(|k| {
                let z = k as f64 * 0.1;
                vec![
                    DVec3::new(0.0, 0.0, z),
                    DVec3::new(1.0, 0.0, 0.0),
                    DVec3::new(1.0, 1.0, 0.0),
                    DVec3::new(0.0, 1.0, 0.0),
                ]
            })
            .collect();
        let times = (0..n).map(|k| 1.0 + k as f64 / 30.0).collect();
        (tris, frames, times)
    }

    #[test]
    fn glb_structure_counts_and_lengths() {
        let (tris, frames, times) = quad_frames(4);
        let (tris2, frames2, _) = quad_frames(4);
        let glb = GlbAnimation::new(&times)
            .mesh(GlbMesh {
                name: "skin",
                triangles: &tris,
                frames: &frames,
                colour: Some([0.9, 0.7, 0.6, 1.0]),
            })
            .mesh(GlbMesh {
                name: "garment 0",
                triangles: &tris2,
                frames: &frames2,
                colour: None,
            })
            .to_bytes()
            .expect("encode");
        let (json, bin) = parse(&glb);
        assert_eq!(json["asset"]["version"], "2.0");
        assert_eq!(json["meshes"].as_array().expect("meshes").len(), 2);
        assert_eq!(json["meshes"][1]["name"], "garment 0");
        // Per mesh: position, normal, indices, 3 targets; plus times + weights.
        let accessors = json["accessors"].as_array().expect("accessors");
        assert_eq!(accessors.len(), 2 * 6 + 2);
        assert_eq!(json["animations"].as_array().expect("anims").len(), 1);
        assert_eq!(
            json["animations"][0]["channels"]
                .as_array()
                .expect("ch")
                .len(),
            2
        );
        assert_eq!(
            json["animations"][0]["samplers"][0]["interpolation"],
            "STEP"
        );
        let prim = &json["meshes"][0]["primitives"][0];
        assert_eq!(prim["targets"].as_array().expect("targets").len(), 3);
        assert!(prim["attributes"]["NORMAL"].is_u64());

        // Buffer views: aligned, inside the buffer, and matching accessor sizes.
        let buf_len = json["buffers"][0]["byteLength"].as_u64().expect("len") as usize;
        assert!(buf_len <= bin.len() && bin.len() - buf_len < 4);
        let views = json["bufferViews"].as_array().expect("views");
        for v in views {
            let off = v["byteOffset"].as_u64().expect("off") as usize;
            let len = v["byteLength"].as_u64().expect("len") as usize;
            assert_eq!(off % 4, 0);
            assert!(off + len <= buf_len);
        }
        for a in accessors {
            let v = &views[a["bufferView"].as_u64().expect("view") as usize];
            let comps = match a["type"].as_str().expect("type") {
                "SCALAR" => 1,
                "VEC3" => 3,
                t => panic!("unexpected type {t}"),
            };
            let count = a["count"].as_u64().expect("count") as usize;
            assert_eq!(
                v["byteLength"].as_u64().expect("len") as usize,
                4 * comps * count
            );
        }

        // POSITION min/max present and correct; target deltas decoded.
        let pos = &accessors[prim["attributes"]["POSITION"].as_u64().expect("pos") as usize];
        assert_eq!(pos["min"], json!([0.0, 0.0, 0.0]));
        assert_eq!(pos["max"], json!([1.0, 1.0, 0.0]));
        let t2 = &accessors[prim["targets"][2]["POSITION"].as_u64().expect("t") as usize];
        let off = views[t2["bufferView"].as_u64().expect("v") as usize]["byteOffset"]
            .as_u64()
            .expect("off") as usize;
        // Frame 3 moves vertex 0 by z = 0.3.
        assert!((f32_at(bin, off + 8) - 0.3).abs() < 1e-6);
        assert!(t2["min"].is_array() && t2["max"].is_array());

        // Times start at zero; weights are one-hot per frame.
        let sampler = &json["animations"][0]["samplers"][0];
        let input = &accessors[sampler["input"].as_u64().expect("in") as usize];
        assert_eq!(input["count"], 4);
        assert_eq!(input["min"][0].as_f64(), Some(0.0));
        let output = &accessors[sampler["output"].as_u64().expect("out") as usize];
        assert_eq!(output["count"], 4 * 3);
        let woff = views[output["bufferView"].as_u64().expect("v") as usize]["byteOffset"]
            .as_u64()
            .expect("off") as usize;
        let w: Vec<f32> = (0..12).map(|i| f32_at(bin, woff + 4 * i)).collect();
        assert_eq!(w, [0., 0., 0., 1., 0., 0., 0., 1., 0., 0., 0., 1.]);
    }

    #[test]
    fn single_frame_has_no_animation() {
        let (tris, frames, times) = quad_frames(1);
        let glb = GlbAnimation::new(&times)
            .mesh(GlbMesh {
                name: "skin",
                triangles: &tris,
                frames: &frames,
                colour: None,
            })
            .to_bytes()
            .expect("encode");
        let (json, _) = parse(&glb);
        assert!(json.get("animations").is_none());
        assert!(json["meshes"][0]["primitives"][0].get("targets").is_none());
    }

    #[test]
    fn vertex_colours_are_color_0_under_a_white_base() {
        let (tris, frames, times) = quad_frames(3);
        let colours = [
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.5, 0.5, 0.5],
        ];
        let mesh = GlbMesh {
            name: "skin",
            triangles: &tris,
            frames: &frames,
            colour: Some([0.2, 0.3, 0.4, 0.5]),
        };
        let glb = GlbAnimation::new(&times)
            .mesh_with_colours(mesh, &colours)
            .mesh(GlbMesh {
                name: "garment",
                ..mesh
            })
            .to_bytes()
            .expect("encode");
        let (json, bin) = parse(&glb);
        let attrs = &json["meshes"][0]["primitives"][0]["attributes"];
        let acc = &json["accessors"][attrs["COLOR_0"].as_u64().expect("COLOR_0") as usize];
        assert_eq!(acc["type"], "VEC3");
        assert_eq!(acc["count"], 4);
        let view = &json["bufferViews"][acc["bufferView"].as_u64().expect("view") as usize];
        let off = view["byteOffset"].as_u64().expect("off") as usize;
        let stored: Vec<f32> = (0..12).map(|i| f32_at(bin, off + 4 * i)).collect();
        assert_eq!(stored, colours.concat());
        let base = &json["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"];
        assert_eq!(base, &json!([1.0, 1.0, 1.0, 0.5]));
        // the other mesh keeps its base colour and has no COLOR_0
        assert!(
            json["meshes"][1]["primitives"][0]["attributes"]
                .get("COLOR_0")
                .is_none()
        );
        let base = &json["materials"][1]["pbrMetallicRoughness"]["baseColorFactor"];
        assert_eq!(base[0].as_f64().map(|x| x as f32), Some(0.2));

        let err = GlbAnimation::new(&times)
            .mesh_with_colours(mesh, &colours[..3])
            .to_bytes()
            .expect_err("too few colours");
        assert!(err.to_string().contains("vertex colours"), "{err}");
        let bright = [[0.0, 0.0, 0.0], [0.0, 1.5, 0.0], [0.0; 3], [0.0; 3]];
        let err = GlbAnimation::new(&times)
            .mesh_with_colours(mesh, &bright)
            .to_bytes()
            .expect_err("colour out of range");
        assert!(err.to_string().contains("vertex 1"), "{err}");
    }

    #[test]
    fn subsampling_keeps_first_and_last() {
        let times: Vec<f64> = (0..10).map(f64::from).collect();
        assert_eq!(
            GlbAnimation::new(&times).frame_stride(4).selected_frames(),
            [0, 4, 8, 9]
        );
        let sel = GlbAnimation::new(&times).max_frames(4).selected_frames();
        assert_eq!(sel, [0, 3, 6, 9]);
        for max in 2..12 {
            let sel = GlbAnimation::new(&times).max_frames(max).selected_frames();
            assert!(sel.len() <= max, "{max}: {sel:?}");
            assert_eq!((sel[0], *sel.last().expect("last")), (0, 9));
        }
        let (tris, frames, times) = quad_frames(10);
        let glb = GlbAnimation::new(&times)
            .max_frames(3)
            .morph_normals(true)
            .mesh(GlbMesh {
                name: "skin",
                triangles: &tris,
                frames: &frames,
                colour: None,
            })
            .to_bytes()
            .expect("encode");
        let (json, _) = parse(&glb);
        let targets = json["meshes"][0]["primitives"][0]["targets"]
            .as_array()
            .expect("t");
        assert_eq!(targets.len(), 2);
        assert!(targets[0]["NORMAL"].is_u64());
    }

    #[test]
    fn invalid_inputs_are_errors() {
        let (tris, frames, times) = quad_frames(3);
        let mesh = GlbMesh {
            name: "skin",
            triangles: &tris,
            frames: &frames,
            colour: None,
        };
        let err = GlbAnimation::new(&times[..2])
            .mesh(mesh)
            .to_bytes()
            .expect_err("must fail");
        assert!(err.to_string().contains("skin"), "{err}");
        let bad_times = [0.0, 1.0, 1.0];
        assert!(GlbAnimation::new(&bad_times).mesh(mesh).to_bytes().is_err());
        let mut short = frames.clone();
        short[2].pop();
        let err = GlbAnimation::new(&times)
            .mesh(GlbMesh {
                frames: &short,
                ..mesh
            })
            .to_bytes()
            .expect_err("must fail");
        assert!(matches!(
            err,
            OutputError::LengthMismatch {
                expected: 4,
                actual: 3,
                ..
            }
        ));
        let bad_tris = [[0, 1, 4]];
        let err = GlbAnimation::new(&times)
            .mesh(GlbMesh {
                triangles: &bad_tris,
                ..mesh
            })
            .to_bytes()
            .expect_err("must fail");
        assert!(matches!(err, OutputError::IndexOutOfRange { index: 4, .. }));
        assert!(GlbAnimation::new(&times).to_bytes().is_err());
    }
}
