//! Deterministic noise for the renderer: a seeded hash and tileable
//! value-noise textures sampled bilinearly with wrap-around (a table lookup
//! per sample, no hashing on the per-pixel path).

/// SplitMix64 finaliser: a well-mixed 64-bit hash.
pub fn hash64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// Uniform f32 in [0, 1) from a hash.
pub fn unit_f32(h: u64) -> f32 {
    (h >> 40) as f32 / (1u64 << 24) as f32
}

/// A square tileable texture of smooth noise in [0, 1], `size` x `size`
/// texels (power of two), made of random lattice values every `cell`
/// texels interpolated with smoothstep.
#[derive(Clone, Debug)]
pub struct NoiseTile {
    size: usize,
    mask: usize,
    /// The texels with one wrapped column and row appended (`size + 1`
    /// texels a row): a bilinear sample reads `[i]`, `[i + 1]`,
    /// `[i + stride]`, `[i + stride + 1]` with no wrap of its own.
    padded: Vec<f32>,
}

impl NoiseTile {
    /// `size` is rounded up to a power of two; `cell` divides it (clamped).
    pub fn new(seed: u64, size: usize, cell: usize) -> Self {
        let size = size.next_power_of_two().max(4);
        let cell = cell.clamp(1, size);
        let lattice_n = size.div_ceil(cell);
        let lattice: Vec<f32> = (0..lattice_n * lattice_n)
            .map(|i| {
                unit_f32(hash64(
                    seed ^ (i as u64).wrapping_mul(0x2545_F491_4F6C_DD1D),
                ))
            })
            .collect();
        let mut texels = vec![0.0f32; size * size];
        for y in 0..size {
            let fy = y as f32 / cell as f32;
            let (y0, ty) = (fy.floor() as usize % lattice_n, smooth(fy.fract()));
            let y1 = (y0 + 1) % lattice_n;
            for x in 0..size {
                let fx = x as f32 / cell as f32;
                let (x0, tx) = (fx.floor() as usize % lattice_n, smooth(fx.fract()));
                let x1 = (x0 + 1) % lattice_n;
                let a = lattice[y0 * lattice_n + x0];
                let b = lattice[y0 * lattice_n + x1];
                let c = lattice[y1 * lattice_n + x0];
                let d = lattice[y1 * lattice_n + x1];
                let top = a + (b - a) * tx;
                let bot = c + (d - c) * tx;
                texels[y * size + x] = top + (bot - top) * ty;
            }
        }
        let stride = size + 1;
        let padded = (0..stride * stride)
            .map(|i| texels[(i / stride % size) * size + i % stride % size])
            .collect();
        Self {
            size,
            mask: size - 1,
            padded,
        }
    }

    /// Texture side in texels.
    pub fn size(&self) -> usize {
        self.size
    }

    /// Bilinear sample at texel coordinates (wraps; any finite value).
    #[inline]
    pub fn sample(&self, x: f32, y: f32) -> f32 {
        let (xi, tx) = floor_split(x);
        let (yi, ty) = floor_split(y);
        // two's complement & (size - 1) is rem_euclid for a power of two
        let x0 = (xi as usize) & self.mask;
        let y0 = (yi as usize) & self.mask;
        let stride = self.size + 1;
        let i = y0 * stride + x0;
        let Some(q) = self.padded.get(i..i + stride + 2) else {
            return 0.0;
        };
        let (a, b) = (q[0], q[1]);
        let (c, d) = (q[stride], q[stride + 1]);
        let top = a + (b - a) * tx;
        let bot = c + (d - c) * tx;
        top + (bot - top) * ty
    }

    /// Nearest sample (cheaper; for fine grain).
    #[inline]
    pub fn nearest(&self, x: i64, y: i64) -> f32 {
        let xi = (x as usize) & self.mask;
        let yi = (y as usize) & self.mask;
        self.texel(xi, yi)
    }

    /// Texel (`x`, `y`), both below `size`.
    fn texel(&self, x: usize, y: usize) -> f32 {
        self.padded
            .get(y * (self.size + 1) + x)
            .copied()
            .unwrap_or(0.0)
    }
}

/// `(floor(x) as i64, x - floor(x))`, exactly as `f32::floor` gives them,
/// without the libm call that `floor` is on baseline x86-64 (no SSE4.1):
/// the truncation towards zero, one less for a negative non-integer. NaN
/// gives `(0, NaN)`, as `x.floor() as i64` and `x - x.floor()` do; the
/// `+ 0.0` turns `-0.0`'s fraction into `+0.0`, as `-0.0 - -0.0` is.
#[inline(always)]
pub fn floor_split(x: f32) -> (i64, f32) {
    let t = x as i64;
    let f = t - i64::from((t as f32) > x);
    (f, (x - f as f32) + 0.0)
}

/// `x.round() as u8` for `x` in [0, 255] (or NaN, which gives 0), without
/// the libm call: the truncation, plus one when the fraction is at least
/// one half (round half away from zero; the fraction is exact).
#[inline(always)]
pub fn round_u8(x: f32) -> u8 {
    let t = x as u8;
    t + u8::from(x - f32::from(t) >= 0.5)
}

fn smooth(t: f32) -> f32 {
    t * t * (3.0 - 2.0 * t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tile_is_deterministic_bounded_and_seeded() {
        let a = NoiseTile::new(7, 64, 8);
        let b = NoiseTile::new(7, 64, 8);
        let c = NoiseTile::new(8, 64, 8);
        assert_eq!(a.padded, b.padded);
        assert_ne!(a.padded, c.padded);
        assert!(a.padded.iter().all(|v| (0.0..=1.0).contains(v)));
        // wraps: one full period away is the same value
        let s = a.size() as f32;
        assert!((a.sample(3.25, -7.5) - a.sample(3.25 + s, -7.5 + s)).abs() < 1e-5);
    }

    /// The sample as it was written before the padded layout and
    /// `floor_split`: `f32::floor` and four masked lookups.
    fn sample_reference(t: &NoiseTile, x: f32, y: f32) -> f32 {
        let (fx, fy) = (x.floor(), y.floor());
        let (tx, ty) = (x - fx, y - fy);
        let x0 = (fx as i64 as usize) & t.mask;
        let y0 = (fy as i64 as usize) & t.mask;
        let x1 = (x0 + 1) & t.mask;
        let y1 = (y0 + 1) & t.mask;
        let a = t.texel(x0, y0);
        let b = t.texel(x1, y0);
        let c = t.texel(x0, y1);
        let d = t.texel(x1, y1);
        let top = a + (b - a) * tx;
        let bot = c + (d - c) * tx;
        top + (bot - top) * ty
    }

    #[test]
    fn sample_is_bit_identical_to_floor_and_masked_lookups() {
        let t = NoiseTile::new(3, 16, 4);
        let mut h = 1u64;
        let mut coords = vec![0.0f32, -0.0, 15.0, 16.0, -16.0, 15.999_999, -1e-7, 1e-7];
        coords.extend([0.5f32, -0.5, 8_388_607.5, -8_388_607.5, 3.0e9, -3.0e9]);
        for _ in 0..20_000 {
            h = hash64(h);
            let mag = [1.0f32, 40.0, 1.0e4, 1.0e7][(h & 3) as usize];
            coords.push((unit_f32(h) - 0.5) * 2.0 * mag);
        }
        for pair in coords.windows(2) {
            let (x, y) = (pair[0], pair[1]);
            assert_eq!(
                t.sample(x, y).to_bits(),
                sample_reference(&t, x, y).to_bits(),
                "({x}, {y})"
            );
        }
    }

    #[test]
    fn floor_split_and_round_u8_match_the_libm_functions() {
        let mut h = 7u64;
        let mut xs = vec![
            0.0f32,
            -0.0,
            0.5,
            -0.5,
            0.499_999_97,
            254.5,
            255.0,
            -1.5,
            f32::NAN,
        ];
        for _ in 0..100_000 {
            h = hash64(h);
            xs.push((unit_f32(h) - 0.25) * 2000.0);
            xs.push(unit_f32(h >> 7) * 255.0);
        }
        for &x in &xs {
            let (i, fr) = floor_split(x);
            assert_eq!(i, x.floor() as i64, "{x}");
            assert_eq!(fr.to_bits(), (x - x.floor()).to_bits(), "{x}");
            if x.is_nan() || (0.0..=255.0).contains(&x) {
                assert_eq!(round_u8(x), x.round() as u8, "{x}");
            }
        }
        // the halves round away from zero
        for k in 0..255u8 {
            assert_eq!(round_u8(f32::from(k) + 0.5), k + 1);
        }
    }
}
