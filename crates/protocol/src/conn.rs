//! Frames on a byte stream: a 4-byte big-endian length, then a bincode [`Message`]. The
//! codec refuses lengths above [`MAX_FRAME`] before reading the body, and bincode
//! decodes under a limit of the frame's own length, so a hostile length or a garbled
//! body costs at most one frame of memory and closes only that connection.

use crate::{Message, WireError, MAX_FRAME};
use bincode::Options;
use futures_util::stream::{SplitSink, SplitStream};
use futures_util::{SinkExt, StreamExt};
use tokio::io::{AsyncRead, AsyncWrite};
use tokio_util::codec::{Framed, LengthDelimitedCodec};

/// A byte stream the farm talks over: TCP, or TLS over TCP.
pub trait Io: AsyncRead + AsyncWrite + Unpin + Send {}
impl<T: AsyncRead + AsyncWrite + Unpin + Send> Io for T {}

type Inner = Framed<Box<dyn Io>, LengthDelimitedCodec>;

/// A framed connection carrying [`Message`]s.
pub struct Conn {
    inner: Inner,
}

/// The sending half of a split [`Conn`].
pub struct Sender {
    inner: SplitSink<Inner, bytes::Bytes>,
}

/// The receiving half of a split [`Conn`].
pub struct Receiver {
    inner: SplitStream<Inner>,
}

fn codec() -> LengthDelimitedCodec {
    LengthDelimitedCodec::builder()
        .length_field_length(4)
        .max_frame_length(MAX_FRAME)
        .new_codec()
}

fn options(limit: usize) -> impl Options {
    bincode::DefaultOptions::new()
        .with_fixint_encoding()
        .reject_trailing_bytes()
        .with_limit(limit as u64)
}

/// Encode a message as one frame's body.
pub fn encode(m: &Message) -> Result<bytes::Bytes, WireError> {
    let v = options(MAX_FRAME).serialize(m).map_err(|e| match *e {
        bincode::ErrorKind::SizeLimit => WireError::TooBig(MAX_FRAME + 1),
        e => WireError::Decode(e.to_string()),
    })?;
    Ok(bytes::Bytes::from(v))
}

/// Decode one frame's body; never allocates more than the body's length allows.
pub fn decode(body: &[u8]) -> Result<Message, WireError> {
    options(body.len())
        .deserialize(body)
        .map_err(|e| WireError::Decode(e.to_string()))
}

fn frame_error(e: std::io::Error) -> WireError {
    if e.kind() == std::io::ErrorKind::InvalidData {
        WireError::Decode(format!("frame rejected: {e}"))
    } else {
        WireError::Io(e)
    }
}

impl Conn {
    /// Frame a stream.
    pub fn new(io: Box<dyn Io>) -> Conn {
        Conn {
            inner: Framed::new(io, codec()),
        }
    }

    /// Send one message; returns the bytes written (frame header included).
    pub async fn send(&mut self, m: &Message) -> Result<usize, WireError> {
        let b = encode(m)?;
        let n = b.len() + 4;
        self.inner.send(b).await.map_err(frame_error)?;
        Ok(n)
    }

    /// Receive one message and its size on the wire; `Closed` at the end of the stream.
    pub async fn recv(&mut self) -> Result<(Message, usize), WireError> {
        match self.inner.next().await {
            Some(Ok(b)) => Ok((decode(&b)?, b.len() + 4)),
            Some(Err(e)) => Err(frame_error(e)),
            None => Err(WireError::Closed),
        }
    }

    /// Receive with a deadline.
    pub async fn recv_within(
        &mut self,
        limit: std::time::Duration,
    ) -> Result<(Message, usize), WireError> {
        tokio::time::timeout(limit, self.recv())
            .await
            .map_err(|_| WireError::Timeout(limit))?
    }

    /// Split into halves that can be used from two tasks.
    pub fn split(self) -> (Sender, Receiver) {
        let (s, r) = self.inner.split();
        (Sender { inner: s }, Receiver { inner: r })
    }
}

impl Sender {
    /// Send one message; returns the bytes written.
    pub async fn send(&mut self, m: &Message) -> Result<usize, WireError> {
        let b = encode(m)?;
        let n = b.len() + 4;
        self.inner.send(b).await.map_err(frame_error)?;
        Ok(n)
    }

    /// Send an already encoded message.
    pub async fn send_encoded(&mut self, b: bytes::Bytes) -> Result<usize, WireError> {
        let n = b.len() + 4;
        self.inner.send(b).await.map_err(frame_error)?;
        Ok(n)
    }
}

impl Receiver {
    /// Receive one message and its size on the wire.
    pub async fn recv(&mut self) -> Result<(Message, usize), WireError> {
        match self.inner.next().await {
            Some(Ok(b)) => Ok((decode(&b)?, b.len() + 4)),
            Some(Err(e)) => Err(frame_error(e)),
            None => Err(WireError::Closed),
        }
    }
}
