//! TLS end to end, with certificates made in the test (rcgen): a CA, and a
//! certificate it signs for `localhost` and 127.0.0.1. `tandem up` serves
//! gRPC and the web UI over TLS only, its services reach each other over
//! TLS, and clients that do not trust the CA are refused.

use std::path::PathBuf;
use std::sync::Arc;

use rcgen::{BasicConstraints, CertificateParams, DnType, IsCa, Issuer, KeyPair};
use tandem_proto::v1::orchestrator_client::OrchestratorClient;
use tandem_proto::v1::{self, ListTrialsRequest};
use tempfile::TempDir;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio_rustls::TlsConnector;
use tokio_rustls::rustls::pki_types::{CertificateDer, ServerName};
use tokio_rustls::rustls::{ClientConfig, RootCertStore};
use tonic::transport::{Certificate, ClientTlsConfig, Endpoint};

use super::start_when_ready;
use super::support::{Process, e2e, shared_spec, watch};

/// The test's certificates, as files.
struct Certs {
    _dir: TempDir,
    ca: PathBuf,
    cert: PathBuf,
    key: PathBuf,
    ca_der: CertificateDer<'static>,
    ca_pem: String,
}

fn certs() -> Certs {
    let dir = TempDir::new().unwrap();
    let ca_key = KeyPair::generate().unwrap();
    let mut ca_params = CertificateParams::new(Vec::<String>::new()).unwrap();
    ca_params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    ca_params
        .distinguished_name
        .push(DnType::CommonName, "Tandem test CA");
    let ca = ca_params.self_signed(&ca_key).unwrap();
    let key = KeyPair::generate().unwrap();
    let names = vec!["localhost".to_owned(), "127.0.0.1".to_owned()];
    let cert = CertificateParams::new(names)
        .unwrap()
        .signed_by(&key, &Issuer::new(ca_params, ca_key))
        .unwrap();
    let file = |name: &str, text: &str| {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        path
    };
    Certs {
        ca: file("ca.pem", &ca.pem()),
        cert: file("cert.pem", &cert.pem()),
        key: file("key.pem", &key.serialize_pem()),
        ca_der: ca.der().clone(),
        ca_pem: ca.pem(),
        _dir: dir,
    }
}

/// A gRPC channel to `https://localhost:PORT`, trusting `ca` (PEM) only.
async fn tls_channel(port: &str, ca: Option<&str>) -> Result<tonic::transport::Channel, String> {
    let mut tls = ClientTlsConfig::new();
    if let Some(ca) = ca {
        tls = tls.ca_certificate(Certificate::from_pem(ca));
    }
    Endpoint::from_shared(format!("https://localhost:{port}"))
        .unwrap()
        .tls_config(tls)
        .unwrap()
        .connect()
        .await
        .map_err(|e| format!("{e:?}"))
}

/// `GET /` over HTTPS on `port`, trusting `ca`: the response's status line.
async fn https_get(port: &str, ca: &CertificateDer<'static>) -> String {
    let mut roots = RootCertStore::empty();
    roots.add(ca.clone()).unwrap();
    // rustls 0.23.48 deprecates *ring* (no post-quantum key exchange); the
    // platform serves with it (tonic's `tls-ring`), and so this client.
    #[allow(deprecated)]
    let provider = Arc::new(tokio_rustls::rustls::crypto::ring::default_provider());
    let config = ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .unwrap()
        .with_root_certificates(roots)
        .with_no_client_auth();
    let tcp = tokio::net::TcpStream::connect(format!("127.0.0.1:{port}"))
        .await
        .unwrap();
    let name = ServerName::try_from("localhost").unwrap();
    let mut tls = TlsConnector::from(Arc::new(config))
        .connect(name, tcp)
        .await
        .expect("a TLS handshake the CA vouches for");
    tls.write_all(b"GET / HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n")
        .await
        .unwrap();
    let mut response = Vec::new();
    tls.read_to_end(&mut response).await.unwrap();
    let text = String::from_utf8_lossy(&response);
    text.lines().next().unwrap_or_default().to_owned()
}

#[test]
fn tandem_up_serves_grpc_and_the_web_ui_over_tls_only() {
    e2e(async move {
        let certs = certs();
        let data = TempDir::new().unwrap();
        let (cert, key) = (certs.cert.to_str().unwrap(), certs.key.to_str().unwrap());
        let up = Process::start(&[
            "up",
            "--grpc=127.0.0.1:0",
            "--http=127.0.0.1:0",
            "--data",
            data.path().to_str().unwrap(),
            "--tls-cert",
            cert,
            "--tls-key",
            key,
            // Its services reach each other on its port: they trust the CA.
            "--tls-ca",
            certs.ca.to_str().unwrap(),
        ]);
        let port = up.addr.rsplit(':').next().unwrap().to_owned();

        // A client that trusts the CA runs a shared trial: the orchestrator
        // reaches the agent and the encoder over TLS too.
        let channel = tls_channel(&port, Some(&certs.ca_pem)).await.unwrap();
        // The surrogate loads from the registry at start.
        let trial = start_when_ready(&channel, shared_spec(v1::HumanPreset::Expert)).await;
        let (steps, ended) = watch(&channel, &trial.id).await;
        assert!(!steps.is_empty());
        assert!(ended.error.is_empty(), "{}", ended.error);
        assert_ne!(ended.outcome(), v1::TrialOutcome::Terminated);

        // Plain text, or TLS without trusting the CA: refused.
        let plain = Endpoint::from_shared(format!("http://127.0.0.1:{port}"))
            .unwrap()
            .connect()
            .await
            .unwrap();
        let refused = OrchestratorClient::new(plain)
            .list_trials(ListTrialsRequest::default())
            .await;
        assert!(refused.is_err(), "plain text was answered: {refused:?}");
        let untrusted = tls_channel(&port, None).await;
        let untrusted = match untrusted {
            Err(e) => e,
            Ok(c) => format!(
                "{:?}",
                OrchestratorClient::new(c)
                    .list_trials(ListTrialsRequest::default())
                    .await
                    .expect_err("a server the client does not trust")
            ),
        };
        assert!(
            untrusted.to_lowercase().contains("certificate"),
            "{untrusted}"
        );

        // The CLI over TLS, trusting the CA with --tls-ca.
        let server = format!("https://localhost:{port}");
        let tandem = env!("CARGO_BIN_EXE_tandem");
        let listed = std::process::Command::new(tandem)
            .args(["trial", "list", "--server", &server, "--tls-ca"])
            .arg(&certs.ca)
            .output()
            .unwrap();
        assert!(listed.status.success(), "{listed:?}");
        assert!(String::from_utf8_lossy(&listed.stdout).contains(&trial.id));
        let unlisted = std::process::Command::new(tandem)
            .args(["trial", "list", "--server", &server])
            .output()
            .unwrap();
        assert!(!unlisted.status.success(), "{unlisted:?}");

        // The web UI over HTTPS.
        let (_, web) = up
            .line
            .split_once("web UI on https://")
            .unwrap_or_else(|| panic!("no HTTPS web UI in {:?}", up.line));
        let web_port = web
            .split([',', ' '])
            .next()
            .unwrap()
            .rsplit(':')
            .next()
            .unwrap();
        assert_eq!(https_get(web_port, &certs.ca_der).await, "HTTP/1.1 200 OK");
        drop(up);
    });
}
