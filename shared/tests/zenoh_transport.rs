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
    Presence { header: Header::new(name_hash(array), id, 1), id, ..Default::default() }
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
    // Published until it arrives, like the setpoint: the presence subscriber's declaration
    // travels on its own, and a frame sent before the route exists is not delivered (the
    // setpoint's route being up proves nothing about it; under load the one publication
    // this test used to make was lost 2 times in 15).
    until("a presence", || {
        ppub.publish(&presence("zt-a", 3)).unwrap();
        std::thread::sleep(Duration::from_millis(5));
        std::iter::from_fn(|| presences.try_recv().unwrap()).any(|p| p.id == 3)
    });
    assert_eq!(plant.live_agents(), Some(vec![3]));
}

fn peer(listen: u16, connect: &[u16]) -> ZenohOptions {
    ZenohOptions {
        config: Some(concat!(env!("CARGO_MANIFEST_DIR"), "/zenoh/peer.json5").into()),
        listen: vec![format!("tcp/127.0.0.1:{listen}")],
        connect: connect.iter().map(|p| format!("tcp/127.0.0.1:{p}")).collect(),
        ..Default::default()
    }
}

#[test]
fn a_peer_mesh_carries_frames_directly_and_serves_its_clients() {
    let reserved = mrfa_shared::transport::ports::reserve_loopback_range(2).unwrap();
    let ports = [reserved.base, reserved.base + 1];
    let plant = Zenoh::new("zt-m", "plant", &peer(ports[0], &[ports[1]])).unwrap();
    let agent = Zenoh::new("zt-m", "agent-2", &peer(ports[1], &[ports[0]])).unwrap();
    // A tool is a client of one peer (the launcher's, in `mrfa up`).
    let tool_opts = ZenohOptions {
        config: Some(concat!(env!("CARGO_MANIFEST_DIR"), "/zenoh/client.json5").into()),
        connect: vec![format!("tcp/127.0.0.1:{}", ports[0])],
        ..Default::default()
    };
    let tool = Zenoh::new("zt-m", "echo1", &tool_opts).unwrap();
    let mut at_plant = plant.subscriber::<MotorSetpoint>(Channel::Motor).unwrap();
    let mut at_tool = tool.subscriber::<MotorSetpoint>(Channel::Motor).unwrap();
    let mut publisher = agent.publisher::<MotorSetpoint>(Channel::Motor).unwrap();
    let (mut plant_got, mut tool_got) = (false, false);
    until("setpoints at the plant and at the tool", || {
        publisher.publish(&MotorSetpoint { id: 2, u: 0.5, ..Default::default() }).unwrap();
        std::thread::sleep(Duration::from_millis(5));
        plant_got |= at_plant.try_recv().unwrap().is_some();
        tool_got |= at_tool.try_recv().unwrap().is_some();
        plant_got && tool_got
    });
    until("agent 2's token at the tool", || tool.live_agents() == Some(vec![2]));
    drop(agent);
    until("agent 2's token gone", || plant.live_agents() == Some(vec![]));
}
