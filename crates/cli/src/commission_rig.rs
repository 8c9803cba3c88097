//! `pendubot commission` on a hardware board (issue 22): what it does before and while it moves
//! the arm.
//!
//! - **Before**: it says what it will do to the arm (the wiring pulse, the excitation's torque
//!   and length, the safety monitor) and waits for a typed `yes` on a terminal, unless `--yes`.
//!   Stdin that is not a terminal, or any other answer, is a refusal (exit 2) and nothing is
//!   written. A board whose lock another process holds (a `pendubotd` on the rig) is refused
//!   (exit 3), and a configuration without `[safety]` (exit 2), before anything is written.
//! - **Wiring**: the board lock ([`pendubot_boards::lock`], the daemon's) is held while the board
//!   is open; the check's pulse runs through the one control path and its runtime, which enable
//!   the amplifier only for the pulse.
//! - **Excitation**: the daemon's own `--mode excite` in this process
//!   ([`pendubotd::embedded::excite`]): its locks, its real-time loop, the board's life cycle
//!   (amplifier enabled after the first good read, zero torque and amplifier off on every way
//!   out), the safety monitor, its log. A fault (the safety monitor's trip) stops it at zero
//!   torque and the step fails saying why.
//!
//! On the simulated board none of this applies: nothing moves, it runs unattended.

use crate::commission_cmd::{Dir, State, Step};
use crate::common::{Refused, usage};
use anyhow::{Context, Result};
use pendubot::wiring::WiringOptions;
use pendubot_boards::lock::{InstanceLock, board_lock_name, lock_board_of};
use pendubot_config::{BoardKind, BoardSpec, Config};
use std::io::{BufRead, IsTerminal, Write};
use std::path::Path;

/// The board locks of `c`'s hardware board (none for the simulated board); a refusal (exit 3)
/// naming the holder's pid if another process holds them.
pub fn lock_board(c: &Config) -> Result<Vec<InstanceLock>> {
    lock_board_of(&c.board).map_err(|e| anyhow::Error::new(Refused(e)))
}

/// What the steps `pending` will do to the arm of `c`'s board, or None if none of them moves
/// it (the simulated board, or only the design steps left).
pub fn moving_plan(c: &Config, pending: &[Step]) -> Option<String> {
    let name = board_lock_name(&c.board)?;
    let limit = match &c.board {
        BoardSpec::QuanserHil { rig, .. } | BoardSpec::Comedi { rig, .. } => {
            rig.motor.torque_limit_nm
        }
        BoardSpec::Sim => return None,
    };
    let mut moves = Vec::new();
    if pending.contains(&Step::Wiring) {
        let pulse = WiringOptions::default().pulse_nm.min(0.2 * limit);
        moves.push(format!(
            "a {pulse:.2} N·m torque pulse of {:.0} ms on joint 1 (the wiring check; it stops at zero torque if a joint leaves ±{:.0}° of rest)",
            1e3 * WiringOptions::default().pulse_s,
            WiringOptions::default().trip_rad.to_degrees()
        ));
    }
    if pending.contains(&Step::Identify) {
        let e = &c.excite;
        moves.push(format!(
            "{:.0} s of excitation, u uniform in [{}, {}] N·m (saturated at {limit} N·m) held {} s, under the [safety] monitor",
            e.duration_s, e.u_min, e.u_max, e.hold_s
        ));
    }
    if moves.is_empty() {
        return None;
    }
    Some(format!(
        "`pendubot commission` will move the arm on the board {name} (board.kind = \"{}\"):\n  - {}\nThe arm must hang free at rest, nothing in its reach; keep the emergency stop at hand.",
        c.board.kind().name(),
        moves.join("\n  - ")
    ))
}

/// Before any step that moves the arm of a hardware board: refuses while another process
/// holds the board, says what will move and, unless `yes`, waits for a typed `yes`.
pub fn before_moving(c: &Config, pending: &[Step], yes: bool) -> Result<()> {
    if c.board.kind() == BoardKind::Sim {
        return Ok(());
    }
    let Some(plan) = moving_plan(c, pending) else {
        return Ok(());
    };
    if pending.contains(&Step::Identify) && c.safety.is_none() {
        return Err(usage(format!(
            "{}: no [safety] table: on a hardware board the excitation runs under the safety monitor; add [safety] with max_joint_speed_rad_s and speed_limit_rad_s (docs/configuration.md)",
            c.files.main.display()
        )));
    }
    // Only a probe: the lock is taken again by each step that opens the board.
    drop(lock_board(c)?);
    errln!("{plan}");
    if yes {
        errln!("--yes: going on without asking");
        return Ok(());
    }
    let stdin = std::io::stdin();
    if !stdin.is_terminal() {
        return Err(usage(
            "not confirmed: stdin is not a terminal, so nobody can type the confirmation; run it on a terminal, or give --yes",
        ));
    }
    {
        let mut err = std::io::stderr().lock();
        let _ = write!(err, "Type yes to go on: ");
        let _ = err.flush();
    }
    let mut answer = String::new();
    stdin
        .lock()
        .read_line(&mut answer)
        .context("reading the confirmation")?;
    if answer.trim() != "yes" {
        return Err(usage(format!(
            "not confirmed (answered {:?}): nothing moved",
            answer.trim()
        )));
    }
    Ok(())
}

/// The excitation on a hardware board: the daemon's `--mode excite` in this process, its log
/// moved to `log`.
pub fn excite(dir: &Dir, state: &State, seconds: f64, log: &Path) -> Result<()> {
    let log_dir = dir.data("excite-log");
    if log_dir.exists() {
        std::fs::remove_dir_all(&log_dir)
            .with_context(|| format!("removing {}", log_dir.display()))?;
    }
    let file = pendubotd::embedded::excite(&dir.main(), &state.set, seconds, &log_dir)
        .context("the excitation on the board (the daemon's --mode excite)")?;
    std::fs::rename(&file, log)
        .with_context(|| format!("moving {} to {}", file.display(), log.display()))?;
    std::fs::remove_dir_all(&log_dir).with_context(|| format!("removing {}", log_dir.display()))?;
    outln!(
        "excitation: {seconds:.1} s on the board in real time (the daemon's --mode excite), log {}",
        log.display()
    );
    Ok(())
}
