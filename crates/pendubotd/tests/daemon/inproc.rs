//! The daemon's loop in-process, on a virtual clock: deterministic, no sleeping, no timed
//! assertions. The same `pendubot_runner::Runtime` as the daemon; only the clock differs.

use std::ops::ControlFlow;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use pendubot_control::excitation::{Excitation, ExcitationConfig};
use pendubot_control::safety::{SafetyConfig, SafetyMonitor};
use pendubot_control::{Excite, Hybrid, Law};
use pendubot_daq::DaqError;
use pendubot_daq::sim::{SimBoard, settings_error};
use pendubot_daq::{Angles, Board, EmergencyZero};
use pendubot_log::{LogSink, Record, RingSink, WriterOptions, read_log, spawn_writer};
use pendubot_model::Equilibrium;
use pendubot_planner::NoPlans;
use pendubot_rt::alloc_count::{allocations_on_this_thread, is_installed};
use pendubot_rt::{Runner, RunnerConfig, VirtualClock};
use pendubot_runner::runtime::panic::{RT_THREAD, install_panic_hook};
use pendubot_runner::{ControlLoop, Fault, LoopFault, Runtime, Shared, Stop};

use super::{Fixture, TS};

const PERIOD_NS: u64 = 500_000;

fn sim_board(cfg: &pendubot_config::Config) -> SimBoard {
    SimBoard::new(cfg.sim.clone(), TS, Equilibrium::Rest.state(), Vec::new()).unwrap()
}

fn hybrid(cfg: &pendubot_config::Config) -> Hybrid {
    Hybrid::new(cfg.hybrid_params().unwrap())
}

fn generous_safety() -> SafetyMonitor {
    let c = SafetyConfig {
        max_joint_speed_rad_s: 200.0,
        speed_limit_rad_s: 150.0,
    };
    SafetyMonitor::new(&c, TS).unwrap()
}

fn excite<B: Board>(
    board: B,
    cfg: &pendubot_config::Config,
    u: (f64, f64),
) -> ControlLoop<B, Excite> {
    let ec = ExcitationConfig {
        u_min: u.0,
        u_max: u.1,
        ts: TS,
        ..ExcitationConfig::PAPER
    };
    let law = cfg.excite_law(Excitation::new(&ec, 1).unwrap(), board.torque_limit_nm());
    ControlLoop::new(board, law)
}

/// What a [`ProbeBoard`] was last told.
#[derive(Debug)]
struct Probe {
    last_u_bits: AtomicU64,
    amplifier_on: AtomicBool,
    reads: AtomicU64,
    /// Calls of `write_torque` and `set_amplifier` through the board.
    board_writes: AtomicU64,
    /// `board_writes` when the pre-armed zero fired (`u64::MAX`: never).
    writes_at_emergency: AtomicU64,
}

impl Probe {
    fn new() -> Arc<Probe> {
        Arc::new(Probe {
            last_u_bits: AtomicU64::new(0),
            amplifier_on: AtomicBool::new(true),
            reads: AtomicU64::new(0),
            board_writes: AtomicU64::new(0),
            writes_at_emergency: AtomicU64::new(u64::MAX),
        })
    }

    fn last_u(&self) -> f64 {
        f64::from_bits(self.last_u_bits.load(Ordering::SeqCst))
    }
}

/// The simulated board, recording the last command and amplifier state, with injected
/// failures: a panic or an error on the n-th read.
struct ProbeBoard {
    inner: SimBoard,
    probe: Arc<Probe>,
    panic_at: Option<u64>,
    fail_at: Option<u64>,
}

impl ProbeBoard {
    fn new(inner: SimBoard, probe: &Arc<Probe>) -> ProbeBoard {
        ProbeBoard {
            inner,
            probe: Arc::clone(probe),
            panic_at: None,
            fail_at: None,
        }
    }
}

impl Board for ProbeBoard {
    type Error = DaqError;

    fn read_angles(&mut self) -> Result<Angles, DaqError> {
        let n = self.probe.reads.fetch_add(1, Ordering::SeqCst);
        if Some(n) == self.panic_at {
            panic!("injected panic in read_angles");
        }
        if Some(n) == self.fail_at {
            return Err(settings_error("injected read failure"));
        }
        self.inner.read_angles()
    }

    fn write_torque(&mut self, tau_nm: f64) -> Result<(), DaqError> {
        self.probe.board_writes.fetch_add(1, Ordering::SeqCst);
        self.inner.write_torque(tau_nm)?;
        self.probe
            .last_u_bits
            .store(tau_nm.to_bits(), Ordering::SeqCst);
        Ok(())
    }

    fn set_amplifier(&mut self, enabled: bool) -> Result<(), DaqError> {
        self.probe.board_writes.fetch_add(1, Ordering::SeqCst);
        self.inner.set_amplifier(enabled)?;
        self.probe.amplifier_on.store(enabled, Ordering::SeqCst);
        Ok(())
    }

    fn torque_limit_nm(&self) -> f64 {
        self.inner.torque_limit_nm()
    }

    fn emergency_zero(&mut self) -> Option<EmergencyZero> {
        let inner = self.inner.emergency_zero()?;
        let probe = Arc::clone(&self.probe);
        Some(EmergencyZero::new(move || {
            inner.fire();
            let n = probe.board_writes.load(Ordering::SeqCst);
            probe.writes_at_emergency.store(n, Ordering::SeqCst);
        }))
    }
}

type Core<B, L, S> = Runtime<B, L, S, NoPlans>;

fn core<B: Board, L: Law, S: LogSink>(ctrl: ControlLoop<B, L>, sink: S) -> Core<B, L, S> {
    Runtime::new(ctrl, NoPlans, sink, PERIOD_NS)
}

/// Every period goes on (the daemon's observer).
fn go_on<B>(_: &pendubot_runner::Period, _: &B) -> ControlFlow<()> {
    ControlFlow::Continue(())
}

/// Runs `core` for `warm` cycles, then counts this thread's allocations over `measured` more.
fn allocations_in_steady_state<B: Board, L: Law>(
    core: &mut Core<B, L, RingSink>,
    warm: u64,
    measured: u64,
) -> u64 {
    assert!(is_installed(), "the counting allocator is not installed");
    let mut runner = Runner::new(VirtualClock::new(1_000), RunnerConfig::new(PERIOD_NS));
    let mut n = 0u64;
    let mut at_warm = 0;
    let mut at_end = 0;
    let out = runner.run(|c| {
        if n == warm {
            at_warm = allocations_on_this_thread();
        }
        let flow = core.cycle(c, &mut go_on);
        n += 1;
        if n == warm + measured {
            at_end = allocations_on_this_thread();
            return ControlFlow::Break(None);
        }
        flow.map_break(Some)
    });
    assert!(
        matches!(out.reason, pendubot_rt::StopReason::Body(None)),
        "the loop stopped early: {:?}",
        out.reason
    );
    at_end - at_warm
}

#[test]
fn the_steady_state_loop_allocates_nothing() {
    let _machine = super::shared();
    let f = Fixture::new();
    let cfg = f.load(&[]);
    // Hybrid controller with the safety monitor; queue large enough never to fill.
    let (sink, mut rx) = RingSink::with_capacity(1 << 15);
    let drops = sink.drops();
    let mut c = Runtime::new(
        ControlLoop::new(sim_board(&cfg), hybrid(&cfg)).with_safety(generous_safety()),
        NoPlans,
        sink,
        PERIOD_NS,
    )
    .with_drop_counter(drops);
    // A short warm-up (50 ms: the start and the first jumps), so the measured stretch still
    // holds the throw's catch (at about 0.35 s from rest with the recorded schedules, later
    // with the stand-in ones) and the first timing windows.
    let (warm, measured) = (100, 8_000);
    assert_eq!(allocations_in_steady_state(&mut c, warm, measured), 0);
    // The measured stretch did the whole job: samples, timing windows and jumps.
    let records: Vec<Record> = rx.try_iter().map(|e| e.record).collect();
    let t_warm = warm as f64 * TS;
    let after = |r: &&Record| r.t() >= t_warm;
    let count =
        |pred: fn(&Record) -> bool| records.iter().filter(after).filter(|r| pred(r)).count();
    assert_eq!(count(|r| matches!(r, Record::State(_))), measured as usize);
    assert!(count(|r| matches!(r, Record::Timing(_))) >= 3);
    assert!(
        count(|r| matches!(r, Record::Mode(_))) >= 1,
        "no jump in the measured stretch: {:?}",
        records
            .iter()
            .filter(|r| matches!(r, Record::Mode(_)))
            .collect::<Vec<_>>()
    );

    // The excitation too.
    let (sink, _rx) = RingSink::with_capacity(1 << 15);
    let mut c = core(excite(sim_board(&cfg), &cfg, (-1.0, 1.0)), sink);
    assert_eq!(allocations_in_steady_state(&mut c, warm, measured), 0);
}

#[test]
fn a_stalled_logger_makes_the_loop_drop_and_count_never_wait() {
    let _machine = super::shared();
    let f = Fixture::new();
    let cfg = f.load(&[]);
    let (gate_tx, gate_rx) = crossbeam_channel::bounded::<()>(0);
    let path = f.logs().join("stall.mcap");
    let capacity = 64;
    let (writer, sink) = spawn_writer(
        &path,
        WriterOptions {
            queue_capacity: capacity,
            stall_until: Some(gate_rx),
            flush_interval: Duration::from_millis(50),
            ..WriterOptions::default()
        },
    )
    .unwrap();
    let drops = sink.drops();
    let (done_tx, done_rx) = std::sync::mpsc::channel();
    let (go_tx, go_rx) = std::sync::mpsc::channel::<()>();
    let loop_drops = Arc::clone(&drops);
    // The loop runs on its own thread; a push that blocked would hang it, which the
    // receive below turns into a failure instead of a hung test.
    std::thread::spawn(move || {
        let mut c = Runtime::new(
            ControlLoop::new(sim_board(&cfg), hybrid(&cfg)),
            NoPlans,
            sink,
            PERIOD_NS,
        )
        .with_drop_counter(loop_drops);
        let clock = VirtualClock::new(0);
        let body_clock = clock.clone();
        let mut runner = Runner::new(clock, RunnerConfig::new(PERIOD_NS));
        let mut run = |cycles: u64| {
            let mut n = 0;
            runner.run(|cy| {
                // 100 µs of compute per period, in virtual time.
                body_clock.advance(100_000);
                let flow = c.cycle(cy, &mut go_on);
                n += 1;
                if n == cycles {
                    ControlFlow::Break(())
                } else {
                    flow.map_break(|_| ())
                }
            })
        };
        let stalled = run(4_000);
        done_tx.send(stalled).unwrap();
        // A second stretch once the writer runs again, so the file records the loss: on the
        // real clock at 2 kHz, which the writer keeps up with, so its records (and the timing
        // window that closes after 2000 cycles) get through.
        if go_rx.recv().is_ok() {
            let mut real = Runner::new(pendubot_rt::MonotonicClock, RunnerConfig::new(PERIOD_NS));
            let mut n = 0;
            let out = real.run(|cy| {
                let flow = c.cycle(cy, &mut go_on);
                n += 1;
                if n == 3_000 {
                    ControlFlow::Break(())
                } else {
                    flow.map_break(|_| ())
                }
            });
            done_tx.send(out).unwrap();
        }
        // Dropping the loop (and its sink) lets the writer finish the file.
    });
    let stalled = done_rx
        .recv_timeout(Duration::from_secs(120))
        .expect("the loop blocked on the stalled logger");
    assert_eq!(stalled.totals.window.cycles, 4_000);
    assert_eq!(stalled.totals.window.overruns, 0);
    assert_eq!(stalled.totals.window.skipped, 0);
    let dropped = drops.load(Ordering::SeqCst);
    assert!(
        dropped >= 4_000 - capacity as u64,
        "{dropped} records dropped with a {capacity}-record queue and a stalled writer"
    );
    // Release the writer; wait (hang guard only) until it has started draining the queue.
    drop(gate_tx);
    for _ in 0..12_000 {
        if writer.progress().states_written > 0 {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    go_tx.send(()).unwrap();
    let after = done_rx
        .recv_timeout(Duration::from_secs(120))
        .expect("the loop did not finish");
    assert_eq!(after.totals.window.cycles, 3_000);
    let stats = writer.join().unwrap();
    let total_drops = drops.load(Ordering::SeqCst);
    // The first record through after the stall carries the count of the stalled stretch.
    assert!(
        stats.drops_seen >= dropped && stats.drops_seen <= total_drops,
        "seen {} of {total_drops} drops, {dropped} while stalled",
        stats.drops_seen
    );
    let log = read_log(&path).unwrap();
    let warned: u64 = log
        .logs
        .iter()
        .filter(|l| l.message.contains("dropped"))
        .filter_map(|l| l.message.split_whitespace().next()?.parse::<u64>().ok())
        .sum();
    assert_eq!(warned, stats.drops_seen, "{:?}", log.logs);
    assert!(
        log.timings.iter().any(|t| t.drops >= dropped),
        "{:?}",
        log.timings
    );
}

#[test]
fn a_panic_in_the_loop_writes_zero_and_disables_the_amplifier() {
    let _machine = super::shared();
    let f = Fixture::new();
    let cfg = f.load(&[]);
    let probe = Probe::new();
    let mut board = ProbeBoard::new(sim_board(&cfg), &probe);
    board.panic_at = Some(300);
    let (sink, _rx) = RingSink::with_capacity(1 << 12);
    let mut c = core(excite(board, &cfg, (0.5, 1.0)), sink);
    // As in the daemon: the loop thread by its name, with the daemon's panic hook (silent on
    // that thread, default elsewhere).
    install_panic_hook();
    let r = std::thread::Builder::new()
        .name(RT_THREAD.into())
        .spawn(move || {
            let mut runner = Runner::new(VirtualClock::new(0), RunnerConfig::new(PERIOD_NS));
            c.run(&mut runner, go_on)
        })
        .unwrap()
        .join()
        .expect("the panic was caught inside the loop thread");
    assert!(
        matches!(&r.stop, Stop::Fault(Fault::Panic(m))
            if m.contains("injected panic") && m.contains("inproc.rs")),
        "{:?}",
        r.stop
    );
    assert_eq!(r.periods, 300);
    // The hook fired the pre-armed zero during the panic, inside `read_angles`: before the
    // unwinding reached the safe stop, which then wrote zero and disabled the amplifier again.
    let at_emergency = probe.writes_at_emergency.load(Ordering::SeqCst);
    assert_eq!(
        at_emergency, 301,
        "the activation, then one write per period, none after the panic yet"
    );
    assert!(probe.board_writes.load(Ordering::SeqCst) > at_emergency);
    assert_eq!(probe.last_u(), 0.0);
    assert!(!probe.amplifier_on.load(Ordering::SeqCst));
}

#[test]
fn a_board_error_stops_with_zero_output_and_the_cause() {
    let _machine = super::shared();
    let f = Fixture::new();
    let cfg = f.load(&[]);
    let probe = Probe::new();
    let mut board = ProbeBoard::new(sim_board(&cfg), &probe);
    board.fail_at = Some(200);
    let (sink, mut rx) = RingSink::with_capacity(1 << 12);
    let mut c = core(excite(board, &cfg, (0.5, 1.0)), sink);
    let mut runner = Runner::new(VirtualClock::new(0), RunnerConfig::new(PERIOD_NS));
    let r = c.run(&mut runner, go_on);
    match &r.stop {
        Stop::Fault(f @ Fault::Period(_)) => {
            assert!(f.to_string().contains("injected read failure"), "{f}")
        }
        other => panic!("{other:?}"),
    }
    assert!(!r.stop.is_clean());
    assert_eq!(probe.last_u(), 0.0);
    assert!(!probe.amplifier_on.load(Ordering::SeqCst));
    let logged: Vec<&str> = rx
        .try_iter()
        .filter_map(|e| match e.record {
            Record::Log(l) => Some(l.message),
            _ => None,
        })
        .collect();
    assert!(
        logged.contains(&"fault: board error; output zeroed"),
        "{logged:?}"
    );
}

#[test]
fn a_safety_trip_stops_with_zero_output() {
    let _machine = super::shared();
    let f = Fixture::new();
    let cfg = f.load(&[]);
    let probe = Probe::new();
    let board = ProbeBoard::new(sim_board(&cfg), &probe);
    let (sink, _rx) = RingSink::with_capacity(1 << 14);
    // The excitation swings the links faster than 0.5 rad/s within a second or so.
    let strict = SafetyConfig {
        max_joint_speed_rad_s: 100.0,
        speed_limit_rad_s: 0.5,
    };
    let mut c = Runtime::new(
        excite(board, &cfg, (0.5, 1.0)).with_safety(SafetyMonitor::new(&strict, TS).unwrap()),
        NoPlans,
        sink,
        PERIOD_NS,
    )
    .with_duration(Some(10.0));
    let mut runner = Runner::new(VirtualClock::new(0), RunnerConfig::new(PERIOD_NS));
    let r = c.run(&mut runner, go_on);
    assert!(
        matches!(&r.stop, Stop::Fault(Fault::Period(LoopFault::Safety(m))) if m.to_string().contains("0.5")),
        "{:?}",
        r.stop
    );
    assert_eq!(probe.last_u(), 0.0);
    assert!(!probe.amplifier_on.load(Ordering::SeqCst));
}

#[test]
fn consecutive_overruns_stop_with_zero_output() {
    let _machine = super::shared();
    let f = Fixture::new();
    let cfg = f.load(&[]);
    let probe = Probe::new();
    let board = ProbeBoard::new(sim_board(&cfg), &probe);
    let (sink, mut rx) = RingSink::with_capacity(1 << 12);
    let mut c = core(excite(board, &cfg, (0.5, 1.0)), sink);
    // From the 100th sleep on, every wake-up is 1.5 periods late: every cycle overruns.
    let clock = VirtualClock::new(0).with_wake_latency(|k, _| if k >= 100 { 750_000 } else { 0 });
    let mut runner = Runner::new(
        clock,
        RunnerConfig {
            max_consecutive_overruns: 10,
            ..RunnerConfig::new(PERIOD_NS)
        },
    );
    let r = c.run(&mut runner, go_on);
    assert!(
        matches!(r.stop, Stop::Fault(Fault::Overruns { count: 10 })),
        "{:?}",
        r.stop
    );
    assert_eq!(probe.last_u(), 0.0);
    assert!(!probe.amplifier_on.load(Ordering::SeqCst));
    let logs: Vec<_> = rx
        .try_iter()
        .filter_map(|e| match e.record {
            Record::Log(l) => Some((l.message, l.value)),
            Record::Timing(t) => Some(("timing", t.overruns as f64)),
            _ => None,
        })
        .collect();
    assert!(logs.contains(&("timing", 10.0)), "{logs:?}");
    assert!(
        logs.contains(&(
            "deadlines missed in the last timing window; overruns:",
            10.0
        )),
        "{logs:?}"
    );
    assert!(
        logs.iter()
            .any(|(m, _)| *m == "fault: too many consecutive overruns; output zeroed"),
        "{logs:?}"
    );
}

#[test]
fn a_stop_request_zeroes_the_output_at_the_next_period() {
    let _machine = super::shared();
    let f = Fixture::new();
    let cfg = f.load(&[]);
    let probe = Probe::new();
    let board = ProbeBoard::new(sim_board(&cfg), &probe);
    let (sink, _rx) = RingSink::with_capacity(1 << 12);
    let shared = Shared::new();
    let mut c = Runtime::new(excite(board, &cfg, (0.5, 1.0)), NoPlans, sink, PERIOD_NS)
        .with_shared(Arc::clone(&shared));
    // The request arrives while the loop sleeps towards deadline 100.
    let clock = VirtualClock::new(0).with_wake_latency(move |k, _| {
        if k == 100 {
            shared.stop.store(true, Ordering::SeqCst);
        }
        0
    });
    let mut runner = Runner::new(clock, RunnerConfig::new(PERIOD_NS));
    let r = c.run(&mut runner, go_on);
    assert!(matches!(r.stop, Stop::Requested), "{:?}", r.stop);
    assert!(r.stop.is_clean());
    assert_eq!(
        r.periods, 100,
        "stopped at the first deadline after the request"
    );
    assert_eq!(probe.last_u(), 0.0);
    assert!(!probe.amplifier_on.load(Ordering::SeqCst));
}

#[test]
fn after_skipped_periods_the_controller_keeps_the_clocks_time() {
    let _machine = super::shared();
    let f = Fixture::new();
    let cfg = f.load(&[]);
    let (sink, _rx) = RingSink::with_capacity(1 << 14);
    let mut c = Runtime::new(
        ControlLoop::new(sim_board(&cfg), hybrid(&cfg)),
        NoPlans,
        sink,
        PERIOD_NS,
    )
    .with_duration(Some(1.0));
    // Three wake-ups 2.5 periods late (at sleeps 300, 900 and 1500): each skips deadlines.
    let clock = VirtualClock::new(0).with_wake_latency(|k, _| {
        if [300, 900, 1500].contains(&k) {
            1_250_000
        } else {
            0
        }
    });
    let mut runner = Runner::new(clock, RunnerConfig::new(PERIOD_NS));
    let r = c.run(&mut runner, go_on);
    assert!(matches!(r.stop, Stop::Duration), "{:?}", r.stop);
    let skipped = r.totals.window.skipped;
    assert!(skipped >= 3, "the clock skipped {skipped} deadlines");
    // The controller's time is the last deadline's, not the count of periods it ran.
    let ran = r.periods;
    let t_hybrid = c.ctrl.law.time();
    let t_clock = (ran + skipped - 1) as f64 * TS;
    assert!(
        (t_hybrid - t_clock).abs() < 1e-9,
        "controller time {t_hybrid} s, clock {t_clock} s ({ran} periods run, {skipped} skipped)"
    );
}
