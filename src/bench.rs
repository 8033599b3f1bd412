//! Engine throughput benchmarks shared by `cargo bench` and `granstudy bench` (engine owner). SKELETON.
