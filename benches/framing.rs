//! Datagram framing throughput (MB/s) on the inputs that matter: random bytes, MAVLink start
//! bytes only (0xFE, 0xFD), and a stream of valid frames. All three must cost about the same per
//! byte: the reader is linear in its input whatever the input holds.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};

use chadc_sitl::link::codec::{Encoder, RxCounts, decode_datagram_counted};
use mavlink::dialects::common::*;

const LEN: usize = 65_000;

fn random_bytes(n: usize) -> Vec<u8> {
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    (0..n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 24) as u8
        })
        .collect()
}

/// Datagrams of whole frames, ~1 400 bytes each (a frame never straddles two), `n` bytes in all.
fn valid_frames(n: usize) -> Vec<Vec<u8>> {
    let mut enc = Encoder::new(255, 190);
    let mut out = Vec::new();
    let mut total = 0;
    let mut v = Vec::with_capacity(1_700);
    let msgs = [
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        }),
        MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: 123,
            roll: 0.1,
            pitch: -0.2,
            yaw: 0.3,
            rollspeed: 0.01,
            pitchspeed: 0.02,
            yawspeed: 0.03,
        }),
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: 1.0,
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            target_system: 1,
            target_component: 1,
            ..COMMAND_LONG_DATA::DEFAULT
        }),
    ];
    let mut k = 0;
    while total < n {
        total += enc.encode(&msgs[k % msgs.len()], &mut v);
        k += 1;
        if v.len() >= 1_400 {
            out.push(std::mem::take(&mut v));
        }
    }
    out.push(v);
    out
}

fn benches(c: &mut Criterion) {
    // The hostile inputs as single 65 kB datagrams (as the attack sends them).
    let inputs: [(&str, Vec<Vec<u8>>); 4] = [
        ("random", vec![random_bytes(LEN)]),
        ("start_bytes_fe", vec![vec![0xFE; LEN]]),
        ("start_bytes_fd", vec![vec![0xFD; LEN]]),
        ("valid_frames", valid_frames(LEN)),
    ];
    let mut g = c.benchmark_group("framing_65kB");
    for (name, data) in &inputs {
        let bytes: usize = data.iter().map(Vec::len).sum();
        g.throughput(Throughput::Bytes(bytes as u64));
        g.bench_function(*name, |b| {
            b.iter(|| {
                let mut counts = RxCounts::default();
                let mut n = 0usize;
                for chunk in data {
                    decode_datagram_counted(chunk, &mut counts, |_| n += 1);
                }
                std::hint::black_box((n, counts));
            })
        });
    }
    g.finish();
}

criterion_group!(framing, benches);
criterion_main!(framing);
