//! The bus inside one process: typed round trips, header stamping, gap detection, blocking waits,
//! layout-version mismatches and per-run isolation.

use std::time::Duration;

use rivals_bus::{Bus, RunContext, RunGuard, Waiter, Wake, waitset};
use rivals_contract::{LAYOUT_VERSION, Qos, Topic};
use rivals_tests::fixtures::{TEST_TICK, Tick};

#[test]
fn samples_round_trip_with_a_stamped_header() {
    let run = RunGuard(RunContext::unique("rt"));
    let bus = Bus::join(&run.0, "t").unwrap();
    let sub = bus.subscriber(&TEST_TICK).unwrap();
    let publ = bus.publisher(&TEST_TICK).unwrap();
    publ.send(7, None, Tick { value: 42, pad: [0; 7] }).unwrap();
    publ.send(8, Some(5), Tick { value: 43, pad: [0; 7] }).unwrap();
    let a = sub.try_recv().unwrap().unwrap();
    assert_eq!((a.payload().value, a.user_header().frame, a.user_header().seq), (42, 7, 0));
    assert_eq!(a.user_header().layout_version, LAYOUT_VERSION);
    assert_eq!(a.user_header().origin_ns, a.user_header().publish_ns, "a source's origin is its publish time");
    let b = sub.try_recv().unwrap().unwrap();
    assert_eq!((b.user_header().seq, b.user_header().origin_ns), (1, 5));
    assert!(sub.try_recv().unwrap().is_none());
    assert_eq!(sub.gaps(), 0);
}

#[test]
fn overflow_is_counted_as_a_gap() {
    let run = RunGuard(RunContext::unique("gap"));
    let bus = Bus::join(&run.0, "t").unwrap();
    let sub = bus.subscriber(&TEST_TICK).unwrap();
    let publ = bus.publisher(&TEST_TICK).unwrap();
    publ.send(0, None, Tick::default()).unwrap();
    assert!(sub.try_recv().unwrap().is_some());
    let buffer = TEST_TICK.qos.subscriber_buffer as u64;
    for i in 0..buffer + 3 {
        publ.send(i, None, Tick::default()).unwrap();
    }
    while sub.try_recv().unwrap().is_some() {}
    assert_eq!(sub.gaps(), 3, "the three oldest samples were overwritten (safe overflow)");
    assert_eq!(sub.received(), 1 + buffer);
}

#[test]
fn a_waiter_times_out_without_data_and_wakes_on_data() {
    let run = RunGuard(RunContext::unique("wait"));
    let bus = Bus::join(&run.0, "t").unwrap();
    let sub = bus.subscriber(&TEST_TICK).unwrap();
    let publ = bus.publisher(&TEST_TICK).unwrap();
    let ws = waitset().unwrap();
    let waiter = Waiter::new(&ws, &[&sub]).unwrap();
    assert_eq!(waiter.wait(Duration::from_millis(20)).unwrap(), Wake::Timeout);
    publ.send(0, None, Tick::default()).unwrap();
    assert_eq!(waiter.wait(Duration::from_secs(5)).unwrap(), Wake::Data);
    assert!(sub.try_recv().unwrap().is_some());
    assert_eq!(waiter.wait(Duration::from_millis(20)).unwrap(), Wake::Timeout, "the listener was drained");
}

/// The same payload shape as `Tick`, but a newer layout version.
#[derive(Debug, Default, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
struct TickV2 {
    value: u64,
    pad: [u64; 7],
}

impl rivals_contract::Layout for TickV2 {
    fn describe(prefix: &str, base: usize, out: &mut Vec<rivals_contract::layout::Field>) {
        <[u64; 8] as rivals_contract::Layout>::describe(prefix, base, out);
    }
}

rivals_contract::sample!(TickV2, "rivals/Tick/v2");

#[test]
fn a_process_of_another_layout_version_gets_a_clear_error() {
    let run = RunGuard(RunContext::unique("layout"));
    let bus = Bus::join(&run.0, "t").unwrap();
    let _current = bus.publisher(&TEST_TICK).unwrap();
    let newer: Topic<TickV2> = Topic::new(TEST_TICK.name, Qos::STATE);
    let err = bus.subscriber(&newer).err().expect("a v2 subscriber must be refused");
    let msg = err.to_string();
    assert!(msg.starts_with("test/tick: sample layout mismatch"), "{msg}");
    assert!(msg.contains("rivals/Tick/v2"), "{msg}");
}

#[test]
fn runs_are_isolated_and_cleaned_up() {
    let a = RunContext::unique("iso");
    let b = RunContext::unique("iso");
    {
        let bus_a = Bus::join(&a, "t").unwrap();
        let bus_b = Bus::join(&b, "t").unwrap();
        let publ = bus_a.publisher(&TEST_TICK).unwrap();
        let sub_b = bus_b.subscriber(&TEST_TICK).unwrap();
        publ.send(0, None, Tick::default()).unwrap();
        assert!(sub_b.try_recv().unwrap().is_none(), "run b never sees run a's samples");
        assert_eq!(publ.subscriber_count(), 0);
        assert!(!a.shm_entries().is_empty());
    }
    a.remove_resources();
    b.remove_resources();
    assert!(a.shm_entries().is_empty() && !a.root_path().exists());
    assert!(b.shm_entries().is_empty() && !b.root_path().exists());
}
