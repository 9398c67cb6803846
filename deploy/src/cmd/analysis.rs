//! `mrfa check | alloc | reaching-law | plant`: the model, the allocation, the reaching law and
//! the open-loop plant of an array, one at a time.

use super::{emit, fmt_row};
use crate::args::{AllocArgs, CheckArgs, PlantArgs, ReachingLawArgs};
use anyhow::{Context, Result, bail};
use array_coordinator::control::laws::{QKind, RKind, ReachingGains};
use mrfa::{analysis, files};
use mrfa_shared::{ModuleId, scenario::Environment};

/// `mrfa check`: the model of an array.
pub fn check(a: CheckArgs) -> Result<()> {
    let array = files::load_array(&a.array)?;
    let r = analysis::check(&array, a.origin, a.model.into())?;
    emit(a.json, &r, |r| {
        let mut s = format!("array {} ({} modules), origin #{}, model {:?}\n", r.array, r.modules.len(), r.origin, r.model);
        s += &format!(
            "mass {:.3} kg, rank(B_e1) = {}, cond = {:.2}, ACAI = {}\n",
            r.mass_kg,
            r.rank,
            r.cond,
            r.acai.map_or("n/a".into(), |a| format!("{a:.4}"))
        );
        s += "inertia about the reference point [kg m²]:\n";
        for row in &r.inertia_about_origin {
            s += &format!("  {}\n", fmt_row(row));
        }
        s +=
            &format!("modules:  {}\n", r.modules.iter().map(|m| format!("#{} {} {}", m.id, m.cell, m.hand)).collect::<Vec<_>>().join(", "));
        s += "B_e1:\n";
        for row in &r.b_e1 {
            s += &format!("  {}\n", fmt_row(row));
        }
        s += &format!("hover u:  {}\n", fmt_row(&r.hover_u));
        s
    })
}

/// `mrfa alloc`: one virtual input to the motors.
pub fn alloc(a: AllocArgs) -> Result<()> {
    let w = &a.wrench;
    if w.len() != 4 {
        bail!("--wrench takes 4 comma-separated values TZ,TX,TY,TZ; got {}", w.len());
    }
    let array = files::load_array(&a.array)?;
    let stuck = a
        .stuck
        .iter()
        .map(|s| {
            let (id, u) = s.split_once('=').with_context(|| format!("--stuck {s:?}: expected ID=U"))?;
            Ok((
                id.trim().parse::<ModuleId>().with_context(|| format!("--stuck {s:?}: bad module id"))?,
                u.trim().parse::<f64>().with_context(|| format!("--stuck {s:?}: bad value"))?,
            ))
        })
        .collect::<Result<Vec<_>>>()?;
    let r = analysis::alloc(&array, [w[0], w[1], w[2], w[3]], a.origin, &a.failed, &stuck, a.bounded)?;
    emit(a.json, &r, |r| {
        format!(
            "ids:        {}\nu:          {}\nunattained: {}\nmethod {:?}, (12) saturated: {}, ACAI {}\n",
            r.ids.iter().map(|i| format!("{i:>9}")).collect::<Vec<_>>().join(" "),
            fmt_row(&r.u),
            fmt_row(&r.unattained),
            r.method,
            r.saturated,
            r.acai.map_or("n/a".into(), |a| format!("{a:.4}"))
        )
    })
}

/// `mrfa reaching-law`: reach times from Fig. 5's initial states and the bound (22).
pub fn reaching_law(a: ReachingLawArgs) -> Result<()> {
    let ReachingLawArgs { k1, k2, k3, p, lambda, mu, dbar, delta, json } = a;
    for (name, v) in [("k1", k1), ("k2", k2), ("k3", k3), ("p", p), ("lambda", lambda), ("mu", mu), ("dbar", dbar)] {
        if !v.is_finite() || v < 0.0 {
            bail!("--{name} {v} must be finite and >= 0");
        }
    }
    if p <= 1.0 || !(0.0..1.0).contains(&lambda) || !(mu > 0.0 && mu <= 1.0) || k1 <= 0.0 {
        bail!("need --p > 1, --lambda in (0,1), --mu in (0,1], --k1 > 0 (got p {p}, lambda {lambda}, mu {mu}, k1 {k1})");
    }
    let g = ReachingGains { k1, k2, k3, p, lambda, mu, q_kind: QKind::Switching, r_kind: RKind::Exponential };
    let r = analysis::reaching_law(&g, dbar, delta)?;
    emit(json, &r, |r| {
        let mut s = format!("T_max (22) = {:.5} s (dbar {}, delta {})\n", r.tmax_s, r.dbar, r.delta);
        for run in &r.runs {
            s += &format!("  x0 = {:>5}: reaches 0 at {}\n", run.x0, run.t_reach_s.map_or("never".into(), |t| format!("{t:.4} s")));
        }
        s
    })
}

/// `mrfa plant`: the rigid plant open loop under a command CSV.
pub fn plant(a: PlantArgs) -> Result<()> {
    let array = files::load_array(&a.array)?;
    let file = a.commands.display().to_string();
    let text = std::fs::read_to_string(&a.commands).with_context(|| format!("failed to read {file}"))?;
    let rows = analysis::parse_commands(&text, &file, array.modules.len())?;
    if !(a.motor_tau.is_finite() && a.motor_tau >= 0.0) {
        bail!("--motor-tau {} must be finite and >= 0", a.motor_tau);
    }
    let env = Environment { motor_tau_s: a.motor_tau, ..Environment::default() };
    let r = analysis::plant(&array, &rows, a.duration, a.height, env)?;
    emit(a.json, &r, |r| {
        let last = r.samples.last().expect("at least one sample");
        let (p, q, w) = (last.com_pos_m, last.quat_wxyz, last.rate_rad_s);
        format!(
            "CoM in the array frame: ({:.4}, {:.4}) m\nafter {:.3} s: CoM at ({:.4}, {:.4}, {:.4}) m, q = [{:.5}, {:.5}, {:.5}, {:.5}], rates ({:.4}, {:.4}, {:.4}) rad/s\n",
            r.com_in_array_m[0], r.com_in_array_m[1], last.t, p[0], p[1], p[2], q[0], q[1], q[2], q[3], w[0], w[1], w[2]
        )
    })
}
