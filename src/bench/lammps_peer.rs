//! The LAMMPS peer of `bpmcal bench` (compression group): bpmcal's own
//! compression specimen and bonds run by LAMMPS's bonded-particle package
//! (BPM: `atom_style bpm/sphere`, `bond_style bpm/rotational`, one bond type
//! per bond carrying bpmcal's kn, ks, σ_t·a_c and c·a_c), the same disk
//! masses (ρ π r² t, I = m r²/2), the same time step, Cundall local damping
//! on the free disks, the platen disks of bpmcal's edge rule held (bottom)
//! or moved down at the platen speed (top) from step 0, frictional Hooke
//! contacts for non-bonded pairs. No bond breaks and no contact forms in
//! the 2 000 timed steps, so both codes do the same work: every bond,
//! every step.
//!
//! LAMMPS comes from PyPI: `pip install 'lammps[mpi]'` (the wheel has BPM,
//! and `mpich` for two ranks); `scripts/install-lammps.sh` installs it into
//! virtual environment `.venv-lammps` in the working directory. The bench
//! finds `lmp` through `$BPMCAL_LAMMPS`, then `.venv-lammps/bin/lmp`, then
//! `PATH`, and `mpirun` beside `lmp`; without it the rows say they were
//! skipped and why.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::compression::{peer_failed, peer_run, PeerRun};
use super::{skipped, Row};
use crate::dem::{CompressionParams, Engine};
use crate::model::Specimen;

/// The LAMMPS input: reads `pack.data`, `bondcoeffs.lmp`, `groups.lmp`;
/// prints `RESULT <sig_top>` after the run; LAMMPS's own "Loop time" line
/// is the timed part.
pub const INPUT: &str = r#"# bpmcal bench: the LAMMPS BPM peer (see src/bench/lammps_peer.rs)
units           si
dimension       2
boundary        f f p
atom_style      bpm/sphere
atom_modify     map array
newton          on off
comm_modify     vel yes cutoff ${cutoff}
special_bonds   lj 0 1 1 coul 1 1 1
read_data       pack.data
pair_style      gran/hooke/history ${kn} ${kt} 0.0 0.0 ${mu} 0
pair_coeff      * *
bond_style      bpm/rotational smooth no
include         bondcoeffs.lmp
include         groups.lmp
group           plat union bot top
group           free subtract all plat
variable        m atom v_rho*PI*radius*radius*v_thick
set             group all mass v_m
neighbor        ${skin} bin
neigh_modify    every 1 delay 0 check yes
timestep        ${dt}
fix             integ all nve/bpm/sphere disc
fix             damp free damping/cundall ${damping} ${damping}
fix             fbot bot setforce NULL 0.0 NULL
fix             ftop top setforce NULL 0.0 NULL
fix             e2d all enforce2d
velocity        top set NULL -${vel} NULL units box
velocity        bot set NULL 0.0 NULL units box
variable        sig_top equal f_ftop[2]/(v_W*v_thick)
thermo_style    custom step v_sig_top
thermo          ${nsteps}
run             ${nsteps}
print           "RESULT ${sig_top}"
"#;

/// The peer's three generated files and the `-var` values of [`INPUT`].
pub struct LammpsModel {
    pub data: String,
    pub bond_coeffs: String,
    pub groups: String,
    pub vars: Vec<(&'static str, String)>,
}

/// bpmcal's model of `s` under `p` as LAMMPS input: per-bond stiffnesses
/// and strengths by bpmcal's stiffness formula (eqs 1, 5, 6 times α), the
/// masses, the time step `dt` and the damping of `p`.
pub fn lammps_model(s: &Specimen, p: &CompressionParams, dt: f64, steps: u64) -> LammpsModel {
    let mat = &p.engine.material;
    let g = mat.shear_modulus();
    let rbar = s.mean_radius();
    let t = mat.section.thickness(rbar);
    let nb = s.bonds.len();
    let margin = 0.1 * s.height;
    let mut data = format!(
        "bpmcal specimen ({} disks, {nb} bonds)\n\n{} atoms\n1 atom types\n{nb} bonds\n{nb} bond types\n\n\
         {:.12e} {:.12e} xlo xhi\n{:.12e} {:.12e} ylo yhi\n-0.0005 0.0005 zlo zhi\n\nAtoms # bpm/sphere\n\n",
        s.len(),
        s.len(),
        -margin,
        s.width + margin,
        -margin,
        s.height + margin,
    );
    for i in 0..s.len() {
        // atom-ID molecule-ID atom-type diameter density x y z (the mass is set in the input)
        let _ = writeln!(
            data,
            "{} 0 1 {:.15e} 1.0 {:.15e} {:.15e} 0",
            i + 1,
            2.0 * s.r[i],
            s.x[i],
            s.y[i]
        );
    }
    data.push_str("\nBonds\n\n");
    let mut bond_coeffs = String::new();
    let mut kn_sum = 0.0;
    let mut d_max: f64 = 0.0;
    for (k, &[i, j]) in s.bonds.iter().enumerate() {
        let (ri, rj) = (s.r[i as usize], s.r[j as usize]);
        let (kn, ks) = mat
            .stiffness
            .bond(mat.section, mat.youngs_modulus, g, mat.alpha, ri, rj);
        let ac = mat.section.contact_area(ri.min(rj));
        let (fr, fs) = (
            (mat.tensile_strength * ac).min(1e30),
            (mat.cohesion * ac).min(1e30),
        );
        kn_sum += kn;
        let (dx, dy) = (
            s.x[j as usize] - s.x[i as usize],
            s.y[j as usize] - s.y[i as usize],
        );
        d_max = d_max.max(dx.hypot(dy));
        let _ = writeln!(data, "{} {} {} {}", k + 1, k + 1, i + 1, j + 1);
        // kr ks kt kb Fcr Fcs Tcb Tct gn gs gr gt: no bending or twisting
        // stiffness (bpmcal's bonds carry no moment), no bond damping
        let _ = writeln!(
            bond_coeffs,
            "bond_coeff {} {kn:.15e} {ks:.15e} 0 0 {fr:.15e} {fs:.15e} 1e30 1e30 0 0 0 0",
            k + 1
        );
    }
    let ids = |flags: &[bool]| -> String {
        flags
            .iter()
            .enumerate()
            .filter(|(_, &f)| f)
            .map(|(i, _)| (i + 1).to_string())
            .collect::<Vec<_>>()
            .join(" ")
    };
    let groups = format!(
        "variable thick equal {t:.15e}\nvariable rho equal {:.15e}\nvariable W equal {:.15e}\ngroup bot id {}\ngroup top id {}\n",
        mat.density * p.engine.time_step.mass_scaling,
        s.width,
        ids(&s.bottom),
        ids(&s.top),
    );
    let kn_mean = kn_sum / nb.max(1) as f64;
    let vars = vec![
        ("nsteps", steps.to_string()),
        ("vel", format!("{:.15e}", p.platen_velocity)),
        ("dt", format!("{dt:.15e}")),
        ("damping", format!("{}", p.engine.damping.local)),
        ("kn", format!("{kn_mean:.15e}")),
        ("kt", format!("{:.15e}", kn_mean * g / mat.youngs_modulus)),
        (
            "mu",
            format!("{:.15e}", mat.friction_angle_deg.to_radians().tan()),
        ),
        ("skin", format!("{:.6e}", 0.05 * rbar)),
        ("cutoff", format!("{:.6e}", 1.5 * d_max)),
    ];
    LammpsModel {
        data,
        bond_coeffs,
        groups,
        vars,
    }
}

impl LammpsModel {
    /// Write `in.peer` and the three files it reads into `dir` (created).
    pub fn write(&self, dir: &Path) -> std::io::Result<()> {
        std::fs::create_dir_all(dir)?;
        std::fs::write(dir.join("in.peer"), INPUT)?;
        std::fs::write(dir.join("pack.data"), &self.data)?;
        std::fs::write(dir.join("bondcoeffs.lmp"), &self.bond_coeffs)?;
        std::fs::write(dir.join("groups.lmp"), &self.groups)
    }
}

/// `lmp` with BPM: `$BPMCAL_LAMMPS`, `./.venv-lammps`, or `PATH`.
pub fn find_lmp() -> Option<PathBuf> {
    let candidates = [
        std::env::var_os("BPMCAL_LAMMPS").map(PathBuf::from),
        Some(PathBuf::from(".venv-lammps/bin/lmp")),
        Some(PathBuf::from("lmp")),
    ];
    let absolute = |c: PathBuf| {
        if c.components().count() > 1 {
            c.canonicalize().unwrap_or(c)
        } else {
            c
        }
    };
    candidates.into_iter().flatten().map(absolute).find(|c| {
        std::process::Command::new(c)
            .arg("-h")
            .stdout(std::process::Stdio::piped())
            .output()
            .is_ok_and(|o| o.status.success() && String::from_utf8_lossy(&o.stdout).contains("BPM"))
    })
}

/// One LAMMPS run in `dir` on `ranks` MPI ranks: (loop wall s, σ_top Pa).
pub fn run_lammps(
    lmp: &Path,
    dir: &Path,
    ranks: usize,
    vars: &[(&str, String)],
) -> Result<(f64, f64), String> {
    let mut cmd = if ranks > 1 {
        let mpirun = lmp.with_file_name("mpirun");
        let mut c = std::process::Command::new(if mpirun.exists() {
            mpirun
        } else {
            PathBuf::from("mpirun")
        });
        c.args(["-np", &ranks.to_string()]).arg(lmp);
        c
    } else {
        std::process::Command::new(lmp)
    };
    cmd.args(["-in", "in.peer", "-log", "log.peer", "-screen", "none"]);
    for (k, v) in vars {
        cmd.args(["-var", k, v]);
    }
    let o = cmd
        .current_dir(dir)
        .env("OMP_NUM_THREADS", "1")
        .output()
        .map_err(|e| e.to_string())?;
    let log = std::fs::read_to_string(dir.join("log.peer")).unwrap_or_default();
    let loop_s = log.lines().find_map(|l| {
        l.strip_prefix("Loop time of ")?
            .split_whitespace()
            .next()?
            .parse::<f64>()
            .ok()
    });
    let sig = log
        .lines()
        .find_map(|l| l.strip_prefix("RESULT ")?.trim().parse::<f64>().ok());
    match (loop_s, sig) {
        (Some(t), Some(s)) => Ok((t, s)),
        _ => Err(format!(
            "no loop time in the LAMMPS log (exit {:?}): {}",
            o.status.code(),
            log.lines()
                .rev()
                .find(|l| l.contains("ERROR"))
                .unwrap_or("")
        )),
    }
}

/// bpmcal against LAMMPS BPM on `s`, `steps` steps, one thread against one
/// rank and two threads against two ranks, back to back.
pub fn lammps_peer(s: &Specimen, p: &CompressionParams, res: &str, rows: &mut Vec<Row>) {
    let steps = p.max_steps;
    let case =
        |t: usize| format!("peer: LAMMPS BPM (bpm/rotational), {steps} steps, {t} thread(s)");
    let Some(lmp) = find_lmp() else {
        rows.push(skipped(
            "compression",
            &case(1),
            "LAMMPS with the BPM package not found ($BPMCAL_LAMMPS, .venv-lammps, PATH); scripts/install-lammps.sh installs it",
        ));
        return;
    };
    // one step more: bpmcal's series row `steps` holds the forces after
    // `steps` steps, LAMMPS's `run steps` its last
    let mut p = p.clone();
    p.max_steps = steps + 1;
    p.output_interval = steps;
    let dt = match Engine::new(s, &p.engine) {
        Ok(e) => e.dt,
        Err(e) => return rows.push(skipped("compression", &case(1), &e.to_string())),
    };
    let model = lammps_model(s, &p, dt, steps);
    let dir = std::env::temp_dir().join(format!("bpmcal-lammps-peer-{}", super::unique()));
    if let Err(e) = model.write(&dir) {
        return rows.push(skipped(
            "compression",
            &case(1),
            &format!("{}: {e}", dir.display()),
        ));
    }
    for threads in [1usize, 2] {
        let steal = super::StealMeter::start();
        let bpm = peer_run(s, &p, threads);
        let lammps = run_lammps(&lmp, &dir, threads, &model.vars);
        match (bpm, lammps) {
            (
                Ok(
                    bpm @ PeerRun {
                        loop_s: bw,
                        steps: bsteps,
                        last_stress: bsig,
                        ..
                    },
                ),
                Ok((lw, lsig)),
            ) => rows.push(Row {
                stage: "compression".into(),
                case: case(threads),
                resolution: res.to_string(),
                time_s: lw,
                error: None,
                reference: "the same packing, bonds, kn/ks, masses, dt and damping in LAMMPS BPM (PyPI wheel), LAMMPS's loop time against bpmcal's".into(),
                note: format!(
                    "bpmcal {} for {bsteps} steps, LAMMPS {lw:.2} s for {steps} on {threads} MPI rank(s): bpmcal {:.1}× faster per step; σ_top at the last step LAMMPS/bpmcal {:.3} ({:.3} / {:.3} MPa); {} bonds; {threads} thread(s), steal {:.0} %, load {}",
                    bpm.loop_text(),
                    (lw / steps as f64) / (bw / bsteps as f64),
                    lsig / bsig,
                    lsig / 1e6,
                    bsig / 1e6,
                    s.bonds.len(),
                    100.0 * steal.share(),
                    super::loadavg()
                ),
            }),
            (b, l) => rows.push(peer_failed(&case(threads), b.err(), "LAMMPS", l.err())),
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
