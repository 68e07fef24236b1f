//! The QoS profiles of the node's topics.
//!
//! | profile | reliability | durability | history | used for |
//! |---|---|---|---|---|
//! | [`sensor_data`] | best effort | volatile | keep last 1 | camera, pose (subscriptions), cropped image |
//! | [`command`] | reliable, never blocks | volatile | keep last 10 | `/e2e_steer/steering_cmd`, raw CAN frames |
//! | [`engage_request`] | reliable | volatile | keep last 1 | the engage `std_msgs/Bool` subscription |
//! | [`diagnostics`] | reliable, never blocks | volatile | keep last 10 | `/diagnostics` |
//! | [`events`] | reliable, never blocks | transient local | keep last 100 | `/e2e_steer/interventions` |
//!
//! Compatibility: a best-effort subscription matches reliable and
//! best-effort publishers, so the camera and pose work with any driver. A
//! reliable subscription (engage) does not match a best-effort publisher;
//! `ros2 topic pub` is reliable by default. The engage request is volatile on
//! purpose: a latched (transient local) "engage = true" from before a restart
//! must never engage the car.
//!
//! Publishers the control loop writes to use `WhenFull::Fail`, so a slow or
//! stuck subscriber can never block the command path (the sample is counted
//! as a publish error instead).

use ros2_client::qos::{Durability, History, QosProfile, Reliability, WhenFull};

/// Best effort, volatile, keep last 1.
pub const fn sensor_data() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::BestEffort)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 1 })
}

/// Reliable (never blocking the writer), volatile, keep last 10.
pub const fn command() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::Fail,
        })
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

/// Reliable, volatile, keep last 1: the newest engage request only, nothing
/// from before this node started.
pub const fn engage_request() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::Fail,
        })
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 1 })
}

/// `/diagnostics`: reliable (never blocking), volatile, keep last 10, as
/// `diagnostic_updater` publishes it.
pub const fn diagnostics() -> QosProfile {
    command()
}

/// Discrete events a late-joining monitor should still see: reliable (never
/// blocking), transient local, keep last 100.
pub const fn events() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::Fail,
        })
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 100 })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profiles_are_what_the_table_says() {
        let s = sensor_data();
        assert_eq!(s.reliability, Reliability::BestEffort);
        assert_eq!(s.history, History::KeepLast { depth: 1 });
        assert_eq!(s.durability, Durability::Volatile);
        assert_eq!(
            command().reliability,
            Reliability::Reliable {
                when_full: WhenFull::Fail
            }
        );
        assert_eq!(engage_request().durability, Durability::Volatile);
        assert_eq!(events().durability, Durability::TransientLocal);
        assert_eq!(events().history, History::KeepLast { depth: 100 });
    }
}
