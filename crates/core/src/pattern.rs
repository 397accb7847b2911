//! Known patterns for synthetic shoots: a seeded multi-octave value-noise texture (surfaces
//! that stereo can match everywhere) and a box mesh with one UV square per face.

use crate::{Image, Rgb};

/// SplitMix64 (Steele et al. 2014): the lattice values of [`noise_texture`].
fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A `size × size` texture of multi-octave value noise (bilinear lattices of 16, 32, … up to
/// `size` cells that wrap around, amplitude × 0.85 an octave), grey in [0.05, 0.95] with a
/// slight tint. The same `seed` gives the same texture.
pub fn noise_texture(size: usize, seed: u64) -> Image<Rgb> {
    let mut acc = vec![0.0f64; size * size];
    let mut total = 0.0;
    let mut cells = 16usize;
    let mut amp = 1.0;
    let mut octave = 0u64;
    while cells <= size {
        let lattice = |i: usize, j: usize| {
            let h = splitmix(seed ^ (octave << 40) ^ ((i % cells) as u64) << 20 ^ (j % cells) as u64);
            (h >> 11) as f64 / (1u64 << 53) as f64
        };
        for y in 0..size {
            for x in 0..size {
                let fx = x as f64 * cells as f64 / size as f64;
                let fy = y as f64 * cells as f64 / size as f64;
                let (i, j) = (fx.floor() as usize, fy.floor() as usize);
                let (tx, ty) = (fx - i as f64, fy - j as f64);
                let v = lattice(i, j) * (1.0 - tx) * (1.0 - ty)
                    + lattice(i + 1, j) * tx * (1.0 - ty)
                    + lattice(i, j + 1) * (1.0 - tx) * ty
                    + lattice(i + 1, j + 1) * tx * ty;
                acc[y * size + x] += amp * v;
            }
        }
        total += amp;
        amp *= 0.85;
        cells *= 2;
        octave += 1;
    }
    let data = acc
        .iter()
        .map(|v| {
            let g = (0.05 + 0.9 * ((v / total - 0.5) * 2.2 + 0.5).clamp(0.0, 1.0)) as f32;
            Rgb::new(g, g * 0.9 + 0.05, g * 0.8 + 0.08)
        })
        .collect();
    Image { width: size, height: size, data }
}

/// OBJ text of a box of half sizes `half` (x, y, z) standing on z = 0 around the z axis:
/// 24 vertices, two triangles and one full UV square a face, counter-clockwise seen from
/// outside.
pub fn box_obj(half: [f64; 3]) -> String {
    let [hx, hy, hz] = half;
    let (lo, hi) = (0.0, 2.0 * hz);
    let quads: [[[f64; 3]; 4]; 6] = [
        [[-hx, -hy, lo], [hx, -hy, lo], [hx, -hy, hi], [-hx, -hy, hi]],
        [[hx, -hy, lo], [hx, hy, lo], [hx, hy, hi], [hx, -hy, hi]],
        [[hx, hy, lo], [-hx, hy, lo], [-hx, hy, hi], [hx, hy, hi]],
        [[-hx, hy, lo], [-hx, -hy, lo], [-hx, -hy, hi], [-hx, hy, hi]],
        [[-hx, -hy, hi], [hx, -hy, hi], [hx, hy, hi], [-hx, hy, hi]],
        [[-hx, hy, lo], [hx, hy, lo], [hx, -hy, lo], [-hx, -hy, lo]],
    ];
    let uv = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
    let mut text = String::from("# box with one UV square a face\n");
    let mut faces = String::new();
    for (k, q) in quads.iter().enumerate() {
        for (v, t) in q.iter().zip(uv) {
            text.push_str(&format!("v {} {} {}\nvt {} {}\n", v[0], v[1], v[2], t[0], t[1]));
        }
        let b = 4 * k + 1;
        faces.push_str(&format!("f {b}/{b} {}/{} {}/{}\n", b + 1, b + 1, b + 2, b + 2));
        faces.push_str(&format!("f {b}/{b} {}/{} {}/{}\n", b + 2, b + 2, b + 3, b + 3));
    }
    text + &faces
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_seeded_and_spread() {
        let a = noise_texture(64, 7);
        assert_eq!(a.data, noise_texture(64, 7).data);
        assert_ne!(a.data, noise_texture(64, 8).data);
        let (lo, hi) = a.data.iter().fold((1.0f32, 0.0f32), |(l, h), p| (l.min(p.x), h.max(p.x)));
        assert!(lo >= 0.05 && hi <= 0.95 && hi - lo > 0.4, "{lo} {hi}");
    }

    #[test]
    fn box_faces_point_outwards() {
        let text = box_obj([0.1, 0.2, 0.3]);
        let v: Vec<[f64; 3]> = text
            .lines()
            .filter_map(|l| l.strip_prefix("v "))
            .map(|l| {
                let n: Vec<f64> = l.split(' ').map(|x| x.parse().unwrap()).collect();
                [n[0], n[1], n[2]]
            })
            .collect();
        assert_eq!(v.len(), 24);
        let centre = [0.0, 0.0, 0.3];
        let mut volume = 0.0;
        for f in text.lines().filter_map(|l| l.strip_prefix("f ")) {
            let i: Vec<usize> = f.split(' ').map(|c| c.split('/').next().unwrap().parse().unwrap()).collect();
            let p = |k: usize| glam::DVec3::from_array(v[i[k] - 1]) - glam::DVec3::from_array(centre);
            // Signed volume of the tetrahedron with the centre: positive when the face turns
            // counter-clockwise seen from outside.
            let t = p(0).dot(p(1).cross(p(2))) / 6.0;
            assert!(t > 0.0, "face {f} points inwards");
            volume += t;
        }
        assert!((volume - 0.2 * 0.4 * 0.6).abs() < 1e-12, "{volume}");
    }
}
