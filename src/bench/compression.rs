//! Compression test: time-step safety factor and mass scaling → error in
//! Young's modulus and peak stress against the finest run, wall time and
//! bond-steps/s.

use super::{note, skipped, timed, Row};
use crate::dem::{run_compression, CompressionParams, CompressionSummary, EngineParams, TimeStep};
use crate::model::Specimen;
use crate::packing::{random, RadiusDistribution, RandomParams, RelaxParams, Size};

/// The paper's compression specimen distribution (r uniform 0.228–0.422 mm,
/// φ = 0.895) in a `width` × `height` box (5 × 10 cm: 13 097 disks).
pub fn specimen(width: f64, height: f64) -> Result<Specimen, String> {
    random(&RandomParams {
        width,
        height,
        radii: RadiusDistribution::Uniform {
            r_min: 0.228e-3,
            r_max: 0.422e-3,
        },
        size: Size::Fraction(0.895),
        seed: 3,
        tol: 0.0,
        relax: RelaxParams::default(),
    })
    .map_err(|e| e.to_string())
}

pub fn params(safety: f64, mass_scaling: f64) -> CompressionParams {
    CompressionParams {
        engine: EngineParams {
            time_step: TimeStep {
                safety,
                mass_scaling,
                ..TimeStep::default()
            },
            ..EngineParams::default()
        },
        platen_velocity: 0.05,
        max_strain: 5e-3,
        max_steps: 2_000_000,
        output_interval: 50,
        ..CompressionParams::default()
    }
}

/// The group's specimen (5 × 10 cm, or 2 × 4 cm with `quick`) and its
/// resolution text.
pub(super) fn bench_specimen(quick: bool) -> Result<(Specimen, String), String> {
    let (w, h) = if quick { (0.02, 0.04) } else { (0.05, 0.1) };
    let s = specimen(w, h)?;
    let res = format!(
        "{} particles, {} bonds, {:.0} × {:.0} mm",
        s.len(),
        s.bonds.len(),
        w * 1e3,
        h * 1e3
    );
    Ok((s, res))
}

pub fn run(quick: bool, rows: &mut Vec<Row>) -> Result<(), String> {
    let (s, res) = bench_specimen(quick)?;
    // finest first: it is the reference
    let cases = [
        (0.2, 1.0),
        (0.5, 1.0),
        (0.9, 1.0),
        (0.5, 10.0),
        (0.5, 100.0),
    ];
    let mut reference: Option<(f64, f64)> = None;
    for (safety, ms) in cases {
        let p = params(safety, ms);
        let (r, wall, cpu) = timed(|| run_compression(&s, &p, &mut |_| {}));
        let r = r.map_err(|e| format!("compression safety {safety} mass {ms}: {e}"))?;
        let m = r.summary;
        let (e_ref, s_ref) = *reference.get_or_insert((m.youngs_modulus, m.peak_stress));
        let de = (m.youngs_modulus - e_ref).abs() / e_ref;
        let ds = (m.peak_stress - s_ref).abs() / s_ref;
        rows.push(Row {
            stage: "compression".into(),
            case: format!("safety {safety}, mass scaling {ms}"),
            resolution: res.clone(),
            time_s: wall,
            error: Some(de.max(ds)),
            reference: "finest run (safety 0.2, mass scaling 1): max of E and peak-stress errors".into(),
            note: note(
                &format!(
                    "E {:.3} GPa (err {de:.1e}), peak {:.2} MPa (err {ds:.1e}); {} steps, dt {:.2e} s = {:.2}·dt_crit; {:.1} M bond-steps/s; stop {:?}, {} breaks, ledger closure {:.1e}, loading/transit {:.0}",
                    m.youngs_modulus / 1e9,
                    m.peak_stress / 1e6,
                    m.steps,
                    m.dt,
                    m.dt / m.dt_critical,
                    m.bond_steps_per_s / 1e6,
                    m.stop_reason,
                    m.breaks,
                    m.ledger_closure,
                    m.loading_over_transit
                ),
                cpu,
            ),
        });
    }
    // one thread against two
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .map_err(|e| e.to_string())?;
    let p = params(0.5, 1.0);
    let (r, wall, cpu) = pool.install(|| timed(|| run_compression(&s, &p, &mut |_| {})));
    let m = r.map_err(|e| e.to_string())?.summary;
    rows.push(Row {
        stage: "compression".into(),
        case: "safety 0.5, mass scaling 1, ONE thread".into(),
        resolution: res.clone(),
        time_s: wall,
        error: None,
        reference: "throughput row (same run as above, 1 rayon thread)".into(),
        note: format!(
            "{:.1} M bond-steps/s on 1 thread ({} threads in summary); {} steps; CPU {cpu:.2} s; load {}",
            m.bond_steps_per_s / 1e6,
            m.threads,
            m.steps,
            super::loadavg()
        ),
    });
    yade_peer(&s, &res, rows);
    let mut p = params(0.5, 1.0);
    p.max_steps = PEER_STEPS;
    p.ramp_time = Some(0.0);
    let case =
        format!("two cores: {PEER_STEPS} steps, 2 threads against 1, and the machine's ceiling");
    rows.push(two_core_ceiling(&s, &p, &case, &res, CEILING_ROUNDS)?);
    // LAMMPS BPM: bpmcal's own stiffness ratio, a fixed step count, the
    // platen's speed from step 0 (the peer has no ramp)
    let mut p = params(0.5, 1.0);
    p.max_steps = PEER_STEPS;
    p.ramp_time = Some(0.0);
    super::lammps_peer::lammps_peer(&s, &p, &res, rows);
    Ok(())
}

/// The YADE peer's script (see its header).
const YADE_PEER: &str = include_str!("yade_peer.py");

/// Time steps of the peer comparison (no bond breaks in either code).
const PEER_STEPS: u64 = 2000;

/// bpmcal against YADE 2023.02a JCFpm on the same packing and bonds, the
/// same number of time steps, on one and on two threads, back to back:
/// rows with YADE's loop wall time and the ratio; a skipped row when yade
/// is not installed or fails.
fn yade_peer(s: &Specimen, res: &str, rows: &mut Vec<Row>) {
    let case = |t: usize| format!("peer: YADE JCFpm, {PEER_STEPS} steps, {t} thread(s)");
    let dir = match yade_dir(s) {
        Ok(dir) => dir,
        Err(e) => return rows.push(skipped("compression", &case(1), &e)),
    };
    // bpmcal with YADE's shear-to-normal ratio (JCFpm's `poisson`) and a
    // fixed step count; the platen's speed as in YADE, no ramp.
    let mut p = params(0.5, 1.0);
    p.engine.material.ks_kn = Some(0.3);
    p.max_steps = PEER_STEPS;
    p.ramp_time = Some(0.0);
    for threads in [1usize, 2] {
        let steal = super::StealMeter::start();
        let bpm = peer_run(s, &p, threads);
        let yade = yade_command(threads)
            .arg(PEER_STEPS.to_string())
            .arg(p.platen_velocity.to_string())
            .current_dir(&dir)
            .output()
            .map_err(|e| e.to_string())
            .and_then(yade_result);
        match (bpm, yade) {
            (
                Ok(
                    bpm @ PeerRun {
                        loop_s: bw, steps, ..
                    },
                ),
                Ok(y),
            ) => {
                let yw = y["wall_s"].as_f64().unwrap_or(f64::NAN);
                rows.push(Row {
                    stage: "compression".into(),
                    case: case(threads),
                    resolution: res.to_string(),
                    time_s: yw,
                    error: None,
                    reference: "the same packing, bonds and platen disks in YADE 2023.02a (JCFpm, damping 0.7), loop time only".into(),
                    note: format!(
                        "bpmcal {} for {steps} steps, YADE {yw:.2} s for {}: bpmcal {:.1}× faster per step; bonds {} (bpmcal {}); YADE dt {:.2e} s; {threads} thread(s), steal {:.0} %, load {}",
                        bpm.loop_text(),
                        y["steps"],
                        (yw / y["steps"].as_f64().unwrap_or(f64::NAN)) / (bw / steps as f64),
                        y["bonds"],
                        s.bonds.len(),
                        y["dt"].as_f64().unwrap_or(f64::NAN),
                        100.0 * steal.share(),
                        super::loadavg()
                    ),
                });
            }
            (b, y) => rows.push(peer_failed(&case(threads), b.err(), "yade", y.err())),
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A fresh directory holding the YADE peer's script (`peer.py`), `s` as
/// YADE spheres (`pack.spheres`) and its platen disks (`platens.txt`: the
/// top edge's indices, then the bottom edge's); `Err` saying why when `yade`
/// does not run here or the files cannot be written.
pub(super) fn yade_dir(s: &Specimen) -> Result<std::path::PathBuf, String> {
    let found = std::process::Command::new("yade")
        .arg("--version")
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !found {
        return Err("yade not installed (Debian package `yade`)".into());
    }
    let dir = std::env::temp_dir().join(format!("bpmcal-yade-peer-{}", super::unique()));
    std::fs::create_dir_all(&dir)
        .and_then(|_| std::fs::write(dir.join("peer.py"), YADE_PEER))
        .and_then(|_| {
            std::fs::write(
                dir.join("pack.spheres"),
                crate::stages::point_file::yade_sphere_text(&s.x, &s.y, &s.r, None),
            )
        })
        .and_then(|_| std::fs::write(dir.join("platens.txt"), platen_ids(s)))
        .map_err(|e| format!("{}: {e}", dir.display()))?;
    Ok(dir)
}

/// `yade` on `threads` threads running the peer's script on the files of
/// [`yade_dir`]; the caller adds the step count, the platen speed and the
/// mode, and the directory.
pub(super) fn yade_command(threads: usize) -> std::process::Command {
    let mut c = std::process::Command::new("yade");
    c.args(["-n", &format!("-j{threads}"), "-x", "peer.py"])
        .args(["pack.spheres", "platens.txt"]);
    c
}

/// The `RESULT {json}` line of a YADE peer run's output, or why there is
/// none (its exit status and last line on stderr).
pub(super) fn yade_result(o: std::process::Output) -> Result<serde_json::Value, String> {
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .find_map(|l| l.strip_prefix("RESULT "))
        .and_then(|j| serde_json::from_str(j).ok())
        .ok_or_else(|| {
            format!(
                "no RESULT line (exit {:?}): {}",
                o.status.code(),
                String::from_utf8_lossy(&o.stderr)
                    .lines()
                    .last()
                    .unwrap_or("")
            )
        })
}

/// The platen disks of `s` for the YADE peer: a line of the top edge's
/// indices, a line of the bottom edge's.
fn platen_ids(s: &Specimen) -> String {
    let line = |flags: &[bool]| {
        let ids: Vec<String> = (0..flags.len())
            .filter(|&i| flags[i])
            .map(|i| i.to_string())
            .collect();
        ids.join(" ")
    };
    format!("{}\n{}\n", line(&s.top), line(&s.bottom))
}

/// What two cores can give here: run `p` on one thread alone, then two such
/// runs at once (one thread each, sharing nothing but the machine), then
/// one run on two threads, `rounds` times in turn, so that a slow phase of
/// the virtual machine falls on all three kinds of run alike. Two
/// independent runs are the best any parallel code can do, so 2 × (alone /
/// at once) is the machine's own ceiling for the two-thread speed-up.
///
/// The row quotes two estimates of each time, side by side: the median of
/// the rounds (the typical run on this machine as it is), and the fastest
/// (the run the hypervisor disturbed least; this machine alternates between
/// phases in which the same one-thread run takes 0.45 s and 0.72 s, and a
/// two-thread run 0.25 s and 0.40 s, for seconds at a time), bpmcal's
/// speed-up beside the ceiling for each, and the share of CPU time the
/// hypervisor took (steal) over the measurements.
pub(super) fn two_core_ceiling(
    s: &Specimen,
    p: &CompressionParams,
    case: &str,
    res: &str,
    rounds: usize,
) -> Result<Row, String> {
    let steal = super::StealMeter::start();
    let (mut alone, mut pairs, mut two) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..rounds {
        alone.push(peer_run_once(s, p, 1)?.loop_s);
        let (a, b) = std::thread::scope(|sc| {
            let a = sc.spawn(|| peer_run_once(s, p, 1));
            let b = peer_run_once(s, p, 1);
            (a.join().unwrap_or_else(|_| Err("panicked".into())), b)
        });
        // the pair's time is its slower run's
        pairs.push(a?.loop_s.max(b?.loop_s));
        two.push(peer_run_once(s, p, 2)?.loop_s);
    }
    let fastest = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
    let median = [&alone, &pairs, &two].map(|v| super::median(v));
    let best = [&alone, &pairs, &two].map(|v| fastest(v));
    let describe = |[alone, at_once, two]: [f64; 3]| {
        let ceiling = 2.0 * alone / at_once;
        format!(
            "1 thread {alone:.3} s, 2 threads {two:.3} s: {:.2}×; two 1-thread runs at once {at_once:.3} s each, so the machine's ceiling is {ceiling:.2}× (bpmcal reaches {:.0} % of it)",
            alone / two,
            100.0 * (alone / two) / ceiling,
        )
    };
    Ok(Row {
        stage: "compression".into(),
        case: case.to_string(),
        resolution: res.to_string(),
        time_s: median[2],
        error: None,
        reference: "two independent one-thread runs at once (the best two cores give on this machine)".into(),
        note: format!(
            "medians of {rounds}: {}; fastest of {rounds}: {}; the three kinds in turn; steal {:.0} %, load {}",
            describe(median),
            describe(best),
            100.0 * steal.share(),
            super::loadavg()
        ),
    })
}

/// Rounds of the two-core row of 2 000 steps (about 1.5 s a round).
pub(super) const CEILING_ROUNDS: usize = 9;

/// bpmcal's side of a peer comparison (one `run_compression`).
pub(super) struct PeerRun {
    /// Wall time of the time-stepping loop (set-up excluded, as the peers'
    /// loop times exclude theirs), s.
    pub loop_s: f64,
    pub steps: u64,
    /// The last series row's axial stress, Pa.
    pub last_stress: f64,
    /// The fastest and slowest loop of the runs `loop_s` is the median of.
    pub range: (f64, f64),
    /// The (first) run's summary: every run gives the same bits.
    pub summary: CompressionSummary,
}

impl PeerRun {
    /// "0.78 s (median of 3: 0.75–0.91 s)".
    pub fn loop_text(&self) -> String {
        format!(
            "{:.2} s (median of {PEER_REPEATS}: {:.2}–{:.2} s)",
            self.loop_s, self.range.0, self.range.1
        )
    }
}

/// bpmcal's runs per peer comparison: a run is under a second, so one short
/// stall of this virtual machine (steal) moves a single run by tens of per
/// cent; the median of three does not follow one stall. The peers' runs
/// (tens of seconds each) are timed once.
pub(super) const PEER_REPEATS: usize = 3;

/// [`peer_run_once`] [`PEER_REPEATS`] times: the median loop time, and the
/// fastest and slowest (the results are the same bits every time).
pub(super) fn peer_run(
    s: &Specimen,
    p: &CompressionParams,
    threads: usize,
) -> Result<PeerRun, String> {
    let runs = (0..PEER_REPEATS)
        .map(|_| peer_run_once(s, p, threads))
        .collect::<Result<Vec<_>, _>>()?;
    let mut t: Vec<f64> = runs.iter().map(|r| r.loop_s).collect();
    t.sort_by(f64::total_cmp);
    let mut runs = runs;
    Ok(PeerRun {
        loop_s: super::median(&t),
        range: (t[0], t[t.len() - 1]),
        ..runs.swap_remove(0)
    })
}

/// Run `p` on `s` once on a pool of `threads` rayon threads.
fn peer_run_once(s: &Specimen, p: &CompressionParams, threads: usize) -> Result<PeerRun, String> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| e.to_string())?;
    let r = pool
        .install(|| run_compression(s, p, &mut |_| {}))
        .map_err(|e| e.to_string())?;
    let loop_s = r.summary.wall_time_s;
    Ok(PeerRun {
        loop_s,
        steps: r.summary.steps,
        last_stress: r.series.last().map_or(f64::NAN, |row| row.axial_stress),
        range: (loop_s, loop_s),
        summary: r.summary,
    })
}

/// The skipped row of a peer comparison where either side failed.
pub(super) fn peer_failed(
    case: &str,
    ours: Option<String>,
    peer: &str,
    theirs: Option<String>,
) -> Row {
    let ok = || "ok".to_string();
    skipped(
        "compression",
        case,
        &format!(
            "peer failed: bpmcal {}, {peer} {}",
            ours.unwrap_or_else(ok),
            theirs.unwrap_or_else(ok)
        ),
    )
}
