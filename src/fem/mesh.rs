//! Structured triangle meshes of the specimen and its optional plates.
//!
//! The domain is a grid of rectangular cells: `nx` columns over the width and
//! `rows` rows over bottom plate, specimen and top plate (y from
//! −plate_thickness to height + plate_thickness; the specimen is
//! [0, W] × [0, H]). Every triangle lies inside one cell, so every grid line
//! is a vertex separator of the mesh graph (used by [`super::order`]).

use std::collections::HashMap;

use super::error::FemError;
use super::params::{ElementKind, FemParams, MeshSize, Pattern};

/// Material region of an element.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Region {
    /// The rock specimen.
    Sample,
    /// The bottom steel plate.
    BottomPlate,
    /// The top steel plate.
    TopPlate,
}

/// Cell layout of the structured grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// x of the grid lines (m), `nx + 1` values.
    pub xs: Vec<f64>,
    /// y of the grid lines (m), `rows + 1` values.
    pub ys: Vec<f64>,
    /// Region of each row of cells.
    pub rows: Vec<Region>,
    /// Divisions along the longer side of the specimen.
    pub cells: usize,
    /// Nominal cell size h = max(W, H) / cells (m).
    pub h: f64,
}

/// A triangle mesh: coordinates, connectivity, regions and the loaded edges.
#[derive(Debug, Clone, PartialEq)]
pub struct Mesh {
    /// Element type (3 or 6 nodes per element).
    pub kind: ElementKind,
    /// Node x (m).
    pub x: Vec<f64>,
    /// Node y (m).
    pub y: Vec<f64>,
    /// Node position on the lattice of quarter cells, (4i, 4j) at grid
    /// node (i, j); used by the nested-dissection ordering.
    pub key: Vec<[u32; 2]>,
    /// Connectivity, `nodes_per_element()` node ids per element,
    /// counter-clockwise corners first, then mid-sides 01, 12, 20 (T6).
    pub conn: Vec<u32>,
    /// Region of each element.
    pub region: Vec<Region>,
    /// Top-face edges: (a, b) for T3, (a, b, mid) for T6.
    pub top_edges: Vec<u32>,
    /// Grid the mesh was built on.
    pub grid: Grid,
}

impl Mesh {
    /// 3 (T3) or 6 (T6).
    pub fn nodes_per_element(&self) -> usize {
        nodes_per_element(self.kind)
    }
    /// Number of nodes.
    pub fn nodes(&self) -> usize {
        self.x.len()
    }
    /// Number of triangles.
    pub fn triangles(&self) -> usize {
        self.region.len()
    }
    /// Node ids of element `e`.
    pub fn element(&self, e: usize) -> &[u32] {
        let n = self.nodes_per_element();
        &self.conn[e * n..(e + 1) * n]
    }
    /// Nodes per top edge (2 or 3).
    pub fn nodes_per_edge(&self) -> usize {
        self.nodes_per_element() / 3 + 1
    }
    /// Lowest y of the mesh (the bottom boundary).
    pub fn y_min(&self) -> f64 {
        self.grid.ys[0]
    }
}

/// Nodes per element of a kind.
pub fn nodes_per_element(kind: ElementKind) -> usize {
    match kind {
        ElementKind::Linear => 3,
        ElementKind::Quadratic => 6,
    }
}

/// Largest grid (columns × rows) accepted.
const MAX_CELLS: usize = 50_000_000;

/// Divisions (nx, ny) of the specimen for `cells` along its longer side.
fn sample_divisions(p: &FemParams, cells: usize) -> (usize, usize, f64) {
    let h = p.width.max(p.height) / cells as f64;
    let nx = ((p.width / h).round() as usize).max(1);
    let ny = ((p.height / h).round() as usize).max(1);
    (nx, ny, h)
}

/// Rows of cells in each plate for a specimen row height `dy`.
fn plate_rows(p: &FemParams, dy: f64) -> usize {
    if p.has_plates() {
        ((p.plate_thickness / dy).round() as usize).max(1)
    } else {
        0
    }
}

/// Triangles of the mesh built with `cells`.
fn triangle_count(p: &FemParams, cells: usize) -> usize {
    let (nx, ny, _) = sample_divisions(p, cells);
    let np = plate_rows(p, p.height / ny as f64);
    let rows = ny.saturating_add(np.saturating_mul(2));
    p.pattern
        .triangles_per_cell()
        .saturating_mul(nx.saturating_mul(rows))
}

/// The `cells` value whose mesh has the triangle count closest to `target`.
fn cells_for_triangles(p: &FemParams, target: usize) -> Result<usize, FemError> {
    let mut best = (usize::MAX, 1);
    for n in 1.. {
        let count = triangle_count(p, n);
        let diff = count.abs_diff(target);
        if diff < best.0 {
            best = (diff, n);
        }
        if count > target.saturating_mul(2) || count > 4 * MAX_CELLS {
            break;
        }
    }
    Ok(best.1)
}

/// Resolves the mesh size and builds the cell layout; rejects a plate
/// thinner than one specimen row.
pub fn grid(p: &FemParams) -> Result<Grid, FemError> {
    let cells = match p.mesh {
        MeshSize::Cells(n) => n,
        MeshSize::Triangles(t) => cells_for_triangles(p, t)?,
    };
    let (nx, ny, h) = sample_divisions(p, cells);
    let dy = p.height / ny as f64;
    let np = plate_rows(p, dy);
    let total = nx.saturating_mul(ny.saturating_add(np.saturating_mul(2)));
    if total > MAX_CELLS {
        let name = match p.mesh {
            MeshSize::Cells(_) => "cells",
            MeshSize::Triangles(_) => "triangles",
        };
        return Err(FemError::MeshTooLarge { name, value: total });
    }
    if p.has_plates() && p.plate_thickness < dy * (1.0 - 1e-9) {
        return Err(FemError::PlateTooThin {
            thickness: p.plate_thickness,
            element: dy,
        });
    }
    let beta = p.grading;
    let xs = graded(nx, beta, true).map(|s| p.width * s).collect();
    let (tp, sample_two_sided) = (p.plate_thickness, np > 0);
    let mut ys = Vec::with_capacity(ny + 2 * np + 1);
    let mut rows = Vec::with_capacity(ny + 2 * np);
    ys.extend(graded(np, beta, true).take(np).map(|s| -tp + tp * s));
    rows.extend(std::iter::repeat_n(Region::BottomPlate, np));
    ys.extend(
        graded(ny, beta, sample_two_sided)
            .take(ny)
            .map(|s| p.height * s),
    );
    rows.extend(std::iter::repeat_n(Region::Sample, ny));
    ys.extend(graded(np, beta, true).take(np).map(|s| p.height + tp * s));
    rows.extend(std::iter::repeat_n(Region::TopPlate, np));
    ys.push(p.height + tp);
    Ok(Grid {
        xs,
        ys,
        rows,
        cells,
        h,
    })
}

/// n + 1 grid-line positions in [0, 1] with power grading β: s^β towards 0
/// (one-sided) or towards both ends (two-sided); β = 1 gives i/n exactly.
fn graded(n: usize, beta: f64, two_sided: bool) -> impl Iterator<Item = f64> {
    (0..=n).map(move |i| {
        let s = i as f64 / n.max(1) as f64;
        if beta == 1.0 {
            s
        } else if two_sided {
            let t = 2.0 * s - 1.0;
            0.5 * (1.0 + t.signum() * (1.0 - (1.0 - t.abs()).powf(beta)))
        } else {
            s.powf(beta)
        }
    })
}

/// Builds the T3 or T6 mesh of the problem.
pub fn build(p: &FemParams) -> Result<Mesh, FemError> {
    let grid = grid(p)?;
    let mut mesh = linear_mesh(grid, p.pattern);
    if p.elements == ElementKind::Quadratic {
        add_midside_nodes(&mut mesh);
    }
    Ok(mesh)
}

/// Linear triangulation of the grid with the given cell pattern.
fn linear_mesh(grid: Grid, pattern: Pattern) -> Mesh {
    let (nx, rows) = (grid.xs.len() - 1, grid.rows.len());
    let id = |i: usize, j: usize| (j * (nx + 1) + i) as u32;
    let mut mesh = Mesh {
        kind: ElementKind::Linear,
        x: Vec::new(),
        y: Vec::new(),
        key: Vec::new(),
        conn: Vec::with_capacity(3 * pattern.triangles_per_cell() * nx * rows),
        region: Vec::with_capacity(pattern.triangles_per_cell() * nx * rows),
        top_edges: Vec::with_capacity(2 * nx),
        grid,
    };
    for j in 0..=rows {
        for i in 0..=nx {
            mesh.push_node(
                mesh.grid.xs[i],
                mesh.grid.ys[j],
                [4 * i as u32, 4 * j as u32],
            );
        }
    }
    for j in 0..rows {
        for i in 0..nx {
            let c = [id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)];
            mesh.push_cell(c, pattern, (i + j) % 2 == 1, mesh.grid.rows[j]);
        }
    }
    mesh.top_edges
        .extend((0..nx).flat_map(|i| [id(i, rows), id(i + 1, rows)]));
    mesh
}

impl Mesh {
    fn push_node(&mut self, x: f64, y: f64, key: [u32; 2]) -> u32 {
        self.x.push(x);
        self.y.push(y);
        self.key.push(key);
        (self.x.len() - 1) as u32
    }

    /// Triangles of one cell with corners [p00, p10, p11, p01].
    fn push_cell(&mut self, c: [u32; 4], pattern: Pattern, flip: bool, region: Region) {
        let [p00, p10, p11, p01] = c;
        let tris: &[[u32; 3]] = match (pattern, flip) {
            (Pattern::Uniform, _) | (Pattern::Alternating, false) => {
                &[[p00, p10, p11], [p00, p11, p01]]
            }
            (Pattern::Alternating, true) => &[[p00, p10, p01], [p10, p11, p01]],
            (Pattern::CrissCross, _) => {
                let (x, y) = (
                    0.5 * (self.x[p00 as usize] + self.x[p11 as usize]),
                    0.5 * (self.y[p00 as usize] + self.y[p11 as usize]),
                );
                let k = self.key[p00 as usize];
                let m = self.push_node(x, y, [k[0] + 2, k[1] + 2]);
                for t in [[p00, p10, m], [p10, p11, m], [p11, p01, m], [p01, p00, m]] {
                    self.conn.extend_from_slice(&t);
                    self.region.push(region);
                }
                return;
            }
        };
        for t in tris {
            self.conn.extend_from_slice(t);
            self.region.push(region);
        }
    }
}

/// Turns a T3 mesh into a T6 mesh (straight sides, mid-side nodes shared).
fn add_midside_nodes(mesh: &mut Mesh) {
    let ne = mesh.triangles();
    let mut mid: HashMap<(u32, u32), u32> = HashMap::with_capacity(2 * ne);
    let mut conn = Vec::with_capacity(6 * ne);
    for e in 0..ne {
        let t = [mesh.conn[3 * e], mesh.conn[3 * e + 1], mesh.conn[3 * e + 2]];
        conn.extend_from_slice(&t);
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            conn.push(midside(mesh, &mut mid, a, b));
        }
    }
    let mut top = Vec::with_capacity(mesh.top_edges.len() / 2 * 3);
    let edges = std::mem::take(&mut mesh.top_edges);
    for ab in edges.chunks_exact(2) {
        let m = midside(mesh, &mut mid, ab[0], ab[1]);
        top.extend_from_slice(&[ab[0], ab[1], m]);
    }
    mesh.conn = conn;
    mesh.top_edges = top;
    mesh.kind = ElementKind::Quadratic;
}

/// The mid-side node of edge (a, b), created on first use.
fn midside(mesh: &mut Mesh, mid: &mut HashMap<(u32, u32), u32>, a: u32, b: u32) -> u32 {
    let k = (a.min(b), a.max(b));
    if let Some(&m) = mid.get(&k) {
        return m;
    }
    let (a, b) = (a as usize, b as usize);
    let key = [
        (mesh.key[a][0] + mesh.key[b][0]) / 2,
        (mesh.key[a][1] + mesh.key[b][1]) / 2,
    ];
    let m = mesh.push_node(
        0.5 * (mesh.x[a] + mesh.x[b]),
        0.5 * (mesh.y[a] + mesh.y[b]),
        key,
    );
    mid.insert(k, m);
    m
}
