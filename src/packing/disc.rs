//! Disc specimens (the Brazilian test, docs/method.md, section 4.4): a disc
//! of diameter D carved out of a larger packing.
//!
//! A disk is kept when it lies wholly inside the circle,
//! |x_i − c| + r_i ≤ D/2; the kept disks keep their bonds (the source's,
//! not recomputed, so a lattice's touching pairs stay bonded exactly), ids
//! are renumbered in source order, and coordinates are shifted so that the
//! disc's bounding square is [0, D] × [0, D] with the centre at (D/2, D/2).
//! A disc has no top and bottom rows: the `top`/`bottom` flags are all
//! false, and the test that loads it chooses its jaws
//! ([`crate::dem::brazilian`]).
//!
//! Carving from a packing larger than the disc (side D + 4 r_max for a
//! random packing) keeps the walls' density deficit out of the disc: its
//! packing fraction is the bulk one.

use crate::model::Specimen;

use super::{check_positive, PackingError};

/// Side of the square a random packing is generated in before a disc of
/// diameter `diameter` is carved from it: two largest diameters of margin on
/// each side, so no disk of the disc touched the generator's walls.
pub fn source_side(diameter: f64, r_max: f64) -> f64 {
    diameter + 4.0 * r_max
}

/// Disk count of the source square that puts about `count` disks in the
/// disc: `count` scaled by the area ratio L² / (π D²/4).
pub fn source_count(count: usize, diameter: f64, side: f64) -> usize {
    let ratio = side * side / (0.25 * std::f64::consts::PI * diameter * diameter);
    ((count as f64) * ratio).round().max(1.0) as usize
}

/// The disc of diameter `diameter` centred at `centre` (m) carved from
/// `source` (see the module doc).
pub fn carve_disc(
    source: &Specimen,
    centre: [f64; 2],
    diameter: f64,
) -> Result<Specimen, PackingError> {
    check_positive("diameter", diameter)?;
    let radius = 0.5 * diameter;
    // A disk touching the circle from inside is kept despite rounding.
    let slack = 1e-12 * diameter;
    let mut new_id = vec![u32::MAX; source.len()];
    let (mut x, mut y, mut r) = (Vec::new(), Vec::new(), Vec::new());
    for (k, id) in new_id.iter_mut().enumerate() {
        let (dx, dy) = (source.x[k] - centre[0], source.y[k] - centre[1]);
        if dx.hypot(dy) + source.r[k] <= radius + slack {
            *id = x.len() as u32;
            x.push(dx + radius);
            y.push(dy + radius);
            r.push(source.r[k]);
        }
    }
    if x.is_empty() {
        return Err(PackingError::CountTooSmall {
            param: "diameter (disks inside the disc)",
            value: 0,
            min: 1,
        });
    }
    // Source bonds are sorted with i < j, and renumbering keeps the order.
    let bonds = source
        .bonds
        .iter()
        .filter_map(|&[i, j]| {
            let (a, b) = (new_id[i as usize], new_id[j as usize]);
            (a != u32::MAX && b != u32::MAX).then_some([a, b])
        })
        .collect();
    let n = x.len();
    Ok(Specimen {
        width: diameter,
        height: diameter,
        x,
        y,
        r,
        bonds,
        bottom: vec![false; n],
        top: vec![false; n],
    })
}

/// Packing fraction of a disc specimen: Σ π r² / (π D²/4).
pub fn disc_packing_fraction(spec: &Specimen) -> f64 {
    let area: f64 = spec.r.iter().map(|r| r * r).sum();
    area / (0.25 * spec.width * spec.width)
}

/// The source particle nearest to `point` (m): a lattice disc is centred on
/// a lattice site, so that it is symmetric about its loaded diameter.
pub fn nearest_particle(spec: &Specimen, point: [f64; 2]) -> Option<usize> {
    (0..spec.len()).min_by(|&a, &b| {
        let da = (spec.x[a] - point[0]).hypot(spec.y[a] - point[1]);
        let db = (spec.x[b] - point[0]).hypot(spec.y[b] - point[1]);
        da.total_cmp(&db)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::packing::hexagonal;

    #[test]
    fn a_disc_carved_from_a_hex_lattice_keeps_its_touching_pairs_and_its_area() {
        let r = 1e-3;
        let src = hexagonal(44, 50, r, 0.0).unwrap();
        let c = nearest_particle(&src, [0.5 * src.width, 0.5 * src.height]).unwrap();
        let d = 80.0 * r;
        let disc = carve_disc(&src, [src.x[c], src.y[c]], d).unwrap();
        // Every disk inside the circle.
        for k in 0..disc.len() {
            let e = (disc.x[k] - 0.5 * d).hypot(disc.y[k] - 0.5 * d) + disc.r[k];
            assert!(e <= 0.5 * d * (1.0 + 1e-12), "disk {k} sticks out");
        }
        // Interior disks keep all six bonds of the lattice.
        let mut deg = vec![0; disc.len()];
        for b in &disc.bonds {
            deg[b[0] as usize] += 1;
            deg[b[1] as usize] += 1;
            let (i, j) = (b[0] as usize, b[1] as usize);
            let dist = (disc.x[i] - disc.x[j]).hypot(disc.y[i] - disc.y[j]);
            assert!((dist / (2.0 * r) - 1.0).abs() < 1e-12);
        }
        for (k, &dk) in deg.iter().enumerate() {
            if (disc.x[k] - 0.5 * d).hypot(disc.y[k] - 0.5 * d) < 0.5 * d - 3.0 * r {
                assert_eq!(dk, 6, "interior disk {k}");
            }
        }
        // φ of a large hexagonal disc tends to π/(2√3) = 0.9069; the rim
        // of a 40-disk-radius disc loses about 3 %.
        let phi = disc_packing_fraction(&disc);
        assert!((0.86..0.907).contains(&phi), "φ = {phi}");
        // The centre particle sits at the disc's centre.
        let mid = nearest_particle(&disc, [0.5 * d, 0.5 * d]).unwrap();
        assert!((disc.x[mid] - 0.5 * d).hypot(disc.y[mid] - 0.5 * d) < 1e-12);
        assert!(disc.top.iter().chain(&disc.bottom).all(|&f| !f));
    }

    #[test]
    fn a_disc_larger_than_its_source_is_refused_only_when_empty() {
        let src = hexagonal(4, 4, 1.0, 0.0).unwrap();
        assert!(carve_disc(&src, [100.0, 100.0], 1.0).is_err());
        assert!(carve_disc(&src, [0.0, 0.0], -1.0).is_err());
    }
}
