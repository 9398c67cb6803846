//! The Zenoh backend over real sessions on loopback: a hub router and peers, as `mrfa fly
//! --transport zenoh` runs them.

use mrfa_shared::{
    channels::{Channel, Inbox},
    transport::{
        Transport,
        zenoh::{Router, Zenoh, ZenohOptions},
    },
    wire::{Header, agent_to_all::Presence, agent_to_plant::MotorSetpoint, name_hash},
};
use std::time::{Duration, Instant};

fn hub() -> (Router, ZenohOptions) {
    let router = Router::loopback_hub(&[]).expect("router");
    let opts = ZenohOptions { connect: router.listen.clone(), ..Default::default() };
    (router, opts)
}

fn presence(array: &str, id: u16) -> Presence {
    let mut p = Presence::default();
    p.header = Header::new(name_hash(array), id, 1);
    p.id = id;
    p
}

fn until(what: &str, mut f: impl FnMut() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(5);
    while !f() {
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(2));
    }
}

#[test]
fn frames_cross_the_hub_and_wake_the_right_inbox() {
    let (_router, opts) = hub();
    let a = Zenoh::new("zt-a", "agent-3", &opts).unwrap();
    let plant = Zenoh::new("zt-a", "plant", &opts).unwrap();
    let mut sub = plant.subscriber::<MotorSetpoint>(Channel::Motor).unwrap();
    let mut presences = plant.subscriber::<Presence>(Channel::Presence).unwrap();
    let mut inbox = plant.listener(Inbox::Plant).unwrap();
    let mut publisher = a.publisher::<MotorSetpoint>(Channel::Motor).unwrap();
    let mut ppub = a.publisher::<Presence>(Channel::Presence).unwrap();
    let mut got = None;
    until("a motor setpoint at the plant", || {
        let sp = MotorSetpoint { id: 3, u: 0.25, tick: 7, ..Default::default() };
        publisher.publish(&sp).unwrap();
        inbox.wait(Duration::from_millis(20)).unwrap();
        got = sub.try_recv().unwrap();
        got.is_some()
    });
    assert_eq!(got.unwrap().u, 0.25);
    // A presence whose key (…/presence/3) names another module than its frame is dropped.
    ppub.publish(&presence("zt-a", 3)).unwrap();
    until("a presence", || presences.try_recv().unwrap().is_some_and(|p| p.id == 3));
    assert_eq!(plant.live_agents(), Some(vec![3]));
}
