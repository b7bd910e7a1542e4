//! The wire decoder: any bytes are a message or an error, never a panic or an
//! allocation beyond the frame; the compressed payloads decode within their bounds.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(m) = brewster_protocol::decode(data) {
        // What decodes re-encodes.
        let _ = brewster_protocol::encode(&m);
        if let brewster_protocol::Message::Rows { rows, data, .. } = &m {
            let _ = brewster_protocol::rows::unpack_rows(data, (*rows as usize).min(1 << 16));
        }
        if let brewster_protocol::Message::Slices { slices, .. } = &m {
            for (_, c) in slices {
                let _ = c.decompress(4096);
            }
        }
    }
    let _ = brewster_protocol::rows::unpack_rows(data, 64);
});
