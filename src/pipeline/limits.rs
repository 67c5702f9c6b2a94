//! Size limits checked before anything is allocated.
//!
//! Every size-like parameter (disk counts, lattice sizes, mesh sizes, grid
//! cells, table lengths) is turned into an estimate of the memory the stage
//! will need, compared with a limit: `BPMCAL_MEMORY_LIMIT` when set (bytes,
//! with an optional K, M, G or T suffix, powers of 1024), else the machine's
//! physical memory. An input over the limit is refused with exit 2, naming
//! the parameter, the estimate and the limit, instead of ending in an
//! allocation abort or the OOM killer. Files named by `path` parameters are
//! capped at `BPMCAL_MAX_INPUT_BYTES` (default 4 GiB).

pub const MEMORY_ENV: &str = "BPMCAL_MEMORY_LIMIT";
pub const INPUT_BYTES_ENV: &str = "BPMCAL_MAX_INPUT_BYTES";

const DEFAULT_INPUT_BYTES: u64 = 4 << 30;
/// Used when neither the variable nor /proc/meminfo says anything.
const FALLBACK_MEMORY: u64 = 16 << 30;

/// Parse `123`, `64K`, `1.5G`, `2T` (powers of 1024).
pub fn parse_bytes(s: &str) -> Option<u64> {
    let s = s.trim();
    let (num, mult) = match s.chars().last()?.to_ascii_uppercase() {
        'K' => (&s[..s.len() - 1], 1u64 << 10),
        'M' => (&s[..s.len() - 1], 1 << 20),
        'G' => (&s[..s.len() - 1], 1 << 30),
        'T' => (&s[..s.len() - 1], 1 << 40),
        _ => (s, 1),
    };
    let v: f64 = num.trim().parse().ok()?;
    (v.is_finite() && v > 0.0).then(|| (v * mult as f64).min(u64::MAX as f64) as u64)
}

/// MemTotal, read once per process (every instance's `validate` asks).
fn physical_memory() -> Option<u64> {
    static MEM: std::sync::OnceLock<Option<u64>> = std::sync::OnceLock::new();
    *MEM.get_or_init(read_physical_memory)
}

fn read_physical_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// The memory limit in bytes and where it comes from.
pub fn memory_limit() -> Result<(u64, String), String> {
    if let Ok(v) = std::env::var(MEMORY_ENV) {
        return parse_bytes(&v)
            .map(|b| (b, format!("{MEMORY_ENV}={v}")))
            .ok_or_else(|| {
                format!("{MEMORY_ENV}={v:?}: expected a byte count such as 64G, 512M or 1T")
            });
    }
    Ok(match physical_memory() {
        Some(b) => (b, "this machine's physical memory".into()),
        None => (FALLBACK_MEMORY, "the default limit".into()),
    })
}

/// The largest file a `path` parameter may name, in bytes.
pub fn input_bytes_limit() -> Result<u64, String> {
    match std::env::var(INPUT_BYTES_ENV) {
        Ok(v) => parse_bytes(&v).ok_or_else(|| {
            format!("{INPUT_BYTES_ENV}={v:?}: expected a byte count such as 4G or 512M")
        }),
        Err(_) => Ok(DEFAULT_INPUT_BYTES),
    }
}

/// The text of a user's input file (a pipeline): refused unless it is a
/// regular file (a FIFO would block for ever, a device never ends) of at
/// most [`input_bytes_limit`] bytes, checked before anything is read.
pub fn read_input_text(path: &std::path::Path) -> Result<String, String> {
    let shown = path.display();
    let md = std::fs::metadata(path).map_err(|e| format!("{shown}: {e}"))?;
    if !md.is_file() {
        return Err(format!(
            "{shown}: not a regular file (a pipeline must be a file, not a directory, FIFO or device)"
        ));
    }
    let cap = input_bytes_limit()?;
    if md.len() > cap {
        return Err(format!(
            "{shown}: {} bytes, more than the {cap} an input file may have (set {INPUT_BYTES_ENV} to raise it)",
            md.len()
        ));
    }
    use std::io::Read;
    let mut text = String::new();
    std::fs::File::open(path)
        .and_then(|f| f.take(cap + 1).read_to_string(&mut text))
        .map_err(|e| format!("{shown}: {e}"))?;
    if text.len() as u64 > cap {
        return Err(format!("{shown}: grew past {cap} bytes while being read"));
    }
    Ok(text)
}

/// Human-readable bytes (binary units).
pub fn human(b: f64) -> String {
    let units = ["B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    let mut v = b;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < units.len() {
        v /= 1024.0;
        u += 1;
    }
    if v >= 1e4 {
        format!("{b:.3e} B")
    } else {
        format!("{v:.1} {}", units[u])
    }
}

/// Refuse `count` items of `bytes_each` bytes when they would not fit:
/// `what` names the parameter(s) and the items, e.g. "`count` = 1e9 disks".
pub fn check_memory(what: &str, count: f64, bytes_each: f64) -> Result<(), String> {
    let (limit, source) = memory_limit()?;
    let need = count * bytes_each;
    if !need.is_finite() || need > limit as f64 {
        return Err(format!(
            "{what} needs about {} (estimate: {bytes_each:.0} bytes each), more than the memory limit {} ({source}); on a bigger machine set {MEMORY_ENV} (e.g. {MEMORY_ENV}=512G)",
            human(need),
            human(limit as f64)
        ));
    }
    Ok(())
}

/// `count` as a finite, non-negative number (an estimate's input).
pub fn finite_count(x: f64) -> f64 {
    if x.is_finite() && x >= 0.0 {
        x
    } else {
        f64::INFINITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn byte_counts_parse_with_binary_suffixes() {
        assert_eq!(parse_bytes("512"), Some(512));
        assert_eq!(parse_bytes("64K"), Some(64 << 10));
        assert_eq!(parse_bytes("1.5g"), Some(3 << 29));
        assert_eq!(parse_bytes("2T"), Some(2 << 40));
        assert_eq!(parse_bytes(""), None);
        assert_eq!(parse_bytes("-1G"), None);
        assert_eq!(parse_bytes("lots"), None);
    }

    #[test]
    fn an_estimate_over_the_limit_names_both() {
        // 1e30 bytes exceed any machine's memory.
        let e = check_memory("`count` = 1e27 disks", 1e27, 1000.0).unwrap_err();
        assert!(e.contains("`count` = 1e27 disks"), "{e}");
        assert!(e.contains("more than the memory limit"), "{e}");
        assert!(e.contains(MEMORY_ENV), "{e}");
        assert!(check_memory("x", f64::INFINITY, 1.0).is_err());
        assert!(check_memory("x", 1000.0, 8.0).is_ok());
    }
}
