//! Joining the farm: version check and a mutual HMAC-SHA256 challenge–response over a
//! shared token (DESIGN §5). Each side proves it holds the token by MACing the other's
//! fresh random nonce, so a recorded handshake is worthless on another connection.
//!
//! ```text
//! slave  → Hello { version, info, nonce_s }
//! master → Challenge { nonce_m, proof = HMAC(token, "master" ‖ nonce_s) }
//! slave  → Proof { mac = HMAC(token, "slave" ‖ nonce_m ‖ nonce_s) }
//! master → Welcome { slave } | Refused { reason }
//! ```

use crate::{Conn, Message, SlaveInfo, WireError, VERSION};
use hmac::{Hmac, Mac};
use sha2::Sha256;
use std::time::Duration;

/// How long either side waits for the next handshake message.
pub const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(10);

fn mac(token: &[u8], parts: &[&[u8]]) -> [u8; 32] {
    let mut m = <Hmac<Sha256> as Mac>::new_from_slice(token).expect("HMAC takes any key length");
    for p in parts {
        m.update(p);
    }
    m.finalize().into_bytes().into()
}

/// Compare MACs in constant time.
fn same(a: &[u8; 32], b: &[u8; 32]) -> bool {
    a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// A fresh random nonce from the operating system.
pub fn nonce() -> Result<[u8; 32], WireError> {
    let mut n = [0u8; 32];
    getrandom::getrandom(&mut n)
        .map_err(|e| WireError::Io(std::io::Error::other(e.to_string())))?;
    Ok(n)
}

/// The slave's side: returns the id the master gave it.
pub async fn join(conn: &mut Conn, token: &[u8], info: SlaveInfo) -> Result<u32, WireError> {
    let ns = nonce()?;
    conn.send(&Message::Hello {
        version: VERSION,
        info,
        nonce: ns,
    })
    .await?;
    let (nm, proof) = match conn.recv_within(HANDSHAKE_TIMEOUT).await?.0 {
        Message::Challenge { nonce, proof } => (nonce, proof),
        Message::Refused { reason } => return Err(WireError::Refused(reason)),
        m => return Err(WireError::Unexpected(m.kind().into())),
    };
    if !same(&proof, &mac(token, &[b"master", &ns])) {
        return Err(WireError::Refused(
            "the master does not know the token (wrong --token-file?)".into(),
        ));
    }
    conn.send(&Message::Proof {
        mac: mac(token, &[b"slave", &nm, &ns]),
    })
    .await?;
    match conn.recv_within(HANDSHAKE_TIMEOUT).await?.0 {
        Message::Welcome { slave } => Ok(slave),
        Message::Refused { reason } => Err(WireError::Refused(reason)),
        m => Err(WireError::Unexpected(m.kind().into())),
    }
}

/// The master's side: checks version and proof; returns what the slave told about
/// itself. The caller sends `Welcome` (it knows the slave's id).
pub async fn admit(conn: &mut Conn, token: &[u8]) -> Result<SlaveInfo, WireError> {
    let (version, info, ns) = match conn.recv_within(HANDSHAKE_TIMEOUT).await?.0 {
        Message::Hello {
            version,
            info,
            nonce,
        } => (version, info, nonce),
        m => return Err(WireError::Unexpected(m.kind().into())),
    };
    if version != VERSION {
        let e = WireError::Version { theirs: version };
        let _ = conn
            .send(&Message::Refused {
                reason: e.to_string(),
            })
            .await;
        return Err(e);
    }
    let nm = nonce()?;
    conn.send(&Message::Challenge {
        nonce: nm,
        proof: mac(token, &[b"master", &ns]),
    })
    .await?;
    let got = match conn.recv_within(HANDSHAKE_TIMEOUT).await?.0 {
        Message::Proof { mac } => mac,
        m => return Err(WireError::Unexpected(m.kind().into())),
    };
    if !same(&got, &mac(token, &[b"slave", &nm, &ns])) {
        let reason = "authentication failed: wrong token".to_string();
        let _ = conn
            .send(&Message::Refused {
                reason: reason.clone(),
            })
            .await;
        return Err(WireError::Refused(reason));
    }
    Ok(info)
}
