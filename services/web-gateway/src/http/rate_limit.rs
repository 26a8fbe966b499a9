//! A token-bucket rate limiter per client IP address.
//!
//! [`RateLimiter`] is the sans-IO core: it takes the client and the current
//! time as values and answers whether the request may pass. [`limit`] is the
//! axum middleware around it that answers 429 to a flood.

use std::collections::HashMap;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use axum::extract::{ConnectInfo, Request, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::error::ApiError;

/// Sustained requests per second allowed per client.
pub const RATE_PER_S: f64 = 50.0;
/// Requests a client may send at once after being idle.
pub const BURST: f64 = 100.0;
/// Clients tracked before idle ones are forgotten.
const MAX_CLIENTS: usize = 4096;

/// One client's bucket.
#[derive(Debug, Clone, Copy)]
struct Bucket {
    tokens: f64,
    last: Instant,
}

/// Token buckets per client IP: each request takes one token; tokens refill
/// at `rate` per second up to `burst`.
#[derive(Debug)]
pub struct RateLimiter {
    rate: f64,
    burst: f64,
    buckets: HashMap<IpAddr, Bucket>,
}

impl RateLimiter {
    /// A limiter of `rate` requests per second with bursts of `burst`.
    pub fn new(rate: f64, burst: f64) -> Self {
        Self {
            rate,
            burst,
            buckets: HashMap::new(),
        }
    }

    /// Whether a request from `client` at `now` may pass; when it may not,
    /// how long until it would.
    pub fn check(&mut self, client: IpAddr, now: Instant) -> Result<(), Duration> {
        if self.buckets.len() >= MAX_CLIENTS && !self.buckets.contains_key(&client) {
            self.forget_idle(now);
        }
        let (rate, burst) = (self.rate, self.burst);
        let bucket = self.buckets.entry(client).or_insert(Bucket {
            tokens: burst,
            last: now,
        });
        let elapsed = now.saturating_duration_since(bucket.last).as_secs_f64();
        bucket.tokens = (bucket.tokens + elapsed * rate).min(burst);
        bucket.last = now;
        if bucket.tokens >= 1.0 {
            bucket.tokens -= 1.0;
            Ok(())
        } else {
            Err(Duration::from_secs_f64((1.0 - bucket.tokens) / rate))
        }
    }

    /// Drops the buckets that have refilled completely (their clients are
    /// as good as new); if none has, drops them all rather than grow.
    fn forget_idle(&mut self, now: Instant) {
        let full_after = self.burst / self.rate;
        self.buckets
            .retain(|_, b| now.saturating_duration_since(b.last).as_secs_f64() < full_after);
        if self.buckets.len() >= MAX_CLIENTS {
            self.buckets.clear();
        }
    }
}

/// The limiter shared by all connections.
pub type SharedLimiter = Arc<Mutex<RateLimiter>>;

/// Middleware: 429 with `Retry-After` when the client's bucket is empty.
pub async fn limit(State(limiter): State<SharedLimiter>, request: Request, next: Next) -> Response {
    let client = request
        .extensions()
        .get::<ConnectInfo<SocketAddr>>()
        .map_or(IpAddr::V4(Ipv4Addr::UNSPECIFIED), |c| c.0.ip());
    let verdict = match limiter.lock() {
        Ok(mut l) => l.check(client, Instant::now()),
        // A poisoned lock means a panic elsewhere; fail open rather than lock
        // every client out of the dashboard.
        Err(poisoned) => poisoned.into_inner().check(client, Instant::now()),
    };
    match verdict {
        Ok(()) => next.run(request).await,
        Err(wait) => {
            let mut response = ApiError::new(
                StatusCode::TOO_MANY_REQUESTS,
                "too many requests; slow down",
            )
            .into_response();
            let secs = wait.as_secs().max(1);
            if let Ok(v) = HeaderValue::from_str(&secs.to_string()) {
                response.headers_mut().insert(header::RETRY_AFTER, v);
            }
            response
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const A: IpAddr = IpAddr::V4(Ipv4Addr::new(10, 0, 0, 1));
    const B: IpAddr = IpAddr::V4(Ipv4Addr::new(10, 0, 0, 2));

    #[test]
    fn burst_then_refuse_then_refill() {
        let mut l = RateLimiter::new(10.0, 5.0);
        let t0 = Instant::now();
        for _ in 0..5 {
            assert!(l.check(A, t0).is_ok());
        }
        let wait = l.check(A, t0).unwrap_err();
        assert!(wait <= Duration::from_millis(100) && wait > Duration::ZERO);
        assert!(l.check(B, t0).is_ok(), "clients have separate buckets");
        assert!(l.check(A, t0 + Duration::from_millis(100)).is_ok());
        assert!(l.check(A, t0 + Duration::from_millis(100)).is_err());
        for _ in 0..5 {
            assert!(l.check(A, t0 + Duration::from_secs(10)).is_ok());
        }
        assert!(
            l.check(A, t0 + Duration::from_secs(10)).is_err(),
            "refill is capped at the burst"
        );
    }

    #[test]
    fn client_table_stays_bounded() {
        let mut l = RateLimiter::new(1.0, 1.0);
        let t0 = Instant::now();
        for i in 0..(MAX_CLIENTS as u32 + 10) {
            let _ = l.check(IpAddr::V4(Ipv4Addr::from(i)), t0);
        }
        assert!(l.buckets.len() <= MAX_CLIENTS);
    }
}
