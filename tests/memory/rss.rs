//! The process's resident memory, for the two tests that measure it
//! (`tests/service_memory.rs`, `tests/service_stall.rs`), each a binary
//! of its own so that the peak is theirs alone.

/// A mebibyte, for memory figures.
pub const MIB: u64 = 1024 * 1024;

/// `VmRSS` and `VmHWM` of this process, bytes.
pub fn rss_and_peak() -> (u64, u64) {
    let status = std::fs::read_to_string("/proc/self/status").expect("/proc/self/status");
    let field = |name: &str| -> u64 {
        let line = status.lines().find(|l| l.starts_with(name)).unwrap_or_else(|| panic!("no {name}"));
        let kb: u64 = line.split_whitespace().nth(1).unwrap().parse().unwrap();
        kb * 1024
    };
    (field("VmRSS:"), field("VmHWM:"))
}
