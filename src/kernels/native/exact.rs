//! Exact arithmetic on floating-point expansions (Shewchuk 1997), for the rare circumcentres
//! of slivers whose determinant is below its rounding error, and the exact orientation test.

use glam::DVec2;

/// Exact sign-carrying orientation of `c` relative to the line `a → b` (positive: left).
pub(super) fn orient(a: DVec2, b: DVec2, c: DVec2) -> f64 {
    let p = |v: DVec2| robust::Coord { x: v.x, y: v.y };
    robust::orient2d(p(a), p(b), p(c))
}

fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bv = s - a;
    let av = s - bv;
    (s, (a - av) + (b - bv))
}

fn two_prod(a: f64, b: f64) -> (f64, f64) {
    let p = a * b;
    (p, a.mul_add(b, -p))
}

/// A non-overlapping expansion, components in increasing magnitude, zeros removed.
#[derive(Debug, Clone, Default)]
struct Expansion(Vec<f64>);

impl Expansion {
    fn diff(a: f64, b: f64) -> Self {
        let (s, e) = two_sum(a, -b);
        let mut x = Expansion::default();
        x.grow(e);
        x.grow(s);
        x
    }

    /// Grow-Expansion: adds `b` exactly.
    fn grow(&mut self, mut b: f64) {
        let mut out = Vec::with_capacity(self.0.len() + 1);
        for &c in &self.0 {
            let (s, e) = two_sum(b, c);
            if e != 0.0 {
                out.push(e);
            }
            b = s;
        }
        if b != 0.0 {
            out.push(b);
        }
        self.0 = out;
    }

    fn add(&self, o: &Expansion) -> Expansion {
        let mut r = self.clone();
        for &c in &o.0 {
            r.grow(c);
        }
        r
    }

    fn neg(&self) -> Expansion {
        Expansion(self.0.iter().map(|c| -c).collect())
    }

    fn mul(&self, o: &Expansion) -> Expansion {
        let mut r = Expansion::default();
        for &a in &self.0 {
            for &b in &o.0 {
                let (p, e) = two_prod(a, b);
                r.grow(e);
                r.grow(p);
            }
        }
        r
    }

    /// The value rounded (summing from the smallest component keeps it within an ulp or so).
    fn value(&self) -> f64 {
        self.0.iter().sum()
    }
}

/// Circumcentre of a triangle. Doubles when the determinant is well above its rounding error
/// (the usual case), exact expansions rounded once otherwise; `None` only for exactly
/// collinear points.
pub(super) fn circumcentre(a: DVec2, b: DVec2, c: DVec2) -> Option<DVec2> {
    let (bx, by, cx, cy) = (b.x - a.x, b.y - a.y, c.x - a.x, c.y - a.y);
    let den = 2.0 * (bx * cy - by * cx);
    let (b2, c2) = (bx * bx + by * by, cx * cx + cy * cy);
    let u = DVec2::new((cy * b2 - by * c2) / den, (bx * c2 - cx * b2) / den);
    let err = 8.0 * f64::EPSILON * ((bx * cy).abs() + (by * cx).abs());
    if u.is_finite() && (0.5 * den).abs() > err {
        return Some(a + u);
    }
    let (bx, by) = (Expansion::diff(b.x, a.x), Expansion::diff(b.y, a.y));
    let (cx, cy) = (Expansion::diff(c.x, a.x), Expansion::diff(c.y, a.y));
    let b2 = bx.mul(&bx).add(&by.mul(&by));
    let c2 = cx.mul(&cx).add(&cy.mul(&cy));
    let den = bx.mul(&cy).add(&by.mul(&cx).neg());
    let den = 2.0 * den.value();
    if den == 0.0 {
        return None;
    }
    let nx = cy.mul(&b2).add(&by.mul(&c2).neg()).value();
    let ny = bx.mul(&c2).add(&cx.mul(&b2).neg()).value();
    let u = DVec2::new(nx / den, ny / den);
    u.is_finite().then(|| a + u)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expansions_are_exact() {
        // (1 + 2^-60)² - 1 = 2^-59 + 2^-120: lost in doubles, kept by expansions.
        let x = Expansion::diff(1.0, -(2f64.powi(-60)));
        let sq = x.mul(&x).add(&Expansion(vec![-1.0]));
        assert_eq!(sq.0, vec![2f64.powi(-120), 2f64.powi(-59)]);
    }

    #[test]
    fn sliver_circumcentre_is_equidistant() {
        // Three points on y = x up to one ulp: doubles cannot, expansions can.
        let a = DVec2::new(0.1, 0.1);
        let b = DVec2::new(0.3, 0.3);
        let c = DVec2::new(0.7, f64::from_bits(0.7f64.to_bits() + 1));
        assert!(orient(a, b, c) != 0.0);
        let o = circumcentre(a, b, c).unwrap();
        let (da, db, dc) = (o.distance(a), o.distance(b), o.distance(c));
        assert!((da - db).abs() <= 1e-12 * da && (da - dc).abs() <= 1e-12 * da);
        assert!(circumcentre(a, b, DVec2::new(0.5, 0.5)).is_none());
    }
}
