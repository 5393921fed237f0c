//! The bus between real processes: a full cloud arrives unchanged, bad messages are rejected
//! without crashing, and a stage killed with SIGKILL does not break the next start.

use std::time::{Duration, Instant};

use gmipc_bus::{Bus, Subscriber};
use gmipc_tests::{Peer, unique_run_id};
use shared_types::Mixture;

const PEER: &str = env!("CARGO_BIN_EXE_bus-peer");
const T: Duration = Duration::from_secs(20);

#[test]
fn full_cloud_crosses_between_two_processes_unchanged() {
    let run = unique_run_id("cloud");
    let mut receiver = Peer::spawn(PEER, &["recv-cloud", &run, "42"]);
    receiver.expect_line("ready", T);
    let mut sender = Peer::spawn(PEER, &["send-cloud", &run, "42"]);
    assert_eq!(receiver.expect_line("received", T), "received 19200 points, all equal");
    sender.expect_line("acknowledged 1", T);
    assert!(receiver.wait(T).success());
    assert!(sender.wait(T).success());
}

#[test]
fn a_cloud_written_in_place_arrives_without_its_unused_slots() {
    let run = unique_run_id("inplace");
    let mut receiver = Peer::spawn(PEER, &["recv-cloud", &run, "5"]);
    receiver.expect_line("ready", T);
    let mut sender = Peer::spawn(PEER, &["send-cloud", &run, "5", "--in-place"]);
    assert_eq!(sender.expect_line("wrote", T), "wrote 18000 in place");
    assert_eq!(receiver.expect_line("received", T), "received 18000 points, all equal");
    sender.expect_line("acknowledged 1", T);
    assert!(receiver.wait(T).success());
    assert!(sender.wait(T).success());
}

#[test]
fn receiver_rejects_non_finite_and_overlong_clouds_and_keeps_going() {
    let run = unique_run_id("reject");
    let mut receiver = Peer::spawn(PEER, &["recv-cloud", &run, "7"]);
    receiver.expect_line("ready", T);
    let mut sender = Peer::spawn(PEER, &["send-cloud", &run, "7", "--bad"]);
    let nan = receiver.expect_line("rejected", T);
    assert!(nan.contains("points[7]") && nan.contains("not finite"), "{nan}");
    let long = receiver.expect_line("rejected", T);
    assert!(long.contains("19201 elements") && long.contains("19200"), "{long}");
    assert_eq!(receiver.expect_line("received", T), "received 19200 points, all equal");
    assert!(receiver.wait(T).success());
    assert!(sender.wait(T).success());
}

/// Receives until a mixture of `trial` arrives.
fn await_trial(sub: &mut Subscriber<Mixture>, trial: u64) {
    let deadline = Instant::now() + T;
    while Instant::now() < deadline {
        if let Ok(m) = sub.recv(Duration::from_secs(1)) {
            if m.trace.trial == trial {
                return;
            }
        }
    }
    panic!("no mixture of trial {trial} arrived");
}

#[test]
fn publisher_killed_with_sigkill_does_not_block_its_successor() {
    let run = unique_run_id("kill");
    let bus = Bus::open(&run, "test-subscriber").unwrap();
    let mut mixtures = Subscriber::<Mixture>::new(&bus, "mixture").unwrap();

    let mut first = Peer::spawn(PEER, &["publish-mixtures", &run, "1"]);
    first.expect_line("ready", T);
    await_trial(&mut mixtures, 1);
    first.signal(libc::SIGKILL);
    assert!(!first.wait(T).success());

    // A topic allows one publisher: the dead one's port must be cleaned up for this to start.
    let mut second = Peer::spawn(PEER, &["publish-mixtures", &run, "2"]);
    let ready = second.expect_line("ready", T);
    assert!(ready.starts_with("ready cleaned="), "{ready}");
    assert_eq!(Bus::dead_nodes(&run).unwrap(), Vec::<String>::new(), "the start removed the dead node");
    await_trial(&mut mixtures, 2);

    second.signal(libc::SIGTERM);
    second.expect_line("terminated", T);
    assert!(second.wait(T).success(), "SIGTERM shuts a stage down cleanly");
}

#[test]
fn a_run_whose_every_process_was_killed_restarts_cleanly() {
    let run = unique_run_id("restart");
    let mut receiver = Peer::spawn(PEER, &["recv-cloud", &run, "3"]);
    receiver.expect_line("ready", T);
    let mut publisher = Peer::spawn(PEER, &["publish-mixtures", &run, "1"]);
    publisher.expect_line("ready", T);
    receiver.signal(libc::SIGKILL);
    publisher.signal(libc::SIGKILL);
    receiver.wait(T);
    publisher.wait(T);

    let mut receiver = Peer::spawn(PEER, &["recv-cloud", &run, "3"]);
    receiver.expect_line("ready", T);
    let mut sender = Peer::spawn(PEER, &["send-cloud", &run, "3"]);
    assert_eq!(receiver.expect_line("received", T), "received 19200 points, all equal");
    assert!(receiver.wait(T).success());
    assert!(sender.wait(T).success());
}

#[test]
fn runs_with_different_ids_do_not_see_each_other() {
    let (a, b) = (unique_run_id("iso-a"), unique_run_id("iso-b"));
    let bus = Bus::open(&a, "test-subscriber").unwrap();
    let mut mixtures = Subscriber::<Mixture>::new(&bus, "mixture").unwrap();
    let mut other = Peer::spawn(PEER, &["publish-mixtures", &b, "9"]);
    other.expect_line("ready", T);
    let got = mixtures.recv(Duration::from_millis(300));
    assert!(got.is_err(), "run {a} received a message of run {b}");
}
