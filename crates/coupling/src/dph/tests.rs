//! Seeded tests of the DPH against brute force and the generalized winding number.

use super::*;
use glam::DVec3;
use snug_numerics::par::prelude::*;
use std::collections::{BTreeMap, HashMap};

/// splitmix64: tiny seeded generator for reproducible samples.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    fn below(&mut self, n: usize) -> usize {
        (self.unit() * n as f64) as usize % n
    }
}

type Surface = (Vec<DVec3>, Vec<[u32; 3]>);

fn icosphere(subdivisions: u32, radius: f64) -> Surface {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut p: Vec<DVec3> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| DVec3::new(x, y, z).normalize())
    .collect();
    let mut f: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..subdivisions {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        let mut midpoint = |a: u32, b: u32, p: &mut Vec<DVec3>| {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                p.push(((p[a as usize] + p[b as usize]) * 0.5).normalize());
                p.len() as u32 - 1
            })
        };
        let mut g = Vec::with_capacity(f.len() * 4);
        for &[a, b, c] in &f {
            let ab = midpoint(a, b, &mut p);
            let bc = midpoint(b, c, &mut p);
            let ca = midpoint(c, a, &mut p);
            g.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        f = g;
    }
    (p.into_iter().map(|x| x * radius).collect(), f)
}

/// Surface of a union of voxels (cell size `h`), outward CCW.
fn voxel_surface(
    dims: [usize; 3],
    h: f64,
    filled: impl Fn(usize, usize, usize) -> bool,
) -> Surface {
    let [nx, ny, nz] = dims;
    let vid = |i: usize, j: usize, k: usize| (i + (nx + 1) * (j + (ny + 1) * k)) as u32;
    let mut positions = Vec::new();
    for k in 0..=nz {
        for j in 0..=ny {
            for i in 0..=nx {
                positions.push(DVec3::new(i as f64, j as f64, k as f64) * h);
            }
        }
    }
    let is = |i: isize, j: isize, k: isize| {
        i >= 0
            && j >= 0
            && k >= 0
            && (i as usize) < nx
            && (j as usize) < ny
            && (k as usize) < nz
            && filled(i as usize, j as usize, k as usize)
    };
    let mut tris = Vec::new();
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                if !filled(i, j, k) {
                    continue;
                }
                for axis in 0..3 {
                    for side in [0usize, 1] {
                        let mut d = [0isize; 3];
                        d[axis] = if side == 1 { 1 } else { -1 };
                        let (ii, jj, kk) =
                            (i as isize + d[0], j as isize + d[1], k as isize + d[2]);
                        if is(ii, jj, kk) {
                            continue;
                        }
                        let mut base = [i, j, k];
                        base[axis] += side;
                        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                        let corner = |du: usize, dv: usize| {
                            let mut c = base;
                            c[u] += du;
                            c[v] += dv;
                            vid(c[0], c[1], c[2])
                        };
                        let q = [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)];
                        // u × v = +axis; flip for the negative side.
                        if side == 1 {
                            tris.push([q[0], q[1], q[2]]);
                            tris.push([q[0], q[2], q[3]]);
                        } else {
                            tris.push([q[0], q[2], q[1]]);
                            tris.push([q[0], q[3], q[2]]);
                        }
                    }
                }
            }
        }
    }
    (positions, tris)
}

/// A plus-shaped extruded solid (cell 5 mm) with a slot along x cut into its top: convex
/// and concave creases, saddle vertices, a 1 cm slot where bands of two walls meet.
fn cross_with_slot() -> Surface {
    voxel_surface([12, 12, 6], 0.005, |i, j, k| {
        let plus = ((4..8).contains(&j)) || ((4..8).contains(&i));
        let slot = (5..7).contains(&j) && k >= 3;
        plus && !slot
    })
}

fn body() -> Surface {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../assets/makehuman/female/skin.obj"
    );
    let mesh = snug_numerics::mesh::read_obj(path).expect("MakeHuman skin.obj must load");
    (mesh.positions, mesh.triangles)
}

/// Generalized winding number (sum of signed solid angles / 4π).
fn winding_number(positions: &[DVec3], triangles: &[[u32; 3]], p: DVec3) -> f64 {
    let mut sum = 0.0;
    for tri in triangles {
        let [a, b, c] = tri.map(|v| positions[v as usize] - p);
        let (la, lb, lc) = (a.length(), b.length(), c.length());
        let num = a.dot(b.cross(c));
        let den = la * lb * lc + a.dot(b) * lc + a.dot(c) * lb + b.dot(c) * la;
        sum += 2.0 * num.atan2(den);
    }
    sum / (4.0 * std::f64::consts::PI)
}

fn face_normal(positions: &[DVec3], tri: [u32; 3]) -> DVec3 {
    let [a, b, c] = tri.map(|v| positions[v as usize]);
    (b - a).cross(c - a).normalize()
}

/// Samples: surface points pushed along the normal by t ∈ (−d_in, d_out), plus uniform
/// points in `boxes` (chosen per sample), to be filtered by the band afterwards.
fn sample_points(
    (positions, triangles): &Surface,
    band: PrismBand,
    n_offset: usize,
    n_box: usize,
    local_boxes: bool,
    seed: u64,
) -> Vec<DVec3> {
    let mut rng = Rng(seed);
    let areas: Vec<f64> = triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| positions[v as usize]);
            (b - a).cross(c - a).length()
        })
        .collect();
    let total: f64 = areas.iter().sum();
    let mut cdf = Vec::with_capacity(areas.len());
    let mut acc = 0.0;
    for a in &areas {
        acc += a / total;
        cdf.push(acc);
    }
    let pick = |rng: &mut Rng| {
        let u = rng.unit();
        cdf.partition_point(|&c| c < u).min(triangles.len() - 1)
    };
    let mut pts = Vec::with_capacity(n_offset + n_box);
    for _ in 0..n_offset {
        let t = pick(&mut rng);
        let (mut u, mut v) = (rng.unit(), rng.unit());
        if u + v > 1.0 {
            (u, v) = (1.0 - u, 1.0 - v);
        }
        let [a, b, c] = triangles[t].map(|i| positions[i as usize]);
        let q = a + u * (b - a) + v * (c - a);
        let n = face_normal(positions, triangles[t]);
        pts.push(q + n * rng.range(-band.d_in, band.d_out));
    }
    let r = band.d_out.max(band.d_in);
    let global = positions.iter().fold(Aabb::EMPTY, |b, &p| b.grow(p));
    for _ in 0..n_box {
        let bx = if local_boxes {
            let t = rng.below(triangles.len());
            let b = triangles[t]
                .iter()
                .fold(Aabb::EMPTY, |b, &i| b.grow(positions[i as usize]));
            Aabb {
                min: b.min - DVec3::splat(r),
                max: b.max + DVec3::splat(r),
            }
        } else {
            Aabb {
                min: global.min - DVec3::splat(r),
                max: global.max + DVec3::splat(r),
            }
        };
        pts.push(DVec3::new(
            rng.range(bx.min.x, bx.max.x),
            rng.range(bx.min.y, bx.max.y),
            rng.range(bx.min.z, bx.max.z),
        ));
    }
    pts
}

#[derive(Default, Debug)]
struct Stats {
    in_band: usize,
    none: usize,
    farther: usize,
    wrong_sign: usize,
    /// Sign disagreement between the brute-force pseudo-normal and the winding number.
    bf_sign: usize,
    kinds: BTreeMap<String, usize>,
}

impl Stats {
    fn misses(&self) -> usize {
        self.none + self.farther + self.wrong_sign
    }
}

/// Where a miss is: the brute-force closest feature and the local shape there.
fn characterise(
    positions: &[DVec3],
    triangles: &[[u32; 3]],
    p: DVec3,
    hit: &SurfaceHit,
    outside: bool,
) -> String {
    let tri = triangles[hit.triangle as usize];
    let [a, b, c] = tri.map(|v| positions[v as usize]);
    let side = if outside { "outside" } else { "inside" };
    match closest_point_on_triangle(p, a, b, c).feature {
        Feature::Face => format!("face/{side}"),
        Feature::Edge(k) => {
            let (i, j) = (tri[k as usize], tri[(k as usize + 1) % 3]);
            let n = face_normal(positions, tri);
            let other = triangles
                .iter()
                .find(|o| **o != tri && o.contains(&i) && o.contains(&j))
                .copied();
            let kind = other.map_or("boundary".to_string(), |o| {
                let n2 = face_normal(positions, o);
                let far = o
                    .iter()
                    .map(|&v| positions[v as usize])
                    .find(|q| *q != positions[i as usize] && *q != positions[j as usize]);
                let convex = far.is_some_and(|q| (q - positions[i as usize]).dot(n) < 0.0);
                let angle = n.dot(n2).clamp(-1.0, 1.0).acos().to_degrees();
                format!(
                    "{}{:.0}deg",
                    if convex { "convex" } else { "concave" },
                    (angle / 15.0).round() * 15.0
                )
            });
            format!("edge/{kind}/{side}")
        }
        Feature::Vertex(k) => {
            let v = tri[k as usize];
            let mut angle_sum = 0.0;
            for o in triangles.iter().filter(|o| o.contains(&v)) {
                let j = o.iter().position(|&x| x == v).unwrap_or(0);
                let p0 = positions[o[j] as usize];
                let e1 = positions[o[(j + 1) % 3] as usize] - p0;
                let e2 = positions[o[(j + 2) % 3] as usize] - p0;
                angle_sum += e1.cross(e2).length().atan2(e1.dot(e2));
            }
            let deficit = 2.0 * std::f64::consts::PI - angle_sum;
            let kind = if deficit > 1e-6 {
                "elliptic"
            } else if deficit < -1e-6 {
                "saddle"
            } else {
                "flat"
            };
            format!("vertex/{kind}/{side}")
        }
    }
}

/// Compares the DPH with brute force on `points` filtered to the band.
fn compare(dph: &Dph, surface: &Surface, points: &[DVec3], name: &str) -> Stats {
    let (positions, triangles) = surface;
    let band = dph.band();
    type Row = (Option<SurfaceHit>, SurfaceHit, f64, DVec3);
    let rows: Vec<Option<Row>> = points
        .par_iter()
        .map(|&p| {
            let bf = brute_force_closest(positions, triangles, p)?;
            let wn = winding_number(positions, triangles, p);
            let inside = wn > 0.5;
            let d = bf.signed_distance.abs();
            let in_band = if inside {
                d < band.d_in
            } else {
                d < band.d_out
            };
            in_band.then(|| (dph.query(p), bf, wn, p))
        })
        .collect();
    let mut s = Stats::default();
    let mut worst = Vec::new();
    for (hit, bf, wn, p) in rows.into_iter().flatten() {
        s.in_band += 1;
        let outside = wn <= 0.5;
        let d_bf = bf.signed_distance.abs();
        if (bf.signed_distance > 0.0) != outside && d_bf > 1e-9 {
            s.bf_sign += 1;
        }
        let miss = match hit {
            None => {
                s.none += 1;
                true
            }
            Some(h) if h.signed_distance.abs() > d_bf + 1e-9 => {
                s.farther += 1;
                true
            }
            Some(h) if (h.signed_distance > 0.0) != outside && d_bf > 1e-9 => {
                s.wrong_sign += 1;
                true
            }
            Some(_) => false,
        };
        if miss {
            let mut kind = characterise(positions, triangles, p, &bf, outside);
            if let Some(h) = hit {
                let (ta, tb) = (
                    triangles[h.triangle as usize],
                    triangles[bf.triangle as usize],
                );
                let shared = ta.iter().filter(|v| tb.contains(v)).count();
                let [a, b, c] = ta.map(|v| positions[v as usize]);
                let f = closest_point_on_triangle(p, a, b, c).feature;
                kind = format!("{kind} | dph {f:?} shares {shared}");
            }
            *s.kinds.entry(kind).or_insert(0) += 1;
            if worst.len() < 5 {
                worst.push((p, bf.signed_distance, hit.map(|h| h.signed_distance)));
            }
        }
    }
    println!(
        "[dph {name}] {} triangles, {} points in band: {} misses ({} none, {} farther, {} wrong sign) = {:.4} %; brute-force/winding sign disagreements: {}; miss kinds: {:?}; examples (p, bf, dph): {:?}",
        triangles.len(),
        s.in_band,
        s.misses(),
        s.none,
        s.farther,
        s.wrong_sign,
        100.0 * s.misses() as f64 / s.in_band.max(1) as f64,
        s.bf_sign,
        s.kinds,
        worst
    );
    s
}

fn assert_rate(s: &Stats, min_points: usize) {
    assert!(
        s.in_band >= min_points,
        "too few points in band: {}",
        s.in_band
    );
    assert!(
        s.misses() * 1000 <= s.in_band,
        "{} misses of {} points exceed 0.1 %",
        s.misses(),
        s.in_band
    );
}

fn run_surface(
    surface: &Surface,
    band: PrismBand,
    n_off: usize,
    n_box: usize,
    local: bool,
    seed: u64,
    name: &str,
) -> (Dph, Stats) {
    let dph = Dph::build(&surface.0, &surface.1, band).expect("build");
    dph.validate().expect("valid after build");
    let pts = sample_points(surface, band, n_off, n_box, local, seed);
    let s = compare(&dph, surface, &pts, name);
    (dph, s)
}

/// Smooth displacement field of amplitude `amp` and wavelength `wl`.
fn deform(positions: &[DVec3], amp: f64, wl: f64) -> Vec<DVec3> {
    let k = 2.0 * std::f64::consts::PI / wl;
    positions
        .iter()
        .map(|p| {
            *p + amp
                * DVec3::new(
                    (k * p.y + 0.3).sin(),
                    (k * p.z + 1.1).sin(),
                    (k * p.x + 2.0).sin(),
                )
        })
        .collect()
}

#[test]
fn icosphere_matches_brute_force() {
    let surface = icosphere(3, 0.1);
    let band = PrismBand::new(0.005, 0.005).expect("band");
    let (mut dph, s) = run_surface(&surface, band, 4000, 4000, false, 1, "icosphere");
    assert_eq!(dph.boundary_edge_count(), 0);
    assert_rate(&s, 3000);

    let moved = deform(&surface.0, 0.004, 0.08);
    dph.refit(&moved).expect("refit");
    dph.validate().expect("valid after refit");
    let moved_surface = (moved, surface.1.clone());
    let pts = sample_points(&moved_surface, band, 4000, 0, false, 2);
    let s = compare(&dph, &moved_surface, &pts, "icosphere refit");
    assert_rate(&s, 3000);
}

#[test]
fn cross_with_creases_matches_brute_force() {
    let surface = cross_with_slot();
    let band = PrismBand::new(0.004, 0.004).expect("band");
    let (mut dph, s) = run_surface(&surface, band, 6000, 30000, false, 3, "cross");
    assert_eq!(
        dph.boundary_edge_count(),
        0,
        "voxel cross must be closed manifold"
    );
    assert_rate(&s, 6000);

    let moved = deform(&surface.0, 0.002, 0.05);
    dph.refit(&moved).expect("refit");
    dph.validate().expect("valid after refit");
    let moved_surface = (moved, surface.1.clone());
    let pts = sample_points(&moved_surface, band, 6000, 0, false, 4);
    let s = compare(&dph, &moved_surface, &pts, "cross refit");
    assert_rate(&s, 5000);
}

#[test]
fn makehuman_body_matches_brute_force() {
    let surface = body();
    assert_eq!(surface.0.len(), 13_380);
    assert_eq!(surface.1.len(), 26_756);
    let band = PrismBand::new(0.005, 0.005).expect("band");
    let (mut dph, s) = run_surface(&surface, band, 6000, 3000, true, 5, "makehuman 5mm");
    assert_eq!(dph.boundary_edge_count(), 0);
    assert_rate(&s, 6000);

    let moved = deform(&surface.0, 0.003, 0.2);
    dph.refit(&moved).expect("refit");
    dph.validate().expect("valid after refit");
    let moved_surface = (moved, surface.1.clone());
    let pts = sample_points(&moved_surface, band, 4000, 0, true, 6);
    let s = compare(&dph, &moved_surface, &pts, "makehuman 5mm refit");
    assert_rate(&s, 3000);
}

#[test]
fn makehuman_body_10mm_band() {
    let surface = body();
    let band = PrismBand::new(0.01, 0.01).expect("band");
    let (_, s) = run_surface(&surface, band, 4000, 2000, true, 7, "makehuman 10mm");
    assert_rate(&s, 4000);
}

#[test]
fn batch_equals_single_queries_and_is_deterministic() {
    let surface = icosphere(2, 1.0);
    let band = PrismBand::new(0.1, 0.2).expect("band");
    let dph = Dph::build(&surface.0, &surface.1, band).expect("build");
    let pts = sample_points(&surface, band, 3000, 1000, false, 8);
    let mut out = Vec::new();
    dph.query_batch(&pts, &mut out);
    let mut again = vec![None; 3];
    dph.query_batch(&pts, &mut again);
    assert_eq!(out.len(), pts.len());
    assert_eq!(out, again);
    for (p, o) in pts.iter().zip(&out) {
        assert_eq!(*o, dph.query(*p));
    }
    assert!(out.iter().filter(|o| o.is_some()).count() > 3000);
}

#[test]
fn closest_from_the_answer_gives_the_answer() {
    // On a surface with creases, and from a neighbouring triangle.
    let surface = cross_with_slot();
    let band = PrismBand::new(0.004, 0.004).expect("band");
    let dph = Dph::build(&surface.0, &surface.1, band).expect("build");
    let pts = sample_points(&surface, band, 3000, 0, false, 21);
    let (mut hits, mut walked) = (0, 0);
    for p in pts {
        let Some(h) = dph.query(p) else { continue };
        hits += 1;
        assert_eq!(dph.closest_from(p, h.triangle), Some(h));
        // Started from a triangle sharing a vertex, the walk returns the exact distance of the
        // triangle it names, never below the surface's true minimum, and usually the answer.
        let v = surface.1[h.triangle as usize][0];
        let start = (0..surface.1.len() as u32)
            .find(|&t| t != h.triangle && surface.1[t as usize].contains(&v))
            .expect("a vertex has more than one triangle");
        let from = dph.closest_from(p, start).expect("in range");
        let [a, b, c] = surface.1[from.triangle as usize].map(|i| surface.0[i as usize]);
        let exact = (closest_point_on_triangle(p, a, b, c).point - p).length();
        assert_eq!(from.signed_distance.abs(), exact);
        let truth = brute_force_closest(&surface.0, &surface.1, p).expect("bf");
        assert!(from.signed_distance.abs() >= truth.signed_distance.abs() - 1e-15);
        if from == h {
            walked += 1;
        }
    }
    assert!(hits > 2500, "{hits}");
    assert!(walked * 2 > hits, "{walked} of {hits}");
    assert_eq!(dph.closest_from(DVec3::NAN, 0), None);
    assert_eq!(dph.closest_from(DVec3::ZERO, surface.1.len() as u32), None);
}

#[test]
fn hit_fields_are_consistent() {
    let surface = icosphere(2, 1.0);
    let band = PrismBand::new(0.1, 0.1).expect("band");
    let dph = Dph::build(&surface.0, &surface.1, band).expect("build");
    let pts = sample_points(&surface, band, 2000, 0, false, 9);
    for p in pts {
        let h = dph.query(p).expect("offset point in band");
        let tri = surface.1[h.triangle as usize].map(|v| surface.0[v as usize]);
        let from_bary =
            tri[0] * h.barycentric[0] + tri[1] * h.barycentric[1] + tri[2] * h.barycentric[2];
        assert!((from_bary - h.point).length() < 1e-12);
        assert!((h.normal.length() - 1.0).abs() < 1e-12);
        assert!(
            (h.normal - face_normal(&surface.0, surface.1[h.triangle as usize])).length() < 1e-12
        );
        assert!(((p - h.point).length() - h.signed_distance.abs()).abs() < 1e-12);
        // Convex sphere: outside iff farther from the centre than the surface point.
        assert_eq!(h.signed_distance > 0.0, p.length() > h.point.length());
    }
}

#[test]
fn closest_point_matches_reference() {
    let mut rng = Rng(10);
    for _ in 0..20_000 {
        let mut r = || {
            DVec3::new(
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
            )
        };
        let (a, b, c, p) = (r(), r(), r(), r() * 2.0);
        let cp = closest_point_on_triangle(p, a, b, c);
        // Reference: projection if inside, else the best of the three segments.
        let n = (b - a).cross(c - a);
        let q = p - n * ((p - a).dot(n) / n.length_squared());
        let inside = [(a, b), (b, c), (c, a)]
            .iter()
            .all(|&(u, v)| (v - u).cross(q - u).dot(n) >= 0.0);
        let seg = |u: DVec3, v: DVec3| {
            let t = ((p - u).dot(v - u) / (v - u).length_squared()).clamp(0.0, 1.0);
            (p - (u + t * (v - u))).length()
        };
        let reference = if inside {
            (p - q).length()
        } else {
            seg(a, b).min(seg(b, c)).min(seg(c, a))
        };
        assert!(((p - cp.point).length() - reference).abs() < 1e-12);
        let w = cp.barycentric;
        assert!((a * w[0] + b * w[1] + c * w[2] - cp.point).length() < 1e-12);
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(w.iter().all(|&x| x >= -1e-12));
    }
    // Degenerate triangle: no panic, distance to the segment.
    let cp = closest_point_on_triangle(DVec3::Y, DVec3::ZERO, DVec3::X, DVec3::X * 2.0);
    assert!(((DVec3::Y - cp.point).length() - 1.0).abs() < 1e-12);
}

#[test]
fn open_single_triangle() {
    let p = vec![DVec3::ZERO, DVec3::X, DVec3::Y];
    let t = vec![[0, 1, 2]];
    let dph = Dph::build(&p, &t, PrismBand::new(0.1, 0.2).expect("band")).expect("build");
    dph.validate().expect("valid");
    assert_eq!(dph.boundary_edge_count(), 3);
    let h = dph
        .query(DVec3::new(0.2, 0.2, 0.05))
        .expect("above the face");
    assert!((h.signed_distance - 0.05).abs() < 1e-15);
    let h = dph
        .query(DVec3::new(0.2, 0.2, -0.15))
        .expect("below the face");
    assert!((h.signed_distance + 0.15).abs() < 1e-15);
    assert!(
        dph.query(DVec3::new(0.2, 0.2, 0.11)).is_none(),
        "beyond the outer cap"
    );
    assert!(
        dph.query(DVec3::new(0.2, 0.2, -0.21)).is_none(),
        "beyond the inner cap"
    );
    assert!(
        dph.query(DVec3::new(-0.01, 0.2, 0.05)).is_none(),
        "beyond a boundary side"
    );
    assert!(dph.query(DVec3::NAN).is_none());
    assert!(dph.query(DVec3::splat(1e300)).is_none());
}

#[test]
fn bad_input_is_an_error() {
    let band = PrismBand::new(0.1, 0.1).expect("band");
    let p = vec![DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::X * 2.0];
    assert!(matches!(
        Dph::build(&p, &[], band),
        Err(DphError::EmptyMesh)
    ));
    assert!(matches!(
        Dph::build(&p, &[[0, 1, 7]], band),
        Err(DphError::IndexOutOfRange {
            triangle: 0,
            vertex: 7,
            len: 4
        })
    ));
    assert!(matches!(
        Dph::build(&p, &[[0, 1, 2], [0, 0, 1]], band),
        Err(DphError::DegenerateTriangle { triangle: 1 })
    ));
    assert!(matches!(
        Dph::build(&p, &[[0, 1, 3]], band),
        Err(DphError::DegenerateTriangle { triangle: 0 })
    ));
    let mut nan = p.clone();
    nan[2].y = f64::NAN;
    assert!(matches!(
        Dph::build(&nan, &[[0, 1, 2]], band),
        Err(DphError::NonFinitePosition { vertex: 2 })
    ));
    for (o, i) in [
        (0.0, 1.0),
        (1.0, -1.0),
        (f64::NAN, 1.0),
        (1.0, f64::INFINITY),
    ] {
        assert!(matches!(
            PrismBand::new(o, i),
            Err(DphError::InvalidBand { .. })
        ));
        assert!(Dph::build(&p, &[[0, 1, 2]], PrismBand { d_out: o, d_in: i }).is_err());
    }

    let (sp, st) = icosphere(1, 1.0);
    let mut dph = Dph::build(&sp, &st, band).expect("build");
    let probe = DVec3::new(0.3, 0.5, 0.85);
    let before = dph.query(probe);
    assert!(before.is_some());
    assert!(matches!(
        dph.refit(&sp[1..]),
        Err(DphError::PositionCountMismatch { .. })
    ));
    let mut bad = sp.clone();
    bad[5].x = f64::INFINITY;
    assert!(matches!(
        dph.refit(&bad),
        Err(DphError::NonFinitePosition { vertex: 5 })
    ));
    let mut flat = sp.clone();
    let [a, b, _] = st[0];
    flat[b as usize] = flat[a as usize];
    assert!(matches!(
        dph.refit(&flat),
        Err(DphError::DegenerateTriangle { .. })
    ));
    // A failed refit leaves the DPH as it was.
    dph.validate().expect("still valid");
    assert_eq!(dph.query(probe), before);
}

#[test]
fn validate_detects_corruption() {
    let (sp, st) = icosphere(1, 1.0);
    let band = PrismBand::new(0.1, 0.1).expect("band");
    let dph = Dph::build(&sp, &st, band).expect("build");
    dph.validate().expect("valid");

    let mut shrunk = dph.clone();
    let (parent, slot) = shrunk
        .nodes
        .iter()
        .enumerate()
        .find_map(|(i, n)| {
            n.child
                .iter()
                .position(|&c| c != NONE && c & LEAF != 0)
                .map(|k| (i, k))
        })
        .expect("a leaf");
    shrunk.nodes[parent].max[0][slot] -= 0.05;
    assert!(shrunk.validate().is_err());

    let mut inner = dph.clone();
    assert_eq!(inner.nodes[0].child[0] & LEAF, 0);
    inner.nodes[0].min[1][0] += 0.05;
    assert!(inner.validate().is_err());

    let mut unused = dph.clone();
    let (i, k) = unused
        .nodes
        .iter()
        .enumerate()
        .find_map(|(i, n)| n.child.iter().position(|&c| c == NONE).map(|k| (i, k)))
        .expect("an unused slot");
    unused.nodes[i].min[0][k] = 0.0;
    unused.nodes[i].max[0][k] = 0.0;
    assert!(unused.validate().is_err());

    let mut dup = dph.clone();
    let t0 = dup.leaves[0].triangle;
    dup.leaves[1].triangle = t0;
    assert!(dup.validate().is_err());

    let mut stale = dph.clone();
    stale.positions[0].x += 0.01;
    assert!(stale.validate().is_err());
}

#[test]
fn sharp_fold_is_clamped_and_valid() {
    // Two triangles folded almost back onto each other (a knife edge of ~2°).
    let eps = 0.02;
    let p = vec![
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(0.0, 1.0, 0.0),
        DVec3::new(-1.0, 0.5, 0.0),
        DVec3::new(-1.0, 0.5, -eps),
    ];
    let t = vec![[0, 1, 2], [1, 0, 3]];
    let band = PrismBand::new(0.1, 0.1).expect("band");
    let dph = Dph::build(&p, &t, band).expect("build");
    dph.validate().expect("valid");
    let b = dph.bounds();
    assert!(
        (b.max - b.min).length() < 3.0,
        "corners must not fly off: {b:?}"
    );
    // A point just beyond the knife edge is found, at its exact distance.
    let q = DVec3::new(0.05, 0.5, 0.0);
    let h = dph.query(q).expect("beyond the knife edge");
    assert!((h.signed_distance.abs() - 0.05).abs() < 1e-9);
}

#[test]
fn traversal_statistics_on_a_cylinder() {
    let surface = icosphere(3, 0.04);
    let band = PrismBand::new(0.005, 0.005).expect("band");
    let dph = Dph::build(&surface.0, &surface.1, band).expect("build");
    let pts = sample_points(&surface, band, 5000, 0, false, 11);
    let (mut a, mut b, mut c) = (0, 0, 0);
    for p in &pts {
        let (x, y, z) = dph.traversal_stats(*p);
        a += x;
        b += y;
        c += z;
    }
    let n = pts.len() as f64;
    println!(
        "[dph stats] per query: {:.1} inner nodes, {:.1} leaf boxes, {:.2} prisms",
        a as f64 / n,
        b as f64 / n,
        c as f64 / n
    );
}

#[test]
fn fused_refit_box_matches_reference_leaf_box() {
    for (surface, band) in [
        (
            icosphere(2, 0.1),
            PrismBand::new(0.005, 0.01).expect("band"),
        ),
        (
            cross_with_slot(),
            PrismBand::new(0.004, 0.004).expect("band"),
        ),
    ] {
        let mut dph = Dph::build(&surface.0, &surface.1, band).expect("build");
        dph.refit(&deform(&surface.0, 0.002, 0.05)).expect("refit");
        for (leaf, bx) in dph.leaves.iter().zip(&dph.leaf_boxes) {
            assert_eq!(*bx, super::refit::leaf_box(leaf, band, dph.tol));
        }
    }
}

#[test]
fn outward_rounding_to_f32() {
    for x in [
        0.0, -0.0, 1e-3, -1e-3, 0.1, -0.7, 1e-45, 3.5e38, -3.5e38, 1e300,
    ] {
        let (lo, hi) = (round_down(x), round_up(x));
        assert!(f64::from(lo) <= x && f64::from(hi) >= x, "{x}: {lo} {hi}");
        assert!(f64::from(hi) - f64::from(lo) <= x.abs() * 1.2e-7 + 3e-45 || x.abs() > 3e38);
    }
}

/// The `f32` packet filter never rejects a slot whose exact `f64` prism test passes, also
/// for points just on the planes (the slack covers the rounding), after a refit too.
#[test]
fn packet_filter_is_conservative() {
    for (surface, band, scale) in [
        (
            icosphere(3, 0.04),
            PrismBand::new(0.005, 0.005).expect("band"),
            1.0,
        ),
        (
            cross_with_slot(),
            PrismBand::new(0.004, 0.004).expect("band"),
            1.0,
        ),
        (
            icosphere(2, 0.1),
            PrismBand::new(0.005, 0.01).expect("band"),
            30.0,
        ),
    ] {
        let positions: Vec<DVec3> = surface.0.iter().map(|&p| p * scale).collect();
        let surface = (positions, surface.1);
        let mut dph = Dph::build(&surface.0, &surface.1, band).expect("build");
        dph.refit(&deform(&surface.0, 0.002, 0.05)).expect("refit");
        let mut pts = sample_points(&surface, band, 3000, 0, false, 5);
        // Points exactly on side planes and caps (the filter's hardest cases).
        let mut rng = Rng(9);
        for leaf in dph.leaves.iter().take(500) {
            let [a, b, c] = leaf.verts;
            let (u, v) = (rng.unit() * 0.5, rng.unit() * 0.5);
            let x = a + u * (b - a) + v * (c - a);
            pts.push(x + band.d_out * leaf.face.normal);
            pts.push(x - band.d_in * leaf.face.normal);
            for side in &leaf.sides {
                pts.push(x - side.eval(x) * side.normal);
            }
        }
        let (caps, tol) = ([band.d_out + dph.tol, band.d_in + dph.tol], dph.tol);
        let o = dph.packet_origin;
        let mut exact_passes = 0;
        for p in &pts {
            let q = [(p.x - o.x) as f32, (p.y - o.y) as f32, (p.z - o.z) as f32];
            for node in &dph.nodes {
                if node.packet == NONE {
                    continue;
                }
                let m = dph.packets[node.packet as usize].contains_mask(q, dph.packet_limits);
                for k in 0..WIDTH {
                    if node.leaf_mask & (1 << k) == 0 {
                        continue;
                    }
                    let leaf = &dph.leaves[(node.child[k] & !LEAF) as usize];
                    let h = leaf.face.eval(*p);
                    let exact = h <= caps[0]
                        && h >= -caps[1]
                        && leaf.sides.iter().all(|s| s.eval(*p) <= tol);
                    if exact {
                        exact_passes += 1;
                        assert!(
                            m & (1 << k) != 0,
                            "filter rejected a containing prism at {p}"
                        );
                    }
                }
            }
        }
        assert!(exact_passes > pts.len() / 2);
    }
}

/// A refit after only a patch of vertices moved recomputes only what depends on them, and
/// leaves the hierarchy bit for bit as recomputing everything would; a refit to the same
/// positions changes nothing, and a bad moved vertex is an error that keeps the state.
#[test]
fn partial_refit_equals_full_refit() {
    partial_refit_equals_full_refit_on(3);
}

/// [`partial_refit_equals_full_refit`] on 5,120 triangles, where the full refit's passes
/// (the leaf slots' node pass among them) run on two threads.
#[test]
fn partial_refit_equals_parallel_full_refit() {
    partial_refit_equals_full_refit_on(4);
}

fn partial_refit_equals_full_refit_on(subdivisions: u32) {
    let (sp, st) = icosphere(subdivisions, 0.1);
    let band = PrismBand::new(0.005, 0.005).expect("band");
    let mut dph = Dph::build(&sp, &st, band).expect("build");
    let state = |d: &Dph| {
        format!(
            "{:?}{:?}{:?}{:?}{:?}{:?}{:?}{:?}{:?}{:?}",
            d.leaves,
            d.leaf_boxes,
            d.nodes,
            d.packets,
            d.root_box,
            d.packet_limits,
            d.face_normals,
            d.edge_dir,
            d.edge_half,
            d.positions
        )
    };
    let wavy = deform(&sp, 0.004, 0.08);
    for round in 0..3 {
        // a cap (x > 0.05: about a quarter of the sphere) moves, the rest stays bit for bit
        let moved: Vec<DVec3> = sp
            .iter()
            .zip(&wavy)
            .map(|(p, w)| {
                if p.x > 0.05 {
                    *p + (*w - *p) * f64::from(round + 1)
                } else {
                    *p
                }
            })
            .collect();
        let mut full = dph.clone();
        dph.refit(&moved).expect("refit");
        assert!(
            2 * dph.marks.faces.len() < st.len() && !dph.marks.faces.is_empty(),
            "partial path: {} of {} faces",
            dph.marks.faces.len(),
            st.len()
        );
        full.positions.copy_from_slice(&moved);
        full.update_geometry(false);
        assert_eq!(state(&dph), state(&full), "round {round}");
        dph.validate().expect("valid");
        let before = state(&dph);
        dph.refit(&moved).expect("same positions");
        assert_eq!(state(&dph), before);
    }
    let mut bad = dph.positions().to_vec();
    let v = (0..bad.len())
        .find(|&i| bad[i].x > 0.05)
        .expect("cap vertex");
    bad[v].y = f64::NAN;
    let before = state(&dph);
    assert!(matches!(
        dph.refit(&bad),
        Err(DphError::NonFinitePosition { vertex }) if vertex == v
    ));
    assert_eq!(state(&dph), before, "kept on error");

    // Non-manifold: two tetrahedra sharing face [0, 1, 2] (listed last, so it is the first
    // face of none of its edges, whose edge records keep only their first face), plus far
    // triangles so that the partial path runs. Moving vertex 2 must refit that face's leaf.
    let mut p = vec![
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(1.0, 0.0, 0.0),
        DVec3::new(0.0, 1.0, 0.0),
        DVec3::new(0.2, 0.2, 1.0),
        DVec3::new(0.2, 0.2, -1.0),
    ];
    let mut t: Vec<[u32; 3]> = vec![
        [0, 1, 3],
        [1, 2, 3],
        [2, 0, 3],
        [1, 0, 4],
        [2, 1, 4],
        [0, 2, 4],
    ];
    for k in 0..20u32 {
        let b = p.len() as u32;
        let o = DVec3::new(10.0 + 2.0 * f64::from(k), 0.0, 0.0);
        p.extend([o, o + DVec3::X, o + DVec3::Y]);
        t.push([b, b + 1, b + 2]);
    }
    t.push([0, 1, 2]);
    let band = PrismBand::new(0.05, 0.05).expect("band");
    let mut dph = Dph::build(&p, &t, band).expect("build");
    let mut full = dph.clone();
    let mut moved = p.clone();
    moved[2].z += 0.05;
    dph.refit(&moved).expect("refit");
    assert!(2 * dph.marks.faces.len() < t.len(), "partial path");
    full.positions.copy_from_slice(&moved);
    full.update_geometry(false);
    assert_eq!(state(&dph), state(&full), "non-manifold face");
}

/// `Dph::vertex_normal` is `vertex_normals` of the refit positions, bit for bit, on a
/// surface with creases (the cross) after a deformation.
#[test]
fn vertex_normal_equals_the_mesh_vertex_normals() {
    let surface = cross_with_slot();
    let band = PrismBand::new(0.004, 0.004).expect("band");
    let mut dph = Dph::build(&surface.0, &surface.1, band).expect("build");
    let moved = deform(&surface.0, 0.002, 0.05);
    dph.refit(&moved).expect("refit");
    let all = snug_numerics::mesh::vertex_normals(&moved, &surface.1);
    for (v, n) in all.iter().enumerate() {
        assert_eq!(
            dph.vertex_normal(v as u32).to_array().map(f64::to_bits),
            n.to_array().map(f64::to_bits),
            "vertex {v}"
        );
    }
}
