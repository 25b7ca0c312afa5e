//! deploy/ checked with the field's own tools (`deploy/tests/check.py`):
//! hadolint on the Dockerfile, kustomize (kubectl's) rendering both
//! overlays, every manifest against the Kubernetes schemas offline, the
//! compose file against the Compose specification's schema, and what the
//! manifests must say (gRPC probes, limits, Secrets referenced never
//! inlined, autoscaling, the network policy, the registry's volume).
//! `./dev` installs the tools (TANDEM_DEPLOY_TOOLS).

use std::time::Duration;

use assert_cmd::Command;
use predicates::str::contains;

#[test]
fn the_deployment_files_validate() {
    let tools = std::env::var("TANDEM_DEPLOY_TOOLS").expect(
        "TANDEM_DEPLOY_TOOLS names the deployment checkers' venv (run the tests with ./dev test)",
    );
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
    Command::new(format!("{tools}/bin/python"))
        .arg(format!("{root}/deploy/tests/check.py"))
        .arg(root)
        .arg(env!("CARGO_BIN_EXE_tandem"))
        .timeout(Duration::from_secs(300))
        .assert()
        .success()
        .stdout(contains("deploy: ok"));
}
