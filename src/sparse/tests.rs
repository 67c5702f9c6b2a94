use super::order::{dof_permutation, nested_dissection, Split};
use super::*;

/// The 2D Laplacian (5-point, Dirichlet) on an n × n grid plus `shift` on
/// the diagonal: SPD, with a known pattern.
fn laplacian(n: usize, shift: f64) -> LowerCsc {
    let id = |i: usize, j: usize| i + n * j;
    let (mut col_ptr, mut row_idx, mut val) = (vec![0], Vec::new(), Vec::new());
    for j in 0..n {
        for i in 0..n {
            row_idx.push(id(i, j));
            val.push(4.0 + shift);
            if i + 1 < n {
                row_idx.push(id(i + 1, j));
                val.push(-1.0);
            }
            if j + 1 < n {
                row_idx.push(id(i, j + 1));
                val.push(-1.0);
            }
            col_ptr.push(row_idx.len());
        }
    }
    LowerCsc {
        n: n * n,
        col_ptr,
        row_idx,
        val,
    }
}

fn dense(k: &LowerCsc) -> nalgebra::DMatrix<f64> {
    let mut a = nalgebra::DMatrix::zeros(k.n, k.n);
    for c in 0..k.n {
        for p in k.col_ptr[c]..k.col_ptr[c + 1] {
            a[(k.row_idx[p], c)] = k.val[p];
            a[(c, k.row_idx[p])] = k.val[p];
        }
    }
    a
}

/// Grid nodes cut at the middle column or row of their box.
fn grid_order(n: usize) -> Vec<u32> {
    nested_dissection((0..n * n).map(|v| v as u32).collect::<Vec<_>>(), |set| {
        if set.len() <= 3 {
            return Split::Leaf(set);
        }
        let coord = |v: u32, a: usize| {
            if a == 0 {
                v as usize % n
            } else {
                v as usize / n
            }
        };
        let ext = |a: usize| {
            let lo = set.iter().map(|&v| coord(v, a)).min().unwrap();
            let hi = set.iter().map(|&v| coord(v, a)).max().unwrap();
            (lo, hi)
        };
        let a = usize::from(ext(1).1 - ext(1).0 > ext(0).1 - ext(0).0);
        let mid = (ext(a).0 + ext(a).1) / 2;
        let part = |f: &dyn Fn(usize) -> bool| {
            set.iter()
                .copied()
                .filter(|&v| f(coord(v, a)))
                .collect::<Vec<u32>>()
        };
        Split::Cut {
            low: part(&|c| c < mid),
            high: part(&|c| c > mid),
            separator: part(&|c| c == mid),
        }
    })
}

#[test]
fn cholesky_solves_a_laplacian_like_a_dense_lu_in_both_orderings() {
    let k = laplacian(12, 0.1);
    let f: Vec<f64> = (0..k.n).map(|i| ((i * 7) % 11) as f64 - 5.0).collect();
    let exact = dense(&k)
        .lu()
        .solve(&nalgebra::DVector::from_vec(f.clone()))
        .unwrap();
    let order = grid_order(12);
    let dofs = Dofs::<1> {
        map: (0..k.n as u32).map(|g| [g]).collect(),
        free: k.n,
    };
    let (fwd, inv) = dof_permutation(&order, &dofs, None);
    for ordering in [
        Ordering::Amd,
        Ordering::Custom {
            forward: &fwd,
            inverse: &inv,
        },
    ] {
        let sym = Symbolic::new(&k, ordering, Supernodal::Auto).unwrap();
        let mut ws = Workspace::new();
        let fac = Factor::new(&sym, &k, false, &mut ws).unwrap();
        let mut u = f.clone();
        fac.solve_in_place(&mut u, &mut ws);
        let err = u
            .iter()
            .zip(exact.iter())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-12, "{ordering:?}: max error {err:e}");
        assert!(k.relative_residual(&u, &f) < 1e-14);
    }
}

#[test]
fn nested_dissection_of_a_grid_is_a_permutation_with_the_first_cut_last() {
    let n = 9;
    let order = grid_order(n);
    let mut seen = order.clone();
    seen.sort_unstable();
    assert_eq!(seen, (0..(n * n) as u32).collect::<Vec<_>>());
    // the first cut is the middle column x = 4: its 9 nodes close the order
    let tail: Vec<u32> = order[order.len() - n..].to_vec();
    assert!(tail.iter().all(|&v| v as usize % n == 4), "{tail:?}");
    // and it cuts the fill: fewer factor entries than the natural order
    let k = laplacian(n, 0.0);
    let id: Vec<usize> = (0..k.n).collect();
    let natural = Symbolic::new(
        &k,
        Ordering::Custom {
            forward: &id,
            inverse: &id,
        },
        Supernodal::Auto,
    )
    .unwrap();
    let dofs = Dofs::<1> {
        map: (0..k.n as u32).map(|g| [g]).collect(),
        free: k.n,
    };
    let (fwd, inv) = dof_permutation(&order, &dofs, None);
    let nd = Symbolic::new(
        &k,
        Ordering::Custom {
            forward: &fwd,
            inverse: &inv,
        },
        Supernodal::Auto,
    )
    .unwrap();
    assert!(
        nd.factor_entries() < natural.factor_entries(),
        "{} vs {}",
        nd.factor_entries(),
        natural.factor_entries()
    );
}

#[test]
fn a_shared_equation_comes_last_and_inactive_ones_are_left_out() {
    // three nodes, two components; nodes 1 and 2 share equation 4 (a platen)
    let dofs = Dofs::<2> {
        map: vec![[0, 1], [2, 4], [3, 4]],
        free: 5,
    };
    let (fwd, inv) = dof_permutation(&[2, 0, 1], &dofs, None);
    assert_eq!(fwd, vec![3, 0, 1, 2, 4]);
    assert_eq!(inv, vec![1, 2, 3, 0, 4]);
    // equation 1 inactive, the others renumbered 0..4
    let active = [0, usize::MAX, 1, 2, 3];
    let (fwd, _) = dof_permutation(&[0, 1, 2], &dofs, Some(&active));
    assert_eq!(fwd, vec![0, 1, 2, 3]);
}

#[test]
fn an_indefinite_matrix_is_refused_with_its_pivot_and_pivots_match_a_dense_factor() {
    let mut k = laplacian(4, 0.0);
    let sym = Symbolic::new(&k, Ordering::Amd, Supernodal::Force).unwrap();
    let mut ws = Workspace::new();
    let fac = Factor::new(&sym, &k, false, &mut ws).unwrap();
    // L_kk of a supernodal factor: their product is √det K
    let piv = fac.pivots().expect("supernodal");
    assert_eq!(piv.len(), k.n);
    let log_det: f64 = piv.iter().map(|p| 2.0 * p.1.ln()).sum();
    let dense_log_det = dense(&k).determinant().ln();
    assert!(
        (log_det - dense_log_det).abs() < 1e-10,
        "{log_det} vs {dense_log_det}"
    );
    // flip the sign of the first diagonal entry: not positive definite
    k.val[0] = -4.0;
    let e = Factor::new(&sym, &k, false, &mut ws).unwrap_err();
    assert!(matches!(e, CholeskyError::NonPositivePivot { .. }), "{e:?}");
}
