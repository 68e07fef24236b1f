//! The vector registers' upper state after tract.
//!
//! tract's matrix kernels are hand-written AVX2 / AVX-512 assembly that
//! returns without `vzeroupper`. Until something clears it, every legacy
//! (non-VEX) SSE instruction that follows, which is all the floating-point
//! code of this crate compiled for baseline x86-64 (the HIL renderer, the
//! control law, parts of the pre-processing), carries a dependency on the
//! dirty upper halves: on this machine's Xeon the HIL renderer ran at half
//! speed in a process that also ran the model (docs/hil.md, "Measured
//! figures"). [`clear_upper_state`] is called once after each inference.

/// `vzeroupper` when the CPU has AVX (otherwise there is no upper state).
#[inline]
pub fn clear_upper_state() {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: the CPU supports AVX (checked just above), the only
            // requirement of `vzeroupper`; it changes no memory and no
            // register this code holds (the upper halves are dead here).
            unsafe { zero_upper() }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn zero_upper() {
    std::arch::x86_64::_mm256_zeroupper();
}
