//! The interleaved A/B rounds of `benches/kf_hand.rs` and `benches/nonlinear.rs`: every
//! round times one pass of each side, in an order rotated by the round, so that a change
//! of the machine's load hits all sides alike; a ratio is the median of the per-round
//! ratios of two sides (taken in the same round).

/// The median of `v` (sorted in place; the mean of the two middle values for an even
/// length). `NaN` for an empty slice.
pub fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// `rounds` rounds over `sides` sides: `time(i)` runs one pass of side `i` and returns
/// its time per step (any unit); round `r` runs the sides in the order `r, r + 1, ...`
/// (mod `sides`). The times, `[side][round]`.
pub fn rounds(sides: usize, rounds: usize, mut time: impl FnMut(usize) -> f64) -> Vec<Vec<f64>> {
    let mut out = vec![Vec::with_capacity(rounds); sides];
    for r in 0..rounds {
        for k in 0..sides {
            let i = (k + r) % sides;
            out[i].push(time(i));
        }
    }
    out
}

/// Prints, for each pair `(a, b)` of side names both present in `names`, the median of
/// the per-round ratios `a / b` of `times` ([`rounds`]' output) and their range.
pub fn print_ratios(names: &[&str], times: &[Vec<f64>], pairs: &[(&str, &str)]) {
    let idx = |name: &str| names.iter().position(|n| *n == name);
    for &(a, b) in pairs {
        let (Some(ia), Some(ib)) = (idx(a), idx(b)) else {
            continue;
        };
        let mut ratios: Vec<f64> = times[ia]
            .iter()
            .zip(&times[ib])
            .map(|(x, y)| x / y)
            .collect();
        let med = median(&mut ratios);
        println!(
            "  {a} / {b}: median ratio {med:.3} (per-round range {:.3} - {:.3})",
            ratios[0],
            ratios[ratios.len() - 1]
        );
    }
}

#[cfg(test)]
mod tests {
    use super::{median, rounds};

    #[test]
    fn median_of_odd_and_even_lengths() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(median(&mut []).is_nan());
    }

    #[test]
    fn rounds_rotate_the_order() {
        let mut order = Vec::new();
        let t = rounds(3, 2, |i| {
            order.push(i);
            i as f64
        });
        assert_eq!(order, [0, 1, 2, 1, 2, 0]);
        assert_eq!(t, vec![vec![0.0, 0.0], vec![1.0, 1.0], vec![2.0, 2.0]]);
    }
}
