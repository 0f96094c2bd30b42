//! The priority criterion between the background and the overset (thesis §2.1.3).
//!
//! Sign convention: the criterion gives, at each overset auxiliary node, the overset's
//! **claim** `c`; the overset wins (the node is in region D) where `c > 0`.
//!
//! - Default: the thesis's Δd = d_ov − d_bg + offset, and `c = −Δd = d_bg − d_ov − offset`:
//!   the overset wins where it is closer to its own walls than the background is to its
//!   walls (Δd < 0). A positive offset shrinks D (moves the interface toward the overset's
//!   walls); a negative one enlarges it.
//! - A user expression of `d_bg` and `d_ov` (evalexpr syntax) IS the claim: D is where it is
//!   positive. The thesis's NACA0012 case `(d_bg - d_ov) - 2.5*d_bg*d_ov` is positive at the
//!   overset's wall and negative far from it. A NaN result counts as no claim (background).
//!
//! Components without walls have no distance to claim by (d = +∞), and the criterion is then
//! not evaluated (see [`Criterion::claim`]): a background without walls (a far-field disc
//! meshed across the bodies) cedes the whole overset domain; an overset without walls (a
//! refinement patch) wins inside its own domain except inside the background's bodies (its
//! claim is then `d_bg`). In every case region D is further limited to the overset's
//! domain minus a fringe (see `interface::hole_region`).

use evalexpr::{
    build_operator_tree, ContextWithMutableVariables, DefaultNumericTypes, HashMapContext, Node,
    Value,
};

use crate::{Error, Result};

/// The rule deciding which component wins at a node.
#[derive(Debug, Clone)]
pub enum Criterion {
    /// c = d_bg − d_ov − offset.
    Difference { offset: f64 },
    /// c = expression(d_bg, d_ov).
    Expression {
        text: String,
        node: Node<DefaultNumericTypes>,
    },
}

impl Default for Criterion {
    fn default() -> Self {
        Criterion::Difference { offset: 0.0 }
    }
}

impl Criterion {
    /// Parses a user expression of `d_bg` and `d_ov`. Errors name the expression and say what
    /// is wrong (syntax, an unknown variable, a non-numeric result).
    pub fn expression(text: &str) -> Result<Self> {
        let bad = |msg: String| Error::BadOption(format!("criterion expression '{text}': {msg}"));
        let node =
            build_operator_tree::<DefaultNumericTypes>(text).map_err(|e| bad(e.to_string()))?;
        for id in node.iter_variable_identifiers() {
            if id != "d_bg" && id != "d_ov" {
                return Err(bad(format!(
                    "unknown variable '{id}' (the variables are d_bg and d_ov)"
                )));
            }
        }
        let c = Criterion::Expression {
            text: text.to_string(),
            node,
        };
        // Evaluate once so type errors (a boolean result, a string) surface now.
        c.eval(0.5, 0.25).map_err(bad)?;
        Ok(c)
    }

    /// The raw criterion value at finite distances.
    pub fn eval(&self, d_bg: f64, d_ov: f64) -> std::result::Result<f64, String> {
        match self {
            Criterion::Difference { offset } => Ok(d_bg - d_ov - offset),
            Criterion::Expression { node, .. } => {
                let mut ctx = HashMapContext::<DefaultNumericTypes>::new();
                ctx.set_value("d_bg".into(), Value::Float(d_bg))
                    .map_err(|e| e.to_string())?;
                ctx.set_value("d_ov".into(), Value::Float(d_ov))
                    .map_err(|e| e.to_string())?;
                let v = node.eval_with_context(&ctx).map_err(|e| e.to_string())?;
                v.as_number().map_err(|e| e.to_string())
            }
        }
    }

    /// The overset's claim at a node, from the background's transferred distance `d_bg`
    /// (None outside the background's domain, where only the overset exists) and the
    /// overset's own `d_ov`; `+∞` for a component without walls. Blanked nodes (inside the
    /// background's body) are handled by the caller.
    pub fn claim(&self, d_bg: Option<f64>, d_ov: f64) -> f64 {
        let Some(d_bg) = d_bg else {
            return f64::INFINITY;
        };
        if d_bg == f64::INFINITY {
            return f64::INFINITY;
        }
        if d_ov == f64::INFINITY {
            return d_bg;
        }
        match self.eval(d_bg, d_ov) {
            Ok(v) if !v.is_nan() => v,
            _ => f64::NEG_INFINITY,
        }
    }
}
