//! The wire's promises: frames round-trip; a hostile length or a garbled body is an
//! error for that connection (never an allocation beyond the frame); only holders of
//! the token get through the handshake, in both directions, and an old answer cannot be
//! replayed.

use brewster_protocol::{
    decode, encode, handshake, Conn, Message, SlaveInfo, WireError, MAX_FRAME,
};
use tokio::io::AsyncWriteExt;

fn info() -> SlaveInfo {
    SlaveInfo {
        host: "test".into(),
        threads: 2,
        memory_bytes: 1 << 20,
    }
}

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap()
}

fn pair() -> (Conn, Conn) {
    let (a, b) = tokio::io::duplex(1 << 16);
    (Conn::new(Box::new(a)), Conn::new(Box::new(b)))
}

#[test]
fn messages_round_trip_through_frames() {
    rt().block_on(async {
        let (mut a, mut b) = pair();
        let data = brewster_protocol::rows::pack_rows(
            &[[0.25, 0.5, 1.0]; 10],
            &[0.5; 10],
            &[f32::INFINITY; 10],
            &[9; 10],
        );
        let m = Message::Rows {
            job: 7,
            y0: 3,
            rows: 2,
            data,
        };
        let sent = a.send(&m).await.unwrap();
        let (got, n) = b.recv().await.unwrap();
        assert_eq!(n, sent);
        match got {
            Message::Rows {
                job,
                y0,
                rows,
                data,
            } => {
                let r = brewster_protocol::rows::unpack_rows(&data, 10).unwrap();
                assert_eq!(
                    (job, y0, rows, r.color[9], r.depth[0]),
                    (7, 3, 2, [0.25, 0.5, 1.0], f32::INFINITY)
                );
            }
            m => panic!("got {}", m.kind()),
        }
    });
}

#[test]
fn a_huge_length_is_refused_before_any_body_is_read() {
    rt().block_on(async {
        let (mut raw, b) = tokio::io::duplex(1 << 16);
        let mut b = Conn::new(Box::new(b));
        raw.write_all(&u32::MAX.to_be_bytes()).await.unwrap();
        let e = b.recv().await.unwrap_err();
        assert!(matches!(e, WireError::Decode(_)), "{e}");
    });
}

#[test]
fn garbage_bodies_are_errors_not_panics_or_huge_allocations() {
    // A body claiming a vector of 2^60 elements: bincode's limit is the frame length.
    let mut body = vec![13u8, 0, 0, 0]; // variant index of Rows
    body.extend_from_slice(&7u64.to_le_bytes());
    body.extend_from_slice(&0u32.to_le_bytes());
    body.extend_from_slice(&(1u64 << 60).to_le_bytes());
    assert!(decode(&body).is_err());
    for seed in 0..2000u64 {
        let mut s = seed.wrapping_mul(0x9E3779B97F4A7C15) | 1;
        let len = (seed % 97) as usize;
        let junk: Vec<u8> = (0..len)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                s as u8
            })
            .collect();
        let _ = decode(&junk); // must return, Ok or Err
    }
    // Trailing bytes are refused too.
    let mut ok = encode(&Message::Heartbeat).unwrap().to_vec();
    ok.push(0);
    assert!(decode(&ok).is_err());
}

#[test]
fn messages_above_the_frame_limit_are_refused_on_send() {
    let m = Message::Rows {
        job: 1,
        y0: 0,
        rows: 1,
        data: vec![0; MAX_FRAME + 1],
    };
    assert!(matches!(encode(&m), Err(WireError::TooBig(_))));
}

#[test]
fn the_right_token_joins_and_the_master_learns_who_joined() {
    rt().block_on(async {
        let (mut s, mut m) = pair();
        let slave = tokio::spawn(async move { handshake::join(&mut s, b"secret", info()).await });
        let got = handshake::admit(&mut m, b"secret").await.unwrap();
        assert_eq!(got, info());
        m.send(&Message::Welcome { slave: 4 }).await.unwrap();
        assert_eq!(slave.await.unwrap().unwrap(), 4);
    });
}

#[test]
fn a_wrong_token_is_refused_by_either_side() {
    rt().block_on(async {
        // The slave notices first: the master cannot answer its challenge.
        let (mut s, mut m) = pair();
        let slave = tokio::spawn(async move { handshake::join(&mut s, b"wrong", info()).await });
        let master = tokio::spawn(async move { handshake::admit(&mut m, b"secret").await });
        let e = slave.await.unwrap().unwrap_err();
        assert!(e.to_string().contains("does not know the token"), "{e}");
        assert!(master.await.unwrap().is_err());
    });
}

#[test]
fn a_replayed_proof_and_an_old_version_are_refused() {
    rt().block_on(async {
        // A client that skips the challenge and sends a proof recorded elsewhere.
        let (mut s, mut m) = pair();
        let master = tokio::spawn(async move { handshake::admit(&mut m, b"secret").await });
        s.send(&Message::Hello {
            version: brewster_protocol::VERSION,
            info: info(),
            nonce: [1; 32],
        })
        .await
        .unwrap();
        let _challenge = s.recv().await.unwrap();
        s.send(&Message::Proof { mac: [7; 32] }).await.unwrap();
        let e = master.await.unwrap().unwrap_err();
        assert!(e.to_string().contains("authentication failed"), "{e}");
        match s.recv().await.unwrap().0 {
            Message::Refused { reason } => assert!(reason.contains("wrong token")),
            m => panic!("got {}", m.kind()),
        }

        let (mut s, mut m) = pair();
        let master = tokio::spawn(async move { handshake::admit(&mut m, b"secret").await });
        s.send(&Message::Hello {
            version: 999,
            info: info(),
            nonce: [1; 32],
        })
        .await
        .unwrap();
        let e = master.await.unwrap().unwrap_err();
        assert!(matches!(e, WireError::Version { theirs: 999 }), "{e}");
    });
}

#[test]
fn a_silent_peer_times_out_of_the_handshake() {
    rt().block_on(async {
        tokio::time::pause();
        let (_s, mut m) = pair();
        let e = handshake::admit(&mut m, b"secret").await.unwrap_err();
        assert!(matches!(e, WireError::Timeout(_)), "{e}");
    });
}

#[test]
fn half_a_frame_then_silence_times_out_of_the_handshake() {
    rt().block_on(async {
        tokio::time::pause();
        let (mut raw, m) = tokio::io::duplex(1 << 16);
        let mut m = Conn::new(Box::new(m));
        // Two bytes of a four-byte length, then nothing.
        raw.write_all(&[0, 0]).await.unwrap();
        let e = handshake::admit(&mut m, b"secret").await.unwrap_err();
        assert!(matches!(e, WireError::Timeout(_)), "{e}");
        drop(raw);
    });
}
