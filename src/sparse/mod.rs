//! Sparse symmetric positive definite systems K u = f, shared by the FEM
//! reference and the spring network's static solve.
//!
//! K is stored as its lower triangle in compressed sparse columns
//! ([`LowerCsc`]) and factorised by faer's sparse Cholesky,
//! K = P L Lᵀ Pᵀ, in two phases: a symbolic analysis of the pattern and
//! the fill-reducing permutation P ([`Symbolic`], reusable for any matrix of
//! the same pattern), then the numeric factor L ([`Factor`]) with a
//! caller-supplied [`Workspace`]. Orderings come from [`order`]: a nested
//! dissection driver that the caller gives its separator rule (grid lines
//! for the structured FEM mesh, a median cut for the particles), and the
//! DOF permutation of a node order.
//!
//! ```
//! use bpmcal::sparse::{Factor, LowerCsc, Ordering, Supernodal, Symbolic, Workspace};
//! // K = [[4, 1], [1, 3]], lower triangle by columns
//! let k = LowerCsc { n: 2, col_ptr: vec![0, 2, 3], row_idx: vec![0, 1, 1], val: vec![4.0, 1.0, 3.0] };
//! let sym = Symbolic::new(&k, Ordering::Amd, Supernodal::Auto).unwrap();
//! let mut ws = Workspace::new();
//! let fac = Factor::new(&sym, &k, false, &mut ws).unwrap();
//! let mut u = vec![1.0, 2.0]; // f
//! fac.solve_in_place(&mut u, &mut ws);
//! // u = K⁻¹ f = [1/11, 7/11]
//! assert!((u[0] - 1.0 / 11.0).abs() < 1e-15 && (u[1] - 7.0 / 11.0).abs() < 1e-15);
//! ```

mod cholesky;
mod dofs;
mod lower;
pub mod order;

pub use cholesky::{CholeskyError, Factor, Ordering, Supernodal, Symbolic, Workspace};
pub use dofs::{Dofs, FIXED};
pub use lower::LowerCsc;

#[cfg(test)]
mod tests;
