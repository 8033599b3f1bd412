//! Parquet storage of tables (pipeline owner). SKELETON.
