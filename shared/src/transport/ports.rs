//! Free loopback TCP ports for Zenoh listeners, picked **outside the kernel's ephemeral range**.
//!
//! A port probed free inside the ephemeral range (`net.ipv4.ip_local_port_range`, 32768–60999 by
//! default) can be taken a moment later as the local end of some outgoing connection — Zenoh
//! opens dozens of them while a mesh forms — and the process that was meant to listen there then
//! fails to start (seen in CI: two Zenoh arrays flying at once, one agent exited "address in
//! use"). Ports below (or above) that range are only ever taken by an explicit `bind`.

use super::TransportError;
use std::path::PathBuf;

/// Consecutive ports a launcher's loopback mesh takes from its base: launcher, plant, and the
/// agents of module ids 1–64 (`mrfa up --zenoh-listen tcp/127.0.0.1:BASE` needs them all free).
pub const MESH_PORTS: u16 = 66;

/// The kernel's ephemeral port range when `/proc` cannot tell (Linux's default).
const DEFAULT_EPHEMERAL: (u16, u16) = (32768, 60999);
/// The lowest port handed out (below are well-known and registered services).
const LOWEST: u16 = 10_000;
/// Ranges tried before giving up.
const ATTEMPTS: u64 = 128;

/// The kernel's ephemeral port range, inclusive.
pub fn ephemeral_range() -> (u16, u16) {
    std::fs::read_to_string("/proc/sys/net/ipv4/ip_local_port_range").ok().and_then(|s| parse_range(&s)).unwrap_or(DEFAULT_EPHEMERAL)
}

fn parse_range(s: &str) -> Option<(u16, u16)> {
    let mut it = s.split_whitespace().map(|p| p.parse::<u16>().ok());
    match (it.next()??, it.next()??) {
        (lo, hi) if lo <= hi => Some((lo, hi)),
        _ => None,
    }
}

/// The `k`-th candidate base of a slot of [`MESH_PORTS`] ports that avoids `ephemeral`
/// (inclusive), spread by `seed`; `None` when no slot fits in the port space. Slots are aligned
/// (`LOWEST + j * MESH_PORTS`), so two slots either coincide or do not overlap, and one lock
/// file per slot makes a reservation race-free between our processes.
pub fn candidate_base(ephemeral: (u16, u16), seed: u64, k: u64) -> Option<u16> {
    let w = u64::from(MESH_PORTS);
    let (lo, hi) = (u64::from(ephemeral.0), u64::from(ephemeral.1));
    let fits = |j: u64| {
        let (b, e) = (u64::from(LOWEST) + j * w, u64::from(LOWEST) + j * w + w - 1);
        e <= 65_535 && (e < lo || b > hi)
    };
    let slots: Vec<u64> = (0..(65_536 - u64::from(LOWEST)) / w).filter(|&j| fits(j)).collect();
    if slots.is_empty() {
        return None;
    }
    let i = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(k.wrapping_mul(7919)) % slots.len() as u64;
    u16::try_from(u64::from(LOWEST) + slots[i as usize] * w).ok()
}

/// True when nothing listens on any of `base .. base + width` right now.
fn all_free(base: u16, width: u16) -> bool {
    (0..width).all(|i| base.checked_add(i).is_some_and(|p| std::net::TcpListener::bind(("127.0.0.1", p)).is_ok()))
}

/// `width` consecutive loopback ports reserved for this process while the value lives: outside
/// the ephemeral range, nothing listening on them when reserved, and no other reservation of
/// ours (any process) holding them. The processes that listen there bind them later.
#[derive(Debug)]
pub struct ReservedPorts {
    /// The first port.
    pub base: u16,
    lock: std::fs::File,
    path: PathBuf,
}

impl Drop for ReservedPorts {
    fn drop(&mut self) {
        // Unlink while still holding the lock: a process that opened this file before sees a
        // different inode at the path once it gets the lock, and tries again.
        let _ = std::fs::remove_file(&self.path);
        let _ = self.lock.unlock();
    }
}

fn lock_dir() -> PathBuf {
    std::env::temp_dir().join("mrfa-port-slots")
}

/// Locks the slot at `base`, or `None` when another process holds it.
fn lock_slot(base: u16) -> std::io::Result<Option<ReservedPorts>> {
    use std::os::unix::fs::MetadataExt;
    let dir = lock_dir();
    std::fs::create_dir_all(&dir)?;
    let path = dir.join(format!("{base}.lock"));
    loop {
        let lock = std::fs::OpenOptions::new().create(true).truncate(false).write(true).open(&path)?;
        match lock.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => return Ok(None),
            Err(std::fs::TryLockError::Error(e)) => return Err(e),
        }
        // The holder before us may have unlinked the file between our open and our lock.
        match std::fs::metadata(&path) {
            Ok(m) if m.ino() == lock.metadata()?.ino() => return Ok(Some(ReservedPorts { base, lock, path })),
            _ => continue,
        }
    }
}

/// Reserves `width` (at most [`MESH_PORTS`]) consecutive loopback ports; see [`ReservedPorts`].
pub fn reserve_loopback_range(width: u16) -> Result<ReservedPorts, TransportError> {
    let eph = ephemeral_range();
    let what = || format!("{width} free loopback ports outside the ephemeral range {}-{}", eph.0, eph.1);
    if width == 0 || width > MESH_PORTS {
        return Err(TransportError::Open { what: what(), reason: format!("a reservation holds 1 to {MESH_PORTS} ports") });
    }
    let seed = u64::from(std::process::id())
        ^ std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0);
    for base in (0..ATTEMPTS).filter_map(|k| candidate_base(eph, seed, k)) {
        let slot = lock_slot(base)
            .map_err(|e| TransportError::Open { what: format!("port lock in {}", lock_dir().display()), reason: e.to_string() })?;
        if let Some(slot) = slot.filter(|_| all_free(base, width)) {
            return Ok(slot);
        }
    }
    Err(TransportError::Open { what: what(), reason: format!("every slot tried ({ATTEMPTS}) was taken") })
}

/// One reserved loopback port; see [`ReservedPorts`].
pub fn reserve_loopback_port() -> Result<ReservedPorts, TransportError> {
    reserve_loopback_range(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn candidates_never_touch_the_ephemeral_range_and_are_aligned() {
        for eph in [(32768, 60999), (1024, 65000), (40000, 40000), (10_000, 65400)] {
            for k in 0..2000 {
                let Some(b) = candidate_base(eph, 12345, k) else { continue };
                let end = u32::from(b) + u32::from(MESH_PORTS) - 1;
                assert!(b >= LOWEST && (b - LOWEST).is_multiple_of(MESH_PORTS), "{eph:?}: base {b} not a slot");
                assert!(end <= 65535, "{eph:?}: slot ends past 65535");
                assert!(end < u32::from(eph.0) || u32::from(b) > u32::from(eph.1), "{eph:?}: {b}..={end} overlaps");
            }
        }
    }

    #[test]
    fn no_candidate_when_the_ephemeral_range_covers_everything() {
        assert_eq!(candidate_base((LOWEST, 65535), 1, 0), None);
        assert!(candidate_base((32768, 60999), 1, 0).is_some());
    }

    #[test]
    fn proc_range_parses_and_rejects_garbage() {
        assert_eq!(parse_range("32768\t60999\n"), Some((32768, 60999)));
        assert_eq!(parse_range("60999 32768"), None);
        assert_eq!(parse_range("x y"), None);
    }

    #[test]
    fn reservations_never_overlap_and_a_dropped_one_is_free_again() {
        let held: Vec<ReservedPorts> = (0..20).map(|_| reserve_loopback_range(MESH_PORTS).unwrap()).collect();
        let mut bases: Vec<u16> = held.iter().map(|r| r.base).collect();
        bases.sort_unstable();
        bases.dedup();
        assert_eq!(bases.len(), 20, "two live reservations share a slot");
        let eph = ephemeral_range();
        for r in &held {
            assert!(r.base + MESH_PORTS - 1 < eph.0 || r.base > eph.1);
            assert!(lock_slot(r.base).unwrap().is_none(), "slot {} is held, a second lock must fail", r.base);
        }
        let base = held[0].base;
        drop(held);
        assert!(lock_slot(base).unwrap().is_some(), "a dropped reservation frees its slot");
    }

    #[test]
    fn an_oversized_reservation_names_the_limit() {
        let e = reserve_loopback_range(MESH_PORTS + 1).unwrap_err().to_string();
        assert!(e.contains("1 to 66 ports"), "{e}");
    }
}
