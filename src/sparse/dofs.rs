//! Equation numbers of the nodal unknowns.

/// Marks a constrained (eliminated, zero) degree of freedom.
pub const FIXED: u32 = u32::MAX;

/// Equation numbers of `C` unknowns per node: `map[node][c]` is the
/// equation of component c of the node, or [`FIXED`]. Several nodes may
/// share an equation (a rigid platen). `free` is the number of equations.
#[derive(Debug, Clone, PartialEq)]
pub struct Dofs<const C: usize> {
    pub map: Vec<[u32; C]>,
    pub free: usize,
}

impl<const C: usize> Dofs<C> {
    /// The free equations of `node`, in component order.
    pub fn of_node(&self, node: usize) -> impl Iterator<Item = usize> + '_ {
        self.map[node]
            .iter()
            .filter(|&&d| d != FIXED)
            .map(|&d| d as usize)
    }
}
