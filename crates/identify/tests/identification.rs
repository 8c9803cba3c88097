//! Integration tests of `pendubot-identify`: a simulated identification experiment (the
//! model of eq. 1 at T_s = 0.5 ms, 4 RK4 substeps, zero-order-hold input, 4096-count
//! encoders) identified from angles and u only, and the error classes.

mod common;

use common::{
    COUNTS_PER_REV, PATTERNS, excitation, perturbed, relative_errors, rest, simulate, simulate_with,
};
use pendubot_control::excitation::{Excitation, ExcitationConfig};
use pendubot_identify::{
    IdentifyError, IdentifyOptions, Recording, Velocities, VelocitySource, Windows, WorkIntegral,
    identify, identify_stretches,
};
use pendubot_model::{State, TS_PAPER, Theta};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::f64::consts::PI;

/// Counts the allocations of the current thread (tests run on several threads).
struct CountingAlloc;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

fn assert_accurate(errors: &[f64; 7], what: &str) {
    for (i, e) in errors.iter().enumerate() {
        let tol = if i < 5 { 0.02 } else { 0.10 };
        assert!(
            e.abs() <= tol,
            "{what}: θ{} off by {:+.3} % (tolerance {} %)",
            i + 1,
            100.0 * e,
            100.0 * tol
        );
    }
}

fn show(what: &str, e: &[f64; 7]) {
    let pct: Vec<String> = e.iter().map(|e| format!("{:+.3}", 100.0 * e)).collect();
    println!("{what}: relative errors % θ1..θ7 = [{}]", pct.join(", "));
}

fn check_patterns(noise_counts: i64) {
    let mut worst = [0.0_f64; 7];
    for (p, pattern) in PATTERNS.iter().enumerate() {
        let truth = perturbed(*pattern);
        let (rec, _) = simulate(
            &truth,
            &excitation(11 + p as u64),
            rest(),
            noise_counts,
            p as u64,
        );
        let id = identify(&rec, &IdentifyOptions::default()).unwrap();
        let e = relative_errors(&id.theta, &truth);
        show(&format!("noise {noise_counts}, pattern {p}"), &e);
        println!(
            "  rows {}, condition {:.1}, relative residual {:.2e}, R² {:.6}",
            id.rows, id.fit.condition_number, id.fit.relative_residual, id.fit.r_squared
        );
        assert_accurate(&e, &format!("noise {noise_counts}, pattern {p}"));
        assert!(id.fit.r_squared > 0.999, "R² {}", id.fit.r_squared);
        assert!(id.fit.at_bound.iter().all(|b| !b));
        assert!(id.rows > 500);
        for (w, e) in worst.iter_mut().zip(e) {
            *w = w.max(e.abs());
        }
    }
    show(&format!("noise {noise_counts}, worst |error|"), &worst);
}

#[test]
fn identifies_perturbed_plants_from_quantized_angles() {
    check_patterns(0);
}

#[test]
fn identifies_perturbed_plants_with_one_count_of_encoder_noise() {
    check_patterns(1);
}

#[test]
fn the_paper_literal_variant_still_lands_near_the_truth() {
    // Windows [0, t] (32 of them) and trapz(u φ̇1): the paper's recipe. Less accurate; see
    // docs/identification.md.
    let truth = perturbed(PATTERNS[1]);
    let (rec, _) = simulate(&truth, &excitation(21), rest(), 0, 0);
    let opts = IdentifyOptions {
        windows: Windows::FromStart { count: 32 },
        work: WorkIntegral::Trapezoid,
        ..IdentifyOptions::default()
    };
    let id = identify(&rec, &opts).unwrap();
    assert_eq!(id.rows, 32);
    let e = relative_errors(&id.theta, &truth);
    show("paper-literal", &e);
    // Measured worst case over 20 experiments: 5 % (docs/identification.md).
    assert!(e.iter().all(|e| e.abs() < 0.10), "{e:?}");
}

#[test]
fn logged_velocities_are_used_unless_told_otherwise() {
    let truth = Theta::PAPER;
    let (rec, states) = simulate(&truth, &excitation(5), rest(), 0, 0);
    let smoothed = identify(&rec, &IdentifyOptions::default()).unwrap();

    // Exact velocities: at least as accurate as smoothing.
    let exact = Recording {
        velocities: Some(Velocities {
            dphi1: states.iter().map(|x| x[1]).collect(),
            dphi2: states.iter().map(|x| x[3]).collect(),
        }),
        ..rec.clone()
    };
    let id = identify(&exact, &IdentifyOptions::default()).unwrap();
    let e = relative_errors(&id.theta, &truth);
    show("exact logged velocities", &e);
    assert_accurate(&e, "exact logged velocities");

    // Velocities logged 10 % too large: the kinetic parameters come out ≈ 1/1.21 smaller,
    // which shows they were used...
    let scaled = Recording {
        velocities: exact.velocities.as_ref().map(|v| Velocities {
            dphi1: v.dphi1.iter().map(|d| 1.1 * d).collect(),
            dphi2: v.dphi2.iter().map(|d| 1.1 * d).collect(),
        }),
        ..rec.clone()
    };
    let id = identify(&scaled, &IdentifyOptions::default()).unwrap();
    assert!(id.theta.theta1 < 0.9 * truth.theta1, "{:?}", id.theta);
    // ...and `Smoothed` ignores them.
    let opts = IdentifyOptions {
        velocity: VelocitySource::Smoothed,
        ..IdentifyOptions::default()
    };
    assert_eq!(identify(&scaled, &opts).unwrap(), smoothed);
}

#[test]
fn wrapped_angles_give_the_same_result() {
    // φ2 of this excitation spins through full turns; wrap both angles into [−π, π).
    let cfg = ExcitationConfig {
        hold_s: 0.2,
        ..ExcitationConfig::PAPER
    };
    let u: Vec<f64> = Excitation::new(&cfg, 3).unwrap().collect();
    let (rec, states) = simulate(&Theta::PAPER, &u, rest(), 0, 0);
    assert!(states.iter().any(|x| x[2].abs() > 2.0 * PI), "no full turn");
    let wrapped = Recording {
        phi1: rec
            .phi1
            .iter()
            .map(|&a| pendubot_model::wrap_angle(a))
            .collect(),
        phi2: rec
            .phi2
            .iter()
            .map(|&a| pendubot_model::wrap_angle(a))
            .collect(),
        ..rec.clone()
    };
    let a = identify(&rec, &IdentifyOptions::default()).unwrap();
    let b = identify(&wrapped, &IdentifyOptions::default()).unwrap();
    let (ta, tb) = (a.theta.to_array(), b.theta.to_array());
    for i in 0..7 {
        assert!(
            (ta[i] - tb[i]).abs() <= 1e-9 * ta[i],
            "θ{}: {} vs {}",
            i + 1,
            ta[i],
            tb[i]
        );
    }
}

#[test]
fn unmodelled_coulomb_friction_shows_in_the_fit_quality() {
    let truth = Theta::PAPER;
    let u = excitation(8);
    let (clean, _) = simulate(&truth, &u, rest(), 0, 0);
    let (dirty, _) = simulate_with(&truth, &u, rest(), 0, 0, 0.05);
    let a = identify(&clean, &IdentifyOptions::default()).unwrap();
    let b = identify(&dirty, &IdentifyOptions::default()).unwrap();
    println!(
        "relative residual clean {:.2e}, with 0.05 N·m Coulomb friction {:.2e}",
        a.fit.relative_residual, b.fit.relative_residual
    );
    assert!(b.fit.relative_residual > 3.0 * a.fit.relative_residual);
}

#[test]
fn excitation_sample_does_not_allocate() {
    let mut e = Excitation::new(&ExcitationConfig::PAPER, 1).unwrap();
    let before = ALLOCATIONS.with(Cell::get);
    let mut sum = 0.0;
    for _ in 0..40_000 {
        sum += e.sample();
    }
    let after = ALLOCATIONS.with(Cell::get);
    assert!(sum.is_finite());
    assert_eq!(after - before, 0);
    // The counter works: a Vec allocates.
    let v = vec![sum; 3];
    assert_eq!(ALLOCATIONS.with(Cell::get) - after, 1);
    drop(v);
}

// --- The error classes ----------------------------------------------------------------------

fn good_recording() -> Recording {
    simulate(&Theta::PAPER, &excitation(2), rest(), 0, 0).0
}

#[test]
fn inconsistent_lengths_are_named() {
    let mut r = good_recording();
    r.u.pop();
    let e = identify(&r, &IdentifyOptions::default()).unwrap_err();
    assert_eq!(
        e,
        IdentifyError::LengthMismatch {
            signal: "u",
            len: 30_000,
            expected: 30_001
        }
    );
    assert!(e.to_string().contains("`u` has 30000 samples"), "{e}");
    let mut r = good_recording();
    r.velocities = Some(Velocities {
        dphi1: vec![0.0; 30_001],
        dphi2: vec![0.0; 3],
    });
    assert!(matches!(
        identify(&r, &IdentifyOptions::default()),
        Err(IdentifyError::LengthMismatch {
            signal: "dphi2",
            len: 3,
            ..
        })
    ));
}

#[test]
fn non_finite_data_is_located() {
    let mut r = good_recording();
    r.phi2[1234] = f64::NAN;
    match identify(&r, &IdentifyOptions::default()) {
        Err(IdentifyError::NonFinite {
            signal,
            index,
            value,
        }) => {
            assert_eq!((signal, index), ("phi2", 1234));
            assert!(value.is_nan());
        }
        other => panic!("{other:?}"),
    }
    let mut r = good_recording();
    r.t[7] = f64::INFINITY;
    assert!(matches!(
        identify(&r, &IdentifyOptions::default()),
        Err(IdentifyError::NonFinite {
            signal: "t",
            index: 7,
            ..
        })
    ));
}

#[test]
fn a_dropped_sample_is_a_non_uniform_time_step() {
    let mut r = good_recording();
    for v in [&mut r.t, &mut r.phi1, &mut r.phi2, &mut r.u] {
        v.remove(10_000);
    }
    match identify(&r, &IdentifyOptions::default()) {
        Err(IdentifyError::NonUniformTime { index, dt, .. }) => {
            assert_eq!(index, 9_999);
            assert!((dt - 2.0 * TS_PAPER).abs() < 1e-12);
        }
        other => panic!("{other:?}"),
    }
    // Time going backwards, and a constant clock, too.
    let mut r = good_recording();
    r.t.swap(100, 101);
    assert!(matches!(
        identify(&r, &IdentifyOptions::default()),
        Err(IdentifyError::NonUniformTime { index: 99, .. })
    ));
    let mut r = good_recording();
    r.t.iter_mut().for_each(|t| *t = 1.0);
    assert!(matches!(
        identify(&r, &IdentifyOptions::default()),
        Err(IdentifyError::NonUniformTime { .. })
    ));
}

/// The samples `range` of `r`.
fn slice(r: &Recording, range: std::ops::Range<usize>) -> Recording {
    Recording {
        t: r.t[range.clone()].to_vec(),
        phi1: r.phi1[range.clone()].to_vec(),
        phi2: r.phi2[range.clone()].to_vec(),
        u: r.u[range].to_vec(),
        velocities: None,
    }
}

#[test]
fn a_recording_with_gaps_is_identified_on_its_stretches() {
    let truth = perturbed(PATTERNS[1]);
    let r = simulate(&truth, &excitation(3), rest(), 0, 0).0;
    let n = r.t.len();
    // Samples dropped every n / 6: no stretch is the whole run, each is long enough alone;
    // and one stretch too short to take part.
    let cuts: Vec<usize> = (1..6).map(|i| i * n / 6).collect();
    let mut stretches = Vec::new();
    let mut a = 0;
    for &c in &cuts {
        stretches.push(slice(&r, a..c - 5));
        a = c;
    }
    stretches.push(slice(&r, a..n));
    stretches.push(slice(&r, 0..100));
    let opts = IdentifyOptions::default();
    let whole = identify(&r, &opts).unwrap();
    let split = identify_stretches(&stretches, &opts).unwrap();
    assert_accurate(&relative_errors(&split.theta, &truth), "stretches");
    assert!(split.rows < whole.rows, "{} vs {}", split.rows, whole.rows);
    // None long enough: the longest one's error.
    assert!(matches!(
        identify_stretches(&[slice(&r, 0..100), slice(&r, 0..2000)], &opts),
        Err(IdentifyError::TooShort { samples: 2000, .. })
    ));
}

#[test]
fn short_recordings_are_too_short() {
    let full = good_recording();
    for n in [0, 1, 2, 100, 3_000] {
        let r = Recording {
            t: full.t[..n].to_vec(),
            phi1: full.phi1[..n].to_vec(),
            phi2: full.phi2[..n].to_vec(),
            u: full.u[..n].to_vec(),
            velocities: None,
        };
        match identify(&r, &IdentifyOptions::default()) {
            Err(IdentifyError::TooShort { samples, needed }) => {
                assert_eq!(samples, n);
                assert!(needed > n);
            }
            other => panic!("{n} samples: {other:?}"),
        }
    }
}

#[test]
fn an_input_without_holds_gives_no_hold_centred_windows() {
    let cfg = ExcitationConfig {
        hold_s: 0.0,
        ..ExcitationConfig::PAPER
    };
    let u: Vec<f64> = Excitation::new(&cfg, 6).unwrap().collect();
    let (r, _) = simulate(&Theta::PAPER, &u, rest(), 0, 0);
    let e = identify(&r, &IdentifyOptions::default()).unwrap_err();
    assert_eq!(
        e,
        IdentifyError::TooFewWindows {
            windows: 0,
            min_run: 120
        }
    );
    assert!(e.to_string().contains("Windows::Sliding"), "{e}");
}

#[test]
fn a_locked_second_link_is_too_little_excitation() {
    // φ2 ≡ 0: ½φ̇1², ½(φ̇1+φ̇2)² and cos φ2 (φ̇1² + φ̇1φ̇2) become proportional.
    let mut r = good_recording();
    r.phi2.iter_mut().for_each(|p| *p = 0.0);
    let e = identify(&r, &IdentifyOptions::default()).unwrap_err();
    assert!(
        matches!(e, IdentifyError::TooLittleExcitation { .. }),
        "{e:?}"
    );
    assert!(e.to_string().starts_with("too little excitation"), "{e}");
    // A barely moving plant (0.1 mN·m of input, below one encoder count) too.
    let cfg = ExcitationConfig {
        u_min: -1e-4,
        u_max: 1e-4,
        ..ExcitationConfig::PAPER
    };
    let u: Vec<f64> = Excitation::new(&cfg, 4).unwrap().collect();
    let (r, _) = simulate(&Theta::PAPER, &u, rest(), 0, 0);
    assert!(matches!(
        identify(&r, &IdentifyOptions::default()),
        Err(IdentifyError::TooLittleExcitation { .. })
    ));
}

#[test]
fn a_nearly_collinear_regressor_is_rejected_by_its_condition_number() {
    // Link 2 moves, but only a little, against link 1: the columns are far from zero yet
    // nearly dependent.
    let mut r = good_recording();
    let q = 2.0 * PI / COUNTS_PER_REV;
    r.phi2
        .iter_mut()
        .for_each(|p| *p = ((0.01 * *p) / q).round() * q);
    match identify(&r, &IdentifyOptions::default()) {
        Err(IdentifyError::TooLittleExcitation { condition, max }) => {
            assert!(condition.is_finite() && condition > max, "{condition}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn free_motion_without_input_did_no_work() {
    let u = vec![0.0; 30_000];
    let (r, _) = simulate(&Theta::PAPER, &u, State::new(2.0, 0.0, 1.0, 0.0), 0, 0);
    let opts = IdentifyOptions {
        windows: Windows::Sliding {
            length_s: 1.0,
            stride_s: 0.05,
        },
        ..IdentifyOptions::default()
    };
    assert!(matches!(
        identify(&r, &opts),
        Err(IdentifyError::NoInputWork { .. })
    ));
}

#[test]
fn bad_options_are_named() {
    let r = good_recording();
    let d = IdentifyOptions::default();
    let cases = [
        (
            "gravity",
            IdentifyOptions {
                gravity: -9.81,
                ..d
            },
        ),
        (
            "savgol_half_width",
            IdentifyOptions {
                savgol_half_width: 0,
                ..d
            },
        ),
        (
            "savgol_order",
            IdentifyOptions {
                savgol_order: 99,
                ..d
            },
        ),
        ("hold_order", IdentifyOptions { hold_order: 1, ..d }),
        (
            "max_condition",
            IdentifyOptions {
                max_condition: f64::NAN,
                ..d
            },
        ),
        (
            "windows.max_length_s",
            IdentifyOptions {
                windows: Windows::HoldCenters {
                    min_length_s: 1.0,
                    max_length_s: 0.5,
                },
                ..d
            },
        ),
        (
            "windows.count",
            IdentifyOptions {
                windows: Windows::FromStart { count: 3 },
                ..d
            },
        ),
    ];
    for (name, o) in cases {
        match identify(&r, &o) {
            Err(IdentifyError::InvalidOption { option, .. }) => assert_eq!(option, name),
            other => panic!("{name}: {other:?}"),
        }
    }
}

#[test]
fn garbage_recordings_give_errors_not_panics() {
    let mut s: u64 = 0x1234_5678;
    let mut next = move || {
        s = s
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let short = IdentifyOptions {
        windows: Windows::Sliding {
            length_s: 0.01,
            stride_s: 0.001,
        },
        ..IdentifyOptions::default()
    };
    for case in 0..200 {
        let n = (next() * 400.0) as usize;
        let mut r = Recording::default();
        for k in 0..n {
            r.t.push(k as f64 * 0.001 + if case % 5 == 0 { 1e-4 * next() } else { 0.0 });
            r.phi1.push(100.0 * (next() - 0.5));
            r.phi2.push(if case % 7 == 0 { 1e300 } else { next() });
            r.u.push(if case % 3 == 0 { 0.0 } else { next() - 0.5 });
        }
        if case % 11 == 0 && n > 0 {
            r.u[n / 2] = f64::NAN;
        }
        for opts in [IdentifyOptions::default(), short] {
            // An error or a usable θ, never a panic, and never a non-finite or negative θ.
            if let Ok(id) = identify(&r, &opts) {
                let th = id.theta.to_array();
                assert!(
                    th.iter().all(|v| v.is_finite() && *v >= 0.0),
                    "case {case}: identify returned θ = {th:?}"
                );
            }
        }
    }
}
