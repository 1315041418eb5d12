//! Mutated RTPS on the live nodes' ports while the whole cell runs (issue 15, "on the wire"):
//! the datagrams captured between the cell and rclpy (`fuzz/corpus/rtps_messages`, written by
//! `scripts/fuzz-capture.sh`) are mutated and sent from 127.0.0.1 to the nodes' unicast ports
//! (those their readers announce, and the whole port range of the domain) and to the domain's
//! multicast ports. Mutated: submessage lengths, DATA_FRAG's fragment numbers, sizes and sample
//! size, sequence numbers (DATA, HEARTBEAT, GAP, ACKNACK), parameter lists of discovery data,
//! GUIDs, and bytes at random, with truncations.
//!
//! Two phases on one running cell. First as a stranger (40 s): the cell must keep commanding in
//! every second, and after. Then spoofed (20 s): many datagrams carry the GUID prefix of a live
//! participant and the entity ids of a live writer and reader, as this test's own participant
//! discovered them, so they reach a matched reader's state (sequence numbers, fragment
//! reassembly, heartbeats and gaps), not only the parser. RTPS has no authentication, so a
//! forged HEARTBEAT of a live writer desynchronises its readers and the cell may stop (the
//! README's trust boundary); what must hold there is that no node dies, loses a RustDDS thread
//! or grows past 1 GB, and that every node goes on reporting on `/diagnostics` (it may stop its
//! work, never silently). The test's recorder, the witness, is no target of the spoofing.
//!
//! `EDGE_SERVO_WIRE_FUZZ_SECONDS` (default 40), `EDGE_SERVO_WIRE_FUZZ_SPOOF_SECONDS` (20) and
//! `EDGE_SERVO_WIRE_FUZZ_SEED` (default: from the clock, printed) for longer or repeated runs;
//! the rate is about 2000 datagrams a second.

mod common;

use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4, UdpSocket};
use std::time::{Duration, Instant};

use common::cell::{ns_now, recorded_cell, Cell, NODES};
use edge_servo::bag::BagReader;
use edge_servo::ros::msg::{DiagnosticArray, DiagnosticStatus};
use edge_servo::ros::topics::{cell_topic, COMMANDS, DESIRED_TRAJECTORY, DIAGNOSTICS, EDGE};
use ros2_client::dds::rustdds::RTPSEntity;

/// splitmix64: the mutations must replay from a printed seed; `rand`'s generators would do as
/// well, this keeps the test's stream fixed across rand versions.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    fn chance(&mut self, percent: u64) -> bool {
        self.next() % 100 < percent
    }
}

/// The builtin writers whose DATA carries the discovery payloads of the corpus (kind 0 to 3:
/// participant, publications, subscriptions, topics).
const BUILTIN_WRITERS: [[u8; 4]; 4] = [
    [0x00, 0x01, 0x00, 0xc2],
    [0x00, 0x00, 0x03, 0xc2],
    [0x00, 0x00, 0x04, 0xc2],
    [0x00, 0x00, 0x02, 0xc2],
];

/// A datagram with one little-endian DATA submessage of `payload` (with its encapsulation),
/// sequence number `sn`, from `writer` of participant `prefix` to `reader` (zeros: any).
fn data_datagram(
    prefix: [u8; 12],
    reader: [u8; 4],
    writer: [u8; 4],
    sn: i64,
    payload: &[u8],
) -> Vec<u8> {
    let mut d = b"RTPS\x02\x04\x01\x12".to_vec();
    d.extend_from_slice(&prefix);
    d.extend_from_slice(&[0x15, 0x05]); // DATA, E and D
    d.extend_from_slice(&((20 + payload.len()) as u16).to_le_bytes());
    d.extend_from_slice(&[0, 0, 16, 0]); // extraFlags, octetsToInlineQos
    d.extend_from_slice(&reader);
    d.extend_from_slice(&writer);
    d.extend_from_slice(&((sn >> 32) as i32).to_le_bytes());
    d.extend_from_slice(&(sn as u32).to_le_bytes());
    d.extend_from_slice(payload);
    d
}

/// The corpus as datagrams.
fn corpus() -> Vec<Vec<u8>> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus/rtps_messages");
    let mut out = Vec::new();
    for entry in std::fs::read_dir(&dir).unwrap() {
        let bytes = std::fs::read(entry.unwrap().path()).unwrap();
        let Some((&kind, rest)) = bytes.split_first() else {
            continue;
        };
        if kind < 4 {
            out.push(data_datagram(
                [7; 12],
                [0; 4],
                BUILTIN_WRITERS[kind as usize],
                1,
                rest,
            ));
        } else if rest.len() >= 20 && rest.starts_with(b"RTPS") {
            out.push(rest.to_vec());
        }
    }
    assert!(
        out.len() >= 40,
        "{}: {} datagrams",
        dir.display(),
        out.len()
    );
    out
}

/// A submessage of a datagram: (offset of its header, id, little endian, body start, body end).
fn submessages(d: &[u8]) -> Vec<(usize, u8, bool, usize, usize)> {
    let mut out = Vec::new();
    let mut off = 20;
    while off + 4 <= d.len() {
        let (id, le) = (d[off], d[off + 1] & 1 == 1);
        let raw = [d[off + 2], d[off + 3]];
        let len = if le {
            u16::from_le_bytes(raw)
        } else {
            u16::from_be_bytes(raw)
        } as usize;
        let start = off + 4;
        let end = if len == 0 {
            d.len()
        } else {
            (start + len).min(d.len())
        };
        out.push((off, id, le, start, end));
        if len == 0 {
            break;
        }
        off = start + len;
    }
    out
}

fn put(d: &mut [u8], at: usize, bytes: &[u8]) {
    if at + bytes.len() <= d.len() {
        d[at..at + bytes.len()].copy_from_slice(bytes);
    }
}

fn put_u32(d: &mut [u8], at: usize, v: u32, le: bool) {
    put(d, at, &if le { v.to_le_bytes() } else { v.to_be_bytes() });
}

/// A sequence number worth trying: around the live ones, far beyond them, or invalid.
fn sequence_number(rng: &mut Rng) -> (u32, u32) {
    match rng.below(6) {
        0 => (0, 0),
        1 => (0, rng.below(64) as u32),
        2 => (0, rng.next() as u32),
        3 => (0x7fff_ffff, 0xffff_ffff),
        4 => (0xffff_ffff, rng.next() as u32), // negative
        _ => (rng.next() as u32, rng.next() as u32),
    }
}

/// An endpoint: its GUID prefix and entity id.
type Endpoint = ([u8; 12], [u8; 4]);

/// The cell as this test's participant discovered it.
struct Live {
    /// (GUID prefix, entity id) of the cell's writers and readers.
    writers: Vec<([u8; 12], [u8; 4])>,
    readers: Vec<([u8; 12], [u8; 4], Vec<SocketAddrV4>)>,
    /// The topic of each writer and reader, by (GUID prefix, entity id).
    topics: Vec<(Endpoint, String)>,
    /// UDP ports to spray: the domain's whole range, from the port base.
    ports: Vec<u16>,
    multicast: Vec<SocketAddrV4>,
}

fn split(guid: [u8; 16]) -> ([u8; 12], [u8; 4]) {
    let mut prefix = [0; 12];
    prefix.copy_from_slice(&guid[..12]);
    let mut entity = [0; 4];
    entity.copy_from_slice(&guid[12..]);
    (prefix, entity)
}

fn mutate(rng: &mut Rng, seed: &[u8], live: &Live, spoof: bool) -> (Vec<u8>, SocketAddrV4) {
    let mut d = seed.to_vec();
    let localhost = |port| SocketAddrV4::new(Ipv4Addr::LOCALHOST, port);
    let mut to = localhost(live.ports[rng.below(live.ports.len())]);
    // Spoofed: from a live writer to a live reader's own port.
    if spoof && rng.chance(60) && !live.writers.is_empty() && !live.readers.is_empty() {
        let (wp, we) = live.writers[rng.below(live.writers.len())];
        let (rp, re, addrs) = &live.readers[rng.below(live.readers.len())];
        let acknack = submessages(&d).iter().any(|s| s.1 == 0x06);
        put(&mut d, 8, if acknack { rp } else { &wp });
        for (_, id, _, body, _) in submessages(&d) {
            let reader = if rng.chance(50) { *re } else { [0; 4] };
            match id {
                // DATA, DATA_FRAG: readerId at +4, writerId at +8.
                0x15 | 0x16 => {
                    put(&mut d, body + 4, &reader);
                    put(&mut d, body + 8, &we);
                }
                // HEARTBEAT, GAP, ACKNACK: readerId, then writerId.
                0x06..=0x08 => {
                    put(&mut d, body, &reader);
                    put(&mut d, body + 4, &we);
                }
                _ => {}
            }
        }
        if let Some(a) = addrs.get(rng.below(addrs.len())) {
            to = localhost(a.port());
        }
    } else if rng.chance(25) {
        to = live.multicast[rng.below(live.multicast.len())];
    }
    for _ in 0..1 + rng.below(3) {
        let subs = submessages(&d);
        let Some(&(off, id, le, body, end)) = subs.get(rng.below(subs.len())) else {
            break;
        };
        match rng.below(7) {
            // The submessage's length.
            0 => {
                let len = (end - body) as i64;
                let new = match rng.below(4) {
                    0 => 0,
                    1 => 0xffff,
                    2 => (len + rng.below(17) as i64 - 8).clamp(0, 0xffff),
                    _ => rng.below(0x10000) as i64,
                } as u16;
                put(
                    &mut d,
                    off + 2,
                    &if le {
                        new.to_le_bytes()
                    } else {
                        new.to_be_bytes()
                    },
                );
            }
            // DATA_FRAG: fragment number, fragments in it, fragment size, sample size.
            1 if id == 0x16 => {
                let at = body + 20;
                match rng.below(4) {
                    0 => put_u32(
                        &mut d,
                        at,
                        [0, 1, u32::MAX, rng.next() as u32][rng.below(4)],
                        le,
                    ),
                    1 => put(&mut d, at + 4, &[rng.next() as u8, rng.next() as u8]),
                    2 => put(
                        &mut d,
                        at + 6,
                        &[[0, 0], [1, 0], [0xff, 0xff]][rng.below(3)],
                    ),
                    _ => put_u32(
                        &mut d,
                        at + 8,
                        [0, 1, u32::MAX, rng.next() as u32][rng.below(4)],
                        le,
                    ),
                }
            }
            // Sequence numbers: DATA's and DATA_FRAG's writerSN, HEARTBEAT's first and last,
            // GAP's start and list base, ACKNACK's bitmap base.
            2 => {
                let at = match id {
                    0x15 | 0x16 => body + 12,
                    0x06..=0x08 => body + 8 + 8 * rng.below(2),
                    _ => body + 4 * rng.below(4),
                };
                let (high, low) = sequence_number(rng);
                put_u32(&mut d, at, high, le);
                put_u32(&mut d, at + 4, low, le);
            }
            // A parameter of a parameter list (discovery data, inline QoS): its id or length.
            3 if id == 0x15 && end > body + 28 => {
                let mut p = body + 24; // the payload's first parameter, after the encapsulation
                for _ in 0..rng.below(8) {
                    let len = u16::from_le_bytes([d[p + 2], d[p + 3]]) as usize;
                    if p + 4 + len + 4 > end {
                        break;
                    }
                    p += 4 + len;
                }
                let field = if rng.chance(50) { p } else { p + 2 };
                put(&mut d, field, &[rng.next() as u8, rng.next() as u8]);
            }
            // GUIDs: the header's prefix, or an entity id.
            4 => {
                let at = if rng.chance(50) {
                    8 + rng.below(12)
                } else {
                    body + 4 * rng.below(3)
                };
                put(&mut d, at, &[rng.next() as u8]);
            }
            // Truncated, or something appended.
            5 => {
                if rng.chance(50) {
                    d.truncate(rng.below(d.len() + 1));
                } else {
                    d.extend((0..rng.below(64)).map(|_| rng.next() as u8));
                }
            }
            // Bytes at random.
            _ => {
                for _ in 0..1 + rng.below(8) {
                    let at = rng.below(d.len());
                    d[at] = rng.next() as u8;
                }
            }
        }
    }
    (d, to)
}

/// The cell's endpoints, as a participant of our own discovers them (kept: dropping it would
/// leave the graph); neither its own nor those of the participants `exclude` names.
fn discover(domain: u16, exclude: &[[u8; 16]]) -> (ros2_client::dds::Context, Live) {
    let ctx = common::cell::dds_domain(domain).context().unwrap();
    let participant = ctx.domain_participant();
    let mut other: Vec<[u8; 12]> = exclude.iter().map(|g| split(*g).0).collect();
    other.push(split(participant.guid().to_bytes()).0);
    let mut live = Live {
        writers: Vec::new(),
        readers: Vec::new(),
        topics: Vec::new(),
        ports: (0..60).map(|p| 7400 + 250 * domain + p).collect(),
        multicast: [0, 1]
            .iter()
            .map(|p| SocketAddrV4::new(Ipv4Addr::new(239, 255, 0, 1), 7400 + 250 * domain + p))
            .collect(),
    };
    let started = Instant::now();
    while started.elapsed() < Duration::from_secs(10) {
        live.writers = participant
            .discovered_writers()
            .iter()
            .map(|w| split(w.writer_proxy.remote_writer_guid.to_bytes()))
            .filter(|(p, _)| !other.contains(p))
            .collect();
        live.readers = participant
            .discovered_readers()
            .iter()
            .map(|r| {
                let (p, e) = split(r.reader_proxy.remote_reader_guid.to_bytes());
                let addrs = r
                    .reader_proxy
                    .unicast_locator_list
                    .iter()
                    .filter_map(|l| match SocketAddr::from(*l) {
                        SocketAddr::V4(a) if a.port() != 0 => Some(a),
                        _ => None,
                    })
                    .collect();
                (p, e, addrs)
            })
            .filter(|(p, _, _)| !other.contains(p))
            .collect();
        if live.writers.len() >= 8 && live.readers.len() >= 8 {
            let writers = participant.discovered_writers();
            let readers = participant.discovered_readers();
            live.topics = writers
                .iter()
                .map(|w| {
                    let guid = w.writer_proxy.remote_writer_guid.to_bytes();
                    (split(guid), w.publication_topic_data.topic_name.clone())
                })
                .chain(readers.iter().map(|r| {
                    let guid = r.reader_proxy.remote_reader_guid.to_bytes();
                    (split(guid), r.subscription_topic_data.topic_name().clone())
                }))
                .collect();
            break;
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    println!(
        "discovered {} writers and {} readers of the cell",
        live.writers.len(),
        live.readers.len()
    );
    assert!(
        live.writers.len() >= 8 && live.readers.len() >= 8,
        "too little of the cell discovered"
    );
    (ctx, live)
}

/// Every node's peak memory below `limit_mb`: a node's own is 30 to 200 MB; a fragment claiming
/// a 4 GiB sample once made RustDDS allocate it, and a HEARTBEAT's range 8 GiB
/// (patches/rustdds/README.md).
fn check_peak_memory(cell: &Cell, limit_mb: u64, what: &str) {
    for node in NODES {
        let status = std::fs::read_to_string(format!("/proc/{}/status", cell.pid(node))).unwrap();
        let peak_kb: u64 = status
            .lines()
            .find_map(|l| l.strip_prefix("VmHWM:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            .unwrap();
        println!("{node}: peak resident {} MB", peak_kb / 1024);
        assert!(
            peak_kb < limit_mb * 1024,
            "{node} peaked at {} MB ({what})",
            peak_kb / 1024
        );
    }
}

/// The nodes with no status on `/diagnostics` in the bag `dir/bag` in the `seconds` before
/// `end` [ns since the epoch]: a node reports every second, so one that did not is stuck or
/// gone (its loop stands still: a forged sequence number once did that, patches/rustdds).
fn silent_nodes(dir: &tempfile::TempDir, end: u64, seconds: u64) -> Vec<&'static str> {
    let reader = BagReader::open(dir.path().join("bag")).unwrap();
    let mut heard = Vec::new();
    for m in reader.messages() {
        let m = m.unwrap();
        if m.topic.name == DIAGNOSTICS && m.log_time_ns + seconds * 1_000_000_000 > end {
            heard.extend(
                m.decode::<DiagnosticArray>()
                    .unwrap()
                    .status
                    .into_iter()
                    .map(|s| s.name),
            );
        }
    }
    NODES
        .iter()
        .copied()
        .filter(|n| !heard.iter().any(|h| h == n))
        .collect()
}

/// A datagram of one little-endian submessage `id` with `body`, from `prefix`.
fn datagram(prefix: &[u8; 12], id: u8, flags: u8, body: &[u8]) -> Vec<u8> {
    let mut d = b"RTPS\x02\x04\x01\x12".to_vec();
    d.extend_from_slice(prefix);
    d.extend_from_slice(&[id, flags | 1]);
    d.extend_from_slice(&(body.len() as u16).to_le_bytes());
    d.extend_from_slice(body);
    d
}

fn sn(high: u32, low: u32) -> [u8; 8] {
    let mut b = [0; 8];
    b[..4].copy_from_slice(&high.to_le_bytes());
    b[4..].copy_from_slice(&low.to_le_bytes());
    b
}

/// The claims the wire fuzzer found, each from every live writer to every live reader: a
/// DATA_FRAG of a 4 GiB sample (for 20 sequence numbers), a HEARTBEAT of sequence numbers 1
/// to 2^63 - 1, and a GAP from beyond what was received to the last sequence number. Before
/// the fixes in patches/rustdds the first made the reader allocate 4 GiB per sequence number
/// and the second 8 GiB (the kernel ended the node), the third grew a map without bound.
/// Then, from every live reader to every live writer, NACK_FRAGs asking for fragment 0 and
/// for the fragments 2^32 - 256 to 2^32 - 1 of sequence numbers 1 to 2^20: the writer grew
/// a bit vector to the claimed fragment number (512 MiB per sequence number) and fragment 0
/// underflowed and panicked its event loop.
#[test]
fn claims_of_huge_samples_and_ranges_cost_a_node_nothing() {
    let (mut cell, recorder, dir) = recorded_cell(&[
        *cell_topic(COMMANDS).unwrap(),
        *cell_topic(DIAGNOSTICS).unwrap(),
    ]);
    let (ctx, live) = discover(cell.domain, &[]);
    let threads: Vec<Vec<String>> = NODES.iter().map(|n| cell.threads(n)).collect();
    let socket = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0)).unwrap();
    let mut sent = 0;
    for (wp, we) in &live.writers {
        for (_, re, addrs) in &live.readers {
            let Some(to) = addrs.first() else { continue };
            let to = SocketAddrV4::new(Ipv4Addr::LOCALHOST, to.port());
            let mut messages = Vec::new();
            for k in 0..20u32 {
                let mut body = vec![0, 0, 28, 0];
                body.extend_from_slice(re);
                body.extend_from_slice(we);
                body.extend_from_slice(&sn(0, 1_000_000 + k));
                body.extend_from_slice(&1u32.to_le_bytes()); // fragmentStartingNum
                body.extend_from_slice(&1u16.to_le_bytes()); // fragmentsInSubmessage
                body.extend_from_slice(&1024u16.to_le_bytes()); // fragmentSize
                body.extend_from_slice(&4_191_795_888u32.to_le_bytes()); // sampleSize
                body.extend_from_slice(&[0x5a; 1024]);
                messages.push(datagram(wp, 0x16, 0, &body));
            }
            let mut heartbeat = re.to_vec();
            heartbeat.extend_from_slice(we);
            heartbeat.extend_from_slice(&sn(0, 1));
            heartbeat.extend_from_slice(&sn(0x7fff_ffff, 0xffff_ffff));
            heartbeat.extend_from_slice(&0x7fff_fff0u32.to_le_bytes());
            messages.push(datagram(wp, 0x07, 0, &heartbeat));
            let mut gap = re.to_vec();
            gap.extend_from_slice(we);
            gap.extend_from_slice(&sn(0, 2_000_000));
            gap.extend_from_slice(&sn(0x7fff_ffff, 0xffff_ffff));
            gap.extend_from_slice(&0u32.to_le_bytes()); // numBits
            messages.push(datagram(wp, 0x08, 0, &gap));
            for m in messages {
                socket.send_to(&m, to).unwrap();
                sent += 1;
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    // Each writer where its participant listens, which is where its readers do.
    let writers: Vec<_> = live
        .writers
        .iter()
        .filter_map(|(wp, we)| {
            let (_, _, a) = live
                .readers
                .iter()
                .find(|(p, _, a)| p == wp && !a.is_empty())?;
            Some((we, SocketAddrV4::new(Ipv4Addr::LOCALHOST, a[0].port())))
        })
        .collect();
    let mut count = 1u32;
    for (rp, re, _) in &live.readers {
        for &(we, to) in &writers {
            for k in 0..=20 {
                for (base, bits) in [(0u32, 1u32), (u32::MAX - 255, 256)] {
                    let mut body = re.to_vec();
                    body.extend_from_slice(we);
                    body.extend_from_slice(&sn(0, 1 << k));
                    body.extend_from_slice(&base.to_le_bytes());
                    body.extend_from_slice(&bits.to_le_bytes());
                    for _ in 0..bits.div_ceil(32) {
                        body.extend_from_slice(&u32::MAX.to_le_bytes());
                    }
                    body.extend_from_slice(&count.to_le_bytes());
                    count += 1;
                    socket.send_to(&datagram(rp, 0x12, 0, &body), to).unwrap();
                    sent += 1;
                }
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    // Samples numbered beyond any writer's reach (above 2^62), to each reader of the cell's
    // reliable command path from the writers of its topic: one numbered 2^63 - 1, then 400 of
    // 60 kB from 2^62 + 1 on. Before the fix the reader kept them, withheld behind the numbers
    // missing before them; past 16 MiB its topic cache gave up on those, moved its marker
    // onto 2^63 - 1 and from there wrapped it to -2^63, and gave up forever, holding the
    // cache's lock: the node's loop stood still (found spoofed, impedance_trajectory on
    // /edge_servo/edge).
    let topic_of = |e: &Endpoint| {
        live.topics
            .iter()
            .find(|(g, _)| g == e)
            .map(|(_, t)| t.clone())
    };
    let mut payload = vec![0, 1, 0, 0];
    payload.resize(60_000, 0);
    let mut forged = 0;
    for (rp, re, addrs) in &live.readers {
        let Some(to) = addrs.first() else { continue };
        let to = SocketAddrV4::new(Ipv4Addr::LOCALHOST, to.port());
        let Some(topic) = topic_of(&(*rp, *re)) else {
            continue;
        };
        let command_path = [EDGE, DESIRED_TRAJECTORY, COMMANDS];
        if !command_path.iter().any(|t| topic == format!("rt{t}")) {
            continue;
        }
        for (wp, we) in live
            .writers
            .iter()
            .filter(|w| topic_of(w) == Some(topic.clone()))
        {
            let numbers = std::iter::once(i64::MAX).chain((1..=400).map(|k| (1i64 << 62) + k));
            for k in numbers {
                socket
                    .send_to(&data_datagram(*wp, *re, *we, k, &payload), to)
                    .unwrap();
                sent += 1;
                forged += 1;
                // The node's socket holds a few of them: paced, most arrive.
                std::thread::sleep(Duration::from_micros(300));
            }
        }
    }
    assert!(forged >= 401 * 3, "{forged} samples numbered beyond reach");
    println!("sent {sent} crafted datagrams");
    std::thread::sleep(Duration::from_secs(3));
    assert!(cell.exited().is_empty(), "{:?}", cell.exited());
    for (node, before) in NODES.iter().zip(&threads) {
        assert_eq!(
            &cell.threads(node),
            before,
            "{node}: {}",
            cell.log_tail(node)
        );
    }
    // Without the fixes: 700 MB each within these 3 s, and the run did not end.
    check_peak_memory(&cell, 400, "after the crafted claims");
    let end = ns_now();
    drop(ctx);
    let exits = cell.stop();
    recorder.finish().unwrap();
    let reader = BagReader::open(dir.path().join("bag")).unwrap();
    let after = reader
        .messages()
        .filter(|m| {
            m.as_ref()
                .is_ok_and(|m| m.topic.name == COMMANDS && m.log_time_ns + 1_000_000_000 > end)
        })
        .count();
    assert!(after > 60, "{after} commands in the last second");
    let silent = silent_nodes(&dir, end, 2);
    assert!(
        silent.is_empty(),
        "no diagnostics in the last 2 s from {silent:?}"
    );
    for (node, code) in exits {
        assert_eq!(code, Some(0), "{node} did not exit cleanly");
    }
}

#[test]
fn mutated_rtps_on_the_nodes_ports_stops_no_node_and_from_strangers_no_command() {
    let seconds: u64 = std::env::var("EDGE_SERVO_WIRE_FUZZ_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(40);
    let seed: u64 = std::env::var("EDGE_SERVO_WIRE_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(ns_now);
    let spoof_seconds: u64 = std::env::var("EDGE_SERVO_WIRE_FUZZ_SPOOF_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    println!(
        "seed {seed} (EDGE_SERVO_WIRE_FUZZ_SEED), {seconds} s as a stranger, {spoof_seconds} s \
         spoofed"
    );
    let corpus = corpus();
    let (mut cell, recorder, dir) = recorded_cell(&[
        *cell_topic(COMMANDS).unwrap(),
        *cell_topic(DIAGNOSTICS).unwrap(),
    ]);
    let domain = cell.domain;
    let bag = dir.path().join("bag");

    // The recorder is the witness, so it is no target of the spoofing: a forged HEARTBEAT of
    // joint_feedforward's writer desynchronises the recorder's reader as much as any, and the
    // commands it then misses would be its own loss, not the cell's.
    let (ctx, live) = discover(domain, &[recorder.participant_guid()]);
    let threads: Vec<Vec<String>> = NODES.iter().map(|n| cell.threads(n)).collect();

    let socket = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0)).unwrap();
    socket.set_multicast_loop_v4(true).unwrap();
    let mut rng = Rng(seed);
    let mut fuzz = |seconds: u64, spoof: bool| {
        let (mut sent, mut refused) = (0u64, 0u64);
        let start = Instant::now();
        let mut next_check = Duration::from_secs(1);
        while start.elapsed() < Duration::from_secs(seconds) {
            for _ in 0..20 {
                let datagram = &corpus[rng.below(corpus.len())];
                let (d, to) = mutate(&mut rng, datagram, &live, spoof);
                match socket.send_to(&d, to) {
                    Ok(_) => sent += 1,
                    Err(_) => refused += 1,
                }
            }
            std::thread::sleep(Duration::from_millis(10));
            if start.elapsed() >= next_check {
                next_check += Duration::from_secs(1);
                assert!(
                    cell.exited().is_empty(),
                    "a node exited under fuzzing (seed {seed}, spoofed {spoof}): {:?}",
                    cell.exited()
                );
            }
        }
        println!(
            "sent {sent} mutated datagrams{} in {:.1} s ({refused} refused by the socket)",
            if spoof {
                ", many as the cell's own writers and readers,"
            } else {
                ""
            },
            start.elapsed().as_secs_f64()
        );
    };
    // First as a stranger on the domain: the cell must go on as if nothing came.
    let fuzz_from = ns_now();
    fuzz(seconds, false);
    let fuzz_to = ns_now();
    std::thread::sleep(Duration::from_secs(2));
    let end = ns_now();
    // Then under the cell's own GUIDs. RTPS has no authentication: a forged HEARTBEAT or GAP
    // of a live writer moves its readers' sequence numbers, and from then on they take its
    // samples as old and their acknowledgements as implausible, so the cell may stop (the
    // trust boundary of the README; DDS Security is what stops it). What must hold is that no
    // node dies, loses a thread or its memory.
    let spoof_from = ns_now();
    fuzz(spoof_seconds, true);
    let spoof_to = ns_now();
    std::thread::sleep(Duration::from_secs(1));
    for (node, before) in NODES.iter().zip(&threads) {
        let after = cell.threads(node);
        assert_eq!(
            &after,
            before,
            "{node} lost threads under fuzzing (seed {seed}); its log:\n{}",
            cell.log_tail(node)
        );
    }
    check_peak_memory(&cell, 1024, &format!("seed {seed}"));
    drop(ctx);
    let exits = cell.stop();
    recorder.finish().unwrap();

    // Commands in every second of the fuzzing, and in the second after it.
    let reader = BagReader::open(&bag).unwrap();
    let bins = (fuzz_to - fuzz_from) / 1_000_000_000;
    let mut per_second = vec![0u32; bins as usize];
    let mut after = 0;
    // Spoofed, the commands are counted, not asserted: what they show is how long forged
    // sequence numbers took to stop the cell, if they did.
    let mut spoofed = vec![0u32; spoof_seconds as usize + 1];
    // One more message in the second of `seconds` that `t` falls in, if any.
    let count = |seconds: &mut [u32], from: u64, t: u64| {
        if let Some(n) = t
            .checked_sub(from)
            .and_then(|d| seconds.get_mut((d / 1_000_000_000) as usize))
        {
            *n += 1;
        }
    };
    // What the nodes said at ERROR while spoofed: (node's status, its first such message).
    let mut errors: Vec<(String, String)> = Vec::new();
    for m in reader.messages() {
        let m = m.unwrap();
        if m.topic.name == DIAGNOSTICS {
            if m.log_time_ns >= spoof_from {
                for s in m.decode::<DiagnosticArray>().unwrap().status {
                    if s.level >= DiagnosticStatus::ERROR && !errors.iter().any(|e| e.0 == s.name) {
                        errors.push((s.name, s.message));
                    }
                }
            }
            continue;
        }
        count(&mut spoofed, spoof_from, m.log_time_ns);
        count(&mut per_second, fuzz_from, m.log_time_ns);
        // The second before the spoofed phase began.
        if m.log_time_ns + 1_000_000_000 > end && m.log_time_ns <= end {
            after += 1;
        }
    }
    println!(
        "commands per second under fuzzing: {per_second:?}; in the last second after: {after}; \
         spoofed: {spoofed:?}; said at ERROR while spoofed: {errors:?}"
    );
    // 83 cycles a second: at least half of them in every second.
    let worst = per_second.iter().copied().min().unwrap_or(0);
    assert!(
        worst >= 40,
        "the cell stopped commanding under fuzzing (seed {seed}): {per_second:?}"
    );
    assert!(
        after > 60,
        "{after} commands in the last second (seed {seed})"
    );
    // Spoofed, a node may stop its work (its input forged away) but must go on saying so.
    let silent = silent_nodes(&dir, spoof_to, 3);
    assert!(
        silent.is_empty(),
        "no diagnostics in the spoofed phase's last 3 s from {silent:?} (seed {seed})"
    );
    for (node, code) in exits {
        assert_eq!(code, Some(0), "{node} did not exit cleanly (seed {seed})");
    }
}
