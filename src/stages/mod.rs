//! Stage implementations: adapters between the engine's artifacts and the
//! pure physics modules. One file per stage type; the declarations
//! (parameters, units, outputs) are in `stages/*.yaml`.

pub mod packing;

use crate::pipeline::stage::Stage;

/// The implementation of a stage type.
pub fn implementation(name: &str) -> Option<&'static dyn Stage> {
    match name {
        "packing" => Some(&packing::PackingStage),
        _ => None,
    }
}
