//! Removal of floppy parts before the factorisation (docs/method.md, section 1.7).
//!
//! The bond graph is augmented with one "ground" node linked to every bottom
//! particle. Repeated until nothing changes:
//! 1. particles without bonds (rattlers) go; so does every bonded component
//!    not connected to the ground (detached clusters);
//! 2. non-bottom particles with fewer than 2 bonds go, repeatedly (dangling);
//! 3. every bridge of the augmented graph (an edge whose removal disconnects
//!    it; a bond is a pin joint) cuts off the side away from the ground: that
//!    hanging cluster goes.
//!
//! Mechanisms that survive (e.g. a four-bar linkage) are found by the solver
//! (a vanishing pivot): unloaded ones are pinned and counted in
//! [`PruneCounts::zero_modes`], loaded ones are an error.

/// What the pruning removed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PruneCounts {
    /// Particles without any bond.
    pub rattlers: usize,
    /// Bonded components not connected to the bottom…
    pub detached_clusters: usize,
    /// …and the particles in them.
    pub detached_particles: usize,
    /// Non-bottom particles stripped because they had fewer than 2 bonds
    /// (repeatedly), plus bottom particles left without bonds.
    pub dangling: usize,
    /// Clusters hanging by a single bond (bridge) …
    pub hanging_clusters: usize,
    /// … and the particles in them.
    pub hanging_particles: usize,
    /// Bonds removed with the particles above (and with mechanisms).
    pub removed_bonds: usize,
    /// Particles removed because a loaded mechanism survived the pruning
    /// (set by [`super::run`]; their neighbours left floppy are counted above).
    pub mechanism_particles: usize,
    /// Unloaded zero modes pinned by the solver (not removed): zero-stiffness
    /// DOFs and vanishing Cholesky pivots (e.g. the square lattice's
    /// counter-rotating gear mode).
    pub zero_modes: usize,
}

impl PruneCounts {
    /// Total number of particles removed.
    pub fn removed_particles(&self) -> usize {
        self.rattlers
            + self.detached_particles
            + self.dangling
            + self.hanging_particles
            + self.mechanism_particles
    }
}

/// Survivors of the pruning.
#[derive(Debug, Clone, PartialEq)]
pub struct Pruned {
    pub kept: Vec<bool>,
    pub bond_kept: Vec<bool>,
    pub counts: PruneCounts,
}

struct Graph {
    /// CSR adjacency over n + 1 nodes (node n is the ground): (neighbour, edge).
    start: Vec<usize>,
    adj: Vec<(u32, u32)>,
    /// Edge endpoints; edges 0..nb are bonds, nb.. ground links.
    ends: Vec<[u32; 2]>,
}

impl Graph {
    fn new(n: usize, bonds: &[[u32; 2]], bottom: &[bool]) -> Self {
        let mut ends: Vec<[u32; 2]> = bonds.to_vec();
        for (i, &b) in bottom.iter().enumerate() {
            if b {
                ends.push([i as u32, n as u32]);
            }
        }
        let mut deg = vec![0usize; n + 2];
        for e in &ends {
            deg[e[0] as usize + 1] += 1;
            deg[e[1] as usize + 1] += 1;
        }
        for k in 1..n + 2 {
            deg[k] += deg[k - 1];
        }
        let start = deg.clone();
        let mut fill = deg;
        let mut adj = vec![(0u32, 0u32); 2 * ends.len()];
        for (id, e) in ends.iter().enumerate() {
            adj[fill[e[0] as usize]] = (e[1], id as u32);
            fill[e[0] as usize] += 1;
            adj[fill[e[1] as usize]] = (e[0], id as u32);
            fill[e[1] as usize] += 1;
        }
        Self { start, adj, ends }
    }
    fn nbrs(&self, v: usize) -> &[(u32, u32)] {
        &self.adj[self.start[v]..self.start[v + 1]]
    }
}

/// Prunes the network of `n` particles with `bonds`; `bottom` flags the
/// particles tied to the ground.
pub fn prune(n: usize, bonds: &[[u32; 2]], bottom: &[bool]) -> Pruned {
    let nb = bonds.len();
    let g = Graph::new(n, bonds, bottom);
    // bond degree (ground links excluded)
    let mut deg = vec![0usize; n];
    for &[i, j] in bonds {
        deg[i as usize] += 1;
        deg[j as usize] += 1;
    }
    let mut net = Network {
        g: &g,
        n,
        nb,
        bottom,
        alive: vec![true; n + 1],
        edge: vec![true; g.ends.len()],
        deg,
        counts: PruneCounts::default(),
    };
    loop {
        let mut changed = net.remove_unsupported();
        changed |= net.strip_dangling();
        changed |= net.remove_hanging();
        if !changed {
            break;
        }
    }
    let kept: Vec<bool> = net.alive[..n].to_vec();
    let bond_kept: Vec<bool> = net.edge[..nb].to_vec();
    let mut counts = net.counts;
    counts.removed_bonds = bond_kept.iter().filter(|&&b| !b).count();
    Pruned {
        kept,
        bond_kept,
        counts,
    }
}

/// The network while it is pruned: which particles and edges are left, the
/// particles' bond degrees and what was removed so far.
struct Network<'a> {
    g: &'a Graph,
    /// Particles (node `n` is the ground).
    n: usize,
    /// Bonds (edges `nb..` are ground links).
    nb: usize,
    bottom: &'a [bool],
    alive: Vec<bool>,
    edge: Vec<bool>,
    deg: Vec<usize>,
    counts: PruneCounts,
}

impl Network<'_> {
    /// Remove particle `v` and its edges.
    fn kill(&mut self, v: usize) {
        self.alive[v] = false;
        for &(w, e) in self.g.nbrs(v) {
            if self.edge[e as usize] {
                self.edge[e as usize] = false;
                if (e as usize) < self.nb {
                    self.deg[w as usize] -= 1;
                    self.deg[v] -= 1;
                }
            }
        }
    }

    /// Step 1: remove rattlers and the components not holding the bottom.
    fn remove_unsupported(&mut self) -> bool {
        let (g, n, ground) = (self.g, self.n, self.n);
        let mut changed = false;
        for v in 0..n {
            if self.alive[v] && self.deg[v] == 0 {
                self.kill(v);
                self.counts.rattlers += 1;
                changed = true;
            }
        }
        let mut seen = vec![false; n + 1];
        let mut stack = vec![ground];
        seen[ground] = true;
        while let Some(v) = stack.pop() {
            for &(w, e) in g.nbrs(v) {
                let w = w as usize;
                if self.edge[e as usize] && self.alive[w] && !seen[w] {
                    seen[w] = true;
                    stack.push(w);
                }
            }
        }
        for s in 0..n {
            if self.alive[s] && !seen[s] {
                self.counts.detached_clusters += 1;
                let mut members = vec![s];
                seen[s] = true;
                let mut k = 0;
                while k < members.len() {
                    let v = members[k];
                    k += 1;
                    for &(w, e) in g.nbrs(v) {
                        let w = w as usize;
                        if self.edge[e as usize] && self.alive[w] && !seen[w] {
                            seen[w] = true;
                            members.push(w);
                        }
                    }
                }
                for &v in &members {
                    self.kill(v);
                }
                self.counts.detached_particles += members.len();
                changed = true;
            }
        }
        changed
    }

    /// Particle `v` is left with fewer than 2 bonds (a bottom particle only
    /// when bond-less).
    fn strippable(&self, v: usize) -> bool {
        self.alive[v] && (self.deg[v] == 0 || (!self.bottom[v] && self.deg[v] < 2))
    }

    /// Step 2: strip particles with fewer than 2 bonds, repeatedly.
    fn strip_dangling(&mut self) -> bool {
        let (g, n) = (self.g, self.n);
        let mut changed = false;
        let mut queue: Vec<usize> = (0..n).filter(|&v| self.strippable(v)).collect();
        while let Some(v) = queue.pop() {
            if !self.strippable(v) {
                continue;
            }
            let nb_of_v: Vec<usize> = g
                .nbrs(v)
                .iter()
                .filter(|&&(w, e)| self.edge[e as usize] && (w as usize) < n)
                .map(|&(w, _)| w as usize)
                .collect();
            self.kill(v);
            self.counts.dangling += 1;
            changed = true;
            for w in nb_of_v {
                if self.strippable(w) {
                    queue.push(w);
                }
            }
        }
        changed
    }

    /// Step 3: remove the clusters hanging by one bond (bridges of the
    /// ground-augmented graph).
    fn remove_hanging(&mut self) -> bool {
        let hang = hanging(self.g, self.n, &self.alive, &self.edge);
        if hang.1 == 0 {
            return false;
        }
        self.counts.hanging_clusters += hang.1;
        for v in 0..self.n {
            if hang.0[v] {
                self.kill(v);
                self.counts.hanging_particles += 1;
            }
        }
        true
    }
}

/// Iterative Tarjan bridge search from the ground. Returns the particles on
/// the far side of some bridge and the number of outermost such clusters.
fn hanging(g: &Graph, ground: usize, alive: &[bool], edge: &[bool]) -> (Vec<bool>, usize) {
    let nn = alive.len();
    const UNSEEN: usize = usize::MAX;
    let mut pre = vec![UNSEEN; nn];
    let mut low = vec![0usize; nn];
    let mut parent = vec![UNSEEN; nn];
    let mut parent_edge = vec![u32::MAX; nn];
    let mut order = Vec::new();
    let mut cursor = vec![0usize; nn];
    let mut counter = 0;
    let mut stack = vec![ground];
    pre[ground] = counter;
    low[ground] = counter;
    counter += 1;
    order.push(ground);
    let mut root_of_cut = vec![false; nn];
    while let Some(&v) = stack.last() {
        let nbrs = g.nbrs(v);
        if cursor[v] < nbrs.len() {
            let (w, e) = nbrs[cursor[v]];
            cursor[v] += 1;
            let w = w as usize;
            if !edge[e as usize] || !alive[w] || e == parent_edge[v] {
                continue;
            }
            if pre[w] == UNSEEN {
                pre[w] = counter;
                low[w] = counter;
                counter += 1;
                parent[w] = v;
                parent_edge[w] = e;
                order.push(w);
                stack.push(w);
            } else {
                low[v] = low[v].min(pre[w]);
            }
        } else {
            stack.pop();
            if let Some(&p) = stack.last() {
                low[p] = low[p].min(low[v]);
                if low[v] > pre[p] {
                    root_of_cut[v] = true;
                }
            }
        }
    }
    let mut removed = vec![false; nn];
    let mut clusters = 0;
    for &v in &order[1..] {
        let p = parent[v];
        if removed[p] {
            removed[v] = true;
        } else if root_of_cut[v] {
            removed[v] = true;
            clusters += 1;
        }
    }
    removed.truncate(nn - 1);
    (removed, clusters)
}
