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
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let noisy = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let mut total = 0usize;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                total += std::hint::black_box(vec![0u8; 64]).len();
                std::thread::yield_now();
            }
            total
        })
    };
    for _ in 0..50 {
        let n = count_allocations(|| {
            let mut x = 1.0f64;
            for _ in 0..10_000 {
                x = std::hint::black_box(x * 1.000_001);
            }
            x
        })
        .unwrap();
        assert_eq!(n, 0);
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    assert!(noisy.join().unwrap() > 0);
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
