//! `mars serve` under a flood of slow connections from one address, with
//! the 1,024-descriptor limit many machines give a process: the sockets it
//! holds open beyond its per-address limit are closed at once, the rest once
//! the header-read timeout passes, and meanwhile a caregiver signing in from
//! another address, pressing stop, and the robot's next poll are all served.

use super::serve::{Caregiver, add_robot, start_from, temp_db};
use std::io::{ErrorKind, Read, Write};
use std::net::{IpAddr, SocketAddr, TcpStream};
use std::process::Command;
use std::time::{Duration, Instant};

/// Sockets the flood opens, more than the server may open files.
const FLOOD: usize = 1_100;
/// The descriptor limit the server runs under.
const NOFILE: u32 = 1_024;

/// Whether the server has closed `s` (without blocking).
fn closed(mut s: &TcpStream) -> bool {
    let mut byte = [0u8; 1];
    match s.read(&mut byte) {
        Ok(0) => true,
        // A 408 or any answer still means the server gave up on it.
        Ok(_) => true,
        Err(e) if e.kind() == ErrorKind::WouldBlock => false,
        Err(_) => true,
    }
}

#[test]
fn slow_header_sockets_from_one_address_leave_room_for_a_caregiver_and_a_robot() {
    let (_dir, db) = temp_db("flood");
    let (robot, token) = add_robot(&db, "r1");

    // The limits come from the environment, so that a server without them
    // runs this test too (and fails it).
    let mut shell = Command::new("sh");
    shell.args([
        "-c",
        &format!("ulimit -n {NOFILE} && exec \"$0\" \"$@\""),
        env!("CARGO_BIN_EXE_mars"),
    ]);
    let (mut child, addr) = start_from(shell, &db, &[], &[("MARS_HEADER_TIMEOUT_S", "2")]);
    let server: SocketAddr = addr.parse().expect("address");

    // The flood: each socket sends half a request's headers and stalls.
    let mut held = Vec::with_capacity(FLOOD);
    for _ in 0..FLOOD {
        let Ok(mut s) = TcpStream::connect_timeout(&server, Duration::from_secs(2)) else {
            continue;
        };
        let _ = s.write_all(b"GET /sign-in HTTP/1.1\r\nHost: 127.0.0.1\r\n");
        held.push(s);
    }

    // Another address of this machine: a caregiver signs in and stops the robot.
    let caregiver_ip: IpAddr = "127.0.0.2".parse().expect("ip");
    let carol = Caregiver::login_from(&addr, &db, Some(caregiver_ip));
    let stopped = carol.post(
        &format!("/robots/{robot}/stop"),
        "{}".into(),
        "application/json",
    );
    assert_eq!(stopped["stopped"], robot);

    // A third: the robot's poll is answered, and it hears of the stop.
    let robot_http = reqwest::blocking::Client::builder()
        .timeout(Duration::from_secs(30))
        .local_address("127.0.0.3".parse::<IpAddr>().expect("ip"))
        .build()
        .expect("client");
    let lease = robot_http
        .post(format!("http://{addr}/api/v1/robot/lease"))
        .bearer_auth(&token)
        .send()
        .expect("the robot's poll is answered");
    assert_eq!(lease.status(), 423, "the robot is under an emergency stop");

    // Beyond the per-address limit (256 by default) the flood's sockets
    // were closed as they came.
    for s in &held {
        s.set_nonblocking(true).expect("nonblocking");
    }
    let open = held.iter().filter(|s| !closed(s)).count();
    assert!(
        open <= 256,
        "{open} of the flood's {} sockets are still open",
        held.len()
    );
    assert!(open > 0, "the first sockets of the flood were admitted");

    // The rest are closed once the header-read timeout passes.
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut open = open;
    while open > 0 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(250));
        open = held.iter().filter(|s| !closed(s)).count();
    }
    assert_eq!(open, 0, "sockets still open after the 2 s header timeout");
    let _ = child.kill();
    let _ = child.wait();
}
