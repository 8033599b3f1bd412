//! granstudy: reproducible DEM parameter studies of 2D dense granular flow down a rough incline,
//! compared with the Jenkins–Richman kinetic theory (Mitarai & Nakanishi, PRL 94, 128001 (2005)).
//!
//! Data flow (one way): manifest → plan → simulate → measure → store → report.
pub mod bench;
pub mod cache;
pub mod cli;
pub mod codec;
pub mod dem;
pub mod measure;
pub mod numtext;
pub mod pipeline;
pub mod report;
pub mod store;
pub mod study;
pub mod table;
pub mod theory;
