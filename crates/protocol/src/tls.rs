//! TLS between master and slaves (rustls): scans of patients never cross a network in
//! clear. Plain TCP is for loopback only, unless the user says `--insecure`.

use crate::WireError;
use std::net::{IpAddr, SocketAddr};
use std::path::Path;
use std::sync::Arc;
use tokio_rustls::rustls::{self, pki_types};
pub use tokio_rustls::{TlsAcceptor, TlsConnector};

// ring rather than aws-lc-rs: it builds without cmake and nasm, so the workspace stays a
// plain `cargo build`. rustls marks it deprecated only for lacking post-quantum key
// exchange.
#[allow(deprecated)]
fn provider() -> Arc<rustls::crypto::CryptoProvider> {
    Arc::new(rustls::crypto::ring::default_provider())
}

fn read(path: &Path) -> Result<Vec<u8>, WireError> {
    std::fs::read(path).map_err(|e| WireError::Tls(format!("{}: {e}", path.display())))
}

fn certs(path: &Path) -> Result<Vec<pki_types::CertificateDer<'static>>, WireError> {
    let pem = read(path)?;
    let certs: Vec<_> = rustls_pemfile::certs(&mut pem.as_slice())
        .collect::<Result<_, _>>()
        .map_err(|e| WireError::Tls(format!("{}: {e}", path.display())))?;
    if certs.is_empty() {
        return Err(WireError::Tls(format!(
            "{}: no PEM certificate in the file",
            path.display()
        )));
    }
    Ok(certs)
}

/// The master's TLS side from a PEM certificate chain and private key.
pub fn acceptor(cert: &Path, key: &Path) -> Result<TlsAcceptor, WireError> {
    let chain = certs(cert)?;
    let pem = read(key)?;
    let key_der = rustls_pemfile::private_key(&mut pem.as_slice())
        .map_err(|e| WireError::Tls(format!("{}: {e}", key.display())))?
        .ok_or_else(|| {
            WireError::Tls(format!("{}: no PEM private key in the file", key.display()))
        })?;
    let config = rustls::ServerConfig::builder_with_provider(provider())
        .with_safe_default_protocol_versions()
        .map_err(|e| WireError::Tls(e.to_string()))?
        .with_no_client_auth()
        .with_single_cert(chain, key_der)
        .map_err(|e| WireError::Tls(format!("{}: {e}", cert.display())))?;
    Ok(TlsAcceptor::from(Arc::new(config)))
}

/// The slave's TLS side, trusting the certificates in the PEM file `ca`.
pub fn connector(ca: &Path) -> Result<TlsConnector, WireError> {
    let mut roots = rustls::RootCertStore::empty();
    for c in certs(ca)? {
        roots
            .add(c)
            .map_err(|e| WireError::Tls(format!("{}: {e}", ca.display())))?;
    }
    let config = rustls::ClientConfig::builder_with_provider(provider())
        .with_safe_default_protocol_versions()
        .map_err(|e| WireError::Tls(e.to_string()))?
        .with_root_certificates(roots)
        .with_no_client_auth();
    Ok(TlsConnector::from(Arc::new(config)))
}

/// The name a slave checks the master's certificate against.
pub fn server_name(host: &str) -> Result<pki_types::ServerName<'static>, WireError> {
    pki_types::ServerName::try_from(host.to_owned())
        .map_err(|e| WireError::Tls(format!("{host:?} is not a valid server name: {e}")))
}

/// A self-signed certificate and key (PEM) for the given host names and addresses: the
/// master uses both, slaves trust the certificate (`brewster tls-cert`).
pub fn self_signed(names: &[String]) -> Result<(String, String), WireError> {
    let ck = rcgen::generate_simple_self_signed(names.to_vec())
        .map_err(|e| WireError::Tls(e.to_string()))?;
    Ok((ck.cert.pem(), ck.key_pair.serialize_pem()))
}

/// True when the address is on this machine's loopback (127.0.0.0/8, ::1).
pub fn is_loopback(addr: &SocketAddr) -> bool {
    match addr.ip() {
        IpAddr::V4(a) => a.is_loopback(),
        IpAddr::V6(a) => a.is_loopback() || a.to_ipv4_mapped().is_some_and(|v| v.is_loopback()),
    }
}
