//! Write a few encoded messages as the wire fuzzer's seed corpus:
//! `cargo run -p brewster-protocol --example wire_seeds -- fuzz/corpus/wire`.
use brewster_protocol::{encode, rows, Compressed, Message, SlaveInfo, Voxels};

fn main() {
    let dir = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "fuzz/corpus/wire".into());
    std::fs::create_dir_all(&dir).expect("corpus directory");
    let info = SlaveInfo {
        host: "seed".into(),
        threads: 2,
        memory_bytes: 1 << 30,
    };
    let messages = [
        Message::Hello {
            version: brewster_protocol::VERSION,
            info,
            nonce: [7; 32],
        },
        Message::Challenge {
            nonce: [1; 32],
            proof: [2; 32],
        },
        Message::Proof { mac: [3; 32] },
        Message::Welcome { slave: 4 },
        Message::Heartbeat,
        Message::Slices {
            volume: 1,
            layer: 0,
            slices: vec![(3, Compressed::new(&Voxels::U8(vec![0, 1, 2, 3])))],
        },
        Message::Drop {
            volume: 1,
            slices: vec![1, 2],
        },
        Message::Rows {
            job: 9,
            y0: 0,
            rows: 1,
            data: rows::pack_rows(&[[0.5, 0.25, 1.0]; 4], &[1.0; 4], &[3.0; 4], &[7; 4]),
        },
        Message::Cancel { job: 9 },
        Message::Failed {
            job: 9,
            message: "x".into(),
        },
    ];
    for (i, m) in messages.iter().enumerate() {
        let b = encode(m).expect("encode");
        std::fs::write(format!("{dir}/{i:02}-{}", m.kind()), &b).expect("write seed");
    }
}
