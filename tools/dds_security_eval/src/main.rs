//! Evaluation (issue 17 item 3, docs/reliability.md): RustDDS 0.15.1 DDS Security, built-in
//! plugins, RustDDS's own example certificates/governance/permissions (domain 0,
//! topic "Square", participant1 identity). Three participants on loopback:
//! A secure reader, B secure writer, C plain (unsecured) writer. Prints how
//! many samples A got from B and from C. Run only in a loopback-only netns.
use rustdds::{
    policy::Reliability, DomainParticipantBuilder, DomainParticipantSecurityConfigFiles,
    QosPolicyBuilder, TopicKind,
};
use serde::{Deserialize, Serialize};
use std::net::{IpAddr, Ipv4Addr};
use std::time::{Duration, Instant};

#[derive(Serialize, Deserialize, Clone, Debug)]
struct Sample {
    from: u8,
    n: u32,
}

fn builder(secure_dir: Option<&str>) -> DomainParticipantBuilder {
    let b = DomainParticipantBuilder::new(0).with_only_networks([IpAddr::V4(Ipv4Addr::LOCALHOST)]);
    match secure_dir {
        Some(d) => b.builtin_security(
            DomainParticipantSecurityConfigFiles::with_ros_default_names(
                d,
                std::fs::read_to_string(format!("{d}/password"))
                    .unwrap()
                    .trim()
                    .to_string(),
            ),
        ),
        None => b,
    }
}

fn main() {
    let dir = std::env::args().nth(1).expect("security config dir");
    let qos = QosPolicyBuilder::new()
        .reliability(Reliability::Reliable {
            max_blocking_time: rustdds::Duration::from_millis(100),
        })
        .build();
    let t0 = Instant::now();
    let a = builder(Some(&dir)).build().expect("secure participant A");
    let b = builder(Some(&dir)).build().expect("secure participant B");
    let c = builder(None).build().expect("plain participant C");
    eprintln!("participants up in {:?}", t0.elapsed());
    let topic = |p: &rustdds::DomainParticipant| {
        p.create_topic("Square".into(), "ShapeType".into(), &qos, TopicKind::NoKey)
            .expect("topic")
    };
    let ta = topic(&a);
    let mut rd = a
        .create_subscriber(&qos)
        .unwrap()
        .create_datareader_no_key_cdr::<Sample>(&ta, None)
        .unwrap();
    let wb = b
        .create_publisher(&qos)
        .unwrap()
        .create_datawriter_no_key_cdr::<Sample>(&topic(&b), None)
        .unwrap();
    let wc = c
        .create_publisher(&qos)
        .unwrap()
        .create_datawriter_no_key_cdr::<Sample>(&topic(&c), None)
        .unwrap();
    let mut got = [0u32; 3];
    let mut first_b = None;
    for n in 0..100u32 {
        let _ = wb.write(Sample { from: 1, n }, None);
        let _ = wc.write(Sample { from: 2, n }, None);
        std::thread::sleep(Duration::from_millis(50));
        while let Ok(Some(s)) = rd.take_next_sample() {
            let v = s.value();
            got[v.from as usize] += 1;
            if v.from == 1 && first_b.is_none() {
                first_b = Some(t0.elapsed());
            }
        }
    }
    println!("secure reader A: {} samples from secure writer B (first after {:?}), {} from plain writer C (100 sent each)", got[1], first_b, got[2]);
}
