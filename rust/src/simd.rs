//! One CPU-feature detection and one dispatch for the explicit AVX2/FMA kernels.
//!
//! ```text
//!   dispatch(job) = job.with_simd(Avx2Fma)   inside #[target_feature(enable = "avx2,fma")],  if the CPU has both,
//!                   job.with_simd(Scalar)    otherwise.
//! ```
//!
//! A kernel with an explicit AVX2/FMA version is written once, generic over a token
//! `S: Simd` that it takes as an argument; the constant `S::AVX2_FMA` selects the
//! intrinsics at compile time. A value of [`Avx2Fma`] is made only by [`dispatch`], after
//! the CPU check, and only inside a function compiled with both features enabled, so
//! holding one is the proof the `unsafe` intrinsics need, and every `#[inline(always)]`
//! kernel the job reaches is compiled with those features (its intrinsics inline). This is
//! the pattern of `pulp`'s `Arch::dispatch` and `WithSimd` (faer's SIMD layer), written out
//! here instead of taken as a dependency: the kernels of this crate are explicit
//! intrinsics whose order of operations is part of their contract (bit-identical to the
//! scalar loops in [`crate::eig`], differing from them only by the rounding of fused
//! multiply-adds elsewhere), which `pulp`'s portable vector operations would hide, and the
//! dispatch itself is a few lines.
//!
//! The CPU is checked by `std::arch::is_x86_feature_detected!`, which caches its answer;
//! on other architectures every job runs with [`Scalar`].

/// A SIMD token: [`Scalar`], or [`Avx2Fma`] (x86-64 only) when the CPU has AVX2 and FMA.
pub trait Simd: Copy + sealed::Sealed {
    /// Whether the explicit AVX2/FMA kernels may run (a value of the token proves it).
    const AVX2_FMA: bool;
}

/// The portable token: plain loops, no fused multiply-adds unless written out.
#[derive(Debug, Clone, Copy)]
pub struct Scalar;

impl Simd for Scalar {
    const AVX2_FMA: bool = false;
}

/// The AVX2/FMA token; only [`dispatch`] makes one, after detecting both features.
#[cfg(target_arch = "x86_64")]
#[derive(Debug, Clone, Copy)]
pub struct Avx2Fma(());

#[cfg(target_arch = "x86_64")]
impl Simd for Avx2Fma {
    const AVX2_FMA: bool = true;
}

mod sealed {
    pub trait Sealed {}
    impl Sealed for super::Scalar {}
    #[cfg(target_arch = "x86_64")]
    impl Sealed for super::Avx2Fma {}
}

/// A job with a SIMD and a portable instance (see the module docs).
pub trait WithSimd {
    /// What the job returns.
    type Output;
    /// Runs the job with the token `simd`.
    fn with_simd<S: Simd>(self, simd: S) -> Self::Output;
}

/// Whether this CPU runs the AVX2/FMA instances (AVX2 and FMA both detected).
pub fn avx2_fma_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Runs `job` with the best token of this CPU.
#[inline]
pub fn dispatch<W: WithSimd>(job: W) -> W::Output {
    #[cfg(target_arch = "x86_64")]
    if avx2_fma_available() {
        // SAFETY: the CPU supports AVX2 and FMA (checked just above).
        return unsafe { with_avx2_fma(job) };
    }
    job.with_simd(Scalar)
}

/// Runs `job` with the portable token whatever the CPU (parity tests of the kernels).
#[inline]
pub fn scalar<W: WithSimd>(job: W) -> W::Output {
    job.with_simd(Scalar)
}

/// `job` with the AVX2/FMA token, compiled with both features enabled.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn with_avx2_fma<W: WithSimd>(job: W) -> W::Output {
    job.with_simd(Avx2Fma(()))
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Which;

    impl WithSimd for Which {
        type Output = bool;
        fn with_simd<S: Simd>(self, _simd: S) -> bool {
            S::AVX2_FMA
        }
    }

    #[test]
    fn dispatch_follows_the_cpu_and_scalar_forces_the_portable_token() {
        assert_eq!(dispatch(Which), avx2_fma_available());
        assert!(!scalar(Which));
    }
}
