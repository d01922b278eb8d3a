//! Order-independent floating point sums.
//!
//! [`ExactSum`] keeps the exact value of a sum of `f64`s as a list of non-overlapping partials
//! (Shewchuk, "Adaptive precision floating-point arithmetic and fast robust geometric
//! predicates", 1997; the algorithm behind Python's `math.fsum`) and rounds only once, correctly
//! (round half to even), when the value is read. The exact value does not depend on the order
//! in which terms are added or accumulators are merged, and neither does the correctly rounded
//! result: this is what makes every metric of this crate bit-identical for any thread count.

/// An exactly accumulated sum of `f64` terms; [`ExactSum::value`] is the correctly rounded sum.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ExactSum {
    /// Non-overlapping partials in increasing magnitude; their exact sum is the running sum.
    partials: Vec<f64>,
    /// Sum of the non-finite terms (and of overflowed partial sums), added the ordinary way.
    special: f64,
    /// Whether `special` received anything.
    has_special: bool,
}

impl ExactSum {
    /// An empty sum (value 0).
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds one term.
    pub fn add(&mut self, x: f64) {
        if !x.is_finite() {
            self.special += x;
            self.has_special = true;
            return;
        }
        let mut x = x;
        let mut kept = 0;
        for j in 0..self.partials.len() {
            let mut y = self.partials[j];
            if x.abs() < y.abs() {
                std::mem::swap(&mut x, &mut y);
            }
            let hi = x + y;
            if !hi.is_finite() {
                // Overflow of a partial sum: the exact value is out of f64 range.
                self.special += hi;
                self.has_special = true;
                return;
            }
            let lo = y - (hi - x);
            if lo != 0.0 {
                self.partials[kept] = lo;
                kept += 1;
            }
            x = hi;
        }
        self.partials.truncate(kept);
        self.partials.push(x);
    }

    /// Adds every term of `other` (the exact value of the merged sum is the sum of both).
    pub fn merge(&mut self, other: &ExactSum) {
        for &p in &other.partials {
            self.add(p);
        }
        if other.has_special {
            self.special += other.special;
            self.has_special = true;
        }
    }

    /// The sum, correctly rounded to the nearest `f64` (ties to even); non-finite terms make it
    /// non-finite the ordinary IEEE way.
    pub fn value(&self) -> f64 {
        if self.has_special {
            return self.special;
        }
        let p = &self.partials;
        let mut n = p.len();
        if n == 0 {
            return 0.0;
        }
        n -= 1;
        let mut hi = p[n];
        let mut lo = 0.0;
        while n > 0 {
            let x = hi;
            n -= 1;
            let y = p[n];
            hi = x + y;
            let yr = hi - x;
            lo = y - yr;
            if lo != 0.0 {
                break;
            }
        }
        // Round half to even across the remaining partials: if the next partial has the same sign
        // as `lo`, the true value lies beyond the halfway point and `hi` must be bumped.
        if n > 0 && ((lo < 0.0 && p[n - 1] < 0.0) || (lo > 0.0 && p[n - 1] > 0.0)) {
            let y = lo * 2.0;
            let x = hi + y;
            let yr = x - hi;
            if y == yr {
                hi = x;
            }
        }
        hi
    }
}

#[cfg(test)]
mod tests {
    use super::ExactSum;

    fn sum(xs: &[f64]) -> f64 {
        let mut s = ExactSum::new();
        xs.iter().for_each(|&x| s.add(x));
        s.value()
    }

    #[test]
    fn cancellation_is_exact() {
        assert_eq!(sum(&[1e100, 1.0, -1e100, 1e-100]), 1.0 + 1e-100);
        assert_eq!(sum(&[0.1; 10]), 1.0);
        assert_eq!(sum(&[]), 0.0);
    }

    #[test]
    fn halfway_cases_round_to_even() {
        // 1 + 2^-53 is exactly halfway between 1 and the next double: rounds to 1 (even);
        // with an extra tiny positive term it is beyond halfway and rounds up.
        let e = 2f64.powi(-53);
        assert_eq!(sum(&[1.0, e]), 1.0);
        assert_eq!(sum(&[1.0, e, 1e-300]), 1.0 + 2.0 * e);
    }

    #[test]
    fn order_and_merging_do_not_matter() {
        let xs: Vec<f64> = (0..1000)
            .map(|i| ((i * 7919) % 1009) as f64 * 1e-3 * if i % 3 == 0 { -1e8 } else { 1.0 })
            .collect();
        let forward = sum(&xs);
        let mut rev = xs.clone();
        rev.reverse();
        assert_eq!(forward.to_bits(), sum(&rev).to_bits());
        for chunk in [1, 7, 64, 333] {
            let mut total = ExactSum::new();
            for part in xs.chunks(chunk).rev() {
                let mut s = ExactSum::new();
                part.iter().for_each(|&x| s.add(x));
                total.merge(&s);
            }
            assert_eq!(forward.to_bits(), total.value().to_bits(), "chunk {chunk}");
        }
    }

    #[test]
    fn non_finite_terms_propagate() {
        assert_eq!(sum(&[1.0, f64::INFINITY]), f64::INFINITY);
        assert!(sum(&[f64::INFINITY, f64::NEG_INFINITY]).is_nan());
        assert_eq!(sum(&[f64::MAX, f64::MAX]), f64::INFINITY);
    }
}
