//! Integration tests of pendubot-rt that need the counting allocator installed.

use std::ops::ControlFlow;

use pendubot_rt::alloc_count::{CountingAllocator, count_allocations, count_allocations_with};
use pendubot_rt::{Runner, RunnerConfig, StopReason, VirtualClock};

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

#[test]
fn counting_allocator_sees_a_vec_and_not_arithmetic() {
    let n = count_allocations(|| std::hint::black_box(vec![1u32, 2, 3])).unwrap();
    assert_eq!(n, 1);
    let (r, n) = count_allocations_with(|| {
        let mut acc = 0u64;
        for i in 0..1000u64 {
            acc = acc.wrapping_mul(31).wrapping_add(std::hint::black_box(i));
        }
        acc
    })
    .unwrap();
    assert_ne!(r, 0);
    assert_eq!(n, 0);
    // Growth by reallocation counts too.
    let n = count_allocations(|| {
        let mut v: Vec<u64> = Vec::with_capacity(1);
        for i in 0..100 {
            v.push(std::hint::black_box(i));
        }
        v
    })
    .unwrap();
    assert!(n >= 2, "counted {n}");
}

#[test]
fn counts_are_per_thread_while_other_threads_allocate() {
    // Regression (issue 13, row 19): on a loaded machine the noisy thread may not have run at
    // all before `stop` was set, so `total > 0` failed. Each measured closure now waits until
    // the noisy thread has allocated *during* it, so the overlap is proved, not hoped for.
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
    let stop = Arc::new(AtomicBool::new(false));
    let allocated = Arc::new(AtomicU64::new(0));
    let noisy = {
        let (stop, allocated) = (stop.clone(), allocated.clone());
        std::thread::spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                std::hint::black_box(vec![0u8; 64]);
                allocated.fetch_add(1, Ordering::Relaxed);
                std::thread::yield_now();
            }
        })
    };
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    for _ in 0..50 {
        let before = allocated.load(Ordering::Relaxed);
        let n = count_allocations(|| {
            let mut x = 1.0f64;
            for _ in 0..10_000 {
                x = std::hint::black_box(x * 1.000_001);
            }
            // Neither `yield_now` nor an atomic load allocates.
            while allocated.load(Ordering::Relaxed) <= before
                && std::time::Instant::now() < deadline
            {
                std::thread::yield_now();
            }
            x
        })
        .unwrap();
        assert_eq!(n, 0);
        assert!(
            allocated.load(Ordering::Relaxed) > before,
            "the noisy thread never ran within 60 s"
        );
    }
    stop.store(true, Ordering::Relaxed);
    noisy.join().unwrap();
}

#[test]
fn the_runner_steady_state_allocates_nothing() {
    const T: u64 = 500_000;
    let clock = VirtualClock::new(0).with_wake_latency(|k, _| (k * 7919) % 20_000);
    let body_clock = clock.clone();
    let mut cfg = RunnerConfig::new(T);
    cfg.window_ns = 100 * T;
    cfg.max_consecutive_overruns = 0;
    let mut runner = Runner::new(clock, cfg);
    let mut windows = 0u32;
    let (out, n) = count_allocations_with(|| {
        runner.run(|c| {
            // Some cycles overrun, so the skip path runs too.
            body_clock.advance(if c.index % 97 == 0 { 3 * T } else { 50_000 });
            if c.window.is_some() {
                windows += 1;
            }
            if c.index >= 20_000 {
                ControlFlow::Break(c.index)
            } else {
                ControlFlow::Continue(())
            }
        })
    })
    .unwrap();
    assert_eq!(n, 0, "the runner allocated {n} times");
    assert!(matches!(out.reason, StopReason::Body(k) if k >= 20_000));
    assert!(out.totals.window.overruns > 0);
    assert!(windows >= 150);
    let (_, n) = count_allocations_with(|| runner.take_window(0)).unwrap();
    assert_eq!(n, 0);
}
