//! External command stages do not outlive the bpmcal that started them: a
//! command whose bpmcal is killed with SIGKILL dies with it, and a rerun
//! kills what the command had started itself before running its own copy,
//! so two copies of one instance never run at once.

mod common;
use common::*;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Alive and not a zombie (an orphan's zombie may wait for a reaper that
/// never comes inside a container).
fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => !matches!(
            stat.rsplit_once(')')
                .and_then(|(_, r)| r.split_whitespace().next()),
            Some("Z") | Some("X")
        ),
        Err(_) => false,
    }
}

fn wait_for(what: &str, limit: Duration, mut ok: impl FnMut() -> bool) {
    let t = Instant::now();
    while !ok() {
        assert!(t.elapsed() < limit, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn pid(dir: &Path, file: &str) -> Option<u32> {
    std::fs::read_to_string(dir.join(file))
        .ok()
        .and_then(|s| s.trim().parse().ok())
}

/// The command: counts its starts; unless `release` exists it starts a
/// grandchild (`sleep`), records both pids and waits; with `release` it
/// writes its output at once.
const SCRIPT: &str = r#"
d="$1"; out="$2"
echo x >> "$d/starts"
if [ -e "$d/release" ]; then echo "a" > "$out/o.csv"; exit 0; fi
sleep 600 &
echo $! > "$d/grandchild.pid"
echo $$ > "$d/leader.pid"
wait
"#;

#[test]
fn killed_run_takes_its_command_along_and_the_rerun_starts_one_copy() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(d, "slow.sh", SCRIPT);
    write(
        d,
        "p.yaml",
        &format!(
            "stage_types:\n  slow:\n    command: [\"sh\", \"{{params.script}}\", \"{}\", \"{{out}}\"]\n    params:\n      script: {{type: path, doc: the script}}\n    outputs:\n      o: {{format: csv, doc: one line}}\nstages:\n  s:\n    uses: slow\n    with: {{script: slow.sh}}\n",
            d.display()
        ),
    );
    let mut run = Command::new(bin())
        .args(["run", "p.yaml"])
        .current_dir(d)
        .env_remove("BPMCAL_STORE")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_for("the command to start", Duration::from_secs(60), || {
        pid(d, "leader.pid").is_some() && pid(d, "grandchild.pid").is_some()
    });
    let (leader, grandchild) = (
        pid(d, "leader.pid").unwrap(),
        pid(d, "grandchild.pid").unwrap(),
    );
    assert!(alive(leader) && alive(grandchild));
    run.kill().unwrap(); // SIGKILL
    run.wait().unwrap();
    wait_for(
        "the command to die with bpmcal",
        Duration::from_secs(10),
        || !alive(leader),
    );
    // what the command started itself is still there, holding the instance
    assert!(
        alive(grandchild),
        "the grandchild is expected to survive the kill"
    );

    std::fs::write(d.join("release"), "").unwrap();
    let o = bpmcal(d, &["run", "p.yaml"]);
    assert!(o.status.success(), "rerun failed: {}", stderr(&o));
    assert!(
        stderr(&o).contains("killed 1 leftover process(es) of an earlier run"),
        "stderr: {}",
        stderr(&o)
    );
    wait_for("the leftover to be killed", Duration::from_secs(10), || {
        !alive(grandchild)
    });
    let starts = std::fs::read_to_string(d.join("starts")).unwrap();
    assert_eq!(starts.lines().count(), 2, "one start per run");
    // a second rerun is cached: nothing started, nothing killed
    let o = bpmcal(d, &["run", "p.yaml"]);
    assert!(o.status.success());
    assert!(!stderr(&o).contains("leftover"));
    let starts = std::fs::read_to_string(d.join("starts")).unwrap();
    assert_eq!(starts.lines().count(), 2);
}
