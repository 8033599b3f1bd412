//! Bitwise comparison of decoded Parquet tables, cache entries and whole caches, and a seeded RNG
//! (the resume, crash and fuzz tests).
use super::entries;
use granstudy::table::{Column, Table};
use std::path::{Path, PathBuf};

/// splitmix64: a tiny seeded generator (the kill moments must be reproducible).
pub struct Rng(pub u64);
impl Rng {
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: u64, hi: u64) -> u64 {
        lo + self.next() % (hi - lo).max(1)
    }
}

/// Two tables are equal value by value, every f64 by bit pattern (NaN included), with the same
/// column names, types, order and metadata.
pub fn assert_tables_bitwise(a: &Table, b: &Table, what: &str) {
    assert_eq!(a.names(), b.names(), "{what}: column names differ");
    assert_eq!(a.n_rows(), b.n_rows(), "{what}: row counts differ");
    assert_eq!(a.metadata, b.metadata, "{what}: metadata differs");
    for ((name, ca), (_, cb)) in a.columns().zip(b.columns()) {
        match (ca, cb) {
            (Column::F64(x), Column::F64(y)) => {
                if let Some(i) = (0..x.len()).find(|&i| x[i].to_bits() != y[i].to_bits()) {
                    panic!("{what}: column `{name}` row {i}: {:e} vs {:e}", x[i], y[i]);
                }
            }
            (Column::I64(x), Column::I64(y)) => assert_eq!(x, y, "{what}: column `{name}`"),
            (Column::Str(x), Column::Str(y)) => assert_eq!(x, y, "{what}: column `{name}`"),
            _ => panic!("{what}: column `{name}` has different types"),
        }
    }
}

/// Decode two Parquet files and compare them bitwise; returns the number of values compared.
pub fn assert_parquet_bitwise(a: &Path, b: &Path) -> usize {
    let ta = granstudy::store::read_table(a).unwrap_or_else(|e| panic!("{e}"));
    let tb = granstudy::store::read_table(b).unwrap_or_else(|e| panic!("{e}"));
    assert_tables_bitwise(&ta, &tb, &a.display().to_string());
    ta.n_rows() * ta.n_cols()
}

/// Result files of a cache entry (everything except meta.json, which holds wall time and host).
pub fn result_files(entry: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(entry)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| n != "meta.json" && n != granstudy::cache::META_SUM)
        .collect();
    v.sort();
    v
}

/// Compare two entries of the same key: same result files; Parquet files decoded and compared
/// value by value (bitwise), other files (summary.toml) byte for byte. Returns values compared.
pub fn assert_entry_bitwise(a: &Path, b: &Path) -> usize {
    let (fa, fb) = (result_files(a), result_files(b));
    assert_eq!(
        fa,
        fb,
        "{} vs {}: different files",
        a.display(),
        b.display()
    );
    let mut n = 0;
    for f in fa {
        if f.ends_with(".parquet") {
            n += assert_parquet_bitwise(&a.join(&f), &b.join(&f));
        } else {
            assert_eq!(
                std::fs::read(a.join(&f)).unwrap(),
                std::fs::read(b.join(&f)).unwrap(),
                "{f} differs"
            );
        }
    }
    n
}

/// Compare every entry of cache `a` (both stages) with the same key in `b`.
pub fn assert_caches_bitwise(a: &Path, b: &Path) -> usize {
    let mut n = 0;
    for stage in ["sim", "profile"] {
        let (ea, eb) = (entries(a, stage), entries(b, stage));
        let names = |v: &[PathBuf]| {
            v.iter()
                .map(|p| p.file_name().unwrap().to_owned())
                .collect::<Vec<_>>()
        };
        assert_eq!(names(&ea), names(&eb), "{stage} entries differ");
        for (x, y) in ea.iter().zip(&eb) {
            n += assert_entry_bitwise(x, y);
        }
    }
    n
}
