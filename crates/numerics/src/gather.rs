//! The values of a flat array at an element's vertices, for the hot loops of both engines and
//! the coupling.
//!
//! Write `gather3(x, &tri)`, not `tri.map(|i| x[i as usize])`: for 24-byte values such as
//! `DVec3` the map builds its result through a stack copy whose 16-byte reloads straddle the
//! 24-byte stores, and each such reload stalls store-to-load forwarding. The array literal
//! here stays in registers. The values are the same bits either way; the difference is speed
//! (the skin's whole-object volume over 5,376 faces: 0.037 ms with the literal, 0.157 ms with
//! the map).

/// `[x[e[0]], x[e[1]], x[e[2]]]`.
///
/// # Panics
/// If an index is out of bounds for `x`.
#[inline(always)]
#[must_use]
pub fn gather3<T: Copy>(x: &[T], e: &[u32; 3]) -> [T; 3] {
    [x[e[0] as usize], x[e[1] as usize], x[e[2] as usize]]
}

/// `[x[e[0]], x[e[1]], x[e[2]], x[e[3]]]`.
///
/// # Panics
/// If an index is out of bounds for `x`.
#[inline(always)]
#[must_use]
pub fn gather4<T: Copy>(x: &[T], e: &[u32; 4]) -> [T; 4] {
    [
        x[e[0] as usize],
        x[e[1] as usize],
        x[e[2] as usize],
        x[e[3] as usize],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    #[test]
    fn gathers_equal_the_maps() {
        let x: Vec<DVec3> = (0..7)
            .map(|i| DVec3::new(f64::from(i), 0.5 * f64::from(i), -f64::from(i * i)))
            .collect();
        let tri = [6, 0, 3];
        let tet = [2, 5, 1, 4];
        assert_eq!(gather3(&x, &tri), tri.map(|i| x[i as usize]));
        assert_eq!(gather4(&x, &tet), tet.map(|i| x[i as usize]));
    }

    #[test]
    #[should_panic(expected = "index out of bounds")]
    fn an_index_out_of_range_panics() {
        let _ = gather3(&[1.0, 2.0], &[0, 1, 2]);
    }
}
