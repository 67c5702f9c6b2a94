//! The particle pass of [`super::engine`]: for each particle, the gather of
//! its bond forces (and contact forces), local and viscous damping, and the
//! leapfrog kick and drift, with the chunk's partial sums of the ledger.
//!
//! For particle p and component k (x, y, θ) with resultant F_k:
//!
//!   F_d = −α |F_k| sign(v_k) − β m_k v_k          (local and viscous damping)
//!   v_k(n+½) = v_k(n−½) + Δt (F_k + F_d) / m_k     (kick)
//!   u_k(n+1) = u_k(n) + Δt v_k(n+½)                (drift)
//!
//! and the damping work is booked in the halves before and after the full
//! step. The loop exists as portable scalar code and, where the CPU has
//! AVX2, as a build that holds (x, y, θ) in one vector; both do the same
//! IEEE operations in the same order (no fused multiply-add), and every
//! chunk's sums are reduced in particle order, so the two agree bit for bit,
//! which the tests below pin. The AVX2 build gathers a particle's bond
//! forces over its padded row ([`super::bond_rows`]): a loop of fixed trip
//! count, the absent bond's −0 adding nothing, so the sum is the CSR row's.

use super::bond_rows::{BondRows, MORE, ROW_PAD};

#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Sums {
    /// Damping work and external work, split into the halves before and after
    /// the full step (v_{n-1/2} → v_n → v_{n+1/2}); the second half is booked
    /// at the next step so that the ledger at step n matches u_n.
    pub(super) damp: [f64; 2],
    pub(super) wext: [f64; 2],
    pub(super) ke: f64,
    pub(super) ke_mid: f64,
    pub(super) fy: [f64; 3],
    pub(super) vmax2: f64,
    pub(super) bad: bool,
}

/// Per-particle constants, laid out so that `inv` read as four values
/// ends in `r` (the AVX2 build loads it so).
#[derive(Debug, Clone, Copy)]
#[repr(C)]
pub(super) struct PStat {
    pub(super) m: [f64; 3],
    pub(super) inv: [f64; 3],
    pub(super) r: f64,
}

/// One chunk's particle state the particle pass updates: displacements,
/// half-step velocities, and (with the history kept) accelerations and
/// damping forces.
pub(super) struct ChunkState<'a> {
    pub(super) u: &'a mut [[f64; 3]],
    pub(super) v: &'a mut [[f64; 3]],
    pub(super) acc: &'a mut [[f64; 3]],
    pub(super) fdamp: &'a mut [[f64; 3]],
}

/// Read-only context of the particle pass.
#[derive(Clone, Copy)]
pub(super) struct PCtx<'a> {
    pub(super) alpha: f64,
    pub(super) beta: f64,
    pub(super) dt: f64,
    pub(super) has_ext: bool,
    pub(super) hist: bool,
    pub(super) measure: bool,
    /// Bond forces, the absent bond's slots of `rows` included.
    pub(super) bf: &'a [[f64; 3]],
    pub(super) rows: &'a BondRows,
    pub(super) pstat: &'a [PStat],
    pub(super) fixed: &'a [u8],
    pub(super) pres: &'a [[f64; 3]],
    pub(super) group: &'a [u8],
    pub(super) ext: &'a [[f64; 3]],
}

/// `ctx.LOOP::<M, H, X>(base, state)` for the context's flags (measure,
/// history, contact forces): one monomorphised loop per flag set, no branch
/// on them per particle.
macro_rules! by_flags {
    ($ctx:expr, $loop:ident, $base:expr, $state:expr) => {
        match ($ctx.measure, $ctx.hist, $ctx.has_ext) {
            (false, false, false) => $ctx.$loop::<false, false, false>($base, $state),
            (false, false, true) => $ctx.$loop::<false, false, true>($base, $state),
            (false, true, false) => $ctx.$loop::<false, true, false>($base, $state),
            (false, true, true) => $ctx.$loop::<false, true, true>($base, $state),
            (true, false, false) => $ctx.$loop::<true, false, false>($base, $state),
            (true, false, true) => $ctx.$loop::<true, false, true>($base, $state),
            (true, true, false) => $ctx.$loop::<true, true, false>($base, $state),
            (true, true, true) => $ctx.$loop::<true, true, true>($base, $state),
        }
    };
}

/// Σ ±(Fx, Fy) and Σ Fs over particle `l`'s bonds in chunk `c` (`sides`
/// the factors of side 0 and 1) as an AVX2 vector (x, y, θ, ·): over the
/// padded row, a loop of fixed trip count, then the rare entries past it
/// (where the row's last entry has [`MORE`]);
/// the CSR row's order, the absent bond's −0 adding nothing. A macro, not a
/// function: an AVX2 function cannot be forced inline, and the call costs
/// more than the loop.
#[cfg(target_arch = "x86_64")]
macro_rules! bond_resultant_avx2 {
    ($c:expr, $l:expr, $sides:expr) => {{
        use std::arch::x86_64::*;
        let (c, l, sides) = (&$c, $l, &$sides);
        let bf = c.bf.as_ptr() as *const f64;
        let add = |f: __m256d, e: u32, q: __m256d| {
            _mm256_add_pd(f, _mm256_mul_pd(sides[(e & 1) as usize], q))
        };
        let sign = sides.as_ptr() as *const u8;
        let mut f = c.padded[l].iter().fold(_mm256_setzero_pd(), |f, &e| {
            // e = 3 bond << 6 | side << 5 (`padded_entry`).
            // SAFETY: a padded entry's bond is at most the absent bond, and
            // `Chunk::new` checked that two slots follow that one, so the
            // four f64 from f64 offset e >> 6 are in `bf`; e & 32 is the
            // byte offset of `sides[side]`.
            let (q, s) = unsafe {
                (
                    _mm256_loadu_pd(bf.add((e >> 6) as usize)),
                    *(sign.add((e & 32) as usize) as *const __m256d),
                )
            };
            _mm256_add_pd(f, _mm256_mul_pd(s, q))
        });
        if c.padded[l][ROW_PAD - 1] & MORE != 0 {
            let three = _mm256_setr_epi64x(-1, -1, -1, 0);
            for &e in &c.row(l)[ROW_PAD..] {
                let q = &c.bf[(e >> 1) as usize];
                // SAFETY: `q` is three readable f64; the mask reads no fourth.
                f = add(f, e, unsafe { _mm256_maskload_pd(q.as_ptr(), three) });
            }
        }
        f
    }};
}

impl PCtx<'_> {
    /// Gather the bond (and contact) forces of particles base.., apply damping,
    /// kick and drift (leapfrog), and return the chunk's partial sums.
    ///
    /// The flags pick one of eight specialised loops (no branch on them per
    /// particle); every loop does the same floating-point operations in the
    /// same order, so the results are bit-identical whichever runs.
    pub(super) fn chunk(&self, base: usize, state: ChunkState<'_>) -> Sums {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports AVX2 (checked just above).
                return unsafe { self.chunk_avx2_flags(base, state) };
            }
        }
        self.chunk_scalar(base, state)
    }

    /// The scalar build, whatever the CPU.
    fn chunk_scalar(&self, base: usize, state: ChunkState<'_>) -> Sums {
        by_flags!(self, chunk_with, base, state)
    }

    /// The AVX2 build, one loop per flag set as [`PCtx::chunk_scalar`].
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn chunk_avx2_flags(&self, base: usize, state: ChunkState<'_>) -> Sums {
        by_flags!(self, chunk_avx2, base, state)
    }

    /// [`PCtx::chunk_with`] with a particle's (x, y, θ) in one AVX2 vector,
    /// the fourth lane zero: per component the same IEEE operations in the
    /// same order (AVX2 alone has no fused multiply-add), the sums added lane
    /// by lane in component order, a particle with a prescribed component by
    /// the scalar body. Hence the scalar build's bits.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline(never)]
    fn chunk_avx2<const M: bool, const H: bool, const X: bool>(
        &self,
        base: usize,
        state: ChunkState<'_>,
    ) -> Sums {
        use std::arch::x86_64::*;
        // the three lanes of an [f64; 3]: masked loads never touch a fourth
        let three = _mm256_setr_epi64x(-1, -1, -1, 0);
        // SAFETY (both): `p` points to three readable / writable f64.
        let load3 = |p: *const f64| unsafe { _mm256_maskload_pd(p, three) };
        let store3 = |p: *mut f64, x: __m256d| unsafe {
            _mm_storeu_pd(p, _mm256_castpd256_pd128(x));
            _mm_store_sd(p.add(2), _mm256_extractf128_pd::<1>(x));
        };
        // SAFETY: a vector of four f64 is four f64.
        let lanes = |x: __m256d| unsafe { std::mem::transmute::<__m256d, [f64; 4]>(x) };
        // An [f64; 3] with another one after it in the same slice: a plain
        // load, its fourth lane the next element's first (never used).
        let load_followed = |x: &[[f64; 3]], i: usize| {
            if i + 1 < x.len() {
                // SAFETY: elements i and i + 1 are in the slice, so the
                // four f64 from element i's start are.
                unsafe { _mm256_loadu_pd(x.as_ptr().add(i) as *const f64) }
            } else {
                load3(x[i].as_ptr())
            }
        };
        let (one, half, zero) = (
            _mm256_set1_pd(1.0),
            _mm256_set1_pd(0.5),
            _mm256_setzero_pd(),
        );
        let (dt, beta) = (_mm256_set1_pd(self.dt), _mm256_set1_pd(self.beta));
        let neg_alpha = _mm256_set1_pd(-self.alpha);
        let sign_bit = _mm256_set1_pd(-0.0);
        // side 0 of a bond gets +(Fx, Fy), side 1 −(Fx, Fy); both get Fs
        let sides = [
            _mm256_setr_pd(1.0, 1.0, 1.0, 0.0),
            _mm256_setr_pd(-1.0, -1.0, 1.0, 0.0),
        ];
        // Σ Fy per group as (fy_0, fy_1, fy_2, 0), see `group_lanes`
        let group_lane = group_lanes();
        let first_three = _mm256_castsi256_pd(three);
        let mut c = Chunk::new(self, base, state, X, H);
        let mut acc = Acc::default();
        let mut fy = zero;
        // 0 in every lane while every checked value is finite, NaN after one
        // that is not (x · 0 is NaN for x = ±∞ or NaN)
        let mut nan = zero;
        let mut vmax2 = _mm_setzero_pd();
        let mut spare = [[0.0; 3]; 2];
        for l in 0..c.n {
            let mut f = bond_resultant_avx2!(c, l, sides);
            // m = (m_x, m_y, I, ·), inv = (1/m_x, 1/m_y, 1/I, r): PStat is repr(C)
            let ps = (&c.pstat[l]) as *const PStat as *const f64;
            // SAFETY: PStat is seven f64 in declaration order.
            let (m, inv) = unsafe { (_mm256_loadu_pd(ps), _mm256_loadu_pd(ps.add(3))) };
            // (1, 1, r, 1): the moment's lever arm
            let lever = _mm256_blend_pd::<0b0100>(one, _mm256_permute4x64_pd::<0xFF>(inv));
            f = _mm256_mul_pd(f, lever);
            if X {
                f = _mm256_add_pd(f, load3(c.ext[l].as_ptr()));
            }
            if c.fixed[l] != 0 {
                let p = c.particle::<H>(l, &mut spare);
                acc = self.prescribed_avx2::<M, H>(acc, p, f, (&mut fy, &mut vmax2));
                continue;
            }
            let vo = load_followed(c.v, l);
            let above = _mm256_and_pd(_mm256_cmp_pd::<_CMP_GT_OQ>(vo, zero), one);
            let below = _mm256_and_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(vo, zero), one);
            let sg = _mm256_sub_pd(above, below);
            let fabs = _mm256_andnot_pd(sign_bit, f);
            // local (Cundall) and viscous damping, then kick and drift
            let fd = _mm256_sub_pd(
                _mm256_mul_pd(_mm256_mul_pd(neg_alpha, fabs), sg),
                _mm256_mul_pd(_mm256_mul_pd(beta, m), vo),
            );
            let a = _mm256_mul_pd(_mm256_add_pd(f, fd), inv);
            let vn = _mm256_add_pd(vo, _mm256_mul_pd(dt, a));
            let un = _mm256_add_pd(load_followed(c.u, l), _mm256_mul_pd(dt, vn));
            store3(c.v[l].as_mut_ptr(), vn);
            store3(c.u[l].as_mut_ptr(), un);
            if H {
                store3(c.acc[l].as_mut_ptr(), a);
                store3(c.fdamp[l].as_mut_ptr(), fd);
            }
            let fd_half = _mm256_mul_pd(fd, half);
            let [d0, d1, d2, _] = lanes(_mm256_mul_pd(_mm256_mul_pd(fd_half, vo), dt));
            acc.damp0 = acc.damp0 - d0 - d1 - d2;
            let [d0, d1, d2, _] = lanes(_mm256_mul_pd(_mm256_mul_pd(fd_half, vn), dt));
            acc.damp1 = acc.damp1 - d0 - d1 - d2;
            if M {
                let m_half = _mm256_mul_pd(half, m);
                let vm = _mm256_mul_pd(half, _mm256_add_pd(vo, vn));
                let [k0, k1, k2, _] = lanes(_mm256_mul_pd(_mm256_mul_pd(m_half, vo), vn));
                acc.ke = acc.ke + k0 + k1 + k2;
                let [k0, k1, k2, _] = lanes(_mm256_mul_pd(_mm256_mul_pd(m_half, vm), vm));
                acc.ke_mid = acc.ke_mid + k0 + k1 + k2;
            }
            // w0 + w1, then max (maxsd keeps its second operand when the first
            // is NaN, as f64::max does; the running max is never NaN)
            let w = _mm256_castpd256_pd128(_mm256_mul_pd(vn, vn));
            vmax2 = _mm_max_sd(_mm_add_sd(w, _mm_unpackhi_pd(w, w)), vmax2);
            let fy_all = _mm256_permute4x64_pd::<0x55>(f);
            let lane = group_lane[GROUP_LANE[c.group[l] as usize] as usize];
            fy = _mm256_add_pd(fy, _mm256_and_pd(fy_all, lane));
            let checked = _mm256_and_pd(_mm256_add_pd(_mm256_add_pd(vn, un), f), first_three);
            nan = _mm256_add_pd(nan, _mm256_mul_pd(checked, zero));
        }
        let [a, b, g, _] = lanes(fy);
        acc.fy = GroupForces(a, b, g);
        acc.vmax2 = _mm_cvtsd_f64(vmax2);
        acc.bad |= _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_UNORD_Q>(nan, nan)) != 0;
        acc.sums()
    }

    /// [`PCtx::particle`] off the AVX2 build's hot path (the few particles
    /// with a prescribed component): the scalar body continues the running
    /// group sums and speed bound that the vector loop keeps in registers.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[cold]
    #[inline(never)]
    fn prescribed_avx2<const M: bool, const H: bool>(
        &self,
        mut acc: Acc,
        p: Particle<'_>,
        f: std::arch::x86_64::__m256d,
        (fy, vmax2): (
            &mut std::arch::x86_64::__m256d,
            &mut std::arch::x86_64::__m128d,
        ),
    ) -> Acc {
        use std::arch::x86_64::*;
        // SAFETY: a vector of four f64 is four f64.
        let lanes = |x: __m256d| unsafe { std::mem::transmute::<__m256d, [f64; 4]>(x) };
        let ([f0, f1, f2, _], [a, b, g, _]) = (lanes(f), lanes(*fy));
        acc.fy = GroupForces(a, b, g);
        acc.vmax2 = _mm_cvtsd_f64(*vmax2);
        acc = self.particle::<M, H>(acc, p, [f0, f1, f2]);
        let GroupForces(a, b, g) = acc.fy;
        *fy = _mm256_setr_pd(a, b, g, 0.0);
        *vmax2 = _mm_set_sd(acc.vmax2);
        acc
    }

    /// [`PCtx::chunk`] for one combination of the flags: `M` measure (kinetic
    /// energies), `H` keep the history (accelerations and damping forces),
    /// `X` add the contact forces. A particle with no prescribed component
    /// (nearly all of them) takes a straight-line path.
    #[inline(never)]
    fn chunk_with<const M: bool, const H: bool, const X: bool>(
        &self,
        base: usize,
        state: ChunkState<'_>,
    ) -> Sums {
        let mut c = Chunk::new(self, base, state, X, H);
        let mut acc = Acc::default();
        let mut spare = [[0.0; 3]; 2];
        for l in 0..c.n {
            let f = resultant::<X>(&c, l);
            acc = self.particle::<M, H>(acc, c.particle::<H>(l, &mut spare), f);
        }
        acc.sums()
    }

    /// One particle's damping, kick and drift from its resultant `f`, with
    /// its terms added to the running sums: the scalar reference of every
    /// build.
    #[inline(always)]
    fn particle<const M: bool, const H: bool>(
        &self,
        mut acc: Acc,
        p: Particle<'_>,
        f: [f64; 3],
    ) -> Acc {
        let (alpha, beta, dt) = (self.alpha, self.beta, self.dt);
        let Particle {
            ps,
            fixed: fl,
            group,
            pres,
            u,
            v,
            acc: ac,
            fdamp: dc,
        } = p;
        let (im, ms) = (&ps.inv, &ps.m);
        let mut chk = 0.0f64;
        for k in 0..3 {
            let vo = v[k];
            let vn;
            // `fl != 0` first: one test per particle on the common path
            if fl != 0 && fl & (1 << k) != 0 {
                vn = prescribed(&mut acc.wext, pres[k], f[k], vo, dt);
                if H {
                    ac[k] = 0.0;
                    dc[k] = 0.0;
                }
            } else {
                let sg = (vo > 0.0) as i32 as f64 - (vo < 0.0) as i32 as f64;
                // local (Cundall) and viscous damping
                let fd = -alpha * f[k].abs() * sg - beta * ms[k] * vo;
                let a = (f[k] + fd) * im[k];
                vn = vo + dt * a;
                acc.damp0 -= fd * 0.5 * vo * dt;
                acc.damp1 -= fd * 0.5 * vn * dt;
                if M {
                    let vm = 0.5 * (vo + vn);
                    acc.ke += 0.5 * ms[k] * vo * vn;
                    acc.ke_mid += 0.5 * ms[k] * vm * vm;
                }
                if H {
                    ac[k] = a;
                    dc[k] = fd;
                }
            }
            v[k] = vn;
            u[k] += dt * vn;
            // 0 for a finite value, NaN otherwise; checked once per particle
            chk += (vn + u[k] + f[k]) * 0.0;
        }
        acc.vmax2 = acc.vmax2.max(v[0] * v[0] + v[1] * v[1]);
        acc.fy = acc.fy.add(group, f[1]);
        acc.bad |= chk.is_nan();
        acc
    }
}

/// The chunk's own ranges of the particle arrays, so the loops index
/// without bound checks. `acc` and `fdamp` are empty without the history,
/// `ext` without contact forces.
struct Chunk<'a> {
    n: usize,
    off: &'a [u32],
    ent: &'a [u32],
    padded: &'a [[u32; ROW_PAD]],
    bf: &'a [[f64; 3]],
    pstat: &'a [PStat],
    fixed: &'a [u8],
    group: &'a [u8],
    pres: &'a [[f64; 3]],
    ext: &'a [[f64; 3]],
    u: &'a mut [[f64; 3]],
    v: &'a mut [[f64; 3]],
    acc: &'a mut [[f64; 3]],
    fdamp: &'a mut [[f64; 3]],
}

impl<'a> Chunk<'a> {
    /// Inlined, so that the loops see every range as `n` long and index
    /// them without bound checks.
    #[inline(always)]
    fn new(ctx: &PCtx<'a>, base: usize, state: ChunkState<'a>, ext: bool, hist: bool) -> Self {
        let ChunkState { u, v, acc, fdamp } = state;
        let n = u.len().min(v.len());
        let (acc, fdamp) = if hist {
            (&mut acc[..n], &mut fdamp[..n])
        } else {
            (&mut [][..], &mut [][..])
        };
        let (off, ent) = ctx.rows.csr();
        assert!(
            ctx.bf.len() >= ctx.rows.absent() + 2,
            "bond forces without the absent bond's slots"
        );
        Chunk {
            n,
            off: &off[base..=base + n],
            ent,
            padded: &ctx.rows.padded()[base..base + n],
            bf: ctx.bf,
            pstat: &ctx.pstat[base..base + n],
            fixed: &ctx.fixed[base..base + n],
            group: &ctx.group[base..base + n],
            pres: &ctx.pres[base..base + n],
            ext: if ext {
                &ctx.ext[base..base + n]
            } else {
                &[][..]
            },
            u: &mut u[..n],
            v: &mut v[..n],
            acc,
            fdamp,
        }
    }

    /// Particle l's state and constants; without the history (`H` false) its
    /// acceleration and damping force go to `spare`.
    #[inline(always)]
    fn particle<'s, const H: bool>(
        &'s mut self,
        l: usize,
        spare: &'s mut [[f64; 3]; 2],
    ) -> Particle<'s> {
        let [sa, sd] = spare;
        let (acc, fdamp) = if H {
            (&mut self.acc[l], &mut self.fdamp[l])
        } else {
            (sa, sd)
        };
        Particle {
            ps: &self.pstat[l],
            fixed: self.fixed[l],
            group: self.group[l],
            pres: &self.pres[l],
            u: &mut self.u[l],
            v: &mut self.v[l],
            acc,
            fdamp,
        }
    }

    /// Particle l's CSR row (`bond << 1 | side`).
    #[inline(always)]
    fn row(&self, l: usize) -> &'a [u32] {
        &self.ent[self.off[l] as usize..self.off[l + 1] as usize]
    }
}

/// One particle's view for [`PCtx::particle`].
struct Particle<'a> {
    ps: &'a PStat,
    fixed: u8,
    group: u8,
    pres: &'a [f64; 3],
    u: &'a mut [f64; 3],
    v: &'a mut [f64; 3],
    acc: &'a mut [f64; 3],
    fdamp: &'a mut [f64; 3],
}

/// The running sums of a chunk's loop: what [`Sums`] reports, with the
/// accumulators every particle touches as separate values (registers) and
/// the group forces summed one addition per particle.
#[derive(Clone, Copy, Default)]
struct Acc {
    damp0: f64,
    damp1: f64,
    wext: [f64; 2],
    ke: f64,
    ke_mid: f64,
    vmax2: f64,
    fy: GroupForces,
    bad: bool,
}

impl Acc {
    fn sums(self) -> Sums {
        let GroupForces(fy0, fy1, fy2) = self.fy;
        Sums {
            damp: [self.damp0, self.damp1],
            wext: self.wext,
            ke: self.ke,
            ke_mid: self.ke_mid,
            vmax2: self.vmax2,
            fy: [fy0, fy1, fy2],
            bad: self.bad,
        }
    }
}

/// Σ Fy per particle group (bottom, top, rest) as three fields, so that the
/// sums stay in registers.
#[derive(Clone, Copy, Default)]
struct GroupForces(f64, f64, f64);

impl GroupForces {
    /// The same single addition as `fy[group % 3] += f`.
    #[inline(always)]
    fn add(self, group: u8, f: f64) -> Self {
        let GroupForces(a, b, c) = self;
        match group % 3 {
            0 => GroupForces(a + f, b, c),
            1 => GroupForces(a, b + f, c),
            _ => GroupForces(a, b, c + f),
        }
    }
}

/// Particle l's resultant: bond forces, the moment's lever arm, contact
/// forces (with `X`).
#[inline(always)]
fn resultant<const X: bool>(c: &Chunk<'_>, l: usize) -> [f64; 3] {
    let mut f = gather_bond_forces(c.row(l), c.bf);
    f[2] *= c.pstat[l].r;
    if X {
        let e = &c.ext[l];
        f[0] += e[0];
        f[1] += e[1];
        f[2] += e[2];
    }
    f
}

/// The bond forces on one particle, `row` its CSR entries (`bond << 1 |
/// side`): Σ ±(Fx, Fy) and Σ Fs (the moment's factor, times r by the caller).
#[inline(always)]
fn gather_bond_forces(row: &[u32], bf: &[[f64; 3]]) -> [f64; 3] {
    let mut f = [0.0f64; 3];
    for &e in row {
        let q = bf[(e >> 1) as usize];
        // side 0 (bond's i) gets +F, side 1 gets −F (branch-free)
        let sg = 1.0 - 2.0 * (e & 1) as f64;
        f[0] += sg * q[0];
        f[1] += sg * q[1];
        f[2] += q[2];
    }
    f
}

/// `group % 3` for every u8 group: one load instead of a division by three.
const GROUP_LANE: [u8; 256] = {
    let mut t = [0u8; 256];
    let mut g = 0;
    while g < 256 {
        t[g] = (g % 3) as u8;
        g += 1;
    }
    t
};

/// The masks of lanes 0, 1 and 2, by which a particle adds its Fy to its
/// group's lane of a running (fy_0, fy_1, fy_2, 0) and +0 to the others. A
/// lane that starts at +0 is never −0 (x + y is −0 only when both are), so
/// adding +0 leaves it as it is: the scalar sums bit for bit.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn group_lanes() -> [std::arch::x86_64::__m256d; 3] {
    use std::arch::x86_64::*;
    [
        _mm256_castsi256_pd(_mm256_setr_epi64x(-1, 0, 0, 0)),
        _mm256_castsi256_pd(_mm256_setr_epi64x(0, -1, 0, 0)),
        _mm256_castsi256_pd(_mm256_setr_epi64x(0, 0, -1, 0)),
    ]
}

/// A prescribed velocity component: `vn`, with the work the reaction −f does
/// on the motion booked in `wext` (halves before and after the full step).
#[cold]
#[inline(never)]
fn prescribed(wext: &mut [f64; 2], vn: f64, f: f64, vo: f64, dt: f64) -> f64 {
    wext[0] -= f * 0.5 * vo * dt;
    wext[1] -= f * 0.5 * vn * dt;
    vn
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The particle pass as one generic loop with the flags tested per
    /// component: what the specialised loops replaced, kept as their
    /// reference.
    fn reference_chunk(ctx: &PCtx<'_>, base: usize, st: ChunkState<'_>) -> Sums {
        let (uc, vc, ac, dc) = (st.u, st.v, st.acc, st.fdamp);
        let (alpha, beta, dt) = (ctx.alpha, ctx.beta, ctx.dt);
        let mut s = Sums::default();
        let (mut damp0, mut damp1, mut w0, mut w1) = (0.0, 0.0, 0.0, 0.0);
        let (mut ke, mut ke_mid, mut vmax2) = (0.0, 0.0, 0.0f64);
        let mut fy = [0.0f64; 3];
        let mut bad = false;
        for l in 0..uc.len().min(vc.len()) {
            let p = base + l;
            let mut f = [0.0f64; 3];
            for &e in ctx.rows.row(p) {
                let q = ctx.bf[(e >> 1) as usize];
                let sg = 1.0 - 2.0 * (e & 1) as f64;
                f[0] += sg * q[0];
                f[1] += sg * q[1];
                f[2] += q[2];
            }
            let ps = &ctx.pstat[p];
            f[2] *= ps.r;
            if ctx.has_ext {
                for (fk, ek) in f.iter_mut().zip(ctx.ext[p]) {
                    *fk += ek;
                }
            }
            let fl = ctx.fixed[p];
            let mut chk = 0.0f64;
            for k in 0..3 {
                let vo = vc[l][k];
                let vn;
                if fl & (1 << k) != 0 {
                    vn = ctx.pres[p][k];
                    w0 -= f[k] * 0.5 * vo * dt;
                    w1 -= f[k] * 0.5 * vn * dt;
                    if ctx.hist {
                        ac[l][k] = 0.0;
                        dc[l][k] = 0.0;
                    }
                } else {
                    let sg = (vo > 0.0) as i32 as f64 - (vo < 0.0) as i32 as f64;
                    let fd = -alpha * f[k].abs() * sg - beta * ps.m[k] * vo;
                    let a = (f[k] + fd) * ps.inv[k];
                    vn = vo + dt * a;
                    let vm = 0.5 * (vo + vn);
                    damp0 -= fd * 0.5 * vo * dt;
                    damp1 -= fd * 0.5 * vn * dt;
                    if ctx.measure {
                        ke += 0.5 * ps.m[k] * vo * vn;
                        ke_mid += 0.5 * ps.m[k] * vm * vm;
                    }
                    if ctx.hist {
                        ac[l][k] = a;
                        dc[l][k] = fd;
                    }
                }
                vc[l][k] = vn;
                uc[l][k] += dt * vn;
                chk += (vn + uc[l][k] + f[k]) * 0.0;
            }
            vmax2 = vmax2.max(vc[l][0] * vc[l][0] + vc[l][1] * vc[l][1]);
            fy[ctx.group[p] as usize % 3] += f[1];
            bad |= chk.is_nan();
        }
        s.damp = [damp0, damp1];
        s.wext = [w0, w1];
        (s.ke, s.ke_mid, s.vmax2, s.fy, s.bad) = (ke, ke_mid, vmax2, fy, bad);
        s
    }

    #[derive(Clone, Copy)]
    enum Build {
        /// What the engine runs (AVX2 where the CPU has it).
        Dispatched,
        Scalar,
        Reference,
    }

    fn bits(s: &Sums) -> Vec<u64> {
        let mut b: Vec<u64> = s.damp.iter().chain(&s.wext).map(|x| x.to_bits()).collect();
        b.extend([s.ke, s.ke_mid, s.vmax2].map(f64::to_bits));
        b.extend(s.fy.map(f64::to_bits));
        b.push(s.bad as u64);
        b
    }

    #[test]
    fn the_specialised_and_avx2_particle_loops_give_the_generic_loops_bits() {
        // a small linear congruential generator: reproducible, no dependency
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut rnd = move || {
            seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let (n, nb) = (300usize, 500usize);
        let mut signed = |scale: f64| (rnd() - 0.5) * scale;
        let mut bf: Vec<[f64; 3]> = (0..nb)
            .map(|b| {
                if b % 7 == 0 {
                    [0.0; 3] // a broken bond's zero force
                } else {
                    [signed(2e3), signed(2e3), signed(5e2)]
                }
            })
            .collect();
        // the absent bond's slots, as `BondRows::force_slots` makes them
        bf.extend([[-0.0; 3]; 2]);
        let mut off = vec![0u32];
        let mut ent = Vec::new();
        // 0 to 9 bonds per particle: padded rows full, short and overflowing
        for p in 0..n {
            for k in 0..(p * 7 + 3) % 10 {
                ent.push((((p * 31 + k * 17) % nb) as u32) << 1 | (k as u32 & 1));
            }
            off.push(ent.len() as u32);
        }
        let mut rnd2 = {
            let mut s = 0x9e37_79b9_7f4a_7c15u64;
            move || {
                s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
                (s >> 11) as f64 / (1u64 << 53) as f64
            }
        };
        let pstat: Vec<PStat> = (0..n)
            .map(|_| {
                let (m, i) = (1e-6 * (1.0 + rnd2()), 1e-13 * (1.0 + rnd2()));
                PStat {
                    m: [m, m, i],
                    inv: [1.0 / m, 1.0 / m, 1.0 / i],
                    r: 3e-4 * (1.0 + rnd2()),
                }
            })
            .collect();
        let fixed: Vec<u8> = (0..n)
            .map(|p| if p % 11 == 0 { (p % 8) as u8 } else { 0 })
            .collect();
        let pres: Vec<[f64; 3]> = (0..n).map(|_| [rnd2() - 0.5, 0.05, 0.0]).collect();
        let group: Vec<u8> = (0..n).map(|p| (p % 5) as u8).collect();
        let ext: Vec<[f64; 3]> = (0..n).map(|_| [rnd2() - 0.5, rnd2() - 0.5, 0.0]).collect();
        let u0: Vec<[f64; 3]> = (0..n)
            .map(|_| [rnd2() * 1e-6, rnd2() * 1e-6, 0.0])
            .collect();
        // some velocity components exactly zero (the damping's sign is 0)
        let v0: Vec<[f64; 3]> = (0..n)
            .map(|p| {
                let z = if p % 13 == 0 { 0.0 } else { 1.0 };
                [z * (rnd2() - 0.5), rnd2() - 0.5, z * (rnd2() - 0.5) * 1e2]
            })
            .collect();
        let rows = BondRows::from_csr(off, ent, nb);
        for flags in 0..8u8 {
            let ctx = PCtx {
                alpha: 0.7,
                beta: 0.05,
                dt: 4e-8,
                measure: flags & 1 != 0,
                hist: flags & 2 != 0,
                has_ext: flags & 4 != 0,
                bf: &bf,
                rows: &rows,
                pstat: &pstat,
                fixed: &fixed,
                pres: &pres,
                group: &group,
                ext: &ext,
            };
            // two chunks, the second starting mid-array, as the pass splits
            let run = |build: Build| {
                let (mut u, mut v) = (u0.clone(), v0.clone());
                let (mut a, mut d) = (vec![[7.0; 3]; n], vec![[7.0; 3]; n]);
                let mut sums = Vec::new();
                let split = 137;
                let (u1, u2) = u.split_at_mut(split);
                let (v1, v2) = v.split_at_mut(split);
                let (a1, a2) = a.split_at_mut(split);
                let (d1, d2) = d.split_at_mut(split);
                for (base, u, v, acc, fdamp) in [(0, u1, v1, a1, d1), (split, u2, v2, a2, d2)] {
                    let st = ChunkState { u, v, acc, fdamp };
                    let s = match build {
                        Build::Dispatched => ctx.chunk(base, st),
                        Build::Scalar => ctx.chunk_scalar(base, st),
                        Build::Reference => reference_chunk(&ctx, base, st),
                    };
                    sums.extend(bits(&s));
                }
                let flat = |x: &[[f64; 3]]| -> Vec<u64> {
                    x.iter().flatten().map(|v| v.to_bits()).collect()
                };
                (sums, flat(&u), flat(&v), flat(&a), flat(&d))
            };
            let reference = run(Build::Reference);
            assert_eq!(run(Build::Scalar), reference, "scalar, flags {flags:03b}");
            assert_eq!(
                run(Build::Dispatched),
                reference,
                "dispatched, flags {flags:03b}"
            );
        }
    }

    /// An infinite bond force (a blown-up step) is reported as `bad` by the
    /// scalar and the dispatched build alike, on the particle's own chunk.
    #[test]
    fn a_non_finite_bond_force_is_flagged_by_every_build() {
        let bf = vec![
            [1.0, 2.0, 3.0],
            [f64::INFINITY, 0.0, 0.0],
            [-0.0; 3],
            [-0.0; 3],
        ];
        // particle 0 holds bond 0 (side 0), particle 1 bond 1 (side 1)
        let rows = BondRows::from_csr(vec![0u32, 1, 2], vec![0u32, 1 << 1 | 1], 2);
        let pstat = vec![
            PStat {
                m: [1.0, 1.0, 0.1],
                inv: [1.0, 1.0, 10.0],
                r: 0.5,
            };
            2
        ];
        let (fixed, group) = (vec![0u8; 2], vec![2u8; 2]);
        let (pres, ext) = (vec![[0.0; 3]; 2], vec![[0.0; 3]; 2]);
        let ctx = PCtx {
            alpha: 0.7,
            beta: 0.0,
            dt: 1e-3,
            measure: true,
            hist: false,
            has_ext: false,
            bf: &bf,
            rows: &rows,
            pstat: &pstat,
            fixed: &fixed,
            pres: &pres,
            group: &group,
            ext: &ext,
        };
        for dispatched in [false, true] {
            let flags: Vec<bool> = (0..2)
                .map(|p| {
                    let (mut u, mut v) = ([[0.0; 3]], [[0.1, -0.1, 0.0]]);
                    let st = ChunkState {
                        u: &mut u,
                        v: &mut v,
                        acc: &mut [],
                        fdamp: &mut [],
                    };
                    let s = if dispatched {
                        ctx.chunk(p, st)
                    } else {
                        ctx.chunk_scalar(p, st)
                    };
                    s.bad
                })
                .collect();
            assert_eq!(flags, [false, true], "dispatched {dispatched}");
        }
    }
}
