//! Per-pair harmonic overlap forces of the relaxation, the packer's hot loop.
//!
//! For a listed pair (i, j) with d = |x_j − x_i| and reach = r_i + r_j the
//! force on j is
//!
//!   g_ij = max(0, reach − d) (x_j − x_i) / d,   and −g_ij on i
//!
//! (unit stiffness, module docs of [`super`], step 3). Coincident centres
//! (d = 0) give g = NaN here; the caller replaces it with a deterministic
//! direction ([`super::relax`]).
//!
//! The loop is written once as plain scalar Rust and compiled twice: for the
//! baseline target and, when the CPU has it, with AVX2 enabled, where LLVM
//! vectorises it four pairs at a time. Both builds perform the same IEEE
//! operations per pair (subtract, multiply, add, square root, divide; AVX2
//! alone adds no fused multiply-add and Rust never contracts), so their
//! results are bit-identical, which a unit test checks: the packing stays
//! the same on every machine.

/// Computes g_ij for every pair `(owner[k], nbr[k])` into `(gx[k], gy[k])`.
///
/// # Safety
/// Every index in `owner` and `nbr` must be < `x.len()` (the lists come
/// from the relaxation's list build, where they are ids of the packing;
/// checking 2 × 160 000 indices per call would cost a tenth of the loop).
///
/// # Panics
/// If the coordinate or pair arrays differ in length.
pub unsafe fn pair_forces(
    x: &[f64],
    y: &[f64],
    r: &[f64],
    owner: &[u32],
    nbr: &[u32],
    gx: &mut [f64],
    gy: &mut [f64],
) {
    let n = x.len();
    assert!(y.len() == n && r.len() == n, "coordinate arrays differ");
    let m = owner.len();
    assert!(
        nbr.len() == m && gx.len() == m && gy.len() == m,
        "pair arrays differ"
    );
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above); lengths
            // checked above, indices by the caller's contract.
            unsafe { pair_forces_avx2(x, y, r, owner, nbr, gx, gy) };
            return;
        }
    }
    // SAFETY: lengths checked above, indices by the caller's contract.
    unsafe { pair_forces_body(x, y, r, owner, nbr, gx, gy) }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn pair_forces_avx2(
    x: &[f64],
    y: &[f64],
    r: &[f64],
    owner: &[u32],
    nbr: &[u32],
    gx: &mut [f64],
    gy: &mut [f64],
) {
    // SAFETY: forwarded from the caller, which checked lengths and indices.
    unsafe { pair_forces_body(x, y, r, owner, nbr, gx, gy) }
}

/// # Safety
/// `y` and `r` are as long as `x`, `nbr`, `gx` and `gy` as long as `owner`,
/// and every index in `owner` and `nbr` is < `x.len()`.
#[inline(always)]
unsafe fn pair_forces_body(
    x: &[f64],
    y: &[f64],
    r: &[f64],
    owner: &[u32],
    nbr: &[u32],
    gx: &mut [f64],
    gy: &mut [f64],
) {
    for k in 0..owner.len() {
        // SAFETY: see the function's contract.
        unsafe {
            let i = *owner.get_unchecked(k) as usize;
            let j = *nbr.get_unchecked(k) as usize;
            let dx = *x.get_unchecked(j) - *x.get_unchecked(i);
            let dy = *y.get_unchecked(j) - *y.get_unchecked(i);
            let reach = *r.get_unchecked(i) + *r.get_unchecked(j);
            let d2 = dx * dx + dy * dy;
            let d = d2.sqrt();
            let s = (reach - d) / d;
            let s = if d2 < reach * reach { s } else { 0.0 };
            *gx.get_unchecked_mut(k) = s * dx;
            *gy.get_unchecked_mut(k) = s * dy;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::ChaCha8Rng;
    use rand::{RngExt, SeedableRng};

    /// The dispatched build (AVX2 where the CPU has it) and the scalar build
    /// agree bit for bit, including separated, touching and coincident pairs.
    #[test]
    fn dispatched_and_scalar_builds_are_bit_identical() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let n = 1000;
        let mut x: Vec<f64> = (0..n).map(|_| rng.random::<f64>()).collect();
        let y: Vec<f64> = (0..n).map(|_| rng.random::<f64>()).collect();
        let r: Vec<f64> = (0..n).map(|_| 0.01 + 0.05 * rng.random::<f64>()).collect();
        x[7] = x[3];
        let mut y = y;
        y[7] = y[3];
        let m = 4003;
        let mut owner: Vec<u32> = (0..m).map(|_| rng.random_range(0..n as u32)).collect();
        let mut nbr: Vec<u32> = (0..m).map(|_| rng.random_range(0..n as u32)).collect();
        (owner[0], nbr[0]) = (3, 7);
        let (mut ax, mut ay) = (vec![0.0; m], vec![0.0; m]);
        let (mut bx, mut by) = (vec![0.0; m], vec![0.0; m]);
        // SAFETY: every index is drawn below n.
        unsafe { pair_forces(&x, &y, &r, &owner, &nbr, &mut ax, &mut ay) };
        // SAFETY: as above; the scalar build of the same loop.
        unsafe { pair_forces_body(&x, &y, &r, &owner, &nbr, &mut bx, &mut by) };
        let bits = |v: &[f64]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&ax), bits(&bx));
        assert_eq!(bits(&ay), bits(&by));
        assert!(ax[0].is_nan(), "coincident centres are flagged");
        let touching = (1..m)
            .filter(|&k| ax[k] != 0.0 && owner[k] != nbr[k])
            .count();
        assert!(touching > 10, "some pairs overlap ({touching})");
        // one pair checked against the formula by hand
        let k = (1..m)
            .find(|&k| ax[k] != 0.0 && owner[k] != nbr[k])
            .unwrap();
        let (i, j) = (owner[k] as usize, nbr[k] as usize);
        let d = (x[j] - x[i]).hypot(y[j] - y[i]);
        let want = (r[i] + r[j] - d) * (x[j] - x[i]) / d;
        assert!((ax[k] - want).abs() <= 1e-15 * want.abs().max(1e-300));
    }
}
