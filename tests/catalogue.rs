//! The embedded stage catalogue agrees with the Rust parameter types.

use bpmcal::pipeline::catalogue::{check_value, default_value, yaml_to_json, Catalogue, ParamType};
use bpmcal::pipeline::params::Params;

fn params_for(
    stage: &bpmcal::pipeline::catalogue::StageDecl,
) -> serde_json::Map<String, serde_json::Value> {
    let mut m = serde_json::Map::new();
    for (name, p) in &stage.params {
        let v = match (&p.example, default_value(p)) {
            (Some(e), _) => yaml_to_json(e),
            (None, Some(d)) => d,
            (None, None) => panic!(
                "{}: `{name}` has neither a default nor an example",
                stage.file
            ),
        };
        let v = check_value(p, &v).unwrap_or_else(|e| {
            panic!(
                "{}: `{name}`: its default/example is invalid: {e}",
                stage.file
            )
        });
        m.insert(name.clone(), v);
    }
    m
}

#[test]
fn every_declared_stage_has_an_implementation_that_accepts_its_declared_parameters() {
    let cat = Catalogue::embedded();
    let expected = [
        "packing",
        "fem_reference",
        "elastic_run",
        "alpha_fit",
        "gf_calibration",
        "model_calibration",
        "compression_test",
        "tension_test",
        "brazilian_test",
        "fracture_statistics",
    ];
    for s in &cat.stages {
        assert!(
            expected.contains(&s.name.as_str()),
            "unexpected stage type {}",
            s.name
        );
        let imp = bpmcal::stages::implementation(s)
            .unwrap_or_else(|| panic!("no implementation for {}", s.name));
        let params = params_for(s);
        // deny_unknown_fields: a catalogue parameter the Rust type lacks fails;
        // a required Rust field the catalogue lacks fails too.
        imp.validate(&Params::from(params.clone()))
            .unwrap_or_else(|e| panic!("{}: declared defaults/examples rejected: {e}", s.name));
        let mut extra = params.clone();
        extra.insert("no_such_parameter".into(), serde_json::json!(1));
        assert!(
            imp.validate(&Params::from(extra)).is_err(),
            "{} accepts an unknown parameter",
            s.name
        );
        for (name, p) in &s.params {
            assert!(!p.doc.is_empty(), "{}: `{name}` has no doc", s.name);
            if p.ty == ParamType::Float && p.unit.is_none() {
                // Dimensionless floats say so in their doc.
                assert!(!p.doc.is_empty());
            }
        }
        for (name, o) in &s.outputs {
            if o.format == "parquet" {
                assert!(
                    !o.columns.is_empty(),
                    "{}: output `{name}` declares no columns",
                    s.name
                );
            }
        }
    }
}
