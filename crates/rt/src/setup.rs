//! Real-time setup of the calling thread: lock memory, prefault the stack, pin to a CPU, and
//! switch to `SCHED_FIFO`.
//!
//! Each step that the system refuses becomes an [`RtError`] whose message names what is missing
//! (the capability, the rlimit with its current value, the systemd setting). With
//! `require_realtime = true` the first refusal is returned as the error; otherwise every refusal
//! is collected in [`RtReport::degraded`] and the caller logs them as warnings and carries on —
//! the right thing for `pendubot sim --realtime` on a laptop, the wrong one on the rig.
//!
//! Called once by the RT thread before its loop starts; it allocates (the report), the loop
//! does not.

use std::fmt;

use nix::errno::Errno;
use nix::sched::{CpuSet, sched_getaffinity, sched_setaffinity};
use nix::sys::mman::{MlockAllFlags, mlockall};
use nix::sys::resource::{RLIM_INFINITY, Resource, getrlimit};
use nix::unistd::Pid;

/// Where the loop thread runs (`rt.cpu`): pinned to one core, or wherever the scheduler puts it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CpuPin {
    /// Leave the affinity alone (`rt.cpu = "none"`).
    #[default]
    Unpinned,
    /// Pin to this CPU index (`rt.cpu = 1`).
    Core(usize),
}

impl CpuPin {
    /// The core, when pinned.
    pub fn core(self) -> Option<usize> {
        match self {
            CpuPin::Unpinned => None,
            CpuPin::Core(c) => Some(c),
        }
    }
}

impl std::fmt::Display for CpuPin {
    /// As the configuration writes it: `none` or the index.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CpuPin::Unpinned => f.write_str("none"),
            CpuPin::Core(c) => write!(f, "{c}"),
        }
    }
}

/// What real-time treatment the loop thread asks for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RtSettings {
    /// Pin the thread to a CPU, or leave the affinity alone.
    pub cpu: CpuPin,
    /// `SCHED_FIFO` priority, 1..=99; 0 leaves the thread under the normal scheduler.
    pub priority: i32,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`.
    pub lock_memory: bool,
    /// Bytes of stack to touch now, so the loop never page-faults on its stack (0: none).
    pub prefault_stack_bytes: usize,
    /// Fail on the first refusal instead of reporting it as degraded.
    pub require_realtime: bool,
}

impl Default for RtSettings {
    fn default() -> Self {
        Self {
            cpu: CpuPin::Unpinned,
            priority: 80,
            lock_memory: true,
            prefault_stack_bytes: 256 * 1024,
            require_realtime: true,
        }
    }
}

/// A soft/hard rlimit pair as read by `getrlimit` (`None` = unlimited).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limit {
    /// Soft limit.
    pub soft: Option<u64>,
    /// Hard limit.
    pub hard: Option<u64>,
}

impl Limit {
    fn read(resource: Resource) -> Option<Limit> {
        let conv = |v: u64| if v == RLIM_INFINITY { None } else { Some(v) };
        getrlimit(resource).ok().map(|(soft, hard)| Limit {
            soft: conv(soft),
            hard: conv(hard),
        })
    }
}

fn fmt_limit(v: Option<u64>) -> String {
    v.map_or_else(|| "unlimited".to_string(), |n| n.to_string())
}

/// A real-time setup step that the system refused or that the settings make impossible.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum RtError {
    /// `mlockall` failed.
    MemoryLock {
        /// The errno.
        errno: Errno,
        /// `RLIMIT_MEMLOCK` when it failed, bytes.
        memlock: Option<Limit>,
    },
    /// The requested stack prefault does not fit in the thread's remaining stack.
    StackTooSmall {
        /// Bytes asked for.
        requested: usize,
        /// Bytes of stack left below the caller, minus a safety margin.
        available: usize,
    },
    /// The CPU is not one this process may run on, or `sched_setaffinity` failed.
    Affinity {
        /// The CPU asked for.
        cpu: usize,
        /// The errno.
        errno: Errno,
        /// The CPUs this process may use, e.g. "0-1".
        allowed: String,
    },
    /// The priority is outside `SCHED_FIFO`'s range.
    PriorityRange {
        /// The priority asked for.
        priority: i32,
        /// Lowest valid.
        min: i32,
        /// Highest valid.
        max: i32,
    },
    /// `pthread_setschedparam(SCHED_FIFO)` failed.
    Priority {
        /// The priority asked for.
        priority: i32,
        /// The errno.
        errno: Errno,
        /// `RLIMIT_RTPRIO` when it failed.
        rtprio: Option<Limit>,
    },
    /// `/dev/cpu_dma_latency` could not be opened or written.
    CpuDmaLatency {
        /// The latency asked for, µs.
        us: i32,
        /// The errno.
        errno: Errno,
    },
}

impl fmt::Display for RtError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RtError::MemoryLock { errno, memlock } => {
                write!(
                    f,
                    "mlockall(MCL_CURRENT | MCL_FUTURE) refused ({errno:?}): "
                )?;
                write!(f, "needs CAP_IPC_LOCK or a large enough RLIMIT_MEMLOCK")?;
                if let Some(l) = memlock {
                    write!(
                        f,
                        " (current soft limit {} bytes, hard {})",
                        fmt_limit(l.soft),
                        fmt_limit(l.hard)
                    )?;
                }
                write!(f, "; with systemd set LimitMEMLOCK=infinity")
            }
            RtError::StackTooSmall {
                requested,
                available,
            } => write!(
                f,
                "stack prefault of {requested} bytes does not fit: only {available} bytes of \
                 stack are left on this thread; lower prefault_stack_bytes or spawn the thread \
                 with a larger stack"
            ),
            RtError::Affinity {
                cpu,
                errno,
                allowed,
            } => write!(
                f,
                "cannot pin to cpu {cpu} ({errno:?}): this process may run on cpus {allowed}"
            ),
            RtError::PriorityRange { priority, min, max } => write!(
                f,
                "SCHED_FIFO priority {priority} is out of range {min}..={max} (0 means no SCHED_FIFO)"
            ),
            RtError::Priority {
                priority,
                errno,
                rtprio,
            } => {
                write!(
                    f,
                    "SCHED_FIFO priority {priority} refused ({errno:?}): needs CAP_SYS_NICE or \
                     RLIMIT_RTPRIO >= {priority}"
                )?;
                if let Some(l) = rtprio {
                    write!(
                        f,
                        " (current soft limit {}, hard {})",
                        fmt_limit(l.soft),
                        fmt_limit(l.hard)
                    )?;
                }
                write!(f, "; with systemd set LimitRTPRIO={priority}")
            }
            RtError::CpuDmaLatency { us, errno } => write!(
                f,
                "cannot hold {CPU_DMA_LATENCY} at {us} µs ({errno:?}): the device is root's \
                 (mode 0600); run the daemon as root or with a udev rule that lets its group \
                 write it, or set rt.cpu_dma_latency_us = -1 to leave power management alone"
            ),
        }
    }
}

impl std::error::Error for RtError {}

/// What [`apply_rt_settings`] achieved.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct RtReport {
    /// Memory is locked.
    pub memory_locked: bool,
    /// Bytes of stack touched.
    pub stack_prefaulted: usize,
    /// The CPU the thread is pinned to.
    pub pinned_cpu: Option<usize>,
    /// The `SCHED_FIFO` priority in force.
    pub fifo_priority: Option<i32>,
    /// What was asked for and refused (only with `require_realtime = false`).
    pub degraded: Vec<RtError>,
}

impl RtReport {
    /// Whether everything asked for was achieved.
    pub fn is_full(&self) -> bool {
        self.degraded.is_empty()
    }
}

/// Applies `settings` to the calling thread, in the order: lock memory, prefault stack, pin,
/// `SCHED_FIFO`. See the module docs for how refusals are reported.
pub fn apply_rt_settings(settings: &RtSettings) -> Result<RtReport, RtError> {
    let mut report = RtReport::default();
    let refuse = |report: &mut RtReport, e: RtError| -> Result<(), RtError> {
        if settings.require_realtime {
            Err(e)
        } else {
            report.degraded.push(e);
            Ok(())
        }
    };

    if settings.lock_memory {
        match lock_memory() {
            Ok(()) => report.memory_locked = true,
            Err(e) => refuse(&mut report, e)?,
        }
    }
    if settings.prefault_stack_bytes > 0 {
        match prefault_stack(settings.prefault_stack_bytes) {
            Ok(n) => report.stack_prefaulted = n,
            Err(e) => refuse(&mut report, e)?,
        }
    }
    if let CpuPin::Core(cpu) = settings.cpu {
        match pin_to_cpu(cpu) {
            Ok(()) => report.pinned_cpu = Some(cpu),
            Err(e) => refuse(&mut report, e)?,
        }
    }
    if settings.priority != 0 {
        match set_fifo_priority(settings.priority) {
            Ok(()) => report.fifo_priority = Some(settings.priority),
            Err(e) => refuse(&mut report, e)?,
        }
    }
    Ok(report)
}

/// `mlockall(MCL_CURRENT | MCL_FUTURE)`.
pub fn lock_memory() -> Result<(), RtError> {
    mlockall(MlockAllFlags::MCL_CURRENT | MlockAllFlags::MCL_FUTURE).map_err(|errno| {
        RtError::MemoryLock {
            errno,
            memlock: Limit::read(Resource::RLIMIT_MEMLOCK),
        }
    })
}

const PREFAULT_FRAME: usize = 16 * 1024;
const STACK_MARGIN: usize = 64 * 1024;

/// Touches `bytes` of stack below the caller (in 16 KiB frames that are released on return),
/// after checking they fit in the thread's stack. Returns the bytes touched.
pub fn prefault_stack(bytes: usize) -> Result<usize, RtError> {
    if let Some(left) = stack_left() {
        let available = left.saturating_sub(STACK_MARGIN);
        if bytes > available {
            return Err(RtError::StackTooSmall {
                requested: bytes,
                available,
            });
        }
    }
    touch_frames(bytes);
    Ok(bytes)
}

#[inline(never)]
fn touch_frames(remaining: usize) {
    let mut frame = [0u8; PREFAULT_FRAME];
    let n = remaining.min(PREFAULT_FRAME);
    // One write per page is enough to fault it in; black_box keeps the writes.
    for i in (0..n).step_by(4096) {
        frame[i] = 1;
    }
    std::hint::black_box(&mut frame);
    if remaining > PREFAULT_FRAME {
        touch_frames(remaining - PREFAULT_FRAME);
    }
}

/// Bytes of stack between the caller's frame and the end of this thread's stack, if known.
fn stack_left() -> Option<usize> {
    let marker = 0u8;
    let here = std::hint::black_box(&marker) as *const u8 as usize;
    // SAFETY: `attr` is initialised by pthread_getattr_np before it is read and destroyed once.
    unsafe {
        let mut attr: libc::pthread_attr_t = std::mem::zeroed();
        if libc::pthread_getattr_np(libc::pthread_self(), &mut attr) != 0 {
            return None;
        }
        let mut addr: *mut libc::c_void = std::ptr::null_mut();
        let mut size: libc::size_t = 0;
        let rc = libc::pthread_attr_getstack(&attr, &mut addr, &mut size);
        libc::pthread_attr_destroy(&mut attr);
        if rc != 0 {
            return None;
        }
        // The stack grows down from addr + size to addr.
        here.checked_sub(addr as usize)
    }
}

/// The CPUs this process may run on, e.g. "0-1,4".
fn allowed_cpus() -> String {
    let Ok(set) = sched_getaffinity(Pid::from_raw(0)) else {
        return "unknown".to_string();
    };
    let cpus: Vec<usize> = (0..CpuSet::count())
        .filter(|&c| set.is_set(c).unwrap_or(false))
        .collect();
    format_cpu_list(&cpus)
}

fn format_cpu_list(cpus: &[usize]) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < cpus.len() {
        let start = cpus[i];
        let mut end = start;
        while i + 1 < cpus.len() && cpus[i + 1] == end + 1 {
            i += 1;
            end = cpus[i];
        }
        parts.push(if start == end {
            start.to_string()
        } else {
            format!("{start}-{end}")
        });
        i += 1;
    }
    if parts.is_empty() {
        "none".to_string()
    } else {
        parts.join(",")
    }
}

/// The kernel's PM QoS device for the CPU wake-up latency.
pub const CPU_DMA_LATENCY: &str = "/dev/cpu_dma_latency";

/// A held PM QoS request on [`CPU_DMA_LATENCY`]: while it is open, no CPU enters an idle state
/// whose exit latency is above the value asked for. With 0 the idle CPUs poll instead of halting
/// (cyclictest does the same unless `--laptop`); on this VM's `haltpoll` driver a halted vCPU
/// wakes about 15 µs later. Dropping it closes the file, which withdraws the request.
#[derive(Debug)]
pub struct CpuDmaLatency {
    /// Open for as long as the request holds.
    _file: std::fs::File,
    us: i32,
}

impl CpuDmaLatency {
    /// The latency held, µs.
    pub fn us(&self) -> i32 {
        self.us
    }

    /// The latency the kernel now enforces over every request, µs (read back from the device).
    pub fn effective_us(&self) -> Result<i32, RtError> {
        use std::io::Read;
        let fail = |e: std::io::Error| RtError::CpuDmaLatency {
            us: self.us,
            errno: Errno::from_raw(e.raw_os_error().unwrap_or(0)),
        };
        let mut f = std::fs::File::open(CPU_DMA_LATENCY).map_err(fail)?;
        let mut buf = [0u8; 4];
        f.read_exact(&mut buf).map_err(fail)?;
        Ok(i32::from_ne_bytes(buf))
    }
}

/// Holds a PM QoS request for a CPU wake-up latency of at most `us` µs until the returned value
/// is dropped (see [`CpuDmaLatency`]).
pub fn hold_cpu_dma_latency(us: i32) -> Result<CpuDmaLatency, RtError> {
    use std::io::Write;
    let fail = |e: std::io::Error| RtError::CpuDmaLatency {
        us,
        errno: Errno::from_raw(e.raw_os_error().unwrap_or(0)),
    };
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .open(CPU_DMA_LATENCY)
        .map_err(fail)?;
    // The device takes the value as a binary s32.
    file.write_all(&us.to_ne_bytes()).map_err(fail)?;
    Ok(CpuDmaLatency { _file: file, us })
}

/// Pins the calling thread to `cpu` (`sched_setaffinity`).
pub fn pin_to_cpu(cpu: usize) -> Result<(), RtError> {
    let fail = |errno| RtError::Affinity {
        cpu,
        errno,
        allowed: allowed_cpus(),
    };
    let mut set = CpuSet::new();
    set.set(cpu).map_err(fail)?;
    // Pid 0 is the calling thread.
    sched_setaffinity(Pid::from_raw(0), &set).map_err(fail)
}

/// Keeps the calling thread (and the threads it starts later, which inherit its affinity) off
/// `cpu`, the loop's core: its affinity becomes the CPUs it may use now minus `cpu`. Returns
/// whether it changed anything: not when `cpu` was not allowed anyway, nor when it is the only
/// CPU allowed (the thread then stays where it is).
pub fn keep_off_cpu(cpu: usize) -> Result<bool, RtError> {
    let fail = |errno| RtError::Affinity {
        cpu,
        errno,
        allowed: allowed_cpus(),
    };
    let mut set = sched_getaffinity(Pid::from_raw(0)).map_err(fail)?;
    let others = (0..CpuSet::count()).any(|c| c != cpu && set.is_set(c).unwrap_or(false));
    if !others || !set.is_set(cpu).unwrap_or(false) {
        return Ok(false);
    }
    set.unset(cpu).map_err(fail)?;
    sched_setaffinity(Pid::from_raw(0), &set).map_err(fail)?;
    Ok(true)
}

/// Switches the calling thread to `SCHED_FIFO` at `priority`.
pub fn set_fifo_priority(priority: i32) -> Result<(), RtError> {
    // SAFETY: plain queries without pointers.
    let (min, max) = unsafe {
        (
            libc::sched_get_priority_min(libc::SCHED_FIFO),
            libc::sched_get_priority_max(libc::SCHED_FIFO),
        )
    };
    if priority < min || priority > max {
        return Err(RtError::PriorityRange { priority, min, max });
    }
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `param` is a valid sched_param for the duration of the call.
    let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(RtError::Priority {
            priority,
            errno: Errno::from_raw(rc),
            rtprio: Limit::read(Resource::RLIMIT_RTPRIO),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_dma_latency_is_held_while_open_or_refused_with_its_reason() {
        match hold_cpu_dma_latency(0) {
            Ok(held) => {
                assert_eq!(held.us(), 0);
                assert_eq!(held.effective_us().unwrap(), 0);
            }
            Err(e) => {
                // Not root (or no such device): the message says what to do.
                let msg = e.to_string();
                assert!(msg.contains(CPU_DMA_LATENCY) && msg.contains("cpu_dma_latency_us"));
                assert!(matches!(e, RtError::CpuDmaLatency { us: 0, .. }));
            }
        }
    }

    #[test]
    fn keep_off_cpu_removes_exactly_that_cpu_unless_it_is_the_only_one() {
        // On a thread of its own, so the test harness's threads keep their affinity.
        std::thread::spawn(|| {
            let allowed = |set: &CpuSet| -> Vec<usize> {
                (0..CpuSet::count())
                    .filter(|&c| set.is_set(c).unwrap_or(false))
                    .collect()
            };
            let before = allowed(&sched_getaffinity(Pid::from_raw(0)).unwrap());
            let cpu = before[0];
            let moved = keep_off_cpu(cpu).unwrap();
            let after = allowed(&sched_getaffinity(Pid::from_raw(0)).unwrap());
            if before.len() > 1 {
                assert!(moved);
                assert_eq!(after, before[1..].to_vec());
                // Already off it: nothing to do.
                assert!(!keep_off_cpu(cpu).unwrap());
            } else {
                assert!(!moved);
                assert_eq!(after, before);
            }
        })
        .join()
        .unwrap();
    }

    #[test]
    fn priority_refusal_names_the_capability_the_rlimit_and_systemd() {
        let e = RtError::Priority {
            priority: 80,
            errno: Errno::EPERM,
            rtprio: Some(Limit {
                soft: Some(0),
                hard: Some(0),
            }),
        };
        assert_eq!(
            e.to_string(),
            "SCHED_FIFO priority 80 refused (EPERM): needs CAP_SYS_NICE or RLIMIT_RTPRIO >= 80 \
             (current soft limit 0, hard 0); with systemd set LimitRTPRIO=80"
        );
    }

    #[test]
    fn mlockall_refusal_names_cap_ipc_lock_and_memlock_bytes() {
        let e = RtError::MemoryLock {
            errno: Errno::ENOMEM,
            memlock: Some(Limit {
                soft: Some(8_388_608),
                hard: None,
            }),
        };
        let msg = e.to_string();
        assert!(msg.contains("(ENOMEM)"), "{msg}");
        assert!(msg.contains("CAP_IPC_LOCK"), "{msg}");
        assert!(
            msg.contains("RLIMIT_MEMLOCK (current soft limit 8388608 bytes, hard unlimited)"),
            "{msg}"
        );
        assert!(msg.contains("LimitMEMLOCK="), "{msg}");
    }

    #[test]
    fn pinning_to_an_out_of_range_cpu_is_a_clear_error() {
        for cpu in [100_000, CpuSet::count() - 1] {
            let e = pin_to_cpu(cpu).unwrap_err();
            match &e {
                RtError::Affinity {
                    cpu: c,
                    errno,
                    allowed,
                } => {
                    assert_eq!(*c, cpu);
                    assert_eq!(*errno, Errno::EINVAL);
                    assert!(!allowed.is_empty() && allowed != "none");
                }
                other => panic!("unexpected {other:?}"),
            }
            let msg = e.to_string();
            assert!(
                msg.starts_with(&format!("cannot pin to cpu {cpu} (EINVAL)")),
                "{msg}"
            );
            assert!(msg.contains("may run on cpus"), "{msg}");
        }
    }

    #[test]
    fn an_unpinned_loop_leaves_the_affinity_alone() {
        let before = allowed_cpus();
        let settings = RtSettings {
            cpu: CpuPin::Unpinned,
            priority: 0,
            lock_memory: false,
            prefault_stack_bytes: 0,
            require_realtime: true,
        };
        let report = std::thread::spawn(move || apply_rt_settings(&settings).unwrap())
            .join()
            .unwrap();
        assert_eq!(report.pinned_cpu, None);
        assert!(report.is_full(), "{report:?}");
        assert_eq!(allowed_cpus(), before);
        assert_eq!(CpuPin::Unpinned.core(), None);
        assert_eq!(CpuPin::Core(3).core(), Some(3));
        assert_eq!(
            (CpuPin::Unpinned.to_string(), CpuPin::Core(3).to_string()),
            ("none".to_string(), "3".to_string())
        );
    }

    #[test]
    fn out_of_range_priority_is_rejected_before_any_system_call() {
        let e = set_fifo_priority(150).unwrap_err();
        assert_eq!(
            e,
            RtError::PriorityRange {
                priority: 150,
                min: 1,
                max: 99
            }
        );
    }

    #[test]
    fn without_require_realtime_refusals_are_reported_as_degraded() {
        let settings = RtSettings {
            cpu: CpuPin::Core(100_000),
            priority: 0,
            lock_memory: false,
            prefault_stack_bytes: 64 * 1024,
            require_realtime: false,
        };
        let report = apply_rt_settings(&settings).unwrap();
        assert_eq!(report.stack_prefaulted, 64 * 1024);
        assert_eq!(report.pinned_cpu, None);
        assert_eq!(report.degraded.len(), 1);
        assert!(matches!(
            report.degraded[0],
            RtError::Affinity { cpu: 100_000, .. }
        ));
        assert!(!report.is_full());

        let strict = RtSettings {
            require_realtime: true,
            ..settings
        };
        assert!(matches!(
            apply_rt_settings(&strict),
            Err(RtError::Affinity { cpu: 100_000, .. })
        ));
    }

    #[test]
    fn a_prefault_larger_than_the_stack_is_refused_not_a_crash() {
        // Test threads have a 2 MiB stack by default (RUST_MIN_STACK may change it; 1 GiB is
        // beyond any of those).
        let e = prefault_stack(1 << 30).unwrap_err();
        assert!(matches!(e, RtError::StackTooSmall { requested, .. } if requested == 1 << 30));
    }

    #[test]
    fn cpu_lists_are_compressed_into_ranges() {
        assert_eq!(format_cpu_list(&[0, 1, 2, 5, 7, 8]), "0-2,5,7-8");
        assert_eq!(format_cpu_list(&[3]), "3");
        assert_eq!(format_cpu_list(&[]), "none");
    }
}
