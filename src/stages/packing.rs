//! `packing` stage: adapts [`crate::packing`] to artifacts.

use super::choices::{DistributionKind, LatticeKind, PackingBox, PackingMethod, SpecimenShape};
use super::point_file::read_points;
use super::summaries::PackingSummary;
use serde::Deserialize;
use serde_json::{json, Map, Value as Json};

use crate::artifact::{read_parquet, Column, Table};
use crate::model::{Section, Specimen};
use crate::packing::{self, RadiusDistribution, RandomParams, RelaxParams, Size};
use crate::pipeline::stage::{typed_params, Stage, StageContext, StageError};

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PackingParams {
    pub method: PackingMethod,
    pub shape: SpecimenShape,
    /// m (shape disc)
    pub diameter: Option<f64>,
    pub lattice: LatticeKind,
    pub nx: Option<usize>,
    pub ny: Option<usize>,
    /// m
    pub radius: Option<f64>,
    pub distribution: DistributionKind,
    /// m
    pub r_min: Option<f64>,
    /// m
    pub r_max: Option<f64>,
    /// m
    pub r_mean: Option<f64>,
    /// m
    pub r_std: Option<f64>,
    /// m
    pub width: f64,
    /// m
    pub height: f64,
    pub count: Option<usize>,
    pub packing_fraction: Option<f64>,
    pub seed: u64,
    pub tol: f64,
    pub file: Option<String>,
    /// absent: given
    #[serde(rename = "box")]
    pub box_kind: Option<PackingBox>,
    /// m
    pub slab_thickness: f64,
    pub relax_iterations: usize,
    pub relax_tolerance: f64,
}

fn need<T: Copy>(v: Option<T>, name: &str, why: &str) -> Result<T, StageError> {
    v.ok_or_else(|| StageError::bad(format!("parameter `{name}` is required {why}")))
}

impl PackingParams {
    fn disc_diameter(&self) -> Result<f64, StageError> {
        need(self.diameter, "diameter", "with shape disc")
    }

    /// Lattice rows and columns: as given for a rectangle; for a disc, as
    /// given or (when absent) enough to hold the disc with a row to spare.
    fn lattice_dims(&self, r: f64) -> Result<(usize, usize), StageError> {
        match (self.shape, self.nx, self.ny) {
            (_, Some(nx), Some(ny)) => Ok((nx, ny)),
            (SpecimenShape::Disc, nx, ny) => {
                let d = self.disc_diameter()?;
                let (row, col) = match self.lattice {
                    LatticeKind::Hex => (3f64.sqrt() * r, 2.0 * r),
                    LatticeKind::Square => (2.0 * r, 2.0 * r),
                };
                let fit = |n: f64| crate::pipeline::limits::finite_count(n.ceil() + 4.0) as usize;
                Ok((nx.unwrap_or(fit(d / col)), ny.unwrap_or(fit(d / row))))
            }
            (SpecimenShape::Rectangle, nx, ny) => Ok((
                need(nx, "nx", "with method lattice")?,
                need(ny, "ny", "with method lattice")?,
            )),
        }
    }

    fn distribution(&self) -> Result<RadiusDistribution, StageError> {
        Ok(match self.distribution {
            DistributionKind::Constant => {
                // With count and φ both given, the radius is derived: any
                // shape value does.
                let r = match (self.radius, self.count, self.packing_fraction) {
                    (Some(r), _, _) => r,
                    (None, Some(_), Some(_)) => 1.0,
                    _ => {
                        return Err(StageError::bad(
                            "parameter `radius` is required with distribution constant (unless count and packing_fraction are both given)",
                        ))
                    }
                };
                RadiusDistribution::Constant(r)
            }
            DistributionKind::Uniform => RadiusDistribution::Uniform {
                r_min: need(self.r_min, "r_min", "with distribution uniform")?,
                r_max: need(self.r_max, "r_max", "with distribution uniform")?,
            },
            DistributionKind::UniformMeanStd => RadiusDistribution::UniformMeanStd {
                mean: need(self.r_mean, "r_mean", "with distribution uniform_mean_std")?,
                std: need(self.r_std, "r_std", "with distribution uniform_mean_std")?,
            },
        })
    }

    fn size(&self) -> Result<Size, StageError> {
        match (self.count, self.packing_fraction) {
            (Some(n), Some(phi)) => Ok(Size::CountAndFraction {
                count: n,
                fraction: phi,
            }),
            (Some(n), None) => Ok(Size::Count(n)),
            (None, Some(phi)) => Ok(Size::Fraction(phi)),
            (None, None) => Err(StageError::bad(
                "method random needs `count`, `packing_fraction` or both",
            )),
        }
    }

    fn random_params(&self) -> Result<RandomParams, StageError> {
        let radii = self.distribution()?;
        let size = self.size()?;
        let (width, height, size) = match self.shape {
            SpecimenShape::Rectangle => (self.width, self.height, size),
            SpecimenShape::Disc => {
                let d = self.disc_diameter()?;
                // With count and φ both given the radii are scaled to them:
                // the largest radius is that of the scaled distribution.
                let r_max = match size {
                    Size::CountAndFraction { count, fraction } => {
                        let disc_area = 0.25 * std::f64::consts::PI * d * d;
                        let mean_square =
                            fraction * disc_area / (count as f64 * std::f64::consts::PI);
                        radii.bounds().1 * (mean_square / radii.mean_square()).sqrt()
                    }
                    _ => radii.bounds().1,
                };
                let side = packing::disc::source_side(d, r_max);
                let scaled = |n| packing::disc::source_count(n, d, side);
                let size = match size {
                    Size::Count(n) => Size::Count(scaled(n)),
                    Size::CountAndFraction { count, fraction } => Size::CountAndFraction {
                        count: scaled(count),
                        fraction,
                    },
                    f @ Size::Fraction(_) => f,
                };
                (side, side, size)
            }
        };
        Ok(RandomParams {
            width,
            height,
            radii,
            size,
            seed: self.seed,
            tol: self.tol,
            relax: RelaxParams {
                max_iterations: self.relax_iterations,
                ..RelaxParams::default()
            },
        })
    }
}

fn bad(e: packing::PackingError) -> StageError {
    use packing::PackingError as P;
    match e {
        P::Unjammed { .. } => StageError::failed(e.to_string()),
        other => StageError::bad(other.to_string()),
    }
}

pub struct PackingStage;

impl PackingStage {
    fn build(
        &self,
        p: &PackingParams,
        base: &std::path::Path,
    ) -> Result<(Specimen, Map<String, Json>), StageError> {
        let mut extra = Map::new();
        let spec = match p.method {
            PackingMethod::Lattice => {
                let r = need(p.radius, "radius", "with method lattice")?;
                let (nx, ny) = p.lattice_dims(r)?;
                match p.lattice {
                    LatticeKind::Hex => packing::hexagonal(nx, ny, r, p.tol),
                    LatticeKind::Square => packing::square(nx, ny, r, p.tol),
                }
                .map_err(bad)?
            }
            PackingMethod::File => {
                let f = p.file.as_deref().ok_or_else(|| {
                    StageError::bad("parameter `file` is required with method file")
                })?;
                let full = base.join(f);
                let (mut x, mut y, r) = read_points(&full.display().to_string())?;
                let (width, height) = match p.box_kind.unwrap_or(PackingBox::Given) {
                    PackingBox::Given => (p.width, p.height),
                    PackingBox::Bounds => packing::shift_to_bounds(&mut x, &mut y, &r)
                        .ok_or_else(|| StageError::bad(format!("{f}: no disks")))?,
                };
                check_imported(f, &r, width, height)?;
                packing::from_points(x, y, r, width, height, p.tol).map_err(|e| {
                    let hint = match (p.box_kind, &e) {
                        (
                            None | Some(PackingBox::Given),
                            packing::PackingError::PointOutside { .. },
                        ) => " (give `box: bounds` to take the box from the file's disks)",
                        _ => "",
                    };
                    StageError::bad(format!("{f}: {e}{hint}"))
                })?
            }
            PackingMethod::Random => {
                let (s, rep) = packing::random_with_report(&p.random_params()?).map_err(bad)?;
                extra.insert("relax_iterations".into(), json!(rep.iterations));
                extra.insert("relax_converged".into(), json!(rep.converged));
                extra.insert("relax_max_force".into(), json!(rep.max_force));
                extra.insert("relax_rms_force".into(), json!(rep.rms_force));
                extra.insert("rattler_share".into(), json!(rep.rattler_share));
                s
            }
        };
        let spec = match p.shape {
            SpecimenShape::Rectangle => spec,
            SpecimenShape::Disc => carve(p, &spec)?,
        };
        Ok((spec, extra))
    }
}

/// The disc of a `shape: disc` packing carved from its source: centred on
/// the lattice site nearest the lattice's centre, or on the centre of a
/// random or imported packing's box.
fn carve(p: &PackingParams, source: &Specimen) -> Result<Specimen, StageError> {
    let d = p.disc_diameter()?;
    let mid = [0.5 * source.width, 0.5 * source.height];
    let centre = match p.method {
        PackingMethod::Lattice => {
            let k = packing::disc::nearest_particle(source, mid)
                .ok_or_else(|| StageError::bad("the lattice has no disk"))?;
            [source.x[k], source.y[k]]
        }
        PackingMethod::Random | PackingMethod::File => mid,
    };
    if d > source.width.min(source.height) {
        return Err(StageError::bad(format!(
            "parameter `diameter` = {d} m: larger than the {} × {} m packing it is carved from (with method file, width and height are the file's box)",
            source.width, source.height
        )));
    }
    let disc = packing::disc::carve_disc(source, centre, d).map_err(bad)?;
    if disc.len() < 2 {
        return Err(StageError::bad(format!(
            "parameter `diameter` = {d} m holds {} disk(s): a disc specimen needs at least 2",
            disc.len()
        )));
    }
    Ok(disc)
}

/// Memory per disk of a packing (particles and bonds tables, relaxation
/// state, Verlet lists and cell grid; measured ≈ 1.1 KB at 2·10⁵ disks).
const BYTES_PER_DISK: f64 = 1200.0;

/// Lengths are metres of a laboratory specimen: between 1 nm and 1 km, so
/// that squares, products and quotients of them stay normal floats.
pub const LENGTH_RANGE: (f64, f64) = (1e-9, 1e3);

fn check_length(name: &str, x: f64) -> Result<(), StageError> {
    let (lo, hi) = LENGTH_RANGE;
    // r_std may be 0 (equal disks).
    if name == "r_std" && x == 0.0 {
        return Ok(());
    }
    if !(lo..=hi).contains(&x) {
        return Err(StageError::bad(format!(
            "parameter `{name}` = {x:e} m: expected a length between {lo:e} m and {hi:e} m"
        )));
    }
    Ok(())
}

/// Largest packing fraction of an imported packing (that of the generator).
const MAX_IMPORT_FRACTION: f64 = 1.2;

/// Imported radii are lengths of a laboratory specimen (at least 1 nm, at
/// most the specimen's larger side) and cover at most φ = 1.2 of it: a file
/// in the wrong units or with stacked disks is refused, not packed.
/// Non-finite and non-positive values are left to the import's own checks.
fn check_imported(file: &str, r: &[f64], width: f64, height: f64) -> Result<(), StageError> {
    let (lo, hi) = (LENGTH_RANGE.0, width.max(height));
    let mut area = 0.0;
    for (k, &rk) in r.iter().enumerate() {
        if !(rk.is_finite() && rk > 0.0) {
            return Ok(());
        }
        if !(lo..=hi).contains(&rk) {
            return Err(StageError::bad(format!(
                "{file}: particle {k}: r = {rk:e} m is outside [{lo:e}, {hi:e}] m (at least 1 nm, at most the specimen's larger side)"
            )));
        }
        area += std::f64::consts::PI * rk * rk;
    }
    let phi = area / (width * height);
    if phi > MAX_IMPORT_FRACTION {
        return Err(StageError::bad(format!(
            "{file}: the imported disks cover φ = Σπr²/(W·H) = {phi:.4} of the {width} × {height} m specimen, more than the {MAX_IMPORT_FRACTION} a packing may have (radii in the wrong units, or disks stacked on each other?)"
        )));
    }
    Ok(())
}

fn check_disks(what: &str, n: f64) -> Result<(), StageError> {
    let n = crate::pipeline::limits::finite_count(n);
    if n > u32::MAX as f64 {
        return Err(StageError::bad(format!(
            "{what}: {n:e} disks, more than the {} particle ids a packing can hold",
            u32::MAX
        )));
    }
    crate::pipeline::limits::check_memory(what, n, BYTES_PER_DISK).map_err(StageError::bad)
}

impl Stage for PackingStage {
    fn validate(&self, params: &crate::pipeline::params::Params) -> Result<(), StageError> {
        let p: PackingParams = typed_params("packing", params)?;
        // The geometry must be representable before anything is derived
        // from it (a radius of 1e308 squares to infinity, a subnormal one
        // divides to infinity).
        for (name, v) in [
            ("radius", p.radius),
            ("r_min", p.r_min),
            ("r_max", p.r_max),
            ("r_mean", p.r_mean),
            ("r_std", p.r_std),
            ("width", Some(p.width)),
            ("height", Some(p.height)),
            ("slab_thickness", Some(p.slab_thickness)),
        ] {
            if let Some(x) = v {
                check_length(name, x)?;
            }
        }
        if p.shape == SpecimenShape::Disc {
            check_length("diameter", p.disc_diameter()?)?;
        }
        match p.method {
            PackingMethod::Lattice => {
                let r = need(p.radius, "radius", "with method lattice")?;
                let (nx, ny) = p.lattice_dims(r)?;
                let (nx, ny) = (nx as f64, ny as f64);
                check_disks(&format!("a {nx} × {ny} lattice (`nx` × `ny`)"), nx * ny)?;
            }
            PackingMethod::File => {
                p.file.as_deref().ok_or_else(|| {
                    StageError::bad("parameter `file` is required with method file")
                })?;
            }
            PackingMethod::Random => {
                let d = p.distribution()?;
                d.validate().map_err(bad)?;
                let rp = p.random_params()?;
                let (size, width, height) = (rp.size, rp.width, rp.height);
                let n = packing::radius::particle_count(&d, size, width, height).map_err(bad)?;
                let what = match size {
                    Size::Fraction(_) => format!(
                        "`packing_fraction` in a {width} × {height} m box (derives {n} disks)"
                    ),
                    _ => format!("`count` = {n} disks"),
                };
                check_disks(&what, n as f64)?;
                let (_, rmax) = d.bounds();
                if let Size::Count(_) = size {
                    if 2.0 * rmax > width.min(height) {
                        return Err(StageError::bad(format!(
                            "specimen width × height = {width} × {height} is too small for one particle of radius {rmax}"
                        )));
                    }
                }
            }
        }
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<Map<String, Json>, StageError> {
        let p: PackingParams = ctx.typed()?;
        ctx.progress(0, 1, "packing");
        let (s, extra) = self.build(&p, ctx.base_dir)?;
        let st = packing::statistics(&s, p.tol);
        let degrees = packing::stats::degrees(&s);
        ctx.write_table(
            "particles",
            &Table::new()
                .with("id", Column::U32((0..s.len() as u32).collect()))
                .with("x", Column::F64(s.x.clone()))
                .with("y", Column::F64(s.y.clone()))
                .with("r", Column::F64(s.r.clone()))
                .with("bottom", Column::Bool(s.bottom.clone()))
                .with("top", Column::Bool(s.top.clone()))
                .with("bonds", Column::U32(degrees)),
        )?;
        let g = packing::bond_geometry(&s, Section::Paper);
        let t = p.slab_thickness;
        let f = |k: fn(&packing::BondGeometry) -> f64| Column::F64(g.iter().map(k).collect());
        ctx.write_table(
            "bonds",
            &Table::new()
                .with("i", Column::U32(g.iter().map(|b| b.i).collect()))
                .with("j", Column::U32(g.iter().map(|b| b.j).collect()))
                .with("r_s", f(|b| b.r_s))
                .with("r_l", f(|b| b.r_l))
                .with("d", f(|b| b.d))
                .with("nx", f(|b| b.n[0]))
                .with("ny", f(|b| b.n[1]))
                .with("xc", f(|b| b.xc[0]))
                .with("yc", f(|b| b.xc[1]))
                .with("area_paper", f(|b| b.area))
                .with(
                    "area_slab",
                    Column::F64(g.iter().map(|b| 2.0 * b.r_s * t).collect()),
                )
                .with("overlap", f(|b| b.overlap)),
        )?;
        ctx.progress(1, 1, "done");
        let mut m = Map::new();
        m.insert("particles".into(), json!(st.particles));
        m.insert("bonds".into(), json!(st.bonds));
        m.insert("coordination_number".into(), json!(st.coordination_number));
        m.insert(
            "coordination_number_no_rattlers".into(),
            json!(st.coordination_number_no_rattlers),
        );
        m.insert(
            "coordination_number_bulk".into(),
            json!(st.coordination_number_bulk),
        );
        m.insert("rattlers".into(), json!(st.rattlers));
        m.insert(
            "packing_fraction".into(),
            json!(match p.shape {
                SpecimenShape::Rectangle => st.packing_fraction,
                SpecimenShape::Disc => packing::disc::disc_packing_fraction(&s),
            }),
        );
        m.insert("shape".into(), json!(p.shape.name()));
        if p.shape == SpecimenShape::Disc {
            m.insert("diameter".into(), json!(s.width));
        }
        m.insert("quarter_deviation".into(), json!(st.quarter_deviation));
        m.insert("fabric_anisotropy".into(), json!(st.fabric_anisotropy));
        m.insert("overlap_mean".into(), json!(st.overlap_mean));
        m.insert("overlap_max".into(), json!(st.overlap_max));
        m.insert("r_mean".into(), json!(st.r_mean));
        m.insert("r_std".into(), json!(st.r_std));
        m.insert("r_min".into(), json!(st.r_min));
        m.insert("r_max".into(), json!(st.r_max));
        m.insert("polydispersity".into(), json!(st.polydispersity));
        m.insert("boundary_fraction".into(), json!(st.boundary_fraction));
        m.insert("width".into(), json!(s.width));
        m.insert("height".into(), json!(s.height));
        m.insert(
            "bottom_particles".into(),
            json!(s.bottom.iter().filter(|&&b| b).count()),
        );
        m.insert(
            "top_particles".into(),
            json!(s.top.iter().filter(|&&b| b).count()),
        );
        m.extend(extra);
        Ok(m)
    }
}

/// Refuse a disc packing where a rectangle is needed (a disc has no top
/// and bottom rows to load): `stage` names the consumer.
pub fn require_rectangle(
    input: &crate::pipeline::stage::InputRef,
    stage: &str,
) -> Result<(), StageError> {
    if input.summary_as::<PackingSummary>()?.shape == SpecimenShape::Disc {
        return Err(StageError::bad(format!(
            "input `packing` ({}) is a disc: {stage} loads a rectangle's top and bottom rows; a disc is for brazilian_test",
            input.id
        )));
    }
    Ok(())
}

/// Rebuild the [`Specimen`] from a packing stage's artifacts.
pub fn load_specimen(input: &crate::pipeline::stage::InputRef) -> Result<Specimen, StageError> {
    let path = input.output("particles")?;
    let ps = path.display().to_string();
    let (pt, _) = read_parquet(path)?;
    let bpath = input.output("bonds")?;
    let bs = bpath.display().to_string();
    let (bt, _) = read_parquet(bpath)?;
    let i = bt.u32s(&bs, "i")?;
    let j = bt.u32s(&bs, "j")?;
    let PackingSummary { width, height, .. } = input.summary_as()?;
    Ok(Specimen {
        width,
        height,
        x: pt.f64s(&ps, "x")?,
        y: pt.f64s(&ps, "y")?,
        r: pt.f64s(&ps, "r")?,
        bonds: i.into_iter().zip(j).map(|(a, b)| [a, b]).collect(),
        bottom: pt.bools(&ps, "bottom")?,
        top: pt.bools(&ps, "top")?,
    })
}
