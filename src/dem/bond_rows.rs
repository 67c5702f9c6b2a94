//! Which bonds act on each particle: the engine's particle → bond adjacency,
//! as a CSR list and as fixed-width rows for the particle pass.
//!
//! Entry `bond << 1 | side` says that particle p is side 0 (the bond's i,
//! which gets +F) or side 1 (its j, which gets −F) of `bond`. The CSR list
//! holds every particle's entries in bond order. The padded rows hold the
//! first [`ROW_PAD`] of them and then, for a particle with fewer bonds, the
//! entry of an *absent bond*: the force slot [`BondRows::absent`], one past
//! the last bond, which the engine keeps at −0.
//!
//! A padded entry is kept ready for the load it feeds: [`padded_entry`]
//! holds the bond's f64 offset in the force array (3 × bond) and its side
//! as the byte offset (0 or 32) of the side's sign vector, so the gather
//! shifts once and masks once per entry (the CSR entry would take a shift,
//! a multiply by three, a mask and another shift).
//!
//! Why pad: a loop over a variable number of bonds per particle (3 to 7 in a
//! random packing) ends with a branch the CPU cannot predict, about one
//! misprediction per particle; a row of fixed width is a loop of fixed trip
//! count. Adding the absent bond's −0 changes nothing, bit for bit, since
//! x + (−0) = x for every x (IEEE 754, round to nearest), so the padded sum
//! is the CSR sum of the same entries in the same order.

/// Entries per padded row: a random packing's particles have 3–7 bonds
/// (98.7 % at most six on the 13 097-disk bench specimen); the entries past
/// the sixth are read from the CSR list.
pub(super) const ROW_PAD: usize = 6;

/// A padded entry: `3 bond << 6 | side << 5` for CSR entry `bond << 1 | side`.
pub(super) const fn padded_entry(e: u32) -> u32 {
    (3 * (e >> 1)) << 6 | (e & 1) << 5
}

/// Set in the last entry of a padded row whose particle has more than
/// [`ROW_PAD`] bonds (the bit the gather's shift and mask ignore), so that
/// the loop reads the CSR offsets only for those few particles.
pub(super) const MORE: u32 = 1;

/// The bonds a padded entry can name: 3 × bond << 6 fits in 32 bits (and the
/// absent bond is one more).
pub(super) const MAX_BONDS: usize = (u32::MAX as usize >> 6) / 3 - 1;

/// The particle → bond adjacency, built once from the bond list (bonds are
/// never removed: a broken bond's force slot holds zero).
#[derive(Debug, Clone)]
pub(super) struct BondRows {
    /// CSR offsets: particle p's entries are `ent[off[p]..off[p + 1]]`.
    off: Vec<u32>,
    ent: Vec<u32>,
    /// The first [`ROW_PAD`] entries per particle, the absent bond's after,
    /// each as [`padded_entry`] has it.
    padded: Vec<[u32; ROW_PAD]>,
    /// The absent bond's slot: the bond count.
    absent: u32,
}

impl BondRows {
    /// The adjacency of `n` particles joined by `bonds` `(i, j)`.
    pub(super) fn new(n: usize, bonds: impl ExactSizeIterator<Item = (u32, u32)> + Clone) -> Self {
        let nb = bonds.len();
        let mut off = vec![0u32; n + 1];
        for (i, j) in bonds.clone() {
            off[i as usize + 1] += 1;
            off[j as usize + 1] += 1;
        }
        for k in 0..n {
            off[k + 1] += off[k];
        }
        let mut fill = off.clone();
        let mut ent = vec![0u32; 2 * nb];
        for (b, (i, j)) in bonds.enumerate() {
            for (side, p) in [(0u32, i), (1u32, j)] {
                let s = &mut fill[p as usize];
                ent[*s as usize] = ((b as u32) << 1) | side;
                *s += 1;
            }
        }
        Self::from_csr(off, ent, nb)
    }

    /// The adjacency from its CSR list (`off` of n + 1 offsets, entries
    /// `bond << 1 | side`) over `nb` bonds.
    ///
    /// # Panics
    /// If an entry names a bond ≥ `nb`, the offsets do not span `ent`, or
    /// `nb` exceeds [`MAX_BONDS`]: the particle pass relies on every padded
    /// entry being at most the absent bond.
    pub(super) fn from_csr(off: Vec<u32>, ent: Vec<u32>, nb: usize) -> Self {
        assert!(
            nb <= MAX_BONDS,
            "{nb} bonds: the particle pass addresses at most {MAX_BONDS}"
        );
        assert!(
            off.first() == Some(&0)
                && off.last() == Some(&(ent.len() as u32))
                && off.windows(2).all(|w| w[0] <= w[1]),
            "CSR offsets do not span the entries"
        );
        assert!(
            ent.iter().all(|&e| ((e >> 1) as usize) < nb),
            "a CSR entry names a bond past the last"
        );
        let n = off.len() - 1;
        let absent = nb as u32;
        let padded = (0..n)
            .map(|p| {
                let mut row = [padded_entry(absent << 1); ROW_PAD];
                let own = &ent[off[p] as usize..off[p + 1] as usize];
                for (slot, &e) in row.iter_mut().zip(own) {
                    *slot = padded_entry(e);
                }
                if own.len() > ROW_PAD {
                    row[ROW_PAD - 1] |= MORE;
                }
                row
            })
            .collect();
        BondRows {
            off,
            ent,
            padded,
            absent,
        }
    }

    /// Particle p's entries, in bond order.
    #[inline(always)]
    pub(super) fn row(&self, p: usize) -> &[u32] {
        &self.ent[self.off[p] as usize..self.off[p + 1] as usize]
    }

    /// The CSR offsets (`n + 1`) and entries.
    pub(super) fn csr(&self) -> (&[u32], &[u32]) {
        (&self.off, &self.ent)
    }

    /// The padded rows, one per particle, entries as [`padded_entry`] has them.
    pub(super) fn padded(&self) -> &[[u32; ROW_PAD]] {
        &self.padded
    }

    /// The absent bond's force slot (the bond count): a force array for the
    /// particle pass has this slot and one more after it, both −0.
    pub(super) fn absent(&self) -> usize {
        self.absent as usize
    }

    /// A bond-force array for these rows: `nb` zero forces and the absent
    /// bond's two −0 slots.
    pub(super) fn force_slots(&self) -> Vec<[f64; 3]> {
        let mut bf = vec![[0.0; 3]; self.absent() + 2];
        bf[self.absent()] = [-0.0; 3];
        bf[self.absent() + 1] = [-0.0; 3];
        bf
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn padded_rows_are_the_csr_rows_then_the_absent_bond() {
        // particle 0 with 8 bonds (two past the pad), 1..=8 with one each,
        // particle 9 with none
        let bonds: Vec<(u32, u32)> = (1..=8).map(|j| (0, j)).collect();
        let rows = BondRows::new(10, bonds.iter().copied());
        assert_eq!(rows.absent(), 8);
        // bond b's forces start at f64 offset 3 b, side 1's sign at byte 32
        let padded = |b: u32, side: u32| (3 * b) << 6 | side << 5;
        let absent = padded(8, 0);
        assert_eq!(rows.row(0), &[0, 2, 4, 6, 8, 10, 12, 14]);
        // particle 0's last padded entry says that more follow
        let more = [0, 0, 0, 0, 0, MORE];
        let first_six = [0, 1, 2, 3, 4, 5].map(|b| padded(b, 0));
        assert_eq!(
            rows.padded()[0],
            std::array::from_fn(|k| first_six[k] | more[k])
        );
        assert_eq!(rows.row(3), &[(2 << 1) | 1]);
        assert_eq!(
            rows.padded()[3],
            [padded(2, 1), absent, absent, absent, absent, absent]
        );
        assert!(rows.row(9).is_empty());
        assert_eq!(rows.padded()[9], [absent; ROW_PAD]);
        let bf = rows.force_slots();
        assert_eq!(bf.len(), 10);
        assert!(bf[8..]
            .iter()
            .flatten()
            .all(|x| x.to_bits() == (-0.0f64).to_bits()));
    }

    /// The absent bond's −0 leaves every sum as it is, signed zeros, NaN and
    /// infinities included; +0 would turn a −0 into +0.
    #[test]
    fn adding_minus_zero_is_the_identity_bit_for_bit() {
        for x in [
            0.0,
            -0.0,
            1.5,
            -2.25e-300,
            f64::MIN_POSITIVE / 4.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ] {
            assert_eq!((x + -0.0f64).to_bits(), x.to_bits(), "{x}");
        }
        assert!((f64::NAN + -0.0).is_nan());
        assert_ne!((-0.0f64 + 0.0).to_bits(), (-0.0f64).to_bits());
    }
}
