//! What the CPU offers the hot loops, detected at run time (so the wheel stays
//! portable: nothing is built for the host).

/// True when the row kernels may use 256-bit vectors (AVX2, detected at run time),
/// unless the environment variable `IFPRS_NO_AVX2` is set (read once per process):
/// then every kernel runs its baseline build, which is how the tests show that the
/// two paths give the same bits (`tests/python/test_reliability.py`). Every AVX2
/// kernel of ifprs performs the same IEEE operations in the same order as its
/// baseline build (no fused multiply-add).
#[inline]
pub fn wide_simd() -> bool {
    static WIDE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *WIDE.get_or_init(|| {
        if std::env::var_os("IFPRS_NO_AVX2").is_some() {
            return false;
        }
        #[cfg(target_arch = "x86_64")]
        {
            std::arch::is_x86_feature_detected!("avx2")
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            false
        }
    })
}
