//! Min/max decimation of a trajectory for charts.
//!
//! The rows are split into `max_points / 2` buckets of consecutive samples (sizes differ by at most one). Every
//! bucket contributes two rows: for each column independently, the bucket's minimum and maximum, in the order
//! in which they occur. So a chart of the decimated signal has the same envelope as the full one, chattering
//! included. The time column is treated the same way: being increasing, it yields each bucket's first and last
//! time, so the first and last rows of the trajectory are always kept and `t` stays non-decreasing.

/// Decimates named columns to at most `max_points` rows. Returns the columns unchanged when they already fit.
pub fn min_max(columns: &[(String, Vec<f64>)], max_points: usize) -> Vec<(String, Vec<f64>)> {
    let n = columns.first().map_or(0, |(_, c)| c.len());
    if n <= max_points || max_points < 2 {
        return columns.to_vec();
    }
    let buckets = max_points / 2;
    columns
        .iter()
        .map(|(name, col)| {
            let mut out = Vec::with_capacity(2 * buckets);
            for k in 0..buckets {
                let (lo, hi) = (k * n / buckets, (k + 1) * n / buckets);
                let slice = &col[lo..hi];
                let (mut imin, mut imax) = (0, 0);
                for (i, v) in slice.iter().enumerate() {
                    // total_cmp orders NaN above +inf, so a NaN shows up as a maximum rather than vanishing.
                    if v.total_cmp(&slice[imin]).is_lt() {
                        imin = i;
                    }
                    if v.total_cmp(&slice[imax]).is_gt() {
                        imax = i;
                    }
                }
                let (first, second) = if imin <= imax { (imin, imax) } else { (imax, imin) };
                out.push(slice[first]);
                out.push(slice[second]);
            }
            (name.clone(), out)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cols(n: usize) -> Vec<(String, Vec<f64>)> {
        let t: Vec<f64> = (0..n).map(|i| i as f64).collect();
        // A chattering signal: +1/-1 alternating with a single spike.
        let mut s: Vec<f64> = (0..n).map(|i| if i % 2 == 0 { 1.0 } else { -1.0 }).collect();
        s[n / 3] = 50.0;
        (vec![("t".into(), t), ("s1".into(), s)]).into_iter().collect()
    }

    #[test]
    fn fits_means_unchanged() {
        let c = cols(10);
        assert_eq!(min_max(&c, 10), c);
        assert_eq!(min_max(&c, 1000), c);
    }

    #[test]
    fn keeps_envelope_ends_and_order() {
        let c = cols(20_001);
        let d = min_max(&c, 501);
        let t = &d[0].1;
        let s = &d[1].1;
        assert_eq!(t.len(), 500, "two rows per bucket, 250 buckets");
        assert_eq!(s.len(), 500);
        assert_eq!(t[0], 0.0, "first time kept");
        assert_eq!(*t.last().expect("rows"), 20_000.0, "last time kept");
        assert!(t.windows(2).all(|w| w[0] <= w[1]), "time non-decreasing");
        assert!(s.contains(&50.0), "the spike survives");
        let count = |x: f64| s.iter().filter(|v| **v == x).count();
        assert_eq!(count(-1.0), 250, "every bucket keeps its low");
        assert_eq!(count(1.0), 249, "the spike replaces one bucket's high");
        let max = s.iter().copied().fold(f64::MIN, f64::max);
        let min = s.iter().copied().fold(f64::MAX, f64::min);
        assert_eq!((min, max), (-1.0, 50.0));
    }

    #[test]
    fn min_before_max_follows_time() {
        // Falling then rising inside one bucket: min at index 2, max at index 4.
        let c = vec![("x".to_string(), vec![3.0, 1.0, 0.0, 2.0, 9.0, 5.0])];
        let d = min_max(&c, 2);
        assert_eq!(d[0].1, vec![0.0, 9.0]);
        let c = vec![("x".to_string(), vec![3.0, 9.0, 0.0, 2.0, 1.0, 5.0])];
        assert_eq!(min_max(&c, 2)[0].1, vec![9.0, 0.0]);
    }
}
