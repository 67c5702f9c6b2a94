//! bpmcal: calibration of bonded-particle models of brittle material
//! (Li, Feng & Duan) as a reproducible, cached pipeline.
//!
//! Physics modules (`packing`, `fem`, `elastic`, `dem`, `fracture`) and the
//! calibration numerics (`calibration`) are pure numerics; `stages` adapts them to artifacts; `pipeline` is the engine
//! (YAML, store, Parquet, scheduling); `cli` is the command line.

pub mod artifact;
pub mod bench;
pub mod calibration;
pub mod cli;
pub mod dem;
pub mod elastic;
pub mod fem;
pub mod figures;
pub mod fracture;
pub mod model;
pub mod packing;
pub mod pipeline;
pub mod report;
pub mod sparse;
pub mod stages;
