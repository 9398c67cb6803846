//! Gain-set files (`deploy/params/*.toml`): Table III, Table V and the `FLY` set of MATH.md §15.
//!
//! ```toml
//! name = "fly"
//! law = "chattering"          # (41); "plain" is (31)
//! q = "switching"             # or "power"
//! r = "exponential"           # or "one"
//! [all]                       # every channel; missing keys keep Table III
//! k3 = 1.0
//! [yaw]                       # per-channel overrides: z, roll, pitch, yaw
//! k1 = 0.3
//! ```

use super::laws::{ChannelGains, ChatteringGains, LawKind, QKind, RKind, ReachingGains, Ref29Gains, SurfaceGains};
use serde::Deserialize;
use std::path::Path;

/// The channel names, in control order [z, φ, θ, ψ].
pub const CHANNELS: [&str; 4] = ["z", "roll", "pitch", "yaw"];

/// Gains of all four channels.
#[derive(Debug, Clone, PartialEq)]
pub struct GainSet {
    /// Name.
    pub name: String,
    /// Reaching part of the FTSMC.
    pub law: LawKind,
    /// Per channel [z, φ, θ, ψ].
    pub channels: [ChannelGains; 4],
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawChannel {
    c1: Option<f64>,
    alpha: Option<f64>,
    c2: Option<f64>,
    beta: Option<f64>,
    eps: Option<f64>,
    k1: Option<f64>,
    k2: Option<f64>,
    k3: Option<f64>,
    p: Option<f64>,
    lambda: Option<f64>,
    mu: Option<f64>,
    eps1: Option<f64>,
    l: Option<f64>,
    o: Option<f64>,
    n_coef: Option<f64>,
    n_exp: Option<f64>,
    ref29_k1: Option<f64>,
    ref29_k3: Option<f64>,
    ref29_p: Option<f64>,
    ref29_lambda: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawGains {
    name: String,
    #[serde(default)]
    law: LawKind,
    #[serde(default)]
    q: QKind,
    #[serde(default)]
    r: RKind,
    #[serde(default)]
    all: RawChannel,
    #[serde(default)]
    z: RawChannel,
    #[serde(default)]
    roll: RawChannel,
    #[serde(default)]
    pitch: RawChannel,
    #[serde(default)]
    yaw: RawChannel,
}

/// A problem with a gains file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: {problem}")]
pub struct GainsError {
    /// File.
    pub file: String,
    /// What is wrong.
    pub problem: String,
}

/// Table III of MATH.md §10 for one channel.
pub fn table_iii_channel() -> ChannelGains {
    ChannelGains {
        surface: SurfaceGains { c1: 2.0, alpha: 1.5, c2: 2.0, beta: 0.6, eps: 0.01 },
        reaching: ReachingGains {
            k1: 2.0,
            k2: 6.0,
            k3: 2.0,
            p: 1.2,
            lambda: 0.2,
            mu: 0.5,
            q_kind: QKind::Switching,
            r_kind: RKind::Exponential,
        },
        chattering: ChatteringGains { eps1: 0.005, l: 1.5, o: 0.8, n_coef: 1.0, n_exp: 1.0 },
        ref29: Ref29Gains { k1: 2.0, k3: 2.0, p: 1.2, lambda: 0.2 },
    }
}

impl GainSet {
    /// Loads a gains file.
    pub fn from_file(path: &Path) -> Result<Self, GainsError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| GainsError { file: file.clone(), problem: format!("cannot read: {e}") })?;
        Self::from_str(&text, &file)
    }

    /// Parses and validates a gains file.
    #[allow(clippy::should_implement_trait)]
    pub fn from_str(text: &str, file: &str) -> Result<Self, GainsError> {
        let err = |problem: String| GainsError { file: file.to_string(), problem };
        let raw: RawGains = toml::from_str(text).map_err(|e| err(e.to_string().trim_end().to_string()))?;
        let mut channels = [table_iii_channel(); 4];
        for (i, over) in [&raw.z, &raw.roll, &raw.pitch, &raw.yaw].into_iter().enumerate() {
            let ch = &mut channels[i];
            for layer in [&raw.all, over] {
                apply(ch, layer);
            }
            ch.reaching.q_kind = raw.q;
            ch.reaching.r_kind = raw.r;
            validate(ch).map_err(|(field, v, why)| err(format!("channel `{}`: field `{field}` = {v}: {why}", CHANNELS[i])))?;
        }
        Ok(Self { name: raw.name, law: raw.law, channels })
    }
}

fn apply(ch: &mut ChannelGains, l: &RawChannel) {
    let set = |dst: &mut f64, v: Option<f64>| {
        if let Some(v) = v {
            *dst = v;
        }
    };
    set(&mut ch.surface.c1, l.c1);
    set(&mut ch.surface.alpha, l.alpha);
    set(&mut ch.surface.c2, l.c2);
    set(&mut ch.surface.beta, l.beta);
    set(&mut ch.surface.eps, l.eps);
    set(&mut ch.reaching.k1, l.k1);
    set(&mut ch.reaching.k2, l.k2);
    set(&mut ch.reaching.k3, l.k3);
    set(&mut ch.reaching.p, l.p);
    set(&mut ch.reaching.lambda, l.lambda);
    set(&mut ch.reaching.mu, l.mu);
    set(&mut ch.chattering.eps1, l.eps1);
    set(&mut ch.chattering.l, l.l);
    set(&mut ch.chattering.o, l.o);
    set(&mut ch.chattering.n_coef, l.n_coef);
    set(&mut ch.chattering.n_exp, l.n_exp);
    set(&mut ch.ref29.k1, l.ref29_k1);
    set(&mut ch.ref29.k3, l.ref29_k3);
    set(&mut ch.ref29.p, l.ref29_p);
    set(&mut ch.ref29.lambda, l.ref29_lambda);
}

type Bad = (&'static str, f64, &'static str);

fn validate(ch: &ChannelGains) -> Result<(), Bad> {
    let pos = |f: &'static str, v: f64| {
        if v.is_finite() && v > 0.0 { Ok(()) } else { Err((f, v, "must be finite and > 0")) }
    };
    let s = &ch.surface;
    let r = &ch.reaching;
    let c = &ch.chattering;
    for (f, v) in
        [("c1", s.c1), ("c2", s.c2), ("eps", s.eps), ("k1", r.k1), ("k3", r.k3), ("eps1", c.eps1), ("n_coef", c.n_coef), ("n_exp", c.n_exp)]
    {
        pos(f, v)?;
    }
    for (f, v) in [("ref29_k1", ch.ref29.k1), ("ref29_k3", ch.ref29.k3)] {
        pos(f, v)?;
    }
    if !(r.k2.is_finite() && r.k2 >= 0.0) {
        return Err(("k2", r.k2, "must be finite and >= 0"));
    }
    if !(s.alpha > 1.0 && s.alpha.is_finite()) {
        return Err(("alpha", s.alpha, "must be > 1"));
    }
    if !(s.beta > 0.0 && s.beta < 1.0) {
        return Err(("beta", s.beta, "must be in (0, 1)"));
    }
    if !(r.p > 1.0 && r.p.is_finite()) {
        return Err(("p", r.p, "must be > 1 (Lemma 2 needs (p+1)/2 > 1)"));
    }
    if !(r.lambda > 0.0 && r.lambda < 1.0) {
        return Err(("lambda", r.lambda, "must be in (0, 1)"));
    }
    if !(r.mu > 0.0 && r.mu <= 1.0) {
        return Err(("mu", r.mu, "must be in (0, 1]"));
    }
    if !(c.l > 1.0 && c.l.is_finite()) {
        return Err(("l", c.l, "must be > 1"));
    }
    if !(c.o > 0.0 && c.o < 1.0) {
        return Err(("o", c.o, "must be in (0, 1)"));
    }
    if !(ch.ref29.p > 1.0 && ch.ref29.lambda > 0.0 && ch.ref29.lambda < 1.0) {
        return Err(("ref29_p", ch.ref29.p, "needs ref29_p > 1 and ref29_lambda in (0, 1)"));
    }
    Ok(())
}
