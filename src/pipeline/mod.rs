//! The pipeline engine: the only part of bpmcal that knows about YAML,
//! Parquet files and store paths. Physics modules never do I/O.

pub mod audit;
pub mod catalogue;
pub mod dynamic;
pub mod execute;
pub mod executor;
pub mod key;
pub mod last_index;
pub mod limits;
pub mod lineage;
pub mod outcome;
pub mod params;
pub mod progress;
pub mod queue;
pub mod record;
pub mod runner;
pub mod slurm;
pub mod source;
pub mod spec;
pub mod stage;
pub mod store;
