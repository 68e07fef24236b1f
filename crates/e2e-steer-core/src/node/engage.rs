//! Who may engage (pure): the gate every engage request passes before the
//! PACMod controller sees it.
//!
//! - `auth: token` (the parameters file's default): an engage request must
//!   carry the node's token (`e2e_steer_msgs/EngageRequest` on
//!   `io.engage_request_topic`; the token is read from
//!   `io.engage_token_file` at start-up). A plain `std_msgs/Bool true` on
//!   `io.engage_topic`, a wrong token, or a request without one is refused
//!   and logged. `open`: the `std_msgs/Bool` engages too (simulation,
//!   benches).
//! - Engage requests closer together than `min_interval_ms` are refused
//!   (a flood, a stuck button, a replayed recording).
//! - A disengage request is always accepted, from anyone, at any rate.
//! - What the PACMod controller checks itself comes after: the reports
//!   fresh with no fault, a fresh setpoint, the driver's hands off the
//!   wheel (`pacmod::controller`).

use serde::{Deserialize, Serialize};

/// How engage requests are authorised.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EngageAuth {
    /// Only requests with the node's token engage.
    #[default]
    Token,
    /// Any `std_msgs/Bool true` on the engage topic engages.
    Open,
}

/// The gate's parameters (from `io.engage_auth`, `io.engage_min_interval_ms`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EngageParams {
    pub auth: EngageAuth,
    pub min_interval_ns: u64,
}

impl Default for EngageParams {
    /// `open` with a 1 s interval: the core's default, for tests and
    /// benches; the parameters file defaults to `token`.
    fn default() -> Self {
        Self {
            auth: EngageAuth::Open,
            min_interval_ns: 1_000_000_000,
        }
    }
}

/// How a request reached the node.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EngageVia {
    /// `std_msgs/Bool` on the engage topic (no credential).
    Plain,
    /// `e2e_steer_msgs/EngageRequest`; whether its token matched.
    Token { valid: bool },
}

/// Why the gate refused an engage request.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EngageRefused {
    /// No valid token (`auth: token`).
    NotAuthorized,
    /// Sooner than `min_interval_ms` after the previous engage request.
    RateLimited,
}

/// The gate's state.
#[derive(Clone, Copy, Debug)]
pub struct EngageGate {
    params: EngageParams,
    last_request_ns: Option<u64>,
    refused: u64,
}

impl EngageGate {
    pub fn new(params: EngageParams) -> Self {
        Self {
            params,
            last_request_ns: None,
            refused: 0,
        }
    }

    pub fn params(&self) -> EngageParams {
        self.params
    }

    /// Requests refused so far.
    pub fn refused(&self) -> u64 {
        self.refused
    }

    /// An engage request at `now_ns`: `Ok` if it may go on to the
    /// controller. (Disengage requests do not come here: always accepted.)
    pub fn engage(&mut self, via: EngageVia, now_ns: u64) -> Result<(), EngageRefused> {
        let authorised = match (self.params.auth, via) {
            (_, EngageVia::Token { valid }) => valid,
            (EngageAuth::Open, EngageVia::Plain) => true,
            (EngageAuth::Token, EngageVia::Plain) => false,
        };
        // every request counts for the rate, refused or not
        let too_soon = self
            .last_request_ns
            .is_some_and(|t| now_ns.saturating_sub(t) < self.params.min_interval_ns);
        self.last_request_ns = Some(now_ns);
        let r = if !authorised {
            Err(EngageRefused::NotAuthorized)
        } else if too_soon {
            Err(EngageRefused::RateLimited)
        } else {
            Ok(())
        };
        if r.is_err() {
            self.refused += 1;
        }
        r
    }
}

/// Whether `got` is the token `expected`, in time independent of where
/// they differ. An empty `expected` never matches.
pub fn token_matches(expected: &[u8], got: &[u8]) -> bool {
    if expected.is_empty() {
        return false;
    }
    let mut diff = u8::from(expected.len() != got.len());
    for (i, &e) in expected.iter().enumerate() {
        diff |= e ^ got.get(i).copied().unwrap_or(!e);
    }
    diff == 0
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    #[test]
    fn token_auth_refuses_plain_and_wrong_tokens() {
        let mut g = EngageGate::new(EngageParams {
            auth: EngageAuth::Token,
            min_interval_ns: S,
        });
        assert_eq!(
            g.engage(EngageVia::Plain, 0),
            Err(EngageRefused::NotAuthorized)
        );
        assert_eq!(
            g.engage(EngageVia::Token { valid: false }, 2 * S),
            Err(EngageRefused::NotAuthorized)
        );
        assert_eq!(g.engage(EngageVia::Token { valid: true }, 4 * S), Ok(()));
        assert_eq!(g.refused(), 2);
    }

    #[test]
    fn open_auth_accepts_plain_requests_at_the_rate() {
        let mut g = EngageGate::new(EngageParams::default());
        assert_eq!(g.engage(EngageVia::Plain, 10 * S), Ok(()));
        assert_eq!(
            g.engage(EngageVia::Plain, 10 * S + S / 2),
            Err(EngageRefused::RateLimited)
        );
        // the refused one counted: a flood stays refused
        assert_eq!(
            g.engage(EngageVia::Plain, 11 * S + S / 4),
            Err(EngageRefused::RateLimited)
        );
        assert_eq!(g.engage(EngageVia::Plain, 12 * S + S / 2), Ok(()));
        assert_eq!(
            g.engage(EngageVia::Token { valid: false }, 20 * S),
            Err(EngageRefused::NotAuthorized)
        );
    }

    #[test]
    fn tokens_match_only_exactly() {
        assert!(token_matches(b"0123456789abcdef", b"0123456789abcdef"));
        assert!(!token_matches(b"0123456789abcdef", b"0123456789abcdeF"));
        assert!(!token_matches(b"0123456789abcdef", b"0123456789abcde"));
        assert!(!token_matches(b"0123456789abcdef", b"0123456789abcdef0"));
        assert!(!token_matches(b"", b""));
        assert!(!token_matches(b"ab", b""));
    }
}
