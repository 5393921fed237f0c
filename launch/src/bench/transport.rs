//! `gmipc bench transport`: one hop between two processes for payloads of 1 KiB, 300 KiB (one
//! 160 x 120 cloud) and 4 MiB. iceoryx2: the producer writes straight into the loaned sample,
//! the receiver is woken by the paired event (no busy polling) and reads the payload in place.
//! Floor: a bare iceoryx2 event with no payload (the producer writes the same words into a
//! private buffer first, so the receiver has slept as long), the least any hop can cost.
//! Baseline: the same exchange over a Unix domain socket, which copies the bytes into the
//! kernel and out again. Write, hop (transport) and read are timed separately on
//! CLOCK_MONOTONIC, shared by both processes.

use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use gmipc_bus::{Bell, BellListener, Bus, Publisher, SlicePublisher, SliceSubscriber, Subscriber};
use gmipc_eval::bench_report::{HopSplit, TransportBench, TransportRow};
use shared_types::bench::{BENCH_MAX_WORDS, BenchPing, BenchPong, bench_word};
use shared_types::monotonic_ns;

use crate::Failure;
use crate::bench::percentiles;

const WAIT: Duration = Duration::from_secs(10);
/// Payload sizes in u64 words: 1 KiB, 300 KiB (19,200 16-byte points), 4 MiB.
const SIZES: [usize; 3] = [128, 38_400, BENCH_MAX_WORDS];

#[derive(clap::Args)]
pub struct TransportArgs {
    /// Messages timed per size and transport (after 10 warm-up messages).
    #[arg(long, default_value_t = 300)]
    messages: usize,
    /// 30 messages per size: a check that it works, not a measurement.
    #[arg(long)]
    quick: bool,
    /// Start message k at k x PERIOD microseconds (0: each as soon as the last reply came).
    /// With a period the receiver sleeps equally long before every payload size, so the hops
    /// compare the transport, not how deeply the receiver's core went idle meanwhile.
    #[arg(long, default_value_t = 0, value_name = "US")]
    period_us: u64,
    /// Directory for transport.json and transport.png.
    #[arg(long, value_name = "DIR", default_value = "out/bench-transport")]
    out: PathBuf,
}

/// The receiving end, run as a child process.
#[derive(clap::Args)]
pub struct PeerArgs {
    #[arg(long)]
    run_id: String,
    /// `ipc`, `event` or a Unix socket path.
    #[arg(long)]
    via: String,
    #[arg(long)]
    count: usize,
}

fn err(e: impl std::fmt::Display) -> Failure {
    Failure::runtime(e.to_string())
}

fn sum(words: &[u64]) -> u64 {
    words.iter().fold(0u64, |a, &w| a.wrapping_add(w))
}

pub fn peer(a: PeerArgs) -> Result<(), Failure> {
    if a.via == "ipc" {
        let bus = Bus::open(&a.run_id, "bench-peer").map_err(err)?;
        let mut pings = SliceSubscriber::<BenchPing, u64>::new(&bus, "bench/ping", BenchPing::validate_ping)
            .map_err(err)?;
        let pongs = Publisher::<BenchPong>::new(&bus, "bench/pong").map_err(err)?;
        println!("ready");
        std::io::stdout().flush().map_err(err)?;
        for _ in 0..a.count {
            let ping = pings.recv(WAIT).map_err(err)?;
            let received_ns = monotonic_ns();
            let checksum = sum(ping.items());
            let read_ns = monotonic_ns();
            let seq = ping.header().seq;
            drop(ping);
            pongs.send(&BenchPong { seq, received_ns, read_ns, checksum }).map_err(err)?;
        }
        return Ok(());
    }
    if a.via == "event" {
        let bus = Bus::open(&a.run_id, "bench-peer").map_err(err)?;
        let bell = BellListener::new(&bus, "bench/bell").map_err(err)?;
        let pongs = Publisher::<BenchPong>::new(&bus, "bench/pong").map_err(err)?;
        println!("ready");
        std::io::stdout().flush().map_err(err)?;
        for seq in 0..a.count as u64 {
            bell.wait(WAIT).map_err(err)?;
            let received_ns = monotonic_ns();
            pongs.send(&BenchPong { seq, received_ns, read_ns: received_ns, checksum: 0 }).map_err(err)?;
        }
        return Ok(());
    }
    let mut s = UnixStream::connect(&a.via).map_err(|e| err(format!("connect {}: {e}", a.via)))?;
    let mut buf = vec![0u64; BENCH_MAX_WORDS];
    for _ in 0..a.count {
        let mut head = [0u8; 32];
        s.read_exact(&mut head).map_err(err)?;
        let h: BenchPing = bytemuck::pod_read_unaligned(&head);
        let words = (h.words as usize).min(BENCH_MAX_WORDS);
        s.read_exact(bytemuck::cast_slice_mut(&mut buf[..words])).map_err(err)?;
        let received_ns = monotonic_ns();
        let checksum = sum(&buf[..words]);
        let read_ns = monotonic_ns();
        s.write_all(bytemuck::bytes_of(&BenchPong { seq: h.seq, received_ns, read_ns, checksum }))
            .map_err(err)?;
    }
    Ok(())
}

/// The words of message `seq` into a private buffer (the floor's and the socket's producer).
fn fill(buf: &mut [u64], seq: u64) {
    for (k, w) in buf.iter_mut().enumerate() {
        *w = bench_word(seq, k);
    }
}

fn spawn_peer(run_id: &str, via: &str, count: usize) -> Result<Child, Failure> {
    let exe = std::env::current_exe().map_err(err)?;
    Command::new(exe)
        .args(["bench", "transport-peer", "--run-id", run_id, "--via", via, "--count", &count.to_string()])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .map_err(|e| err(format!("cannot start the benchmark peer: {e}")))
}

/// Per message: (write, hop, read) in microseconds.
type Times = Vec<[f64; 6]>;

fn check(pong: &BenchPong, seq: u64, words: usize) -> Result<(), Failure> {
    let expected = (0..words).fold(0u64, |a, k| a.wrapping_add(bench_word(seq, k)));
    if pong.seq != seq || pong.checksum != expected {
        return Err(err(format!(
            "reply {} (checksum {:x}) for message {seq} ({expected:x})",
            pong.seq, pong.checksum
        )));
    }
    Ok(())
}

/// (write, hop, read, then the hop split into hand-over, wake-up signal and wake-up) of one
/// message, microseconds. `sent` and `notified` are the producer's clock after handing the
/// payload over (iceoryx2: the sample; socket: the bytes into the kernel) and after signalling
/// (iceoryx2's event; the socket has none, so notified = sent).
fn split(t0: u64, written: u64, sent: u64, notified: u64, pong: &BenchPong) -> [f64; 6] {
    let us = |a: u64, b: u64| b.saturating_sub(a) as f64 / 1e3;
    [
        us(t0, written),
        us(written, pong.received_ns),
        us(pong.received_ns, pong.read_ns),
        us(written, sent),
        us(sent, notified),
        us(notified, pong.received_ns),
    ]
}

/// Sleeps until message `seq` is due (no-op without a period).
fn pace(start: std::time::Instant, period: Duration, seq: u64) {
    if !period.is_zero() {
        let due = start + period * seq as u32;
        std::thread::sleep(due.saturating_duration_since(std::time::Instant::now()));
    }
}

/// Starts the bus peer and waits for its `ready`.
fn start_bus_peer(run_id: &str, via: &str, count: usize) -> Result<Child, Failure> {
    let mut child = spawn_peer(run_id, via, count)?;
    let mut line = String::new();
    let mut out = std::io::BufReader::new(child.stdout.take().expect("piped"));
    std::io::BufRead::read_line(&mut out, &mut line).map_err(err)?;
    if line.trim() != "ready" {
        let _ = child.kill();
        return Err(err(format!("benchmark peer did not start ({line:?})")));
    }
    Ok(child)
}

fn over_ipc(words: usize, count: usize, period: Duration) -> Result<Times, Failure> {
    let run_id = format!("bench-{}-{words}", std::process::id());
    let bus = Bus::open(&run_id, "bench").map_err(err)?;
    let pings = SlicePublisher::<BenchPing, u64>::new(&bus, "bench/ping", words).map_err(err)?;
    let mut pongs = Subscriber::<BenchPong>::new(&bus, "bench/pong").map_err(err)?;
    let mut child = start_bus_peer(&run_id, "ipc", count)?;
    let mut times = Vec::with_capacity(count);
    let start = std::time::Instant::now();
    for seq in 0..count as u64 {
        pace(start, period, seq);
        let t0 = monotonic_ns();
        let mut written = 0;
        let stamps = pings
            .send_from_fn_stamped(
                words,
                |h| *h = BenchPing { seq, words: words as u64, ..Default::default() },
                |k| bench_word(seq, k),
                |h| {
                    written = monotonic_ns();
                    h.written_ns = written;
                },
            )
            .map_err(err)?;
        let pong = *pongs.recv(WAIT).map_err(err)?;
        check(&pong, seq, words)?;
        times.push(split(t0, written, stamps.sent_ns, stamps.notified_ns, &pong));
    }
    child.wait().map_err(err)?;
    Ok(times)
}

/// The floor: the same words written into a private buffer, then only the event rung.
fn over_event(words: usize, count: usize, period: Duration) -> Result<Times, Failure> {
    let run_id = format!("bench-{}-{words}-event", std::process::id());
    let bus = Bus::open(&run_id, "bench").map_err(err)?;
    let bell = Bell::new(&bus, "bench/bell").map_err(err)?;
    let mut pongs = Subscriber::<BenchPong>::new(&bus, "bench/pong").map_err(err)?;
    let mut child = start_bus_peer(&run_id, "event", count)?;
    let mut buf = vec![0u64; words];
    let mut times = Vec::with_capacity(count);
    let start = std::time::Instant::now();
    for seq in 0..count as u64 {
        pace(start, period, seq);
        let t0 = monotonic_ns();
        fill(&mut buf, seq);
        std::hint::black_box(&buf);
        let written = monotonic_ns();
        bell.ring().map_err(err)?;
        let notified = monotonic_ns();
        let pong = *pongs.recv(WAIT).map_err(err)?;
        if pong.seq != seq {
            return Err(err(format!("reply {} for event {seq}", pong.seq)));
        }
        times.push(split(t0, written, written, notified, &pong));
    }
    child.wait().map_err(err)?;
    Ok(times)
}

fn over_socket(words: usize, count: usize, period: Duration) -> Result<Times, Failure> {
    let path = std::env::temp_dir().join(format!("gmipc-bench-{}-{words}.sock", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let listener = UnixListener::bind(&path).map_err(|e| err(format!("bind {}: {e}", path.display())))?;
    let mut child = spawn_peer("uds", &path.display().to_string(), count)?;
    let (mut s, _) = listener.accept().map_err(err)?;
    let mut buf = vec![0u64; words];
    let mut times = Vec::with_capacity(count);
    let start = std::time::Instant::now();
    for seq in 0..count as u64 {
        pace(start, period, seq);
        let t0 = monotonic_ns();
        fill(&mut buf, seq);
        let written = monotonic_ns();
        let head = BenchPing { seq, written_ns: written, words: words as u64, _reserved: 0 };
        s.write_all(bytemuck::bytes_of(&head)).map_err(err)?;
        s.write_all(bytemuck::cast_slice(&buf)).map_err(err)?;
        let sent = monotonic_ns();
        let mut back = [0u8; 32];
        s.read_exact(&mut back).map_err(err)?;
        let pong: BenchPong = bytemuck::pod_read_unaligned(&back);
        check(&pong, seq, words)?;
        times.push(split(t0, written, sent, sent, &pong));
    }
    child.wait().map_err(err)?;
    let _ = std::fs::remove_file(&path);
    Ok(times)
}

/// p50 and p99 of column `c` of `split` (or of hop + read for c = HOP_PLUS_READ).
const HOP_PLUS_READ: usize = 6;
fn stats(t: &Times, c: usize) -> [f64; 2] {
    let mut v: Vec<f64> = t.iter().map(|r| if c == HOP_PLUS_READ { r[1] + r[2] } else { r[c] }).collect();
    let [p50, _, p99, _] = percentiles(&mut v);
    [p50, p99]
}

pub fn transport(a: TransportArgs) -> Result<(), Failure> {
    let timed = if a.quick { 30 } else { a.messages.max(1) };
    let warm = 10;
    let period = Duration::from_micros(a.period_us);
    let pacing =
        if a.period_us == 0 { "back to back".to_owned() } else { format!("one every {} us", a.period_us) };
    println!(
        "one hop between two processes; {timed} messages per row (after {warm} warm-up), {pacing}; microseconds, p50 / p99"
    );
    println!(
        "{:<10} {:<10} {:>18} {:>18} {:>18} {:>18}",
        "payload", "transport", "write", "hop", "read", "hop + read"
    );
    let (mut rows, mut splits) = (Vec::new(), Vec::new());
    for words in SIZES {
        for via in ["iceoryx2", "event only", "uds"] {
            let all = match via {
                "iceoryx2" => over_ipc(words, timed + warm, period)?,
                "event only" => over_event(words, timed + warm, period)?,
                _ => over_socket(words, timed + warm, period)?,
            };
            let t: Times = all[warm..].to_vec();
            let s: Vec<[f64; 2]> = [0, 1, 2, HOP_PLUS_READ].iter().map(|&c| stats(&t, c)).collect();
            let parts: Vec<[f64; 2]> = (3..6).map(|c| stats(&t, c)).collect();
            let kib = words * 8 / 1024;
            println!(
                "{:<10} {:<10} {:>8.1} / {:>7.1} {:>8.1} / {:>7.1} {:>8.1} / {:>7.1} {:>8.1} / {:>7.1}",
                format!("{kib} KiB"),
                via,
                s[0][0],
                s[0][1],
                s[1][0],
                s[1][1],
                s[2][0],
                s[2][1],
                s[3][0],
                s[3][1]
            );
            rows.push(TransportRow {
                bytes: words * 8,
                transport: via.into(),
                messages: timed,
                write_us: s[0],
                hop_us: s[1],
                read_us: s[2],
                hop_plus_read_us: s[3],
                hop_split_us: HopSplit { hand_over: parts[0], signal: parts[1], wake_up: parts[2] },
            });
            splits.push((format!("{kib} KiB"), via, parts));
        }
    }
    println!(
        "the hop split, p50 / p99 us: hand-over (sample send; socket: bytes into the kernel), wake-up signal (event; socket: none), wake-up to receipt"
    );
    for (size, via, p) in &splits {
        println!(
            "{size:<10} {via:<10} {:>8.1} / {:>7.1} {:>8.1} / {:>7.1} {:>8.1} / {:>7.1}",
            p[0][0], p[0][1], p[1][0], p[1][1], p[2][0], p[2][1]
        );
    }
    // The p50 of one figure of one row (NaN when the row is missing).
    let get = |bytes: usize, via: &str, figure: fn(&TransportRow) -> [f64; 2]| {
        rows.iter().find(|r| r.bytes == bytes && r.transport == via).map_or(f64::NAN, |r| figure(r)[0])
    };
    let (hop, hop_read): (fn(&TransportRow) -> [f64; 2], fn(&TransportRow) -> [f64; 2]) =
        (|r| r.hop_us, |r| r.hop_plus_read_us);
    let (small, big) = (SIZES[0] * 8, SIZES[2] * 8);
    let flat = get(big, "iceoryx2", hop) / get(small, "iceoryx2", hop);
    let speedup = get(big, "uds", hop_read) / get(big, "iceoryx2", hop_read);
    println!("iceoryx2 hop at 4 MiB / at 1 KiB: {flat:.2}x (target <= 1.5x)");
    let over_floor: Vec<f64> =
        SIZES.iter().map(|&w| get(w * 8, "iceoryx2", hop) - get(w * 8, "event only", hop)).collect();
    println!(
        "iceoryx2 hop above the bare event's, p50 us: {:.1} at 1 KiB, {:.1} at 300 KiB, {:.1} at 4 MiB",
        over_floor[0], over_floor[1], over_floor[2]
    );
    println!("4 MiB hop + read, socket / iceoryx2: {speedup:.1}x (target >= 3x)");
    let finite = |v: f64| v.is_finite().then_some(v);
    let chart = plot(&rows);
    let doc = TransportBench {
        bench: "transport".into(),
        quick: a.quick,
        period_us: a.period_us,
        rows,
        hop_4mib_over_1kib: finite(flat),
        hop_plus_read_4mib_socket_over_iceoryx2: finite(speedup),
        hop_above_event_only_us: over_floor.into_iter().map(finite).collect(),
        units: "microseconds [p50, p99]".into(),
    };
    crate::bench::write_outputs(&a.out, "transport", &doc, &chart)
}

/// Hop + read p50 against payload size, log-log, one line per transport.
fn plot(rows: &[TransportRow]) -> gmipc_eval::Canvas {
    let mut c = gmipc_eval::Canvas::new(640, 0.0, 1.0);
    c.text(10, 8, "HOP + READ P50 (US) VS PAYLOAD, LOG-LOG", [0, 0, 0], 2);
    let (x0, x1, y0, y1) = (60.0, 600.0, 580.0, 60.0);
    let pts: Vec<(&str, f64, f64)> =
        rows.iter().map(|r| (r.transport.as_str(), r.bytes as f64, r.hop_plus_read_us[0])).collect();
    let (lx0, lx1) = ((1024f64).log10(), ((4 << 20) as f64).log10());
    let ly1 = pts.iter().map(|p| p.2.max(1.0).log10()).fold(1.0, f64::max).ceil();
    let to = |b: f64, us: f64| {
        [x0 + (b.log10() - lx0) / (lx1 - lx0) * (x1 - x0), y0 - us.max(1.0).log10() / ly1 * (y0 - y1)]
    };
    for (via, colour, label_y) in
        [("iceoryx2", [120, 60, 170], 40), ("uds", [230, 140, 30], 54), ("event only", [40, 150, 60], 68)]
    {
        let line: Vec<[f64; 2]> = pts.iter().filter(|p| p.0 == via).map(|p| to(p.1, p.2)).collect();
        for w in line.windows(2) {
            draw(&mut c, w[0], w[1], colour);
        }
        for p in &line {
            for dx in -3..=3 {
                for dy in -3..=3 {
                    c.set(p[0] as i64 + dx, p[1] as i64 + dy, colour);
                }
            }
        }
        c.text(420, label_y, &via.to_uppercase(), colour, 1);
    }
    for (b, name) in [(1024.0, "1 KIB"), (300.0 * 1024.0, "300 KIB"), ((4 << 20) as f64, "4 MIB")] {
        let p = to(b, 1.0);
        c.text(p[0] as i64 - 20, y0 as i64 + 12, name, [0, 0, 0], 1);
    }
    for e in 0..=ly1 as i64 {
        let p = to(1024.0, 10f64.powi(e as i32));
        c.text(10, p[1] as i64 - 3, &format!("1E{e}"), [0, 0, 0], 1);
    }
    c
}

fn draw(c: &mut gmipc_eval::Canvas, a: [f64; 2], b: [f64; 2], colour: [u8; 3]) {
    let n = ((b[0] - a[0]).abs().max((b[1] - a[1]).abs()) as usize).max(1);
    for i in 0..=n {
        let t = i as f64 / n as f64;
        let (x, y) = (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]));
        c.set(x as i64, y as i64, colour);
        c.set(x as i64, y as i64 + 1, colour);
    }
}
