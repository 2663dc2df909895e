//! The compact per-run summary that a study's percentile bands are built from: B ≤ [`BUCKETS`] time buckets of
//! consecutive samples of the full-resolution run; per bucket its mean time, and per joint the **mean over the
//! bucket** of |q̄ⱼ| and of τⱼ. Stored per child as a small binary column (little-endian f32: the bands are for
//! plotting, and f32's 7 digits are far below what a plot shows): for 2 joints and 400 buckets 8 008 bytes.
//!
//! Layout: `b"FB1\0"`, u16 joints, u16 buckets, then f32 `t[B]`, then `abs_q_err[j][B]` for each joint, then
//! `tau[j][B]` for each joint.

/// Most buckets per run.
pub const BUCKETS: usize = 400;

const MAGIC: &[u8; 4] = b"FB1\0";

/// One run's bucket summary.
#[derive(Debug, Clone, PartialEq)]
pub struct Buckets {
    /// Mean time of each bucket, s.
    pub t: Vec<f32>,
    /// Per joint, the mean of |q̄ⱼ| over each bucket, rad.
    pub abs_q_err: Vec<Vec<f32>>,
    /// Per joint, the mean of τⱼ over each bucket, N·m.
    pub tau: Vec<Vec<f32>>,
}

/// The signals a bucket summary keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, utoipa::ToSchema, Default)]
#[serde(rename_all = "snake_case")]
pub enum Signal {
    /// |q̄ⱼ|, rad.
    #[default]
    AbsQErr,
    /// τⱼ, N·m.
    Tau,
}

impl Buckets {
    /// From a run's named columns (`t`, `q_err1`, …, `tau1`, …), at most [`BUCKETS`] buckets.
    pub fn from_columns(columns: &[(String, Vec<f64>)]) -> Self {
        let col = |name: &str| columns.iter().find(|(n, _)| n == name).map(|(_, c)| c.as_slice());
        let t = col("t").unwrap_or_default();
        let n = t.len();
        let b = n.min(BUCKETS);
        let bounds: Vec<(usize, usize)> = (0..b).map(|k| (k * n / b, (k + 1) * n / b)).collect();
        let mean = |xs: &[f64], f: &dyn Fn(f64) -> f64| -> Vec<f32> {
            bounds
                .iter()
                .map(|&(lo, hi)| {
                    let s: f64 = xs[lo..hi].iter().map(|&x| f(x)).sum();
                    (s / (hi - lo) as f64) as f32
                })
                .collect()
        };
        let mut abs_q_err = Vec::new();
        let mut tau = Vec::new();
        for j in 1.. {
            let (Some(e), Some(u)) = (col(&format!("q_err{j}")), col(&format!("tau{j}"))) else { break };
            abs_q_err.push(mean(e, &f64::abs));
            tau.push(mean(u, &|x| x));
        }
        Self { t: mean(t, &|x| x), abs_q_err, tau }
    }

    pub fn signal(&self, s: Signal) -> &[Vec<f32>] {
        match s {
            Signal::AbsQErr => &self.abs_q_err,
            Signal::Tau => &self.tau,
        }
    }

    pub fn encode(&self) -> Vec<u8> {
        let b = self.t.len();
        let j = self.abs_q_err.len();
        let mut out = Vec::with_capacity(8 + 4 * b * (1 + 2 * j));
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&(j as u16).to_le_bytes());
        out.extend_from_slice(&(b as u16).to_le_bytes());
        for x in self.t.iter().chain(self.abs_q_err.iter().flatten()).chain(self.tau.iter().flatten()) {
            out.extend_from_slice(&x.to_le_bytes());
        }
        out
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, String> {
        if bytes.len() < 8 || &bytes[..4] != MAGIC {
            return Err("not a bucket summary".into());
        }
        let j = u16::from_le_bytes([bytes[4], bytes[5]]) as usize;
        let b = u16::from_le_bytes([bytes[6], bytes[7]]) as usize;
        if bytes.len() != 8 + 4 * b * (1 + 2 * j) {
            return Err(format!("bucket summary of {} bytes, expected {}", bytes.len(), 8 + 4 * b * (1 + 2 * j)));
        }
        let mut vals = bytes[8..].chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]));
        let mut take = |n: usize| -> Vec<f32> { vals.by_ref().take(n).collect() };
        let t = take(b);
        let abs_q_err = (0..j).map(|_| take(b)).collect();
        let tau = (0..j).map(|_| take(b)).collect();
        Ok(Self { t, abs_q_err, tau })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_are_means_of_consecutive_samples_and_round_trip() {
        // 1000 samples → 400 buckets of 2 or 3 samples; bucket k covers [k·1000/400, (k+1)·1000/400).
        let n = 1000;
        let t: Vec<f64> = (0..n).map(|i| i as f64 * 0.01).collect();
        let e: Vec<f64> = (0..n).map(|i| if i % 2 == 0 { -(i as f64) } else { i as f64 }).collect();
        let u: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
        let cols = vec![
            ("t".to_owned(), t.clone()),
            ("q_err1".to_owned(), e.clone()),
            ("q_err2".to_owned(), vec![0.5; n]),
            ("tau1".to_owned(), u.clone()),
            ("tau2".to_owned(), vec![-2.0; n]),
        ];
        let b = Buckets::from_columns(&cols);
        assert_eq!(b.t.len(), 400);
        assert_eq!(b.abs_q_err.len(), 2);
        for k in [0usize, 1, 7, 399] {
            let (lo, hi) = (k * n / 400, (k + 1) * n / 400);
            let m = |xs: &[f64]| xs.iter().sum::<f64>() / (hi - lo) as f64;
            let abs: Vec<f64> = e[lo..hi].iter().map(|x| x.abs()).collect();
            assert_eq!(b.abs_q_err[0][k], m(&abs) as f32, "bucket {k}");
            assert_eq!(b.tau[0][k], m(&u[lo..hi]) as f32);
            assert_eq!(b.t[k], m(&t[lo..hi]) as f32);
        }
        assert!(b.abs_q_err[1].iter().all(|&x| x == 0.5) && b.tau[1].iter().all(|&x| x == -2.0));
        let bytes = b.encode();
        assert_eq!(bytes.len(), 8 + 4 * 400 * 5);
        assert_eq!(Buckets::decode(&bytes).expect("decodes"), b);
        assert!(Buckets::decode(&bytes[..100]).is_err());
        // Fewer samples than buckets: one bucket per sample.
        let short = Buckets::from_columns(&[
            ("t".into(), vec![0.0, 1.0]),
            ("q_err1".into(), vec![-1.0, 2.0]),
            ("tau1".into(), vec![3.0, 4.0]),
        ]);
        assert_eq!((short.t.clone(), short.abs_q_err[0].clone()), (vec![0.0, 1.0], vec![1.0, 2.0]));
    }
}
