//! Storage of tables as Parquet files with metadata (spec JSON, cache key, version, units).
pub mod parquet;

pub use parquet::{read_table, write_table, StoreError};
