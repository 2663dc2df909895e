//! Compact binary form of a trajectory: named f64 columns → one compressed blob.
//!
//! Encoding `f64le-shuffle-zstd`: the columns are laid end to end; inside a column the little-endian bytes of
//! the values are transposed into 8 byte planes (all byte 0s, then all byte 1s, …). Neighbouring samples of a
//! smooth signal share sign, exponent and leading mantissa bytes, so the high planes are long near-constant
//! runs that zstd compresses well. The blob is the zstd frame of that buffer. Column names and the row count are
//! stored beside the blob.
//!
//! Encoding `f64le-shuffle-zstd-chunks` (what the service writes): the same transform applied to every block of
//! [`CHUNK_ROWS`] consecutive rows of one column, each block its own zstd frame, stored as its own row
//! (`trajectory_chunks`). A reader then holds one block per column at a time, so streaming a million-row
//! trajectory takes a few MB whatever its length; the one-blob form is still read (results stored before).

/// The encoding name stored with each blob.
pub const ENCODING: &str = "f64le-shuffle-zstd";

/// zstd level: 1 is several hundred MB/s on one core, and the shuffle does most of the work.
const ZSTD_LEVEL: i32 = 1;

/// The encoding name of trajectories stored in blocks of rows.
pub const ENCODING_CHUNKS: &str = "f64le-shuffle-zstd-chunks";

/// Rows per block of the chunked encoding: 512 KiB of raw values per column block.
pub const CHUNK_ROWS: usize = 65_536;

/// An encoded trajectory, ready to store.
#[derive(Debug, Clone)]
pub struct EncodedTrajectory {
    pub encoding: String,
    pub row_count: usize,
    pub column_names: Vec<String>,
    pub raw_bytes: usize,
    /// The one blob of `f64le-shuffle-zstd`; empty for the chunked encoding.
    pub data: Vec<u8>,
    /// Rows per block for the chunked encoding, `None` for one blob.
    pub chunk_rows: Option<usize>,
    /// The blocks of the chunked encoding, column by column: block `b` of column `k` is `chunks[k * n + b]` where
    /// `n` = [`chunk_count`] of the rows.
    pub chunks: Vec<Vec<u8>>,
}

/// How many blocks of `chunk_rows` rows hold `rows` rows.
pub fn chunk_count(rows: usize, chunk_rows: usize) -> usize {
    rows.div_ceil(chunk_rows.max(1))
}

/// The byte-plane transform of some values (all byte 0s, then all byte 1s, …).
fn shuffle(values: &[f64]) -> Vec<u8> {
    let rows = values.len();
    let mut raw = vec![0u8; rows * 8];
    for (r, v) in values.iter().enumerate() {
        for (b, byte) in v.to_le_bytes().into_iter().enumerate() {
            raw[b * rows + r] = byte;
        }
    }
    raw
}

/// The inverse of [`shuffle`].
fn unshuffle(raw: &[u8], rows: usize) -> Vec<f64> {
    (0..rows)
        .map(|r| {
            let mut bytes = [0u8; 8];
            for (b, byte) in bytes.iter_mut().enumerate() {
                *byte = raw[b * rows + r];
            }
            f64::from_le_bytes(bytes)
        })
        .collect()
}

/// Encodes columns of equal length in blocks of `chunk_rows` rows (`f64le-shuffle-zstd-chunks`).
pub fn encode_chunks(columns: &[(String, Vec<f64>)], chunk_rows: usize) -> std::io::Result<EncodedTrajectory> {
    let rows = columns.first().map_or(0, |(_, c)| c.len());
    let chunk_rows = chunk_rows.max(1);
    let mut chunks = Vec::with_capacity(columns.len() * chunk_count(rows, chunk_rows));
    for (_, col) in columns {
        for block in col[..rows.min(col.len())].chunks(chunk_rows) {
            chunks.push(zstd::bulk::compress(&shuffle(block), ZSTD_LEVEL)?);
        }
    }
    Ok(EncodedTrajectory {
        encoding: ENCODING_CHUNKS.to_owned(),
        row_count: rows,
        column_names: columns.iter().map(|(n, _)| n.clone()).collect(),
        raw_bytes: columns.len() * rows * 8,
        data: vec![],
        chunk_rows: Some(chunk_rows),
        chunks,
    })
}

/// Decodes one block of `rows` values written by [`encode_chunks`].
pub fn decode_chunk(data: &[u8], rows: usize) -> Result<Vec<f64>, CodecError> {
    let raw = zstd::bulk::decompress(data, rows * 8).map_err(|e| CodecError::Corrupt(e.to_string()))?;
    if raw.len() != rows * 8 {
        return Err(CodecError::Corrupt(format!("a block of {} bytes, expected {}", raw.len(), rows * 8)));
    }
    Ok(unshuffle(&raw, rows))
}

/// Why a stored blob could not be decoded.
#[derive(Debug, thiserror::Error)]
pub enum CodecError {
    #[error("unknown trajectory encoding {0:?}")]
    UnknownEncoding(String),
    #[error("trajectory blob is corrupt: {0}")]
    Corrupt(String),
}

/// Encodes columns of equal length.
pub fn encode(columns: &[(String, Vec<f64>)]) -> std::io::Result<EncodedTrajectory> {
    let rows = columns.first().map_or(0, |(_, c)| c.len());
    let mut raw = vec![0u8; columns.len() * rows * 8];
    for (k, (_, col)) in columns.iter().enumerate() {
        let base = k * rows * 8;
        for (r, v) in col.iter().take(rows).enumerate() {
            for (b, byte) in v.to_le_bytes().into_iter().enumerate() {
                raw[base + b * rows + r] = byte;
            }
        }
    }
    let data = zstd::bulk::compress(&raw, ZSTD_LEVEL)?;
    Ok(EncodedTrajectory {
        encoding: ENCODING.to_owned(),
        row_count: rows,
        column_names: columns.iter().map(|(n, _)| n.clone()).collect(),
        raw_bytes: raw.len(),
        data,
        chunk_rows: None,
        chunks: vec![],
    })
}

/// Decodes a blob written by [`encode`].
pub fn decode(
    encoding: &str,
    row_count: usize,
    column_names: Vec<String>,
    data: &[u8],
) -> Result<Vec<(String, Vec<f64>)>, CodecError> {
    if encoding != ENCODING {
        return Err(CodecError::UnknownEncoding(encoding.to_owned()));
    }
    let expected = column_names.len() * row_count * 8;
    let raw = zstd::bulk::decompress(data, expected).map_err(|e| CodecError::Corrupt(e.to_string()))?;
    if raw.len() != expected {
        return Err(CodecError::Corrupt(format!("{} bytes, expected {expected}", raw.len())));
    }
    let rows = row_count;
    Ok(column_names
        .into_iter()
        .enumerate()
        .map(|(k, name)| {
            let base = k * rows * 8;
            let col = (0..rows)
                .map(|r| {
                    let mut bytes = [0u8; 8];
                    for (b, byte) in bytes.iter_mut().enumerate() {
                        *byte = raw[base + b * rows + r];
                    }
                    f64::from_le_bytes(bytes)
                })
                .collect();
            (name, col)
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(rows: usize) -> Vec<(String, Vec<f64>)> {
        let t: Vec<f64> = (0..rows).map(|i| i as f64 * 1e-3).collect();
        let q: Vec<f64> = t.iter().map(|t| 0.3 * t.sin() + 0.2).collect();
        let odd: Vec<f64> =
            vec![f64::MIN_POSITIVE, -0.0, f64::MAX, 1e-300, -7.5].into_iter().cycle().take(rows).collect();
        vec![("t".into(), t), ("q1".into(), q), ("weird".into(), odd)]
    }

    #[test]
    fn round_trip_is_bit_exact() {
        let cols = sample(1001);
        let enc = encode(&cols).expect("encodes");
        assert_eq!(enc.row_count, 1001);
        assert_eq!(enc.raw_bytes, 3 * 1001 * 8);
        let back = decode(&enc.encoding, enc.row_count, enc.column_names.clone(), &enc.data).expect("decodes");
        assert_eq!(back.len(), cols.len());
        for ((n1, c1), (n2, c2)) in cols.iter().zip(&back) {
            assert_eq!(n1, n2);
            let b1: Vec<u64> = c1.iter().map(|v| v.to_bits()).collect();
            let b2: Vec<u64> = c2.iter().map(|v| v.to_bits()).collect();
            assert_eq!(b1, b2);
        }
    }

    #[test]
    fn chunked_round_trip_is_bit_exact() {
        let cols = sample(2 * 7 + 3);
        let enc = encode_chunks(&cols, 7).expect("encodes");
        assert_eq!((enc.chunk_rows, enc.chunks.len()), (Some(7), 3 * 3));
        for (k, (_, col)) in cols.iter().enumerate() {
            let mut back = vec![];
            for b in 0..3 {
                let rows = (col.len() - b * 7).min(7);
                back.extend(decode_chunk(&enc.chunks[k * 3 + b], rows).expect("decodes"));
            }
            let b1: Vec<u64> = col.iter().map(|v| v.to_bits()).collect();
            let b2: Vec<u64> = back.iter().map(|v| v.to_bits()).collect();
            assert_eq!(b1, b2);
        }
        assert!(decode_chunk(&enc.chunks[0], 6).is_err(), "a wrong row count is caught");
    }

    #[test]
    fn smooth_columns_compress() {
        let cols: Vec<_> = sample(20_001).into_iter().take(2).collect();
        let enc = encode(&cols).expect("encodes");
        assert!(enc.data.len() * 2 < enc.raw_bytes, "{} of {}", enc.data.len(), enc.raw_bytes);
    }

    #[test]
    fn empty_and_wrong_inputs() {
        let enc = encode(&[]).expect("encodes");
        assert!(decode(&enc.encoding, 0, vec![], &enc.data).expect("decodes").is_empty());
        assert!(matches!(decode("json", 0, vec![], &enc.data), Err(CodecError::UnknownEncoding(_))));
        let enc = encode(&sample(10)).expect("encodes");
        assert!(decode(&enc.encoding, 11, enc.column_names.clone(), &enc.data).is_err());
    }
}
