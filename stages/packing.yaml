name: packing
version: 5
doc: >-
  Disk packing of a W × H specimen (random dense, hexagonal or square
  lattice, or imported), its bonds d ≤ (r_i + r_j)(1 + tol) and the mean
  neighbour number N_c (docs/method.md, sections 1 and 5).
params:
  method: {type: enum, values: [random, lattice, file], default: random, doc: "random dense packing, a lattice of equal disks, or an imported file"}
  shape: {type: enum, values: [rectangle, disc], default: rectangle, doc: "rectangle: a W × H specimen; disc: a disc of diameter D carved from a larger packing (random: a square of side D + 4 r_max; lattice: a lattice centred on a site), for the Brazilian test; every disk lies wholly inside the circle, its bonds are those of the source packing, and top/bottom are all false (the test chooses its jaws) (docs/method.md section 4.4)"}
  diameter: {type: float, unit: m, min: 0, exclusive_min: true, optional: true, doc: "disc diameter D (shape disc; width and height are then not used)"}
  lattice: {type: enum, values: [hex, square], default: hex, doc: "lattice kind (method lattice)"}
  nx: {type: int, min: 1, optional: true, doc: "disks in an even row (method lattice); the specimen width is 2 r nx"}
  ny: {type: int, min: 1, optional: true, doc: "rows (method lattice)"}
  radius: {type: float, unit: m, min: 0, exclusive_min: true, optional: true, doc: "constant radius (distribution constant, and lattices); with count and packing_fraction both given it is derived"}
  distribution: {type: enum, values: [constant, uniform, uniform_mean_std], default: constant, doc: "radius distribution (method random)"}
  r_min: {type: float, unit: m, min: 0, exclusive_min: true, optional: true, doc: "smallest radius (distribution uniform)"}
  r_max: {type: float, unit: m, min: 0, exclusive_min: true, optional: true, doc: "largest radius (distribution uniform)"}
  r_mean: {type: float, unit: m, min: 0, exclusive_min: true, optional: true, doc: "mean radius (distribution uniform_mean_std)"}
  r_std: {type: float, unit: m, min: 0, optional: true, doc: "standard deviation of the radius (distribution uniform_mean_std; uniform of half-width √3·std)"}
  width: {type: float, unit: m, default: 0.1, min: 0, exclusive_min: true, doc: "specimen width W (random and file; lattices derive it)"}
  height: {type: float, unit: m, default: 0.1, min: 0, exclusive_min: true, doc: "specimen height H (random and file; lattices derive it)"}
  count: {type: int, min: 1, optional: true, example: 2000, doc: "particle count (random); with packing_fraction, radii are scaled to hit it exactly"}
  packing_fraction: {type: float, min: 0, exclusive_min: true, max: 1.2, optional: true, example: 1.0, doc: "φ = Σπr²/(W·H) (random); the paper uses 1 (slightly overlapping disks)"}
  seed: {type: int, min: 0, default: 1, doc: "ChaCha8 seed (random)"}
  tol: {type: float, min: 0, max: 1, exclusive_max: true, default: 0.0, doc: "bond tolerance: bond when d ≤ (r_i + r_j)(1 + tol); N_c depends on it at φ = 1; YADE's interactionDetectionFactor minus one (1.02 is tol 0.02)"}
  file: {type: path, optional: true, doc: "disks in metres (method file): CSV with a header row naming x, y, r; Parquet with columns x, y, r; or whitespace-separated text: YADE's export.text / textClumps sphere file (x y z r [clumpId], or the columns its #format line names; z must be one plane), a PFC ball list (x y r), or a header line naming the columns; its content hash is part of the key"}
  box: {type: enum, values: [given, bounds], optional: true, doc: "method file: given (absent) takes width × height and the file's coordinates as they are; bounds takes the disks' bounding box, shifting the coordinates so that min(x − r) = min(y − r) = 0 (width and height are then not used), so that the extreme disks touch the platens"}
  slab_thickness: {type: float, unit: m, default: 1.0, min: 0, exclusive_min: true, doc: "thickness t of the slab section, for the a_c column area_slab = 2 r_s t"}
  relax_iterations: {type: int, min: 1, default: 20000, doc: "iteration cap of the overlap relaxation (random)"}
  relax_tolerance: {type: float, min: 0, exclusive_min: true, default: 1.0e-3, doc: "relaxation stops when the RMS unbalanced overlap force is below this many mean radii (dimensionless); 1e-2 is ~4× faster with N_c ~3 % low; 1e-4 is ~3.5× slower, N_c ~0.5 % higher"}
outputs:
  particles:
    doc: one row per disk
    columns: {id: "u32", x: "f64, m", y: "f64, m", r: "f64, m", bottom: "bool: touches the bottom edge", top: "bool: touches the top edge", bonds: "u32: bond count"}
  bonds:
    doc: one row per particle–particle bond (docs/method.md, section 5 geometry)
    columns: {i: "u32", j: "u32 (i < j)", r_s: "f64, m", r_l: "f64, m", d: "f64, m: centre distance", nx: "f64: unit normal", ny: "f64", xc: "f64, m: contact point", yc: "f64, m", area_paper: "f64, m²: π r_s²", area_slab: "f64, m²: 2 r_s t", overlap: "f64, m: r_i + r_j − d"}
summary:
  particles: {doc: "number of disks N"}
  bonds: {doc: "particle–particle bonds"}
  coordination_number: {doc: "N_c = 2 bonds / N"}
  coordination_number_no_rattlers: {doc: "N_c without particles of fewer than 2 bonds"}
  coordination_number_bulk: {doc: "mean bond count of particles more than 4 r̄ from every wall"}
  rattlers: {doc: "particles with fewer than 2 bonds"}
  packing_fraction: {doc: "φ = Σπr²/(W·H); for a disc Σπr²/(πD²/4)"}
  quarter_deviation: {doc: "max over quarters of |φ_q/φ − 1|"}
  fabric_anisotropy: {doc: "2(λ1 − λ2)/(λ1 + λ2) of ⟨n⊗n⟩"}
  overlap_mean: {doc: "mean overlap / r̄_ij"}
  overlap_max: {doc: "max overlap / r̄_ij"}
  bottom_particles: {doc: "disks touching the bottom edge"}
  top_particles: {doc: "disks touching the top edge"}
  boundary_fraction: {doc: "share of disks touching any wall"}
  shape: {doc: "rectangle or disc"}
  diameter: {unit: "m", optional: true, doc: "disc diameter D (shape disc)"}
  width: {unit: "m", doc: "specimen width W (a disc: D)"}
  height: {unit: "m", doc: "specimen height H"}
  r_min: {unit: "m", doc: "smallest radius"}
  r_max: {unit: "m", doc: "largest radius"}
  r_mean: {unit: "m", doc: "mean radius r̄"}
  r_std: {unit: "m", doc: "population standard deviation of the radius"}
  polydispersity: {doc: "r_std / r_mean"}
  rattler_share: {optional: true, doc: "rattlers / N at the end of the relaxation (method random)"}
  relax_converged: {optional: true, doc: "the overlap relaxation reached relax_tolerance (method random)"}
  relax_iterations: {optional: true, doc: "iterations the overlap relaxation ran (method random)"}
  relax_max_force: {optional: true, doc: "largest unbalanced overlap force at the end, in the relaxation's force units (method random)"}
  relax_rms_force: {optional: true, doc: "RMS unbalanced overlap force at the end, compared with relax_tolerance (method random)"}
