//! The network side: the accept loop, one task per slave connection that turns its
//! frames into scheduler events and sends what the scheduler queues.

use super::*;

pub(super) fn encode(m: &Message) -> Result<bytes::Bytes, FarmError> {
    Ok(brewster_protocol::encode(m)?)
}

pub(super) static NEXT_SLAVE: AtomicU32 = AtomicU32::new(1);

/// Messages queued for one slave's writer at most (each up to about
/// [`CHUNK_BYTES`]): the scheduler waits while a slave's queue is full, so shipping goes
/// no faster than the slave's link takes it and the master's memory stays bounded.
pub(super) const SEND_QUEUE: usize = 16;

pub(super) async fn accept_loop(
    listener: tokio::net::TcpListener,
    acceptor: Option<tls::TlsAcceptor>,
    token: Arc<[u8]>,
    events: mpsc::Sender<Event>,
    heartbeat: Duration,
) {
    let mut backoff = Backoff::default();
    loop {
        let (sock, peer) = match listener.accept().await {
            Ok(x) => {
                backoff.succeeded();
                x
            }
            Err(e) => {
                // (Out of file descriptors, say: accepting again at once would spin.)
                let wait = backoff.failed();
                tracing::warn!(error = %e, ?wait, "accept failed; waiting before the next");
                tokio::time::sleep(wait).await;
                continue;
            }
        };
        let _ = sock.set_nodelay(true);
        let (acceptor, token, events) = (acceptor.clone(), token.clone(), events.clone());
        tokio::spawn(async move {
            if let Err(e) = serve(sock, peer, acceptor, token, events, heartbeat).await {
                tracing::warn!(%peer, error = %e, "connection refused or closed");
            }
        });
    }
}

pub(super) async fn serve(
    sock: tokio::net::TcpStream,
    peer: SocketAddr,
    acceptor: Option<tls::TlsAcceptor>,
    token: Arc<[u8]>,
    events: mpsc::Sender<Event>,
    heartbeat: Duration,
) -> Result<(), brewster_protocol::WireError> {
    let io: Box<dyn Io> = match acceptor {
        Some(a) => {
            let s = tokio::time::timeout(handshake::HANDSHAKE_TIMEOUT, a.accept(sock))
                .await
                .map_err(|_| brewster_protocol::WireError::Timeout(handshake::HANDSHAKE_TIMEOUT))?
                .map_err(|e| brewster_protocol::WireError::Tls(e.to_string()))?;
            Box::new(s)
        }
        None => Box::new(sock),
    };
    let mut conn = Conn::new(io);
    let info = handshake::admit(&mut conn, &token).await?;
    let id = NEXT_SLAVE.fetch_add(1, Ordering::Relaxed);
    conn.send(&Message::Welcome { slave: id }).await?;
    let (mut send, mut recv) = conn.split();
    let (tx, mut rx) = tmpsc::channel::<bytes::Bytes>(SEND_QUEUE);
    if events.send(Event::Joined { id, info, tx, peer }).is_err() {
        return Ok(());
    }
    // Writer: queued messages, and a heartbeat whenever the line has been quiet. A
    // message the slave does not take within the heartbeat timeout ends the connection
    // (a slave that stopped reading is as lost as one that went silent).
    let beat = (heartbeat / 4).max(Duration::from_millis(50));
    let writer = tokio::spawn(async move {
        let hb = match brewster_protocol::encode(&Message::Heartbeat) {
            Ok(b) => b,
            Err(_) => return,
        };
        loop {
            let b = tokio::select! {
                m = rx.recv() => match m {
                    Some(b) => b,
                    None => return,
                },
                _ = tokio::time::sleep(beat) => hb.clone(),
            };
            match tokio::time::timeout(heartbeat, send.send_encoded(b)).await {
                Ok(Ok(_)) => {}
                _ => return,
            }
        }
    });
    let reader = async {
        loop {
            match recv.recv().await {
                Ok((msg, _)) => {
                    if events.send(Event::Msg { id, msg }).is_err() {
                        break "master stopped".to_string();
                    }
                }
                Err(e) => break e.to_string(),
            }
        }
    };
    // The writer ends when the scheduler drops the slave (lost, or a protocol
    // violation): then the reader is dropped too, and the socket closes.
    let mut writer = writer;
    let reason = tokio::select! {
        r = reader => {
            writer.abort();
            r
        }
        _ = &mut writer => "dropped by the master".to_string(),
    };
    let _ = events.send(Event::Lost { id, reason });
    Ok(())
}

/// How long the accept loop waits after a failed accept: 10 ms, doubling with each failure
/// in a row up to one second, back to 10 ms after a success.
#[derive(Debug, Default)]
pub(super) struct Backoff {
    failures: u32,
}

impl Backoff {
    /// A failure: the wait before trying again.
    pub(super) fn failed(&mut self) -> Duration {
        self.failures = self.failures.saturating_add(1);
        Duration::from_millis(10u64 << (self.failures - 1).min(7)).min(Duration::from_secs(1))
    }

    /// A success: the next failure waits the shortest time again.
    pub(super) fn succeeded(&mut self) {
        self.failures = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::Backoff;
    use std::time::Duration;

    #[test]
    fn accept_failures_back_off_doubling_to_a_second_and_reset_on_success() {
        let mut b = Backoff::default();
        let ms: Vec<u128> = (0..10).map(|_| b.failed().as_millis()).collect();
        assert_eq!(ms, [10, 20, 40, 80, 160, 320, 640, 1000, 1000, 1000]);
        b.succeeded();
        assert_eq!(b.failed(), Duration::from_millis(10));
    }
}
