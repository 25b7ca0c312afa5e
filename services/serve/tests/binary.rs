//! The serving binary is the serving half only: it starts, offers the
//! serving and client commands and nothing that trains, and links no
//! libtorch (checked on the binary cargo built, with the system's `ldd`).

use std::process::Command;

/// The binary cargo built for these tests.
const BIN: &str = env!("CARGO_BIN_EXE_tandem-serve");

#[test]
fn the_serving_binary_links_no_libtorch() {
    let out = Command::new("ldd").arg(BIN).output().expect("running ldd");
    assert!(out.status.success(), "ldd failed: {out:?}");
    let libs = String::from_utf8_lossy(&out.stdout);
    // ldd really read a dynamic binary: it lists the C library.
    assert!(libs.contains("libc.so"), "{libs}");
    for torch in ["libtorch", "libc10", "libtorch_cpu"] {
        assert!(!libs.contains(torch), "tandem-serve links {torch}:\n{libs}");
    }
}

#[test]
fn the_serving_binary_offers_the_serving_commands_and_no_training() {
    let out = Command::new(BIN)
        .arg("--help")
        .output()
        .expect("running tandem-serve");
    assert!(out.status.success(), "{out:?}");
    let help = String::from_utf8_lossy(&out.stdout);
    let commands: Vec<&str> = help
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    for wanted in [
        "orchestrator",
        "agent",
        "encoder",
        "gateway",
        "trial",
        "data",
        "job",
        "model",
    ] {
        assert!(
            commands.contains(&wanted),
            "{wanted} missing from {commands:?}"
        );
    }
    for absent in ["up", "trainer", "train", "reproduce"] {
        assert!(!commands.contains(&absent), "{absent} in {commands:?}");
    }
}

#[test]
fn a_handed_descriptor_that_is_no_socket_is_refused_with_a_message() {
    let dir = tempfile::TempDir::new().unwrap();
    // LISTEN_FDS says descriptor 3 is a socket; this process hands none.
    let out = Command::new(BIN)
        .args(["agent", "--registry", "http://127.0.0.1:9", "--cache"])
        .arg(dir.path())
        .env("LISTEN_FDS", "1")
        .env_remove("LISTEN_PID")
        .output()
        .expect("running tandem-serve");
    assert!(!out.status.success(), "{out:?}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("LISTEN_FDS"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn a_handed_socket_that_does_not_listen_is_refused_at_the_start() {
    use command_fds::{CommandFdExt, FdMapping};
    use socket2::{Domain, Socket, Type};
    use std::io::Read;
    use std::process::Stdio;
    use std::time::{Duration, Instant};

    let dir = tempfile::TempDir::new().unwrap();
    // Bound, as a `.socket` unit's would be, but listen(2) never called.
    let socket = Socket::new(Domain::IPV4, Type::STREAM, None).unwrap();
    let loopback: std::net::SocketAddr = "127.0.0.1:0".parse().unwrap();
    socket.bind(&loopback.into()).unwrap();
    let mut command = Command::new(BIN);
    command
        .args(["agent", "--registry", "http://127.0.0.1:9", "--cache"])
        .arg(dir.path())
        .env("LISTEN_FDS", "1")
        .env_remove("LISTEN_PID")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .fd_mappings(vec![FdMapping {
            parent_fd: socket.into(),
            child_fd: 3,
        }])
        .unwrap();
    let mut child = command.spawn().expect("running tandem-serve");
    // A server that took the socket would run until killed: fail, not hang.
    let deadline = Instant::now() + Duration::from_secs(60);
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if Instant::now() > deadline {
            child.kill().unwrap();
            panic!("tandem-serve still runs on a socket that does not listen");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut stderr = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    assert_eq!(status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("does not listen"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}
