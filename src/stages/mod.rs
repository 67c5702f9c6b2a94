//! Stage implementations: adapters between the engine's artifacts and the
//! pure physics modules. One file per stage type; the declarations
//! (parameters, units, outputs) are in `stages/*.yaml`.

pub mod alpha_fit;
pub mod alpha_source;
pub mod brazilian_test;
pub mod checkpoint;
pub mod choices;
pub mod command;
pub mod compression_test;
pub mod elastic_run;
pub mod fem_reference;
pub mod fracture_statistics;
pub mod gf_calibration;
pub mod material;
pub mod model_calibration;
pub mod packing;
pub mod point_file;
pub mod summaries;
pub mod yade_script;

use crate::pipeline::stage::Stage;

/// The built-in implementation of a stage type.
pub fn builtin(name: &str) -> Option<&'static dyn Stage> {
    match name {
        "packing" => Some(&packing::PackingStage),
        "fem_reference" => Some(&fem_reference::FemReferenceStage),
        "elastic_run" => Some(&elastic_run::ElasticRunStage),
        "alpha_fit" => Some(&alpha_fit::AlphaFitStage),
        "compression_test" => Some(&compression_test::CompressionTestStage),
        "tension_test" => Some(&compression_test::TensionTestStage),
        "brazilian_test" => Some(&brazilian_test::BrazilianTestStage),
        "fracture_statistics" => Some(&fracture_statistics::FractureStatisticsStage),
        "gf_calibration" => Some(&gf_calibration::GfCalibrationStage),
        "model_calibration" => Some(&model_calibration::ModelCalibrationStage),
        _ => None,
    }
}

/// The runnable catalogue: the embedded declarations with the built-in
/// implementations (and external commands) behind them.
pub fn catalogue() -> crate::pipeline::catalogue::Catalogue {
    crate::pipeline::catalogue::Catalogue::embedded().with_implementations(implementation)
}

/// The implementation of a declared stage type: an external command when the
/// declaration has `command:`, else the built-in one.
pub fn implementation(decl: &crate::pipeline::catalogue::StageDecl) -> Option<Box<dyn Stage + '_>> {
    if decl.command.is_some() {
        return Some(Box::new(command::CommandStage { decl }));
    }
    builtin(&decl.name).map(|s| Box::new(Wrap(s)) as Box<dyn Stage>)
}

struct Wrap(&'static dyn Stage);

impl Stage for Wrap {
    fn validate(
        &self,
        p: &crate::pipeline::params::Params,
    ) -> Result<(), crate::pipeline::stage::StageError> {
        self.0.validate(p)
    }
    fn validate_plan(
        &self,
        plan: &crate::pipeline::spec::Plan,
        inst: usize,
    ) -> Result<(), crate::pipeline::stage::StageError> {
        self.0.validate_plan(plan, inst)
    }
    fn run(
        &self,
        ctx: &crate::pipeline::stage::StageContext,
    ) -> Result<serde_json::Map<String, serde_json::Value>, crate::pipeline::stage::StageError>
    {
        self.0.run(ctx)
    }
}
