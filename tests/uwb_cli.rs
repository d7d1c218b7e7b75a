//! `rangedock uwb` against a real pseudo-terminal: what an integrator sees when wiring a tag.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::io::{Read, Write};

use serialport::SerialPort;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// The vendor's NodeFrame2 test vector (uwb.md §1.6 (a)): tag 1 ranging anchors 0..3 at
/// 3.179, 5.548, 6.728 and 4.651 m.
const NODE_FRAME2: &str =
    "55 04 ac 00 02 01 ba 66 1d 00 06 09 ff de 0a 00 df ff ff e8 03 00 fa ff ff 1a 00 00
00 00 00 c0 12 00 00 00 00 00 00 00 27 ac e2 3c 56 ed 1c 3c d2 70 3b bd 32 57 66 3e
3b cb 1b 41 93 70 61 bd 25 b2 6b 41 a1 22 6c 41 da da 6b 41 6d 23 e9 23 70 dd db f7
30 3f 5f d6 31 3f ba 81 1e 3e 47 69 e2 bd 91 9b 40 40 c5 23 00 00 40 40 5c d5 1c 00
00 00 1d 00 6d 13 04 01 00 6b 0c 00 b1 9f a6 66 1d 00 16 45 01 01 ac 15 00 b4 a1 a6
66 1d 00 d3 01 01 02 48 1a 00 ca 9f a6 66 1d 00 38 ba 01 03 2b 12 00 c6 a0 a6 66 1d
00 64 40 25";

fn frame() -> Vec<u8> {
    NODE_FRAME2
        .split_whitespace()
        .map(|h| u8::from_str_radix(h, 16).unwrap())
        .collect()
}

#[test]
fn monitor_prints_live_ranges_per_peer_from_a_pty() {
    let (mut master, slave) = serialport::TTYPort::pair().unwrap();
    let slave_path = slave.name().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_rangedock"))
        .args(["uwb", "--protocol", "nlink", "--duration-s", "3", "--port"])
        .arg(&slave_path)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Garbage first, then frames at ~20 Hz until the monitor exits.
    let done = Arc::new(AtomicBool::new(false));
    let writer = {
        let done = Arc::clone(&done);
        std::thread::spawn(move || {
            let _ = master.write_all(&[0x55, 0x04, 0xff, 0x00, 0x13, 0x37]);
            let bytes = frame();
            while !done.load(Ordering::Relaxed) {
                if master.write_all(&bytes).is_err() {
                    break;
                }
                std::thread::sleep(std::time::Duration::from_millis(50));
            }
            drop(slave);
        })
    };
    let mut stdout = String::new();
    child
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut stdout)
        .unwrap();
    let status = child.wait().unwrap();
    done.store(true, Ordering::Relaxed);
    writer.join().unwrap();
    assert!(status.success(), "{stdout}");
    for range in ["3.179", "5.548", "6.728", "4.651"] {
        assert!(
            stdout.contains(range),
            "range {range} missing from:\n{stdout}"
        );
    }
    assert!(stdout.contains("rate_hz"), "{stdout}");
}

#[test]
fn monitor_rejects_an_unknown_protocol() {
    let out = Command::new(env!("CARGO_BIN_EXE_rangedock"))
        .args(["uwb", "--port", "/dev/null", "--protocol", "morse"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8(out.stderr).unwrap().contains("morse"));
}
