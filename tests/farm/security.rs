//! The farm under attack: slaves without the token, hostile frames, TLS and unsafe
//! binds, a peer flooding results it was never given.

use super::*;

#[test]
fn a_slave_without_the_token_is_refused_and_hostile_frames_close_only_their_connection() {
    let t = tempfile::tempdir().unwrap();
    let o = orbit();
    let good = token_file(t.path(), "good", "correct horse battery staple\n");
    let bad = token_file(t.path(), "bad", "guess");
    let size = ["--width", "64", "--height", "48", "--frames", "0..1"];
    let reference = render_reference(t.path(), &o, &size);

    let (mut m, addr, out) = token_master(t.path(), &o, &good, &size);

    // Wrong token: refused, non-zero exit, and it says why.
    let mut intruder = slave(addr, &["--token-file", bad.as_str(), "--max-attempts", "1"]);
    let (status, log) = intruder.exit(Duration::from_secs(60));
    assert!(!status.success());
    assert!(log.contains("token"), "{log}");
    // No token at all: refused too.
    let mut anon = slave(addr, &["--max-attempts", "1"]);
    let (status, _) = anon.exit(Duration::from_secs(60));
    assert!(!status.success());

    // A huge length, then a garbled body: each connection is closed, the master stays.
    let closed = |bytes: &[u8]| {
        let mut s = TcpStream::connect(addr).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
        s.write_all(bytes).unwrap();
        let mut buf = [0u8; 64];
        loop {
            match s.read(&mut buf) {
                Ok(0) => return true,
                Ok(_) => continue, // e.g. a Refused message first
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionReset => return true,
                Err(e) => panic!("connection not closed: {e}"),
            }
        }
    };
    assert!(closed(&u32::MAX.to_be_bytes()));
    let mut junk = 12u32.to_be_bytes().to_vec();
    junk.extend_from_slice(b"not bincode!");
    assert!(closed(&junk));
    // A connection that sends nothing stays open meanwhile; it does not hold anyone up.
    let _silent = TcpStream::connect(addr).unwrap();

    let _s = slave(addr, &["--token-file", good.as_str()]);
    let (status, log) = m.exit(Duration::from_secs(120));
    assert!(status.success(), "master failed:\n{log}");
    same_files(&reference, &out, &frames(0, 1));
    assert!(
        log.contains("authentication failed") || log.contains("refused"),
        "{log}"
    );
}

#[test]
fn tls_farm_renders_identically_and_unsafe_binds_are_refused() {
    let t = tempfile::tempdir().unwrap();
    let o = orbit();
    let certs = t.path().join("certs");
    let cd = certs.to_string_lossy().into_owned();
    run(&[
        "tls-cert",
        "--out-dir",
        cd.as_str(),
        "--name",
        "localhost",
        "--name",
        "127.0.0.1",
    ]);
    let (cert, key) = (certs.join("cert.pem"), certs.join("key.pem"));
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        assert_eq!(key.metadata().unwrap().permissions().mode() & 0o777, 0o600);
    }
    let size = ["--width", "64", "--height", "48", "--frames", "0..1"];
    let reference = render_reference(t.path(), &o, &size);

    let out = t.path().join("tls");
    let od = out.to_string_lossy().into_owned();
    let (c, k) = (
        cert.to_string_lossy().into_owned(),
        key.to_string_lossy().into_owned(),
    );
    let mut margs = vec![
        o.as_str(),
        "--out-dir",
        od.as_str(),
        "--tls-cert",
        c.as_str(),
        "--tls-key",
        k.as_str(),
    ];
    margs.extend_from_slice(&size);
    let (mut m, addr) = master(&margs);
    // A plain-TCP client cannot talk to a TLS master.
    let mut plain = slave(addr, &["--max-attempts", "1", "--heartbeat-timeout", "2"]);
    let (status, _) = plain.exit(Duration::from_secs(60));
    assert!(!status.success());
    let port = addr.port().to_string();
    let host = format!("localhost:{port}");
    let _s = spawn(&[
        "slave",
        "--connect",
        host.as_str(),
        "--tls-ca",
        c.as_str(),
        "--threads",
        "1",
    ]);
    let (status, log) = m.exit(Duration::from_secs(120));
    assert!(status.success(), "TLS master failed:\n{log}");
    same_files(&reference, &out, &frames(0, 1));

    // Off loopback: no token → refused; a token but neither TLS nor --insecure → refused.
    let e = Command::new(EXE)
        .args(["master", "--listen", "0.0.0.0:0", o.as_str()])
        .output()
        .unwrap();
    assert!(!e.status.success());
    assert!(
        String::from_utf8_lossy(&e.stderr).contains("without a token"),
        "{}",
        String::from_utf8_lossy(&e.stderr)
    );
    let tok = token_file(t.path(), "tok", "s3cret");
    let e = Command::new(EXE)
        .args([
            "master",
            "--listen",
            "0.0.0.0:0",
            "--token-file",
            tok.as_str(),
            o.as_str(),
        ])
        .output()
        .unwrap();
    assert!(!e.status.success());
    assert!(
        String::from_utf8_lossy(&e.stderr).contains("plain TCP"),
        "{}",
        String::from_utf8_lossy(&e.stderr)
    );
}

#[test]
fn a_peer_flooding_results_it_was_never_given_is_dropped_and_the_render_goes_on() {
    use brewster_protocol::{handshake, Conn, Message, SlaveInfo};
    let t = tempfile::tempdir().unwrap();
    let o = orbit();
    let good = token_file(t.path(), "good", "a shared secret");
    let size = ["--width", "64", "--height", "48", "--frames", "0..1"];
    let reference = render_reference(t.path(), &o, &size);
    let (mut m, addr, out) = token_master(t.path(), &o, &good, &size);

    // A peer that knows the token, then floods results for jobs it never got.
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let closed = rt.block_on(async {
        let sock = tokio::net::TcpStream::connect(addr).await.unwrap();
        let mut c = Conn::new(Box::new(sock));
        let info = SlaveInfo {
            host: "rogue".into(),
            threads: 1,
            memory_bytes: 1 << 20,
        };
        handshake::join(&mut c, b"a shared secret", info)
            .await
            .unwrap();
        for i in 0..200u64 {
            let m = Message::Rows {
                job: 1_000_000 + i,
                y0: 0,
                rows: 1,
                data: vec![0; 16],
            };
            if c.send(&m).await.is_err() {
                return true; // already cut off
            }
        }
        // The master hangs up on it (whatever it sent before, e.g. a job).
        let deadline = std::time::Duration::from_secs(30);
        loop {
            match tokio::time::timeout(deadline, c.recv()).await {
                Ok(Ok(_)) => continue,
                Ok(Err(_)) => return true,
                Err(_) => return false,
            }
        }
    });
    assert!(closed, "the flooding peer was not disconnected");
    let _s = slave(addr, &["--token-file", good.as_str()]);
    let (status, log) = m.exit(Duration::from_secs(120));
    assert!(status.success(), "master failed:\n{log}");
    same_files(&reference, &out, &frames(0, 1));
    assert!(log.contains("protocol violation"), "{log}");
}
