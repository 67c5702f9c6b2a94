//! Uniform cell grid (linked cells in CSR form) for O(N) neighbour searches.
//!
//! With cell side `c ≥ cutoff`, every pair at distance ≤ cutoff lies in the
//! same or in adjacent cells (3 × 3 stencil). Built by a counting sort, so the
//! particle order inside a cell is ascending id: searches are deterministic.

/// Cell grid over the rectangle `[0, width] × [0, height]`. Points outside
/// are clamped into the border cells (still found, just less efficiently).
#[derive(Debug, Clone)]
pub struct CellGrid {
    /// Cell side (m).
    pub cell: f64,
    /// Number of cells along x.
    pub nx: usize,
    /// Number of cells along y.
    pub ny: usize,
    /// `start[c]..start[c + 1]` indexes `items` for cell `c = cy·nx + cx`.
    pub start: Vec<u32>,
    /// Particle ids, grouped by cell, ascending inside a cell.
    pub items: Vec<u32>,
    /// Cell of each particle: `cell_of[i] = cy·nx + cx`.
    pub cell_of: Vec<u32>,
    /// Position of each particle in `items`: `items[slot[i]] == i`.
    pub slot: Vec<u32>,
}

impl CellGrid {
    /// Grid with cell side ≥ `cutoff` for the points `(x, y)`. The number of
    /// cells is capped near 4 N (the cell grows) so that sparse inputs in a
    /// large box cannot exhaust memory.
    pub fn new(x: &[f64], y: &[f64], width: f64, height: f64, cutoff: f64) -> Self {
        let mut grid = CellGrid::empty();
        grid.refill(x.len(), |i| (x[i], y[i]), width, height, cutoff);
        grid
    }

    /// A grid with no cells; [`CellGrid::refill`] makes it usable.
    pub fn empty() -> Self {
        CellGrid {
            cell: 0.0,
            nx: 0,
            ny: 0,
            start: Vec::new(),
            items: Vec::new(),
            cell_of: Vec::new(),
            slot: Vec::new(),
        }
    }

    /// Rebuilds the grid in place for `n` points `pos(i)`, reusing its
    /// buffers (the Verlet-list rebuilds of the random packer call this
    /// hundreds of times). Same cell rule as [`CellGrid::new`].
    pub fn refill(
        &mut self,
        n: usize,
        pos: impl Fn(usize) -> (f64, f64),
        width: f64,
        height: f64,
        cutoff: f64,
    ) {
        let cap = (4 * n).max(16) as f64;
        let mut cell = cutoff.max(f64::MIN_POSITIVE);
        if (width / cell) * (height / cell) > cap {
            cell = (width * height / cap).sqrt().max(cell);
        }
        // Cells are at least `cell` wide: nx = floor(W / c) gives W / nx ≥ c.
        self.cell = cell;
        self.nx = ((width / cell).floor() as usize).max(1);
        self.ny = ((height / cell).floor() as usize).max(1);
        let cells = self.nx * self.ny;
        self.start.clear();
        self.start.resize(cells + 1, 0);
        self.items.clear();
        self.items.resize(n, 0);
        self.cell_of.clear();
        for i in 0..n {
            let (x, y) = pos(i);
            let c = self.cell_id(x, y, width, height);
            self.cell_of.push(c as u32);
            self.start[c + 1] += 1;
        }
        for c in 0..cells {
            self.start[c + 1] += self.start[c];
        }
        // Counting sort, stable: ids ascend inside a cell. `start[c]` is
        // used as the fill cursor and restored afterwards.
        self.slot.clear();
        for (i, &c) in self.cell_of.iter().enumerate() {
            let slot = &mut self.start[c as usize];
            self.items[*slot as usize] = i as u32;
            self.slot.push(*slot);
            *slot += 1;
        }
        for c in (1..=cells).rev() {
            self.start[c] = self.start[c - 1];
        }
        self.start[0] = 0;
    }

    /// Cell coordinates (cx, cy) of a point, clamped into the grid.
    #[inline]
    pub fn cell_xy(&self, x: f64, y: f64, width: f64, height: f64) -> (usize, usize) {
        // `as usize` truncates toward zero and saturates (negative and NaN
        // give 0), so for the clamped result it equals floor() without the
        // libm call.
        let cx = ((x / width * self.nx as f64) as usize).min(self.nx - 1);
        let cy = ((y / height * self.ny as f64) as usize).min(self.ny - 1);
        (cx, cy)
    }

    #[inline]
    fn cell_id(&self, x: f64, y: f64, width: f64, height: f64) -> usize {
        let (cx, cy) = self.cell_xy(x, y, width, height);
        cy * self.nx + cx
    }

    /// Particle ids in cell (cx, cy).
    #[inline]
    pub fn cell_items(&self, cx: usize, cy: usize) -> &[u32] {
        let c = cy * self.nx + cx;
        &self.items[self.start[c] as usize..self.start[c + 1] as usize]
    }

    /// Calls `f(j)` for every particle in the 3 × 3 cells around (cx, cy), in
    /// a fixed order (rows bottom to top, ids ascending within a cell).
    #[inline]
    pub fn for_each_near(&self, cx: usize, cy: usize, mut f: impl FnMut(u32)) {
        let (x0, x1) = (cx.saturating_sub(1), (cx + 1).min(self.nx - 1));
        let (y0, y1) = (cy.saturating_sub(1), (cy + 1).min(self.ny - 1));
        for gy in y0..=y1 {
            let row = gy * self.nx;
            let lo = self.start[row + x0] as usize;
            let hi = self.start[row + x1 + 1] as usize;
            // Cells of one row are contiguous in `items`.
            for &j in &self.items[lo..hi] {
                f(j);
            }
        }
    }
}
