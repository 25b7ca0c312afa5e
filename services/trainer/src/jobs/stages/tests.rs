//! Unit tests of `stages`.

use std::sync::Arc;

use tandem_proto::v1::{self, Stage};
use tonic::Code;

use super::*;
use tandem_registry::{Approval, Registry};

fn request(inputs: &[(&str, &str)]) -> Result<JobRequest, tonic::Status> {
    Ok(JobRequest::from_proto(&v1::StartJobRequest {
        stage: Stage::Shared as i32,
        inputs: inputs
            .iter()
            .map(|&(k, v)| (k.to_owned(), v.to_owned()))
            .collect(),
        ..v1::StartJobRequest::default()
    })?)
}

fn publish(registry: &Registry, name: &str) {
    let asset = |f: &str| {
        std::fs::read(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../models/assets/cvae")
                .join(f),
        )
        .unwrap()
    };
    let manifest = String::from_utf8(asset("manifest.json")).unwrap();
    registry
        .publish(name, &manifest, &asset("model.safetensors"))
        .unwrap();
}

#[test]
fn inputs_name_the_models_a_job_builds_on() {
    let unknown = request(&[("surrogate", "pretrain")]).unwrap_err();
    assert_eq!(unknown.code(), Code::InvalidArgument, "{unknown}");

    let dir = tempfile::tempdir().unwrap();
    let registry = Arc::new(Registry::open(dir.path()).unwrap());
    for name in ["cvae", "cvae", "cvae-expert", "cvae"] {
        publish(&registry, name);
    }
    let context = JobContext {
        registry: Arc::clone(&registry),
        orchestrator: None,
    };
    let dir_of = |name: &str, version: u32| registry.get(name, version).unwrap().1;
    // Left out: the live version of the role's own name (the first one
    // published; the later ones are candidates), then what is promoted.
    let r = request(&[]).unwrap();
    assert_eq!(input(&context, &r, "cvae").unwrap(), dir_of("cvae", 1));
    registry
        .promote("cvae", 3, "test", Approval::Forced)
        .unwrap();
    assert_eq!(input(&context, &r, "cvae").unwrap(), dir_of("cvae", 3));
    // A name: its live version; name:version: that version.
    let r = request(&[("cvae", "cvae-expert")]).unwrap();
    assert_eq!(
        input(&context, &r, "cvae").unwrap(),
        dir_of("cvae-expert", 1)
    );
    let r = request(&[("cvae", "cvae:2")]).unwrap();
    assert_eq!(input(&context, &r, "cvae").unwrap(), dir_of("cvae", 2));
    let missing = request(&[("cvae", "cvae:9")]).unwrap();
    let err = input(&context, &missing, "cvae").unwrap_err();
    assert!(
        matches!(&err, JobError::Input(m) if m.contains("the registry has no \"cvae:9\" model")),
        "{err}"
    );
    let bad = request(&[("cvae", "cvae:two")]).unwrap();
    let err = input(&context, &bad, "cvae").unwrap_err();
    assert!(
        matches!(&err, JobError::Input(m) if m.contains("is not name or name:version")),
        "{err}"
    );
}
