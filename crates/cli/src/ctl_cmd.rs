//! `pendubot ctl`: the running daemon's commands over its control socket (`daemon.socket`,
//! issue 21). One JSON request line, one JSON reply line (the protocol is pendubotd's
//! `control` module's); `--json` prints the reply as it came.
//!
//! Exit codes: 0 applied (or the status); 1 refused by the daemon (the reason printed: not
//! allowed in its state); 2 a usage error (unknown command, unknown or read-only key,
//! out-of-range value: the daemon's validation, named); 3 no daemon to talk to (the socket is
//! missing, or permission denied: join the `pendubot` group).

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Result, anyhow};
use clap::{Args, Subcommand};
use serde_json::{Value, json};

use pendubot_control::operate::Command;

use crate::common::{Refused, UsageError};

/// How long `ctl` waits for the daemon's reply.
const REPLY_TIMEOUT: Duration = Duration::from_secs(10);

/// `pendubot ctl`.
#[derive(Args, Debug)]
pub struct CtlArgs {
    /// The daemon's control socket (`daemon.socket`).
    #[arg(long, value_name = "PATH", global = true, default_value = pendubot_config::DEFAULT_SOCKET)]
    pub socket: PathBuf,
    /// Print the daemon's reply as JSON.
    #[arg(long, global = true)]
    pub json: bool,
    #[command(subcommand)]
    pub command: CtlCommand,
}

/// The commands.
#[derive(Subcommand, Debug, Clone, PartialEq, Eq)]
pub enum CtlCommand {
    /// The state, the mode q/p, the uptime, overruns, drops, latency p99, planner, log file.
    Status,
    /// Amplifier on, κ_r holding at rest.
    Arm,
    /// Zero torque and the amplifier off, within one period.
    Disarm,
    /// Arm and swing up.
    SwingUp,
    /// κ_r at rest (arms if disarmed).
    Hold,
    /// The identification excitation from rest, under the safety monitor.
    Excite,
    /// The safe stop; the daemon then exits.
    Stop,
    /// Clear a fault (the arm must be at rest).
    Reset,
    /// A configuration key's value (the live ones as in force).
    Get {
        /// The dotted key, e.g. planner.enabled.
        key: String,
    },
    /// Change a live key while the daemon runs.
    Set {
        /// KEY=VALUE, VALUE a TOML value, e.g. planner.enabled=false.
        #[arg(value_name = "KEY=VALUE")]
        arg: String,
    },
}

impl CtlCommand {
    /// The request line's object.
    fn request(&self) -> Value {
        match self {
            CtlCommand::Get { key } => json!({"command": "get", "key": key}),
            CtlCommand::Set { arg } => json!({"command": "set", "arg": arg}),
            c => json!({"command": c.name()}),
        }
    }

    /// The loop's command this one sends (`None` for `status`, `get` and `set`, which the daemon
    /// answers outside the loop or parses itself). The names on the wire are the loop's own
    /// ([`Command::NAMED`]), so the two lists cannot spell a command differently.
    fn loop_command(&self) -> Option<Command> {
        Some(match self {
            CtlCommand::Arm => Command::Arm,
            CtlCommand::Disarm => Command::Disarm,
            CtlCommand::SwingUp => Command::SwingUp,
            CtlCommand::Hold => Command::Hold,
            CtlCommand::Excite => Command::Excite,
            CtlCommand::Stop => Command::Stop,
            CtlCommand::Reset => Command::Reset,
            CtlCommand::Status | CtlCommand::Get { .. } | CtlCommand::Set { .. } => return None,
        })
    }

    fn name(&self) -> &'static str {
        match self {
            CtlCommand::Status => "status",
            CtlCommand::Get { .. } => "get",
            CtlCommand::Set { .. } => "set",
            c => c.loop_command().map_or("status", Command::name),
        }
    }
}

/// Sends `request` to the daemon at `socket` and returns its reply.
pub fn call(socket: &std::path::Path, request: &Value) -> Result<Value> {
    let stream = UnixStream::connect(socket).map_err(|e| {
        let why = match e.kind() {
            std::io::ErrorKind::NotFound | std::io::ErrorKind::ConnectionRefused => {
                "no pendubotd is serving it (is the daemon running? --socket names another)"
                    .to_string()
            }
            std::io::ErrorKind::PermissionDenied => {
                "permission denied (the socket is mode 0660: join its group, `pendubot`)"
                    .to_string()
            }
            _ => e.to_string(),
        };
        anyhow!(Refused(format!(
            "cannot reach the daemon at {}: {why}",
            socket.display()
        )))
    })?;
    stream.set_read_timeout(Some(REPLY_TIMEOUT))?;
    let mut w = stream.try_clone()?;
    writeln!(w, "{request}")
        .map_err(|e| anyhow!("cannot send to the daemon at {}: {e}", socket.display()))?;
    let mut line = String::new();
    BufReader::new(stream)
        .read_line(&mut line)
        .map_err(|e| anyhow!("no reply from the daemon at {}: {e}", socket.display()))?;
    if line.trim().is_empty() {
        return Err(anyhow!(
            "the daemon at {} closed the connection without a reply",
            socket.display()
        ));
    }
    serde_json::from_str(line.trim())
        .map_err(|e| anyhow!("the daemon's reply is not JSON ({e}): {}", line.trim()))
}

/// Runs `pendubot ctl`.
pub fn run(args: &CtlArgs) -> Result<()> {
    let reply = call(&args.socket, &args.command.request())?;
    if args.json {
        outln!("{reply}");
    }
    let text = |k: &str| reply.get(k).and_then(Value::as_str).unwrap_or("");
    if reply.get("ok") != Some(&Value::Bool(true)) {
        let e = text("error").to_string();
        return Err(match text("kind") {
            "usage" => anyhow!(UsageError(e)),
            _ => anyhow!(e),
        });
    }
    if args.json {
        return Ok(());
    }
    match &args.command {
        CtlCommand::Status => print_status(&reply)?,
        CtlCommand::Get { key } => {
            let live = reply.get("live") == Some(&Value::Bool(true));
            outln!(
                "{key} = {}{}",
                text("value"),
                if live {
                    " (live)"
                } else {
                    " (read-only while running)"
                }
            );
        }
        _ => {
            let note = text("message");
            if note.is_empty() {
                outln!("{}", text("state"));
            } else {
                outln!("{}: {note}", text("state"));
            }
        }
    }
    Ok(())
}

fn print_status(r: &Value) -> Result<()> {
    let s = |k: &str| r.get(k).and_then(Value::as_str).unwrap_or("?").to_string();
    let n = |k: &str| r.get(k).and_then(Value::as_f64).unwrap_or(f64::NAN);
    let goal = r
        .get("goal")
        .and_then(Value::as_str)
        .map_or(String::new(), |g| format!(" ({g})"));
    outln!("state: {}{goal}", s("state"));
    let m = &r["mode"];
    outln!(
        "mode: q = {}, p = {} ({})",
        m["q"],
        m["p"],
        m["name"].as_str().unwrap_or("?")
    );
    outln!("uptime: {:.1} s ({} periods)", n("uptime_s"), r["periods"]);
    outln!(
        "overruns: {}, skipped: {}, log drops: {}",
        r["overruns"],
        r["skipped"],
        r["drops"]
    );
    outln!("latency p99: {:.1} µs", n("latency_p99_us"));
    outln!("planner: {}", s("planner"));
    outln!("log file: {}", s("log_file"));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        ctl: CtlArgs,
    }

    fn parse(words: &[&str]) -> CtlCommand {
        let argv = std::iter::once("ctl").chain(words.iter().copied());
        Cli::try_parse_from(argv).expect("parses").ctl.command
    }

    #[test]
    fn every_loop_command_is_a_ctl_subcommand_of_the_same_name() {
        for (name, c) in Command::NAMED {
            let ctl = parse(&[name]);
            assert_eq!(ctl.loop_command(), Some(c), "`ctl {name}`");
            assert_eq!(ctl.request(), json!({"command": name}));
        }
    }

    #[test]
    fn status_get_and_set_are_answered_outside_the_loop() {
        assert_eq!(parse(&["status"]).request(), json!({"command": "status"}));
        let get = parse(&["get", "planner.enabled"]);
        assert_eq!(get.loop_command(), None);
        assert_eq!(
            get.request(),
            json!({"command": "get", "key": "planner.enabled"})
        );
        assert_eq!(
            parse(&["set", "planner.enabled=false"]).request(),
            json!({"command": "set", "arg": "planner.enabled=false"})
        );
    }
}
