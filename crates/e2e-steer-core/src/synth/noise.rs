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
    texels: Vec<f32>,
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
        Self {
            size,
            mask: size - 1,
            texels,
        }
    }

    /// Texture side in texels.
    pub fn size(&self) -> usize {
        self.size
    }

    /// Bilinear sample at texel coordinates (wraps; any finite value).
    #[inline]
    pub fn sample(&self, x: f32, y: f32) -> f32 {
        let (fx, fy) = (x.floor(), y.floor());
        let (tx, ty) = (x - fx, y - fy);
        // two's complement & (size - 1) is rem_euclid for a power of two
        let x0 = (fx as i64 as usize) & self.mask;
        let y0 = (fy as i64 as usize) & self.mask;
        let x1 = (x0 + 1) & self.mask;
        let y1 = (y0 + 1) & self.mask;
        let a = self.texels[y0 * self.size + x0];
        let b = self.texels[y0 * self.size + x1];
        let c = self.texels[y1 * self.size + x0];
        let d = self.texels[y1 * self.size + x1];
        let top = a + (b - a) * tx;
        let bot = c + (d - c) * tx;
        top + (bot - top) * ty
    }

    /// Nearest sample (cheaper; for fine grain).
    #[inline]
    pub fn nearest(&self, x: i64, y: i64) -> f32 {
        let xi = (x as usize) & self.mask;
        let yi = (y as usize) & self.mask;
        self.texels[yi * self.size + xi]
    }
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
        assert_eq!(a.texels, b.texels);
        assert_ne!(a.texels, c.texels);
        assert!(a.texels.iter().all(|v| (0.0..=1.0).contains(v)));
        // wraps: one full period away is the same value
        let s = a.size() as f32;
        assert!((a.sample(3.25, -7.5) - a.sample(3.25 + s, -7.5 + s)).abs() < 1e-5);
    }
}
