//! Issue 5: the hybrid controller runs through the Quanser HIL backend — loaded at run time
//! exactly as on a rig — against the stand-in `libhil.so` (whose card simulates the pendubot),
//! and ends upright as on the simulated board.
//!
//! The stand-in is found or built by `pendubot-standin-probe`, as for the backends' own hardware
//! tests: with its own target directory (so it cannot wait on the lock the outer `cargo test`
//! holds), or taken from `PENDUBOT_STANDIN_DIR`.

use pendubot_control::Hybrid;
use pendubot_daq::config::{CounterEncoding, MotorConfig, RigCalibration};
use pendubot_log::NoLog;
use pendubot_planner::NoPlans;
use pendubot_quanser::QuanserBoard;
use pendubot_rt::VirtualClock;
use pendubot_runner::sim::{period_ns, sim_runner};
use pendubot_runner::{ControlLoop, Runtime, Stop};
use pendubot_standin_probe::{hil_cfg, joint};
use std::ffi::{CString, c_char};
use std::ops::ControlFlow;
use std::path::PathBuf;
use std::time::Duration;
use system_tests::config;

#[test]
fn the_hybrid_controller_swings_up_through_the_hil_backend() {
    let lib_path = PathBuf::from(pendubot_standin_probe::hil_path());
    let c = config(&[]);
    let params = c.hybrid_params().unwrap();
    // The stand-in's motor gives 1 N·m per volt; the same 10 N·m limit as the simulated board.
    let rig = RigCalibration {
        joint1: joint(0, 0, 32, CounterEncoding::TwosComplement),
        joint2: joint(1, 0, 32, CounterEncoding::TwosComplement),
        motor: MotorConfig {
            torque_to_volts: 1.0,
            dac_range_v: 10.0,
            torque_limit_nm: c.sim.torque_limit_nm,
        },
    };
    let hil = hil_cfg("closed-loop");
    let board =
        QuanserBoard::open(&hil, &rig, Duration::from_micros(u64::from(c.rt.period_us))).unwrap();
    // No amplifier call here: the runtime activates the board after its first good read.
    let lp = ControlLoop::new(board, Hybrid::new(params.clone()));
    let mut rt = Runtime::new(lp, NoPlans, NoLog, period_ns(params.ts)).with_duration(Some(20.0));
    let mut qs: Vec<i8> = Vec::new();
    let r = rt.run(&mut sim_runner(VirtualClock::new(0), params.ts), |p, _| {
        if let Some(j) = p.out.jump
            && qs.last() != Some(&j.to.q.value())
        {
            qs.push(j.to.q.value());
        }
        ControlFlow::Continue(())
    });
    assert!(matches!(r.stop, Stop::Duration), "{:?}", r.stop);
    assert_eq!(qs, vec![0, -2, 2, -3], "modes through the HIL backend");
    let lp = &rt.ctrl;
    assert!(lp.law.mode().q.is_upright());
    // The stand-in card's own plant state is upright.
    let lib = unsafe { libloading::Library::new(&lib_path) }.unwrap();
    let state: libloading::Symbol<unsafe extern "C" fn(*const c_char, *mut f64)> =
        unsafe { lib.get(b"standin_hil_state") }.unwrap();
    let id = CString::new("closed-loop").unwrap();
    let mut x = [0.0f64; 4];
    unsafe { state(id.as_ptr(), x.as_mut_ptr()) };
    let x = pendubot_model::State::from(x);
    let v_u = params.kappa_u.v(&x);
    assert!(
        v_u < params.sets.c_u,
        "true V_u = {v_u} at the end, state {x:?}"
    );
}
