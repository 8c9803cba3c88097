//! Validation of the schedule files (`config/schedules/*.toml`): the step against T_s, the
//! members' shapes, and the torque they need against the configured limit.

use super::*;

/// One member of a schedule file as read: its key prefix, `u`, `x`, `k`.
type RawMemberRef<'a> = (
    Vec<String>,
    &'a Vec<f64>,
    Option<&'a Vec<[f64; 4]>>,
    Option<&'a Vec<[f64; 4]>>,
);

/// The torque limit a schedule is checked against: the configured one, the key that sets it
/// and the main file that holds that key.
pub(crate) struct TorqueLimit {
    pub(crate) nm: f64,
    pub(crate) key: &'static str,
    pub(crate) main: String,
}

/// What to run when the throws do not fit the torque limit.
fn redesign(limit: &TorqueLimit) -> String {
    format!(
        "the arm would be thrown and never caught: design the throws again for this limit with \
         `pendubot design throws --write --config {}`",
        limit.main
    )
}

/// Refuses a schedule that needs more torque than the configured limit: designed for a higher
/// one (`[design] torque_limit_nm`), or with a sample `u*` above it. The error names both
/// limits, the key of the configured one and the command that designs the throws again.
pub(crate) fn check_schedule_limit(
    src: &Source,
    s: &raw::RawSchedule,
    limit: &TorqueLimit,
) -> Result<(), ConfigError> {
    // The limit the throws were designed for (`[design] torque_limit_nm`, written by `pendubot
    // design throws`): a throw designed for more torque than the rig has is not caught.
    let designed = s
        .design
        .as_ref()
        .and_then(|d| d.get("torque_limit_nm"))
        .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)));
    if let Some(d) = designed
        && d > limit.nm * (1.0 + 1e-9)
    {
        return Err(src.error(
            &key(&["design", "torque_limit_nm"]),
            format!(
                "the throws were designed for a torque limit of {d} N·m, but {} = {} N·m in {}; {}",
                limit.key,
                limit.nm,
                limit.main,
                redesign(limit)
            ),
        ));
    }
    let members = s.u.iter().map(|u| (Vec::new(), u)).chain(
        s.member
            .iter()
            .flatten()
            .enumerate()
            .map(|(i, m)| (key(&["member", &i.to_string()]), &m.u)),
    );
    for (prefix, u) in members {
        if let Some((i, v)) = u
            .iter()
            .enumerate()
            .find(|(_, v)| v.abs() > limit.nm + 1e-9)
        {
            let mut at = prefix;
            at.extend(key(&["u", &i.to_string()]));
            return Err(src.error(
                &at,
                format!(
                    "{v} N·m exceeds the torque limit {} = {} N·m in {}; {}",
                    limit.key,
                    limit.nm,
                    limit.main,
                    redesign(limit)
                ),
            ));
        }
    }
    Ok(())
}

/// How far `[plant]` may move from the θ a schedule was designed on before the load warns.
pub const MODEL_DRIFT_WARN: f64 = 0.02;

/// The largest relative difference between the schedule's `[design] model_theta` (written by
/// `pendubot design throws`) and `plant`, with the index of that θ; None without a record.
pub(crate) fn model_drift(s: &raw::RawSchedule, plant: &Theta) -> Option<(f64, usize)> {
    let recorded = s.design.as_ref()?.get("model_theta")?.as_array()?;
    let now = plant.to_array();
    if recorded.len() != now.len() {
        return None;
    }
    recorded
        .iter()
        .zip(now)
        .enumerate()
        .filter_map(|(i, (r, p))| {
            let r = r.as_float().or_else(|| r.as_integer().map(|i| i as f64))?;
            (r != 0.0).then(|| ((p / r - 1.0).abs(), i))
        })
        .max_by(|a, b| a.0.total_cmp(&b.0))
}

/// The load's warning when `[plant]` has moved more than [`MODEL_DRIFT_WARN`] from the θ the
/// schedules in `files` (name, drift, θ index) were designed on.
pub(crate) fn model_drift_warning(main: &str, drifted: &[(String, f64, usize)]) -> Option<String> {
    let (_, worst, i) = drifted.iter().max_by(|a, b| a.1.total_cmp(&b.1))?;
    let names: Vec<&str> = drifted.iter().map(|d| d.0.as_str()).collect();
    Some(format!(
        "[plant] in {main} differs by up to {:.1} % (theta{}) from the θ that {} were designed on \
         ([design] model_theta): the gains, sets and throws are for the old model; design them \
         again, in this order: `pendubot design lqr --write`, `design observer --write`, \
         `design basins --write`, `design throws --write`, each with `--config {main}`",
        100.0 * worst,
        i + 1,
        names.join(", "),
    ))
}

pub(crate) fn validate_schedule(
    src: &Source,
    s: &raw::RawSchedule,
    ts: f64,
    tracking: Tracking,
) -> Result<Vec<Schedule>, ConfigError> {
    if (s.period_s - ts).abs() > 1e-12 {
        return Err(src.error(
            &key(&["period_s"]),
            format!(
                "schedule step {} s is not the control period T_s = {ts} s (rt.period_us); record it again with `pendubot design throws --write`",
                s.period_s
            ),
        ));
    }
    // The members: `[[member]]` tables, or the single top-level recording of older files.
    let mut members: Vec<RawMemberRef<'_>> = Vec::new();
    match (&s.u, &s.member) {
        (Some(_), Some(_)) => {
            return Err(src.error(
                &key(&["member"]),
                "give either a top-level u (one recording) or [[member]] tables, not both".into(),
            ));
        }
        (Some(u), None) => members.push((Vec::new(), u, s.x.as_ref(), s.k.as_ref())),
        (None, Some(ms)) => {
            if s.x.is_some() || s.k.is_some() {
                return Err(src.error(
                    &key(&["x"]),
                    "top-level x and k belong to a top-level u; put them in the [[member]] tables"
                        .into(),
                ));
            }
            for (i, m) in ms.iter().enumerate() {
                members.push((
                    key(&["member", &i.to_string()]),
                    &m.u,
                    m.x.as_ref(),
                    m.k.as_ref(),
                ));
            }
        }
        (None, None) => {
            return Err(src.error(
                &key(&["u"]),
                "the schedule has no recording (u, or [[member]] tables)".into(),
            ));
        }
    }
    if members.is_empty() {
        return Err(src.error(&key(&["member"]), "the throw family is empty".into()));
    }
    let at = |prefix: &[String], rest: &[&str]| -> Vec<String> {
        prefix
            .iter()
            .cloned()
            .chain(rest.iter().map(|r| r.to_string()))
            .collect()
    };
    let mut out = Vec::with_capacity(members.len());
    for (prefix, u, x, k) in members {
        if u.is_empty() {
            return Err(src.error(&at(&prefix, &["u"]), "the schedule is empty".into()));
        }
        if u.len() as f64 * ts > MAX_SCHEDULE_S + 1e-9 {
            return Err(src.error(
                &at(&prefix, &["u"]),
                format!(
                    "{} samples is {:.1} s at T_s, longer than the {MAX_SCHEDULE_S} s allowed",
                    u.len(),
                    u.len() as f64 * ts
                ),
            ));
        }
        let (xs, ks) = match (x, k) {
            (None, None) => {
                if tracking == Tracking::Tvlqr {
                    return Err(src.error(
                        &at(&prefix, &["x"]),
                        "an open-loop recording (no x* and K) cannot be tracked with throw.tracking = \"tvlqr\": record it again with `pendubot design throws --write`, or set throw.tracking = \"open-loop\"".into(),
                    ));
                }
                (Vec::new(), Vec::new())
            }
            (Some(_), None) | (None, Some(_)) => {
                let missing = if x.is_none() { "x" } else { "k" };
                return Err(src.error(
                    &at(&prefix, &[missing]),
                    "x* and K come together: both or neither".into(),
                ));
            }
            (Some(x), Some(k)) => {
                for (name, v) in [("x", x), ("k", k)] {
                    if v.len() != u.len() {
                        return Err(src.error(
                            &at(&prefix, &[name]),
                            format!(
                                "{} rows, but u has {} samples: one row of 4 per period",
                                v.len(),
                                u.len()
                            ),
                        ));
                    }
                }
                (
                    x.iter()
                        .map(|r| State::new(r[0], r[1], r[2], r[3]))
                        .collect(),
                    k.iter()
                        .map(|r| RowVector4::new(r[0], r[1], r[2], r[3]))
                        .collect(),
                )
            }
        };
        out.push(Schedule {
            u: u.clone(),
            x: xs,
            k: ks,
            ts: s.period_s,
        });
    }
    Ok(out)
}
