//! The lower triangle of a symmetric matrix in compressed sparse columns.

use faer::sparse::SymbolicSparseColMatRef;

/// Lower triangle (row ≥ column) of a symmetric n × n matrix, by columns.
#[derive(Debug, Clone, PartialEq)]
pub struct LowerCsc {
    /// Order n.
    pub n: usize,
    /// Column pointers (n + 1).
    pub col_ptr: Vec<usize>,
    /// Row indices, row ≥ column, sorted within each column.
    pub row_idx: Vec<usize>,
    /// Values.
    pub val: Vec<f64>,
}

impl LowerCsc {
    /// y = K x using the symmetric lower storage (sequential, fixed order).
    pub fn mul(&self, x: &[f64]) -> Vec<f64> {
        let mut y = vec![0.0; self.n];
        for j in 0..self.n {
            for k in self.col_ptr[j]..self.col_ptr[j + 1] {
                let (i, v) = (self.row_idx[k], self.val[k]);
                y[i] += v * x[j];
                if i != j {
                    y[j] += v * x[i];
                }
            }
        }
        y
    }

    /// Relative residual ‖K u − f‖₂ / ‖f‖₂ (the absolute one when f = 0).
    pub fn relative_residual(&self, u: &[f64], f: &[f64]) -> f64 {
        let ku = self.mul(u);
        let r = ku
            .iter()
            .zip(f)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt();
        let nf = f.iter().map(|v| v * v).sum::<f64>().sqrt();
        if nf > 0.0 {
            r / nf
        } else {
            r
        }
    }

    /// The pattern as faer sees it.
    pub(super) fn pattern(&self) -> SymbolicSparseColMatRef<'_, usize> {
        SymbolicSparseColMatRef::new_checked(self.n, self.n, &self.col_ptr, None, &self.row_idx)
    }
}
