//! Measures the accuracy of `identify` on the simulated experiment of the integration tests,
//! over the perturbation patterns and several excitation seeds: the numbers in
//! `docs/identification.md`.
//!
//! `cargo run --release -p pendubot-identify --example accuracy [seeds]` (default 4 seeds;
//! each case simulates 15 s and takes about 0.1 s).

#[path = "../tests/common/mod.rs"]
mod common;

use common::{PATTERNS, perturbed, relative_errors, rest, simulate};
use pendubot_control::excitation::{Excitation, ExcitationConfig};
use pendubot_identify::{IdentifyOptions, Windows, WorkIntegral, identify};

struct Case {
    name: &'static str,
    hold_s: f64,
    noise_counts: i64,
    opts: IdentifyOptions,
}

fn main() {
    let seeds: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(4);
    let d = IdentifyOptions::default();
    let sliding = Windows::Sliding {
        length_s: 1.0,
        stride_s: 0.05,
    };
    let literal = IdentifyOptions {
        windows: Windows::FromStart { count: 32 },
        work: WorkIntegral::Trapezoid,
        ..d
    };
    let cases = [
        Case {
            name: "default",
            hold_s: 0.1,
            noise_counts: 0,
            opts: d,
        },
        Case {
            name: "default, ±1 count noise",
            hold_s: 0.1,
            noise_counts: 1,
            opts: d,
        },
        Case {
            name: "hold 0.5 ms (white)",
            hold_s: 0.0005,
            noise_counts: 0,
            opts: IdentifyOptions {
                windows: sliding,
                ..d
            },
        },
        Case {
            name: "hold 20 ms",
            hold_s: 0.02,
            noise_counts: 0,
            opts: IdentifyOptions {
                windows: sliding,
                ..d
            },
        },
        Case {
            name: "hold 50 ms",
            hold_s: 0.05,
            noise_counts: 0,
            opts: IdentifyOptions {
                windows: sliding,
                ..d
            },
        },
        Case {
            name: "sliding 1 s windows",
            hold_s: 0.1,
            noise_counts: 0,
            opts: IdentifyOptions {
                windows: sliding,
                ..d
            },
        },
        Case {
            name: "sliding, raw held work",
            hold_s: 0.1,
            noise_counts: 0,
            opts: IdentifyOptions {
                windows: sliding,
                work: WorkIntegral::HeldInput,
                ..d
            },
        },
        Case {
            name: "hold 200 ms",
            hold_s: 0.2,
            noise_counts: 0,
            opts: d,
        },
        Case {
            name: "paper literal: [0,t] x32, trapz",
            hold_s: 0.1,
            noise_counts: 0,
            opts: literal,
        },
        Case {
            name: "paper literal, ±1 count noise",
            hold_s: 0.1,
            noise_counts: 1,
            opts: literal,
        },
    ];
    println!(
        "worst |relative error| in % over {} patterns x {seeds} seeds",
        PATTERNS.len()
    );
    println!(
        "{:<34} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7}",
        "case", "θ1", "θ2", "θ3", "θ4", "θ5", "θ6", "θ7"
    );
    for c in &cases {
        let mut worst = [0.0_f64; 7];
        let mut failures = 0;
        for seed in 0..seeds {
            for (p, pattern) in PATTERNS.iter().enumerate() {
                let truth = perturbed(*pattern);
                let cfg = ExcitationConfig {
                    hold_s: c.hold_s,
                    ..ExcitationConfig::PAPER
                };
                let u: Vec<f64> = Excitation::new(&cfg, 1000 * seed + p as u64)
                    .unwrap()
                    .collect();
                let (rec, _) = simulate(&truth, &u, rest(), c.noise_counts, seed + 1);
                match identify(&rec, &c.opts) {
                    Ok(id) => {
                        let e = relative_errors(&id.theta, &truth);
                        for (w, e) in worst.iter_mut().zip(e) {
                            *w = w.max(e.abs());
                        }
                    }
                    Err(_) => failures += 1,
                }
            }
        }
        let cols: Vec<String> = worst
            .iter()
            .map(|w| format!("{:>7.2}", 100.0 * w))
            .collect();
        let note = if failures > 0 {
            format!("  ({failures} errors)")
        } else {
            String::new()
        };
        println!("{:<34} {}{note}", c.name, cols.join(" "));
    }
}
