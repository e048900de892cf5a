//! `tissue_slice.png`: a horizontal cut through the tissue tets, coloured by layer (paper
//! Fig. 1b). The plane `y = const` goes through the mean tet centroid; each tet it crosses
//! leaves a convex polygon (a triangle or a quad), drawn as seen from above with the figure's
//! front (+Z) at the bottom of the picture.

use anyhow::Result;
use glam::{DVec2, DVec3};
use snug_output::Image;
use std::path::Path;

/// Layer colours (0 inner: muscle, 1 outer: subcutis/fat) as 8-bit RGB.
const LAYER_RGB: [[u8; 3]; 2] = [[178, 60, 60], [240, 200, 110]];
const LAYER_NAME: [&str; 2] = ["INNER LAYER (MUSCLE)", "OUTER LAYER (SUBCUTIS)"];

/// The cut polygons of the tets with the plane `y = h`, in (x, z), with their layer.
pub fn cut(x: &[DVec3], tets: &[[u32; 4]], layer: &[u8], h: f64) -> Vec<(Vec<DVec2>, u8)> {
    const EDGES: [(usize, usize); 6] = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)];
    let mut out = Vec::new();
    for (k, t) in tets.iter().enumerate() {
        let p = t.map(|i| x[i as usize]);
        let d = p.map(|q| q.y - h);
        if d.iter().all(|&v| v > 0.0) || d.iter().all(|&v| v <= 0.0) {
            continue;
        }
        let mut pts: Vec<DVec2> = EDGES
            .iter()
            .filter(|&&(a, b)| (d[a] > 0.0) != (d[b] > 0.0))
            .map(|&(a, b)| {
                let s = d[a] / (d[a] - d[b]);
                let q = p[a] + s * (p[b] - p[a]);
                DVec2::new(q.x, q.z)
            })
            .collect();
        if pts.len() < 3 {
            continue;
        }
        let c = pts.iter().copied().sum::<DVec2>() / pts.len() as f64;
        pts.sort_by(|a, b| {
            let (ta, tb) = ((*a - c).to_angle(), (*b - c).to_angle());
            ta.total_cmp(&tb)
        });
        out.push((pts, layer.get(k).copied().unwrap_or(0).min(1)));
    }
    out
}

/// Fills a convex polygon given in pixel coordinates (pixel centres at `i + 0.5`).
fn fill_convex(img: &mut Image, poly: &[DVec2], rgb: [u8; 3]) {
    let (lo, hi) = poly.iter().fold(
        (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)),
        |(l, u), p| (l.min(*p), u.max(*p)),
    );
    let (w, h) = (f64::from(img.width()), f64::from(img.height()));
    let x0 = lo.x.floor().max(0.0) as i64;
    let x1 = hi.x.ceil().min(w) as i64;
    let y0 = lo.y.floor().max(0.0) as i64;
    let y1 = hi.y.ceil().min(h) as i64;
    // orientation-independent inside test: all edge functions of one sign
    let n = poly.len();
    for py in y0..y1 {
        for px in x0..x1 {
            let q = DVec2::new(px as f64 + 0.5, py as f64 + 0.5);
            let (mut pos, mut neg) = (false, false);
            for i in 0..n {
                let (a, b) = (poly[i], poly[(i + 1) % n]);
                let e = (b - a).perp_dot(q - a);
                pos |= e > 0.0;
                neg |= e < 0.0;
            }
            if !(pos && neg) {
                img.set_pixel(px, py, rgb);
            }
        }
    }
}

/// Writes the slice picture; returns the number of cut polygons.
pub fn write_slice(
    path: &Path,
    title: &str,
    x: &[DVec3],
    tets: &[[u32; 4]],
    layer: &[u8],
) -> Result<usize> {
    let size = 800u32;
    let mut img = Image::new(size, size, [1.0, 1.0, 1.0]);
    let h = if tets.is_empty() {
        0.0
    } else {
        tets.iter()
            .map(|t| t.iter().map(|&i| x[i as usize].y).sum::<f64>() / 4.0)
            .sum::<f64>()
            / tets.len() as f64
    };
    let polys = cut(x, tets, layer, h);
    let ink = [20, 20, 20];
    if polys.is_empty() {
        img.draw_text(20, 20, "NO TETS CROSS THE SLICE PLANE", 2, ink);
    } else {
        let (lo, hi) = polys.iter().flat_map(|(p, _)| p.iter()).fold(
            (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)),
            |(l, u), p| (l.min(*p), u.max(*p)),
        );
        let margin = 60.0;
        let span = (hi - lo).max_element().max(1e-6);
        let scale = (f64::from(size) - 2.0 * margin) / span;
        let off = DVec2::splat(f64::from(size) * 0.5) - 0.5 * (lo + hi) * scale;
        for (p, l) in &polys {
            let px: Vec<DVec2> = p.iter().map(|q| *q * scale + off).collect();
            fill_convex(&mut img, &px, LAYER_RGB[*l as usize]);
        }
        // legend, scale bar, orientation
        for (k, (rgb, name)) in LAYER_RGB.iter().zip(LAYER_NAME).enumerate() {
            let y = 12 + 22 * k as i64;
            img.fill_rect(12, y, 16, 16, *rgb);
            img.draw_text(36, y + 1, name, 2, ink);
        }
        let bar_px = (0.05 * scale).round() as u32;
        let by = i64::from(size) - 30;
        img.fill_rect(12, by, bar_px, 4, ink);
        img.draw_text(12, by - 20, "5 CM", 2, ink);
        img.draw_text(i64::from(size) / 2 - 30, by - 20, "FRONT", 2, ink);
        img.draw_text(
            i64::from(size) - 260,
            by - 20,
            &format!("CUT AT Y = {:.3} M", h),
            2,
            ink,
        );
    }
    let img = img.with_title(title);
    crate::output_dir::write_atomic(path, |w| img.write_png(w))?;
    Ok(polys.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tet_cut_through_its_middle_gives_a_quad() {
        let x = [
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(1.0, 0.0, 0.0),
            DVec3::new(0.0, 1.0, 0.0),
            DVec3::new(1.0, 1.0, 1.0),
        ];
        // two below, two above the plane y = 0.5: a quadrilateral
        let p = cut(&x, &[[0, 1, 2, 3]], &[1], 0.5);
        assert_eq!(p.len(), 1);
        assert_eq!(p[0].0.len(), 4);
        assert_eq!(p[0].1, 1);
        // plane above everything: nothing
        assert!(cut(&x, &[[0, 1, 2, 3]], &[0], 2.0).is_empty());
    }
}
