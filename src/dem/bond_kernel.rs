//! The brittle bond law's per-bond forces: the first hot loop of a DEM step.
//!
//! For bond (i, j) with reference unit normal n = (nx, ny), t = (−ny, nx),
//! Δu = u_j − u_i (docs/method.md, section 1):
//!
//!   un = n·Δu,   us = t·Δu − r_i θ_i − r_j θ_j
//!   Fn = kn un,  Fs = ks us
//!   breaks if Fn > σ_t a_c  or  |Fs| > c a_c − Fn tan φ   (tension, then Mohr–Coulomb)
//!   force on i = Fn n + Fs t = (Fn nx − Fs ny, Fn ny + Fs nx), on j its opposite,
//!   moment Fs r on both
//!
//! and with the energy wanted, E = ½ (Fn un + Fs us) per intact bond.
//!
//! The loop is written as branch-free scalar Rust over the bonds held as
//! separate arrays ([`BondArrays`]), and, where the CPU has AVX2, as the same
//! operations on four bonds at a time in AVX2 registers (the scalar loop
//! takes the last len % 4). Both builds do the same IEEE operations per bond
//! (AVX2 alone adds no fused multiply-add and Rust never contracts), so they
//! agree bit for bit, as the packing's pair kernel does; a unit test checks
//! it against the per-bond reference. The loop writes a broken bond's force
//! as zero and flags it; the caller lists the flagged bonds in bond order
//! and sums the energies of the others in bond order. The endpoints' radii
//! r_i, r_j are stored per bond beside its other constants: read in bond
//! order with them, not through the endpoints' indices (two gathered values
//! fewer per bond; about 5 % of the pass in interleaved runs).

use super::engine::BondRt;

/// The bonds' constants as one array per field (the layout the vectorised
/// loop loads four at a time). Private to the engine: its endpoints are
/// checked against the particle count when built and never change.
#[derive(Debug, Clone, Default)]
pub(super) struct BondArrays {
    /// Particle count the endpoints were checked against.
    n: usize,
    i: Vec<u32>,
    j: Vec<u32>,
    nx: Vec<f64>,
    ny: Vec<f64>,
    /// The endpoints' radii r_i, r_j (m): the shear strain's lever arms.
    ri: Vec<f64>,
    rj: Vec<f64>,
    /// Normal and shear stiffness (N/m); 0 once the spring is out.
    kn: Vec<f64>,
    ks: Vec<f64>,
    /// σ_t a_c and c a_c (N); ∞ once the spring is out.
    fn_max: Vec<f64>,
    coh: Vec<f64>,
}

impl BondArrays {
    /// The arrays of `bonds` between particles of radii `r`; panics if an
    /// endpoint is not below `r.len()`.
    pub(super) fn new(bonds: &[BondRt], r: &[f64]) -> BondArrays {
        let n = r.len();
        let mut a = BondArrays {
            n,
            ..Default::default()
        };
        for b in bonds {
            assert!(
                (b.i as usize) < n && (b.j as usize) < n,
                "bond endpoint beyond the particles"
            );
            a.i.push(b.i);
            a.j.push(b.j);
            a.nx.push(b.nx);
            a.ny.push(b.ny);
            a.ri.push(r[b.i as usize]);
            a.rj.push(r[b.j as usize]);
            a.kn.push(b.kn);
            a.ks.push(b.ks);
            a.fn_max.push(b.fn_max);
            a.coh.push(b.coh);
        }
        a
    }

    /// Bond b's constants as its spring-out state in `bonds` has them.
    pub(super) fn set(&mut self, b: usize, bond: &BondRt) {
        self.kn[b] = bond.kn;
        self.ks[b] = bond.ks;
        self.fn_max[b] = bond.fn_max;
        self.coh[b] = bond.coh;
    }

    /// Bonds `start..start + len` (clipped to the end).
    pub(super) fn chunk(&self, start: usize, len: usize) -> BondChunk<'_> {
        BondChunk {
            n: self.n,
            i: &self.i,
            j: &self.j,
            nx: &self.nx,
            ny: &self.ny,
            ri: &self.ri,
            rj: &self.rj,
            kn: &self.kn,
            ks: &self.ks,
            fn_max: &self.fn_max,
            coh: &self.coh,
        }
        .sub(start, len)
    }
}

/// A run of consecutive bonds of a [`BondArrays`].
#[derive(Clone, Copy)]
pub(super) struct BondChunk<'a> {
    n: usize,
    i: &'a [u32],
    j: &'a [u32],
    nx: &'a [f64],
    ny: &'a [f64],
    ri: &'a [f64],
    rj: &'a [f64],
    kn: &'a [f64],
    ks: &'a [f64],
    fn_max: &'a [f64],
    coh: &'a [f64],
}

impl<'a> BondChunk<'a> {
    /// The number of bonds.
    pub(super) fn len(&self) -> usize {
        self.i.len()
    }

    /// Its bonds `start..start + len` (clipped to the end).
    fn sub(self, start: usize, len: usize) -> BondChunk<'a> {
        let r = start..(start + len).min(self.len());
        BondChunk {
            n: self.n,
            i: &self.i[r.clone()],
            j: &self.j[r.clone()],
            nx: &self.nx[r.clone()],
            ny: &self.ny[r.clone()],
            ri: &self.ri[r.clone()],
            rj: &self.rj[r.clone()],
            kn: &self.kn[r.clone()],
            ks: &self.ks[r.clone()],
            fn_max: &self.fn_max[r.clone()],
            coh: &self.coh[r],
        }
    }
}

/// What the loop writes per bond.
pub(super) struct BondOut<'a> {
    /// [Fx, Fy, Fs]: the force on i (j gets −(Fx, Fy)) and the shear force.
    pub(super) force: &'a mut [[f64; 3]],
    /// ½ (Fn un + Fs us), when the energy is wanted (otherwise empty).
    pub(super) energy: &'a mut [f64],
    /// 1 where the bond reached its strength (its force written as zero).
    pub(super) broke: &'a mut [u8],
}

/// Every bond's force of `bonds` into `out`; whether any reached its
/// strength. `E`: also the energies.
///
/// Panics unless `u` holds the particles the bonds were checked against and
/// every array of `out` is as long as `bonds` (`energy` only with `E`).
pub(super) fn bond_forces<const E: bool>(
    bonds: BondChunk<'_>,
    u: &[[f64; 3]],
    tan_phi: f64,
    out: BondOut<'_>,
) -> bool {
    let m = bonds.len();
    assert!(u.len() == bonds.n, "particle arrays differ");
    assert!(out.force.len() == m && out.broke.len() == m && (!E || out.energy.len() == m));
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above); lengths
            // checked above, endpoints below `n` by `BondArrays::new`.
            return unsafe { bond_forces_avx2::<E>(bonds, u, tan_phi, out) };
        }
    }
    // SAFETY: as above.
    unsafe { bond_forces_body::<E>(bonds, u, tan_phi, out) }
}

/// Four bonds at a time in AVX2 registers, the scalar body for the rest:
/// per bond the same IEEE operations in the same order as
/// [`bond_forces_body`] (AVX2 has no fused multiply-add), so the same bits.
/// Written out rather than left to LLVM's vectoriser, which assembled each
/// endpoint's (ux, uy, θ) from three scalar loads and the [f64; 3] forces
/// from lane extracts (28 instructions per bond on the bench specimen, 25
/// here): an endpoint is one masked load and four endpoints one transpose,
/// the forces of four bonds three stores.
///
/// # Safety
/// The CPU supports AVX2; the lengths and endpoints are as
/// [`bond_forces`] checks them.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn bond_forces_avx2<const E: bool>(
    bonds: BondChunk<'_>,
    u: &[[f64; 3]],
    tan_phi: f64,
    out: BondOut<'_>,
) -> bool {
    use std::arch::x86_64::*;
    let m = bonds.len();
    let quads = m / 4;
    let three = _mm256_setr_epi64x(-1, -1, -1, 0);
    let sign = _mm256_set1_pd(-0.0);
    let (tan_phi_v, half) = (_mm256_set1_pd(tan_phi), _mm256_set1_pd(0.5));
    let up = u.as_ptr() as *const f64;
    // (ux, uy, θ) of four particles as the vectors (ux_0..3), (uy_0..3), (θ_0..3)
    let endpoints = |idx: &[u32]| {
        // SAFETY: every endpoint is below u.len() (the caller's contract);
        // the mask reads three f64 of each.
        let p = |k: usize| unsafe {
            _mm256_maskload_pd(up.add(3 * *idx.get_unchecked(k) as usize), three)
        };
        let (p0, p1, p2, p3) = (p(0), p(1), p(2), p(3));
        let (t0, t1) = (_mm256_unpacklo_pd(p0, p1), _mm256_unpackhi_pd(p0, p1));
        let (t2, t3) = (_mm256_unpacklo_pd(p2, p3), _mm256_unpackhi_pd(p2, p3));
        (
            _mm256_permute2f128_pd::<0x20>(t0, t2),
            _mm256_permute2f128_pd::<0x20>(t1, t3),
            _mm256_permute2f128_pd::<0x31>(t0, t2),
        )
    };
    let mut any = _mm256_setzero_pd();
    for q in 0..quads {
        let k = 4 * q;
        // SAFETY: k + 4 <= m, the length of every array of `bonds` and `out`.
        unsafe {
            let ld = |a: &[f64]| _mm256_loadu_pd(a.as_ptr().add(k));
            let (xi, yi, ti) = endpoints(bonds.i.get_unchecked(k..k + 4));
            let (xj, yj, tj) = endpoints(bonds.j.get_unchecked(k..k + 4));
            let (nx, ny) = (ld(bonds.nx), ld(bonds.ny));
            let (dx, dy) = (_mm256_sub_pd(xj, xi), _mm256_sub_pd(yj, yi));
            // un = nx dx + ny dy; us = (−ny) dx + nx dy − ri θi − rj θj
            let un = _mm256_add_pd(_mm256_mul_pd(nx, dx), _mm256_mul_pd(ny, dy));
            let us = _mm256_sub_pd(
                _mm256_sub_pd(
                    _mm256_add_pd(
                        _mm256_mul_pd(_mm256_xor_pd(ny, sign), dx),
                        _mm256_mul_pd(nx, dy),
                    ),
                    _mm256_mul_pd(ld(bonds.ri), ti),
                ),
                _mm256_mul_pd(ld(bonds.rj), tj),
            );
            let f_n = _mm256_mul_pd(ld(bonds.kn), un);
            let f_s = _mm256_mul_pd(ld(bonds.ks), us);
            let broke = _mm256_or_pd(
                _mm256_cmp_pd::<_CMP_GT_OQ>(f_n, ld(bonds.fn_max)),
                _mm256_cmp_pd::<_CMP_GT_OQ>(
                    _mm256_andnot_pd(sign, f_s),
                    _mm256_sub_pd(ld(bonds.coh), _mm256_mul_pd(f_n, tan_phi_v)),
                ),
            );
            any = _mm256_or_pd(any, broke);
            // [f_n nx − f_s ny, f_n ny + f_s nx, f_s], +0 where broken
            let fx = _mm256_andnot_pd(
                broke,
                _mm256_sub_pd(_mm256_mul_pd(f_n, nx), _mm256_mul_pd(f_s, ny)),
            );
            let fy = _mm256_andnot_pd(
                broke,
                _mm256_add_pd(_mm256_mul_pd(f_n, ny), _mm256_mul_pd(f_s, nx)),
            );
            let fs = _mm256_andnot_pd(broke, f_s);
            // four [fx, fy, fs] as three vectors: (x0 y0 s0 x1) (y1 s1 x2 y2) (s2 x3 y3 s3)
            let a = _mm256_unpacklo_pd(fx, fy);
            let d = _mm256_shuffle_pd::<0b1010>(fs, fx);
            let e = _mm256_unpackhi_pd(fy, fs);
            let dst = out.force.as_mut_ptr().add(k) as *mut f64;
            _mm256_storeu_pd(dst, _mm256_permute2f128_pd::<0x20>(a, d));
            _mm256_storeu_pd(dst.add(4), _mm256_permute2f128_pd::<0x30>(e, a));
            _mm256_storeu_pd(dst.add(8), _mm256_permute2f128_pd::<0x31>(d, e));
            if E {
                let energy = _mm256_mul_pd(
                    half,
                    _mm256_add_pd(_mm256_mul_pd(f_n, un), _mm256_mul_pd(f_s, us)),
                );
                _mm256_storeu_pd(out.energy.as_mut_ptr().add(k), energy);
            }
            // the four flags as bytes 0 or 1
            let bits = _mm256_movemask_pd(broke) as u32;
            let bytes = (bits & 1) | (bits & 2) << 7 | (bits & 4) << 14 | (bits & 8) << 21;
            std::ptr::write_unaligned(out.broke.as_mut_ptr().add(k) as *mut u32, bytes);
        }
    }
    let k = 4 * quads;
    let rest = bonds.sub(k, m - k);
    let out = BondOut {
        force: &mut out.force[k..],
        energy: if E { &mut out.energy[k..] } else { out.energy },
        broke: &mut out.broke[k..],
    };
    // SAFETY: forwarded from the caller, for the last m − k bonds.
    let tail = unsafe { bond_forces_body::<E>(rest, u, tan_phi, out) };
    tail | (_mm256_movemask_pd(any) != 0)
}

/// # Safety
/// Every array of `bonds` and `out` is `bonds.len()` long (`energy` only
/// with `E`), `u` is `bonds.n` long and every endpoint is below `bonds.n`.
#[inline(always)]
unsafe fn bond_forces_body<const E: bool>(
    bonds: BondChunk<'_>,
    u: &[[f64; 3]],
    tan_phi: f64,
    out: BondOut<'_>,
) -> bool {
    let BondChunk {
        i: ii,
        j: jj,
        nx,
        ny,
        ri,
        rj,
        kn,
        ks,
        fn_max,
        coh,
        ..
    } = bonds;
    let mut any = 0u8;
    for k in 0..ii.len() {
        // SAFETY: k < len for every array, endpoints < u.len() (the
        // function's contract).
        unsafe {
            let (i, j) = (*ii.get_unchecked(k) as usize, *jj.get_unchecked(k) as usize);
            let (ui, uj) = (*u.get_unchecked(i), *u.get_unchecked(j));
            let (ri, rj) = (*ri.get_unchecked(k), *rj.get_unchecked(k));
            let (nx, ny) = (*nx.get_unchecked(k), *ny.get_unchecked(k));
            let (dx, dy) = (uj[0] - ui[0], uj[1] - ui[1]);
            // docs/method.md, section 1: un = n·Δu, us = t·Δu − ri θi − rj θj
            let un = nx * dx + ny * dy;
            let us = -ny * dx + nx * dy - ri * ui[2] - rj * uj[2];
            let f_n = *kn.get_unchecked(k) * un;
            let f_s = *ks.get_unchecked(k) * us;
            // tension: Fn/a_c > σ_t; shear: |Fs|/a_c > c + σ_n tan φ, σ_n = −Fn/a_c
            let broke = (f_n > *fn_max.get_unchecked(k))
                | (f_s.abs() > *coh.get_unchecked(k) - f_n * tan_phi);
            let f = [f_n * nx - f_s * ny, f_n * ny + f_s * nx, f_s];
            *out.force.get_unchecked_mut(k) = if broke { [0.0; 3] } else { f };
            if E {
                *out.energy.get_unchecked_mut(k) = 0.5 * (f_n * un + f_s * us);
            }
            *out.broke.get_unchecked_mut(k) = broke as u8;
            any |= broke as u8;
        }
    }
    any != 0
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::ChaCha8Rng;
    use rand::{RngExt, SeedableRng};

    fn bond(i: u32, j: u32, angle: f64, strength: f64) -> BondRt {
        BondRt {
            i,
            j,
            nx: angle.cos(),
            ny: angle.sin(),
            kn: 2.0e9,
            ks: 0.8e9,
            fn_max: strength,
            coh: 2.0 * strength,
        }
    }

    /// Forces, energies and flags of `bonds` by the dispatched build, and
    /// by the scalar build of the same loop.
    #[allow(clippy::type_complexity)]
    fn both_builds(
        bonds: &[BondRt],
        u: &[[f64; 3]],
        r: &[f64],
    ) -> [(Vec<[f64; 3]>, Vec<f64>, Vec<u8>, bool); 2] {
        let a = BondArrays::new(bonds, r);
        let m = bonds.len();
        let run = |scalar: bool| {
            let (mut force, mut energy, mut broke) = (vec![[9.0; 3]; m], vec![9.0; m], vec![9; m]);
            let out = BondOut {
                force: &mut force,
                energy: &mut energy,
                broke: &mut broke,
            };
            let any = if scalar {
                // SAFETY: arrays of m bonds, endpoints checked by `new`.
                unsafe { bond_forces_body::<true>(a.chunk(0, m), u, 0.5, out) }
            } else {
                bond_forces::<true>(a.chunk(0, m), u, 0.5, out)
            };
            (force, energy, broke, any)
        };
        [run(false), run(true)]
    }

    /// The dispatched build (AVX2 where the CPU has it) and the scalar build
    /// agree bit for bit, over a chunk that is not a multiple of four long,
    /// with intact, tension-broken and shear-broken bonds.
    #[test]
    fn dispatched_and_scalar_builds_are_bit_identical() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let n = 500;
        let u: Vec<[f64; 3]> = (0..n)
            .map(|_| [0.0; 3].map(|_: f64| 1e-6 * (rng.random::<f64>() - 0.5)))
            .collect();
        let r: Vec<f64> = (0..n).map(|_| 1e-3 * (0.5 + rng.random::<f64>())).collect();
        let bonds: Vec<BondRt> = (0..1023)
            .map(|_| {
                let (i, j) = (rng.random_range(0..n as u32), rng.random_range(0..n as u32));
                bond(i, j, 6.3 * rng.random::<f64>(), 700.0 * rng.random::<f64>())
            })
            .collect();
        let [(fa, ea, ba, anya), (fb, eb, bb, anyb)] = both_builds(&bonds, &u, &r);
        let bits = |v: &[[f64; 3]]| v.iter().flatten().map(|f| f.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&fa), bits(&fb));
        assert_eq!(
            ea.iter().map(|e| e.to_bits()).collect::<Vec<_>>(),
            eb.iter().map(|e| e.to_bits()).collect::<Vec<_>>()
        );
        assert_eq!((ba.clone(), anya), (bb, anyb));
        let broken = ba.iter().filter(|&&b| b == 1).count();
        assert!(
            broken > 50 && broken < 1000,
            "a mix of broken and intact bonds ({broken})"
        );
        for (f, &b) in fa.iter().zip(&ba) {
            assert!(b == 0 || *f == [0.0; 3], "a broken bond's force is zero");
        }
    }

    /// A bond along x stretched by δ pulls i towards j with kn δ, and a
    /// rotation θ of i alone shears it by us = −r_i θ (Fs = ks us, on i along
    /// t): each component against the law written out by hand.
    #[test]
    fn a_stretched_and_a_sheared_bond_give_the_law_by_hand() {
        let r = [1e-3, 2e-3];
        let (d, theta) = (1e-7, 2e-5);
        let u = [[0.0, 0.0, theta], [d, 0.0, 0.0]];
        let b = bond(0, 1, 0.0, 1e9);
        let [(f, e, broke, any), _] = both_builds(&[b], &u, &r);
        let (un, us) = (d, -r[0] * theta);
        let (f_n, f_s) = (b.kn * un, b.ks * us);
        assert_eq!(f[0], [f_n, f_s, f_s]);
        assert_eq!(e[0], 0.5 * (f_n * un + f_s * us));
        assert_eq!((broke[0], any), (0, false));
        // the same bond with a tensile limit below Fn breaks in tension
        let weak = BondRt {
            fn_max: 0.9 * f_n,
            ..b
        };
        let [(f, _, broke, any), _] = both_builds(&[weak], &u, &r);
        assert_eq!((f[0], broke[0], any), ([0.0; 3], 1, true));
    }
}
